"""Logging of whole session streams to Rerun, one ``send_columns`` call per entity.

Each function takes the arrays of one topic and a :class:`rerun.RecordingStream`, logs
the static parts (annotation contexts, sensor frames, series styles) with
``static=True`` and the time-varying parts as columns on two timelines: ``time``
(timestamp, MCAP ``log_time``) and ``session_time`` (duration since the file's first
message). A frame whose data is all NaN logs an empty batch, which clears the entity.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
import rerun as rr

from ._reader import KinectArrays, LeapArrays
from ._schemas import plus_minus_ms
from ._view_data import (
    ArmAngleArrays,
    BodyFrameArrays,
    FusedArrays,
    SegmentArrays,
    TcpArrays,
    leap_hand_keypoints,
)
from ._view_style import (
    BONE_COLORS,
    ENTITY_BODY,
    ENTITY_EVENTS,
    ENTITY_FUSED,
    ENTITY_KINECT,
    ENTITY_LEAP,
    ENTITY_LEAP_HAND,
    ENTITY_SEGMENTS,
    ENTITY_SERIES,
    ENTITY_SKELETON,
    ENTITY_TCP,
    ENTITY_TCP_TRAIL,
    ENTITY_WORLD,
    KINECT_JOINT_NAMES,
    LEAP_HAND_CONNECTIONS,
    LEAP_HAND_KEYPOINTS,
    STATE_COLORS,
    TIMELINE_SESSION,
    TIMELINE_TIME,
    bone_index_pairs,
    confidence_colors,
    fused_colors,
)

__all__ = [
    "log_arm_angle",
    "log_body_frame",
    "log_fused",
    "log_kinect",
    "log_leap",
    "log_segments",
    "log_series",
    "log_static_scene",
    "log_tcp",
    "skeleton_context",
    "time_columns",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

_FUSED_COLOR = (80, 140, 255, 255)
_TRAIL_COLOR = (255, 120, 30)
# Rough device sizes (m), only drawn so the sensors are easy to find.
_KINECT_HALF_SIZES = (0.125, 0.033, 0.033)
_LEAP_HALF_SIZES = (0.040, 0.006, 0.015)


def time_columns(times_ns: npt.ArrayLike, start_ns: int) -> list[rr.TimeColumn]:
    """The ``time`` and ``session_time`` columns of rows stamped ``times_ns`` (int ns)."""
    t = np.asarray(times_ns, dtype=np.int64)
    return [
        rr.TimeColumn(TIMELINE_TIME, timestamp=t.astype("datetime64[ns]")),
        rr.TimeColumn(TIMELINE_SESSION, duration=(t - start_ns).astype("timedelta64[ns]")),
    ]


def skeleton_context(
    label: str,
    names: Sequence[str],
    bones: Sequence[tuple[int, int]],
    color: tuple[int, int, int],
) -> rr.AnnotationContext:
    """Class 0 of an entity: keypoint names and connections; ``color`` draws the bones."""
    return rr.AnnotationContext(
        [
            rr.ClassDescription(
                info=rr.AnnotationInfo(id=0, label=label, color=color),
                keypoint_annotations=[
                    rr.AnnotationInfo(id=i, label=n) for i, n in enumerate(names)
                ],
                keypoint_connections=list(bones),
            )
        ]
    )


def log_static_scene(
    rec: rr.RecordingStream,
    *,
    leap2kinect: FloatArray | None,
    axis_length_m: float,
    with_leap: bool,
    start_ns: int | None = None,
) -> None:
    """World axes convention, the Kinect frame and, when calibrated, the Leap frame (static).

    Parameters
    ----------
    leap2kinect : ndarray of shape (4, 4) or None
        None: the Leap frame is drawn at the Kinect origin and a warning is logged on
        ``events``.
    start_ns : int, optional
        Time of that warning (the start of the session, where a text log view shows it);
        None logs it as static.
    """
    rec.log(ENTITY_WORLD, rr.ViewCoordinates.RIGHT_HAND_Y_UP, static=True)
    sensor_axes = 1.5 * axis_length_m
    rec.log(ENTITY_KINECT, rr.TransformAxes3D(sensor_axes), static=True)
    rec.log(
        f"{ENTITY_KINECT}/device",
        rr.Boxes3D(half_sizes=[_KINECT_HALF_SIZES], colors=[(90, 90, 90, 255)], labels=["Kinect"]),
        static=True,
    )
    if not with_leap:
        return
    if leap2kinect is not None:
        rec.log(
            ENTITY_LEAP,
            rr.Transform3D(translation=leap2kinect[:3, 3], mat3x3=leap2kinect[:3, :3]),
            static=True,
        )
    else:
        text = (
            "no calibration: the Leap frame is drawn at the Kinect origin "
            "(give a leap2kinect, e.g. armcap view --calibration FILE)"
        )
        if start_ns is None:
            rec.log(ENTITY_EVENTS, rr.TextLog(text, level=rr.TextLogLevel.WARN), static=True)
        else:
            rec.send_columns(
                ENTITY_EVENTS,
                indexes=time_columns([start_ns], start_ns),
                columns=rr.TextLog.columns(text=[text], level=["WARN"]),
            )
    rec.log(ENTITY_LEAP, rr.TransformAxes3D(sensor_axes), static=True)
    rec.log(
        f"{ENTITY_LEAP}/device",
        rr.Boxes3D(half_sizes=[_LEAP_HALF_SIZES], colors=[(90, 90, 90, 255)], labels=["Leap"]),
        static=True,
    )


def log_series(
    rec: rr.RecordingStream,
    path: str,
    times_ns: npt.ArrayLike,
    values: npt.ArrayLike,
    *,
    start_ns: int,
    name: str,
    color: tuple[int, int, int] | None = None,
) -> None:
    """One named scalar series (NaN values are gaps).

    Parameters
    ----------
    path : str
        Entity path, e.g. ``series/arm_angle``.
    values : array_like of shape (n,)
    """
    v = np.asarray(values, dtype=np.float64)
    style = rr.SeriesLines(names=name, colors=None if color is None else [color])
    rec.log(path, style, static=True)
    rec.send_columns(
        path, indexes=time_columns(times_ns, start_ns), columns=rr.Scalars.columns(scalars=v)
    )


def _points_columns(
    positions: FloatArray, colors: npt.NDArray[np.uint8], *, per_point_colors: bool
) -> tuple[rr.ComponentColumnList, IntArray]:
    """Points of each row, NaN ones dropped, with their keypoint ids (row lengths returned)."""
    n, k = positions.shape[:2]
    valid = np.isfinite(positions).all(axis=-1)
    lengths = valid.sum(axis=1)
    keypoints = np.broadcast_to(np.arange(k, dtype=np.uint16), (n, k))[valid]
    cols = rr.Points3D.columns(positions=positions[valid], keypoint_ids=keypoints).partition(
        lengths
    )
    if per_point_colors:
        color_col = rr.Points3D.columns(colors=colors[valid]).partition(lengths)
    else:  # one colour per row, applied to every point of it
        color_col = rr.Points3D.columns(colors=colors).partition(np.ones(n, dtype=np.int64))
    return rr.ComponentColumnList([*cols, *color_col]), lengths


def log_kinect(
    rec: rr.RecordingStream,
    kinect: KinectArrays,
    *,
    start_ns: int,
    joint_names: Sequence[str] = KINECT_JOINT_NAMES,
    radius_m: float = 0.015,
) -> None:
    """The Kinect skeleton (joints coloured by TrackingState) and its tracked-joint counts.

    Joints: green Tracked, orange Inferred; NotTracked (NaN) joints are not drawn, and
    bones are drawn between drawn joints only.
    """
    names = tuple(joint_names)
    rec.log(
        ENTITY_SKELETON,
        skeleton_context("kinect", names, bone_index_pairs(names), BONE_COLORS["kinect"]),
        static=True,
    )
    rec.log(
        ENTITY_SKELETON,
        rr.Points3D.from_fields(class_ids=[0], radii=[radius_m], show_labels=False),
        static=True,
    )
    if kinect.times_ns.shape[0] == 0:
        return
    colors = STATE_COLORS[np.minimum(kinect.states, 2)]
    columns, _ = _points_columns(kinect.positions_m, colors, per_point_colors=True)
    rec.send_columns(
        ENTITY_SKELETON, indexes=time_columns(kinect.times_ns, start_ns), columns=columns
    )
    present = kinect.present
    tracked = np.where(present, (kinect.states == 2).sum(axis=1), np.nan)
    inferred = np.where(present, (kinect.states == 1).sum(axis=1), np.nan)
    log_series(
        rec,
        f"{ENTITY_SERIES}/kinect/tracked_joints",
        kinect.times_ns,
        tracked,
        start_ns=start_ns,
        name="Kinect joints Tracked",
        color=(60, 200, 90),
    )
    log_series(
        rec,
        f"{ENTITY_SERIES}/kinect/inferred_joints",
        kinect.times_ns,
        inferred,
        start_ns=start_ns,
        name="Kinect joints Inferred",
        color=(255, 165, 0),
    )


def log_leap(
    rec: rr.RecordingStream, leap: LeapArrays, *, start_ns: int, radius_m: float = 0.006
) -> None:
    """The Leap hand (fingers, palm, wrist, elbow; coloured by confidence) and its confidence."""
    rec.log(
        ENTITY_LEAP_HAND,
        skeleton_context(
            "leap hand", LEAP_HAND_KEYPOINTS, LEAP_HAND_CONNECTIONS, BONE_COLORS["leap"]
        ),
        static=True,
    )
    rec.log(
        ENTITY_LEAP_HAND,
        rr.Points3D.from_fields(class_ids=[0], radii=[radius_m], show_labels=False),
        static=True,
    )
    if leap.times_ns.shape[0] == 0:
        return
    points = leap_hand_keypoints(leap)
    points[~leap.present] = np.nan
    columns, _ = _points_columns(points, confidence_colors(leap.confidence), per_point_colors=False)
    rec.send_columns(
        ENTITY_LEAP_HAND, indexes=time_columns(leap.times_ns, start_ns), columns=columns
    )
    conf = np.where(leap.present, leap.confidence, np.nan)
    log_series(
        rec,
        f"{ENTITY_SERIES}/leap/confidence",
        leap.times_ns,
        conf,
        start_ns=start_ns,
        name="Leap hand confidence",
        color=(200, 80, 200),
    )


def log_fused(
    rec: rr.RecordingStream,
    fused: FusedArrays,
    *,
    start_ns: int,
    joint_names: Sequence[str] = KINECT_JOINT_NAMES,
    weight_joints: Sequence[str] = (),
    radius_m: float = 0.02,
) -> None:
    """The fused skeleton (coloured by confidence) and the fusion weights of ``weight_joints``.

    The fused frame must be ``kinect`` (the only one drawn); joints beyond the Kinect
    names are drawn without bones.
    """
    n_joints = fused.positions_m.shape[1]
    names = tuple(joint_names)
    if len(names) != n_joints:
        names = tuple(f"joint{i}" for i in range(n_joints))
    rec.log(
        ENTITY_FUSED,
        skeleton_context("fused", names, bone_index_pairs(names), BONE_COLORS["fused"]),
        static=True,
    )
    rec.log(
        ENTITY_FUSED,
        rr.Points3D.from_fields(class_ids=[0], radii=[radius_m], show_labels=False),
        static=True,
    )
    if fused.times_ns.shape[0] == 0:
        return
    colors = fused_colors(fused.confidence)
    columns, _ = _points_columns(fused.positions_m, colors, per_point_colors=True)
    rec.send_columns(ENTITY_FUSED, indexes=time_columns(fused.times_ns, start_ns), columns=columns)
    index = {name: i for i, name in enumerate(names)}
    for name in weight_joints:
        if name in index:
            log_series(
                rec,
                f"{ENTITY_SERIES}/fusion_weights/{name}",
                fused.times_ns,
                fused.confidence[:, index[name]],
                start_ns=start_ns,
                name=f"fused {name}",
            )


def log_body_frame(
    rec: rr.RecordingStream, body: BodyFrameArrays, *, start_ns: int, axis_length_m: float
) -> None:
    """The body frame's pose in the ``kinect`` frame (valid rows) and its axes."""
    rec.log(ENTITY_BODY, rr.TransformAxes3D(axis_length_m), static=True)
    ok = body.valid & np.isfinite(body.body2frame).all(axis=(1, 2))
    if not ok.any():
        return
    t = body.body2frame[ok]
    rec.send_columns(
        ENTITY_BODY,
        indexes=time_columns(body.times_ns[ok], start_ns),
        columns=rr.Transform3D.columns(translation=t[:, :3, 3], mat3x3=t[:, :3, :3]),
    )


def _fading_trail(
    times_ns: IntArray, positions_m: FloatArray, *, trail_s: float, steps: int
) -> tuple[FloatArray, IntArray, npt.NDArray[np.uint8], IntArray]:
    """Per row: the last ``trail_s`` of the path as up to ``steps`` strips, older ones fainter.

    Row i's window (samples within ``trail_s`` before it, itself included) is cut at
    ``steps + 1`` evenly spaced samples; piece k (0 oldest) gets alpha
    ``linspace(40, 255, steps)[k]``. Pieces of a single sample (short windows) are dropped.

    Returns
    -------
    points : ndarray of shape (n_points, 3)
    strip_lengths : ndarray of shape (n_strips,)
        Points per strip (consecutive strips share their joining point).
    colors : ndarray of shape (n_strips, 4), uint8
    row_strips : ndarray of shape (n_rows,)
        Strips per row.
    """
    n = times_ns.shape[0]
    first = np.searchsorted(times_ns, times_ns - int(trail_s * 1e9), side="left")
    span = np.arange(n) - first  # window length - 1
    k = np.arange(steps + 1)
    cuts = first[:, None] + np.round(span[:, None] * k[None, :] / steps).astype(np.int64)
    starts, ends = cuts[:, :-1], cuts[:, 1:]  # (n, steps)
    keep = ends > starts
    alpha = np.broadcast_to(np.linspace(40, 255, steps).round().astype(np.uint8), keep.shape)
    lengths = (ends - starts + 1)[keep]
    start = starts[keep]
    total = int(lengths.sum())
    offsets = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    index = np.repeat(start - offsets, lengths) + np.arange(total)
    colors = np.empty((lengths.shape[0], 4), dtype=np.uint8)
    colors[:, :3] = _TRAIL_COLOR
    colors[:, 3] = alpha[keep]
    return positions_m[index], lengths.astype(np.int64), colors, keep.sum(axis=1)


def _strips_array(points: FloatArray, lengths: IntArray) -> Any:
    """Line strips as one Arrow array (rerun converts a list of arrays strip by strip)."""
    import pyarrow as pa

    dtype = getattr(rr.components.LineStrip3DBatch, "_ARROW_DATATYPE", None)
    if dtype is None:  # pragma: no cover - older/newer rerun: take the slow, public path
        return np.split(points, np.cumsum(lengths)[:-1]) if lengths.size else []
    flat = pa.array(np.ascontiguousarray(points, dtype=np.float32).ravel(), type=pa.float32())
    inner = pa.FixedSizeListArray.from_arrays(flat, type=dtype.value_type)
    offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int32)
    return pa.ListArray.from_arrays(pa.array(offsets), inner, type=dtype)


def log_tcp(
    rec: rr.RecordingStream,
    tcp: TcpArrays,
    *,
    start_ns: int,
    axis_length_m: float,
    trail_s: float,
    trail_steps: int,
) -> None:
    """TCP pose in the body frame (axes), a fading trail of its path, and its speed.

    The speed is the norm of the central-difference velocity of the valid positions
    (body frame), m/s.
    """
    rec.log(ENTITY_TCP, rr.TransformAxes3D(axis_length_m), static=True)
    ok = (
        tcp.valid & np.isfinite(tcp.position_m).all(axis=1) & np.isfinite(tcp.quat_wxyz).all(axis=1)
    )
    if not ok.any():
        return
    times = tcp.times_ns[ok]
    pos = tcp.position_m[ok]
    quat_xyzw = tcp.quat_wxyz[ok][:, [1, 2, 3, 0]]
    rec.send_columns(
        ENTITY_TCP,
        indexes=time_columns(times, start_ns),
        columns=rr.Transform3D.columns(translation=pos, quaternion=quat_xyzw),
    )
    if trail_s > 0 and times.shape[0] >= 2:
        points, lengths, colors, row_strips = _fading_trail(
            times, pos, trail_s=trail_s, steps=trail_steps
        )
        strips = _strips_array(points, lengths)
        rec.log(ENTITY_TCP_TRAIL, rr.LineStrips3D.from_fields(radii=[0.003]), static=True)
        rec.send_columns(
            ENTITY_TCP_TRAIL,
            indexes=time_columns(times, start_ns),
            columns=rr.LineStrips3D.columns(strips=strips, colors=colors).partition(row_strips),
        )
    if times.shape[0] >= 3:
        t_s = (times - times[0]) / 1e9
        speed = np.linalg.norm(np.gradient(pos, t_s, axis=0), axis=1)
        log_series(
            rec,
            f"{ENTITY_SERIES}/tcp_speed",
            times,
            speed,
            start_ns=start_ns,
            name="TCP speed (m/s)",
            color=_TRAIL_COLOR,
        )


def log_arm_angle(rec: rr.RecordingStream, arm: ArmAngleArrays, *, start_ns: int) -> None:
    """The arm angle series (rad; NaN where undefined)."""
    log_series(
        rec,
        f"{ENTITY_SERIES}/arm_angle",
        arm.times_ns,
        arm.arm_angle_rad,
        start_ns=start_ns,
        name=f"arm angle (rad, {arm.reference or 'human'} reference)",
        color=(30, 160, 220),
    )


def log_segments(rec: rr.RecordingStream, segments: SegmentArrays, *, start_ns: int) -> None:
    """Segments as events: a state lane (segment / rest) and a text log entry per boundary."""
    n = segments.index.shape[0]
    if n == 0:
        return
    names = [
        label or f"segment {int(i)}"
        for i, label in zip(segments.index, segments.label, strict=True)
    ]
    times = np.empty(2 * n, dtype=np.int64)
    times[0::2] = segments.start_ns
    times[1::2] = segments.end_ns
    order = np.argsort(times, kind="stable")
    states = [s for name in names for s in (name, "rest")]

    texts = []
    for k in range(n):
        dur = (segments.end_ns[k] - segments.start_ns[k]) / 1e9
        texts.append(
            f"{names[k]} starts{plus_minus_ms(segments.start_sigma_s[k])} ({dur:.2f} s, "
            f"peak {segments.peak_speed_m_s[k]:.2f} m/s)"
        )
        texts.append(f"{names[k]} ends{plus_minus_ms(segments.end_sigma_s[k])}")
    rec.send_columns(
        ENTITY_SEGMENTS,
        indexes=time_columns(times[order], start_ns),
        columns=rr.StateChange.columns(state=[states[j] for j in order]),
    )
    rec.send_columns(
        ENTITY_EVENTS,
        indexes=time_columns(times[order], start_ns),
        columns=rr.TextLog.columns(text=[texts[j] for j in order], level=["INFO"] * (2 * n)),
    )
