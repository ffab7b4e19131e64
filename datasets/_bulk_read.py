"""Whole topics of an MCAP file as byte arrays, located through the file's indexes.

The ``mcap`` reader builds a Python object per record; for a whole session (tens of
thousands of messages) that dominates the time. Here the chunks that hold the wanted
topics are decompressed into one numpy buffer and every message is located from the
message index records that follow each chunk (``(log_time, offset)`` pairs, read with
``np.frombuffer``), so the cost is the decompression plus a few array operations per
chunk. The message payloads are then decoded in bulk by :mod:`._wire`.

This needs the summary section (chunk indexes) and message indexes covering every
message of the topic (as every armcap writer and ``mcap.writer.Writer`` writes them); a
file without them raises :class:`BulkReadUnavailable` and the caller uses the
record-by-record reader instead.
"""

from __future__ import annotations

import os
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from typing import BinaryIO

import numpy as np
import numpy.typing as npt
from mcap.records import ChunkIndex
from mcap.summary import Summary

from ._wire import PAD_BYTES

__all__ = [
    "BulkReadUnavailable",
    "TopicPayloads",
    "check_chunk_indexes",
    "check_message_positions",
    "check_message_indexes",
    "decompress_chunk",
    "iter_log_time_messages",
    "iter_stored_messages",
    "message_index",
    "read_topic_payloads",
]

_OP_MESSAGE = 0x05
_OP_CHUNK = 0x06
_OP_MESSAGE_INDEX = 0x07
_CHUNK_HEAD = struct.Struct("<BQQQQII")  # opcode, length, start, end, size, crc, len(compr.)
_MESSAGE_HEAD = 31  # opcode 1, length 8, channel 2, sequence 4, log_time 8, publish_time 8

IntArray = npt.NDArray[np.int64]


class BulkReadUnavailable(Exception):
    """The file lacks the indexes bulk reading needs (not an error: read message by message)."""


@dataclass(frozen=True, slots=True)
class TopicPayloads:
    """Every message of one topic, as slices of one buffer, in ``log_time`` order.

    Attributes
    ----------
    topic : str
    buffer : ndarray of shape (n_bytes,), uint8
        Decompressed chunk records, followed by ``PAD_BYTES`` zero bytes.
    starts, ends : ndarray of shape (n,), int64
        Message ``i``'s serialised payload is ``buffer[starts[i]:ends[i]]``.
    log_time_ns, publish_time_ns : ndarray of shape (n,), int64
    """

    topic: str
    buffer: npt.NDArray[np.uint8]
    starts: IntArray
    ends: IntArray
    log_time_ns: IntArray
    publish_time_ns: IntArray

    def __len__(self) -> int:
        return int(self.starts.size)


def decompress_chunk(record: bytes | memoryview) -> tuple[bytes, int, int]:
    """The records of a Chunk record (opcode and length included), CRC checked.

    Returns
    -------
    data : bytes
    message_start_time, message_end_time : int

    Raises
    ------
    ValueError
        Unknown compression, wrong size or CRC mismatch.
    """
    mv = memoryview(record)
    op, _length, start, end, size, crc, n_comp = _CHUNK_HEAD.unpack_from(mv, 0)
    if op != _OP_CHUNK:
        raise ValueError(f"expected a Chunk record, found opcode {op:#x}")
    pos = _CHUNK_HEAD.size
    compression = bytes(mv[pos : pos + n_comp]).decode("utf-8")
    pos += n_comp
    (n_data,) = struct.unpack_from("<Q", mv, pos)
    pos += 8
    payload = mv[pos : pos + n_data]
    if compression == "zstd":
        import zstandard

        data = zstandard.ZstdDecompressor().decompress(payload, max_output_size=size)
    elif compression == "lz4":
        import lz4.frame

        data = lz4.frame.decompress(payload)
    elif compression == "":
        data = bytes(payload)
    else:
        raise ValueError(f"unknown chunk compression {compression!r}")
    if len(data) != size:
        raise ValueError(f"chunk decompresses to {len(data)} bytes, expected {size}")
    if crc != 0 and zlib.crc32(data) != crc:
        raise ValueError("chunk CRC mismatch")
    return data, start, end


def message_index(block: bytes | memoryview, pos: int) -> tuple[int, npt.NDArray[np.uint64]]:
    """A MessageIndex record at ``pos``: (channel id, ``(n, 2)`` array of time, offset)."""
    op, _length, channel_id, n_bytes = struct.unpack_from("<BQHI", block, pos)
    if op != _OP_MESSAGE_INDEX:
        raise ValueError(f"expected a MessageIndex record at byte {pos}, found opcode {op:#x}")
    pairs = np.frombuffer(block, dtype="<u8", count=n_bytes // 8, offset=pos + 15)
    return channel_id, pairs.reshape(-1, 2)


def _file_size(f: BinaryIO) -> int:
    return os.fstat(f.fileno()).st_size


def _check_extent(c: ChunkIndex, file_size: int) -> None:
    """Raise ValueError where a chunk index points past the end of the file (a damaged
    summary: reading its extent would ask for up to 2**64 bytes)."""
    end = c.chunk_start_offset + c.chunk_length + c.message_index_length
    if c.chunk_start_offset < 0 or end > file_size:
        raise ValueError(
            f"the chunk index of the chunk at byte {c.chunk_start_offset} points to byte "
            f"{end}, past the end of the file ({file_size} bytes)"
        )


def check_message_indexes(f: BinaryIO, summary: Summary) -> None:
    """Raise :class:`BulkReadUnavailable` unless the message indexes list every message.

    Reads only the MessageIndex records (a few bytes per message), not the chunks.

    Raises
    ------
    ValueError
        A chunk index points past the end of the file.
    """
    if summary.statistics is None or not summary.chunk_indexes:
        raise BulkReadUnavailable("no statistics or no chunk indexes")
    counts: dict[int, int] = {}
    file_size = _file_size(f)
    for c in summary.chunk_indexes:
        _check_extent(c, file_size)
        if not c.message_index_offsets:
            continue
        f.seek(c.chunk_start_offset + c.chunk_length)
        block = f.read(c.message_index_length)
        base = c.chunk_start_offset + c.chunk_length
        for cid, at in c.message_index_offsets.items():
            try:
                op, _length, found, n_bytes = struct.unpack_from("<BQHI", block, at - base)
            except struct.error as exc:
                raise BulkReadUnavailable(f"message index of channel {cid}: {exc}") from exc
            if op != _OP_MESSAGE_INDEX or found != cid:
                raise BulkReadUnavailable(f"no message index of channel {cid} at byte {at}")
            counts[cid] = counts.get(cid, 0) + n_bytes // 16
    expected = {k: v for k, v in summary.statistics.channel_message_counts.items() if v}
    if counts != expected:
        raise BulkReadUnavailable("message indexes do not list every message")


def _u64(buf: npt.NDArray[np.uint8], pos: IntArray) -> IntArray:
    raw = np.ascontiguousarray(np.lib.stride_tricks.sliding_window_view(buf, 8)[pos])
    return raw.view("<u8").ravel().astype(np.int64)


def check_message_positions(
    data: npt.NDArray[np.uint8], rel: IntArray, cid: int, what: str
) -> None:
    """Raise ValueError unless every offset of ``rel`` (sorted) starts a message record of
    channel ``cid`` (``what``, for the message) that ends inside the chunk's records
    ``data``."""
    if rel.size == 0:
        return
    if rel[0] < 0 or rel[-1] + _MESSAGE_HEAD > data.size:
        raise ValueError(f"{what}: message index points outside its chunk")
    if np.any(data[rel] != _OP_MESSAGE):
        raise ValueError(f"{what}: message index points at a non-message record")
    channel = data[rel + 9].astype(np.int64) | (data[rel + 10].astype(np.int64) << 8)
    if np.any(channel != cid):
        raise ValueError(f"{what}: message index points at another channel")
    length = _u64(data, rel + 1)
    if np.any(length < _MESSAGE_HEAD - 9) or np.any(rel + 9 + length > data.size):
        raise ValueError(f"{what}: message record runs past its chunk")


def _indexed_chunks(
    f: BinaryIO,
    chunks: list[ChunkIndex],
    wanted: set[int] | None,
    names: dict[int, str],
    crc_checked: set[int] | None = None,
) -> Iterator[tuple[bytes, dict[int, IntArray]]]:
    """Each chunk's records and, per channel of ``wanted`` (None: all), the checked offsets
    of its messages there, in file order; one chunk in memory at a time. The start
    offsets of the chunks whose CRC matched are added to ``crc_checked``."""
    file_size = _file_size(f)
    for c in chunks:
        _check_extent(c, file_size)
        f.seek(c.chunk_start_offset)
        block = f.read(c.chunk_length + c.message_index_length)
        if len(block) != c.chunk_length + c.message_index_length:
            raise ValueError(f"file ends inside the chunk at byte {c.chunk_start_offset}")
        data, _, _ = decompress_chunk(memoryview(block)[: c.chunk_length])
        if crc_checked is not None:
            crc_checked.add(c.chunk_start_offset)
        records = np.frombuffer(data, dtype=np.uint8)
        positions: dict[int, IntArray] = {}
        for cid, at in c.message_index_offsets.items():
            if wanted is not None and cid not in wanted:
                continue
            found, pairs = message_index(block, at - c.chunk_start_offset)
            if found != cid:
                raise ValueError(f"message index of channel {cid} names channel {found}")
            rel = np.sort(pairs[:, 1].astype(np.int64))  # file order within the chunk
            what = f"topic '{names[cid]}'" if cid in names else f"channel {cid}"
            check_message_positions(records, rel, cid, what)
            positions[cid] = rel
        yield data, positions


def _window(start_ns: int | None, end_ns: int | None) -> tuple[int, int]:
    lo = -(1 << 63) if start_ns is None else int(start_ns)
    hi = (1 << 63) - 1 if end_ns is None else int(end_ns)
    return lo, hi


def _chunks_holding(
    summary: Summary, channel_ids: set[int] | None, lo: int, hi: int
) -> list[ChunkIndex]:
    """The chunks with messages of ``channel_ids`` (None: any) that may lie in
    ``lo <= log_time < hi`` (as the ``mcap`` reader picks them), in file order."""
    return sorted(
        (
            c
            for c in summary.chunk_indexes
            if (channel_ids is None or channel_ids & c.message_index_offsets.keys())
            and c.message_end_time >= lo
            and c.message_start_time < hi
        ),
        key=lambda c: c.chunk_start_offset,
    )


def _chunk_messages(
    data: bytes, positions: dict[int, IntArray], lo: int, hi: int
) -> tuple[IntArray, IntArray, IntArray]:
    """Of one chunk's messages (``positions``, by channel), those with
    ``lo <= log_time < hi``: their offsets in record order, channels and log times."""
    records = np.frombuffer(data, dtype=np.uint8)
    pos = np.concatenate(list(positions.values()))
    cids = np.repeat(
        np.fromiter(positions, dtype=np.int64, count=len(positions)),
        [p.size for p in positions.values()],
    )
    order = np.argsort(pos, kind="stable")
    pos, cids = pos[order], cids[order]
    log = _u64(records, pos + 15)
    keep = (log >= lo) & (log < hi)
    return pos[keep], cids[keep], log[keep]


def _message_at(data: bytes, p: int) -> tuple[int, int, bytes]:
    """``(sequence, publish time, payload)`` of the Message record at ``data[p:]``."""
    head = data[p : p + _MESSAGE_HEAD]
    length = int.from_bytes(head[1:9], "little")
    sequence = int.from_bytes(head[11:15], "little")
    publish = int.from_bytes(head[23:31], "little")
    return sequence, publish, data[p + _MESSAGE_HEAD : p + 9 + length]


def iter_log_time_messages(
    f: BinaryIO,
    summary: Summary,
    channel_ids: set[int] | None,
    start_ns: int | None,
    end_ns: int | None,
) -> Iterator[tuple[int, int, int, int, bytes]]:
    """``(channel id, sequence, log time, publish time, payload)`` of every message of
    ``channel_ids`` (None: all) with ``start_ns <= log_time < end_ns``, in the order of the
    ``mcap`` reader's log-time iteration: by log time, then chunk offset, then position in
    the chunk. Located by the message indexes (checked as :func:`check_chunk_indexes`
    does), a chunk decompressed when the merge reaches its first log time
    (``message_start_time``), so that only the chunks that overlap in time are in memory
    at once; the messages before the next chunk's first log time are sorted and given out
    together (NumPy, not a heap of Python objects).

    Raises
    ------
    ValueError
        A chunk or index is damaged (the caller names the file).
    """
    lo, hi = _window(start_ns, end_ns)
    chunks = sorted(
        _chunks_holding(summary, channel_ids, lo, hi),
        key=lambda c: (c.message_start_time, c.chunk_start_offset),
    )
    names = {ch.id: ch.topic for ch in summary.channels.values()}
    datas: dict[int, bytes] = {}  # chunk offset: records, while it has messages to give out
    left: dict[int, int] = {}
    empty = np.empty(0, dtype=np.int64)
    # the messages loaded and not given out yet: log time, chunk offset, offset, channel
    pend = (empty, empty, empty, empty)
    for k, (data, positions) in enumerate(_indexed_chunks(f, chunks, channel_ids, names)):
        offset = chunks[k].chunk_start_offset
        if positions:
            pos, cids, log = _chunk_messages(data, positions, lo, hi)
            if pos.size:
                datas[offset], left[offset] = data, int(pos.size)
                pend = (
                    np.concatenate([pend[0], log]),
                    np.concatenate([pend[1], np.full(pos.size, offset, dtype=np.int64)]),
                    np.concatenate([pend[2], pos]),
                    np.concatenate([pend[3], cids]),
                )
        # nothing in a later chunk comes before its first log time
        until = chunks[k + 1].message_start_time if k + 1 < len(chunks) else None
        out = np.ones(pend[0].size, dtype=bool) if until is None else pend[0] < until
        if not out.any():
            continue
        log, where, pos, cids = (a[out] for a in pend)
        pend = tuple(a[~out] for a in pend)  # type: ignore[assignment]
        order = np.lexsort((pos, where, log))
        for t, at, p, cid in zip(
            log[order].tolist(),
            where[order].tolist(),
            pos[order].tolist(),
            cids[order].tolist(),
            strict=True,
        ):
            sequence, publish, payload = _message_at(datas[at], p)
            yield cid, sequence, t, publish, payload
            left[at] -= 1
            if not left[at]:
                del datas[at], left[at]


def iter_stored_messages(
    f: BinaryIO,
    summary: Summary,
    channel_ids: set[int] | None,
    start_ns: int | None,
    end_ns: int | None,
) -> Iterator[tuple[int, int, int, int, bytes]]:
    """As :func:`iter_log_time_messages`, in storage order (chunks in file order, each
    chunk's messages in record order: the mcap reader's ``log_time_order=False``), one
    chunk in memory at a time."""
    lo, hi = _window(start_ns, end_ns)
    chunks = _chunks_holding(summary, channel_ids, lo, hi)
    names = {ch.id: ch.topic for ch in summary.channels.values()}
    for data, positions in _indexed_chunks(f, chunks, channel_ids, names):
        if not positions:
            continue
        pos, cids, log = _chunk_messages(data, positions, lo, hi)
        for cid, t, p in zip(cids.tolist(), log.tolist(), pos.tolist(), strict=True):
            sequence, publish, payload = _message_at(data, p)
            yield cid, sequence, t, publish, payload


def check_chunk_indexes(f: BinaryIO, summary: Summary) -> None:
    """Raise ValueError unless every chunk's message indexes point at message records of
    their own channels that end inside the chunk (what :func:`read_topic_payloads` relies
    on), holding one chunk in memory at a time.

    Raises
    ------
    ValueError
        A chunk or index is damaged (the caller names the file).
    """
    chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    names = {ch.id: ch.topic for ch in summary.channels.values()}
    for _ in _indexed_chunks(f, chunks, None, names):
        pass


def read_topic_payloads(
    f: BinaryIO, summary: Summary, topics: list[str], crc_checked: set[int] | None = None
) -> dict[str, TopicPayloads]:
    """Locate every message of ``topics`` (topics absent from the file are left out).

    Parameters
    ----------
    f : binary file
        The MCAP file (seekable).
    summary : mcap.summary.Summary
        Its summary section.
    topics : list of str
    crc_checked : set of int, optional
        The start offsets of the chunks read (their CRCs matched) are added to it.

    Raises
    ------
    BulkReadUnavailable
        The summary or message indexes do not cover every message of these topics.
    ValueError
        A chunk or index is damaged (the caller names the file).
    """
    ids = {ch.topic: ch.id for ch in summary.channels.values() if ch.topic in topics}
    if not ids:
        return {}
    if summary.statistics is None:
        raise BulkReadUnavailable("no statistics record")
    wanted = set(ids.values())
    chunks: list[ChunkIndex] = sorted(
        (c for c in summary.chunk_indexes if wanted & set(c.message_index_offsets)),
        key=lambda c: c.chunk_start_offset,
    )
    total = sum(c.uncompressed_size for c in chunks)
    buf = np.zeros(total + PAD_BYTES, dtype=np.uint8)
    base = 0
    offsets: dict[int, list[IntArray]] = {cid: [] for cid in wanted}
    names = {cid: topic for topic, cid in ids.items()}
    for data, positions in _indexed_chunks(f, chunks, wanted, names, crc_checked):
        records = np.frombuffer(data, dtype=np.uint8)
        buf[base : base + records.size] = records
        for cid, rel in positions.items():
            offsets[cid].append(rel + base)
        base += records.size
    counts = summary.statistics.channel_message_counts
    out: dict[str, TopicPayloads] = {}
    for topic, cid in ids.items():
        pos = np.concatenate(offsets[cid]) if offsets[cid] else np.empty(0, dtype=np.int64)
        if pos.size != counts.get(cid, 0):
            raise BulkReadUnavailable(f"topic '{topic}': message indexes incomplete")
        length = _u64(buf, pos + 1)
        log_time = _u64(buf, pos + 15)
        publish = _u64(buf, pos + 23)
        order = np.argsort(log_time, kind="stable")
        out[topic] = TopicPayloads(
            topic=topic,
            buffer=buf,
            starts=(pos + _MESSAGE_HEAD)[order],
            ends=(pos + 9 + length)[order],
            log_time_ns=log_time[order],
            publish_time_ns=publish[order],
        )
    return out
