"""The 7-DOF human arm as a pinocchio model (DH kinematics of method.md, De Leva inertia).

Segment inertial parameters
---------------------------
De Leva (1996), table 4 (adjustments of Zatsiorsky-Seluyanov's parameters), per cent of body mass
(mass), of segment length from the proximal joint (COM) and of segment length (radii of gyration
about the sagittal, transverse and longitudinal axes through the COM):

=========  ======  =====  =====  =====  =====  ======  =====  =====  =====  =====
segment    male                                female
---------  ----------------------------------  ----------------------------------
           mass    COM    r_sag  r_tra  r_lon  mass    COM    r_sag  r_tra  r_lon
=========  ======  =====  =====  =====  =====  ======  =====  =====  =====  =====
upper arm  2.71    57.72  28.5   26.9   15.8   2.55    57.54  27.8   26.0   14.8
forearm    1.62    45.74  27.6   26.5   12.1   1.38    45.59  26.1   25.7   9.4
hand       0.61    79.00  62.8   51.3   40.1   0.56    74.74  53.1   45.4   33.5
=========  ======  =====  =====  =====  =====  ======  =====  =====  =====  =====

Check of the figures printed in method.md ("70 kg male"): upper arm 2.63 %, COM 57.63 %, forearm
1.5 %, COM 45.67 %, hand 0.6 % are not De Leva's male values but the means of his male and female
values (2.63 = (2.71 + 2.55)/2, 57.63 = (57.72 + 57.54)/2, 1.50, 45.665, 0.585). The printed
inertias are consistent with those means too: 70 kg x 2.63 % x (0.28 m x 28.15 %)^2 = 0.0114,
(x 26.45 %)^2 = 0.0101, (x 15.3 %)^2 = 0.0034 against the printed diag(0.0113, 0.0035, 0.0101), and
for the forearm 0.0055, 0.0052, 0.0009 against diag(0.0056, 0.0009, 0.0052). This module uses
De Leva's table itself, male by default (``de_leva="male"``); ``"female"`` and ``"mean"`` (the
thesis's figures) are options. Inertias scale with the given segment lengths.

The printed inertia matrices put the longitudinal axis second, which is the y axis of DH frames 3
and 5 (shoulder to elbow is +y3, elbow to wrist is -y5), so they are stated in those frames:
x sagittal, y longitudinal, z transverse. The hand runs along x7 (wrist to TCP is +x7).

Assumptions (not in the thesis): the upper arm's mass is carried by link 3 (after shoulder
rotation), the forearm's by link 5 (after pronation), the hand's by link 7; links 1, 2, 4 and 6
are massless. De Leva's hand length is wrist to the third metacarpale (8.62 cm male, 7.80 cm
female), shorter than the wrist-to-TCP length ``hand_m``; the hand's COM and radii are taken
relative to ``hand_m * 8.62 / 19`` (De Leva's male hand length relative to the default 0.19 m).
Joint limits are wide anatomical guesses, documented at :data:`HUMAN_LOWER_LIMITS_DEG`.
Gravity points along -y of the base: in the thesis's natural pose q = [120 120 -30 0 0 0 0] deg
that makes the upper arm hang 41 deg from the vertical with the forearm nearly horizontal.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ._dh import human_arm_dh

__all__ = [
    "HUMAN_JOINT_NAMES",
    "HUMAN_LOWER_LIMITS_DEG",
    "HUMAN_NATURAL_Q_DEG",
    "HUMAN_UPPER_LIMITS_DEG",
    "TCP_FRAME",
    "human_arm_model",
]

TCP_FRAME = "tcp"
"""Name of the tool-centre-point frame on every arm model."""

HUMAN_JOINT_NAMES = (
    "shoulder_abduction",
    "shoulder_flexion",
    "shoulder_rotation",
    "elbow_flexion",
    "elbow_pronation",
    "wrist_flexion",
    "wrist_deviation",
)

# q4 = +90 deg is the stretched elbow and q4 = -90 deg would fold the forearm onto the upper arm,
# so elbow flexion of 0..150 deg is q4 in [-60, 90] deg; q6 = q7 = 0 is the neutral wrist.
HUMAN_LOWER_LIMITS_DEG = (-180.0, -180.0, -120.0, -60.0, -90.0, -70.0, -30.0)
HUMAN_UPPER_LIMITS_DEG = (180.0, 180.0, 120.0, 90.0, 90.0, 70.0, 30.0)
HUMAN_NATURAL_Q_DEG = (120.0, 120.0, -30.0, 0.0, 0.0, 0.0, 0.0)
"""The thesis's natural initial guess, degrees."""

# mass %, COM % from proximal joint, radii of gyration % (sagittal, transverse, longitudinal)
_DE_LEVA: dict[str, dict[str, tuple[float, ...]]] = {
    "male": {
        "upper_arm": (2.71, 57.72, 28.5, 26.9, 15.8),
        "forearm": (1.62, 45.74, 27.6, 26.5, 12.1),
        "hand": (0.61, 79.00, 62.8, 51.3, 40.1),
    },
    "female": {
        "upper_arm": (2.55, 57.54, 27.8, 26.0, 14.8),
        "forearm": (1.38, 45.59, 26.1, 25.7, 9.4),
        "hand": (0.56, 74.74, 53.1, 45.4, 33.5),
    },
}
_DE_LEVA["mean"] = {
    seg: tuple(
        0.5 * (m + f) for m, f in zip(_DE_LEVA["male"][seg], _DE_LEVA["female"][seg], strict=True)
    )
    for seg in _DE_LEVA["male"]
}
_HAND_SEGMENT_PER_TCP = 0.0862 / 0.19


def _dh_link(a: float, d: float, alpha: float) -> pin.SE3:
    """Constant part ``Tz(d) Tx(a) Rx(alpha)`` of a classic DH link transform."""
    rot = pin.utils.rotate("x", alpha)
    return pin.SE3(rot, np.array([a, 0.0, d]))


def _segment_inertia(
    mass_kg: float,
    com_m: npt.NDArray[np.float64],
    length_m: float,
    radii_pct: tuple[float, float, float],
    axes: tuple[int, int, int],
) -> pin.Inertia:
    """Spatial inertia from De Leva radii, ``axes`` = indices of (sagittal, transverse, long)."""
    diag = np.zeros(3)
    for axis, r_pct in zip(axes, radii_pct, strict=True):
        diag[axis] = mass_kg * (r_pct / 100.0 * length_m) ** 2
    return pin.Inertia(mass_kg, com_m, np.diag(diag))


def human_arm_model(
    *,
    upper_arm_m: float = 0.28,
    forearm_m: float = 0.27,
    hand_m: float = 0.19,
    body_mass_kg: float = 70.0,
    de_leva: Literal["male", "female", "mean"] = "male",
    gravity_base_m_s2: tuple[float, float, float] = (0.0, -9.81, 0.0),
) -> pin.Model:
    """Build the human arm: 7 revolute joints with the DH kinematics of :func:`human_arm_dh`.

    Joint i rotates about z of DH frame i-1. Operational frames ``dh_0`` .. ``dh_7`` reproduce
    the DH frames exactly (``dh_7`` is the TCP), and :data:`TCP_FRAME` equals ``dh_7``.

    Parameters
    ----------
    upper_arm_m, forearm_m, hand_m : float
        Segment lengths d3, d5, a7 in metres (a subject's measured lengths can be used).
    body_mass_kg : float
        Body mass; segment masses are De Leva's fractions of it.
    de_leva : {"male", "female", "mean"}
        Which De Leva (1996) column to use; "mean" reproduces the thesis's printed figures.
    gravity_base_m_s2 : tuple of 3 float
        Gravity in the arm's base frame, m/s^2.

    Returns
    -------
    model : pinocchio.Model
        nq = nv = 7, position limits in rad, name "human_arm".
    """
    if not np.isfinite(body_mass_kg) or body_mass_kg <= 0.0:
        raise ValueError(f"body_mass_kg: expected a positive mass in kg, got {body_mass_kg}")
    if de_leva not in _DE_LEVA:
        raise ValueError(f"de_leva: expected one of {sorted(_DE_LEVA)}, got {de_leva!r}")
    dh = human_arm_dh(upper_arm_m, forearm_m, hand_m)
    table = _DE_LEVA[de_leva]
    model = pin.Model()
    model.name = "human_arm"
    lower = np.deg2rad(HUMAN_LOWER_LIMITS_DEG)
    upper = np.deg2rad(HUMAN_UPPER_LIMITS_DEG)
    model.addFrame(pin.Frame("dh_0", 0, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    parent = 0
    prev_link = pin.SE3.Identity()
    for i, (a, d, alpha, offset) in enumerate(dh):
        placement = prev_link * pin.SE3(pin.utils.rotate("z", offset), np.zeros(3))
        parent = model.addJoint(
            parent,
            pin.JointModelRZ(),
            placement,
            HUMAN_JOINT_NAMES[i],
            np.full(1, 1e3),
            np.full(1, 10.0),
            lower[i : i + 1],
            upper[i : i + 1],
        )
        prev_link = _dh_link(a, d, alpha)
        model.addFrame(
            pin.Frame(f"dh_{i + 1}", parent, 0, prev_link, pin.FrameType.OP_FRAME),
            False,
        )
        inertia = pin.Inertia.Zero()
        if i == 2:  # upper arm, in DH frame 3: shoulder at -d3 y3, longitudinal y3
            mass_pct, com_pct, r_sag, r_tra, r_lon = table["upper_arm"]
            com = np.array([0.0, -(1.0 - com_pct / 100.0) * upper_arm_m, 0.0])
            inertia = _segment_inertia(
                body_mass_kg * mass_pct / 100.0, com, upper_arm_m, (r_sag, r_tra, r_lon), (0, 2, 1)
            )
        elif i == 4:  # forearm, in DH frame 5: elbow at +d5 y5, longitudinal y5
            mass_pct, com_pct, r_sag, r_tra, r_lon = table["forearm"]
            com = np.array([0.0, (1.0 - com_pct / 100.0) * forearm_m, 0.0])
            inertia = _segment_inertia(
                body_mass_kg * mass_pct / 100.0, com, forearm_m, (r_sag, r_tra, r_lon), (0, 2, 1)
            )
        elif i == 6:  # hand, in DH frame 7: wrist at -a7 x7, longitudinal x7
            mass_pct, com_pct, r_sag, r_tra, r_lon = table["hand"]
            seg_m = _HAND_SEGMENT_PER_TCP * hand_m
            com = np.array([-hand_m + com_pct / 100.0 * seg_m, 0.0, 0.0])
            inertia = _segment_inertia(
                body_mass_kg * mass_pct / 100.0, com, seg_m, (r_sag, r_tra, r_lon), (1, 2, 0)
            )
        # inertias are stated in DH frame i; the body is attached to joint i
        model.appendBodyToJoint(parent, prev_link.act(inertia), pin.SE3.Identity())
    model.addFrame(pin.Frame(TCP_FRAME, parent, 0, prev_link, pin.FrameType.OP_FRAME), False)
    model.gravity = pin.Motion(np.asarray(gravity_base_m_s2, dtype=np.float64), np.zeros(3))
    return model
