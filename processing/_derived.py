"""Derived quantities of a (fused, smoothed) skeleton: body frame, TCP pose, arm angle.

Thin wrappers over :mod:`armcap.capture`'s frame geometry (the same functions make the
synthetic ground truth) that pick the joints by name, mirror the left arm, choose the
arm-angle reference and flag where a quantity is undefined (DESIGN.md "Frames").

Left arm: the joints are expressed in the body frame and mirrored through its x–z plane
(body y → −y) before the TCP and the arm angle are computed, so a left-arm session yields
the quantities of the mirror-image right arm: the same formulas, proper rotations, and
values directly comparable with right-arm data and models.

Body frame by a rigid trunk fit (:func:`trunk_body_frames`; the pipeline's default,
``"trunk_pose"``, fits the same template to the raw samples and smooths the pose,
:mod:`._trunk_pose`): the four joints of the definition alone give a noisy frame
(SpineMid is only 0.26 m above SpineBase, so its noise tilts z), and the TCP, expressed
in that frame about 0.5 m away, inherits the tilt. The upper trunk (SpineBase, SpineMid,
SpineShoulder, Neck, both shoulders) moves nearly as one rigid body, so its session
template (each joint's median
position in the per-frame body frame of the definition, re-framed so that the
definition applied to the template is the identity) is fitted to every frame by
weighted least squares (Kabsch), each joint weighted by the inverse of its noise
variance. The frame keeps the definition's meaning (exactly, for a rigid trunk) and
uses six joints instead of four, with a lever arm of 0.5 m instead of 0.26 m.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import numpy.typing as npt

from ..capture import (
    KinectJoint,
    arm_angle_rad,
    body_frames,
    continuous_quaternions,
    quaternions_wxyz_from_matrices,
    tcp_frames,
    transform_points,
)

__all__ = [
    "TRUNK_JOINTS",
    "ArmAngleReference",
    "arm_angles_rad",
    "body2kinect_frames",
    "fit_trunk_template",
    "invert_transforms",
    "tcp_poses_in_body",
    "trunk_body_frames",
    "trunk_template_m",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
ArmAngleReference = Literal["human", "yumi"]

_MIRROR_Y = np.diag([1.0, -1.0, 1.0])

#: The rigid upper trunk of :func:`trunk_body_frames` (the head turns and the hips
#: belong to the pelvis, so neither is in it); the first four define the body frame.
TRUNK_JOINTS: tuple[int, ...] = (
    int(KinectJoint.SpineBase),
    int(KinectJoint.SpineMid),
    int(KinectJoint.ShoulderLeft),
    int(KinectJoint.ShoulderRight),
    int(KinectJoint.SpineShoulder),
    int(KinectJoint.Neck),
)
#: Fewest frames with the whole trunk seen for a template; fewer: the definition's frames.
_MIN_TEMPLATE_FRAMES = 10
#: Sessions up to this many frames take the trunk template from all of them.
_TEMPLATE_ALL_FRAMES_UP_TO = 3000


def _side(arm: str) -> str:
    if arm not in ("right", "left"):
        raise ValueError(f"arm: expected 'right' or 'left', got {arm!r}")
    return "Right" if arm == "right" else "Left"


def body2kinect_frames(joints_m: FloatArray) -> FloatArray:
    """The body frame of every skeleton.

    Parameters
    ----------
    joints_m : ndarray of shape (n, 25, 3)
        Kinect joints in the ``kinect`` frame.

    Returns
    -------
    body2kinect : ndarray of shape (n, 4, 4)
        NaN where SpineBase, SpineMid or a shoulder is missing or degenerate.
    """
    j = np.asarray(joints_m, float)
    return body_frames(
        j[:, KinectJoint.SpineBase],
        j[:, KinectJoint.SpineMid],
        j[:, KinectJoint.ShoulderLeft],
        j[:, KinectJoint.ShoulderRight],
    )


def trunk_template_m(joints_m: FloatArray) -> FloatArray | None:
    """The rigid trunk of a session in its own body frame.

    Parameters
    ----------
    joints_m : ndarray of shape (n, 25, 3)
        Kinect joints in the ``kinect`` frame (fused, smoothed).

    Returns
    -------
    template_m : ndarray of shape (6, 3) or None
        :data:`TRUNK_JOINTS` in the ``body`` frame: the per-coordinate median over the
        frames that see the whole trunk of each joint in that frame's body frame, moved
        so that the body frame of the template itself is the identity. None when fewer
        than 10 frames see the whole trunk. Of more than 3000 frames every third is used:
        the medians move by microns (8 um on 10 minutes) and it takes half the time.
    """
    from . import _derived_kernels as kern  # numba: imported on first use

    j = np.asarray(joints_m, dtype=float)
    if j.shape[0] > _TEMPLATE_ALL_FRAMES_UP_TO:
        j = j[::3]
    j = np.ascontiguousarray(j)
    in_body = np.empty((j.shape[0], len(TRUNK_JOINTS), 3))
    count = kern.trunk_in_body(j, np.asarray(TRUNK_JOINTS, np.int64), in_body)
    if count < _MIN_TEMPLATE_FRAMES:
        return None
    template = _median_rows(in_body[:count])
    own = body_frames(template[0], template[1], template[2], template[3])
    if not np.all(np.isfinite(own)):
        return None
    return np.asarray(transform_points(invert_transforms(own), template), float)


def _median_rows(x: FloatArray) -> FloatArray:
    """``np.median(x, axis=0)`` of a finite (n, ...) array, n >= 1, the same numbers: one
    partition of contiguous columns (np.median's strided partition and NaN checks took 4-7
    ms on a 10-minute trunk, this 1.3 ms)."""
    n = x.shape[0]
    cols = x.reshape(n, -1).T.copy()
    k = n // 2
    if n % 2:
        cols.partition(k, axis=1)
        mid = cols[:, k]
    else:
        cols.partition((k - 1, k), axis=1)
        mid = (cols[:, k - 1] + cols[:, k]) / 2.0
    return np.asarray(mid.reshape(x.shape[1:]), float)


def trunk_body_frames(
    joints_m: FloatArray,
    sigma_m: FloatArray,
    *,
    template_m: FloatArray | None = None,
) -> FloatArray:
    """The body frame of every skeleton by a weighted rigid fit of the trunk.

    Parameters
    ----------
    joints_m : ndarray of shape (n, 25, 3)
        Kinect joints in the ``kinect`` frame; NaN joints get no weight.
    sigma_m : ndarray of shape (6,)
        Noise standard deviation of each of :data:`TRUNK_JOINTS` (m); the weights are
        ``1 / sigma_m**2``.
    template_m : ndarray of shape (6, 3), optional
        The trunk in the body frame; by default :func:`trunk_template_m` of ``joints_m``.

    Returns
    -------
    body2kinect : ndarray of shape (n, 4, 4)
        The rigid motion taking the template onto the frame's trunk joints in the least
        squares sense (weighted Kabsch); NaN in the top three rows (as in the definition)
        where fewer than three trunk joints are known or they lie on a line. Without a
        template (a session that never sees the whole trunk), the frames of the
        definition (:func:`body2kinect_frames`).
    """
    j = np.asarray(joints_m, float)
    template = trunk_template_m(j) if template_m is None else np.asarray(template_m, float)
    if template is None:
        return body2kinect_frames(j)
    w_joint = 1.0 / np.asarray(sigma_m, float) ** 2
    return _fit(np.ascontiguousarray(j), np.asarray(TRUNK_JOINTS, np.int64), w_joint, template)


def _fit(
    joints_m: FloatArray, trunk: IntArray, w_joint: FloatArray, template: FloatArray
) -> FloatArray:
    """The compiled weighted Kabsch fit, the SVD for the frames it leaves; ``w_joint``
    (T,) or per frame (n, T)."""
    from . import _derived_kernels as kern  # numba: imported on first use

    n = joints_m.shape[0]
    w = np.ascontiguousarray(np.broadcast_to(w_joint, (n, trunk.size)), dtype=float)
    out = np.empty((n, 4, 4))
    slow = np.empty(n, bool)
    if kern.trunk_fit(joints_m, trunk, w, np.ascontiguousarray(template), out, slow):
        out[slow] = _trunk_fit_svd(joints_m[slow][:, trunk], w[slow], template)
    return out


def fit_trunk_template(
    trunk_m: FloatArray, weights: FloatArray, template_m: FloatArray
) -> FloatArray:
    """The weighted Kabsch fit of the trunk template to each frame's trunk joints.

    Parameters
    ----------
    trunk_m : ndarray of shape (n, 6, 3)
        :data:`TRUNK_JOINTS` per frame (``kinect`` frame); NaN joints get no weight.
    weights : ndarray of shape (6,) or (n, 6)
        Weight of each joint (the inverse of its variance), per frame if 2-D.
    template_m : ndarray of shape (6, 3)

    Returns
    -------
    body2kinect : ndarray of shape (n, 4, 4)
        NaN in the top three rows where fewer than three joints are known or they lie
        on a line.
    """
    pts = np.ascontiguousarray(trunk_m, dtype=float)
    return _fit(pts, np.arange(pts.shape[1], dtype=np.int64), weights, template_m)


def _trunk_fit_svd(pts: FloatArray, w_joint: FloatArray, template: FloatArray) -> FloatArray:
    """:func:`trunk_body_frames` by a batched SVD (the frames the compiled fit leaves);
    ``w_joint`` (6,) or per frame (n, 6)."""
    known = np.all(np.isfinite(pts), axis=-1)
    w = np.where(known, w_joint, 0.0)
    total = w.sum(axis=1)
    safe = np.where(total > 0, total, 1.0)
    pts = np.where(known[..., None], pts, 0.0)
    c_pts = np.einsum("nk,nki->ni", w, pts) / safe[:, None]
    c_tpl = (w @ template) / safe[:, None]
    h = np.einsum("nk,nki,nkj->nij", w, template[None] - c_tpl[:, None], pts - c_pts[:, None])
    u, sv, vt = np.linalg.svd(h)
    v, ut = np.swapaxes(vt, -1, -2), np.swapaxes(u, -1, -2)
    d = np.ones((pts.shape[0], 3))
    d[:, 2] = np.sign(np.linalg.det(v @ ut))
    rot = v @ (d[:, :, None] * ut)
    out = np.zeros((pts.shape[0], 4, 4))
    out[:, :3, :3] = rot
    out[:, :3, 3] = c_pts - np.einsum("nij,nj->ni", rot, c_tpl)
    out[:, 3, 3] = 1.0
    with np.errstate(invalid="ignore", divide="ignore"):
        flat = ~(sv[:, 1] > 1e-6 * sv[:, 0])
    out[(np.count_nonzero(known, axis=1) < 3) | flat, :3] = np.nan  # as body_frames
    return out


def _arm_in_body(joints_m: FloatArray, body2kinect: FloatArray, arm: str) -> dict[str, FloatArray]:
    """Arm joints of one side in the body frame, mirrored for the left arm."""
    side = _side(arm)
    names = ("Shoulder", "Elbow", "Wrist", "Hand", "HandTip", "Thumb")
    idx = [int(KinectJoint[name + side]) for name in names]
    b2k = np.asarray(body2kinect, float)
    # Rᵀ(p − t) as row vectors: (p − t) R
    pts = (np.asarray(joints_m, float)[:, idx] - b2k[:, None, :3, 3]) @ b2k[:, :3, :3]
    if arm == "left":
        pts = pts @ _MIRROR_Y
    return dict(zip(names, np.moveaxis(pts, 1, 0), strict=True))


def invert_transforms(a2b: FloatArray) -> FloatArray:
    """Inverses (..., 4, 4) of rigid transforms: [Rᵀ, −Rᵀt]; NaN stays NaN."""
    a2b = np.asarray(a2b, float)
    out = np.zeros_like(a2b)
    rt = np.swapaxes(a2b[..., :3, :3], -1, -2)
    out[..., :3, :3] = rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", rt, a2b[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def tcp_and_arm_angle(
    joints_m: FloatArray,
    body2kinect: FloatArray,
    *,
    arm: Literal["right", "left"] = "right",
    reference: ArmAngleReference = "human",
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """:func:`tcp_poses_in_body` and :func:`arm_angles_rad` in one compiled pass over the
    frames (:mod:`._derived_kernels`; the same arithmetic): (tcp2body, quat_wxyz,
    psi_rad)."""
    if reference not in ("human", "yumi"):
        raise ValueError(f"reference: expected 'human' or 'yumi', got {reference!r}")
    from . import _derived_kernels as kern  # numba: imported on first use

    side = _side(arm)
    names = ("Shoulder", "Elbow", "Wrist", "Hand", "HandTip", "Thumb")
    idx = np.array([int(KinectJoint[name + side]) for name in names], np.int64)
    joints = np.ascontiguousarray(joints_m, dtype=np.float64)
    n = joints.shape[0]
    tcp2body, quat, psi = np.empty((n, 4, 4)), np.empty((n, 4)), np.empty(n)
    axis = np.array([0.0, 0.0, 1.0]) if reference == "human" else np.array([0.0, 1.0, 0.0])
    kern.tcp_and_arm_angle(
        joints, np.ascontiguousarray(body2kinect, dtype=np.float64), idx, arm == "left", axis,
        1e-3, tcp2body, quat, psi,
    )  # fmt: skip
    return tcp2body, quat, psi


def tcp_poses_in_body(
    joints_m: FloatArray, body2kinect: FloatArray, *, arm: Literal["right", "left"] = "right"
) -> tuple[FloatArray, FloatArray]:
    """TCP pose of the hand in the body frame, with a sign-continuous quaternion.

    Parameters
    ----------
    joints_m : ndarray of shape (n, 25, 3)
        ``kinect`` frame; the arm's HandTip (index tip), Thumb, Hand and Wrist are used.
    body2kinect : ndarray of shape (n, 4, 4)
    arm : {"right", "left"}
        The left arm is mirrored (module docstring).

    Returns
    -------
    tcp2body : ndarray of shape (n, 4, 4)
        NaN where undefined.
    quat_wxyz : ndarray of shape (n, 4)
        Orientation of ``tcp2body``, sign continuous over time (across NaN rows too).
    """
    return _tcp_poses(_arm_in_body(joints_m, body2kinect, arm))


def _tcp_poses(pts: dict[str, FloatArray]) -> tuple[FloatArray, FloatArray]:
    tcp2body = tcp_frames(pts["HandTip"], pts["Thumb"], pts["Hand"], pts["Wrist"])
    bad = ~np.all(np.isfinite(tcp2body), axis=(1, 2))
    tcp2body[bad] = np.nan
    quat = np.full((tcp2body.shape[0], 4), np.nan)
    good = ~bad
    if np.any(good):
        quat[good] = quaternions_wxyz_from_matrices(tcp2body[good, :3, :3])
    return tcp2body, continuous_quaternions(quat)


def arm_angles_rad(
    joints_m: FloatArray,
    body2kinect: FloatArray,
    *,
    arm: Literal["right", "left"] = "right",
    reference: ArmAngleReference = "human",
) -> FloatArray:
    """Arm (swivel) angle of every frame.

    Parameters
    ----------
    joints_m : ndarray of shape (n, 25, 3)
    body2kinect : ndarray of shape (n, 4, 4)
    arm : {"right", "left"}
    reference : {"human", "yumi"}
        Reference axis: body z (human convention) or body y (YuMi convention).

    Returns
    -------
    psi_rad : ndarray of shape (n,)
        In (−π, π]; NaN where undefined (elbow on the shoulder–wrist line, joints missing).
    """
    if reference not in ("human", "yumi"):
        raise ValueError(f"reference: expected 'human' or 'yumi', got {reference!r}")
    return _arm_angles(_arm_in_body(joints_m, body2kinect, arm), reference)


def _arm_angles(pts: dict[str, FloatArray], reference: str) -> FloatArray:
    axis = np.array([0.0, 0.0, 1.0]) if reference == "human" else np.array([0.0, 1.0, 0.0])
    with np.errstate(invalid="ignore"):
        return arm_angle_rad(pts["Shoulder"], pts["Elbow"], pts["Wrist"], axis)
