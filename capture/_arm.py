"""The 7-DOF human arm of the thesis (classic DH) and the hand attached to it.

Used by the synthetic world to move a subject's right arm; the IOC models build the
same chain in pinocchio. Everything here is pure numpy and vectorised over frames.

DH (a, d, α, θ) per axis, method.md table (Hoogerwerf 2018, ch. 2)::

    1: 0   0   π/2  q1            shoulder abduction/adduction
    2: 0   0  -π/2  q2            shoulder flexion/extension
    3: 0   d3  π/2  q3            shoulder (humeral) rotation      d3 upper arm
    4: 0   0   π/2  q4 + π/2      elbow flexion/extension
    5: 0   d5 -π/2  q5            forearm pronation/supination     d5 forearm
    6: 0   0   π/2  q6 − π/2      wrist flexion/extension
    7: a7  0   0    q7            wrist deviation                  a7 hand

Frame i is reached by T_{i-1,i} = Rz(θ) Tz(d) Tx(a) Rx(α). Origins: o3 is the elbow,
o5 = o6 the wrist centre, o7 the end of the hand.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = [
    "HAND_POINTS",
    "NATURAL_POSE_RAD",
    "dh_forward_kinematics",
    "dh_transform",
    "hand_points_m",
    "human_arm_base2body",
    "human_arm_dh",
]

FloatArray = npt.NDArray[np.float64]

#: The thesis's "natural pose" q = [120 120 −30 0 0 0 0]° (method.md, ch. 4).
NATURAL_POSE_RAD: FloatArray = np.radians([120.0, 120.0, -30.0, 0.0, 0.0, 0.0, 0.0])


def human_arm_dh(
    upper_arm_m: float = 0.28, forearm_m: float = 0.27, hand_m: float = 0.19
) -> npt.NDArray[np.float64]:
    """DH table of the 7-DOF human arm (method.md, chapter 2).

    Joints: q1 shoulder abduction/adduction, q2 shoulder flexion/extension, q3 shoulder
    rotation, q4 elbow flexion/extension, q5 pronation/supination, q6 wrist flexion/extension,
    q7 wrist deviation. The table is the thesis's as printed; with its theta_4 offset of +90
    degrees, q = 0 has the upper arm along base z, the elbow flexed at a right angle (forearm
    along base x) and the hand in line with the forearm; q4 = +90 degrees stretches the arm.

    Parameters
    ----------
    upper_arm_m : float
        Shoulder to elbow length d3, metres.
    forearm_m : float
        Elbow to wrist length d5, metres.
    hand_m : float
        Wrist to TCP length a7, metres.

    Returns
    -------
    dh : ndarray of shape (7, 4)
        Rows ``(a_m, d_m, alpha_rad, theta_offset_rad)`` for joints 1..7.

    Examples
    --------
    >>> human_arm_dh()[2, 1], human_arm_dh()[6, 0]
    (np.float64(0.28), np.float64(0.19))
    """
    for name, value in (("upper_arm_m", upper_arm_m), ("forearm_m", forearm_m), ("hand_m", hand_m)):
        if not np.isfinite(value) or value <= 0.0:
            raise ValueError(f"{name}: expected a positive finite length in metres, got {value}")
    half_pi = 0.5 * np.pi
    return np.array(
        [
            [0.0, 0.0, half_pi, 0.0],
            [0.0, 0.0, -half_pi, 0.0],
            [0.0, upper_arm_m, half_pi, 0.0],
            [0.0, 0.0, half_pi, half_pi],
            [0.0, forearm_m, -half_pi, 0.0],
            [0.0, 0.0, half_pi, -half_pi],
            [hand_m, 0.0, 0.0, 0.0],
        ],
        dtype=np.float64,
    )


def dh_transform(
    a_m: npt.ArrayLike, d_m: npt.ArrayLike, alpha_rad: npt.ArrayLike, theta_rad: npt.ArrayLike
) -> npt.NDArray[np.float64]:
    """Classic DH link transforms ``Rz(theta) Tz(d) Tx(a) Rx(alpha)``, broadcast over inputs.

    Parameters
    ----------
    a_m, d_m, alpha_rad, theta_rad : array_like, broadcastable to a common shape S
        Link length, link offset, link twist and joint angle.

    Returns
    -------
    prev2this : ndarray of shape S + (4, 4)
        Homogeneous transform from frame i-1 to frame i.
    """
    a, d, alpha, theta = np.broadcast_arrays(
        *(np.asarray(x, dtype=np.float64) for x in (a_m, d_m, alpha_rad, theta_rad))
    )
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    out = np.zeros(a.shape + (4, 4))
    out[..., 0, 0] = ct
    out[..., 0, 1] = -st * ca
    out[..., 0, 2] = st * sa
    out[..., 0, 3] = a * ct
    out[..., 1, 0] = st
    out[..., 1, 1] = ct * ca
    out[..., 1, 2] = -ct * sa
    out[..., 1, 3] = a * st
    out[..., 2, 1] = sa
    out[..., 2, 2] = ca
    out[..., 2, 3] = d
    out[..., 3, 3] = 1.0
    return out


def dh_forward_kinematics(dh: npt.ArrayLike, q_rad: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Forward kinematics of a classic DH chain, vectorised over frames.

    Parameters
    ----------
    dh : array_like of shape (n_joints, 4)
        Rows ``(a_m, d_m, alpha_rad, theta_offset_rad)``, e.g. from :func:`human_arm_dh`.
    q_rad : array_like of shape (n, n_joints) or (n_joints,)
        Joint angles in radians, one row per time frame.

    Returns
    -------
    frame2base : ndarray of shape (n, n_joints + 1, 4, 4), or (n_joints + 1, 4, 4) for 1-D q
        ``frame2base[k, i]`` is the pose of DH frame i in the base frame (frame 0, identity) at
        time frame k; the last one is the TCP.

    Examples
    --------
    >>> import numpy as np
    >>> poses = dh_forward_kinematics(human_arm_dh(), np.zeros((2, 7)))
    >>> poses.shape
    (2, 8, 4, 4)
    """
    dh_arr = np.asarray(dh, dtype=np.float64)
    if dh_arr.ndim != 2 or dh_arr.shape[1] != 4:
        raise ValueError(f"dh: expected shape (n_joints, 4), got {dh_arr.shape}")
    n_joints = dh_arr.shape[0]
    q = np.asarray(q_rad, dtype=np.float64)
    single = q.ndim == 1
    q2 = np.atleast_2d(q)
    if q2.ndim != 2 or q2.shape[1] != n_joints:
        raise ValueError(f"q_rad: expected shape (n, {n_joints}), got {q.shape}")
    links = dh_transform(dh_arr[:, 0], dh_arr[:, 1], dh_arr[:, 2], q2 + dh_arr[:, 3])
    out = np.empty((q2.shape[0], n_joints + 1, 4, 4))
    out[:, 0] = np.eye(4)
    for i in range(n_joints):
        out[:, i + 1] = out[:, i] @ links[:, i]
    return out[0] if single else out


def _rotation_from_two_directions(
    a1: FloatArray, a2: FloatArray, b1: FloatArray, b2: FloatArray
) -> FloatArray:
    """The rotation R with R a1 ∥ b1 and R a2 as close to b2 as possible."""

    def triad(u: FloatArray, v: FloatArray) -> FloatArray:
        e1 = u / np.linalg.norm(u)
        e3 = np.cross(u, v)
        e3 /= np.linalg.norm(e3)
        return np.column_stack([e1, np.cross(e3, e1), e3])

    return triad(b1, b2) @ triad(a1, a2).T


def human_arm_base2body(upper_arm_m: float = 0.28, forearm_m: float = 0.27) -> FloatArray:
    """Rotation of the DH base frame of the right arm into the ``body`` frame (4×4).

    The thesis does not fix the base orientation; armcap chooses it so that the
    natural pose puts the upper arm down and slightly forward and the forearm forward,
    slightly inward and up, the posture from which a seated subject starts reaching.
    The translation is zero: the base origin is the shoulder joint.
    """
    frames = dh_forward_kinematics(human_arm_dh(upper_arm_m, forearm_m, 0.1), NATURAL_POSE_RAD)
    elbow, wrist = frames[3, :3, 3], frames[5, :3, 3]
    rotation = _rotation_from_two_directions(
        elbow, wrist - elbow, np.array([0.25, -0.05, -1.0]), np.array([1.0, 0.25, 0.15])
    )
    out = np.eye(4)
    out[:3, :3] = rotation
    return out


#: Points of the right hand in the hand frame at the wrist centre: u along the hand
#: (DH x7), v toward the thumb side, w out of the palm (see ``hand_points_m``), metres,
#: for a hand of length 0.19 m; scaled with the hand length. Fingers thumb..pinky, joints
#: carp, mcp, pip, dip, btip, then the tip (centre of the fingertip sphere).
HAND_POINTS: dict[str, FloatArray] = {
    "palm": np.array([0.075, 0.0, 0.0]),
    "fingers": np.array(
        [
            # thumb: zero-length metacarpal (carp == mcp), as the Leap reports it
            [
                [0.020, 0.022, 0.010],
                [0.020, 0.022, 0.010],
                [0.055, 0.045, 0.022],
                [0.085, 0.055, 0.032],
                [0.108, 0.058, 0.040],
                [0.111, 0.058, 0.041],
            ],
            [
                [0.008, 0.012, 0.0],
                [0.092, 0.026, 0.0],
                [0.133, 0.030, 0.008],
                [0.155, 0.031, 0.017],
                [0.172, 0.031, 0.027],
                [0.174, 0.031, 0.029],
            ],
            [
                [0.008, 0.002, 0.0],
                [0.095, 0.006, 0.0],
                [0.140, 0.007, 0.010],
                [0.166, 0.007, 0.020],
                [0.184, 0.007, 0.031],
                [0.186, 0.007, 0.033],
            ],
            [
                [0.008, -0.010, 0.0],
                [0.090, -0.013, 0.0],
                [0.131, -0.016, 0.010],
                [0.155, -0.018, 0.020],
                [0.172, -0.019, 0.030],
                [0.174, -0.019, 0.032],
            ],
            [
                [0.008, -0.020, 0.0],
                [0.082, -0.030, 0.0],
                [0.113, -0.036, 0.010],
                [0.131, -0.039, 0.018],
                [0.147, -0.041, 0.026],
                [0.149, -0.041, 0.028],
            ],
        ]
    ),
}


def hand_points_m(frames: FloatArray, hand_m: float) -> dict[str, FloatArray]:
    """World positions of the palm and finger joints from DH frames of the arm.

    Parameters
    ----------
    frames : ndarray of shape (..., 8, 4, 4)
        Output of :func:`dh_forward_kinematics` (in any parent frame).
    hand_m : float
        Hand length a7; the hand model is scaled by ``hand_m / 0.19``.

    Returns
    -------
    dict with
        ``"palm"`` (..., 3), ``"fingers"`` (..., 5, 6, 3) (carp, mcp, pip, dip, btip,
        tip), ``"palm_normal"`` (..., 3), ``"direction"`` (..., 3).

    The hand coordinates are u = x7 (along the hand), w = −z7 (out of the palm, the
    side wrist flexion bends toward) and v = u × w (toward the thumb of a right hand);
    (u, v, w) is left-handed, which is what a right hand is.
    """
    scale = hand_m / 0.19
    wrist = frames[..., 6, :3, 3]
    u = frames[..., 7, :3, 0]
    w = -frames[..., 7, :3, 2]
    v = np.cross(u, w)
    basis = np.stack([u, v, w], axis=-1)  # (..., 3, 3), columns u v w

    def place(local: FloatArray) -> FloatArray:
        local = local * scale
        extra = local.ndim - 1
        b = basis.reshape(basis.shape[:-2] + (1,) * extra + (3, 3))
        o = wrist.reshape(wrist.shape[:-1] + (1,) * extra + (3,))
        placed: FloatArray = np.einsum("...ij,...j->...i", b, local) + o
        return placed

    return {
        "palm": place(HAND_POINTS["palm"]),
        "fingers": place(HAND_POINTS["fingers"]),
        "palm_normal": w,
        "direction": u,
    }
