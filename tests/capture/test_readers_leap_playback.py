"""LeapPlaybackReader and LeapJsonlReader on the real leapjs-playback files and edited copies."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import lzstring
import numpy as np
import pytest
from armcap.capture import (
    LeapJsonlReader,
    LeapPlaybackReader,
    SkippedFramesWarning,
    unpack_frame,
)
from armcap.capture._lzstring import decompress_from_base64
from armcap.configs import RecordingFormatError

REAL = {
    # name: (frames, format version, packed, rate Hz, confidence range)
    "waiting-short.json.lz": (118, 0.1, False, 110.0, (0.69, 1.0)),
    "wave.json.lz": (111, 0.1, False, 115.0, (0.44, 0.74)),
    "pinch-57fps.json.lz": (133, 2.0, True, 57.0, (0.93, 1.0)),
}


def _doc(path: Path) -> dict[str, Any]:
    doc: dict[str, Any] = json.loads(decompress_from_base64(path.read_text()))
    return doc


@pytest.mark.parametrize("name", ["wave.json.lz", "pinch-57fps.json.lz"])
def test_fast_lz_decoder_matches_pypi_lzstring(data_dir: Path, name: str) -> None:
    text = (data_dir / "leap-playback" / name).read_text()
    assert decompress_from_base64(text) == lzstring.LZString().decompressFromBase64(text.strip())


def test_fast_lz_decoder_round_trips_and_rejects_garbage() -> None:
    for text in ["", "a", "héllo wörld ∑ " * 50, json.dumps({"k": list(range(300))})]:
        assert decompress_from_base64(lzstring.LZString().compressToBase64(text)) == text
    with pytest.raises(ValueError, match="outside the base64 alphabet"):
        decompress_from_base64("abc$def")
    with pytest.raises(ValueError, match="not a valid LZ-string stream"):
        decompress_from_base64(lzstring.LZString().compressToBase64("x" * 500)[:-6])


@pytest.mark.parametrize("name", sorted(REAL))
def test_real_recordings(data_dir: Path, name: str) -> None:
    n, version, packed, rate_hz, (c_lo, c_hi) = REAL[name]
    with LeapPlaybackReader(data_dir / "leap-playback" / name) as reader:
        frames = list(reader.frames())
        assert reader.compressed and reader.packed is packed
        assert reader.format_version == version
        assert len(frames) == n == reader.report.n_frames and reader.report.n_skipped == 0
        assert reader.measured_rate_hz == pytest.approx(rate_hz, rel=0.05)
    ids = [f.frame_id for f in frames]
    times = np.array([f.device_time_ns for f in frames])
    assert np.all(np.diff(ids) > 0) and np.all(np.diff(times) > 0)
    assert all(f.host_time_ns is None for f in frames)
    hands = [h for f in frames for h in f.hands]
    assert len(hands) == n and {h.side for h in hands} == {"right"}
    palms = np.array([h.palm_position_m for h in hands])
    assert np.all((np.linalg.norm(palms, axis=1) > 0.02) & (np.linalg.norm(palms, axis=1) < 0.6))
    assert palms[:, 1].min() > 0.0  # above the device
    conf = np.array([h.confidence for h in hands])
    assert c_lo - 0.01 <= conf.min() and conf.max() <= c_hi + 0.01
    np.testing.assert_allclose([np.linalg.norm(h.direction) for h in hands], 1.0, atol=1e-3)
    tips = np.array([h.finger_tips_m for h in hands])
    assert np.isfinite(tips).all()
    assert np.all(np.linalg.norm(tips - palms[:, None], axis=2) < 0.15)  # fingertips near the palm
    joints = np.array([h.finger_joints_m for h in hands])
    if packed:  # carp and btip present; the thumb metacarpal has zero length
        assert np.isfinite(joints).all()
        np.testing.assert_allclose(joints[:, 0, 0], joints[:, 0, 1])
    else:  # v2 plain frames: mcp, pip, dip only
        assert np.isnan(joints[:, :, [0, 4]]).all() and np.isfinite(joints[:, :, 1:4]).all()


def test_metadata_is_exposed_not_trusted(data_dir: Path) -> None:
    reader = LeapPlaybackReader(data_dir / "leap-playback" / "pinch-57fps.json.lz")
    assert reader.metadata["frameRate"] == "56"  # a string, and not the measured rate
    assert reader.measured_rate_hz == pytest.approx(57.6, abs=0.5)
    with pytest.raises(TypeError):
        reader.metadata["frames"] = 1  # type: ignore[index]


def test_packed_frame_matches_raw_arrays(data_dir: Path) -> None:
    path = data_dir / "leap-playback" / "pinch-57fps.json.lz"
    raw = _doc(path)["frames"]
    obj = unpack_frame(raw[0], raw[1])
    assert obj["id"] == raw[1][0] and obj["interactionBox"]["size"] == [235.247, 235.247, 147.751]
    assert [p["id"] for p in obj["pointables"]] == [870, 871, 872, 873, 874]
    frame = next(iter(LeapPlaybackReader(path).frames()))
    assert frame.device_time_ns == raw[1][1] * 1000
    # finger type from id = handId*10 + type: index finger (871) tip
    np.testing.assert_allclose(frame.hands[0].finger_tips_m[1], np.array(raw[1][3][1][5]) / 1e3)


def test_plain_json_reads_like_lz(data_dir: Path, tmp_path: Path) -> None:
    src = data_dir / "leap-playback" / "wave.json.lz"
    plain = tmp_path / "wave.json"
    plain.write_text(json.dumps(_doc(src)))
    a = list(LeapPlaybackReader(src).frames())
    reader = LeapPlaybackReader(plain)
    b = list(reader.frames())
    assert not reader.compressed and len(a) == len(b) == 111
    np.testing.assert_array_equal(a[50].hands[0].finger_joints_m, b[50].hands[0].finger_joints_m)


def test_malformed_frames_are_skipped_and_reported(data_dir: Path, tmp_path: Path) -> None:
    doc = _doc(data_dir / "leap-playback" / "pinch-57fps.json.lz")
    doc["frames"][6] = [1, 2]  # frame 5 after the key structure: wrong shape
    doc["frames"][11][2][0][4] = "nowhere"  # frame 10: palmPosition is a string
    path = tmp_path / "damaged.json"
    path.write_text(json.dumps(doc))
    reader = LeapPlaybackReader(path)
    with pytest.warns(SkippedFramesWarning, match=r"damaged\.json: skipped 2"):
        frames = list(reader.frames())
    assert len(frames) == 131
    assert "frame 5: does not unpack" in reader.report.problems[0]
    assert "frame 10: Leap frame field 'hands[0].palmPosition'" in reader.report.problems[1]


@pytest.mark.parametrize(
    ("content", "found"),
    [
        (b"", "an empty file"),
        (b"\x00\x01garbage\xff", "garbage"),
        (b"N4IgLgpgzglg9gOwFwEYAMAaEVwEMBGANgN4B0AvgLpA", "LZ-string data"),
        (b'{"metadata": {}, "frames": 3}', "'frames' of type int, not a list"),
        (b'{"metadata": {}, "hands": []}', "keys ['hands', 'metadata']"),
    ],
)
def test_not_a_playback_file(tmp_path: Path, content: bytes, found: str) -> None:
    path = tmp_path / "x.json.lz"
    path.write_bytes(content)
    with pytest.raises(RecordingFormatError, match=r"x\.json\.lz: not a leapjs-playback") as info:
        LeapPlaybackReader(path)
    assert found in info.value.found


def test_corrupt_lz_bytes_are_an_error(data_dir: Path, tmp_path: Path) -> None:
    text = (data_dir / "leap-playback" / "wave.json.lz").read_bytes()
    path = tmp_path / "corrupt.json.lz"
    path.write_bytes(text[:5000] + b"AAAA" + text[5004:])
    with pytest.raises(RecordingFormatError, match="corrupt.json.lz: not a leapjs-playback"):
        LeapPlaybackReader(path)


def _jsonl_lines(data_dir: Path) -> list[str]:
    frames = _doc(data_dir / "leap-playback" / "waiting-short.json.lz")["frames"]
    lines = [json.dumps({"serviceVersion": "2.3.1+33747", "version": 6})]
    for i, f in enumerate(frames):
        lines.append(json.dumps({**f, "armcap_host_time_ns": 1_000_000_000 + i * 9_000_000}))
    return lines


def test_jsonl_reader_with_host_times(data_dir: Path, tmp_path: Path) -> None:
    path = tmp_path / "live.jsonl"
    path.write_text("\n".join(_jsonl_lines(data_dir)) + "\n")
    reader = LeapJsonlReader(path)
    frames = list(reader.frames())
    assert len(frames) == 118 and reader.n_other_messages == 1 and reader.report.n_skipped == 0
    assert frames[3].host_time_ns == 1_027_000_000
    lz = list(LeapPlaybackReader(data_dir / "leap-playback" / "waiting-short.json.lz").frames())
    assert [f.device_time_ns for f in frames] == [f.device_time_ns for f in lz]
    assert reader.report.rate_hz == pytest.approx(110.9, abs=1.0)


def test_jsonl_damaged_lines(data_dir: Path, tmp_path: Path) -> None:
    lines = _jsonl_lines(data_dir)
    lines[5] = "\x00garbage"
    lines[9] = json.dumps({"hello": 1})
    lines[12] = lines[12].replace('"type": "right"', '"type": "middle"')
    path = tmp_path / "damaged.jsonl"
    text = "\n".join(lines)
    path.write_text(text[: len(text) - 30])  # truncated last line, no newline
    reader = LeapJsonlReader(path)
    with pytest.warns(SkippedFramesWarning, match="skipped 4"):
        frames = list(reader.frames())
    assert len(frames) == 118 - 4
    problems = reader.report.problems
    assert "line 6: not JSON" in problems[0]
    assert "line 10: an object without 'id' and 'timestamp'" in problems[1]
    assert "line 13: Leap frame field 'hands[0].type'" in problems[2]
    assert f"line {len(lines)}: not JSON" in problems[3]


def test_jsonl_wrong_format(tmp_path: Path) -> None:
    path = tmp_path / "x.jsonl"
    path.write_text('{"a": 1}\n')
    with pytest.raises(RecordingFormatError, match=r"x\.jsonl: not a Leap JSON-lines file"):
        LeapJsonlReader(path)
