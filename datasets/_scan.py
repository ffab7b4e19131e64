"""A damage-tolerant sequential scan of an MCAP file, record by record.

Unlike ``mcap.stream_reader.StreamReader``, which raises whatever the damage happens to
trigger (``struct.error``, a zstd error, ``EndOfFile``), this scan checks each record's
length against the bytes that are left, validates each chunk's CRC, and stops at the
first record it cannot read, saying where and why. Of a chunk cut short by the end of
the file (a truncated copy, a full disk) it still yields the whole records at its start.
With ``skip_damaged_chunks`` (what ``recover`` uses) a chunk whose bytes are all there but
do not decompress or fail their CRC (bit rot, a bad copy) is skipped with a
:class:`ScanSkipped` item and the scan goes on to the next record, as long as that one
starts with a known opcode (else its length is damaged too, and the scan stops).
:func:`scan_records` is what ``dataset info`` falls back to without a summary section and
what ``recover`` rebuilds from.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from io import BytesIO
from typing import Any, BinaryIO, Literal, overload

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    Channel,
    Chunk,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Message,
    Metadata,
    Schema,
)

__all__ = ["MCAP_MAGIC", "ScanDamage", "ScanItem", "ScanSkipped", "scan_records"]

MCAP_MAGIC = bytes((137, 77, 67, 65, 80, 48, 13, 10))
_RECORD_PREFIX = struct.Struct("<BQ")

_PARSED: dict[int, Any] = {
    Opcode.HEADER: Header,
    Opcode.FOOTER: Footer,
    Opcode.SCHEMA: Schema,
    Opcode.CHANNEL: Channel,
    Opcode.METADATA: Metadata,
    Opcode.ATTACHMENT: Attachment,
    Opcode.DATA_END: DataEnd,
}


@dataclass(frozen=True, slots=True)
class ScanItem:
    """One record of the data section (records inside chunks are unpacked).

    Attributes
    ----------
    offset : int
        Byte offset of the record, or of its chunk for records inside a chunk.
    record : McapRecord
        Header, Schema, Channel, Message, Metadata, Attachment, DataEnd or Footer.
    chunk_end : bool
        True for the last record of a chunk (and for records outside chunks): a point up
        to which everything read so far is complete.
    """

    offset: int
    record: McapRecord
    chunk_end: bool = True


@dataclass(frozen=True, slots=True)
class ScanDamage:
    """Where a scan stopped before the footer.

    Attributes
    ----------
    offset : int
        Byte offset of the first record that could not be read.
    reason : str
        What was wrong, e.g. "file ends inside a Chunk record (needs 52310 bytes, 1204 left)".
    """

    offset: int
    reason: str


@dataclass(frozen=True, slots=True)
class ScanSkipped:
    """A damaged chunk the scan skipped (``skip_damaged_chunks``); its messages are lost.

    Attributes
    ----------
    offset : int
        Byte offset of the chunk record.
    reason : str
        What was wrong with it.
    """

    offset: int
    reason: str


def _parse(opcode: int, payload: bytes) -> McapRecord | None:
    cls = _PARSED.get(opcode)
    stream = ReadDataStream(BytesIO(payload))
    if cls is not None:
        record: McapRecord = cls.read(stream)
        return record
    if opcode == Opcode.MESSAGE:
        message: Message = Message.read(stream, len(payload))
        return message
    if opcode == Opcode.CHUNK:
        chunk: Chunk = Chunk.read(stream)
        return chunk
    return None  # indexes, statistics, summary offsets: not needed by a scan


def _decompress(compression: str, data: bytes, size: int, *, partial: bool = False) -> bytes:
    """A chunk's records from its ``compression``; ``partial``: of a compressed stream
    whose end is missing, as much as its available bytes decode (streaming)."""
    if compression == "zstd":
        import zstandard

        if partial:
            return zstandard.ZstdDecompressor().decompressobj().decompress(data)
        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if compression == "lz4":
        import lz4.frame

        out: bytes = (
            lz4.frame.LZ4FrameDecompressor().decompress(data)
            if partial
            else lz4.frame.decompress(data)
        )
        return out
    if compression == "":
        return data
    raise ValueError(f"unknown chunk compression {compression!r}")


def _chunk_records(chunk: Chunk) -> list[McapRecord]:
    data = _decompress(chunk.compression, chunk.data, chunk.uncompressed_size)
    if len(data) != chunk.uncompressed_size:
        raise ValueError(
            f"chunk decompresses to {len(data)} bytes, expected {chunk.uncompressed_size}"
        )
    if chunk.uncompressed_crc != 0 and zlib.crc32(data) != chunk.uncompressed_crc:
        raise ValueError("chunk CRC mismatch")
    return _records_in(data, strict=True)


def _records_in(data: bytes, *, strict: bool) -> list[McapRecord]:
    """The records of a decompressed chunk, in order. A record cut short at the end is an
    error (``strict``) or where the list stops (a chunk salvaged from a truncated file)."""
    records: list[McapRecord] = []
    pos = 0
    while pos < len(data):
        if pos + 9 > len(data):
            if strict:
                raise ValueError("chunk ends inside a record prefix")
            break
        opcode, length = _RECORD_PREFIX.unpack_from(data, pos)
        if pos + 9 + length > len(data):
            if strict:
                raise ValueError("chunk ends inside a record")
            break
        record = _parse(opcode, data[pos + 9 : pos + 9 + length])
        pos += 9 + length
        if record is not None:
            records.append(record)
    return records


_CHUNK_FIXED = struct.Struct("<QQQII")  # start, end, uncompressed size, CRC, len(compression)


def _salvage_chunk(payload: bytes) -> list[McapRecord]:
    """The complete records at the start of a chunk whose end is missing (a truncated file).

    A streaming decompressor gives the prefix of the records that the available bytes
    encode; those records are whole and in order, but the chunk's CRC, which covers the
    missing part too, cannot check them: damage inside them on top of the truncation
    would go unnoticed (the scan's reason says so). A decoding error salvages nothing.
    """
    try:
        if len(payload) < _CHUNK_FIXED.size:
            return []
        *_, size, _, compression_len = _CHUNK_FIXED.unpack_from(payload)
        pos = _CHUNK_FIXED.size
        compression = payload[pos : pos + compression_len].decode("utf-8")
        pos += compression_len + 8  # the records' length, which the truncation broke
        data = _decompress(compression, payload[pos:], size, partial=True)
        return _records_in(data, strict=False)
    except Exception:  # damage beyond truncation: keep nothing of this chunk
        return []


@overload
def scan_records(
    f: BinaryIO, *, file_size: int, skip_damaged_chunks: Literal[False] = False
) -> Iterator[ScanItem | ScanDamage]: ...


@overload
def scan_records(
    f: BinaryIO, *, file_size: int, skip_damaged_chunks: bool
) -> Iterator[ScanItem | ScanSkipped | ScanDamage]: ...


def scan_records(
    f: BinaryIO, *, file_size: int, skip_damaged_chunks: bool = False
) -> Iterator[ScanItem | ScanSkipped | ScanDamage]:
    """Yield the records of an MCAP stream in file order; a final ScanDamage on damage.

    Parameters
    ----------
    f : binary file
        Positioned at the start of the file.
    file_size : int
        Its size in bytes (lengths are checked against it before reading).
    skip_damaged_chunks : bool
        Skip a whole chunk that cannot be read (module docstring) instead of stopping.

    Yields
    ------
    ScanItem
        Each readable record; a Footer item ends a complete file.
    ScanSkipped
        A damaged chunk skipped (only with ``skip_damaged_chunks``).
    ScanDamage
        Last item when the file stops early or a record cannot be read.
    """
    magic = f.read(8)
    if magic != MCAP_MAGIC:
        found = "an empty file" if not magic else f"bytes {magic[:8]!r}"
        yield ScanDamage(0, f"not an MCAP file (expected the MCAP magic, found {found})")
        return
    offset = 8
    after_skip = False
    while True:
        prefix = f.read(9)
        if len(prefix) < 9:
            what = "ends" if not prefix else "ends inside a record prefix"
            yield ScanDamage(offset, f"file {what} at byte {offset + len(prefix)} without a footer")
            return
        opcode, length = _RECORD_PREFIX.unpack(prefix)
        left = file_size - offset - 9
        name = (
            "".join(w.title() for w in Opcode(opcode).name.split("_"))
            if opcode in Opcode._value2member_map_
            else "unknown"
        )
        if after_skip and name == "unknown":
            yield ScanDamage(
                offset,
                f"unknown record (opcode {opcode}) at byte {offset}, after a damaged chunk: "
                "the chunk's length is damaged too",
            )
            return
        after_skip = False
        if length > left:
            reason = (
                f"file ends inside a {name} record at byte {offset} "
                f"(needs {length} bytes, {max(left, 0)} left)"
            )
            if opcode == Opcode.CHUNK:
                salvaged = _salvage_chunk(f.read(max(left, 0)))
                n_messages = sum(isinstance(r, Message) for r in salvaged)
                for i, rec in enumerate(salvaged):
                    yield ScanItem(offset, rec, chunk_end=i == len(salvaged) - 1)
                if n_messages:
                    reason += (
                        f"; its first {n_messages} messages are whole "
                        "(not CRC-checked: the checksum covers the missing part)"
                    )
            yield ScanDamage(offset, reason)
            return
        payload = f.read(length)
        try:
            record = _parse(opcode, payload)
            inner = _chunk_records(record) if isinstance(record, Chunk) else None
        except Exception as exc:  # any parse failure is damage at this record
            reason = f"unreadable {name} record at byte {offset}: {exc}"
            if not (skip_damaged_chunks and opcode == Opcode.CHUNK):
                yield ScanDamage(offset, reason)
                return
            yield ScanSkipped(offset, reason)
            offset += 9 + length
            after_skip = True
            continue
        if inner is not None:
            for i, rec in enumerate(inner):
                yield ScanItem(offset, rec, chunk_end=i == len(inner) - 1)
        elif record is not None:
            yield ScanItem(offset, record)
        offset += 9 + length
        if isinstance(record, Footer):
            tail = f.read(8)
            if tail != MCAP_MAGIC:
                yield ScanDamage(
                    offset, f"footer at byte {offset - 9 - length} has no closing magic"
                )
            return
