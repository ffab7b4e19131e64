"""Everything the Rerun view of a file shows, read as whole-topic arrays (no rerun here).

Raw sessions give Kinect and Leap arrays (:class:`DatasetReader`); processed datasets
add the fused and derived topics, read here. Every topic is optional: one that is absent
from the file is ``None`` and is simply not drawn.

All time stamps are the messages' MCAP ``log_time`` (arrival on the recording host), so
every stream of a file shares one clock.
"""

from __future__ import annotations

import sys
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from ._derived_arrays import (
    BodyFrameArrays,
    FusedArrays,
    TcpArrays,
    freeze,
    read_body_frame_arrays,
    read_fused_arrays,
    read_tcp_arrays,
)
from ._errors import DatasetError
from ._reader import DatasetReader, KinectArrays, LeapArrays
from ._schemas import segment_sigma_s
from ._topics import (
    ATTACHMENT_CALIBRATION,
    TOPIC_ARM_ANGLE,
    TOPIC_BODY_FRAME,
    TOPIC_CALIBRATION,
    TOPIC_FUSED_JOINTS,
    TOPIC_KINECT_FRAMES,
    TOPIC_LEAP_FRAMES,
    TOPIC_SEGMENTS,
    TOPIC_TCP,
)
from ._view_style import KINECT_JOINT_NAMES

__all__ = [
    "ArmAngleArrays",
    "BodyFrameArrays",
    "FusedArrays",
    "SegmentArrays",
    "SessionView",
    "TcpArrays",
    "leap_hand_keypoints",
    "read_session_view",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]


@dataclass(frozen=True, slots=True)
class ArmAngleArrays:
    """``/derived/arm_angle`` as arrays.

    Attributes
    ----------
    times_ns : ndarray of shape (n,), int64
    arm_angle_rad : ndarray of shape (n,)
        NaN where undefined.
    valid : ndarray of shape (n,), bool
    reference : str
        ``"human"`` (body z) or ``"yumi"`` (body y).
    """

    times_ns: IntArray
    arm_angle_rad: FloatArray
    valid: BoolArray
    reference: str


@dataclass(frozen=True, slots=True)
class SegmentArrays:
    """``/segments`` as arrays, one row per point-to-point segment.

    Attributes
    ----------
    index : ndarray of shape (n,), int64
    start_ns, end_ns : ndarray of shape (n,), int64
    label : tuple of str
    peak_speed_m_s : ndarray of shape (n,)
    start_sigma_s, end_sigma_s : ndarray of shape (n,)
        The boundaries' standard errors, seconds; NaN where the file has none.
    """

    index: IntArray
    start_ns: IntArray
    end_ns: IntArray
    label: tuple[str, ...]
    peak_speed_m_s: FloatArray
    start_sigma_s: FloatArray
    end_sigma_s: FloatArray


@dataclass(frozen=True, slots=True)
class SessionView:
    """What the view of one armcap MCAP file shows; absent topics are ``None``.

    Attributes
    ----------
    path : Path
    session : mapping of str to str
        The ``armcap.session`` metadata.
    joint_names : tuple of str
        Kinect joint names in array order (from the metadata, else the Kinect v2 names).
    start_ns : int
        ``log_time`` of the first message (origin of the ``session_time`` timeline).
    kinect, leap, fused, body_frame, tcp, arm_angle, segments
        The topics' arrays, or None.
    leap2kinect : ndarray of shape (4, 4) or None
        From ``/calibration``, the ``calibration.toml`` attachment, or the caller;
        None: the Leap is not placed.
    """

    path: Path
    session: Mapping[str, str]
    joint_names: tuple[str, ...]
    start_ns: int
    kinect: KinectArrays | None
    leap: LeapArrays | None
    fused: FusedArrays | None
    body_frame: BodyFrameArrays | None
    tcp: TcpArrays | None
    arm_angle: ArmAngleArrays | None
    segments: SegmentArrays | None
    leap2kinect: FloatArray | None


def leap_hand_keypoints(leap: LeapArrays) -> FloatArray:
    """The drawn keypoints of every Leap frame (layout of ``LEAP_HAND_KEYPOINTS``).

    Returns
    -------
    ndarray of shape (n, 28, 3)
        ``leap`` frame, metres: 25 finger joints, palm, wrist, elbow; NaN where absent.
    """
    n = leap.times_ns.shape[0]
    out = np.empty((n, 28, 3))
    out[:, :25] = leap.finger_joints_m.reshape(n, 25, 3)
    out[:, 25] = leap.palm_position_m
    out[:, 26] = leap.wrist_m
    out[:, 27] = leap.elbow_m
    return out


def _read_arm_angle(reader: DatasetReader) -> ArmAngleArrays | None:
    items = reader.topic_messages(TOPIC_ARM_ANGLE)
    if not items:
        return None
    times = np.array([it.log_time_ns for it in items], dtype=np.int64)
    valid = np.array([bool(it.message.valid) for it in items])
    angle = np.array([it.message.arm_angle_rad for it in items], dtype=np.float64)
    angle[~valid] = np.nan
    freeze(times, angle, valid)
    return ArmAngleArrays(times, angle, valid, items[0].message.reference)


def _read_segments(reader: DatasetReader) -> SegmentArrays | None:
    msgs = [it.message for it in reader.topic_messages(TOPIC_SEGMENTS)]
    if not msgs:
        return None
    msgs.sort(key=lambda m: m.start_ns)
    index = np.array([m.index for m in msgs], dtype=np.int64)
    start = np.array([m.start_ns for m in msgs], dtype=np.int64)
    end = np.array([m.end_ns for m in msgs], dtype=np.int64)
    peak = np.array([m.peak_speed_m_s for m in msgs], dtype=np.float64)
    sigmas = [
        np.array([segment_sigma_s(m, name) for m in msgs], dtype=np.float64)
        for name in ("start_sigma_s", "end_sigma_s")
    ]
    freeze(index, start, end, peak, *sigmas)
    return SegmentArrays(index, start, end, tuple(m.label for m in msgs), peak, *sigmas)


def _read_leap2kinect(reader: DatasetReader) -> FloatArray | None:
    last = None
    for item in reader.messages(TOPIC_CALIBRATION):
        last = item.message
    if last is None or len(last.leap2kinect) != 16:
        return None
    return np.asarray(last.leap2kinect, dtype=np.float64).reshape(4, 4)


def _leap2kinect_from_attachment(reader: DatasetReader) -> FloatArray | None:
    """``leap2kinect`` of the ``calibration.toml`` attachment (its ``[calibration]`` table)."""
    data = reader.attachments().get(ATTACHMENT_CALIBRATION)
    if data is None:
        return None
    try:
        doc = tomllib.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        warnings.warn(
            f"{reader.path}: attachment {ATTACHMENT_CALIBRATION} is not TOML ({exc}); "
            "the Leap is not placed",
            stacklevel=3,
        )
        return None
    table = doc.get("calibration", doc)
    value = table.get("leap2kinect") if isinstance(table, dict) else None
    if value is None:
        return None
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        arr = np.zeros(0)
    if arr.shape != (4, 4) or not np.all(np.isfinite(arr)):
        warnings.warn(
            f"{reader.path}: attachment {ATTACHMENT_CALIBRATION}: leap2kinect is not a finite "
            "4x4 matrix; the Leap is not placed",
            stacklevel=3,
        )
        return None
    return arr


def _leap_side(reader: DatasetReader) -> LeapArrays:
    arm = reader.session.get("arm", "")
    if arm in ("left", "right"):
        leap = reader.read_leap_arrays(side=arm)  # type: ignore[arg-type]
        if leap.present.any():
            return leap
    return reader.read_leap_arrays()


def read_session_view(path: str | Path, *, leap2kinect: npt.ArrayLike | None = None) -> SessionView:
    """Read every topic the view draws from an armcap MCAP file.

    Parameters
    ----------
    path : str or Path
        A raw session or a processed dataset.
    leap2kinect : array_like of shape (4, 4), optional
        Places the ``leap`` frame in the ``kinect`` frame when the file has no
        calibration (the file's wins: the ``/calibration`` topic, else the
        ``leap2kinect`` of its ``calibration.toml`` attachment).

    Returns
    -------
    SessionView

    Raises
    ------
    DatasetError
        The file is not readable, or has none of the topics the view draws.
    """
    path = Path(path)
    with DatasetReader(path) as reader:
        topics = set(reader.topics)
        drawn = {
            TOPIC_KINECT_FRAMES,
            TOPIC_LEAP_FRAMES,
            TOPIC_FUSED_JOINTS,
            TOPIC_BODY_FRAME,
            TOPIC_TCP,
            TOPIC_ARM_ANGLE,
        }
        if not topics & drawn:
            raise DatasetError(
                f"{path}: nothing to view: none of the topics {', '.join(sorted(drawn))} "
                f"(the file has: {', '.join(sorted(topics)) or 'no topics'})",
                path=str(path),
            )
        session = dict(reader.session)
        names = tuple(n for n in session.get("joint_names", "").split(",") if n)
        if len(names) != len(KINECT_JOINT_NAMES):
            if names:
                warnings.warn(
                    f"{path}: metadata joint_names has {len(names)} names, expected "
                    f"{len(KINECT_JOINT_NAMES)}; using the Kinect v2 names",
                    stacklevel=2,
                )
            names = KINECT_JOINT_NAMES
        kinect = reader.read_kinect_arrays() if TOPIC_KINECT_FRAMES in topics else None
        leap = _leap_side(reader) if TOPIC_LEAP_FRAMES in topics else None
        fused = read_fused_arrays(reader) if TOPIC_FUSED_JOINTS in topics else None
        body = read_body_frame_arrays(reader) if TOPIC_BODY_FRAME in topics else None
        tcp = read_tcp_arrays(reader) if TOPIC_TCP in topics else None
        arm = _read_arm_angle(reader) if TOPIC_ARM_ANGLE in topics else None
        segments = _read_segments(reader) if TOPIC_SEGMENTS in topics else None
        calib = _read_leap2kinect(reader) if TOPIC_CALIBRATION in topics else None
        if calib is None and ATTACHMENT_CALIBRATION in reader.info.attachments:
            calib = _leap2kinect_from_attachment(reader)
        start_ns = reader.info.start_ns
    if calib is None and leap2kinect is not None:
        calib = np.asarray(leap2kinect, dtype=np.float64)
        if calib.shape != (4, 4) or not np.all(np.isfinite(calib)):
            raise ValueError(f"leap2kinect: expected a finite (4, 4) transform, got {calib}")
    if calib is not None:
        calib = calib.copy()
        calib.flags.writeable = False
    return SessionView(
        path=path,
        session=session,
        joint_names=names,
        start_ns=int(start_ns or 0),
        kinect=kinect,
        leap=leap,
        fused=fused,
        body_frame=body,
        tcp=tcp,
        arm_angle=arm,
        segments=segments,
        leap2kinect=calib,
    )
