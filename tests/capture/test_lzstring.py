"""armcap's LZ-string codec against the PyPI ``lzstring`` port (the reference) and real files."""

from __future__ import annotations

import json
import random
from pathlib import Path

import lzstring
import numpy as np
import pytest
from armcap.capture._lzstring import (
    LZStringError,
    compress,
    compress_to_base64,
    compress_to_encoded_uri_component,
    compress_to_utf16,
    decompress,
    decompress_from_base64,
    decompress_from_encoded_uri_component,
    decompress_from_utf16,
)
from armcap.configs import ArmcapError

REF = lzstring.LZString()
RECORDINGS = ["waiting-short.json.lz", "wave.json.lz", "pinch-57fps.json.lz"]
#: the compressors and the reference's versions (its decompressFromUTF16 is broken)
PAIRS = [
    (compress_to_base64, REF.compressToBase64),
    (compress, REF.compress),
    (compress_to_utf16, REF.compressToUTF16),
    (compress_to_encoded_uri_component, REF.compressToEncodedURIComponent),
]
ROUND_TRIPS = [
    (compress_to_base64, decompress_from_base64),
    (compress, decompress),
    (compress_to_utf16, decompress_from_utf16),
    (compress_to_encoded_uri_component, decompress_from_encoded_uri_component),
]
ALPHABETS = [
    "a",
    "ab",
    "0123456789.,-[]",
    "".join(map(chr, range(32, 127))),
    "\x00\x01\xfe\xff\u0100\u0101",  # the 8-bit / 16-bit literal boundary
    "h\u00e9llo w\u00f6rld \u2211\u4e2d\u6587\uffff",
    "\u3042\u3044\u3046\u3048\u304a\U0001f600\U0001f44d",  # incl. non-BMP
]


def _random_strings(seed: int, n: int) -> list[str]:
    rng = random.Random(seed)
    out = []
    for _ in range(n):
        alphabet = rng.choice(ALPHABETS)
        length = rng.choice([1, 2, 3, 4, 7, 20, 100, 1000, 5000])
        out.append("".join(rng.choice(alphabet) for _ in range(length)))
    return out


def _code_units(text: str) -> str:
    """The string as JavaScript sees it: non-BMP characters as surrogate pairs."""
    units = text.encode("utf-16-le", "surrogatepass")
    return "".join(chr(int.from_bytes(units[k : k + 2], "little")) for k in range(0, len(units), 2))


@pytest.fixture(scope="module")
def recordings(data_dir: Path) -> dict[str, str]:
    return {name: (data_dir / "leap-playback" / name).read_text() for name in RECORDINGS}


@pytest.mark.parametrize("name", RECORDINGS)
def test_real_recordings_decode_and_recompress_like_the_reference(
    recordings: dict[str, str], name: str
) -> None:
    text = recordings[name]
    decoded = decompress_from_base64(text)
    doc = json.loads(decoded)
    assert set(doc) == {"metadata", "frames"} and len(doc["frames"]) > 100
    ours = compress_to_base64(decoded)
    assert ours == REF.compressToBase64(decoded)
    assert decompress_from_base64(ours) == decoded
    # The files were written by lz-string 1.3, whose flush pads the stream to 16 bits:
    # the same characters as 1.4's output, then a few more zero ("A") characters.
    file_body, our_body = text.strip().rstrip("="), ours.rstrip("=")
    assert file_body.startswith(our_body)
    assert set(file_body[len(our_body) :]) <= {"A"} and len(file_body) - len(our_body) <= 3


def test_real_recording_equals_the_reference_decoder(recordings: dict[str, str]) -> None:
    # (the reference takes seconds per file; one is enough next to the recompression check)
    text = recordings["wave.json.lz"].strip()
    assert decompress_from_base64(text) == REF.decompressFromBase64(text)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_strings_are_identical_to_the_reference(seed: int) -> None:
    for text in _random_strings(seed, 60):
        if max(text) > "\uffff":  # the reference truncates non-BMP: compare with JS's view
            js_text = _code_units(text)
            assert compress_to_base64(text) == REF.compressToBase64(js_text)
            continue
        for ours, ref in PAIRS:
            assert ours(text) == ref(text), (ours.__name__, text[:50])
        b64 = compress_to_base64(text)
        if len(text) <= 1000:  # the reference decoder is slow
            assert decompress_from_base64(b64) == REF.decompressFromBase64(b64) == text
            uri = compress_to_encoded_uri_component(text)
            assert decompress_from_encoded_uri_component(uri) == text
            assert REF.decompressFromEncodedURIComponent(uri) == text
            assert REF.decompress(compress(text)) == text


@pytest.mark.parametrize("seed", [3, 4])
def test_random_strings_round_trip(seed: int) -> None:
    for text in _random_strings(seed, 60):
        for comp, decomp in ROUND_TRIPS:
            assert decomp(comp(text)) == text, (comp.__name__, text[:50])


def test_empty_and_none() -> None:
    assert compress_to_base64("") == REF.compressToBase64("") == "Q==="
    for ours, ref in PAIRS:
        assert ours("") == ref("")
        assert ours(None) == ref(None) == ""
    for comp, decomp in ROUND_TRIPS:
        assert decomp(comp("")) == ""
        assert decomp(None) == ""
        with pytest.raises(LZStringError, match="empty input"):
            decomp("")  # the reference returns None


def test_non_bmp_characters_follow_javascript() -> None:
    text = "grin \U0001f600, thumbs \U0001f44d\U0001f44d, plain \u00e9"
    # lz-string on the UTF-16 code units (what JS does); the PyPI port keeps only the
    # low 16 bits of each non-BMP character and cannot give them back
    assert compress_to_base64(text) == REF.compressToBase64(_code_units(text))
    assert REF.decompressFromBase64(REF.compressToBase64(text)) != text
    assert decompress_from_base64(compress_to_base64(text)) == text
    # the JS encoding of the pair decodes to the one character
    assert decompress_from_base64(REF.compressToBase64("\ud83d\ude00")) == "\U0001f600"
    assert len(compress(text)) == len(REF.compress(_code_units(text)))


def test_lone_surrogates_round_trip() -> None:
    text = "a\ud800b\udfffc\udc00\ud800"  # none of them a high+low pair
    for ours, ref in PAIRS:
        assert ours(text) == ref(text)
    for comp, decomp in ROUND_TRIPS:
        assert decomp(comp(text)) == text


def test_large_json_document() -> None:
    rng = np.random.default_rng(7)
    frames = [
        {
            "id": 1000 + k,
            "timestamp": 12630006689 + 9000 * k,
            "palmPosition": [float(f"{v:.6g}") for v in rng.normal(0, 100, 3)],
            "direction": [float(f"{v:.6g}") for v in rng.normal(0, 1, 3)],
            "type": "right",
        }
        for k in range(7000)
    ]
    text = json.dumps({"metadata": {"formatVersion": 1}, "frames": frames})
    assert 0.9e6 < len(text) < 1.3e6
    b64 = compress_to_base64(text)
    assert b64 == REF.compressToBase64(text)
    assert len(b64) < len(text) / 2
    assert decompress_from_base64(b64) == text


def test_repetitive_input_with_long_matches() -> None:
    for text in ["a" * 20000, "abc" * 7000, "x" + "ab" * 5000 + "y" * 3000]:
        assert compress_to_base64(text) == REF.compressToBase64(text)
        assert decompress_from_base64(compress_to_base64(text)) == text


def test_accepts_bytes_and_surrounding_whitespace() -> None:
    b64 = compress_to_base64("hello, world")
    assert decompress_from_base64(f"  {b64}\r\n") == "hello, world"
    assert decompress_from_base64(b64.encode("ascii") + b"\n") == "hello, world"
    assert decompress_from_base64(b64.rstrip("=")) == "hello, world"  # padding optional
    uri = compress_to_encoded_uri_component("a+b c")
    assert decompress_from_encoded_uri_component(uri.replace("+", " ")) == "a+b c"
    with pytest.raises(TypeError, match="expected str or bytes"):
        decompress_from_base64(12)  # type: ignore[arg-type]


GOOD = compress_to_base64('{"frames":[1,2,3],"metadata":{"title":"LZ test"}}' * 20)


@pytest.mark.parametrize(
    ("data", "match"),
    [
        ("abc$def", r"character '\$' at 3 is outside the base64 alphabet"),
        (GOOD[:10] + "\u00e9" + GOOD[10:], "outside the base64 alphabet"),
        (GOOD[:10] + "=" + GOOD[11:], "character '=' at 10 is padding inside the data"),
        (GOOD.rstrip("=") + "====", "4 padding characters"),
        (GOOD[: len(GOOD) // 2], "ends inside a code"),
        (GOOD.rstrip("=") + "AAAA", "characters of data after the end marker"),
        (GOOD.rstrip("=") + "QUJD", "after the end marker"),
        (GOOD.rstrip("=") + "/", "non-zero bits after the end marker"),
        ("/" + GOOD[1:], "first code is 3"),
        ("   ", "empty input"),
    ],
)
def test_corrupt_base64_is_an_error(data: str, match: str) -> None:
    with pytest.raises(LZStringError, match=match) as info:
        decompress_from_base64(data)
    assert isinstance(info.value, ArmcapError) and isinstance(info.value, ValueError)


def test_unknown_code_is_an_error() -> None:
    # stream order: 2-bit flag 0 (8-bit literal), 'a' least significant bit first, then a
    # 3-bit code 7, which cannot exist yet (the dictionary holds codes 0-3)
    stream = "00" + "".join(str((ord("a") >> k) & 1) for k in range(8)) + "111"
    stream += "0" * (-len(stream) % 6)
    alphabet = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/"
    data = "".join(alphabet[int(stream[k : k + 6], 2)] for k in range(0, len(stream), 6))
    with pytest.raises(LZStringError, match="code 7 is not in the dictionary") as info:
        decompress_from_base64(data)
    assert info.value.position == 2


def test_corrupt_utf16_is_an_error() -> None:
    good = compress_to_utf16("hello hello hello")
    with pytest.raises(LZStringError, match="outside U\\+0020..U\\+801F"):
        decompress_from_utf16(good[:3] + "\x05" + good[4:])
    with pytest.raises(LZStringError, match="ends inside a code"):
        decompress_from_utf16(good[:2])


def test_random_corruption_raises_or_decodes_never_anything_else() -> None:
    rng = random.Random(11)
    text = json.dumps({"k": [rng.random() for _ in range(200)]})
    good = compress_to_base64(text)
    alphabet = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/"
    n_errors = 0
    for _ in range(300):
        pos = rng.randrange(len(good.rstrip("=")))
        bad = good[:pos] + rng.choice(alphabet.replace(good[pos], "")) + good[pos + 1 :]
        try:
            out = decompress_from_base64(bad)
        except LZStringError:
            n_errors += 1
        else:
            assert isinstance(out, str)
    assert n_errors > 30  # about a fifth of them are detectable (the others decode)
