"""KinectCsvReader on the real LabanotationSuite files and on edited copies."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import numpy.typing as npt
import pytest
from armcap.capture import KINECT_JOINT_NAMES, KinectCsvReader, KinectFrame, SkippedFramesWarning
from armcap.configs import RecordingFormatError


def _read(path: Path) -> list[KinectFrame]:
    with KinectCsvReader(path) as reader:
        return list(reader.frames())


def _stack(
    frames: list[KinectFrame],
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.uint8]]:
    positions = np.array([f.bodies[0].positions_m for f in frames])
    states = np.array([f.bodies[0].tracking_state for f in frames])
    return positions, states


@pytest.mark.parametrize(
    ("name", "n_frames", "n_inferred"), [("Ges01_wavehand.csv", 154, 13), ("joints.csv", 371, 2951)]
)
def test_real_file_counts_and_si_values(
    data_dir: Path, name: str, n_frames: int, n_inferred: int
) -> None:
    reader = KinectCsvReader(data_dir / "kinect-csv" / name)
    frames = list(reader.frames())
    assert len(frames) == n_frames == reader.report.n_frames
    assert reader.report.n_skipped == 0 and reader.report.problems == ()
    positions, states = _stack(frames)
    assert positions.shape == (n_frames, 25, 3)
    assert int(np.count_nonzero(states == 1)) == n_inferred
    assert int(np.count_nonzero(states == 0)) == 0
    tracked_z = positions[states == 2][:, 2]
    assert tracked_z.min() > 0.3 and tracked_z.max() < 5.0
    # facing the sensor, the subject's right shoulder is at +X (formats.md §1)
    right = positions[:, KINECT_JOINT_NAMES.index("ShoulderRight"), 0]
    left = positions[:, KINECT_JOINT_NAMES.index("ShoulderLeft"), 0]
    assert np.all(right > left)
    assert all(f.host_time_ns is None and len(f.bodies) == 1 for f in frames)
    assert [f.frame_index for f in frames] == list(range(n_frames))


def test_inferred_joints_can_be_implausible(data_dir: Path) -> None:
    """A real quirk: joints.csv has Inferred feet behind the sensor plane (z < 0)."""
    positions, states = _stack(_read(data_dir / "kinect-csv" / "joints.csv"))
    behind = positions[:, :, 2] < 0.3
    assert behind.any()
    assert np.all(states[behind] == 1)


def test_time_stamps_rate_and_dropped_frame(data_dir: Path) -> None:
    reader = KinectCsvReader(data_dir / "kinect-csv" / "Ges01_wavehand.csv")
    frames = list(reader.frames())
    first_ticks = int((data_dir / "kinect-csv" / "Ges01_wavehand.csv").read_text().split(",")[0])
    assert frames[0].device_time_ns == first_ticks * 100
    gaps_ms = np.diff([f.device_time_ns for f in frames]) / 1e6
    assert np.all(gaps_ms > 0)
    assert reader.report.rate_hz == pytest.approx(30.0, rel=0.02)
    assert reader.report.max_gap_ns is not None
    assert reader.report.max_gap_ns / 1e6 == pytest.approx(67.0, abs=1.0)
    assert np.count_nonzero(gaps_ms > 50) >= 1  # the dropped frame
    assert (frames[-1].device_time_ns - frames[0].device_time_ns) / 1e9 == pytest.approx(
        5.17, abs=0.02
    )


def test_crlf_copy_reads_the_same(data_dir: Path, tmp_path: Path) -> None:
    src = data_dir / "kinect-csv" / "Ges01_wavehand.csv"
    crlf = tmp_path / "crlf.csv"
    crlf.write_bytes(src.read_bytes().replace(b"\n", b"\r\n"))
    a, b = _stack(_read(src)), _stack(_read(crlf))
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])


def test_not_tracked_joints_become_nan(data_dir: Path, tmp_path: Path) -> None:
    lines = (data_dir / "kinect-csv" / "Ges01_wavehand.csv").read_text().splitlines(keepends=True)
    fields = lines[3].split(",")
    wrist = KINECT_JOINT_NAMES.index("WristRight")
    fields[1 + 4 * wrist : 5 + 4 * wrist] = ["0", "0", "0", "0"]
    lines[3] = ",".join(fields)
    edited = tmp_path / "not_tracked.csv"
    edited.write_text("".join(lines))
    positions, states = _stack(_read(edited))
    assert states[3, wrist] == 0
    assert np.isnan(positions[3, wrist]).all()
    assert np.isfinite(positions[3, :wrist]).all() and np.isfinite(positions[2]).all()


def test_truncated_and_garbage_lines_are_skipped_and_reported(
    data_dir: Path, tmp_path: Path
) -> None:
    raw = (data_dir / "kinect-csv" / "joints.csv").read_bytes()
    lines = raw.split(b"\n")[:-1]
    lines[10] = b"\xff\xfe\x00garbage\x81"
    lines[20] = lines[20].replace(b",2,", b",7,", 1)
    edited = tmp_path / "damaged.csv"
    edited.write_bytes(b"\n".join(lines) + b"\n" + lines[-1][: len(lines[-1]) // 2])
    reader = KinectCsvReader(edited)
    with pytest.warns(SkippedFramesWarning, match=r"damaged\.csv: skipped 3 malformed"):
        frames = list(reader.frames())
    assert len(frames) == 371 - 2
    report = reader.report
    assert report.n_skipped == 3 and report.n_frames == 369
    assert "line 11: not ASCII text" in report.problems[0]
    assert "line 21: joint" in report.problems[1] and "'7'" in report.problems[1]
    assert "line 372: expected 101 fields" in report.problems[2]
    # warned once per reader, not once per pass
    assert len(list(reader.frames())) == 369


def test_time_going_backwards_is_skipped(data_dir: Path, tmp_path: Path) -> None:
    lines = (data_dir / "kinect-csv" / "Ges01_wavehand.csv").read_text().splitlines(keepends=True)
    lines[5], lines[6] = lines[6], lines[5]
    edited = tmp_path / "swapped.csv"
    edited.write_text("".join(lines))
    reader = KinectCsvReader(edited)
    with pytest.warns(SkippedFramesWarning):
        times = [f.device_time_ns for f in reader.frames()]
    assert len(times) == 153 and np.all(np.diff(times) > 0)
    assert "is not after the previous" in reader.report.problems[0]


@pytest.mark.parametrize(
    ("content", "found"),
    [
        (b"", "an empty file"),
        (b"hello,world\n", "hello,world"),
        (b"\x89PNG\r\n\x1a\n\x00\x00", "PNG"),
        (b"1,2,3,4,5,\n", "1,2,3,4,5"),
    ],
)
def test_wrong_format_raises(tmp_path: Path, content: bytes, found: str) -> None:
    path = tmp_path / "bad.csv"
    path.write_bytes(content)
    with pytest.raises(RecordingFormatError, match=r"bad\.csv: not a KinectReader CSV") as info:
        KinectCsvReader(path)
    assert "101 comma-separated numbers" in info.value.expected
    assert found in info.value.found
    assert info.value.path == str(path)
