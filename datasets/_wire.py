"""The protobuf wire format, vectorised over many messages at once with numpy.

Decoding: :func:`decode_fields` walks every message of a buffer in lockstep (one numpy
step per field position, not per message), so tens of thousands of messages cost a few
dozen array operations; :func:`packed_doubles` then reads a packed ``repeated double``
field of every message as one ``(n, k)`` array straight from the bytes.

Encoding: a message is a row of :class:`Piece` columns (tag plus value bytes, of a width
that may differ per row); :func:`assemble` concatenates the pieces of every row into one
buffer. The pieces reproduce protobuf's own serialisation byte for byte (fields in number
order, proto3 defaults omitted, packed repeated scalars), which the tests check against
``SerializeToString``.

Wire types (https://protobuf.dev/programming-guides/encoding/): 0 varint, 1 fixed64,
2 length-delimited, 5 fixed32. Groups (3, 4) are not used by armcap and are refused.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

__all__ = [
    "PAD_BYTES",
    "Piece",
    "WireFields",
    "WireFormatError",
    "assemble",
    "bool_piece",
    "bytes_piece",
    "constant_piece",
    "decode_fields",
    "double_piece",
    "fixed_piece",
    "length_delimited_piece",
    "message_piece",
    "packed_doubles",
    "packed_doubles_piece",
    "raw_piece",
    "rows_piece",
    "varint_piece",
]

#: Zero bytes a decoded buffer must carry past its last message (a varint read never
#: runs off the end).
PAD_BYTES = 16

WT_VARINT, WT_FIXED64, WT_LEN, WT_FIXED32 = 0, 1, 2, 5
_WIRE_TYPES = (WT_VARINT, WT_FIXED64, WT_LEN, WT_FIXED32)

UInt8Array = npt.NDArray[np.uint8]
IntArray = npt.NDArray[np.int64]
UIntArray = npt.NDArray[np.uint64]

_SHIFTS = (7 * np.arange(10, dtype=np.uint64)).astype(np.uint64)
_COLS10 = np.arange(10, dtype=np.int64)


class WireFormatError(ValueError):
    """Bytes that are not valid protobuf wire format (caught by the callers, who name the
    file and topic)."""


# -- decoding ---------------------------------------------------------------------------


def _gather(buf: UInt8Array, pos: IntArray, width: int) -> UInt8Array:
    """Bytes ``buf[pos[i] : pos[i] + width]`` as rows of an ``(n, width)`` array."""
    if pos.size == 0:
        return np.empty((0, width), dtype=np.uint8)
    return np.lib.stride_tricks.sliding_window_view(buf, width)[pos]


def _read_varints(buf: UInt8Array, pos: IntArray) -> tuple[UIntArray, IntArray]:
    """Varints starting at ``pos``: (values, byte lengths)."""
    first = buf[pos]
    values = first.astype(np.uint64)
    lengths = np.ones(pos.shape, dtype=np.int64)
    long = np.flatnonzero(first >= 0x80)
    if long.size:
        # two bytes (lengths of arrays up to 16 kB) without the general gather
        second = buf[pos[long] + 1]
        two = second < 0x80
        sel = long[two]
        values[sel] = (values[sel] & np.uint64(0x7F)) | (second[two].astype(np.uint64) << 7)
        lengths[sel] = 2
        long = long[~two]
    if long.size:
        b = _gather(buf, pos[long], 10)
        more = b >= 0x80
        n = np.argmin(more, axis=1) + 1
        if np.any(more.all(axis=1)):
            raise WireFormatError("varint longer than 10 bytes")
        keep = _COLS10[None, :] < n[:, None]
        parts = np.where(keep, (b & 0x7F).astype(np.uint64) << _SHIFTS, np.uint64(0))
        values[long] = np.bitwise_or.reduce(parts, axis=1)
        lengths[long] = n
    return values, lengths


@dataclass(frozen=True, slots=True)
class WireFields:
    """Every field of many messages.

    Fields are in step-major order: all first fields of every message, then all second
    fields, and so on. Within one message they are therefore in wire order, so a fancy
    assignment ``a[message[idx]] = idx`` keeps the last occurrence (protobuf's rule for
    a singular field written twice) and children of one message keep their order.

    Attributes
    ----------
    message : ndarray of shape (n_fields,), int64
        Index of the message (into ``starts``) the field belongs to.
    number : ndarray of shape (n_fields,), int64
        Field number.
    wire_type : ndarray of shape (n_fields,), int64
    value : ndarray of shape (n_fields,), uint64
        Varint value, or the raw little-endian bits of a fixed64/fixed32, or the payload
        length of a length-delimited field.
    offset : ndarray of shape (n_fields,), int64
        Byte offset of the payload in the buffer (length-delimited fields).
    by_number : dict of int to ndarray of int64
        Indices of the fields of each number, in the order above.
    """

    message: IntArray
    number: IntArray
    wire_type: IntArray
    value: UIntArray
    offset: IntArray
    by_number: dict[int, IntArray]

    def select(self, number: int, wire_type: int) -> IntArray:
        """Indices of the fields ``number``; :class:`WireFormatError` on another wire type."""
        idx = self.by_number.get(number, _EMPTY)
        if np.any(self.wire_type[idx] != wire_type):
            raise WireFormatError(f"field {number}: unexpected wire type")
        return idx

    def last(self, number: int, wire_type: int, n_messages: int) -> tuple[IntArray, UIntArray]:
        """Per message, the index of the last field ``number`` (-1: absent) and its value.

        The last occurrence wins, as for a singular field in protobuf; absent is 0.
        """
        idx = self.select(number, wire_type)
        where = np.full(n_messages, -1, dtype=np.int64)
        where[self.message[idx]] = idx  # in wire order within a message: the last wins
        values = np.zeros(n_messages, dtype=np.uint64)
        ok = where >= 0
        values[ok] = self.value[where[ok]]
        return where, values


_EMPTY = np.empty(0, dtype=np.int64)


def _by_number(number: IntArray) -> dict[int, IntArray]:
    order = np.argsort(number, kind="stable")
    sorted_numbers = number[order]
    cuts = np.flatnonzero(sorted_numbers[1:] != sorted_numbers[:-1]) + 1
    groups = np.split(order, cuts)
    return {int(number[g[0]]): g for g in groups if g.size}


def decode_fields(buf: UInt8Array, starts: IntArray, ends: IntArray) -> WireFields:
    """Split messages ``buf[starts[i]:ends[i]]`` into their fields.

    Parameters
    ----------
    buf : ndarray of shape (n_bytes,), uint8
        Ends with at least :data:`PAD_BYTES` bytes past the last message.
    starts, ends : ndarray of shape (n_messages,), int64

    Raises
    ------
    WireFormatError
        A field runs past its message's end, a varint is too long, or a group is used.
    """
    starts = np.asarray(starts, dtype=np.int64)
    ends = np.asarray(ends, dtype=np.int64)
    cur = starts.copy()
    active = np.flatnonzero(cur < ends)
    out: list[tuple[npt.NDArray[Any], ...]] = []
    while active.size:
        c = cur[active]
        tag, n_tag = _read_varints(buf, c)
        wire = (tag & np.uint64(7)).astype(np.int64)
        number = (tag >> np.uint64(3)).astype(np.int64)
        pos = c + n_tag
        if np.any(number == 0):
            raise WireFormatError("field number 0")
        uniform = bool(np.all(wire == wire[0]))  # usual: the same field in every message
        kinds = [int(wire[0])] if uniform else np.unique(wire).tolist()
        if not set(kinds) <= set(_WIRE_TYPES):
            raise WireFormatError("group or invalid wire type")
        value = np.zeros(active.size, dtype=np.uint64)
        offset = pos if uniform else pos.copy()  # payload start; LEN: after the length
        nxt = np.empty_like(pos)
        for kind in kinds:
            sel = None if uniform else np.flatnonzero(wire == kind)
            p = pos if sel is None else pos[sel]
            if kind == WT_VARINT:
                v, k = _read_varints(buf, p)
                step = p + k
            elif kind == WT_LEN:
                v, k = _read_varints(buf, p)
                if np.any(v > np.uint64(1 << 40)):
                    raise WireFormatError("length-delimited field too long")
                start = p + k
                if sel is None:
                    offset = start
                else:
                    offset[sel] = start
                step = start + v.astype(np.int64)
            else:
                width = 8 if kind == WT_FIXED64 else 4
                raw = np.ascontiguousarray(_gather(buf, p, width))
                v = raw.view("<u8" if width == 8 else "<u4").ravel().astype(np.uint64)
                step = p + width
            if sel is None:
                value, nxt = v, step
            else:
                value[sel] = v
                nxt[sel] = step
        if np.any(nxt > ends[active]):
            raise WireFormatError("field runs past the end of its message")
        out.append((active, number, wire, value, offset))
        cur[active] = nxt
        active = active[nxt < ends[active]]
    if not out:
        return WireFields(_EMPTY, _EMPTY, _EMPTY, np.empty(0, dtype=np.uint64), _EMPTY, {})
    message, number, wire, value, offset = (np.concatenate(c) for c in zip(*out, strict=True))
    return WireFields(message, number, wire, value, offset, _by_number(number))


def packed_doubles(
    buf: UInt8Array, fields: WireFields, number: int, n_messages: int, count: int
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.bool_]]:
    """A packed ``repeated double`` field of every message as an ``(n, count)`` array.

    Returns
    -------
    values : ndarray of shape (n_messages, count)
        NaN where the field is absent.
    present : ndarray of shape (n_messages,), bool

    Raises
    ------
    WireFormatError
        A message holds the field more than once, or with another number of values
        (the caller then falls back to decoding messages one by one).
    """
    idx = fields.select(number, WT_LEN)
    msg = fields.message[idx]
    if np.any(np.bincount(msg, minlength=1) > 1):
        raise WireFormatError(f"field {number}: repeated more than once in a message")
    if np.any(fields.value[idx] != np.uint64(8 * count)):
        raise WireFormatError(f"field {number}: expected {count} doubles")
    values = np.full((n_messages, count), np.nan)
    present = np.zeros(n_messages, dtype=bool)
    present[msg] = True
    if idx.size:
        raw = np.ascontiguousarray(_gather(buf, fields.offset[idx], 8 * count))
        values[msg] = raw.view("<f8")
    return values, present


# -- encoding ---------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Piece:
    """One column of encoded messages: the bytes of one field (or header) per row.

    Attributes
    ----------
    data : ndarray of shape (n, width) or (1, width), uint8
        Row ``i`` holds its bytes in ``data[i, :lengths[i]]`` (one row: the same for all).
    lengths : ndarray of shape (n,) or (1,), int64
        Bytes used per row; 0 omits the field.
    """

    data: UInt8Array
    lengths: IntArray


def _tag(number: int, wire_type: int) -> bytes:
    out = bytearray()
    v = (number << 3) | wire_type
    while v >= 0x80:
        out.append((v & 0x7F) | 0x80)
        v >>= 7
    out.append(v)
    return bytes(out)


def _varint_scalar(v: int) -> bytes:
    out = bytearray()
    while v >= 0x80:
        out.append((v & 0x7F) | 0x80)
        v >>= 7
    out.append(v)
    return bytes(out)


def _encode_varints(values: UIntArray) -> tuple[UInt8Array, IntArray]:
    values = np.asarray(values, dtype=np.uint64)
    # bytes needed: 1 + floor(bit_length - 1) // 7, at least 1
    septets = (values[:, None] >> _SHIFTS[None, :]) & np.uint64(0x7F)
    nonzero = (values[:, None] >> _SHIFTS[None, :]) != 0
    lengths = np.maximum(nonzero.sum(axis=1), 1).astype(np.int64)
    cont = _COLS10[None, :] < (lengths[:, None] - 1)
    data = (septets | (cont.astype(np.uint64) << np.uint64(7))).astype(np.uint8)
    return data, lengths


def _with_tag(tag: bytes, body: UInt8Array, body_lengths: IntArray) -> Piece:
    n, w = body.shape
    data = np.empty((n, len(tag) + w), dtype=np.uint8)
    data[:, : len(tag)] = np.frombuffer(tag, dtype=np.uint8)
    data[:, len(tag) :] = body
    lengths = np.where(body_lengths > 0, body_lengths + len(tag), 0)
    return Piece(data, lengths.astype(np.int64))


def varint_piece(number: int, values: npt.ArrayLike, *, omit_default: bool = True) -> Piece:
    """An ``int64``/``uint64``/``uint32`` field (negative int64: 10 bytes, as protobuf).

    ``omit_default``: proto3 implicit presence, 0 is not written.
    """
    v = np.asarray(values).astype(np.int64).view(np.uint64)
    body, lengths = _encode_varints(v)
    if omit_default:
        lengths = np.where(v == 0, 0, lengths)
    return _with_tag(_tag(number, WT_VARINT), body, lengths)


def double_piece(number: int, values: npt.ArrayLike) -> Piece:
    """A singular ``double`` (omitted when its bits are zero: +0.0, as protobuf does)."""
    v = np.ascontiguousarray(values, dtype="<f8")
    body = v.view(np.uint8).reshape(-1, 8)
    lengths = np.where(v.view(np.uint64) == 0, 0, 8).astype(np.int64)
    return _with_tag(_tag(number, WT_FIXED64), body, lengths)


def bool_piece(number: int, values: npt.ArrayLike) -> Piece:
    """A ``bool`` (False is not written)."""
    v = np.asarray(values, dtype=bool)
    body = v.astype(np.uint8)[:, None]
    return _with_tag(_tag(number, WT_VARINT), body, v.astype(np.int64))


def packed_doubles_piece(number: int, values: npt.ArrayLike) -> Piece:
    """A packed ``repeated double`` of ``k`` values per row, ``values`` of shape (n, k)."""
    v = np.ascontiguousarray(values, dtype="<f8")
    n, k = v.shape
    return bytes_piece(number, v.view(np.uint8).reshape(n, 8 * k))


def bytes_piece(number: int, values: npt.ArrayLike) -> Piece:
    """A ``bytes`` field of ``k`` bytes per row, ``values`` of shape (n, k), uint8."""
    v = np.ascontiguousarray(values, dtype=np.uint8)
    n, k = v.shape
    head = _tag(number, WT_LEN) + _varint_scalar(k)
    if k == 0:
        return Piece(np.zeros((1, 0), dtype=np.uint8), np.zeros(1, dtype=np.int64))
    data = np.empty((n, len(head) + k), dtype=np.uint8)
    data[:, : len(head)] = np.frombuffer(head, dtype=np.uint8)
    data[:, len(head) :] = v
    return Piece(data, np.full(n, len(head) + k, dtype=np.int64))


def constant_piece(number: int, payload: bytes) -> Piece:
    """A ``string``/``bytes`` field with the same value in every row (empty: omitted)."""
    if not payload:
        return Piece(np.zeros((1, 0), dtype=np.uint8), np.zeros(1, dtype=np.int64))
    raw = _tag(number, WT_LEN) + _varint_scalar(len(payload)) + payload
    return Piece(np.frombuffer(raw, dtype=np.uint8)[None, :].copy(), np.array([len(raw)]))


def length_delimited_piece(
    number: int,
    body: npt.ArrayLike,
    body_lengths: npt.ArrayLike,
    *,
    present: npt.ArrayLike | None = None,
) -> Piece:
    """A length-delimited field (``bytes``, ``string`` or a message) whose length differs
    per row: row ``i``'s value is ``body[i, :body_lengths[i]]`` (``body`` of shape (n, w)).

    ``present`` (n,) bool: the rows that carry the field. By default a ``bytes`` field's
    rule, the rows with a non-empty value (proto3 omits an empty one); a message field
    that is set is written even when empty (``present=True``).
    """
    data_in = np.ascontiguousarray(body, dtype=np.uint8)
    lengths = np.asarray(body_lengths, dtype=np.int64)
    n = lengths.size
    keep = lengths > 0 if present is None else np.broadcast_to(np.asarray(present, bool), (n,))
    tag = np.frombuffer(_tag(number, WT_LEN), dtype=np.uint8)
    septets, septet_count = _encode_varints(lengths.astype(np.uint64))
    width = data_in.shape[1]
    data = np.zeros((n, tag.size + int(septet_count.max(initial=1)) + width), dtype=np.uint8)
    data[:, : tag.size] = tag
    for count in np.unique(septet_count).tolist():  # 1 or 2 widths of the length, rarely 3
        rows = np.flatnonzero(septet_count == count)
        data[rows, tag.size : tag.size + count] = septets[rows, :count]
        data[rows, tag.size + count : tag.size + count + width] = data_in[rows]
    return Piece(data, np.where(keep, tag.size + septet_count + lengths, 0).astype(np.int64))


def message_piece(
    number: int, pieces: list[Piece], n: int, *, present: npt.ArrayLike = True
) -> Piece:
    """A message field: the message of each row assembled from ``pieces`` (its own fields
    in number order), written where ``present`` (a set message field is written even when
    all its fields are defaults)."""
    body, lengths = _padded_rows(pieces, n)
    return length_delimited_piece(number, body, lengths, present=present)


def _padded_rows(pieces: list[Piece], n: int) -> tuple[UInt8Array, IntArray]:
    """Every row's bytes, left-aligned in an (n, longest) array, and each row's length.

    Rows are grouped by the widths of their pieces (a handful of distinct layouts: a
    varint's width, a field omitted), each group copied piece by piece in one step.
    """
    lens = np.stack([np.broadcast_to(p.lengths, (n,)) for p in pieces], axis=1)
    total = lens.sum(axis=1)
    data = np.zeros((n, int(total.max(initial=0))), dtype=np.uint8)
    dims = lens.max(axis=0, initial=0) + 1
    if float(np.prod(dims.astype(float))) < 2.0**62:  # one integer per layout: a fast unique
        keys, group = np.unique(np.ravel_multi_index(lens.T, dims), return_inverse=True)
        layouts = np.stack(np.unravel_index(keys, dims), axis=1)
    else:
        layouts, group = np.unique(lens, axis=0, return_inverse=True)
    group = group.reshape(-1)
    for g, widths in enumerate(layouts.tolist()):
        rows = np.flatnonzero(group == g)
        col = 0
        for p, w in zip(pieces, widths, strict=True):
            if w:
                data[rows, col : col + w] = (
                    p.data[rows, :w] if p.data.shape[0] > 1 else p.data[:, :w]
                )
                col += w
    return data, total.astype(np.int64)


def raw_piece(payload: bytes) -> Piece:
    """The same bytes, untagged, in every row (e.g. a whole serialised message, or the
    fields of one that are the same in every row, in their place)."""
    data = np.frombuffer(payload, dtype=np.uint8)
    return Piece(data[None, :].copy(), np.array([data.size], dtype=np.int64))


def rows_piece(payloads: list[bytes]) -> Piece:
    """Row ``i``'s bytes ``payloads[i]``, untagged (e.g. whole serialised messages of
    different lengths)."""
    lengths = np.array([len(b) for b in payloads], dtype=np.int64)
    data = np.zeros((len(payloads), int(lengths.max(initial=0))), dtype=np.uint8)
    for i, b in enumerate(payloads):
        data[i, : len(b)] = np.frombuffer(b, dtype=np.uint8)
    return Piece(data, lengths)


def fixed_piece(values: npt.ArrayLike, dtype: str) -> Piece:
    """Raw little-endian fixed-width values without a tag (e.g. an MCAP record header)."""
    v = np.ascontiguousarray(values, dtype=dtype)
    width = v.dtype.itemsize
    return Piece(v.view(np.uint8).reshape(-1, width), np.array([width]))


def row_lengths(pieces: list[Piece], n: int) -> IntArray:
    """Total bytes per row."""
    total = np.zeros(n, dtype=np.int64)
    for p in pieces:
        total += p.lengths
    return total


#: Runs of equal widths above which :func:`assemble` builds the rows grouped by layout.
_MAX_RUNS = 64


def assemble(pieces: list[Piece], n: int) -> tuple[UInt8Array, IntArray]:
    """Concatenate the pieces of every row into one buffer.

    Rows are built in runs of equal piece widths, each run as one 2-D array, so the cost
    is a few array copies per run (a session's own topics have one or a handful of runs).
    Where the widths change often (a varint's width changes with its value: a time
    stamp's nanoseconds take 4 bytes below 2²⁸ and 5 above, so every quarter second),
    the rows are built grouped by their layout instead (:func:`_padded_rows`).

    Returns
    -------
    buffer : ndarray of shape (n_bytes,), uint8
    offsets : ndarray of shape (n + 1,), int64
        Row ``i`` is ``buffer[offsets[i]:offsets[i + 1]]``.
    """
    offsets = np.zeros(n + 1, dtype=np.int64)
    if n == 0:
        return np.empty(0, dtype=np.uint8), offsets
    lens = np.stack([np.broadcast_to(p.lengths, (n,)) for p in pieces], axis=1)
    np.cumsum(lens.sum(axis=1), out=offsets[1:])
    change = np.flatnonzero(np.any(lens[1:] != lens[:-1], axis=1)) + 1
    buffer = np.empty(int(offsets[-1]), dtype=np.uint8)
    if change.size > _MAX_RUNS:
        rows, lengths = _padded_rows(pieces, n)
        buffer[:] = rows[np.arange(rows.shape[1])[None, :] < lengths[:, None]]
        return buffer, offsets
    bounds = np.concatenate(([0], change, [n]))
    for a, b in zip(bounds[:-1].tolist(), bounds[1:].tolist(), strict=True):
        widths = lens[a].tolist()
        block = buffer[offsets[a] : offsets[b]].reshape(b - a, sum(widths))
        col = 0
        for p, w in zip(pieces, widths, strict=True):
            if w:
                block[:, col : col + w] = p.data[a:b, :w] if p.data.shape[0] > 1 else p.data[:, :w]
                col += w
    return buffer, offsets
