"""The arm's joint angles from the processed arm points: least-squares inverse kinematics.

A rest-to-rest reach of the thesis's arm model moves all seven joints together from one
posture to the next; the segmentation's joint-space refinement fits that model to the
angles estimated here. Each frame's angles ``q`` (the 7-DOF human arm of
:func:`armcap.capture.human_arm_dh`, its base in the body frame by
:func:`armcap.capture.human_arm_base2body` at the shoulder) minimise the weighted squared
distances between the model's points and the measured ones, all in the body frame:
elbow, wrist and hand (the fused Kinect joints), the TCP and the tips of the TCP's three
axes (``lever_m`` long, its orientation). The hand is armcap's canonical hand
(:data:`armcap.capture.HAND_POINTS`, scaled to the hand's length), from which the TCP
is made as the pipeline makes it (:func:`armcap.capture.tcp_frames`).

The arm's geometry comes from the session itself: the shoulder's median position in
the body frame, the median upper-arm and forearm lengths and the hand length that puts
the TCP at its median distance from the wrist. A left arm is mirrored through the body's
sagittal plane (``y → -y``) onto the right arm's model.

The fit is Levenberg-Marquardt over all frames at once with the model's exact Jacobian
(a revolute joint ``i`` moves a point ``p`` by ``z_i × (p - o_i)`` and turns a direction
``a`` by ``z_i × a``), every frame started at the thesis's natural pose. Of the eight
angle sets that give the same points (the shoulder's, elbow's and wrist's symmetries) the
one nearest to the natural pose is kept, so that every frame is on the same branch, and
the angles are unwrapped along time. Each frame also gets the fit's information matrix
``JᵀWJ``, the inverse covariance of its angles under the points' noise.

Near a singular pose the angles can still jump between frames: with the arm stretched,
q3 and q5 turn about one axis and only their sum is determined (the real Kinect waves of
the test data jump by up to 180 degrees there). The information matrix then has a
direction of almost no weight, and the segmentation's fit of such a motion fails its
chi-square test and keeps the fit to the points.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..capture import (
    KINECT_N_JOINTS,
    NATURAL_POSE_RAD,
    KinectJoint,
    dh_forward_kinematics,
    hand_points_m,
    human_arm_base2body,
    human_arm_dh,
    matrices_from_quaternions_wxyz,
    tcp_frames,
)
from ._errors import ProcessingError

__all__ = ["ArmJointAngles", "arm_joint_angles", "shoulder_in_body"]

FloatArray = npt.NDArray[np.float64]

#: DH frame each measured point hangs on: elbow, wrist, hand, TCP, then the TCP's axes.
_POINT_FRAMES = (3, 5, 7, 7)
_N_POINTS = 7  # 4 positions + 3 axis tips
_MAX_ITERATIONS = 100
#: Stop once no frame's step would move a joint by more than this (rad).
_STEP_TOLERANCE_RAD = 1e-9
#: Frames whose fit leaves an RMS residual above this get no information (a wrong
#: branch, or points that no arm of this geometry reaches).
_MAX_RESIDUAL_M = 0.03
#: The arm model's points are the same for the angles ``s q + c`` of three symmetries
#: (signs ``s``, offsets ``c`` in rad): the shoulder's (q1 + π, -q2, q3 + π), the elbow's
#: (q3 + π, -q4 + π, q5 + π) and the wrist's (q5 + π, -q6 + π, q7 + π).
_SYMMETRIES = (
    (np.array([1.0, -1.0, 1.0, 1.0, 1.0, 1.0, 1.0]), np.pi * np.array([1.0, 0, 1, 0, 0, 0, 0])),
    (np.array([1.0, 1.0, 1.0, -1.0, 1.0, 1.0, 1.0]), np.pi * np.array([0.0, 0, 1, 1, 1, 0, 0])),
    (np.array([1.0, 1.0, 1.0, 1.0, 1.0, -1.0, 1.0]), np.pi * np.array([0.0, 0, 0, 0, 1, 1, 1])),
)


@dataclass(frozen=True)
class ArmJointAngles:
    """Joint angles of the arm per frame, with their information and the geometry used.

    Attributes
    ----------
    q_rad : ndarray of shape (n, 7)
        Angles of :func:`armcap.capture.human_arm_dh`'s joints (rad); NaN on frames
        without all points or whose fit failed.
    information : ndarray of shape (n, 7, 7)
        ``JᵀWJ`` at the solution, ``W`` each point's weight ``(σ_ref / σ)²`` (``σ_ref``
        the median TCP noise over the frames): the angles' inverse covariance in units of
        a TCP noise of ``σ_ref``; zero where ``q_rad`` is NaN.
    residual_m : ndarray of shape (n,)
        RMS distance of the model's points from the measured ones (m).
    shoulder_m : ndarray of shape (3,)
        Shoulder in the body frame (mirrored for a left arm).
    upper_arm_m, forearm_m, hand_m : float
        The arm's lengths.
    """

    q_rad: FloatArray
    information: FloatArray
    residual_m: FloatArray
    shoulder_m: FloatArray
    upper_arm_m: float
    forearm_m: float
    hand_m: float


def _hand_constants(hand_m: float) -> tuple[FloatArray, FloatArray]:
    """The palm (4,) and the TCP frame (4, 4) in DH frame 7, for a hand of ``hand_m``."""
    frames = dh_forward_kinematics(human_arm_dh(hand_m=hand_m), np.zeros(7))
    hand = hand_points_m(frames[None], hand_m)
    tips = hand["fingers"][0]
    tcp = tcp_frames(tips[1, 5][None], tips[0, 5][None], hand["palm"], frames[None, 5, :3, 3])[0]
    world2seven = np.linalg.inv(frames[7])
    palm: FloatArray = world2seven @ np.append(hand["palm"][0], 1.0)
    tcp_in7: FloatArray = world2seven @ tcp
    return palm, tcp_in7


def _tcp_reach_ratio() -> float:
    """Distance wrist - TCP of the canonical hand per metre of hand length."""
    frames = dh_forward_kinematics(human_arm_dh(hand_m=1.0), np.zeros(7))
    _, tcp_in7 = _hand_constants(1.0)
    tcp = frames[7] @ tcp_in7
    return float(np.linalg.norm(tcp[:3, 3] - frames[5, :3, 3]))


class _ArmModel:
    """Points and exact Jacobians of the arm of one geometry, vectorised over frames."""

    def __init__(self, shoulder_m: FloatArray, upper_arm_m: float, forearm_m: float, hand_m: float):
        self.base2body = human_arm_base2body(upper_arm_m, forearm_m)
        self.base2body[:3, 3] = shoulder_m
        self.dh = human_arm_dh(upper_arm_m, forearm_m, hand_m)
        self.palm_in7, self.tcp_in7 = _hand_constants(hand_m)

    def points(self, q_rad: FloatArray, lever_m: float) -> tuple[FloatArray, FloatArray]:
        """Model points (n, 7, 3) and their Jacobians (n, 7, 3, 7)."""
        frames = self.base2body @ dh_forward_kinematics(self.dh, q_rad)  # (n, 8, 4, 4)
        tcp = frames[:, 7] @ self.tcp_in7
        positions = np.stack(
            [
                frames[:, 3, :3, 3],
                frames[:, 5, :3, 3],
                (frames[:, 7] @ self.palm_in7)[:, :3],
                tcp[:, :3, 3],
            ],
            axis=1,
        )
        axes = lever_m * np.swapaxes(tcp[:, :3, :3], 1, 2)  # rows: the axes
        axis_z = frames[:, :7, :3, 2]  # joint i turns about z of frame i (n, 7, 3)
        origin = frames[:, :7, :3, 3]
        jac = np.zeros(positions.shape[:1] + (_N_POINTS, 3, 7))
        for k, last in enumerate(_POINT_FRAMES):  # joints 1..last move point k
            arm = positions[:, k, None, :] - origin[:, :last]
            jac[:, k, :, :last] = np.swapaxes(np.cross(axis_z[:, :last], arm), 1, 2)
        turned = np.cross(axis_z[:, None, :, :], axes[:, :, None, :])  # (n, 3, 7, 3)
        jac[:, 4:] = np.swapaxes(turned, 2, 3)
        return np.concatenate([positions, axes], axis=1), jac


def checked_joints_and_frames(
    positions_m: FloatArray, body2kinect: FloatArray, arm: str
) -> tuple[FloatArray, FloatArray]:
    """``positions_m`` (n, 25, 3) and ``body2kinect`` (n, 4, 4) as float arrays, after
    checking their shapes and ``arm``; a ProcessingError names what is wrong."""
    joints = np.asarray(positions_m, dtype=np.float64)
    frames = np.asarray(body2kinect, dtype=np.float64)
    n = joints.shape[0] if joints.ndim == 3 else -1
    if joints.shape != (n, KINECT_N_JOINTS, 3):
        raise ProcessingError(
            f"positions_m: expected shape (n, {KINECT_N_JOINTS}, 3), got {joints.shape}"
        )
    if frames.shape != (n, 4, 4):
        raise ProcessingError(f"body2kinect: expected shape ({n}, 4, 4), got {frames.shape}")
    if arm not in ("right", "left"):
        raise ProcessingError(f"arm: expected 'right' or 'left', got {arm!r}")
    return joints, frames


def shoulder_in_body(positions_m: FloatArray, body2kinect: FloatArray, *, arm: str) -> FloatArray:
    """The arm's fused shoulder (``/fused/joints``, ``kinect`` frame) in the body frame.

    Parameters
    ----------
    positions_m : ndarray of shape (n, 25, 3)
        Fused joints in the ``kinect`` frame, NaN where unknown.
    body2kinect : ndarray of shape (n, 4, 4)
        Body frame per frame (NaN where invalid).
    arm : {"right", "left"}

    Returns
    -------
    ndarray of shape (n, 3)
        Metres; NaN where either input is.
    """
    joints, frames = checked_joints_and_frames(positions_m, body2kinect, arm)
    shoulder = joints[:, KinectJoint["Shoulder" + arm.capitalize()]] - frames[:, :3, 3]
    out: FloatArray = np.einsum("nji,nj->ni", frames[:, :3, :3], shoulder)  # R^T (p - o)
    return out


def _equivalent_solutions() -> tuple[FloatArray, FloatArray]:
    """Signs (8, 7) and offsets (8, 7) of the eight angle sets with the same points, the
    identity first: every combination of :data:`_SYMMETRIES`."""
    signs, offsets = [np.ones(7)], [np.zeros(7)]
    for sign, offset in _SYMMETRIES:
        signs += [sign * s for s in signs]
        offsets += [sign * c + offset for c in offsets]
    return np.array(signs), np.array(offsets)


def _nearest_to_natural(
    q_rad: FloatArray, information: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Of each frame's eight equivalent angle sets, the one nearest to the natural pose
    (each joint within ±π of it), and its information matrix ``S I S``."""
    signs, offsets = _equivalent_solutions()
    candidates = q_rad[:, None, :] * signs[None] + offsets[None]  # (n, 8, 7)
    delta = np.angle(np.exp(1j * (candidates - NATURAL_POSE_RAD)))  # wrapped to ±π
    best = np.argmin(np.sum(delta**2, axis=-1), axis=1)
    rows = np.arange(q_rad.shape[0])
    sign = signs[best]
    q = NATURAL_POSE_RAD + delta[rows, best]
    return q, information * sign[:, :, None] * sign[:, None, :]


def _normal_matrix(jac: FloatArray, weight: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``JᵀW`` (n, 7, 21) and ``JᵀWJ`` (n, 7, 7) of Jacobians (n, 7, 3, 7) and per-point
    weights (n, 7)."""
    n = jac.shape[0]
    jtw = np.einsum("nkcj,nk->njkc", jac, weight).reshape(n, 7, -1)
    return jtw, jtw @ jac.reshape(n, -1, 7)


def _median_norm(a: FloatArray) -> float:
    d = np.linalg.norm(a, axis=-1)
    d = d[np.isfinite(d)]
    return float(np.median(d)) if d.size else float("nan")


def arm_joint_angles(
    shoulder_m: FloatArray,
    arm_points_m: FloatArray,
    arm_sigma_m: FloatArray,
    tcp_position_m: FloatArray,
    tcp_quat_wxyz: FloatArray,
    tcp_sigma_m: FloatArray,
    *,
    arm: str,
    lever_m: float = 0.1,
) -> ArmJointAngles:
    """Least-squares joint angles of the arm per frame (see the module docstring).

    Parameters
    ----------
    shoulder_m : ndarray of shape (n, 3)
        The arm's shoulder in the body frame (metres), NaN where unknown.
    arm_points_m : ndarray of shape (n, 3, 3)
        Elbow, wrist and hand in the body frame
        (:func:`~armcap.processing.arm_points_in_body`), NaN where unknown.
    arm_sigma_m : ndarray of shape (n, 3)
        Their per-frame noise (metres).
    tcp_position_m : ndarray of shape (n, 3)
        TCP in the body frame (``/derived/tcp``).
    tcp_quat_wxyz : ndarray of shape (n, 4)
        TCP orientation in the body frame.
    tcp_sigma_m : ndarray of shape (n,)
        The TCP's per-frame noise (:func:`~armcap.processing.tcp_sigma_m`), also used for
        its axes.
    arm : {"right", "left"}
    lever_m : float
        Length of the TCP's axes as points.

    Returns
    -------
    ArmJointAngles

    Raises
    ------
    ProcessingError
        Arrays of the wrong shapes, ``arm`` not "right"/"left", or no frame with every
        point (the geometry cannot be measured).
    """
    shoulder = np.asarray(shoulder_m, dtype=np.float64)
    n = shoulder.shape[0] if shoulder.ndim == 2 else -1
    shapes = {
        "shoulder_m": (shoulder, (n, 3)),
        "arm_points_m": (np.asarray(arm_points_m, dtype=np.float64), (n, 3, 3)),
        "arm_sigma_m": (np.asarray(arm_sigma_m, dtype=np.float64), (n, 3)),
        "tcp_position_m": (np.asarray(tcp_position_m, dtype=np.float64), (n, 3)),
        "tcp_quat_wxyz": (np.asarray(tcp_quat_wxyz, dtype=np.float64), (n, 4)),
        "tcp_sigma_m": (np.asarray(tcp_sigma_m, dtype=np.float64), (n,)),
    }
    for name, (a, shape) in shapes.items():
        if a.shape != shape:
            raise ProcessingError(f"{name}: expected shape {shape}, got {a.shape}")
    if arm not in ("right", "left"):
        raise ProcessingError(f"arm: expected 'right' or 'left', got {arm!r}")
    if not lever_m > 0:
        raise ProcessingError(f"lever_m: expected > 0, got {lever_m}")
    points = shapes["arm_points_m"][0]
    tcp = shapes["tcp_position_m"][0]
    quat = shapes["tcp_quat_wxyz"][0]
    ok_q = np.all(np.isfinite(quat), axis=1) & (np.linalg.norm(quat, axis=1) > 0)
    rotation = np.full((n, 3, 3), np.nan)
    if ok_q.any():
        rotation[ok_q] = matrices_from_quaternions_wxyz(quat[ok_q])
    if arm == "left":  # mirror onto the right arm: p -> F p, R -> F R F
        mirror = np.array([1.0, -1.0, 1.0])
        shoulder, points, tcp = shoulder * mirror, points * mirror, tcp * mirror
        rotation = rotation * mirror[:, None] * mirror[None, :]
    observed = np.concatenate(
        [points, tcp[:, None], lever_m * np.swapaxes(rotation, 1, 2)], axis=1
    )  # (n, 7, 3)
    sigma = np.concatenate(
        [shapes["arm_sigma_m"][0], np.repeat(shapes["tcp_sigma_m"][0][:, None], 4, axis=1)],
        axis=1,
    )
    valid = np.all(np.isfinite(observed), axis=(1, 2)) & np.all(sigma > 0, axis=1)
    valid &= np.all(np.isfinite(shoulder), axis=1)
    if not valid.any():
        raise ProcessingError(
            "arm_joint_angles: no frame has the shoulder, elbow, wrist, hand and TCP pose "
            "(the arm's geometry cannot be measured)"
        )
    shoulder_med = np.median(shoulder[valid], axis=0)
    upper = _median_norm(points[valid, 0] - shoulder[valid])
    fore = _median_norm(points[valid, 1] - points[valid, 0])
    hand = _median_norm(tcp[valid] - points[valid, 1]) / _tcp_reach_ratio()
    model = _ArmModel(shoulder_med, upper, fore, hand)

    sigma_ref = float(np.median(shapes["tcp_sigma_m"][0][valid]))
    weight = np.where(valid[:, None], (sigma_ref / np.where(sigma > 0, sigma, 1.0)) ** 2, 0.0)
    obs = np.where(valid[:, None, None], observed, 0.0)[valid]
    w = weight[valid]
    q = np.broadcast_to(NATURAL_POSE_RAD, (obs.shape[0], 7)).copy()
    damping = np.full(q.shape[0], 1e-3)

    def residual(
        q_rad: FloatArray, rows: slice | npt.NDArray[np.intp]
    ) -> tuple[FloatArray, FloatArray]:
        p, jac = model.points(q_rad, lever_m)
        return p - obs[rows], jac

    r, jac = residual(q, slice(None))
    cost = np.einsum("nk,nkc->n", w, r**2)
    eye = np.eye(7)
    active = np.arange(q.shape[0])  # frames still moving
    for _ in range(_MAX_ITERATIONS):
        ra, wa = r[active], w[active]
        jtw, jtwj = _normal_matrix(jac[active], wa)
        grad = jtw @ ra.reshape(active.size, -1, 1)
        diag = np.einsum("nii->ni", jtwj)[:, :, None] * eye
        lhs = jtwj + damping[active, None, None] * (diag + 1e-9 * eye)
        step = -np.linalg.solve(lhs, grad)[..., 0]
        r_new, jac_new = residual(q[active] + step, active)
        cost_new = np.einsum("nk,nkc->n", wa, r_new**2)
        better = cost_new < cost[active]
        rows = active[better]
        q[rows] += step[better]
        r[rows], jac[rows], cost[rows] = r_new[better], jac_new[better], cost_new[better]
        damping[active] = np.where(better, damping[active] / 3.0, damping[active] * 4.0)
        # a frame is done when its step, taken or not (a refused one shrinks as the
        # damping grows), is below the tolerance
        active = active[np.max(np.abs(step), axis=1) >= _STEP_TOLERANCE_RAD]
        if active.size == 0:
            break
    info = _normal_matrix(jac, w)[1]
    rms = np.sqrt(np.mean(np.sum(r**2, axis=-1), axis=1))
    good = rms <= _MAX_RESIDUAL_M

    q_out = np.full((n, 7), np.nan)
    info_out = np.zeros((n, 7, 7))
    residual_out = np.full(n, np.nan)
    rows = np.flatnonzero(valid)
    residual_out[rows] = rms
    rows, q, info = rows[good], q[good], info[good]
    if rows.size:
        # one branch for every frame, the anatomical one, then continuous in time
        q, info = _nearest_to_natural(q, info)
        q = np.unwrap(q, axis=0)
    q_out[rows], info_out[rows] = q, info
    return ArmJointAngles(
        q_rad=q_out,
        information=info_out,
        residual_m=residual_out,
        shoulder_m=shoulder_med,
        upper_arm_m=upper,
        forearm_m=fore,
        hand_m=hand,
    )
