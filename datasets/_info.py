"""``DatasetInfo``: what an MCAP file holds, from its summary section when it has one."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

from mcap.reader import SeekingReader
from mcap.records import Attachment, Channel, Footer, Header, Message, Metadata, Schema

from ..configs import jsonable
from ._errors import CorruptDatasetError, DatasetError
from ._scan import ScanDamage, scan_records
from ._schemas import segment_sigma_s
from ._topics import METADATA_SESSION

__all__ = [
    "DatasetInfo",
    "TopicInfo",
    "check_dataset_path",
    "dataset_details",
    "dataset_info",
    "recover_hint",
]


def recover_hint(path: str | Path) -> str:
    """The sentence every corrupt-file message ends with."""
    return f"run 'armcap dataset recover {path}' to rebuild a valid file from what is intact"


def check_dataset_path(path: str | Path) -> Path:
    """Return ``path`` as a Path after checking it is an existing regular file."""
    path = Path(path)
    if not path.exists():
        raise DatasetError(f"{path}: no such file", path=str(path))
    if not path.is_file():
        raise DatasetError(f"{path}: not a regular file", path=str(path))
    return path


@dataclass(frozen=True, slots=True)
class TopicInfo:
    """One topic (MCAP channel) of a file.

    Attributes
    ----------
    topic : str
    schema_name : str
        Full protobuf name of its messages, e.g. ``armcap.v1.KinectFrame``.
    message_encoding : str
    messages : int
        Number of messages.
    rate_hz : float
        Mean rate over the file's time range, ``(messages - 1) / duration``; NaN when
        undefined (fewer than two messages or a zero-length file).
    channel_metadata : mapping of str to str
    """

    topic: str
    schema_name: str
    message_encoding: str
    messages: int
    rate_hz: float
    channel_metadata: Mapping[str, str]


@dataclass(frozen=True, slots=True)
class DatasetInfo:
    """Summary of an MCAP file.

    Attributes
    ----------
    path : str
    file_size_bytes : int
    start_ns, end_ns : int or None
        Earliest and latest message ``log_time``; None without messages.
    topics : mapping of str to TopicInfo
        In channel order.
    metadata : mapping of str to mapping of str to str
        Metadata records by name; the session facts are under ``"armcap.session"``.
    attachments : tuple of str
        Attachment names.
    chunk_count : int
    from_summary : bool
        True when read from the summary section (without reading the data).
    library : str
        The writing library named in the MCAP header.
    """

    path: str
    file_size_bytes: int
    start_ns: int | None
    end_ns: int | None
    topics: Mapping[str, TopicInfo]
    metadata: Mapping[str, Mapping[str, str]]
    attachments: tuple[str, ...]
    chunk_count: int
    from_summary: bool
    library: str = ""

    @property
    def duration_s(self) -> float:
        """``(end_ns - start_ns) / 1e9``, 0.0 without messages."""
        if self.start_ns is None or self.end_ns is None:
            return 0.0
        return (self.end_ns - self.start_ns) / 1e9

    @property
    def session(self) -> Mapping[str, str]:
        """The ``armcap.session`` metadata record (empty if the file has none)."""
        return self.metadata.get(METADATA_SESSION, MappingProxyType({}))

    @property
    def message_count(self) -> int:
        """Messages over all topics."""
        return sum(t.messages for t in self.topics.values())

    def to_json_dict(self) -> dict[str, Any]:
        """A JSON-serialisable dict: ``{"topics": {TOPIC: {"messages": N, ...}}, ...}``."""
        return {
            "path": self.path,
            "file_size_bytes": self.file_size_bytes,
            "start_ns": self.start_ns,
            "end_ns": self.end_ns,
            "duration_s": self.duration_s,
            "message_count": self.message_count,
            "chunk_count": self.chunk_count,
            "from_summary": self.from_summary,
            "library": self.library,
            "topics": {
                name: {
                    "messages": t.messages,
                    "schema": t.schema_name,
                    "encoding": t.message_encoding,
                    "rate_hz": None if t.rate_hz != t.rate_hz else round(t.rate_hz, 3),
                }
                for name, t in self.topics.items()
            },
            "metadata": {name: dict(rec) for name, rec in self.metadata.items()},
            "attachments": list(self.attachments),
        }


def _rate(n: int, start: int | None, end: int | None) -> float:
    if n < 2 or start is None or end is None or end <= start:
        return float("nan")
    return (n - 1) / ((end - start) / 1e9)


def _build(
    path: Path,
    size: int,
    *,
    channels: list[Channel],
    schemas: Mapping[int, Schema],
    counts: Mapping[int, int],
    start: int | None,
    end: int | None,
    metadata: dict[str, dict[str, str]],
    attachments: list[str],
    chunk_count: int,
    from_summary: bool,
    library: str,
) -> DatasetInfo:
    topics: dict[str, TopicInfo] = {}
    for ch in channels:
        schema = schemas.get(ch.schema_id)
        n = int(counts.get(ch.id, 0))
        topics[ch.topic] = TopicInfo(
            topic=ch.topic,
            schema_name=schema.name if schema is not None else "",
            message_encoding=ch.message_encoding,
            messages=n,
            rate_hz=_rate(n, start, end),
            channel_metadata=MappingProxyType(dict(ch.metadata)),
        )
    return DatasetInfo(
        path=str(path),
        file_size_bytes=size,
        start_ns=start,
        end_ns=end,
        topics=MappingProxyType(topics),
        metadata=MappingProxyType({k: MappingProxyType(v) for k, v in metadata.items()}),
        attachments=tuple(attachments),
        chunk_count=chunk_count,
        from_summary=from_summary,
        library=library,
    )


def _info_from_summary(path: Path, size: int) -> DatasetInfo | None:
    try:
        with path.open("rb") as f:
            reader = SeekingReader(f)
            summary = reader.get_summary()
            if summary is None or summary.statistics is None:
                return None
            stats = summary.statistics
            metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
            library = reader.get_header().library
    except Exception:  # no readable footer/summary: the caller scans and reports damage
        return None
    has_messages = stats.message_count > 0
    return _build(
        path,
        size,
        channels=list(summary.channels.values()),
        schemas=summary.schemas,
        counts=stats.channel_message_counts,
        start=stats.message_start_time if has_messages else None,
        end=stats.message_end_time if has_messages else None,
        metadata=metadata,
        attachments=[a.name for a in summary.attachment_indexes],
        chunk_count=stats.chunk_count,
        from_summary=True,
        library=library,
    )


def _info_from_scan(path: Path, size: int) -> DatasetInfo:
    channels: dict[int, Channel] = {}
    schemas: dict[int, Schema] = {}
    counts: dict[int, int] = {}
    metadata: dict[str, dict[str, str]] = {}
    attachments: list[str] = []
    start: int | None = None
    end: int | None = None
    chunks: set[int] = set()
    library = ""
    with path.open("rb") as f:
        for item in scan_records(f, file_size=size):
            if isinstance(item, ScanDamage):
                hint = f"; {recover_hint(path)}" if item.offset > 0 else ""
                raise CorruptDatasetError(
                    f"{path}: {item.reason}{hint}",
                    path=str(path),
                    offset=item.offset,
                )
            rec = item.record
            if isinstance(rec, Message):
                counts[rec.channel_id] = counts.get(rec.channel_id, 0) + 1
                start = rec.log_time if start is None else min(start, rec.log_time)
                end = rec.log_time if end is None else max(end, rec.log_time)
                chunks.add(item.offset)
            elif isinstance(rec, Channel):
                channels.setdefault(rec.id, rec)
            elif isinstance(rec, Schema):
                schemas.setdefault(rec.id, rec)
            elif isinstance(rec, Metadata):
                metadata[rec.name] = dict(rec.metadata)
            elif isinstance(rec, Attachment):
                attachments.append(rec.name)
            elif isinstance(rec, Header):
                library = rec.library
            elif isinstance(rec, Footer):
                break
    return _build(
        path,
        size,
        channels=list(channels.values()),
        schemas=schemas,
        counts=counts,
        start=start,
        end=end,
        metadata=metadata,
        attachments=attachments,
        chunk_count=len(chunks),
        from_summary=False,
        library=library,
    )


def dataset_info(path: str | Path) -> DatasetInfo:
    """Summarise an MCAP file: topics, counts, time range, metadata, attachments.

    Reads only the summary section when the file has one (a large file answers at once)
    and scans the data section otherwise.

    Parameters
    ----------
    path : str or Path

    Raises
    ------
    DatasetError
        The file does not exist.
    CorruptDatasetError
        The file is truncated, damaged or not MCAP; the message says where and suggests
        ``armcap dataset recover``.
    """
    path = check_dataset_path(path)
    size = path.stat().st_size
    info = _info_from_summary(path, size)
    if info is not None:
        return info
    return _info_from_scan(path, size)


def dataset_details(info: DatasetInfo) -> dict[str, Any]:
    """Segments and calibration of a file, for ``armcap dataset info``.

    Reads only the small ``/segments`` and ``/calibration`` topics (and the calibration
    attachment's size), not the sensor data.

    Returns
    -------
    dict
        ``{"segments": [{"index", "start_ns", "end_ns", "duration_s", "label",
        "peak_speed_m_s"}], "calibration": {...} or None}``; ``calibration`` holds
        ``source`` ("topic"/"attachment"), and from the topic ``leap2kinect`` (4x4 list),
        ``clock_offset_ns`` and ``rms_error_m``.
    """
    from ._reader import DatasetReader  # _reader imports this module
    from ._topics import ATTACHMENT_CALIBRATION, TOPIC_CALIBRATION, TOPIC_SEGMENTS

    out: dict[str, Any] = {"segments": [], "calibration": None}
    wanted = [t for t in (TOPIC_SEGMENTS, TOPIC_CALIBRATION) if t in info.topics]
    if not wanted and ATTACHMENT_CALIBRATION not in info.attachments:
        return out
    with DatasetReader(info.path) as reader:
        for m in reader.messages(wanted) if wanted else ():
            msg = m.message
            if m.topic == TOPIC_SEGMENTS:
                peak = float(msg.peak_speed_m_s)
                out["segments"].append(
                    {
                        "index": int(msg.index),
                        "start_ns": int(msg.start_ns),
                        "end_ns": int(msg.end_ns),
                        "duration_s": (msg.end_ns - msg.start_ns) / 1e9,
                        "label": str(msg.label),
                        "peak_speed_m_s": None if peak != peak else peak,
                        **{
                            name: jsonable(segment_sigma_s(msg, name))
                            for name in ("start_sigma_s", "end_sigma_s")
                        },
                    }
                )
            elif out["calibration"] is None:
                matrix = list(msg.leap2kinect)
                out["calibration"] = {
                    "source": "topic",
                    "leap2kinect": [matrix[4 * r : 4 * r + 4] for r in range(4)]
                    if len(matrix) == 16
                    else None,
                    "clock_offset_ns": int(msg.clock_offset_ns),
                    "rms_error_m": float(msg.rms_error_m),
                }
    if out["calibration"] is None and ATTACHMENT_CALIBRATION in info.attachments:
        out["calibration"] = {"source": "attachment", "attachment": ATTACHMENT_CALIBRATION}
    out["segments"].sort(key=lambda s: s["start_ns"])
    return out
