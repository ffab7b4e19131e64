"""``recover``: rewrite a truncated or damaged MCAP file into a valid one."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Footer, Header, Message, Metadata, Schema
from mcap.writer import CompressionType, Writer

from .. import __version__
from ._atomic import atomic_output
from ._errors import CorruptDatasetError
from ._info import check_dataset_path
from ._scan import ScanDamage, ScanSkipped, scan_records
from ._topics import PROFILE

__all__ = ["METADATA_RECOVERY", "RecoverResult", "recover"]

#: Metadata record a recovered file gains: where the source stopped and why.
METADATA_RECOVERY = "armcap.recovery"


@dataclass(frozen=True, slots=True)
class RecoverResult:
    """What :func:`recover` kept.

    Attributes
    ----------
    source, output : str
        The damaged input and the valid file written.
    messages : mapping of str to int
        Messages kept per topic.
    complete : bool
        True when the input was intact to its footer (nothing was lost).
    stopped_at : int or None
        Byte offset of the first unreadable record; None when complete.
    reason : str
        Why reading stopped ("" when complete).
    source_size_bytes : int
    last_log_time_ns : int or None
        Latest ``log_time`` kept.
    skipped : tuple of (int, str)
        Byte offset and reason of each damaged chunk skipped (its messages are lost; what
        follows it was kept).
    orphaned_messages : int
        Messages dropped because their channel is defined nowhere in what could be read
        (e.g. in a skipped chunk, of a file without an intact summary section).
    """

    source: str
    output: str
    messages: Mapping[str, int]
    complete: bool
    stopped_at: int | None
    reason: str
    source_size_bytes: int
    last_log_time_ns: int | None
    skipped: tuple[tuple[int, str], ...] = ()
    orphaned_messages: int = 0

    @property
    def messages_total(self) -> int:
        """Messages kept over all topics."""
        return sum(self.messages.values())


def _default_out(path: Path) -> Path:
    return path.with_name(f"{path.stem}.recovered{path.suffix or '.mcap'}")


def recover(
    path: str | Path, out: str | Path | None = None, *, chunk_size_bytes: int = 1 << 20
) -> RecoverResult:
    """Rewrite the intact part of an MCAP file as a new, valid file.

    The file is read record by record (chunks are decompressed and CRC-checked); every
    schema, channel, metadata record, attachment and message before the first damaged
    record is kept, in order, and reading stops there. A chunk whose bytes are all there
    but damaged (it does not decompress or fails its CRC) is skipped instead, and reading
    goes on after it; the channels and schemas it defined are then taken from the file's
    summary section, when that is intact. The output gets a fresh summary
    section and an ``armcap.recovery`` metadata record saying where the source stopped.
    It is written to a temporary file and renamed, so a failure never leaves a partial
    output; ``out`` may equal ``path`` to repair in place.

    Parameters
    ----------
    path : str or Path
        The damaged (or intact) file.
    out : str or Path, optional
        Output file; defaults to ``<name>.recovered.mcap`` beside the input.
    chunk_size_bytes : int
        Chunk size of the output.

    Returns
    -------
    RecoverResult

    Raises
    ------
    CorruptDatasetError
        The input is not an MCAP file at all (wrong magic).
    DatasetWriteError
        The output cannot be written.
    """
    path = check_dataset_path(path)
    out_path = Path(out) if out is not None else _default_out(path)
    size = path.stat().st_size
    counts: dict[str, int] = {}
    last_time: int | None = None
    damage: ScanDamage | None = None
    skipped: list[ScanSkipped] = []
    orphaned = 0
    summary_schemas, summary_channels = _summary_records(path)
    with atomic_output(out_path) as dst, path.open("rb") as src:
        writer = Writer(dst, chunk_size=chunk_size_bytes, compression=CompressionType.ZSTD)
        schema_ids: dict[int, int] = {}
        channels: dict[int, tuple[int, str]] = {}
        started = False

        def add_schema(schema: Schema) -> None:
            if schema.id not in schema_ids:
                schema_ids[schema.id] = writer.register_schema(
                    schema.name, schema.encoding, schema.data
                )

        def add_channel(channel: Channel) -> None:
            if channel.id not in channels:
                schema_id = schema_ids.get(channel.schema_id, 0)
                new_id = writer.register_channel(
                    channel.topic, channel.message_encoding, schema_id, dict(channel.metadata)
                )
                channels[channel.id] = (new_id, channel.topic)

        for item in scan_records(src, file_size=size, skip_damaged_chunks=True):
            if isinstance(item, ScanDamage):
                damage = item
                break
            if isinstance(item, ScanSkipped):
                skipped.append(item)
                continue
            rec = item.record
            if isinstance(rec, Header):
                writer.start(profile=rec.profile or PROFILE, library=rec.library)
                started = True
                continue
            if not started:  # a header is the first record of every valid file
                writer.start(profile=PROFILE, library=f"armcap {__version__}")
                started = True
            if isinstance(rec, Message):
                if rec.channel_id not in channels and rec.channel_id in summary_channels:
                    # defined in a skipped chunk: register it from the summary section
                    channel = summary_channels[rec.channel_id]
                    if channel.schema_id in summary_schemas:
                        add_schema(summary_schemas[channel.schema_id])
                    add_channel(channel)
                if rec.channel_id not in channels:
                    orphaned += 1
                    continue
                new_id, topic = channels[rec.channel_id]
                writer.add_message(
                    new_id,
                    log_time=rec.log_time,
                    data=rec.data,
                    publish_time=rec.publish_time,
                    sequence=rec.sequence,
                )
                counts[topic] = counts.get(topic, 0) + 1
                last_time = rec.log_time if last_time is None else max(last_time, rec.log_time)
            elif isinstance(rec, Schema):
                add_schema(rec)
            elif isinstance(rec, Channel):
                add_channel(rec)
            elif isinstance(rec, Metadata):
                if rec.name != METADATA_RECOVERY:
                    writer.add_metadata(rec.name, dict(rec.metadata))
            elif isinstance(rec, Attachment):
                writer.add_attachment(
                    rec.create_time, rec.log_time, rec.name, rec.media_type, rec.data
                )
            elif isinstance(rec, Footer):
                break
        if damage is not None and damage.offset == 0:
            raise CorruptDatasetError(
                f"{path}: {damage.reason}; nothing to recover", path=str(path), offset=0
            )
        if not started:
            writer.start(profile=PROFILE, library=f"armcap {__version__}")
        complete = damage is None and not skipped
        writer.add_metadata(
            METADATA_RECOVERY,
            {
                "source": path.name,
                "source_size_bytes": str(size),
                "complete": "true" if complete else "false",
                "stopped_at": "" if damage is None else str(damage.offset),
                "reason": "" if damage is None else damage.reason,
                "messages_kept": str(sum(counts.values())),
                "skipped_chunks_at": ",".join(str(k.offset) for k in skipped),
                "skipped_reason": skipped[0].reason if skipped else "",
                "orphaned_messages": str(orphaned),
            },
        )
        writer.finish()
    return RecoverResult(
        source=str(path),
        output=str(out_path),
        messages=MappingProxyType(counts),
        complete=complete,
        stopped_at=None if damage is None else damage.offset,
        reason="" if damage is None else damage.reason,
        source_size_bytes=size,
        last_log_time_ns=last_time,
        skipped=tuple((k.offset, k.reason) for k in skipped),
        orphaned_messages=orphaned,
    )


def _summary_records(path: Path) -> tuple[dict[int, Schema], dict[int, Channel]]:
    """Schemas and channels of the file's summary section; empty when it is unreadable
    (a truncated file has none)."""
    try:
        with path.open("rb") as f:
            summary = make_reader(f).get_summary()
    except Exception:  # no or a damaged summary section: the scan's records only
        return {}, {}
    if summary is None:
        return {}, {}
    return dict(summary.schemas), dict(summary.channels)
