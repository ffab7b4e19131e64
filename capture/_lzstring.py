"""A fast LZ-string codec (the encoding of leapjs-playback ``*.json.lz`` recordings).

leapjs-playback stores a recording as ``LZString.compressToBase64(JSON.stringify(...))``.
The PyPI ``lzstring`` port gives the right answer but moves one bit at a time through
lambdas and attribute lookups (7-15 s to decode a 1.2 MB file, 2.5-3.5 s to compress 4 MB
of JSON). This module is the same algorithm (``lz-string`` 1.4), byte-identical in both
directions, with:

- decompression reading codes from the bit stream held little-endian (first bit read =
  least significant) in 60-bit Python ints, one mask and one shift per code, and the
  dictionary a list indexed by code (about 20-30x the PyPI port);
- compression by a compiled LZW parse (:mod:`._lzstring_kernels`: the trie as one
  open-addressing hash table from (node, code unit) to child, one probe per character),
  the variable-width codes packed by NumPy afterwards: 11-19x the PyPI port on 4 MB; the
  pure-Python trie it replaced (``dict`` subclasses walked by ``itertools.accumulate``)
  was about 3x, and held ~70 MB for 4 MB of JSON.

The files in the wild were written by ``lz-string`` 1.3, whose flush pads the stream to
16 bits: the decoders accept up to 3 extra zero characters after the end marker.

Strings are UTF-16, as in JavaScript
------------------------------------
lz-string works on UTF-16 code units. :func:`compress` and friends first split every
non-BMP character (above U+FFFF) into its surrogate pair, so the output is what the JS
library gives for the same string; the PyPI port instead keeps only the low 16 bits of
such characters (it loses them). The decompressors rejoin a high surrogate followed by a
low one into one character, so ``decompress_from_base64(compress_to_base64(s)) == s`` for
every ``s`` without surrogate code points (lone surrogates round-trip too). On BMP text
the output equals the PyPI port's exactly.

Errors
------
Unlike the reference, which returns ``""``, ``None`` or silently ignores trailing bytes,
the decompressors raise :class:`LZStringError` (a ``ValueError``) for characters outside
the alphabet, padding inside the data, a stream that ends inside a code, a code that is
not in the dictionary, a missing end marker, and data or non-zero bits after the end
marker. ``None`` gives ``""`` in both directions, as in the reference.
"""

from __future__ import annotations

import re

import numpy as np

from ..configs import ArmcapError

__all__ = [
    "LZStringError",
    "compress",
    "compress_to_base64",
    "compress_to_encoded_uri_component",
    "compress_to_utf16",
    "decompress",
    "decompress_from_base64",
    "decompress_from_encoded_uri_component",
    "decompress_from_utf16",
]

KEY_BASE64 = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/="
KEY_URI_SAFE = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+-$"

_NON_BMP = re.compile("[\U00010000-\U0010ffff]")
_INVALID = 0xFF


class LZStringError(ArmcapError, ValueError):
    """Data is not a valid LZ-string stream (corrupt, truncated or the wrong encoding).

    Attributes
    ----------
    position : int or None
        Index of the offending character of the compressed data, when known.
    """

    def __init__(self, message: str, *, position: int | None = None) -> None:
        super().__init__(message)
        self.position = position


# ---------------------------------------------------------------------------------------
# bit packing

_WORD_CHARS = {6: 10, 15: 4, 16: 3}  # characters per word: words of 60, 60 and 48 bits
_REVERSED: dict[int, np.ndarray] = {}


def _reversal_table(bits: int) -> np.ndarray:
    """``table[v]`` = ``v`` with its low ``bits`` bits in reverse order."""
    table = _REVERSED.get(bits)
    if table is None:
        v = np.arange(1 << bits, dtype=np.uint32)
        table = np.zeros(1 << bits, dtype=np.uint32)
        for k in range(bits):
            table |= ((v >> k) & 1) << (bits - 1 - k)
        _REVERSED[bits] = table
    return table


def _words_to_values(words: list[int], n_values: int, bits: int) -> np.ndarray:
    """The first ``n_values`` characters' values (MSB-first) of a little-endian bit stream."""
    k = _WORD_CHARS[bits]
    arr = np.array(words, dtype=np.uint64)
    shifts = np.arange(k, dtype=np.uint64) * np.uint64(bits)
    groups = (arr[:, None] >> shifts[None, :]) & np.uint64((1 << bits) - 1)
    return _reversal_table(bits)[groups.ravel()[:n_values].astype(np.intp)]


def _values_to_words(values: np.ndarray, bits: int) -> list[int]:
    """Inverse of :func:`_words_to_values`, zero-padded to whole words (plus one zero word)."""
    k = _WORD_CHARS[bits]
    rev = _reversal_table(bits)[values.astype(np.intp)].astype(np.uint64)
    padded = np.zeros(((values.size + k - 1) // k + 1) * k, dtype=np.uint64)
    padded[: values.size] = rev
    shifts = np.arange(k, dtype=np.uint64) * np.uint64(bits)
    words = (padded.reshape(-1, k) << shifts[None, :]).sum(axis=1, dtype=np.uint64)
    return words.tolist()  # type: ignore[no-any-return]


# ---------------------------------------------------------------------------------------
# UTF-16 code units


def _to_code_units(text: str) -> str:
    """``text`` with every non-BMP character split into its surrogate pair (JS view)."""
    if text.isascii() or _NON_BMP.search(text) is None:
        return text
    units = np.frombuffer(text.encode("utf-16-le", "surrogatepass"), dtype="<u2")
    return units.astype("<u4").tobytes().decode("utf-32-le", "surrogatepass")


def _join_surrogates(text: str) -> str:
    """Rejoin high + low surrogate pairs into non-BMP characters (lone ones stay)."""
    return text.encode("utf-16-le", "surrogatepass").decode("utf-16-le", "surrogatepass")


def _values_to_text(values: np.ndarray, offset: int = 0) -> str:
    """One character per value (``chr(v + offset)``), surrogates kept as separate characters."""
    return (values.astype("<u4") + np.uint32(offset)).tobytes().decode("utf-32-le", "surrogatepass")


# ---------------------------------------------------------------------------------------
# the core


def _compress_codes(text: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The LZW parse of ``text`` (non-empty, code units: no character above U+FFFF) in
    lz-string's dictionary order (:func:`._lzstring_kernels.lzw_parse`).

    Returns
    -------
    codes : ndarray of int64, shape (n_out,)
        Dictionary code of each output match (codes 0-2 are reserved; the first
        character's node is 3), in output order. A new character gets its code before the
        entry that ends with it, as in lz-string.
    literal_index : ndarray of int64, shape (n_literals,)
        Which outputs are a character's first use, written as a literal instead.
    literal_units : ndarray of int64, shape (n_literals,)
        Those characters' code units.
    """
    from ._lzstring_kernels import lzw_parse  # numba: imported when first compressing

    units = np.frombuffer(text.encode("utf-32-le", "surrogatepass"), dtype="<u4")
    return lzw_parse(units)


def _bit_length(values: np.ndarray) -> np.ndarray:
    """``int.bit_length`` of positive integers (< 2**53), element-wise."""
    return np.frexp(values.astype(np.float64))[1].astype(np.int64)


def _pack_bits(values: np.ndarray, widths: np.ndarray, bits: int) -> np.ndarray:
    """Concatenate ``values[k]`` (``widths[k]`` bits each, first bit = least significant)
    and cut the stream into characters of ``bits`` bits, each read most significant bit
    first; a partial last character is zero-padded and, like lz-string's flush, a stream
    ending on a character boundary still gets one more (zero) character.
    """
    word_bits = _WORD_CHARS[bits] * bits
    ends = np.cumsum(widths)
    starts = ends - widths
    total_bits = int(ends[-1])
    word = starts // word_bits
    offset = (starts % word_bits).astype(np.uint64)
    low = (values << offset) & np.uint64((1 << word_bits) - 1)
    high = values >> (np.uint64(word_bits) - offset)  # the part in the next word (or 0)
    words = np.zeros(total_bits // word_bits + 2, dtype=np.uint64)
    first = np.flatnonzero(np.concatenate(([True], word[1:] != word[:-1])))
    # fields are disjoint bit ranges, so summing them per word is OR-ing them
    words[word[first]] = np.add.reduceat(low, first)
    words[word[first] + 1] += np.add.reduceat(high, first)
    return _words_to_values(words.tolist(), total_bits // bits + 1, bits)


def _compress_values(text: str, bits: int) -> np.ndarray:
    """LZ-string ``_compress`` of ``text`` as the output characters' values (< 2**bits)."""
    text = _to_code_units(text)
    if text:
        codes, literal_index, literal_units = _compress_codes(text)
    else:
        codes = np.zeros(0, dtype=np.int64)
        literal_index = np.zeros(0, dtype=np.int64)
        literal_units = np.zeros(0, dtype=np.int64)
    n_out = codes.size
    # lz-string's enlargeIn counts down once per output and once more per literal; the code
    # width grows by one bit each time it reaches 0, so output k (with t outputs and
    # literals before it) is bit_length(t + 2) bits wide
    is_literal = np.zeros(n_out + 1, dtype=np.int64)
    is_literal[literal_index] = 1
    ticks = np.arange(n_out + 1, dtype=np.int64) + np.cumsum(is_literal) - is_literal
    widths = _bit_length(ticks + 2)
    values = np.empty(n_out + 1, dtype=np.uint64)
    values[:n_out] = codes
    values[n_out] = 2  # end of stream marker
    if literal_units.size:
        ords = literal_units.astype(np.uint64)
        lit_widths = widths[literal_index]
        wide = ords >= 256  # 16-bit literal: flag value 1, else 0 and 8 bits
        values[literal_index] = wide.astype(np.uint64) | (ords << lit_widths.astype(np.uint64))
        widths[literal_index] = lit_widths + np.where(wide, 16, 8)
    return _pack_bits(values, widths, bits)


def _decompress_values(values: np.ndarray, bits: int, max_extra: int = 1) -> str:
    """LZ-string ``_decompress`` of the characters' values ``values`` (< 2**bits).

    ``max_extra`` is how many characters after the one holding the end marker's last bit
    are accepted (they must be zero), e.g. the extra zero character the reference's flush
    adds on a boundary and ``compressToUTF16``'s trailing space.
    """
    total_bits = values.size * bits
    if values.size == 0:
        raise LZStringError("not a valid LZ-string stream: empty input")
    words = _values_to_words(values, bits)
    n_words = len(words)
    word_bits = _WORD_CHARS[bits] * bits
    wi = 1
    buf = words[0]
    n_buf = word_bits

    # first code: 2 bits
    c = buf & 3
    buf >>= 2
    n_buf -= 2
    if c == 2:
        result: list[str] = []
        surrogates = False
    elif c < 2:
        width = 8 if c == 0 else 16
        if n_buf < width:
            buf |= words[wi] << n_buf
            wi += 1
            n_buf += word_bits
        o = buf & ((1 << width) - 1)
        buf >>= width
        n_buf -= width
        surrogates = 0xD800 <= o <= 0xDFFF
        first = chr(o)
        dictionary = ["", "", "", first]
        result = [first]
        append = result.append
        add = dictionary.append
        w = first
        dict_size = 4
        enlarge_in = 4
        num_bits = 3
        mask = 7
        try:
            while True:
                if n_buf < num_bits:
                    buf |= words[wi] << n_buf
                    wi += 1
                    n_buf += word_bits
                c = buf & mask
                buf >>= num_bits
                n_buf -= num_bits
                if c < dict_size:
                    if c > 2:
                        entry = dictionary[c]
                    elif c == 2:
                        break
                    else:  # a literal: 8 or 16 bits
                        if n_buf < 16:
                            buf |= words[wi] << n_buf
                            wi += 1
                            n_buf += word_bits
                        if c == 0:
                            o = buf & 0xFF
                            buf >>= 8
                            n_buf -= 8
                        else:
                            o = buf & 0xFFFF
                            buf >>= 16
                            n_buf -= 16
                            if 0xD800 <= o <= 0xDFFF:
                                surrogates = True
                        entry = chr(o)
                        add(entry)
                        dict_size += 1
                        enlarge_in -= 1
                        if enlarge_in == 0:
                            enlarge_in = 1 << num_bits
                            num_bits += 1
                            mask = (mask << 1) | 1
                elif c == dict_size:
                    entry = w + w[0]
                else:
                    pos = (wi * word_bits - n_buf) // bits
                    raise LZStringError(
                        f"not a valid LZ-string stream: code {c} is not in the dictionary "
                        f"(size {dict_size}), near character {pos}",
                        position=pos,
                    )
                append(entry)
                add(w + entry[0])
                dict_size += 1
                enlarge_in -= 1
                w = entry
                if enlarge_in == 0:
                    enlarge_in = 1 << num_bits
                    num_bits += 1
                    mask = (mask << 1) | 1
        except IndexError:  # ran past the last word
            raise LZStringError(
                "not a valid LZ-string stream: it ends inside a code (truncated?)",
                position=values.size,
            ) from None
    else:
        raise LZStringError(
            f"not a valid LZ-string stream: first code is {c}, expected 0, 1 or 2", position=0
        )

    end_bit = wi * word_bits - n_buf  # bits consumed up to and including the end marker
    if end_bit > total_bits:
        raise LZStringError(
            "not a valid LZ-string stream: it ends inside a code (truncated?)",
            position=values.size,
        )
    used = -(-end_bit // bits)  # characters holding the stream
    if values.size > used + max_extra:
        raise LZStringError(
            f"not a valid LZ-string stream: {values.size - used} characters of data after "
            f"the end marker at character {used - 1}",
            position=used,
        )
    # the rest of the last character, and any extra characters, must be zero
    rest = total_bits - end_bit
    if n_buf < rest and wi < n_words:
        buf |= words[wi] << n_buf
    if buf & ((1 << rest) - 1):
        raise LZStringError(
            f"not a valid LZ-string stream: non-zero bits after the end marker at character "
            f"{used - 1}",
            position=used - 1,
        )
    out = "".join(result)
    return _join_surrogates(out) if surrogates else out


# ---------------------------------------------------------------------------------------
# base64 and URI-safe alphabets


def _alphabet_tables(key: str) -> tuple[np.ndarray, bytes]:
    """(character bytes by value, translate table: byte -> value or _INVALID; pad -> 64)."""
    chars = np.frombuffer(key[:64].encode("ascii"), dtype=np.uint8).copy()
    table = bytearray([_INVALID]) * 256
    for value, ch in enumerate(key):
        table[ord(ch)] = value
    return chars, bytes(table)


_B64_CHARS, _B64_TABLE = _alphabet_tables(KEY_BASE64)
_URI_CHARS, _URI_TABLE = _alphabet_tables(KEY_URI_SAFE)


def _as_ascii(data: str | bytes | bytearray | memoryview, what: str) -> bytes:
    if isinstance(data, str):
        try:
            return data.strip().encode("ascii")
        except UnicodeEncodeError as exc:
            stripped = data.strip()
            raise LZStringError(
                f"not LZ-string {what}: character {stripped[exc.start]!r} at {exc.start} "
                f"is outside the base64 alphabet",
                position=exc.start,
            ) from None
    if isinstance(data, (bytes, bytearray, memoryview)):
        return bytes(data).strip()
    raise TypeError(f"expected str or bytes, found {type(data).__name__}")


def _decompress_alphabet(raw: bytes, table: bytes, pad: str, what: str) -> str:
    body = raw.rstrip(pad.encode("ascii"))
    if len(raw) - len(body) > 3:
        raise LZStringError(
            f"not LZ-string {what}: {len(raw) - len(body)} padding characters {pad!r} at the "
            "end (at most 3)",
            position=len(body),
        )
    values = np.frombuffer(body.translate(table), dtype=np.uint8)
    bad = np.flatnonzero(values > 63)
    if bad.size:
        pos = int(bad[0])
        ch = chr(body[pos])
        reason = "padding inside the data" if ch == pad else "outside the base64 alphabet"
        raise LZStringError(
            f"not LZ-string {what}: character {ch!r} at {pos} is {reason}", position=pos
        )
    return _decompress_values(values, 6, max_extra=3)


# ---------------------------------------------------------------------------------------
# public API (the lz-string 1.4 functions)


def compress_to_base64(text: str | None) -> str:
    """``LZString.compressToBase64``: compress a string into base64 text.

    Parameters
    ----------
    text : str or None
        Any string; ``None`` gives ``""``.

    Returns
    -------
    str
        ASCII text of the base64 alphabet ``A-Z a-z 0-9 + /``, ``=``-padded to a multiple
        of 4 characters: the same as ``lz-string`` and the PyPI ``lzstring`` port (for BMP
        text; see the module notes on non-BMP characters).

    Examples
    --------
    >>> compress_to_base64("ab")
    'IYIyA==='
    >>> compress_to_base64("")
    'Q==='
    """
    if text is None:
        return ""
    values = _compress_values(text, 6)
    out: str = _B64_CHARS[values].tobytes().decode("ascii")
    return out + "=" * (-len(out) % 4)


def decompress_from_base64(data: str | bytes | bytearray | memoryview | None) -> str:
    """``LZString.decompressFromBase64``: the string :func:`compress_to_base64` compressed.

    Parameters
    ----------
    data : str, bytes or None
        The base64 text; ASCII whitespace around it is ignored. ``None`` gives ``""``.

    Returns
    -------
    str
        The original string.

    Raises
    ------
    LZStringError
        A ``ValueError``: empty data, a character outside the base64 alphabet, padding
        inside the data, or not a valid LZ-string stream (truncated, corrupt, data after
        the end marker). The message names the character position.

    Examples
    --------
    >>> decompress_from_base64("IYIyA===")
    'ab'
    """
    if data is None:
        return ""
    return _decompress_alphabet(_as_ascii(data, "base64"), _B64_TABLE, "=", "base64")


def compress_to_encoded_uri_component(text: str | None) -> str:
    """``LZString.compressToEncodedURIComponent``: URL-safe alphabet (``+ -``), no padding."""
    if text is None:
        return ""
    out: str = _URI_CHARS[_compress_values(text, 6)].tobytes().decode("ascii")
    return out


def decompress_from_encoded_uri_component(
    data: str | bytes | bytearray | memoryview | None,
) -> str:
    """``LZString.decompressFromEncodedURIComponent`` (spaces are read as ``+``).

    Raises :class:`LZStringError` as :func:`decompress_from_base64` does.
    """
    if data is None:
        return ""
    raw = _as_ascii(data, "URI component").replace(b" ", b"+")
    return _decompress_alphabet(raw, _URI_TABLE, "$", "URI component")


def compress(text: str | None) -> str:
    """``LZString.compress``: 16 bits per output character (any UTF-16 code unit)."""
    if text is None:
        return ""
    return _values_to_text(_compress_values(text, 16))


def decompress(data: str | None) -> str:
    """``LZString.decompress``: inverse of :func:`compress`.

    Raises :class:`LZStringError` for empty or invalid data.
    """
    if data is None:
        return ""
    units = np.frombuffer(data.encode("utf-16-le", "surrogatepass"), dtype="<u2")
    return _decompress_values(units, 16)


def compress_to_utf16(text: str | None) -> str:
    """``LZString.compressToUTF16``: 15 bits per character (U+0020 to U+801F), then ``" "``."""
    if text is None:
        return ""
    return _values_to_text(_compress_values(text, 15), 32) + " "


def decompress_from_utf16(data: str | None) -> str:
    """``LZString.decompressFromUTF16``: inverse of :func:`compress_to_utf16`.

    (The PyPI port's version fails with ``TypeError`` on any input.) Raises
    :class:`LZStringError` for empty or invalid data.
    """
    if data is None:
        return ""
    units = (
        np.frombuffer(data.encode("utf-16-le", "surrogatepass"), dtype="<u2").astype(np.int64) - 32
    )
    bad = np.flatnonzero((units < 0) | (units >= 1 << 15))
    if bad.size:
        pos = int(bad[0])
        raise LZStringError(
            f"not LZ-string UTF-16: code unit {units[pos] + 32:#06x} at {pos} is outside "
            "U+0020..U+801F",
            position=pos,
        )
    return _decompress_values(units, 15, max_extra=2)
