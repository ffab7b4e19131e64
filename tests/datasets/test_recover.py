"""recover: truncated and damaged files keep every message of every intact chunk, and the
whole messages at the start of a chunk that the end of the file cuts short."""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import cast

import pytest
from armcap._cli import main
from armcap.datasets import (
    METADATA_RECOVERY,
    TOPIC_LEAP_FRAMES,
    TOPIC_SEGMENTS,
    CorruptDatasetError,
    DatasetReader,
    DatasetWriter,
    LeapFrame,
    Segment,
    dataset_info,
    recover,
    session_metadata,
)
from armcap.datasets._scan import ScanItem, scan_records
from mcap.reader import make_reader
from mcap.records import Channel, ChunkIndex, Message


@pytest.fixture
def many_chunks(tmp_path: Path) -> Path:
    """A complete file with ~40 small chunks and two topics."""
    path = tmp_path / "full.mcap"
    with DatasetWriter(
        path, metadata=session_metadata(subject="s3"), chunk_size_bytes=2048, fsync=False
    ) as w:
        for i in range(600):
            w.write(TOPIC_SEGMENTS, Segment(index=i, start_ns=i, end_ns=i + 1), log_time_ns=i)
            if i % 3 == 0:
                w.write(TOPIC_LEAP_FRAMES, LeapFrame(device_time_ns=i, frame_id=i), log_time_ns=i)
    return path


def _chunk_table(path: Path) -> list[tuple[int, int, int]]:
    """[(chunk start, chunk end, messages in it)] in file order, from the file's index."""
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    data = path.read_bytes()
    per_chunk: dict[int, int] = {}
    for item in scan_records(io.BytesIO(data), file_size=len(data)):
        if isinstance(item, ScanItem) and isinstance(item.record, Message):
            per_chunk[item.offset] = per_chunk.get(item.offset, 0) + 1
    return [
        (
            c.chunk_start_offset,
            c.chunk_start_offset + c.chunk_length,
            per_chunk[c.chunk_start_offset],
        )
        for c in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    ]


def test_recover_keeps_every_message_of_intact_chunks(many_chunks: Path, tmp_path: Path) -> None:
    data = many_chunks.read_bytes()
    table = _chunk_table(many_chunks)
    assert len(table) > 10
    cuts = [len(data) // 7, len(data) // 3, len(data) // 2, table[-1][1] - 1, table[5][1]]
    for cut in cuts:
        bad = tmp_path / f"cut{cut}.mcap"
        bad.write_bytes(data[:cut])
        with pytest.raises(CorruptDatasetError, match="armcap dataset recover"):
            dataset_info(bad)
        result = recover(bad)
        intact = sum(n for _, end, n in table if end <= cut)
        cut_chunk = sum(n for start, end, n in table if start < cut < end)
        assert not result.complete
        assert result.stopped_at is not None and result.stopped_at <= cut
        # every message of the intact chunks, and at most those of the chunk cut short
        assert intact <= result.messages_total <= intact + cut_chunk
        with DatasetReader(result.output) as reader:
            got = [m.message.index for m in reader.messages(TOPIC_SEGMENTS)]
            assert reader.session["subject"] == "s3"
            assert reader.metadata[METADATA_RECOVERY]["complete"] == "false"
        # The kept messages are exactly the first ones written, in order, without a gap.
        assert got == list(range(len(got)))
        assert result.messages[TOPIC_SEGMENTS] == len(got)


def test_intact_file_recovers_completely(many_chunks: Path, tmp_path: Path) -> None:
    result = recover(many_chunks, tmp_path / "same.mcap")
    assert result.complete and result.stopped_at is None
    info = dataset_info(many_chunks)
    assert dict(result.messages) == {t: i.messages for t, i in info.topics.items()}


def _chunks(path: Path) -> list[ChunkIndex]:
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
        assert summary is not None
        return sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)


def _messages_outside(path: Path, chunk: ChunkIndex) -> list[tuple[int, bytes]]:
    """(log_time, data) of every message of ``path`` not in ``chunk``, in file order."""
    data = path.read_bytes()
    return [
        (item.record.log_time, bytes(item.record.data))
        for item in scan_records(io.BytesIO(data), file_size=len(data))
        if isinstance(item, ScanItem)
        and isinstance(item.record, Message)
        and item.offset != chunk.chunk_start_offset
    ]


@pytest.mark.parametrize("victim_index", [10, 0])
def test_a_damaged_chunk_is_skipped_and_the_rest_kept(
    many_chunks: Path, tmp_path: Path, victim_index: int
) -> None:
    # Before: reading stopped at the damaged chunk, losing every later chunk and the
    # metadata written after them. Chunk 0 is the first, and defines a channel.
    data = bytearray(many_chunks.read_bytes())
    victim = _chunks(many_chunks)[victim_index]
    mid = victim.chunk_start_offset + victim.chunk_length // 2
    data[mid : mid + 16] = b"\xff" * 16  # garbage inside the compressed data
    bad = tmp_path / "garbage.mcap"
    bad.write_bytes(bytes(data))
    result = recover(bad)
    assert not result.complete and result.stopped_at is None
    ((offset, reason),) = result.skipped
    assert offset == victim.chunk_start_offset and "Chunk" in reason
    with DatasetReader(result.output) as r:
        kept = [(m.log_time, bytes(m.data)) for _, _, m in r._raw(r.info.topics, None, None)]
        assert r.info.metadata["armcap.session"]["subject"] == "s3"
        assert r.info.metadata[METADATA_RECOVERY]["skipped_chunks_at"] == str(offset)
    assert sorted(kept) == sorted(_messages_outside(many_chunks, victim))
    assert result.messages_total == len(kept) > 0


def test_messages_whose_channel_was_in_a_skipped_chunk_are_counted(
    many_chunks: Path, tmp_path: Path
) -> None:
    # No summary section (cut before the last chunk, as a crash leaves it) and the chunk
    # that defines the /segments channel damaged: its later messages cannot be kept.
    data = bytes(many_chunks.read_bytes())
    # a complete, undamaged file: every scanned item is a ScanItem (no ScanDamage)
    items = cast("list[ScanItem]", [i for i in scan_records(io.BytesIO(data), file_size=len(data))])
    chunks = _chunks(many_chunks)
    starts = {c.chunk_start_offset for c in chunks}
    (victim_at,) = {
        i.offset
        for i in items
        if isinstance(i.record, Channel) and i.record.topic == TOPIC_SEGMENTS and i.offset in starts
    }
    ids = {i.record.id for i in items if isinstance(i.record, Channel) and i.offset == victim_at}
    cut = chunks[-1].chunk_start_offset
    lost = sum(
        isinstance(i.record, Message) and i.record.channel_id in ids and victim_at < i.offset < cut
        for i in items
    )
    victim = next(c for c in chunks if c.chunk_start_offset == victim_at)
    damaged = bytearray(data[:cut])
    mid = victim_at + victim.chunk_length // 2
    damaged[mid : mid + 16] = b"\xff" * 16
    bad = tmp_path / "crashed.mcap"
    bad.write_bytes(bytes(damaged))
    result = recover(bad)
    assert [offset for offset, _ in result.skipped] == [victim_at]
    assert result.orphaned_messages == lost > 0
    assert TOPIC_SEGMENTS not in result.messages


def test_a_chunk_whose_length_is_damaged_stops_the_scan(many_chunks: Path, tmp_path: Path) -> None:
    data = bytearray(many_chunks.read_bytes())
    chunks = _chunks(many_chunks)
    victim = chunks[10]
    start = victim.chunk_start_offset
    data[start + 1 : start + 9] = (victim.chunk_length - 9 - 100).to_bytes(8, "little")
    bad = tmp_path / "short.mcap"
    bad.write_bytes(bytes(data))
    result = recover(bad)
    # The length now ends inside the chunk: it is skipped, and what follows is no record.
    assert len(result.skipped) == 1 and result.stopped_at == start + victim.chunk_length - 100
    assert "after a damaged chunk" in result.reason
    assert result.last_log_time_ns == chunks[9].message_end_time


def test_recover_in_place_and_not_mcap(many_chunks: Path, tmp_path: Path) -> None:
    data = many_chunks.read_bytes()
    bad = tmp_path / "inplace.mcap"
    bad.write_bytes(data[: len(data) // 2])
    result = recover(bad, bad)
    assert dataset_info(bad).message_count == result.messages_total
    foreign = tmp_path / "foreign.mcap"
    foreign.write_bytes(b"PK\x03\x04 a zip file")
    with pytest.raises(CorruptDatasetError, match="not an MCAP file.*nothing to recover"):
        recover(foreign)
    assert not list(tmp_path.glob(".*.tmp"))  # no partial output left behind


def test_cli_info_json_and_recover(
    many_chunks: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["dataset", "info", str(many_chunks), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) >= {"topics", "start_ns", "end_ns", "metadata"}
    assert out["topics"][TOPIC_SEGMENTS]["messages"] == 600
    assert out["topics"][TOPIC_LEAP_FRAMES]["messages"] == 200
    assert out["metadata"]["armcap.session"]["subject"] == "s3"
    assert (out["start_ns"], out["end_ns"]) == (0, 599)

    assert main(["dataset", "info", str(many_chunks)]) == 0
    text = capsys.readouterr().out
    assert "/segments" in text and "600 messages" in text

    bad = tmp_path / "bad.mcap"
    bad.write_bytes(many_chunks.read_bytes()[:5000])
    assert main(["dataset", "info", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "armcap dataset recover" in err and "Traceback" not in err

    assert main(["dataset", "recover", str(bad), "--out", str(tmp_path / "ok.mcap"), "--json"]) == 0
    rec = json.loads(capsys.readouterr().out)
    assert rec["complete"] is False and rec["messages_total"] > 0
    assert dataset_info(tmp_path / "ok.mcap").message_count == rec["messages_total"]


def test_a_chunk_cut_short_keeps_its_whole_first_messages(tmp_path: Path) -> None:
    """One 1 MB chunk (a session recorded faster than real time) cut at 60 %: the
    streaming decompressor gives its first records, byte-identical to the original's."""
    path = tmp_path / "one_chunk.mcap"
    with DatasetWriter(path, chunk_size_bytes=1 << 22, fsync=False) as w:
        for i in range(20000):
            w.write(TOPIC_LEAP_FRAMES, LeapFrame(device_time_ns=i, frame_id=i), log_time_ns=i)
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
        assert summary is not None
        (chunk,) = summary.chunk_indexes
        original = [m.data for _, _, m in make_reader(f).iter_messages()]
    data = path.read_bytes()
    cut = chunk.chunk_start_offset + int(0.6 * chunk.chunk_length)
    bad = tmp_path / "cut.mcap"
    bad.write_bytes(data[:cut])
    result = recover(bad)
    assert result.stopped_at == chunk.chunk_start_offset
    assert "not CRC-checked" in result.reason
    n = result.messages_total
    assert 0.3 * len(original) < n < 0.9 * len(original), n
    with open(result.output, "rb") as f:
        kept = [m.data for _, _, m in make_reader(f).iter_messages()]
    assert kept == original[:n]
    # a compressed stream that does not decode (here its zstd magic garbled) gives nothing
    garbled = bytearray(data[:cut])
    at = data.index(b"\x28\xb5\x2f\xfd", chunk.chunk_start_offset)
    garbled[at : at + 4] = b"\xff" * 4
    bad.write_bytes(bytes(garbled))
    assert recover(bad).messages_total == 0
