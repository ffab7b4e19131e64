"""``/fused/joints``, ``/derived/body_frame`` and ``/derived/tcp`` as whole-topic arrays.

Decoded in bulk from the wire bytes where the file has message indexes and the layout
``armcap process`` writes (:func:`~armcap.datasets.derived_topics`: every field present
in every message, the same joint count): no protobuf object per message, and one pass
over only the chunks that hold the topic (``armcap dataset segment`` of a 10-minute
session read its three topics in 1.7 s message by message). Anything else falls back to
decoding message by message, with the same arrays (tested).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np
import numpy.typing as npt

from ._bulk_read import BulkReadUnavailable, TopicPayloads
from ._errors import DatasetError
from ._reader import DatasetReader
from ._topics import TOPIC_BODY_FRAME, TOPIC_FUSED_JOINTS, TOPIC_TCP
from ._wire import WT_LEN, WT_VARINT, WireFields, WireFormatError, decode_fields, packed_doubles

__all__ = [
    "BodyFrameArrays",
    "FusedArrays",
    "TcpArrays",
    "read_body_frame_arrays",
    "read_fused_arrays",
    "read_tcp_arrays",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]
_T = TypeVar("_T")


def freeze(*arrays: np.ndarray) -> None:
    """Make the arrays read-only (the readers' results are shared, not copied)."""
    for arr in arrays:
        arr.flags.writeable = False


@dataclass(frozen=True, slots=True)
class FusedArrays:
    """``/fused/joints`` as arrays.

    Attributes
    ----------
    times_ns : ndarray of shape (n,), int64
    positions_m : ndarray of shape (n, n_joints, 3)
        In the frame named by ``frame``, metres; NaN where missing.
    confidence : ndarray of shape (n, n_joints)
        In [0, 1]; 0 where missing; 1 in a message without any (an older file).
    flags : ndarray of shape (n, n_joints), uint8
        Bit 0 interpolated, bit 1 outlier replaced.
    frame : str
        e.g. ``"kinect"``.
    """

    times_ns: IntArray
    positions_m: FloatArray
    confidence: FloatArray
    flags: npt.NDArray[np.uint8]
    frame: str


@dataclass(frozen=True, slots=True)
class BodyFrameArrays:
    """``/derived/body_frame`` as arrays.

    Attributes
    ----------
    times_ns : ndarray of shape (n,), int64
    body2frame : ndarray of shape (n, 4, 4)
        Body frame pose in ``frame`` (e.g. ``body2kinect``); NaN where invalid.
    valid : ndarray of shape (n,), bool
    frame : str
    """

    times_ns: IntArray
    body2frame: FloatArray
    valid: BoolArray
    frame: str


@dataclass(frozen=True, slots=True)
class TcpArrays:
    """``/derived/tcp`` as arrays (TCP pose in the body frame).

    Attributes
    ----------
    times_ns : ndarray of shape (n,), int64
    position_m : ndarray of shape (n, 3)
        ``body`` frame, metres.
    quat_wxyz : ndarray of shape (n, 4)
        tcp2body rotation.
    valid : ndarray of shape (n,), bool
    """

    times_ns: IntArray
    position_m: FloatArray
    quat_wxyz: FloatArray
    valid: BoolArray


# -- message by message ------------------------------------------------------------------


def _vector(values: Any, shape: tuple[int, ...], topic: str, i: int, field: str) -> FloatArray:
    arr = np.asarray(values, dtype=np.float64)
    size = int(np.prod(shape))
    if arr.size != size:
        raise DatasetError(
            f"topic '{topic}': message {i}: field '{field}' has {arr.size} values, "
            f"expected {size} for shape {shape}"
        )
    return arr.reshape(shape)


def _fused_by_message(reader: DatasetReader) -> FusedArrays | None:
    items = reader.topic_messages(TOPIC_FUSED_JOINTS)
    if not items:
        return None
    n_joints = len(items[0].message.positions_m) // 3
    n = len(items)
    times = np.empty(n, dtype=np.int64)
    pos = np.empty((n, n_joints, 3))
    conf = np.empty((n, n_joints))
    flags = np.zeros((n, n_joints), dtype=np.uint8)
    for i, item in enumerate(items):
        m = item.message
        times[i] = item.log_time_ns
        pos[i] = _vector(m.positions_m, (n_joints, 3), TOPIC_FUSED_JOINTS, i, "positions_m")
        if len(m.confidence):  # a file written before there was one: all Tracked
            conf[i] = _vector(m.confidence, (n_joints,), TOPIC_FUSED_JOINTS, i, "confidence")
        else:
            conf[i] = 1.0
        if len(m.flags) == n_joints:
            flags[i] = np.frombuffer(m.flags, dtype=np.uint8)
    freeze(times, pos, conf, flags)
    frame = items[0].message.frame or "kinect"
    return FusedArrays(times, pos, conf, flags, frame)


def _body_frame_by_message(reader: DatasetReader) -> BodyFrameArrays | None:
    items = reader.topic_messages(TOPIC_BODY_FRAME)
    if not items:
        return None
    n = len(items)
    times = np.empty(n, dtype=np.int64)
    poses = np.full((n, 4, 4), np.nan)
    valid = np.zeros(n, dtype=bool)
    for i, item in enumerate(items):
        m = item.message
        times[i] = item.log_time_ns
        valid[i] = bool(m.valid)
        if m.valid:
            poses[i] = _vector(m.body2frame, (4, 4), TOPIC_BODY_FRAME, i, "body2frame")
    freeze(times, poses, valid)
    return BodyFrameArrays(times, poses, valid, items[0].message.frame or "kinect")


def _tcp_by_message(reader: DatasetReader) -> TcpArrays | None:
    items = reader.topic_messages(TOPIC_TCP)
    if not items:
        return None
    n = len(items)
    times = np.empty(n, dtype=np.int64)
    pos = np.full((n, 3), np.nan)
    quat = np.full((n, 4), np.nan)
    valid = np.zeros(n, dtype=bool)
    for i, item in enumerate(items):
        m = item.message
        times[i] = item.log_time_ns
        valid[i] = bool(m.valid)
        if m.valid:
            pos[i] = _vector(m.position_m, (3,), TOPIC_TCP, i, "position_m")
            quat[i] = _vector(m.quat_wxyz, (4,), TOPIC_TCP, i, "quat_wxyz")
    freeze(times, pos, quat, valid)
    return TcpArrays(times, pos, quat, valid)


# -- in bulk ----------------------------------------------------------------------------


def _bulk(
    reader: DatasetReader, topic: str, decode: Callable[[TopicPayloads], _T]
) -> tuple[bool, _T | None]:
    """``(True, arrays)`` from the wire bytes (``arrays`` None without messages), or
    ``(False, None)`` where the file or the layout needs decoding message by message."""
    try:
        payloads = reader.bulk_payloads([topic])
    except BulkReadUnavailable:
        return False, None
    p = payloads.get(topic)
    if p is None or len(p) == 0:
        return True, None
    try:
        return True, decode(p)
    except WireFormatError:
        return False, None


def _string(p: TopicPayloads, fields: WireFields, number: int) -> str:
    """Field ``number`` (a string) of the first message, ``""`` where absent."""
    where, length = fields.last(number, WT_LEN, len(p))
    if where[0] < 0:
        return ""
    at = int(fields.offset[where[0]])
    return bytes(p.buffer[at : at + int(length[0])]).decode("utf-8")


def _bools(fields: WireFields, number: int, n: int) -> BoolArray:
    out: BoolArray = fields.last(number, WT_VARINT, n)[1] != 0
    return out


def _all_present(present: BoolArray, topic: str, field: str) -> None:
    if not present.all():
        raise WireFormatError(f"{topic}: '{field}' missing from some messages")


def _fused_from_payloads(p: TopicPayloads) -> FusedArrays:
    n = len(p)
    fields = decode_fields(p.buffer, p.starts, p.ends)
    idx = fields.select(3, WT_LEN)
    n_joints = int(fields.value[idx[0]]) // 8 if idx.size else 0
    pos, ok_pos = packed_doubles(p.buffer, fields, 2, n, 3 * n_joints)
    conf, ok_conf = packed_doubles(p.buffer, fields, 3, n, n_joints)
    _all_present(ok_pos & ok_conf, TOPIC_FUSED_JOINTS, "positions_m, confidence")
    where, length = fields.last(4, WT_LEN, n)
    flags = np.zeros((n, n_joints), dtype=np.uint8)
    ok = (where >= 0) & (length == np.uint64(n_joints))  # as message by message: else 0
    if ok.any():
        at = fields.offset[where[ok]]
        flags[ok] = p.buffer[at[:, None] + np.arange(n_joints)]
    times = p.log_time_ns.copy()
    positions = pos.reshape(n, n_joints, 3)
    freeze(times, positions, conf, flags)
    return FusedArrays(times, positions, conf, flags, _string(p, fields, 5) or "kinect")


def _body_frame_from_payloads(p: TopicPayloads) -> BodyFrameArrays:
    n = len(p)
    fields = decode_fields(p.buffer, p.starts, p.ends)
    poses, present = packed_doubles(p.buffer, fields, 2, n, 16)
    valid = _bools(fields, 3, n)
    _all_present(present | ~valid, TOPIC_BODY_FRAME, "body2frame")
    poses = np.where(valid[:, None], poses, np.nan).reshape(n, 4, 4)
    times = p.log_time_ns.copy()
    freeze(times, poses, valid)
    return BodyFrameArrays(times, poses, valid, _string(p, fields, 4) or "kinect")


def _tcp_from_payloads(p: TopicPayloads) -> TcpArrays:
    n = len(p)
    fields = decode_fields(p.buffer, p.starts, p.ends)
    pos, ok_pos = packed_doubles(p.buffer, fields, 2, n, 3)
    quat, ok_quat = packed_doubles(p.buffer, fields, 3, n, 4)
    valid = _bools(fields, 4, n)
    _all_present((ok_pos & ok_quat) | ~valid, TOPIC_TCP, "position_m, quat_wxyz")
    pos = np.where(valid[:, None], pos, np.nan)
    quat = np.where(valid[:, None], quat, np.nan)
    times = p.log_time_ns.copy()
    freeze(times, pos, quat, valid)
    return TcpArrays(times, pos, quat, valid)


def read_fused_arrays(reader: DatasetReader) -> FusedArrays | None:
    """``/fused/joints`` as arrays in log-time order; None without messages.

    Raises
    ------
    DatasetError
        A message's arrays do not have the first message's joint count.
    """
    done, arrays = _bulk(reader, TOPIC_FUSED_JOINTS, _fused_from_payloads)
    return arrays if done else _fused_by_message(reader)


def read_body_frame_arrays(reader: DatasetReader) -> BodyFrameArrays | None:
    """``/derived/body_frame`` as arrays in log-time order (NaN poses where not valid);
    None without messages.

    Raises
    ------
    DatasetError
        A valid message's pose does not have 16 values.
    """
    done, arrays = _bulk(reader, TOPIC_BODY_FRAME, _body_frame_from_payloads)
    return arrays if done else _body_frame_by_message(reader)


def read_tcp_arrays(reader: DatasetReader) -> TcpArrays | None:
    """``/derived/tcp`` as arrays in log-time order (NaN where not valid); None without
    messages.

    Raises
    ------
    DatasetError
        A valid message's position or quaternion has the wrong number of values.
    """
    done, arrays = _bulk(reader, TOPIC_TCP, _tcp_from_payloads)
    return arrays if done else _tcp_by_message(reader)
