"""NtuSkeletonReader on the fixture written here (no real NTU sample) and edited copies."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest
from armcap.capture import KinectCsvReader, NtuSkeletonReader, SkippedFramesWarning
from armcap.configs import CaptureConfig, RecordingFormatError

BODY_A = 72057594037944738
BODY_B = 72057594037944757
NO_ORIENTATION = [3, 15, 19, 21, 22, 23, 24]


@pytest.fixture
def ntu_path(data_dir: Path) -> Path:
    return data_dir / "ntu" / "S001C001P001R001A023.skeleton"


def _lines(path: Path) -> list[bytes]:
    return path.read_bytes().split(b"\r\n")[:-1]


def _write(path: Path, lines: list[bytes]) -> Path:
    path.write_bytes(b"\r\n".join(lines) + b"\r\n")
    return path


def test_fixture_values_times_and_body_choice(
    ntu_path: Path, data_dir: Path, caplog: pytest.LogCaptureFixture
) -> None:
    with caplog.at_level(logging.INFO, logger="armcap.capture._ntu"):
        reader = NtuSkeletonReader(ntu_path)
    assert reader.body_ids == (BODY_A, BODY_B)
    assert reader.body_id == BODY_A and "most Tracked joints" in reader.body_choice
    assert str(BODY_A) in caplog.text  # the choice is said, not silent
    frames = list(reader.frames())
    assert len(frames) == 12 == reader.report.n_frames and reader.report.n_skipped == 0
    assert [f.device_time_ns for f in frames] == [round(i * 1e9 / 30) for i in range(12)]
    assert reader.report.rate_hz == pytest.approx(30.0)
    body = frames[0].bodies[0]
    assert body.body_id == BODY_A
    # positions are the first CSV frame shifted by (0.7, 0.4, 0.9) m (see regenerate.py)
    csv = next(iter(KinectCsvReader(data_dir / "kinect-csv" / "Ges01_wavehand.csv").frames()))
    np.testing.assert_allclose(
        body.positions_m, csv.bodies[0].positions_m + [0.7, 0.4, 0.9], atol=1e-6
    )
    assert body.positions_m[:, 2].min() > 0.3 and body.positions_m[:, 2].max() < 5.0
    # W-first quaternions; all-zero ones are NaN rows
    quat = body.orientations_wxyz
    assert quat is not None
    assert np.isnan(quat[NO_ORIENTATION]).all()
    others = np.delete(quat, NO_ORIENTATION, axis=0)
    np.testing.assert_allclose(np.linalg.norm(others, axis=1), 1.0, atol=1e-6)
    assert others[0, 0] == pytest.approx(-0.2218947)


def test_body_by_tracking_id_and_rate(ntu_path: Path) -> None:
    reader = NtuSkeletonReader(ntu_path, body_id=BODY_B, rate_hz=15.0)
    frames = list(reader.frames())
    assert [len(f.bodies) for f in frames] == [0] * 6 + [1] * 6
    assert frames[6].bodies[0].body_id == BODY_B
    assert frames[11].device_time_ns == round(11 * 1e9 / 15)
    assert set(np.unique(frames[6].bodies[0].tracking_state)) == {1, 2}
    assert NtuSkeletonReader(ntu_path, config=CaptureConfig(ntu_rate_hz=10.0)).rate_hz == 10.0


def test_unknown_body_id_is_an_error(ntu_path: Path) -> None:
    with pytest.raises(RecordingFormatError, match=r"no body with tracking id 5; ids in the file"):
        NtuSkeletonReader(ntu_path, body_id=5)


def test_zero_body_frame_and_not_tracked_joint(ntu_path: Path, tmp_path: Path) -> None:
    lines = _lines(ntu_path)
    # frame 1 (0-based lines 29..56: count, body info, "25", 25 joints) loses its body
    assert lines[29] == b"1" and lines[31] == b"25"
    lines[29:57] = [b"0"]
    # joint 10 (WristRight) of frame 0 becomes NotTracked with zero coordinates
    fields = lines[4 + 10].split(b" ")
    lines[4 + 10] = b" ".join([b"0"] * 11 + [b"0"])
    assert len(fields) == 12
    reader = NtuSkeletonReader(_write(tmp_path / "edited.skeleton", lines))
    frames = list(reader.frames())
    assert len(frames) == 12 and reader.report.n_skipped == 0
    assert frames[1].bodies == ()
    assert frames[1].device_time_ns == round(1e9 / 30)
    wrist = frames[0].bodies[0]
    assert wrist.tracking_state[10] == 0
    assert wrist.orientations_wxyz is not None
    assert np.isnan(wrist.positions_m[10]).all() and np.isnan(wrist.orientations_wxyz[10]).all()


def test_file_of_only_empty_frames(tmp_path: Path) -> None:
    reader = NtuSkeletonReader(_write(tmp_path / "empty.skeleton", [b"3", b"0", b"0", b"0"]))
    assert reader.body_id is None and "no bodies" in reader.body_choice
    assert [len(f.bodies) for f in reader.frames()] == [0, 0, 0]


def test_malformed_frame_is_skipped_and_reader_resyncs(ntu_path: Path, tmp_path: Path) -> None:
    lines = _lines(ntu_path)
    lines[4 + 30] = b"0.1 0.2 nonsense"  # frame 1, joint 2: 3 tokens instead of 12
    reader = NtuSkeletonReader(_write(tmp_path / "bad_joint.skeleton", lines))
    with pytest.warns(SkippedFramesWarning, match="skipped 1 malformed"):
        frames = list(reader.frames())
    assert len(frames) == 11
    assert "frame 1: line 35: joint 2: expected 12 fields, found 3" in reader.report.problems[0]
    # the frames after the damage keep their own time stamps
    assert frames[1].device_time_ns == round(2e9 / 30)


def test_truncated_file_is_reported(ntu_path: Path, tmp_path: Path) -> None:
    raw = ntu_path.read_bytes()
    path = tmp_path / "truncated.skeleton"
    path.write_bytes(raw[: len(raw) - 40])  # cuts the last joint line
    reader = NtuSkeletonReader(path)
    with pytest.warns(SkippedFramesWarning):
        frames = list(reader.frames())
    assert len(frames) == 11
    assert reader.report.n_skipped == 1
    last = raw.count(b"\r\n")
    assert f"frame 11: line {last}: joint 24: expected 12 fields" in reader.report.problems[0]


@pytest.mark.parametrize("content", [b"", b"hello\r\n", b"12\r\nabc\r\n", b"\x00\x01\x02"])
def test_not_ntu_raises(tmp_path: Path, content: bytes) -> None:
    path = tmp_path / "x.skeleton"
    path.write_bytes(content)
    with pytest.raises(RecordingFormatError, match=r"x\.skeleton: not an NTU RGB\+D \.skeleton"):
        NtuSkeletonReader(path)
