"""``BulkWriter``: a whole MCAP file written at once from arrays of message bytes.

:class:`armcap.datasets.DatasetWriter` is built for live recording (a thread, a queue,
a flush every second, one Python call per message). Processing a recorded session has
all its messages at hand, so this writer takes a whole topic as one buffer of serialised
messages (from :func:`._wire.assemble`), builds the MCAP message records and message
indexes with numpy, compresses big chunks with zstd at level 1 (as small as level 3 on
float data and twice as fast), and copies chunks of another file verbatim (no
decompression and recompression of data that does not change).

The file is a standard MCAP file with the same summary section as ``mcap.writer.Writer``
writes (schemas, channels, statistics, chunk indexes, attachment and metadata indexes,
summary offsets, CRCs), so every MCAP reader, :class:`armcap.datasets.DatasetReader`
and ``armcap dataset recover`` read it. Schemas and channels are written once each, in
the data section before the chunks that use them.
"""

from __future__ import annotations

import struct
import zlib
from collections import defaultdict
from collections.abc import Mapping, Set
from pathlib import Path
from typing import IO, BinaryIO

import numpy as np
import numpy.typing as npt
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.summary import Summary

from ._bulk_read import (
    check_message_positions,
    decompress_chunk,
    message_index,
)
from ._errors import CorruptDatasetError
from ._info import recover_hint
from ._scan import MCAP_MAGIC
from ._wire import Piece, assemble, fixed_piece

__all__ = ["BulkWriter", "copy_chunks", "message_records"]

_CHUNK_HEAD = struct.Struct("<BQQQQII")
_MESSAGE_HEAD = 31

IntArray = npt.NDArray[np.int64]


def message_records(
    channel_id: int,
    log_time_ns: npt.ArrayLike,
    publish_time_ns: npt.ArrayLike,
    pieces: list[Piece],
) -> tuple[npt.NDArray[np.uint8], IntArray]:
    """MCAP Message records of one channel, one per row of ``pieces``.

    Parameters
    ----------
    channel_id : int
    log_time_ns, publish_time_ns : array_like of shape (n,), int
    pieces : list of Piece
        The serialised message of each row (see :mod:`._wire`).

    Returns
    -------
    records : ndarray of shape (n_bytes,), uint8
    offsets : ndarray of shape (n + 1,), int64
        Record ``i`` is ``records[offsets[i]:offsets[i + 1]]``.
    """
    log = np.asarray(log_time_ns, dtype=np.int64)
    n = log.size
    data_len = np.zeros(n, dtype=np.int64)
    for p in pieces:
        data_len += p.lengths
    header = [
        fixed_piece([int(Opcode.MESSAGE)], "u1"),
        Piece(fixed_piece(data_len + (_MESSAGE_HEAD - 9), "<u8").data, np.array([8])),
        fixed_piece([channel_id], "<u2"),
        fixed_piece([0], "<u4"),  # sequence
        Piece(fixed_piece(log, "<u8").data, np.array([8])),
        Piece(fixed_piece(np.asarray(publish_time_ns, dtype=np.int64), "<u8").data, np.array([8])),
    ]
    return assemble(header + pieces, n)


class BulkWriter:
    """Write an MCAP file in one go (not thread-safe; not for live recording).

    Parameters
    ----------
    stream : binary file
        Positioned at its start.
    chunk_size_bytes : int
        Uncompressed size at which message records are split into chunks.
    compression_level : int
        zstd level of new chunks.
    library : str
        The header's library string.
    profile : str
    """

    def __init__(
        self,
        stream: IO[bytes],
        *,
        chunk_size_bytes: int = 4 << 20,
        compression_level: int = 1,
        library: str = "",
        profile: str = "",
    ) -> None:
        import zstandard

        self._stream = stream
        self._chunk_size = int(chunk_size_bytes)
        self._zstd = zstandard.ZstdCompressor(level=compression_level)
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._chunk_indexes: list[ChunkIndex] = []
        self._attachment_indexes: list[AttachmentIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._counts: dict[int, int] = defaultdict(int)
        self._start: int | None = None
        self._end = 0
        self._pos = 0
        self._write(MCAP_MAGIC)
        self._record(Header(profile=profile, library=library))

    # -- low level ---------------------------------------------------------------------

    def _write(self, data: bytes | memoryview) -> None:
        self._stream.write(data)
        self._pos += len(data)

    def _record(self, record: Header | Metadata | Schema | Channel | Attachment | DataEnd) -> int:
        builder = RecordBuilder()
        record.write(builder)
        data = builder.end()
        at = self._pos
        self._write(data)
        return at

    def _times(self, start: int, end: int) -> None:
        self._start = start if self._start is None else min(self._start, start)
        self._end = max(self._end, end)

    # -- records -----------------------------------------------------------------------

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """A Metadata record (string pairs)."""
        at = self._record(Metadata(name=name, metadata=dict(data)))
        self._metadata_indexes.append(MetadataIndex(offset=at, length=self._pos - at, name=name))

    def add_schema(self, schema: Schema) -> None:
        """A Schema record, with the id it has (ids must be unique and non-zero)."""
        if schema.id in self._schemas:
            raise ValueError(f"schema id {schema.id} written twice")
        self._schemas[schema.id] = schema
        self._record(schema)

    def add_channel(self, channel: Channel) -> None:
        """A Channel record, with the id it has."""
        if channel.id in self._channels:
            raise ValueError(f"channel id {channel.id} written twice")
        self._channels[channel.id] = channel
        self._record(channel)

    def add_attachment(
        self, name: str, data: bytes, *, media_type: str, log_time_ns: int = 0
    ) -> None:
        """An Attachment record."""
        at = self._record(
            Attachment(
                create_time=log_time_ns,
                log_time=log_time_ns,
                name=name,
                media_type=media_type,
                data=data,
            )
        )
        self._attachment_indexes.append(
            AttachmentIndex(
                offset=at,
                length=self._pos - at,
                create_time=log_time_ns,
                log_time=log_time_ns,
                data_size=len(data),
                name=name,
                media_type=media_type,
            )
        )

    def add_messages(
        self,
        channel_id: int,
        records: npt.NDArray[np.uint8],
        offsets: IntArray,
        log_time_ns: npt.ArrayLike,
    ) -> None:
        """Message records of one channel (from :func:`message_records`), in chunks.

        Parameters
        ----------
        channel_id : int
            A channel added before.
        records : ndarray of shape (n_bytes,), uint8
        offsets : ndarray of shape (n + 1,), int64
        log_time_ns : array_like of shape (n,), int
        """
        if channel_id not in self._channels:
            raise ValueError(f"channel {channel_id} is not registered")
        log = np.asarray(log_time_ns, dtype=np.int64)
        n = log.size
        a = 0
        while a < n:
            # the first record boundary past the chunk size (at least one message)
            b = int(np.searchsorted(offsets, offsets[a] + self._chunk_size, side="right"))
            b = min(max(b, a + 1), n)
            data = records[offsets[a] : offsets[b]]
            index = np.empty((b - a, 2), dtype="<u8")
            index[:, 0] = log[a:b]
            index[:, 1] = offsets[a:b] - offsets[a]
            t = log[a:b]
            self._chunk(data, int(t.min()), int(t.max()), {channel_id: index})
            self._counts[channel_id] += b - a
            a = b

    def _chunk(
        self,
        data: npt.NDArray[np.uint8],
        start: int,
        end: int,
        indexes: Mapping[int, npt.NDArray[np.uint64]],
    ) -> None:
        raw = np.ascontiguousarray(data, dtype=np.uint8).data
        compressed = self._zstd.compress(raw)
        comp = b"zstd"
        head = _CHUNK_HEAD.pack(
            int(Opcode.CHUNK),
            8 + 8 + 8 + 4 + 4 + len(comp) + 8 + len(compressed),
            start,
            end,
            len(raw),
            zlib.crc32(raw),
            len(comp),
        )
        chunk_at = self._pos
        self._write(head + comp + struct.pack("<Q", len(compressed)))
        self._write(compressed)
        chunk_length = self._pos - chunk_at
        index_at = self._pos
        offsets: dict[int, int] = {}
        for cid, pairs in indexes.items():
            offsets[cid] = self._pos
            body = np.ascontiguousarray(pairs, dtype="<u8").tobytes()
            self._write(
                struct.pack("<BQHI", int(Opcode.MESSAGE_INDEX), 2 + 4 + len(body), cid, len(body))
                + body
            )
        self._chunk_indexes.append(
            ChunkIndex(
                message_start_time=start,
                message_end_time=end,
                chunk_start_offset=chunk_at,
                chunk_length=chunk_length,
                message_index_offsets=offsets,
                message_index_length=self._pos - index_at,
                compression="zstd",
                compressed_size=len(compressed),
                uncompressed_size=len(raw),
            )
        )
        self._times(start, end)

    def copy_chunk(self, block: bytes, index: ChunkIndex, counts: Mapping[int, int]) -> None:
        """A chunk of another file and its message indexes, copied byte for byte.

        Parameters
        ----------
        block : bytes
            The Chunk record followed by its MessageIndex records, as in the source.
        index : ChunkIndex
            The source's index of that chunk (offsets in the source file).
        counts : mapping of int to int
            Messages per channel in the chunk. Every channel must be added here first,
            with the same id as in the source.
        """
        missing = set(counts) - set(self._channels)
        if missing:
            raise ValueError(f"channels {sorted(missing)} are not registered")
        shift = self._pos - index.chunk_start_offset
        self._write(block)
        self._chunk_indexes.append(
            ChunkIndex(
                message_start_time=index.message_start_time,
                message_end_time=index.message_end_time,
                chunk_start_offset=index.chunk_start_offset + shift,
                chunk_length=index.chunk_length,
                message_index_offsets={
                    cid: at + shift for cid, at in index.message_index_offsets.items()
                },
                message_index_length=index.message_index_length,
                compression=index.compression,
                compressed_size=index.compressed_size,
                uncompressed_size=index.uncompressed_size,
            )
        )
        for cid, k in counts.items():
            self._counts[cid] += k
        if any(counts.values()):
            self._times(index.message_start_time, index.message_end_time)

    def add_chunk(
        self,
        data: bytes | npt.NDArray[np.uint8],
        indexes: Mapping[int, npt.NDArray[np.uint64]],
    ) -> None:
        """One chunk of records already laid out (e.g. a source chunk with records removed).

        ``indexes`` maps each channel to its ``(n, 2)`` array of (log time, offset in
        ``data``); an empty mapping writes nothing.
        """
        pairs = [p for p in indexes.values() if len(p)]
        if not pairs:
            return
        times = np.concatenate([p[:, 0] for p in pairs]).astype(np.int64)
        self._chunk(
            np.frombuffer(data, dtype=np.uint8) if isinstance(data, bytes) else data,
            int(times.min()),
            int(times.max()),
            {cid: p for cid, p in indexes.items() if len(p)},
        )
        for cid, p in indexes.items():
            self._counts[cid] += len(p)

    # -- end ---------------------------------------------------------------------------

    def finish(self) -> None:
        """Write DataEnd, the summary section, the footer and the closing magic."""
        self._record(DataEnd(data_section_crc=0))
        summary_start = self._pos
        builder = RecordBuilder()
        offsets: list[SummaryOffset] = []

        def group(opcode: Opcode, records: list[object]) -> None:
            if not records and opcode not in (Opcode.STATISTICS,):
                return
            start = builder.count
            for rec in records:
                rec.write(builder)  # type: ignore[attr-defined]
            offsets.append(
                SummaryOffset(
                    group_opcode=opcode,
                    group_start=summary_start + start,
                    group_length=builder.count - start,
                )
            )

        stats = Statistics(
            message_count=sum(self._counts.values()),
            schema_count=len(self._schemas),
            channel_count=len(self._channels),
            attachment_count=len(self._attachment_indexes),
            metadata_count=len(self._metadata_indexes),
            chunk_count=len(self._chunk_indexes),
            message_start_time=self._start or 0,
            message_end_time=self._end,
            channel_message_counts={k: v for k, v in sorted(self._counts.items()) if v},
        )
        group(Opcode.SCHEMA, list(self._schemas.values()))
        group(Opcode.CHANNEL, list(self._channels.values()))
        group(Opcode.STATISTICS, [stats])
        group(Opcode.CHUNK_INDEX, list(self._chunk_indexes))
        group(Opcode.ATTACHMENT_INDEX, list(self._attachment_indexes))
        group(Opcode.METADATA_INDEX, list(self._metadata_indexes))
        summary_offset_start = summary_start + builder.count
        for off in offsets:
            off.write(builder)
        summary = builder.end()
        crc = zlib.crc32(summary)
        crc = zlib.crc32(
            struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, summary_offset_start), crc
        )
        self._write(summary)
        footer = RecordBuilder()
        Footer(
            summary_start=summary_start,
            summary_offset_start=summary_offset_start,
            summary_crc=crc,
        ).write(footer)
        self._write(footer.end())
        self._write(MCAP_MAGIC)


def copy_chunks(
    f: BinaryIO,
    path: Path,
    summary: Summary,
    w: BulkWriter,
    *,
    drop: Set[int],
    crc_checked: Set[int] = frozenset(),
) -> None:
    """Every chunk of the file ``f`` (``path``, for messages) into ``w`` in file order, byte
    for byte (its CRC checked unless its start offset is in ``crc_checked``: read and
    checked already, e.g. ``DatasetReader.crc_checked_chunks``), but those holding
    messages of the channels in ``drop``: those are rebuilt without them. The channels
    must be added to ``w`` first.

    Raises
    ------
    CorruptDatasetError
        A chunk or its message index is damaged (the message names the chunk's offset).
    """
    for c in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
        f.seek(c.chunk_start_offset)
        block = f.read(c.chunk_length + c.message_index_length)
        try:
            _copy_chunk(block, c, w, drop=drop, crc_checked=c.chunk_start_offset in crc_checked)
        except Exception as exc:  # damaged bytes of any kind: a finding, not a traceback
            at = c.chunk_start_offset
            raise CorruptDatasetError(
                f"{path}: damaged chunk at byte {at} ({exc}); {recover_hint(path)}",
                path=str(path),
                offset=at,
            ) from exc


def _copy_chunk(
    block: bytes, c: ChunkIndex, w: BulkWriter, *, drop: Set[int], crc_checked: bool
) -> None:
    """One chunk (and its message indexes, ``block``) into ``w``, without the message
    records of the channels in ``drop``."""
    indexes = {}
    for cid, at in c.message_index_offsets.items():
        found, pairs = message_index(block, at - c.chunk_start_offset)
        if found != cid:
            raise ValueError(f"message index of channel {cid} names channel {found}")
        if pairs.size and int(pairs[:, 1].max()) + _MESSAGE_HEAD > c.uncompressed_size:
            raise ValueError(f"the message index of channel {cid} points outside its chunk")
        indexes[cid] = pairs
    if not drop & set(indexes):
        if not crc_checked:
            # decompressed only for its CRC: a flipped bit is an error here, not a damaged
            # chunk passed on under a new file's name (0.18 s per 107 MB of records)
            decompress_chunk(memoryview(block)[: c.chunk_length])
        w.copy_chunk(block, c, {cid: len(p) for cid, p in indexes.items()})
        return
    # rebuild this chunk without the dropped channels' message records
    data, _, _ = decompress_chunk(memoryview(block)[: c.chunk_length])
    buf = np.frombuffer(data, dtype=np.uint8)
    keep = np.ones(buf.size, dtype=bool)
    for cid in drop & set(indexes):
        rel = np.sort(indexes[cid][:, 1].astype(np.int64))
        check_message_positions(buf, rel, cid, f"channel {cid}")
        for off in rel.tolist():
            keep[off : off + 9 + int(buf[off + 1 : off + 9].view("<u8")[0])] = False
    shift = np.cumsum(~keep)  # bytes removed up to and including each position
    kept = {
        cid: np.stack(
            [p[:, 0], p[:, 1] - shift[p[:, 1].astype(np.int64)].astype(np.uint64)], axis=1
        )
        for cid, p in indexes.items()
        if cid not in drop
    }
    w.add_chunk(buf[keep], kept)
