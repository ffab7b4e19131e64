"""open_source sniffing, and the FrameSource protocol checked over every reader."""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path

import pytest
from armcap.capture import (
    AzureKinectJsonReader,
    FrameSource,
    KinectCsvReader,
    KinectFrame,
    LeapFrame,
    LeapJsonlReader,
    LeapPlaybackReader,
    NtuSkeletonReader,
    ReaderClosedError,
    RecordingReader,
    open_source,
    sniff_format,
    write_leap_jsonl,
)
from armcap.capture._lzstring import decompress_from_base64
from armcap.configs import CaptureConfig, RecordingFormatError


def _jsonl(data_dir: Path, tmp_path: Path) -> Path:
    path = tmp_path / "wave.jsonl"
    frames = LeapPlaybackReader(data_dir / "leap-playback" / "wave.json.lz").frames()
    write_leap_jsonl(path, frames)
    return path


def _plain_json(data_dir: Path, tmp_path: Path) -> Path:
    path = tmp_path / "pinch.json"
    text = (data_dir / "leap-playback" / "pinch-57fps.json.lz").read_text()
    path.write_text(decompress_from_base64(text))
    return path


SOURCES: dict[str, tuple[Callable[[Path, Path], Path], type]] = {
    "kinect-csv": (lambda d, t: d / "kinect-csv" / "Ges01_wavehand.csv", KinectCsvReader),
    "ntu": (lambda d, t: d / "ntu" / "S001C001P001R001A023.skeleton", NtuSkeletonReader),
    "azure": (lambda d, t: d / "azure" / "wave_offline_processor.json", AzureKinectJsonReader),
    "leap-lz": (lambda d, t: d / "leap-playback" / "waiting-short.json.lz", LeapPlaybackReader),
    "leap-packed": (lambda d, t: d / "leap-playback" / "pinch-57fps.json.lz", LeapPlaybackReader),
    "leap-plain-json": (_plain_json, LeapPlaybackReader),
    "leap-jsonl": (_jsonl, LeapJsonlReader),
}


@pytest.fixture(params=sorted(SOURCES))
def source(request: pytest.FixtureRequest, data_dir: Path, tmp_path: Path) -> tuple[Path, type]:
    make, cls = SOURCES[request.param]
    return make(data_dir, tmp_path), cls


def test_open_source_picks_the_reader(source: tuple[Path, type]) -> None:
    path, cls = source
    reader = open_source(path)
    assert type(reader) is cls
    assert isinstance(reader, FrameSource)
    assert reader.name == str(path)


def test_frames_in_time_order_with_the_right_records(source: tuple[Path, type]) -> None:
    path, cls = source
    with open_source(path) as reader:
        frames = list(reader.frames())
    assert len(frames) >= 8
    record = KinectFrame if reader.device == "kinect" else LeapFrame
    assert all(type(f) is record for f in frames)
    times = [f.device_time_ns for f in frames]
    assert all(b > a for a, b in zip(times, times[1:], strict=False))


def test_start_and_end_filter(source: tuple[Path, type]) -> None:
    path, _ = source
    reader = open_source(path)
    frames = list(reader.frames())
    t1, t2 = frames[2].device_time_ns, frames[-3].device_time_ns
    window = list(reader.frames(start_ns=t1, end_ns=t2))
    assert [f.device_time_ns for f in window] == [
        f.device_time_ns for f in frames if t1 <= f.device_time_ns < t2
    ]
    assert window[0].device_time_ns == t1 and len(window) == len(frames) - 5
    assert list(reader.frames(start_ns=frames[-1].device_time_ns + 1)) == []
    assert reader.report.n_frames == len(frames)  # a filtered pass still counts everything


def test_context_manager_closes(source: tuple[Path, type]) -> None:
    path, _ = source
    with open_source(path) as reader:
        next(iter(reader.frames()))
        assert not reader.closed
    assert reader.closed
    with pytest.raises(ReaderClosedError, match="reader is closed"):
        reader.frames()


@pytest.mark.parametrize(
    ("src", "fake_name", "cls"),
    [
        ("kinect-csv/joints.csv", "joints.json.lz", KinectCsvReader),
        ("leap-playback/wave.json.lz", "wave.csv", LeapPlaybackReader),
        ("ntu/S001C001P001R001A023.skeleton", "body.csv", NtuSkeletonReader),
        ("azure/wave_offline_processor.json", "session.jsonl", AzureKinectJsonReader),
    ],
)
def test_misleading_extension(
    data_dir: Path, tmp_path: Path, src: str, fake_name: str, cls: type
) -> None:
    path = tmp_path / fake_name
    shutil.copy(data_dir / src, path)
    assert type(open_source(path)) is cls


@pytest.mark.parametrize(
    "content",
    [b"", b"\x89PNG\r\n\x1a\n\x00\x00\x00", b"just some text\n", b'{"a": 1}', b"1,2,3\n"],
)
def test_unknown_content_raises(tmp_path: Path, content: bytes) -> None:
    path = tmp_path / "mystery.csv"
    path.write_bytes(content)
    with pytest.raises(
        RecordingFormatError, match=r"mystery\.csv: not a known recording format"
    ) as info:
        open_source(path)
    assert "KinectReader CSV" in info.value.expected and "leapjs-playback" in info.value.expected
    assert info.value.found


def test_device_requirement(data_dir: Path) -> None:
    path = data_dir / "kinect-csv" / "joints.csv"
    assert open_source(path, device="kinect").device == "kinect"
    with pytest.raises(RecordingFormatError, match="expected a leap recording, found a kinect"):
        open_source(path, device="leap")
    with pytest.raises(ValueError, match="device"):
        open_source(path, device="camera")


def test_config_reaches_ntu_reader(data_dir: Path) -> None:
    reader = open_source(
        data_dir / "ntu" / "S001C001P001R001A023.skeleton", config=CaptureConfig(ntu_rate_hz=15.0)
    )
    assert isinstance(reader, NtuSkeletonReader) and reader.rate_hz == 15.0


def test_sniff_edge_cases(tmp_path: Path) -> None:
    assert sniff_format(b"3\r\n0\r\n0\r\n0\r\n") == "ntu"
    assert sniff_format(b'{"serviceVersion": "2.3.1", "version": 6}\n{"id": 1}') == "leap-jsonl"
    assert sniff_format(b'{\n    "bone_list": [\n') == "azure"
    assert sniff_format(json.dumps({"metadata": {}, "frames": []}).encode()) == "leap-playback"
    assert sniff_format(b"\x00\x00\x00") is None


def test_every_reader_is_a_recording_reader() -> None:
    assert all(issubclass(cls, RecordingReader) for _, cls in SOURCES.values())
