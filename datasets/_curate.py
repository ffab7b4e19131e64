"""Curation: trim, split at segments, merge, and rewrite the segments of MCAP datasets.

Every operation copies the records it keeps byte for byte (message data, schemas,
channels, metadata, attachments) into a new file, so nothing is re-encoded and a message
keeps its exact ``log_time`` and ``publish_time``. Outputs are written to a temporary file
beside the target and renamed when complete: a failure never leaves a partial output, and
the output may replace its own input.

Time windows are half-open, ``start <= log_time < end``. The command-line ``trim``
takes seconds relative to the file's first message (``DatasetInfo.start_ns``).
Each output gains an ``armcap.curation`` metadata record saying what was done.
"""

from __future__ import annotations

import dataclasses
import heapq
import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from mcap.records import Channel, Message, Schema
from mcap.writer import CompressionType, Writer

from .. import __version__
from ._atomic import atomic_output as _atomic_output
from ._errors import DatasetError
from ._info import DatasetInfo, check_dataset_path
from ._reader import DatasetReader
from ._schemas import Segment, segment_sigma_s
from ._topics import METADATA_SESSION, PROFILE, TOPIC_CALIBRATION, TOPIC_SEGMENTS, TOPIC_SESSION

__all__ = [
    "METADATA_CURATION",
    "METADATA_SEGMENTATION",
    "MergeConflictError",
    "SegmentRecord",
    "merge",
    "read_segments",
    "split",
    "trim",
    "write_segments",
]

#: Metadata record added by every curation step.
METADATA_CURATION = "armcap.curation"
#: Metadata record of how the ``/segments`` were made (:func:`write_segments`' ``method``):
#: carried by trim, split and merge like any other record, replaced by the next
#: ``write_segments``.
METADATA_SEGMENTATION = "armcap.segmentation"
#: Topics that describe the whole session rather than a moment: always carried over and
#: stamped at the start of the output's window.
_STATIC_TOPICS = (TOPIC_SESSION, TOPIC_CALIBRATION)
#: Session keys that must agree for files to be merged (unless forced).
_IDENTITY_KEYS = ("subject", "task", "arm")


class MergeConflictError(DatasetError):
    """Files to merge describe different sessions (subject, task, arm or calibration).

    Attributes
    ----------
    key : str
        The conflicting session key (or ``"attachment:<name>"``).
    values : tuple of str
        The values found, in file order.
    """

    def __init__(self, message: str, *, path: str | None, key: str, values: tuple[str, ...]):
        super().__init__(message, path=path)
        self.key = key
        self.values = values


@dataclass(frozen=True, slots=True)
class SegmentRecord:
    """One ``/segments`` record.

    Attributes
    ----------
    index : int
    start_ns, end_ns : int
        On the file's ``log_time`` base.
    label : str
    peak_speed_m_s : float
    start_sigma_s, end_sigma_s : float
        Standard errors of the start and end (seconds, from the segmentation's fit);
        NaN where not known.
    """

    index: int
    start_ns: int
    end_ns: int
    label: str = ""
    peak_speed_m_s: float = float("nan")
    start_sigma_s: float = float("nan")
    end_sigma_s: float = float("nan")


# -- writing ----------------------------------------------------------------------------


class _Copier:
    """Copy records into an MCAP writer, registering schemas/channels once per topic."""

    def __init__(
        self,
        stream: IO[bytes],
        *,
        metadata: Mapping[str, Mapping[str, str]],
        attachments: Sequence[tuple[str, str, bytes, int]],
        curation: Mapping[str, str],
        library: str = "",
    ) -> None:
        self.writer = Writer(stream, chunk_size=1 << 20, compression=CompressionType.ZSTD)
        self.writer.start(profile=PROFILE, library=library or f"armcap {__version__}")
        # Metadata and attachments (the calibration) before the messages: a copy cut short
        # keeps them for 'dataset recover', which keeps only the records before the damage.
        for name, record in metadata.items():
            if name != METADATA_CURATION:
                self.writer.add_metadata(name, dict(record))
        self.writer.add_metadata(METADATA_CURATION, dict(curation))
        for att_name, media_type, blob, log_time in attachments:
            self.writer.add_attachment(log_time, log_time, att_name, media_type, blob)
        self._channels: dict[str, tuple[int, str]] = {}  # topic -> (id, schema name)
        self._schemas: dict[tuple[str, bytes], int] = {}
        self.counts: dict[str, int] = {}

    def channel(self, path: str, schema: Schema | None, channel: Channel) -> int:
        known = self._channels.get(channel.topic)
        name = schema.name if schema is not None else ""
        if known is not None:
            if known[1] != name:
                raise DatasetError(
                    f"{path}: topic '{channel.topic}' has schema {name}, the output already "
                    f"has it as {known[1]}",
                    path=path,
                )
            return known[0]
        schema_id = 0
        if schema is not None:
            key = (schema.name, bytes(schema.data))
            if key not in self._schemas:
                self._schemas[key] = self.writer.register_schema(
                    schema.name, schema.encoding, schema.data
                )
            schema_id = self._schemas[key]
        cid = self.writer.register_channel(
            channel.topic, channel.message_encoding, schema_id, dict(channel.metadata)
        )
        self._channels[channel.topic] = (cid, name)
        return cid

    def message(
        self, channel_id: int, topic: str, msg: Message, *, log_time: int | None = None
    ) -> None:
        t = msg.log_time if log_time is None else log_time
        self.writer.add_message(
            channel_id,
            log_time=t,
            data=msg.data,
            publish_time=msg.publish_time if log_time is None else max(msg.publish_time, 0),
            sequence=msg.sequence,
        )
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def finish(self) -> None:
        self.writer.finish()


def _attachments(path: Path) -> list[tuple[str, str, bytes, int]]:
    from mcap.reader import SeekingReader

    out = []
    with path.open("rb") as f:
        for att in SeekingReader(f).iter_attachments():
            out.append((att.name, att.media_type, bytes(att.data), int(att.log_time)))
    return out


def _segment_message(seg: SegmentRecord) -> bytes:
    sigmas = {
        name: value
        for name, value in (("start_sigma_s", seg.start_sigma_s), ("end_sigma_s", seg.end_sigma_s))
        if math.isfinite(value)
    }
    msg = Segment(
        index=seg.index,
        start_ns=seg.start_ns,
        end_ns=seg.end_ns,
        label=seg.label,
        peak_speed_m_s=seg.peak_speed_m_s,
        **sigmas,
    )
    return bytes(msg.SerializeToString())


def _segment_records(schema_id: int, channel_id: int) -> tuple[Schema, Channel]:
    """The ``/segments`` Schema and Channel records, with these ids."""
    from ._schemas import file_descriptor_set
    from ._topics import MESSAGE_ENCODING, SCHEMA_ENCODING, SCHEMA_VERSION

    schema = Schema(
        id=schema_id,
        name=Segment.DESCRIPTOR.full_name,
        encoding=SCHEMA_ENCODING,
        data=file_descriptor_set(Segment).SerializeToString(),
    )
    channel = Channel(
        id=channel_id,
        topic=TOPIC_SEGMENTS,
        message_encoding=MESSAGE_ENCODING,
        schema_id=schema_id,
        metadata={"schema_version": str(SCHEMA_VERSION)},
    )
    return schema, channel


def _segment_channel(copier: _Copier, path: str) -> int:
    return copier.channel(path, *_segment_records(0, 0))


def _write_segments(copier: _Copier, path: str, segments: Sequence[SegmentRecord]) -> None:
    if not segments:
        return
    cid = _segment_channel(copier, path)
    for seg in segments:
        data = _segment_message(seg)
        msg = Message(
            channel_id=cid,
            sequence=seg.index,
            log_time=seg.start_ns,
            publish_time=seg.start_ns,
            data=data,
        )
        copier.message(cid, TOPIC_SEGMENTS, msg)


# -- reading ----------------------------------------------------------------------------


def read_segments(path: str | Path) -> tuple[SegmentRecord, ...]:
    """The ``/segments`` records of a file, in time order (empty without the topic)."""
    with DatasetReader(path) as reader:
        if TOPIC_SEGMENTS not in reader.info.topics:
            return ()
        out = [
            SegmentRecord(
                int(m.message.index),
                int(m.message.start_ns),
                int(m.message.end_ns),
                str(m.message.label),
                float(m.message.peak_speed_m_s),
                segment_sigma_s(m.message, "start_sigma_s"),
                segment_sigma_s(m.message, "end_sigma_s"),
            )
            for m in reader.topic_messages(TOPIC_SEGMENTS)
        ]
    return tuple(sorted(out, key=lambda s: (s.start_ns, s.index)))


def _changed_metadata(
    info: DatasetInfo, changes: Mapping[str, Mapping[str, str] | None]
) -> dict[str, dict[str, str]]:
    """The file's metadata records but for ``changes`` (a record set to a new value, or
    left out where None)."""
    metadata = {k: dict(v) for k, v in info.metadata.items()}
    for name, record in changes.items():
        metadata.pop(name, None)
        if record is not None:
            metadata[name] = dict(record)
    return metadata


def _copy_window(
    src: Path,
    out: Path,
    *,
    start_ns: int | None,
    end_ns: int | None,
    segments: Sequence[SegmentRecord] | None,
    curation: Mapping[str, str],
    metadata_changes: Mapping[str, Mapping[str, str] | None] | None = None,
) -> DatasetInfo:
    """Copy ``src`` restricted to ``[start_ns, end_ns)`` into ``out`` (atomically), its
    metadata records as they are but for ``metadata_changes`` (a record set to a new
    value, or left out where None)."""
    from ._info import dataset_info

    with DatasetReader(src) as reader:
        info = reader.info
        lo = info.start_ns if start_ns is None else start_ns
        metadata = _changed_metadata(info, metadata_changes or {})
        attachments = _attachments(src) if info.attachments else []
        with _atomic_output(out) as stream:
            copier = _Copier(
                stream,
                metadata=metadata,
                attachments=attachments,
                curation=curation,
                library=info.library,
            )
            # Static topics first, stamped at the window start (they describe the session).
            static = [t for t in _STATIC_TOPICS if t in info.topics]
            for schema, channel, msg in reader._raw(static, None, None):
                cid = copier.channel(str(src), schema, channel)
                t = msg.log_time if lo is None else max(msg.log_time, lo)
                if end_ns is not None:
                    t = min(t, end_ns - 1)
                copier.message(cid, channel.topic, msg, log_time=t)
            others = [t for t in info.topics if t not in static and t != TOPIC_SEGMENTS]
            for schema, channel, msg in reader._raw(others, start_ns, end_ns):
                copier.message(copier.channel(str(src), schema, channel), channel.topic, msg)
            if segments is None:
                segments = [
                    s
                    for s in read_segments(src)
                    if (start_ns is None or s.start_ns >= start_ns)
                    and (end_ns is None or s.end_ns <= end_ns)
                ]
                segments = [dataclasses.replace(s, index=i) for i, s in enumerate(segments)]
            _write_segments(copier, str(src), segments)
            copier.finish()
    return dataset_info(out)


def _window_ns(info: DatasetInfo, start_s: float, end_s: float) -> tuple[int, int]:
    if info.start_ns is None:
        raise DatasetError(f"{info.path}: has no messages to trim", path=info.path)
    if not (0 <= start_s < end_s):
        raise DatasetError(
            f"{info.path}: trim window: expected 0 <= start < end, got {start_s} .. {end_s} s",
            path=info.path,
        )
    lo, hi = info.start_ns + round(start_s * 1e9), info.start_ns + round(end_s * 1e9)
    if info.end_ns is not None and lo > info.end_ns:
        raise DatasetError(
            f"{info.path}: trim window {start_s} .. {end_s} s starts after the data, which "
            f"spans 0 .. {info.duration_s:.3f} s from its first message",
            path=info.path,
        )
    return lo, hi


def trim(path: str | Path, out: str | Path, *, start_s: float, end_s: float) -> DatasetInfo:
    """Keep ``file_start + start_s <= log_time < file_start + end_s``.

    Parameters
    ----------
    path : str or Path
        Input file.
    out : str or Path
        Output file (may be ``path`` itself: replaced only when complete).
    start_s, end_s : float
        Seconds relative to the input's first message (``DatasetInfo.start_ns``).

    Returns
    -------
    DatasetInfo
        Of the written file.

    Notes
    -----
    Segments wholly inside the window are kept (re-indexed from 0); the ``/session`` and
    ``/calibration`` messages are kept and stamped at the window start; metadata and
    attachments are copied; ``armcap.curation`` records the window in ns.
    """
    src = check_dataset_path(path)
    from ._info import dataset_info

    info = dataset_info(src)
    lo, hi = _window_ns(info, start_s, end_s)
    return _copy_window(
        src,
        Path(out),
        start_ns=lo,
        end_ns=hi,
        segments=None,
        curation={
            "operation": "trim",
            "source": src.name,
            "window_start_ns": str(lo),
            "window_end_ns": str(hi),
            "start_s": repr(float(start_s)),
            "end_s": repr(float(end_s)),
            "software_version": f"armcap {__version__}",
        },
    )


def split(path: str | Path, out_dir: str | Path | None = None) -> list[Path]:
    """One file per ``/segments`` record: ``<stem>.seg<NNN>.mcap`` in ``out_dir``.

    Each file holds ``segment.start_ns <= log_time < segment.end_ns``, the segment itself
    (index 0) and everything :func:`trim` carries over.

    Raises
    ------
    DatasetError
        The file has no segments (run ``armcap dataset segment`` first).
    """
    src = check_dataset_path(path)
    segments = read_segments(src)
    if not segments:
        raise DatasetError(
            f"{src}: no '{TOPIC_SEGMENTS}' records; run 'armcap dataset segment {src}' first",
            path=str(src),
        )
    folder = Path(out_dir) if out_dir is not None else src.parent
    folder.mkdir(parents=True, exist_ok=True)
    outputs = []
    for seg in segments:
        out = folder / f"{src.stem}.seg{seg.index:03d}.mcap"
        _copy_window(
            src,
            out,
            start_ns=seg.start_ns,
            end_ns=seg.end_ns,
            segments=[dataclasses.replace(seg, index=0)],
            curation={
                "operation": "split",
                "source": src.name,
                "segment_index": str(seg.index),
                "window_start_ns": str(seg.start_ns),
                "window_end_ns": str(seg.end_ns),
                "software_version": f"armcap {__version__}",
            },
        )
        outputs.append(out)
    return outputs


def write_segments(
    path: str | Path,
    segments: Sequence[SegmentRecord],
    out: str | Path | None = None,
    *,
    method: Mapping[str, str] | None = None,
) -> DatasetInfo:
    """Replace the ``/segments`` records of a file (in place unless ``out`` is given).

    ``method`` (e.g. the settings that found them, as ``armcap dataset segment`` records
    its ``[datasets]`` table and the topics it used) becomes the file's
    ``armcap.segmentation`` metadata record; without it the file has none, so that an
    earlier record cannot describe segments it did not make.
    """
    src = check_dataset_path(path)
    ordered = sorted(segments, key=lambda s: s.start_ns)
    renumbered = [dataclasses.replace(s, index=i) for i, s in enumerate(ordered)]
    target = Path(out) if out is not None else src
    changes = {METADATA_SEGMENTATION: method}
    curation = {
        "operation": "segment",
        "source": src.name,
        "segments": str(len(renumbered)),
        "software_version": f"armcap {__version__}",
    }
    with DatasetReader(src) as reader:
        if reader.bulk_readable:  # its chunks copied as they are
            return _replace_segments(reader, target, renumbered, changes, curation)
    return _copy_window(
        src,
        target,
        start_ns=None,
        end_ns=None,
        segments=renumbered,
        metadata_changes=changes,
        curation=curation,
    )


def _replace_segments(
    reader: DatasetReader,
    out: Path,
    segments: Sequence[SegmentRecord],
    metadata_changes: Mapping[str, Mapping[str, str] | None],
    curation: Mapping[str, str],
) -> DatasetInfo:
    """What :func:`_copy_window` writes for the whole file with new ``segments``, but with
    every chunk copied byte for byte (those holding old ``/segments`` records rebuilt
    without them) instead of message by message: the same metadata, attachments, channels
    and messages."""
    from ._bulk_write import BulkWriter, copy_chunks, message_records
    from ._info import dataset_info
    from ._wire import rows_piece

    summary = reader.bulk_summary()
    info = reader.info
    metadata = _changed_metadata(info, metadata_changes)
    attachments = _attachments(reader.path) if info.attachments else []
    old = {c.id for c in summary.channels.values() if c.topic == TOPIC_SEGMENTS}
    kept = [c for c in summary.channels.values() if c.id not in old]
    with _atomic_output(out) as stream:
        w = BulkWriter(stream, library=info.library or f"armcap {__version__}", profile=PROFILE)
        for name, record in metadata.items():
            if name != METADATA_CURATION:
                w.add_metadata(name, record)
        w.add_metadata(METADATA_CURATION, curation)
        for att_name, media_type, blob, log_time in attachments:
            w.add_attachment(att_name, blob, media_type=media_type, log_time_ns=log_time)
        for sid in sorted({c.schema_id for c in kept} - {0}):
            w.add_schema(summary.schemas[sid])
        for channel in kept:
            w.add_channel(channel)
        copy_chunks(reader.bulk_file(), reader.path, summary, w, drop=old)  # every CRC checked
        if segments:
            schema, channel = _segment_records(
                max(summary.schemas, default=0) + 1, max(summary.channels, default=0) + 1
            )
            w.add_schema(schema)
            w.add_channel(channel)
            starts = [seg.start_ns for seg in segments]
            records, offsets = message_records(
                channel.id, starts, starts, [rows_piece([_segment_message(s) for s in segments])]
            )
            w.add_messages(channel.id, records, offsets, starts)  # one chunk for them all
        w.finish()
    return dataset_info(out)


def _merge_metadata(
    infos: Sequence[DatasetInfo], *, force: bool
) -> tuple[dict[str, dict[str, str]], list[str]]:
    """The merged metadata records and a list of the conflicts kept from the first file."""
    merged: dict[str, dict[str, str]] = {}
    conflicts: list[str] = []
    for info in infos:
        for name, record in info.metadata.items():
            if name == METADATA_CURATION:
                continue
            target = merged.setdefault(name, {})
            for key, value in record.items():
                if key not in target:
                    target[key] = value
                elif target[key] != value:
                    if name == METADATA_SESSION and key in _IDENTITY_KEYS and not force:
                        values = tuple(str(i.metadata.get(name, {}).get(key, "")) for i in infos)
                        raise MergeConflictError(
                            f"{info.path}: session key '{key}' is {value!r}, but "
                            f"{infos[0].path} has {target[key]!r}; these are different "
                            "sessions (pass --force to merge anyway, keeping the first value)",
                            path=info.path,
                            key=key,
                            values=values,
                        )
                    conflicts.append(f"{name}.{key}")
    return merged, sorted(set(conflicts))


def merge(paths: Sequence[str | Path], out: str | Path, *, force: bool = False) -> DatasetInfo:
    """Merge files of one session into one file, messages in ``log_time`` order.

    Parameters
    ----------
    paths : sequence of str or Path
        At least two files; typically parts of one session (splits, trims, a recording
        restarted after a crash).
    out : str or Path
    force : bool
        Merge even when subject, task, arm or the calibration attachment differ.

    Returns
    -------
    DatasetInfo
        Of the written file.

    Raises
    ------
    MergeConflictError
        Subject, task or arm of the ``armcap.session`` records differ, two files carry
        different calibration attachments, or a file has no ``armcap.session`` record (not
        an armcap file), and ``force`` is False; the message names the key and the values.

    Notes
    -----
    Duplicate metadata: records of the same name are merged key by key; a key whose
    values differ keeps the first file's value and is listed under ``conflicts`` in
    ``armcap.curation``. ``/session`` and ``/calibration`` are taken from the first file
    that has them. Messages identical in topic, ``log_time`` and bytes (overlapping
    inputs) are written once. Segments of all inputs are re-indexed in time order.
    """
    from ._info import dataset_info

    if len(paths) < 2:
        raise DatasetError("merge: give at least two files", path=None)
    srcs = [check_dataset_path(p) for p in paths]
    infos = [dataset_info(p) for p in srcs]
    for info in infos:
        if METADATA_SESSION not in info.metadata and not force:
            # Not an armcap file: its time base, topics and subject are unknown, so a merge
            # could put it decades away from the session (a foreign file's log times).
            raise MergeConflictError(
                f"{info.path}: no '{METADATA_SESSION}' metadata record, so it is not an "
                "armcap session file and may use another time base (pass --force to merge "
                "it anyway)",
                path=info.path,
                key=METADATA_SESSION,
                values=tuple("yes" if METADATA_SESSION in i.metadata else "no" for i in infos),
            )
    metadata, conflicts = _merge_metadata(infos, force=force)
    attachments: dict[str, tuple[str, str, bytes, int]] = {}
    for src, info in zip(srcs, infos, strict=True):
        if not info.attachments:
            continue
        for att in _attachments(src):
            known = attachments.get(att[0])
            if known is None:
                attachments[att[0]] = att
            elif known[2] != att[2]:
                if not force:
                    raise MergeConflictError(
                        f"{src}: attachment '{att[0]}' differs from the one in {srcs[0]}; "
                        "different calibrations mean different sessions (pass --force to "
                        "keep the first)",
                        path=str(src),
                        key=f"attachment:{att[0]}",
                        values=(known[0], att[0]),
                    )
                conflicts.append(f"attachment:{att[0]}")
    segments: list[SegmentRecord] = []
    for src in srcs:
        segments.extend(read_segments(src))
    unique = sorted(
        {(s.start_ns, s.end_ns, s.label): s for s in segments}.values(), key=lambda s: s.start_ns
    )
    out_path = Path(out)
    readers = [DatasetReader(p) for p in srcs]
    try:
        with _atomic_output(out_path) as stream:
            copier = _Copier(
                stream,
                metadata=metadata,
                attachments=list(attachments.values()),
                curation={
                    "operation": "merge",
                    "sources": ",".join(p.name for p in srcs),
                    "conflicts": ",".join(sorted(set(conflicts))),
                    "forced": "true" if force else "false",
                    "software_version": f"armcap {__version__}",
                },
            )
            static_done: set[str] = set()
            for src, reader in zip(srcs, readers, strict=True):
                static = [t for t in _STATIC_TOPICS if t in reader.info.topics]
                for schema, channel, msg in reader._raw(static, None, None):
                    if channel.topic in static_done:
                        continue
                    copier.message(copier.channel(str(src), schema, channel), channel.topic, msg)
                static_done.update(static)

            def stream_of(k: int) -> Iterator[tuple[int, int, Any, Any, Any, str]]:
                info = readers[k].info
                topics = [t for t in info.topics if t not in _STATIC_TOPICS and t != TOPIC_SEGMENTS]
                for schema, channel, msg in readers[k]._raw(topics, None, None):
                    yield msg.log_time, k, schema, channel, msg, str(srcs[k])

            last: dict[str, tuple[int, set[bytes]]] = {}
            for t, _k, schema, channel, msg, src_name in heapq.merge(
                *(stream_of(k) for k in range(len(readers))), key=lambda x: (x[0], x[1])
            ):
                seen = last.get(channel.topic)
                if seen is not None and seen[0] == t and bytes(msg.data) in seen[1]:
                    continue  # the same message from an overlapping input
                if seen is None or seen[0] != t:
                    seen = (t, set())
                    last[channel.topic] = seen
                seen[1].add(bytes(msg.data))
                copier.message(copier.channel(src_name, schema, channel), channel.topic, msg)
            _write_segments(
                copier,
                str(out_path),
                [dataclasses.replace(s, index=i) for i, s in enumerate(unique)],
            )
            copier.finish()
    finally:
        for reader in readers:
            reader.close()
    return dataset_info(out_path)
