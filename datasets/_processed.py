"""A processed dataset written in bulk: the raw session's chunks copied, the derived topics
serialised from arrays.

:func:`write_processed_file` is what ``armcap process`` uses on a whole file. The raw
topics are copied chunk by chunk, byte for byte, from the raw session (only a chunk
that holds the old ``/session`` message is rebuilt without it); the fused and derived
topics are built by :func:`derived_topics` as numpy byte arrays, one message per frame,
exactly the bytes ``SerializeToString`` gives for the same messages (tested). The
result reads like any other armcap file: the same topics, schemas, channel metadata and
message counts as one written message by message with :class:`DatasetWriter`.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
from mcap.records import Channel, Schema

from .. import __version__
from ._atomic import atomic_output
from ._bulk_write import BulkWriter, copy_chunks, message_records
from ._errors import DatasetWriteError
from ._schemas import ArmAngle, BodyFrame, FusedJoints, SessionInfo, Tcp, file_descriptor_set
from ._topics import (
    MEDIA_TYPE_TOML,
    MESSAGE_ENCODING,
    METADATA_SESSION,
    PROFILE,
    SCHEMA_ENCODING,
    SCHEMA_VERSION,
    TOPIC_ARM_ANGLE,
    TOPIC_BODY_FRAME,
    TOPIC_FUSED_JOINTS,
    TOPIC_SESSION,
    TOPIC_TCP,
)
from ._wire import (
    Piece,
    assemble,
    bool_piece,
    bytes_piece,
    constant_piece,
    double_piece,
    packed_doubles_piece,
    raw_piece,
    varint_piece,
)

if TYPE_CHECKING:
    from ._reader import DatasetReader

__all__ = ["DerivedTopic", "derived_topics", "single_message_topic", "write_processed_file"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class DerivedTopic:
    """One topic of serialised messages, one per row.

    Attributes
    ----------
    topic : str
    message_class : type
        The protobuf class the bytes are a serialisation of (its schema is registered).
    pieces : list of Piece
        Field columns (see :mod:`._wire`).
    log_time_ns : ndarray of shape (n,), int64
        Log and publish time of each message.
    """

    topic: str
    message_class: Any
    pieces: list[Piece]
    log_time_ns: npt.NDArray[np.int64]

    def messages(self) -> Iterator[tuple[Any, int]]:
        """Each row parsed into a ``message_class`` message, with its log time (for a
        writer that takes messages, not bytes)."""
        buffer, offsets = assemble(self.pieces, self.log_time_ns.size)
        for i, t in enumerate(self.log_time_ns.tolist()):
            yield self.message_class.FromString(buffer[offsets[i] : offsets[i + 1]].tobytes()), t


def single_message_topic(topic: str, message: Any, log_time_ns: int) -> DerivedTopic:
    """A topic of one message (e.g. ``/calibration``), serialised by protobuf."""
    piece = raw_piece(message.SerializeToString())
    return DerivedTopic(topic, type(message), [piece], np.array([log_time_ns], dtype=np.int64))


def derived_topics(
    time_ns: npt.ArrayLike,
    *,
    positions_m: FloatArray,
    confidence: FloatArray,
    joint_flags: npt.NDArray[np.uint8],
    body2frame: FloatArray,
    body_valid: npt.NDArray[np.bool_],
    tcp_position_m: FloatArray,
    tcp_quat_wxyz: FloatArray,
    tcp_valid: npt.NDArray[np.bool_],
    arm_angle_rad: FloatArray,
    arm_angle_reference: str,
    frame: str = "kinect",
) -> list[DerivedTopic]:
    """``/fused/joints``, ``/derived/body_frame``, ``/derived/tcp``, ``/derived/arm_angle``.

    Parameters
    ----------
    time_ns : array_like of shape (n,), int
        Output frame times (host time base); each message's ``time_ns`` and log time.
    positions_m : ndarray of shape (n, n_joints, 3)
        Fused joints in ``frame``.
    confidence : ndarray of shape (n, n_joints)
    joint_flags : ndarray of shape (n, n_joints), uint8
    body2frame : ndarray of shape (n, 4, 4)
    body_valid : ndarray of shape (n,), bool
    tcp_position_m : ndarray of shape (n, 3)
        In the body frame.
    tcp_quat_wxyz : ndarray of shape (n, 4)
    tcp_valid : ndarray of shape (n,), bool
    arm_angle_rad : ndarray of shape (n,)
        Its ``valid`` flag is ``isfinite``.
    arm_angle_reference : {"human", "yumi"}
    frame : str
        Name of the frame of the joints and the body frame.
    """
    t = np.asarray(time_ns, dtype=np.int64)
    n = t.size
    time_piece = varint_piece(1, t)
    frame_bytes = frame.encode("utf-8")
    psi = np.asarray(arm_angle_rad, dtype=np.float64)
    return [
        DerivedTopic(
            TOPIC_FUSED_JOINTS,
            FusedJoints,
            [
                time_piece,
                packed_doubles_piece(2, np.reshape(positions_m, (n, -1))),
                packed_doubles_piece(3, np.reshape(confidence, (n, -1))),
                bytes_piece(4, np.reshape(joint_flags, (n, -1)).astype(np.uint8)),
                constant_piece(5, frame_bytes),
            ],
            t,
        ),
        DerivedTopic(
            TOPIC_BODY_FRAME,
            BodyFrame,
            [
                time_piece,
                packed_doubles_piece(2, np.reshape(body2frame, (n, 16))),
                bool_piece(3, body_valid),
                constant_piece(4, frame_bytes),
            ],
            t,
        ),
        DerivedTopic(
            TOPIC_TCP,
            Tcp,
            [
                time_piece,
                packed_doubles_piece(2, np.reshape(tcp_position_m, (n, 3))),
                packed_doubles_piece(3, np.reshape(tcp_quat_wxyz, (n, 4))),
                bool_piece(4, tcp_valid),
            ],
            t,
        ),
        DerivedTopic(
            TOPIC_ARM_ANGLE,
            ArmAngle,
            [
                time_piece,
                double_piece(2, psi),
                bool_piece(3, np.isfinite(psi)),
                constant_piece(4, arm_angle_reference.encode("utf-8")),
            ],
            t,
        ),
    ]


def _schema_data(message_class: Any) -> bytes:
    return file_descriptor_set(message_class).SerializeToString()  # type: ignore[no-any-return]


def write_processed_file(
    raw: DatasetReader,
    out_path: str | Path,
    *,
    session: Mapping[str, str],
    topics: list[DerivedTopic],
    metadata: Mapping[str, Mapping[str, str]],
    attachments: Mapping[str, bytes],
    fsync: bool = True,
) -> None:
    """Write ``out_path``: the raw file's messages plus ``topics``.

    The raw file's ``/session`` message and its messages on the topics of ``topics`` (a
    dataset processed again) are left out; everything else is copied.

    Parameters
    ----------
    raw : DatasetReader
        An open raw session with a summary section (see ``DatasetReader.bulk_summary``).
    out_path : str or Path
        Replaced only when complete (written to a temporary file beside it and renamed).
    session : mapping of str to str
        The new ``armcap.session`` record (also logged on ``/session``).
    topics : list of DerivedTopic
    metadata : mapping of str to mapping of str to str
        More metadata records, written after the session's (before the messages).
    attachments : mapping of str to bytes
        TOML attachments.
    fsync : bool

    Raises
    ------
    DatasetWriteError
        The output cannot be written.
    """
    out_path = Path(out_path)
    summary = raw.bulk_summary()
    # beside the target, renamed onto it when complete: a failure (or a kill) never leaves a
    # partial dataset, and an existing one stays as it was
    with atomic_output(out_path, fsync=fsync) as stream:
        _write(raw, summary, stream, session, topics, metadata, attachments)


def _write(
    raw: DatasetReader,
    summary: Any,
    stream: Any,
    session: Mapping[str, str],
    topics: list[DerivedTopic],
    metadata: Mapping[str, Mapping[str, str]],
    attachments: Mapping[str, bytes],
) -> None:
    w = BulkWriter(stream, library=f"armcap {__version__}", profile=PROFILE)
    # metadata and the calibration first: a copy cut short keeps them ('dataset recover')
    w.add_metadata(METADATA_SESSION, session)
    for name, record in metadata.items():
        w.add_metadata(name, record)
    for name, blob in attachments.items():
        w.add_attachment(name, blob, media_type=MEDIA_TYPE_TOML)
    for schema in summary.schemas.values():
        w.add_schema(schema)
    for channel in summary.channels.values():
        w.add_channel(channel)
    by_topic: dict[str, int] = {ch.topic: ch.id for ch in summary.channels.values()}
    next_schema = max(summary.schemas, default=0) + 1
    next_channel = max(summary.channels, default=0) + 1
    meta = {"schema_version": str(SCHEMA_VERSION)}

    def channel_for(topic: str, message_class: Any) -> int:
        nonlocal next_schema, next_channel
        cid = by_topic.get(topic)
        if cid is not None:
            ch = summary.channels[cid]
            known = summary.schemas.get(ch.schema_id)
            if known is None or known.name != message_class.DESCRIPTOR.full_name:
                raise DatasetWriteError(
                    f"{raw.path}: topic '{topic}' already holds "
                    f"{getattr(known, 'name', 'schemaless')} messages, not "
                    f"{message_class.DESCRIPTOR.full_name}; process the raw session instead",
                    path=str(raw.path),
                )
            return cid
        w.add_schema(
            Schema(
                id=next_schema,
                name=message_class.DESCRIPTOR.full_name,
                encoding=SCHEMA_ENCODING,
                data=_schema_data(message_class),
            )
        )
        w.add_channel(
            Channel(
                id=next_channel,
                topic=topic,
                message_encoding=MESSAGE_ENCODING,
                schema_id=next_schema,
                metadata=dict(meta),
            )
        )
        by_topic[topic] = next_channel
        next_schema += 1
        next_channel += 1
        return int(next_channel - 1)

    # /session: one message stamped like the earliest raw message (as DatasetWriter does)
    session_id = channel_for(TOPIC_SESSION, SessionInfo)
    stats = summary.statistics
    raw_counts = dict(stats.channel_message_counts)
    raw_counts.pop(session_id, None)
    if any(raw_counts.values()):
        first_ns = int(stats.message_start_time)
    else:
        first_ns = min((int(t.log_time_ns[0]) for t in topics if t.log_time_ns.size), default=0)
    info = SessionInfo()
    for key, value in session.items():
        info.entries.add(key=key, value=value)
    data = np.frombuffer(info.SerializeToString(), dtype=np.uint8)
    records, offsets = message_records(
        session_id, [first_ns], [first_ns], [Piece(data[None, :], np.array([data.size]))]
    )
    w.add_messages(session_id, records, offsets, [first_ns])
    # a processed file processed again: its old derived messages are replaced, not doubled
    drop = {session_id} | {by_topic[t.topic] for t in topics if t.topic in by_topic}
    copy_chunks(
        raw.bulk_file(), raw.path, summary, w, drop=drop, crc_checked=raw.crc_checked_chunks
    )
    for t in topics:
        cid = channel_for(t.topic, t.message_class)
        records, offsets = message_records(cid, t.log_time_ns, t.log_time_ns, t.pieces)
        w.add_messages(cid, records, offsets, t.log_time_ns)
    w.finish()
