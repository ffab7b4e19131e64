"""``DatasetReader``: armcap MCAP files as streams of messages and as whole-topic arrays."""

from __future__ import annotations

import contextlib
from collections import Counter
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
from mcap.reader import SeekingReader
from mcap.records import Attachment, Channel, Message, Schema

from ._bulk_read import (
    BulkReadUnavailable,
    TopicPayloads,
    check_chunk_indexes,
    check_message_indexes,
    iter_log_time_messages,
    iter_stored_messages,
    read_topic_payloads,
)
from ._errors import CorruptDatasetError, DatasetError
from ._info import DatasetInfo, dataset_info, recover_hint
from ._raw_arrays import kinect_arrays_from_payloads, leap_arrays_from_payloads
from ._scan import ScanDamage, scan_records
from ._schemas import (
    ARMCAP_PACKAGE,
    ArmAngle,
    BodyFrame,
    Calibration,
    FusedJoints,
    KinectBody,
    KinectFrame,
    LeapFrame,
    LeapHand,
    Segment,
    SessionInfo,
    Tcp,
)
from ._skeleton import LEAP_HAND_VECTORS
from ._topics import TOPIC_KINECT_FRAMES, TOPIC_LEAP_FRAMES, TOPIC_SCHEMAS
from ._wire import WireFormatError

__all__ = [
    "DatasetMessage",
    "DatasetReader",
    "KinectArrays",
    "LeapArrays",
    "kinect_arrays",
    "leap_arrays",
]

_N_KINECT = 25
_ARMCAP_CLASSES: dict[str, Any] = {
    cls.DESCRIPTOR.full_name: cls
    for cls in (
        KinectBody,
        KinectFrame,
        LeapHand,
        LeapFrame,
        FusedJoints,
        BodyFrame,
        Tcp,
        ArmAngle,
        Segment,
        Calibration,
        SessionInfo,
    )
}

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


def _frozen(**arrays: np.ndarray) -> dict[str, np.ndarray]:
    for arr in arrays.values():
        arr.flags.writeable = False
    return arrays


@dataclass(frozen=True, slots=True)
class DatasetMessage:
    """One decoded message.

    Attributes
    ----------
    topic : str
    log_time_ns : int
        Arrival on the recording machine (MCAP ``log_time``).
    publish_time_ns : int
        MCAP ``publish_time`` (the recorder puts the sensor's time here).
    message : protobuf message
        e.g. an ``armcap.v1.KinectFrame``.
    """

    topic: str
    log_time_ns: int
    publish_time_ns: int
    message: Any


@dataclass(frozen=True, slots=True)
class DatasetRecord:
    """One message as stored, not decoded (:meth:`DatasetReader.records`).

    Attributes
    ----------
    topic : str
    log_time_ns, publish_time_ns : int
        As in :class:`DatasetMessage`.
    data : bytes
        The serialised message.
    schema : mcap Schema or None
    channel : mcap Channel
    """

    topic: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes
    schema: Schema | None
    channel: Channel


@dataclass(frozen=True, slots=True)
class KinectArrays:
    """One body of ``/kinect/frames`` as arrays, one row per frame.

    Attributes
    ----------
    times_ns : ndarray of shape (n,), int64
        Message ``log_time``.
    device_times_ns : ndarray of shape (n,), int64
        Sensor clock.
    frame_index : ndarray of shape (n,), int64
    body_id : int or None
        The body whose joints fill the arrays (None: no frame had a body).
    present : ndarray of shape (n,), bool
        Whether that body is in the frame.
    n_bodies : ndarray of shape (n,), int64
        Bodies in each frame.
    positions_m : ndarray of shape (n, 25, 3)
        ``kinect`` frame, metres; NaN where the joint is NotTracked or the body absent.
    states : ndarray of shape (n, 25), uint8
        TrackingState (0 where the body is absent).
    """

    times_ns: IntArray
    device_times_ns: IntArray
    frame_index: IntArray
    body_id: int | None
    present: npt.NDArray[np.bool_]
    n_bodies: IntArray
    positions_m: FloatArray
    states: npt.NDArray[np.uint8]


@dataclass(frozen=True, slots=True)
class LeapArrays:
    """One hand of ``/leap/frames`` as arrays, one row per frame (``leap`` frame, SI).

    Attributes
    ----------
    times_ns, device_times_ns, frame_id : ndarray of shape (n,), int64
    side : {"left", "right"} or None
        The hand selected (None: the first hand of each frame).
    present : ndarray of shape (n,), bool
    hand_id : ndarray of shape (n,), int64
        -1 where absent.
    n_hands : ndarray of shape (n,), int64
    confidence : ndarray of shape (n,)
        0 where absent.
    palm_position_m, palm_normal, direction : ndarray of shape (n, 3)
    palm_velocity_m_s, wrist_m, elbow_m : ndarray of shape (n, 3)
    finger_joints_m : ndarray of shape (n, 5, 5, 3)
        Fingers thumb..pinky, joints carp, mcp, pip, dip, btip.
    finger_tips_m : ndarray of shape (n, 5, 3)
    pinch_strength, grab_strength : ndarray of shape (n,)
    """

    times_ns: IntArray
    device_times_ns: IntArray
    frame_id: IntArray
    side: str | None
    present: npt.NDArray[np.bool_]
    hand_id: IntArray
    n_hands: IntArray
    confidence: FloatArray
    palm_position_m: FloatArray
    palm_normal: FloatArray
    direction: FloatArray
    palm_velocity_m_s: FloatArray
    wrist_m: FloatArray
    elbow_m: FloatArray
    finger_joints_m: FloatArray
    finger_tips_m: FloatArray
    pinch_strength: FloatArray
    grab_strength: FloatArray


class DatasetReader:
    """Read an armcap (or any protobuf) MCAP file.

    Opening checks the file (summary section, or a full scan without one), so a truncated
    or damaged file fails here with a :class:`CorruptDatasetError` that suggests
    ``armcap dataset recover``.

    Parameters
    ----------
    path : str or Path

    Examples
    --------
    >>> with DatasetReader("session.mcap") as reader:  # doctest: +SKIP
    ...     kinect = reader.read_kinect_arrays()
    ...     kinect.positions_m.shape
    (3000, 25, 3)
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.info: DatasetInfo = dataset_info(self.path)
        self._file = self.path.open("rb")
        self._decoders: dict[str, Any] = {}
        self._summary: Any = None
        #: Start offsets of the chunks whose CRC the bulk reads have checked.
        self.crc_checked_chunks: set[int] = set()

    def __enter__(self) -> DatasetReader:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def close(self) -> None:
        """Close the file."""
        self._file.close()

    @property
    def metadata(self) -> Mapping[str, Mapping[str, str]]:
        """Metadata records by name."""
        return self.info.metadata

    @property
    def session(self) -> Mapping[str, str]:
        """The ``armcap.session`` metadata record."""
        return self.info.session

    @property
    def topics(self) -> tuple[str, ...]:
        """Topic names in channel order."""
        return tuple(self.info.topics)

    def _corrupt(self, exc: BaseException, offset: int | None = None) -> CorruptDatasetError:
        return CorruptDatasetError(
            f"{self.path}: damaged data section ({exc}); {recover_hint(self.path)}",
            path=str(self.path),
            offset=offset,
        )

    def _raw(
        self,
        topics: Iterable[str] | None,
        start_ns: int | None,
        end_ns: int | None,
        log_time_order: bool = True,
    ) -> Iterator[tuple[Schema | None, Channel, Message]]:
        wanted = None if topics is None else set(topics)
        if self.bulk_readable:
            yield from self._raw_indexed(wanted, start_ns, end_ns, log_time_order)
            return
        if self.info.from_summary and self.info.chunk_count > 0:
            self._file.seek(0)
            try:
                reader = SeekingReader(self._file, validate_crcs=True)  # a flipped bit: an error
                yield from reader.iter_messages(
                    topics=None if wanted is None else sorted(wanted),
                    starting_at=start_ns,
                    ending_before=end_ns,
                    log_time_order=log_time_order,
                )
            except DatasetError:
                raise
            except Exception as exc:
                raise self._corrupt(exc) from exc
            return
        # No summary: one sequential pass.
        self._file.seek(0)
        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
        for item in scan_records(self._file, file_size=self.info.file_size_bytes):
            if isinstance(item, ScanDamage):
                raise self._corrupt(ValueError(item.reason), item.offset)
            rec = item.record
            if isinstance(rec, Schema):
                schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                channels[rec.id] = rec
            elif isinstance(rec, Message):
                ch = channels.get(rec.channel_id)
                if ch is None or (wanted is not None and ch.topic not in wanted):
                    continue
                if start_ns is not None and rec.log_time < start_ns:
                    continue
                if end_ns is not None and rec.log_time >= end_ns:
                    continue
                yield schemas.get(ch.schema_id), ch, rec

    def _raw_indexed(
        self,
        wanted: set[str] | None,
        start_ns: int | None,
        end_ns: int | None,
        log_time_order: bool,
    ) -> Iterator[tuple[Schema | None, Channel, Message]]:
        """:meth:`_raw` by the message indexes, in the ``mcap`` reader's orders (log time,
        about 3x faster than its heap of Python objects; or storage order, 2x)."""
        summary = self.bulk_summary()
        ids = None
        if wanted is not None:
            ids = {cid for cid, ch in summary.channels.items() if ch.topic in wanted}
        channels = {
            cid: (summary.schemas.get(ch.schema_id), ch) for cid, ch in summary.channels.items()
        }
        try:
            if log_time_order:
                found = iter_log_time_messages(self._file, summary, ids, start_ns, end_ns)
            else:
                found = iter_stored_messages(self._file, summary, ids, start_ns, end_ns)
            for cid, sequence, log_time, publish_time, data in found:
                schema, channel = channels[cid]
                yield (
                    schema,
                    channel,
                    Message(
                        channel_id=cid,
                        log_time=log_time,
                        data=data,
                        publish_time=publish_time,
                        sequence=sequence,
                    ),
                )
        except Exception as exc:
            raise self._corrupt(exc) from exc

    def _decoder(self, schema: Schema | None, channel: Channel) -> Any:
        key = channel.topic
        dec = self._decoders.get(key)
        if dec is not None:
            return dec
        if schema is None or schema.encoding != "protobuf":
            raise DatasetError(
                f"{self.path}: topic '{channel.topic}' has no protobuf schema "
                f"(encoding {getattr(schema, 'encoding', '')!r})",
                path=str(self.path),
            )
        expected = TOPIC_SCHEMAS.get(channel.topic)
        if expected is not None and schema.name != expected:
            raise DatasetError(
                f"{self.path}: topic '{channel.topic}' has schema {schema.name!r}, expected "
                f"{expected!r} (a damaged summary, or a file another tool wrote)",
                path=str(self.path),
            )
        cls = _ARMCAP_CLASSES.get(schema.name)
        if cls is not None:
            dec = cls.FromString
        elif schema.name.startswith(f"{ARMCAP_PACKAGE}."):
            raise DatasetError(
                f"{self.path}: topic '{channel.topic}' has schema {schema.name}, unknown to "
                "this armcap version (written by a newer one?)",
                path=str(self.path),
            )
        else:
            from mcap_protobuf.decoder import DecoderFactory

            try:
                dec = DecoderFactory().decoder_for(channel.message_encoding, schema)
            except Exception as exc:  # a damaged schema (e.g. names it cannot resolve)
                raise DatasetError(
                    f"{self.path}: topic '{channel.topic}': its schema {schema.name!r} does "
                    f"not build ({type(exc).__name__}: {exc})",
                    path=str(self.path),
                ) from None
        self._decoders[key] = dec
        return dec

    def messages(
        self,
        topics: str | Iterable[str] | None = None,
        *,
        start_ns: int | None = None,
        end_ns: int | None = None,
        log_time_order: bool = True,
    ) -> Iterator[DatasetMessage]:
        """Decoded messages in ``log_time`` order.

        Parameters
        ----------
        topics : str or iterable of str, optional
            Only these topics (default: all).
        start_ns, end_ns : int, optional
            Only ``start_ns <= log_time < end_ns``.
        log_time_order : bool
            False: in storage order instead (a stable sort by ``log_time_ns`` then gives
            the log-time order).

        A stream: the first message costs a chunk (more where chunks overlap in time); by
        the message indexes where the file has them, in the ``mcap`` reader's order.
        """
        wanted = [topics] if isinstance(topics, str) else None if topics is None else list(topics)
        for schema, channel, msg in self._raw(wanted, start_ns, end_ns, log_time_order):
            decoded = self._decode(schema, channel, msg.data)
            yield DatasetMessage(channel.topic, msg.log_time, msg.publish_time, decoded)

    def topic_messages(self, topic: str) -> list[DatasetMessage]:
        """All messages of ``topic``, as ``messages(topic)`` gives them (log-time order),
        as a list (export, view, the segment readers and the catalog want whole topics)."""
        return list(self.messages(topic))

    def records(
        self,
        topics: str | Iterable[str] | None = None,
        *,
        start_ns: int | None = None,
        end_ns: int | None = None,
        log_time_order: bool = True,
    ) -> Iterator[DatasetRecord]:
        """The messages as stored, not decoded (arguments as :meth:`messages`): also those
        of topics that this reader cannot decode (e.g. a JSON topic another tool added).
        :meth:`decode` decodes one."""
        if isinstance(topics, str):
            topics = [topics]
        for schema, channel, msg in self._raw(topics, start_ns, end_ns, log_time_order):
            yield DatasetRecord(
                channel.topic, msg.log_time, msg.publish_time, msg.data, schema, channel
            )

    def decode(self, record: DatasetRecord) -> Any:
        """The protobuf message of ``record``.

        Raises
        ------
        DatasetError
            Its topic has no protobuf schema, or an armcap schema unknown to this version.
        CorruptDatasetError
            Its bytes do not decode.
        """
        return self._decode(record.schema, record.channel, record.data)

    def _decode(self, schema: Schema | None, channel: Channel, data: bytes) -> Any:
        decode = self._decoder(schema, channel)
        try:
            return decode(data)
        except Exception as exc:
            raise self._corrupt(
                ValueError(f"topic '{channel.topic}': undecodable message: {exc}")
            ) from exc

    def attachments(self) -> dict[str, bytes]:
        """Attachments by name (e.g. ``calibration.toml``)."""
        self._file.seek(0)
        out: dict[str, bytes] = {}
        try:
            for att in SeekingReader(self._file).iter_attachments():
                if isinstance(att, Attachment):
                    out[att.name] = bytes(att.data)
        except Exception as exc:
            raise self._corrupt(exc) from exc
        return out

    def _require(self, topic: str) -> None:
        if topic not in self.info.topics:
            have = ", ".join(self.info.topics) or "none"
            raise DatasetError(
                f"{self.path}: no topic '{topic}' (topics: {have})", path=str(self.path)
            )

    # -- whole topics in bulk ------------------------------------------------------------

    def bulk_summary(self) -> Any:
        """The file's ``mcap.summary.Summary`` (chunk indexes and statistics).

        Raises
        ------
        BulkReadUnavailable
            The file has no summary section, no chunks, or message indexes that do not
            list every message (read message by message).
        """
        if self._summary is None:
            if not (self.info.from_summary and self.info.chunk_count > 0):
                raise BulkReadUnavailable(f"{self.path}: no summary section with chunks")
            self._file.seek(0)
            try:
                summary = SeekingReader(self._file).get_summary()
            except Exception as exc:
                raise self._corrupt(exc) from exc
            if summary is None or summary.statistics is None:
                raise BulkReadUnavailable(f"{self.path}: no summary statistics")
            try:
                check_message_indexes(self._file, summary)
            except BulkReadUnavailable:
                raise
            except Exception as exc:  # a damaged summary
                raise self._corrupt(exc) from exc
            self._summary = summary
        return self._summary

    @property
    def bulk_readable(self) -> bool:
        """Whether the file has the summary section that bulk reading and copying need."""
        try:
            self.bulk_summary()
        except BulkReadUnavailable:
            return False
        return True

    def bulk_file(self) -> Any:
        """The open binary file (for bulk chunk copies; do not close it)."""
        return self._file

    def bulk_payloads(self, topics: Iterable[str]) -> dict[str, TopicPayloads]:
        """The serialised messages of whole topics as slices of one buffer (log-time order).

        Topics the file does not have are left out.

        Raises
        ------
        BulkReadUnavailable
            The file lacks the indexes this needs (use :meth:`messages`).
        CorruptDatasetError
            A chunk or index is damaged.
        """
        summary = self.bulk_summary()
        try:
            return read_topic_payloads(self._file, summary, list(topics), self.crc_checked_chunks)
        except BulkReadUnavailable:
            raise
        except Exception as exc:
            raise self._corrupt(exc) from exc

    def check_indexes(self) -> None:
        """Check that every chunk's message indexes point at message records of their own
        channels inside the chunk, which the bulk readers (:meth:`bulk_payloads`) go by,
        one chunk in memory at a time.

        Raises
        ------
        BulkReadUnavailable
            The file has no summary section or message indexes that list every message
            (nothing reads it by them).
        CorruptDatasetError
            A chunk or index is damaged.
        """
        summary = self.bulk_summary()
        try:
            check_chunk_indexes(self._file, summary)
        except Exception as exc:
            raise self._corrupt(exc) from exc

    def read_raw_arrays(
        self,
        *,
        body_id: int | None = None,
        side: Literal["left", "right"] | None = None,
        leap: bool = True,
    ) -> tuple[KinectArrays, LeapArrays | None]:
        """Both raw topics as arrays in one pass over the file.

        The same as :meth:`read_kinect_arrays` and :meth:`read_leap_arrays` (the Leap
        arrays are None without a Leap topic or with ``leap=False``), but the chunks are
        decompressed once for both.

        Raises
        ------
        DatasetError
            The file has no Kinect topic, or ``body_id`` never appears.
        """
        self._require(TOPIC_KINECT_FRAMES)
        want_leap = leap and TOPIC_LEAP_FRAMES in self.info.topics
        topics = [TOPIC_KINECT_FRAMES, TOPIC_LEAP_FRAMES] if want_leap else [TOPIC_KINECT_FRAMES]
        with contextlib.suppress(BulkReadUnavailable, WireFormatError):
            payloads = self.bulk_payloads(topics)
            kinect = kinect_arrays_from_payloads_checked(
                payloads[TOPIC_KINECT_FRAMES], body_id=body_id, path=self.path
            )
            hands = None
            if want_leap:
                hands = leap_arrays_from_payloads_checked(payloads[TOPIC_LEAP_FRAMES], side=side)
            return kinect, hands
        items = [m for m in self.messages(topics, log_time_order=False)]
        items.sort(key=lambda m: m.log_time_ns)  # stable: the reader's log-time order
        kinect = kinect_arrays(
            [m for m in items if m.topic == TOPIC_KINECT_FRAMES], body_id=body_id, path=self.path
        )
        hands = None
        if want_leap:
            hands = leap_arrays([m for m in items if m.topic == TOPIC_LEAP_FRAMES], side=side)
        return kinect, hands

    def read_kinect_arrays(self, *, body_id: int | None = None) -> KinectArrays:
        """The whole ``/kinect/frames`` topic as arrays for one body.

        Parameters
        ----------
        body_id : int, optional
            The tracking id to extract. Default: the id present in the most frames
            (the first seen on a tie).

        Raises
        ------
        DatasetError
            The file has no Kinect topic, or ``body_id`` never appears.
        """
        self._require(TOPIC_KINECT_FRAMES)
        with contextlib.suppress(BulkReadUnavailable, WireFormatError):
            payloads = self.bulk_payloads([TOPIC_KINECT_FRAMES])[TOPIC_KINECT_FRAMES]
            return kinect_arrays_from_payloads_checked(payloads, body_id=body_id, path=self.path)
        return kinect_arrays(
            list(self.messages(TOPIC_KINECT_FRAMES)), body_id=body_id, path=self.path
        )

    def read_leap_arrays(self, *, side: Literal["left", "right"] | None = None) -> LeapArrays:
        """The whole ``/leap/frames`` topic as arrays for one hand.

        Parameters
        ----------
        side : {"left", "right"}, optional
            Which hand; default the first hand of each frame.
        """
        self._require(TOPIC_LEAP_FRAMES)
        with contextlib.suppress(BulkReadUnavailable, WireFormatError):
            payloads = self.bulk_payloads([TOPIC_LEAP_FRAMES])[TOPIC_LEAP_FRAMES]
            return leap_arrays_from_payloads_checked(payloads, side=side)
        return leap_arrays(list(self.messages(TOPIC_LEAP_FRAMES)), side=side)


def kinect_arrays_from_payloads_checked(
    payloads: TopicPayloads, *, body_id: int | None = None, path: str | Path = ""
) -> KinectArrays:
    """:class:`KinectArrays` decoded in bulk from ``/kinect/frames`` payloads.

    Raises
    ------
    WireFormatError
        Bytes outside armcap's layout: decode with :func:`kinect_arrays` instead.
    DatasetError
        ``body_id`` never appears.
    """
    return KinectArrays(**kinect_arrays_from_payloads(payloads, body_id=body_id, path=path))


def leap_arrays_from_payloads_checked(
    payloads: TopicPayloads, *, side: Literal["left", "right"] | None = None
) -> LeapArrays:
    """:class:`LeapArrays` decoded in bulk from ``/leap/frames`` payloads.

    Raises
    ------
    WireFormatError
        Bytes outside armcap's layout: decode with :func:`leap_arrays` instead.
    """
    return LeapArrays(**leap_arrays_from_payloads(payloads, side=side))


def kinect_arrays(
    items: list[DatasetMessage], *, body_id: int | None = None, path: str | Path = ""
) -> KinectArrays:
    """:meth:`DatasetReader.read_kinect_arrays` of ``/kinect/frames`` messages already read.

    Parameters
    ----------
    items : list of DatasetMessage
        The topic's messages in ``log_time`` order.
    body_id : int, optional
    path : str or Path
        For error messages.
    """
    n = len(items)
    if body_id is None:
        seen: Counter[int] = Counter()
        for item in items:
            seen.update({int(b.body_id) for b in item.message.bodies})
        body_id = max(seen, key=lambda k: seen[k]) if seen else None
    times = np.empty(n, dtype=np.int64)
    device = np.empty(n, dtype=np.int64)
    index = np.empty(n, dtype=np.int64)
    n_bodies = np.empty(n, dtype=np.int64)
    present = np.zeros(n, dtype=bool)
    positions = np.full((n, _N_KINECT, 3), np.nan)
    states = np.zeros((n, _N_KINECT), dtype=np.uint8)
    found = False
    for i, item in enumerate(items):
        m = item.message
        times[i] = item.log_time_ns
        device[i] = m.device_time_ns
        index[i] = m.frame_index
        n_bodies[i] = len(m.bodies)
        for body in m.bodies:
            if int(body.body_id) == body_id:
                present[i] = True
                found = True
                positions[i] = np.asarray(body.positions_m, dtype=np.float64).reshape(_N_KINECT, 3)
                states[i] = np.frombuffer(body.tracking_state, dtype=np.uint8)
                break
    if body_id is not None and not found:
        raise DatasetError(
            f"{path}: topic '{TOPIC_KINECT_FRAMES}': no frame has body id {body_id}",
            path=str(path),
        )
    arrays = _frozen(
        times_ns=times,
        device_times_ns=device,
        frame_index=index,
        present=present,
        n_bodies=n_bodies,
        positions_m=positions,
        states=states,
    )
    return KinectArrays(body_id=body_id, **arrays)


def leap_arrays(
    items: list[DatasetMessage], *, side: Literal["left", "right"] | None = None
) -> LeapArrays:
    """:meth:`DatasetReader.read_leap_arrays` of ``/leap/frames`` messages already read.

    Parameters
    ----------
    items : list of DatasetMessage
        The topic's messages in ``log_time`` order.
    side : {"left", "right"}, optional
    """
    n = len(items)
    vec = {name: np.full((n, 3), np.nan) for name in LEAP_HAND_VECTORS}
    joints = np.full((n, 5, 5, 3), np.nan)
    tips = np.full((n, 5, 3), np.nan)
    pinch = np.full(n, np.nan)
    grab = np.full(n, np.nan)
    conf = np.zeros(n)
    hand_id = np.full(n, -1, dtype=np.int64)
    present = np.zeros(n, dtype=bool)
    times = np.empty(n, dtype=np.int64)
    device = np.empty(n, dtype=np.int64)
    frame_id = np.empty(n, dtype=np.int64)
    n_hands = np.empty(n, dtype=np.int64)
    for i, item in enumerate(items):
        m = item.message
        times[i] = item.log_time_ns
        device[i] = m.device_time_ns
        frame_id[i] = m.frame_id
        n_hands[i] = len(m.hands)
        hand = next((h for h in m.hands if side is None or h.side == side), None)
        if hand is None:
            continue
        present[i] = True
        hand_id[i] = hand.hand_id
        conf[i] = hand.confidence
        for name, arr in vec.items():
            arr[i] = getattr(hand, name)
        joints[i] = np.asarray(hand.finger_joints_m, dtype=np.float64).reshape(5, 5, 3)
        tips[i] = np.asarray(hand.finger_tips_m, dtype=np.float64).reshape(5, 3)
        pinch[i] = hand.pinch_strength
        grab[i] = hand.grab_strength
    arrays = _frozen(
        times_ns=times,
        device_times_ns=device,
        frame_id=frame_id,
        present=present,
        hand_id=hand_id,
        n_hands=n_hands,
        confidence=conf,
        finger_joints_m=joints,
        finger_tips_m=tips,
        pinch_strength=pinch,
        grab_strength=grab,
        **vec,
    )
    return LeapArrays(side=side, **arrays)
