"""validate_dataset / armcap dataset validate: good, corrupt, truncated, foreign and bad files."""

from __future__ import annotations

import json
from collections.abc import Callable, Container, Mapping
from pathlib import Path

import pytest
from armcap._cli import main
from armcap.datasets import (
    TOPIC_KINECT_FRAMES,
    TOPIC_LEAP_FRAMES,
    TOPIC_TCP,
    DatasetWriter,
    Issue,
    KinectFrame,
    LeapFrame,
    SegmentRecord,
    Tcp,
    ValidationReport,
    session_metadata,
    validate_dataset,
    write_segments,
)

T0 = 5_000_000_000
DT = 33_333_333


def _tcp_file(
    path: Path,
    *,
    n: int = 200,
    skip: Container[int] = (),
    nan_every: int = 0,
    times: list[int] | None = None,
    metadata: Mapping[str, str] | None = None,
) -> Path:
    with DatasetWriter(path, metadata=metadata or session_metadata(subject="s"), fsync=False) as w:
        stamps = times or [T0 + i * DT for i in range(n) if i not in skip]
        for i, t in enumerate(stamps):
            pos = [float("nan")] * 3 if nan_every and i % nan_every == 0 else [0.1, 0.2, 0.3]
            w.write(
                TOPIC_TCP, Tcp(time_ns=t, position_m=pos, quat_wxyz=[1, 0, 0, 0]), log_time_ns=t
            )
    return path


def _issues(report: ValidationReport, check: str) -> list[Issue]:
    return [i for i in report.issues if i.check == check]


def test_clean_file_is_valid_with_measured_rates(tmp_path: Path) -> None:
    report = validate_dataset(_tcp_file(tmp_path / "a.mcap"))
    assert report.ok() and not report.corrupt
    stats = report.topics[TOPIC_TCP]
    assert stats.messages == 200 and stats.rate_hz == pytest.approx(30.0, rel=1e-6)
    assert stats.gaps == 0 and stats.nan_fraction == 0.0


def test_gaps_and_nan_are_warnings_strict_fails(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _tcp_file(tmp_path / "a.mcap", skip=range(50, 60), nan_every=1)
    report = validate_dataset(path)
    (gap,) = _issues(report, "gaps")
    assert "'/derived/tcp': 1 gaps" in gap.message and "longest 0.367 s" in gap.message
    assert _issues(report, "nan")[0].level == "warning"
    assert report.ok() and not report.ok(strict=True)
    assert main(["dataset", "validate", str(path)]) == 0
    assert main(["dataset", "validate", "--strict", str(path)]) == 1
    capsys.readouterr()


def test_time_going_backwards_is_an_error(tmp_path: Path) -> None:
    times = [T0 + i * DT for i in range(50)]
    times[20], times[21] = times[21], times[20]
    report = validate_dataset(_tcp_file(tmp_path / "a.mcap", times=times))
    (issue,) = _issues(report, "monotonic")
    assert issue.level == "error" and "goes backwards 1 times" in issue.message


def test_schema_version_mismatch_is_an_error(tmp_path: Path) -> None:
    meta = session_metadata(extra={"schema_version": "99"})
    report = validate_dataset(_tcp_file(tmp_path / "a.mcap", metadata=meta))
    assert "session schema_version '99'" in _issues(report, "schema_version")[0].message
    assert not report.ok()


def test_bad_segments_are_named(tmp_path: Path) -> None:
    path = _tcp_file(tmp_path / "a.mcap")
    end = T0 + 199 * DT
    write_segments(
        path,
        [
            SegmentRecord(0, T0 + DT, T0 + 40 * DT),
            SegmentRecord(1, T0 + 30 * DT, T0 + 60 * DT),  # overlaps 0
            SegmentRecord(2, end - DT, end + 10 * DT),  # past the end
        ],
    )
    messages = [i.message for i in _issues(validate_dataset(path), "segments")]
    assert any("segment 1" in m and "overlaps segment 0" in m for m in messages)
    assert any("segment 2" in m and "outside the file's time range" in m for m in messages)


def test_uncertain_segment_boundaries_are_warnings(tmp_path: Path) -> None:
    path = _tcp_file(tmp_path / "a.mcap")
    write_segments(
        path,
        [
            SegmentRecord(0, T0 + DT, T0 + 40 * DT, "", 0.1, 0.012, 0.049),  # fine
            SegmentRecord(1, T0 + 60 * DT, T0 + 90 * DT, "", 0.1, 0.012, 0.121),
            SegmentRecord(2, T0 + 100 * DT, T0 + 140 * DT),  # none stored: nothing to say
        ],
    )
    report = validate_dataset(path)
    found = _issues(report, "segments")
    assert [(i.level, i.message.split(": ", 1)[1]) for i in found] == [
        ("warning", "segment 1: end ±121 ms: standard error above 50 ms, its timing is uncertain")
    ]
    assert report.ok() and not report.ok(strict=True)
    assert not _issues(validate_dataset(path, max_boundary_sigma_s=0.2), "segments")


def test_two_sensors_without_calibration_warn(tmp_path: Path) -> None:
    path = tmp_path / "raw.mcap"
    with DatasetWriter(path, fsync=False) as w:
        for i in range(5):
            w.write(TOPIC_KINECT_FRAMES, KinectFrame(frame_index=i), log_time_ns=T0 + i * DT)
            w.write(TOPIC_LEAP_FRAMES, LeapFrame(frame_id=i), log_time_ns=T0 + i * DT + 1)
    (issue,) = _issues(validate_dataset(path), "calibration")
    assert "run 'armcap calibrate'" in issue.message


def test_truncated_file_is_reported_with_recover_hint(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    good = _tcp_file(tmp_path / "a.mcap", n=2000)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    report = validate_dataset(cut)
    assert report.corrupt and not report.ok()
    assert "armcap dataset recover" in report.issues[0].message
    assert main(["dataset", "validate", str(good), str(cut)]) == 1
    out = capsys.readouterr()
    assert "CORRUPT" in out.out and "1 of 2 files valid" in out.out
    assert "Traceback" not in out.err


def test_foreign_and_missing_files_never_raise(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], write_foreign_mcap: Callable[..., Path]
) -> None:
    text = tmp_path / "notes.mcap"
    text.write_text("not an mcap file\n")
    assert validate_dataset(text).corrupt
    assert "not an MCAP file" in validate_dataset(text).issues[0].message
    missing = validate_dataset(tmp_path / "nope.mcap")
    assert missing.issues[0].check == "file" and "no such file" in missing.issues[0].message
    # A valid MCAP without armcap metadata or protobuf schemas.
    other = write_foreign_mcap(tmp_path / "other.mcap")
    report = validate_dataset(other)
    assert not report.ok() and _issues(report, "metadata")
    assert main(["dataset", "validate", "--json", str(text), str(other)]) == 1
    data = json.loads(capsys.readouterr().out)
    assert [d["corrupt"] for d in data] == [True, False]


def test_another_tools_topic_is_a_warning_and_every_topic_is_still_counted(
    tmp_path: Path, add_json_topic: Callable[[Path, Path, str], Path]
) -> None:
    # Before: the first JSON message stopped the pass, every topic counted 0 or partly.
    path = add_json_topic(_tcp_file(tmp_path / "a.mcap"), tmp_path / "notes.mcap", "/notes")
    report = validate_dataset(path)
    assert report.ok(), report.issues
    (foreign,) = _issues(report, "foreign")
    assert foreign.level == "warning" and foreign.topic == "/notes"
    assert "notes.mcap: topic '/notes'" in foreign.message and "jsonschema" in foreign.message
    assert report.topics[TOPIC_TCP].messages == 200
    assert report.topics[TOPIC_TCP].nan_fraction == 0.0
    assert report.topics["/notes"].messages == 21  # one per 10 of 201 (/session too)
    # an armcap topic that armcap cannot decode is an error
    bad = add_json_topic(_tcp_file(tmp_path / "b.mcap"), tmp_path / "bad.mcap", TOPIC_LEAP_FRAMES)
    report = validate_dataset(bad)
    assert not report.ok() and report.topics[TOPIC_TCP].messages == 200
    (decode,) = _issues(report, "decode")
    assert decode.level == "error" and decode.topic == TOPIC_LEAP_FRAMES


def test_kinect_only_sessions_need_no_calibration(tmp_path: Path) -> None:
    """A raw or processed Kinect-only session has no leap2kinect to calibrate."""
    raw = tmp_path / "raw.mcap"
    with DatasetWriter(raw, fsync=False) as w:
        for i in range(5):
            w.write(TOPIC_KINECT_FRAMES, KinectFrame(frame_index=i), log_time_ns=T0 + i * DT)
            w.write(
                TOPIC_TCP,
                Tcp(time_ns=T0 + i * DT, position_m=[0.1, 0.2, 0.3], quat_wxyz=[1, 0, 0, 0]),
                log_time_ns=T0 + i * DT,
            )
    assert _issues(validate_dataset(raw), "calibration") == []
    leap_processed = tmp_path / "leap.mcap"
    with DatasetWriter(leap_processed, fsync=False) as w:
        w.write(TOPIC_LEAP_FRAMES, LeapFrame(frame_id=0), log_time_ns=T0)
        w.write(
            TOPIC_TCP,
            Tcp(time_ns=T0, position_m=[0.1, 0.2, 0.3], quat_wxyz=[1, 0, 0, 0]),
            log_time_ns=T0,
        )
    assert len(_issues(validate_dataset(leap_processed), "calibration")) == 1


def _protobuf_mcap(path: Path, topic: str, schema_name: str, schema_data: bytes) -> Path:
    """A file of the plain mcap library: ``topic`` with a protobuf schema of the given
    name and bytes, and one message of 0 bytes."""
    from mcap.writer import Writer

    with path.open("wb") as f:
        writer = Writer(f)
        writer.start()
        writer.add_metadata("armcap.session", dict(session_metadata(subject="s")))
        channel = writer.register_channel(
            topic, "protobuf", writer.register_schema(schema_name, "protobuf", schema_data)
        )
        writer.add_message(channel, log_time=T0, data=b"", publish_time=T0)
        writer.finish()
    return path


def test_a_topic_on_another_topics_schema_is_an_error(tmp_path: Path) -> None:
    # Before: a damaged summary that pointed /segments at the Tcp schema decoded its
    # messages as Tcp, and validate stopped on an AttributeError (found by fuzzing).
    from armcap.datasets import DatasetError, DatasetReader, Tcp, file_descriptor_set

    path = _protobuf_mcap(
        tmp_path / "a.mcap",
        "/segments",
        "armcap.v1.Tcp",
        file_descriptor_set(Tcp).SerializeToString(),
    )
    report = validate_dataset(path)
    (decode,) = _issues(report, "decode")
    assert decode.level == "error" and decode.topic == "/segments"
    assert "has schema 'armcap.v1.Tcp', expected 'armcap.v1.Segment'" in decode.message
    with DatasetReader(path) as reader, pytest.raises(DatasetError, match="expected"):
        list(reader.messages("/segments"))


def test_a_schema_that_does_not_build_is_named(tmp_path: Path) -> None:
    # Before: a TypeError from the protobuf descriptor pool (found by fuzzing).
    viewer = _protobuf_mcap(tmp_path / "tf.mcap", "/tf", "foxglove.FrameTransforms", b"\x0a\x03abc")
    (decode,) = _issues(validate_dataset(viewer), "decode")
    assert decode.level == "error" and "its schema 'foxglove.FrameTransforms' does not build" in (
        decode.message
    )
    other = _protobuf_mcap(tmp_path / "o.mcap", "/notes", "x.Note", b"\x0a\x03abc")
    report = validate_dataset(other)
    (foreign,) = _issues(report, "foreign")
    assert foreign.level == "warning" and "does not build" in foreign.message
    assert report.topics["/notes"].messages == 1


def test_a_chunk_index_past_the_end_of_the_file_is_corrupt(tmp_path: Path) -> None:
    # Before: a damaged summary's message index length (up to 2**64) was read as one
    # block: a MemoryError (found by fuzzing).
    import dataclasses

    from armcap.datasets._bulk_read import check_message_indexes
    from mcap.reader import SeekingReader

    path = _tcp_file(tmp_path / "a.mcap")
    with path.open("rb") as f:
        summary = SeekingReader(f).get_summary()
        assert summary is not None
        (chunk,) = summary.chunk_indexes
        summary.chunk_indexes = [dataclasses.replace(chunk, message_index_length=1 << 62)]
        with pytest.raises(ValueError, match="points to byte .* past the end of the file"):
            check_message_indexes(f, summary)
