"""trim / split / merge / write_segments: time-exact, metadata and attachments carried, atomic."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import NoReturn

import pytest
from armcap._cli import main
from armcap.datasets import (
    ATTACHMENT_CALIBRATION,
    METADATA_CURATION,
    METADATA_SESSION,
    TOPIC_SEGMENTS,
    TOPIC_SESSION,
    TOPIC_TCP,
    DatasetReader,
    DatasetWriter,
    MergeConflictError,
    SegmentRecord,
    Tcp,
    _curate,
    dataset_info,
    merge,
    read_segments,
    session_metadata,
    split,
    trim,
    validate_dataset,
    write_segments,
)

T0 = 1_000_000_000_000
DT = 10_000_000  # 100 Hz


def _session(
    path: Path,
    *,
    subject: str = "s01",
    task: str = "reach",
    n: int = 300,
    t0: int = T0,
    calibration: bytes | None = b"[cal]\na = 1\n",
) -> Path:
    with DatasetWriter(
        path, metadata=session_metadata(subject=subject, task=task), fsync=False
    ) as w:
        for i in range(n):
            t = t0 + i * DT
            w.write(
                TOPIC_TCP,
                Tcp(time_ns=t, position_m=[i * 1e-3, 0.0, 0.0], quat_wxyz=[1, 0, 0, 0], valid=True),
                log_time_ns=t,
            )
        if calibration is not None:
            w.add_attachment(ATTACHMENT_CALIBRATION, calibration)
    return path


def _times(path: Path, topic: str = TOPIC_TCP) -> list[int]:
    with DatasetReader(path) as r:
        return [m.log_time_ns for m in r.messages(topic)]


def _raw(path: Path, topic: str = TOPIC_TCP) -> list[tuple[int, bytes]]:
    with DatasetReader(path) as r:
        return [(msg.log_time, bytes(msg.data)) for _, _, msg in r._raw([topic], None, None)]


def test_trim_is_time_exact_and_carries_everything(tmp_path: Path) -> None:
    src = _session(tmp_path / "a.mcap")
    write_segments(
        src,
        [
            SegmentRecord(0, T0 + 20 * DT, T0 + 60 * DT, "first", 0.5),
            SegmentRecord(1, T0 + 90 * DT, T0 + 130 * DT),  # crosses the window end
        ],
    )
    out = tmp_path / "t.mcap"
    info = trim(src, out, start_s=0.105, end_s=1.0)
    times = _times(out)
    # [start + 0.105 s, start + 1.0 s): frames 11..99 (frame 10 is before, 100 is the end).
    assert times == [T0 + i * DT for i in range(11, 100)]
    assert dict(_raw(out)) == {t: d for t, d in _raw(src) if T0 + 11 * DT <= t < T0 + 100 * DT}
    assert info.metadata[METADATA_SESSION]["subject"] == "s01"
    assert info.metadata[METADATA_CURATION]["window_start_ns"] == str(T0 + 105 * DT // 10)
    assert ATTACHMENT_CALIBRATION in info.attachments
    assert [(s.index, s.start_ns, s.label) for s in read_segments(out)] == [
        (0, T0 + 20 * DT, "first")
    ]
    # /session survives, stamped at the window start, not stretching the time range.
    assert _times(out, TOPIC_SESSION) == [T0 + 105 * DT // 10]
    assert info.start_ns == T0 + 105 * DT // 10


def test_trim_rejects_bad_windows(tmp_path: Path) -> None:
    src = _session(tmp_path / "a.mcap", n=10)
    with pytest.raises(ValueError, match="expected 0 <= start < end"):
        trim(src, tmp_path / "o.mcap", start_s=2.0, end_s=1.0)
    # A window past the last message would write a file of the static topics alone.
    with pytest.raises(ValueError, match=r"starts after the data, which spans 0 \.\. 0\.090 s"):
        trim(src, tmp_path / "o.mcap", start_s=0.1, end_s=5.0)
    assert not (tmp_path / "o.mcap").exists()


def test_split_then_merge_gives_back_the_segment_windows(tmp_path: Path) -> None:
    src = _session(tmp_path / "a.mcap")
    spans = [(T0 + 10 * DT, T0 + 50 * DT), (T0 + 120 * DT, T0 + 200 * DT)]
    write_segments(src, [SegmentRecord(i, a, b) for i, (a, b) in enumerate(spans)])
    parts = split(src, tmp_path / "parts")
    assert [p.name for p in parts] == ["a.seg000.mcap", "a.seg001.mcap"]
    for part, (a, b) in zip(parts, spans, strict=True):
        assert _times(part) == [t for t in _times(src) if a <= t < b]
        segs = read_segments(part)
        assert [(s.index, s.start_ns, s.end_ns) for s in segs] == [(0, a, b)]
    merged = tmp_path / "m.mcap"
    info = merge(parts, merged)
    assert _times(merged) == [t for t in _times(src) if any(a <= t < b for a, b in spans)]
    assert [(s.index, s.start_ns) for s in read_segments(merged)] == [
        (0, spans[0][0]),
        (1, spans[1][0]),
    ]
    assert info.metadata[METADATA_CURATION]["operation"] == "merge"
    assert len(_times(merged, TOPIC_SESSION)) == 1
    assert info.attachments == (ATTACHMENT_CALIBRATION,)
    # each part ends at its last frame before the segment's end, and validates (it did not:
    # "segment 0: ... outside the file's time range")
    for path in [*parts, merged]:
        segment_issues = [i for i in validate_dataset(path).issues if i.check == "segments"]
        assert segment_issues == [], path


def test_merge_of_overlapping_parts_writes_each_message_once(tmp_path: Path) -> None:
    src = _session(tmp_path / "a.mcap")
    trim(src, tmp_path / "x.mcap", start_s=0.0, end_s=2.0)
    trim(src, tmp_path / "y.mcap", start_s=1.0, end_s=3.0)
    merge([tmp_path / "x.mcap", tmp_path / "y.mcap"], tmp_path / "m.mcap")
    assert _raw(tmp_path / "m.mcap") == _raw(src)


def test_merge_conflicting_subject_is_an_error_unless_forced(tmp_path: Path) -> None:
    a = _session(tmp_path / "a.mcap", subject="s01")
    b = _session(tmp_path / "b.mcap", subject="s02", t0=T0 + 10**10)
    with pytest.raises(MergeConflictError, match="session key 'subject' is 's02'") as err:
        merge([a, b], tmp_path / "m.mcap")
    assert err.value.key == "subject" and err.value.values == ("s01", "s02")
    assert not (tmp_path / "m.mcap").exists()
    info = merge([a, b], tmp_path / "m.mcap", force=True)
    assert info.metadata[METADATA_SESSION]["subject"] == "s01"
    assert "armcap.session.subject" in info.metadata[METADATA_CURATION]["conflicts"]
    assert info.topics[TOPIC_TCP].messages == 600


def test_merge_conflicting_calibration_names_the_attachment(tmp_path: Path) -> None:
    a = _session(tmp_path / "a.mcap")
    b = _session(tmp_path / "b.mcap", calibration=b"[cal]\na = 2\n", t0=T0 + 10**10)
    with pytest.raises(MergeConflictError, match="attachment 'calibration.toml' differs"):
        merge([a, b], tmp_path / "m.mcap")


def test_merge_of_a_file_that_is_not_an_armcap_session_is_an_error_unless_forced(
    tmp_path: Path, write_foreign_mcap: Callable[..., Path]
) -> None:
    a = _session(tmp_path / "a.mcap")
    # another tool's file: log times from 0
    foreign = write_foreign_mcap(tmp_path / "foreign.mcap", "/foo", log_time_ns=0)
    with pytest.raises(MergeConflictError, match="foreign.mcap: no 'armcap.session'") as err:
        merge([a, foreign], tmp_path / "m.mcap")
    assert err.value.values == ("yes", "no")
    assert not (tmp_path / "m.mcap").exists()
    info = merge([a, foreign], tmp_path / "m.mcap", force=True)
    assert info.topics["/foo"].messages == 1 and info.topics[TOPIC_TCP].messages == 300


def test_cli_merge_conflict_is_one_line_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    a = _session(tmp_path / "a.mcap", task="reach")
    b = _session(tmp_path / "b.mcap", task="wave", t0=T0 + 10**10)
    code = main(["dataset", "merge", str(a), str(b), "--out", str(tmp_path / "m.mcap")])
    err = capsys.readouterr().err
    assert code == 2 and "session key 'task'" in err and "Traceback" not in err
    code = main(["dataset", "merge", str(a), str(b), "--out", str(tmp_path / "m.mcap"), "--force"])
    assert code == 0 and "kept the first file's value for" in capsys.readouterr().out


def test_a_failure_never_leaves_a_partial_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    src = _session(tmp_path / "a.mcap")
    before = src.read_bytes()

    def boom(self: object, *args: object, **kwargs: object) -> NoReturn:
        raise OSError("disk full (injected)")

    from armcap.datasets._bulk_write import BulkWriter

    monkeypatch.setattr(_curate._Copier, "finish", boom)
    monkeypatch.setattr(BulkWriter, "finish", boom)  # write_segments copies whole chunks
    with pytest.raises(OSError, match="disk full"):
        trim(src, tmp_path / "t.mcap", start_s=0.0, end_s=1.0)
    with pytest.raises(OSError, match="disk full"):
        write_segments(src, [SegmentRecord(0, T0, T0 + DT)])  # in place
    assert not (tmp_path / "t.mcap").exists()
    assert src.read_bytes() == before  # the in-place target is untouched
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.mcap"]  # no temporary files


def test_write_segments_in_place_replaces_old_segments(tmp_path: Path) -> None:
    src = _session(tmp_path / "a.mcap")
    write_segments(
        src, [SegmentRecord(5, T0 + 100 * DT, T0 + 150 * DT), SegmentRecord(9, T0, T0 + DT)]
    )
    assert [(s.index, s.start_ns) for s in read_segments(src)] == [(0, T0), (1, T0 + 100 * DT)]
    write_segments(src, [SegmentRecord(0, T0 + 5 * DT, T0 + 8 * DT)])
    assert len(read_segments(src)) == 1
    info = dataset_info(src)
    assert info.topics[TOPIC_SEGMENTS].messages == 1 and info.topics[TOPIC_TCP].messages == 300


def test_write_segments_copying_chunks_writes_what_the_message_copy_writes(
    tmp_path: Path, add_json_topic: Callable[[Path, Path, str], Path]
) -> None:
    """The whole-chunk copy against the message-by-message one it replaced (still the
    path of a file without message indexes): the same metadata, attachments and messages
    (with a file's old segments, a foreign topic, several chunks)."""
    from mcap.reader import SeekingReader, make_reader

    src = _session(tmp_path / "a.mcap", n=20000)  # ~1.3 MB: two chunks
    write_segments(src, [SegmentRecord(0, T0 + 10 * DT, T0 + 50 * DT)])  # old ones
    notes = add_json_topic(src, tmp_path / "notes.mcap", "/notes")
    new = [
        SegmentRecord(0, T0 + 100 * DT, T0 + 150 * DT, "a", 0.5, 0.004, 0.006),
        SegmentRecord(1, T0 + 300 * DT, T0 + 450 * DT),
    ]
    changes = {_curate.METADATA_SEGMENTATION: {"method": "test"}}
    for path in (src, notes):
        chunks, messages = tmp_path / "chunks.mcap", tmp_path / "messages.mcap"
        write_segments(path, new, chunks, method={"method": "test"})
        _curate._copy_window(
            path,
            messages,
            start_ns=None,
            end_ns=None,
            segments=new,
            metadata_changes=changes,
            curation=dict(dataset_info(chunks).metadata[METADATA_CURATION]),
        )
        contents = []
        for out in (chunks, messages):
            with out.open("rb") as f:
                reader = make_reader(f)
                by_topic: dict[str, list[tuple[int, int, bytes]]] = {}
                for schema, channel, m in reader.iter_messages(log_time_order=False):
                    by_topic.setdefault(channel.topic, []).append(
                        (m.log_time, m.publish_time, bytes(m.data))
                    )
                    assert schema is not None
                f.seek(0)
                meta = {r.name: dict(r.metadata) for r in make_reader(f).iter_metadata()}
                f.seek(0)
                atts = {a.name: bytes(a.data) for a in make_reader(f).iter_attachments()}
            contents.append(({t: sorted(v) for t, v in by_topic.items()}, meta, atts))
        assert contents[0] == contents[1]
        assert contents[0][0][TOPIC_SEGMENTS] != []  # the new ones, the old ones gone
        assert [s.start_ns for s in read_segments(chunks)] == [T0 + 100 * DT, T0 + 300 * DT]
        assert dataset_info(src).chunk_count >= 2
        # the new segments in one chunk, not one chunk each
        with chunks.open("rb") as f:
            summary = SeekingReader(f).get_summary()
        assert summary is not None
        (seg,) = [c.id for c in summary.channels.values() if c.topic == TOPIC_SEGMENTS]
        assert sum(seg in c.message_index_offsets for c in summary.chunk_indexes) == 1
        report = validate_dataset(chunks)
        assert not report.corrupt and report.topics[TOPIC_TCP].messages == 20000


def test_boundary_standard_errors_survive_every_curation_step(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import json
    import math

    src = _session(tmp_path / "a.mcap")
    write_segments(
        src,
        [
            SegmentRecord(0, T0 + 10 * DT, T0 + 50 * DT, "", 0.2, 0.012, 0.034),
            SegmentRecord(1, T0 + 120 * DT, T0 + 200 * DT),  # not known: absent, NaN
        ],
    )
    first, second = read_segments(src)
    assert (first.start_sigma_s, first.end_sigma_s) == (0.012, 0.034)  # exact round trip
    assert math.isnan(second.start_sigma_s) and math.isnan(second.end_sigma_s)
    trimmed = read_segments(trim(src, tmp_path / "t.mcap", start_s=0.0, end_s=1.0).path)
    assert [(s.start_sigma_s, s.end_sigma_s) for s in trimmed] == [(0.012, 0.034)]
    parts = split(src, tmp_path / "parts")
    assert read_segments(parts[0])[0].end_sigma_s == 0.034
    merged = read_segments(merge(parts, tmp_path / "m.mcap").path)
    assert merged[0].start_sigma_s == 0.012 and math.isnan(merged[1].end_sigma_s)
    assert main(["dataset", "info", str(src), "--json"]) == 0
    shown = json.loads(capsys.readouterr().out)["segments"]
    assert [(s["start_sigma_s"], s["end_sigma_s"]) for s in shown] == [(0.012, 0.034), (None, None)]


def test_cli_trim_and_split(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    src = _session(tmp_path / "a.mcap")
    assert main(["dataset", "trim", str(src), "--start", "0.5", "--end", "1.5"]) == 0
    assert len(_times(tmp_path / "a.trim.mcap")) == 100
    assert main(["dataset", "split", str(src), "--segments"]) == 2
    assert "run 'armcap dataset segment" in capsys.readouterr().err


def test_info_shows_segments_and_calibration(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import json

    from armcap.datasets import TOPIC_CALIBRATION, Calibration

    path = tmp_path / "c.mcap"
    with DatasetWriter(path, metadata=session_metadata(subject="s01"), fsync=False) as w:
        w.write(
            TOPIC_CALIBRATION,
            Calibration(
                leap2kinect=[float(i == j) for i in range(4) for j in range(4)],
                clock_offset_ns=42,
                rms_error_m=0.002,
            ),
            log_time_ns=T0,
        )
        w.write(TOPIC_TCP, Tcp(time_ns=T0 + DT), log_time_ns=T0 + 100 * DT)
    write_segments(path, [SegmentRecord(0, T0 + 10 * DT, T0 + 30 * DT, "reach")])
    assert main(["dataset", "info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "calibration: rms 2.00 mm, clock offset 42 ns" in out
    assert "segments: 1" in out and "0.100 s ..     0.300 s  (0.200 s)  reach" in out
    assert main(["dataset", "info", "--json", str(path)]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["calibration"]["leap2kinect"][0] == [1.0, 0.0, 0.0, 0.0]
    assert data["segments"][0]["label"] == "reach"


def test_outputs_get_the_permissions_of_a_plain_write(tmp_path: Path) -> None:
    """Written to a temporary file and renamed, an output still gets the mode a plain
    ``open`` would give (``0o666`` less the umask; a replaced file keeps its own), not
    ``mkstemp``'s ``0o600``, which would hide a shared dataset from a research group."""
    import os

    src = _session(tmp_path / "a.mcap")
    old = os.umask(0o027)
    try:
        trim(src, tmp_path / "t.mcap", start_s=0.0, end_s=1.0)
        assert (tmp_path / "t.mcap").stat().st_mode & 0o777 == 0o640
        os.chmod(src, 0o664)
        write_segments(src, [SegmentRecord(0, T0, T0 + DT)])  # in place
        assert src.stat().st_mode & 0o777 == 0o664
    finally:
        os.umask(old)


def _flip_in_a_chunk(path: Path) -> Path:
    """A copy of ``path`` with one bit flipped in the compressed bytes of its last chunk
    (bit rot: the chunk's CRC no longer matches what it decompresses to)."""
    from mcap.reader import SeekingReader

    with path.open("rb") as f:
        summary = SeekingReader(f).get_summary()
    assert summary is not None
    last = max(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    data = bytearray(path.read_bytes())
    data[last.chunk_start_offset + last.chunk_length - 40] ^= 0x10
    out = path.with_name(f"{path.stem}.rot.mcap")
    out.write_bytes(bytes(data))
    return out


def test_curation_of_a_damaged_chunk_is_an_error_not_a_copy(tmp_path: Path) -> None:
    # Before: trim decoded the damaged chunk without checking its CRC and wrote the
    # damaged messages into a valid new file; write_segments copied the chunk as it was.
    from armcap.datasets import CorruptDatasetError

    rot = _flip_in_a_chunk(_session(tmp_path / "a.mcap"))
    assert validate_dataset(rot).corrupt
    with pytest.raises(CorruptDatasetError, match=r"a\.rot\.mcap: damaged"):
        trim(rot, tmp_path / "t.mcap", start_s=0.0, end_s=10.0)
    with pytest.raises(CorruptDatasetError, match=r"a\.rot\.mcap: damaged chunk at byte \d+"):
        write_segments(rot, [SegmentRecord(0, T0, T0 + 10 * DT)], tmp_path / "s.mcap")
    assert not (tmp_path / "t.mcap").exists() and not (tmp_path / "s.mcap").exists()
