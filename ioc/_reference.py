"""The IOC hand-off: one dataset segment becomes a :class:`ReferenceMotion` in a model's base frame.

DESIGN.md, "IOC hand-off". A processed dataset stores the TCP in the ``body`` frame
(``/derived/tcp``), the body frame in the ``kinect`` frame (``/derived/body_frame``) and the fused
joints in the ``kinect`` frame (``/fused/joints``). For every frame of the segment this module
takes

- the shoulder (``ShoulderRight``, or ``ShoulderLeft`` for a left-arm session) into the body frame,
  ``shoulder_body = inv(body2kinect) shoulder_kinect``;
- the TCP relative to it in body axes, ``p_rel = tcp_body - shoulder_body``;
- into the model's base frame, ``p_base = R (scale p_rel) + t`` with the model's ``body2base``
  = [R | t] and length ``scale`` (:func:`reference_body2base`); TCP orientations become
  ``R tcp2body``;
- the arm angle, recomputed from the fused shoulder, elbow and wrist in the base frame with the
  model's reference axis (``reference_arm_angle = "model"``), or as stored.

Time runs from the first valid frame of the segment; the duration T is the time to its last
valid frame, and the motion is resampled linearly onto ``reference_samples`` points of
normalised time t / T. A left-arm session is mirrored (body y -> -y) onto the right-arm models.

``body2base`` per model: the human model's base is the DH base of the right arm, whose
orientation in the body frame armcap fixes in :func:`armcap.capture.human_arm_base2body` (the
synthetic subject's); its inverse maps body axes onto the base, with the base origin at the
shoulder. The YuMi has no anatomical base: the config places the shoulder at
``yumi_body2base_xyz_m`` (the right arm's joint-2 origin) with body axes rotated by
``yumi_body2base_rpy_deg`` (default none: body x forward, y left, z up are yumi_body's axes)
and lengths scaled by ``yumi_reference_scale`` (0.8).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from ..capture import (
    KinectJoint,
    arm_angle_rad,
    human_arm_base2body,
    matrices_from_quaternions_wxyz,
    quaternions_wxyz_from_matrices,
    transform_points,
)
from ..configs import ArmcapError, IocConfig
from ..datasets import (
    TOPIC_ARM_ANGLE,
    TOPIC_BODY_FRAME,
    TOPIC_FUSED_JOINTS,
    TOPIC_TCP,
    DatasetReader,
    SegmentRecord,
    read_segments,
)
from ._bilevel import ReferenceMotion

__all__ = [
    "SegmentReferenceError",
    "SegmentSamples",
    "read_segment_samples",
    "reference_body2base",
    "reference_from_samples",
    "reference_from_segment",
    "rotation_from_rpy_deg",
]

FloatArray = npt.NDArray[np.float64]


class SegmentReferenceError(ArmcapError, ValueError):
    """A dataset segment that cannot become a reference (missing topic, too few valid frames)."""


def rotation_from_rpy_deg(rpy_deg: npt.ArrayLike) -> FloatArray:
    """Rotation matrix Rz(yaw) Ry(pitch) Rx(roll) from (roll, pitch, yaw) in degrees (3, 3).

    Examples
    --------
    >>> import numpy as np
    >>> np.round(rotation_from_rpy_deg([0.0, 0.0, 90.0]) @ [1.0, 0.0, 0.0], 6) + 0.0
    array([0., 1., 0.])
    """
    r, p, y = np.deg2rad(np.asarray(rpy_deg, dtype=np.float64))
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    rotation: FloatArray = rz @ ry @ rx
    return rotation


def reference_body2base(config: IocConfig) -> tuple[FloatArray, float]:
    """The model's ``body2base`` (4, 4) and length scale (module docstring).

    ``body2base`` takes points relative to the shoulder in body axes (m) into the base frame
    of ``config.model``, after they are multiplied by the scale.
    """
    out = np.eye(4)
    if config.model == "human":
        base2body = human_arm_base2body(config.human_upper_arm_m, config.human_forearm_m)
        out[:3, :3] = base2body[:3, :3].T
        return out, float(config.human_reference_scale)
    out[:3, :3] = rotation_from_rpy_deg(config.yumi_body2base_rpy_deg)
    out[:3, 3] = config.yumi_body2base_xyz_m
    return out, float(config.yumi_reference_scale)


def _orientation(config: IocConfig) -> bool:
    return bool(
        config.human_reference_orientation
        if config.model == "human"
        else config.yumi_reference_orientation
    )


@dataclass(frozen=True, slots=True)
class SegmentSamples:
    """The frames of one segment as read from a dataset (body frame, m; NaN where missing).

    Attributes
    ----------
    time_ns : ndarray of shape (n,)
        Frame times (int ns, the file's log time).
    tcp_body_m : ndarray of shape (n, 3)
        TCP position, body frame.
    tcp_quat_wxyz : ndarray of shape (n, 4)
        TCP orientation (tcp2body), body frame.
    shoulder_body_m, elbow_body_m, wrist_body_m : ndarray of shape (n, 3)
        Fused joints of the recorded arm, body frame.
    arm_angle_rad : ndarray of shape (n,)
        ``/derived/arm_angle`` as stored.
    valid : ndarray of shape (n,), bool
        TCP, body frame and shoulder valid and finite.
    label : str
        e.g. ``"s01/reach.mcap#3"``.
    """

    time_ns: npt.NDArray[np.int64]
    tcp_body_m: FloatArray
    tcp_quat_wxyz: FloatArray
    shoulder_body_m: FloatArray
    elbow_body_m: FloatArray
    wrist_body_m: FloatArray
    arm_angle_rad: FloatArray
    valid: npt.NDArray[np.bool_]
    label: str


_MIRROR = np.diag([1.0, -1.0, 1.0])


def read_segment_samples(
    path: str | Path, segment: int | SegmentRecord, *, label: str | None = None
) -> SegmentSamples:
    """Read the frames of one segment of a processed dataset (see :class:`SegmentSamples`).

    A left-arm session (``arm = "left"`` in its session metadata) is mirrored onto a right arm
    (body y -> -y).

    Raises
    ------
    SegmentReferenceError
        No segment of that index, or a processed topic is missing.
    """
    path = Path(path)
    label = label or path.name
    if isinstance(segment, SegmentRecord):
        seg = segment
    else:
        segments = read_segments(path)
        found = [s for s in segments if s.index == int(segment)]
        if not found:
            have = (
                f"it has segments {segments[0].index}..{segments[-1].index}"
                if segments
                else "it has none (run 'armcap process', then 'armcap dataset segment')"
            )
            raise SegmentReferenceError(f"{path}: no segment {segment} on '/segments'; {have}")
        seg = found[0]
    where = f"{label}#{seg.index}"
    with DatasetReader(path) as reader:
        for topic in (TOPIC_TCP, TOPIC_BODY_FRAME, TOPIC_FUSED_JOINTS):
            if topic not in reader.topics:
                raise SegmentReferenceError(
                    f"{path}: segment {seg.index}: no topic '{topic}' (a processed dataset is "
                    "needed: run armcap process)"
                )
        left = reader.session.get("arm", "right") == "left"

        def by_time(topic: str) -> dict[int, Any]:
            window = reader.messages(topic, start_ns=seg.start_ns, end_ns=seg.end_ns + 1)
            return {m.message.time_ns: m.message for m in window}

        tcp = by_time(TOPIC_TCP)
        body = by_time(TOPIC_BODY_FRAME)
        joints = by_time(TOPIC_FUSED_JOINTS)
        angle = by_time(TOPIC_ARM_ANGLE) if TOPIC_ARM_ANGLE in reader.topics else {}
    times = np.array(sorted(tcp), dtype=np.int64)
    n = len(times)
    side = "Left" if left else "Right"
    idx = [KinectJoint[f"{j}{side}"].value for j in ("Shoulder", "Elbow", "Wrist")]
    nan3 = np.full(3, np.nan)
    p_tcp, quat = np.full((n, 3), np.nan), np.full((n, 4), np.nan)
    b2k = np.full((n, 4, 4), np.nan)
    sew = np.full((n, 3, 3), np.nan)
    psi = np.full(n, np.nan)
    ok = np.zeros(n, dtype=bool)
    for i, t in enumerate(times.tolist()):
        m = tcp[t]
        if len(m.position_m) == 3 and len(m.quat_wxyz) == 4:
            p_tcp[i], quat[i] = m.position_m, m.quat_wxyz
        b = body.get(t)
        if b is not None and len(b.body2frame) == 16 and b.valid:
            b2k[i] = np.reshape(b.body2frame, (4, 4))
        j = joints.get(t)
        if j is not None and len(j.positions_m) >= 3 * (max(idx) + 1):
            pos = np.reshape(j.positions_m, (-1, 3))
            sew[i] = [pos[k] if k < len(pos) else nan3 for k in idx]
        a = angle.get(t)
        if a is not None and a.valid:
            psi[i] = a.arm_angle_rad
        ok[i] = bool(m.valid) and b is not None and bool(b.valid)
    finite = np.all(np.isfinite(b2k.reshape(n, 16)), axis=1)
    kinect2body = np.full_like(b2k, np.nan)
    kinect2body[finite] = np.linalg.inv(b2k[finite])
    sew_body = transform_points(kinect2body[:, None], sew)
    rot = np.full((n, 3, 3), np.nan)
    qok = np.all(np.isfinite(quat), axis=1)
    if np.any(qok):
        rot[qok] = matrices_from_quaternions_wxyz(quat[qok])
    if left:
        p_tcp = p_tcp @ _MIRROR
        sew_body = sew_body @ _MIRROR
        rot = _MIRROR @ rot @ _MIRROR
        psi = -psi
    quat_out = np.full((n, 4), np.nan)
    if np.any(qok):
        quat_out[qok] = quaternions_wxyz_from_matrices(rot[qok])
    valid = ok & finite & np.all(np.isfinite(p_tcp), axis=1)
    valid &= np.all(np.isfinite(sew_body[:, 0]), axis=1)
    return SegmentSamples(
        time_ns=times,
        tcp_body_m=p_tcp,
        tcp_quat_wxyz=quat_out,
        shoulder_body_m=sew_body[:, 0],
        elbow_body_m=sew_body[:, 1],
        wrist_body_m=sew_body[:, 2],
        arm_angle_rad=psi,
        valid=valid,
        label=where,
    )


def reference_from_samples(
    samples: SegmentSamples,
    config: IocConfig,
    *,
    arm_angle_reference: npt.ArrayLike | None = None,
) -> ReferenceMotion:
    """Map a segment's frames into the model's base frame (module docstring).

    Parameters
    ----------
    samples : SegmentSamples
    config : IocConfig
        ``model``, ``reference_samples``, ``reference_arm_angle``, the model's body2base and
        scale, and whether to keep the end orientations.
    arm_angle_reference : array_like of shape (3,), optional
        The model's arm-angle reference axis in its base frame (default +y, as
        ``arm_model_functions`` builds both models).

    Raises
    ------
    SegmentReferenceError
        Fewer than 3 valid frames, or no time between the first and last.
    """
    ok = samples.valid
    if np.count_nonzero(ok) < 3:
        raise SegmentReferenceError(
            f"{samples.label}: {np.count_nonzero(ok)} valid frames of {len(ok)} on "
            f"'{TOPIC_TCP}', '{TOPIC_BODY_FRAME}' and '{TOPIC_FUSED_JOINTS}' (need at least 3)"
        )
    t_ns = samples.time_ns[ok]
    t = (t_ns - t_ns[0]) / 1e9
    duration = float(t[-1])
    if not duration > 0.0:
        raise SegmentReferenceError(f"{samples.label}: the valid frames span no time")
    body2base, scale = reference_body2base(config)
    rot_b, t_b = body2base[:3, :3], body2base[:3, 3]
    shoulder = samples.shoulder_body_m[ok]
    p_rel = samples.tcp_body_m[ok] - shoulder
    p_base = (scale * p_rel) @ rot_b.T + t_b
    s_frames = t / duration
    s = np.linspace(0.0, 1.0, config.reference_samples)
    p = np.stack([np.interp(s, s_frames, p_base[:, k]) for k in range(3)], axis=1)
    if config.reference_arm_angle == "model":
        from ._arms import model_arm_angle_reference

        axis = (
            model_arm_angle_reference(config)
            if arm_angle_reference is None
            else arm_angle_reference
        )
        e = (samples.elbow_body_m[ok] - shoulder) @ rot_b.T
        w = (samples.wrist_body_m[ok] - shoulder) @ rot_b.T
        psi_frames = arm_angle_rad(np.zeros_like(e), e, w, np.asarray(axis, dtype=np.float64))
    elif config.reference_arm_angle == "dataset":
        psi_frames = samples.arm_angle_rad[ok]
    else:
        psi_frames = np.full(len(t), np.nan)
    psi = np.full(len(s), np.nan)
    good = np.isfinite(psi_frames)
    if np.count_nonzero(good) >= 2:
        psi = np.interp(s, s_frames[good], np.unwrap(psi_frames[good]))
        psi[(s < s_frames[good][0]) | (s > s_frames[good][-1])] = np.nan
    rotations: tuple[FloatArray | None, FloatArray | None] = (None, None)
    if _orientation(config):
        quat = samples.tcp_quat_wxyz[ok][[0, -1]]
        if np.all(np.isfinite(quat)):
            mats = matrices_from_quaternions_wxyz(quat)
            rotations = (rot_b @ mats[0], rot_b @ mats[1])
    return ReferenceMotion(s, p, psi, duration, rotations[0], rotations[1], samples.label)


def reference_from_segment(
    path: str | Path,
    segment: int | SegmentRecord,
    *,
    config: IocConfig | None = None,
    arm_angle_reference: npt.ArrayLike | None = None,
    label: str | None = None,
) -> ReferenceMotion:
    """A dataset segment as a reference motion in the base frame of ``config.model``.

    Parameters
    ----------
    path : str or Path
        A processed dataset (``/derived/tcp``, ``/derived/body_frame``, ``/fused/joints``,
        ``/segments``).
    segment : int or SegmentRecord
        The segment's ``index`` on ``/segments``, or the record itself.
    config : IocConfig, optional
    arm_angle_reference : array_like of shape (3,), optional
        See :func:`reference_from_samples`.
    label : str, optional
        Names the reference and its errors (default the file name); ``#<index>`` is appended.

    Returns
    -------
    ReferenceMotion
        Named ``<label>#<index>``.

    Raises
    ------
    SegmentReferenceError
    """
    config = IocConfig() if config is None else config
    samples = read_segment_samples(path, segment, label=label)
    return reference_from_samples(samples, config, arm_angle_reference=arm_angle_reference)
