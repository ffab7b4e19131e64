"""Ground-truth motion of the synthetic subject: reaches, torso sway, the 25-joint skeleton.

Time here is *true time* ``t_s``: seconds since the start of the session, the clock
of the world itself. Sensors stamp it with their own clocks (see ``_synthetic.py``).

World frame: the subject's ``body`` frame at rest (origin SpineBase, x forward, y left,
z up). The torso sways about SpineBase; the legs stay put.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..configs import SyntheticConfig
from ..datasets._skeleton import KINECT_N_JOINTS, KinectJoint
from ._arm import (
    NATURAL_POSE_RAD,
    dh_forward_kinematics,
    hand_points_m,
    human_arm_base2body,
    human_arm_dh,
)
from ._geometry import (
    arm_angle_rad,
    body_frames,
    continuous_quaternions,
    quaternions_wxyz_from_matrices,
    tcp_frames,
)

__all__ = ["ReachPlan", "SubjectMotion", "plan_reaches"]

FloatArray = npt.NDArray[np.float64]

#: Half-widths (degrees) of the joint-space box around the natural pose from which
#: reach targets are drawn: q1..q7.
_TARGET_SPREAD_DEG = np.array([25.0, 22.0, 30.0, 30.0, 35.0, 20.0, 12.0])


@dataclass(frozen=True, slots=True)
class ReachPlan:
    """A sequence of rest-to-rest reaches in joint space.

    Attributes
    ----------
    postures_rad : ndarray of shape (n_reaches + 1, 7)
        The rest postures; reach k moves from posture k to posture k + 1.
    start_s, end_s : ndarray of shape (n_reaches,)
        True start and end time of each reach (speed is zero outside them).
    """

    postures_rad: FloatArray
    start_s: FloatArray
    end_s: FloatArray


def _hand_in_workspace(frames: FloatArray) -> bool:
    """Hand in front of the body, not too high or low, not crossing the midline far."""
    tip = frames[7, :3, 3]
    elbow, wrist = frames[3, :3, 3], frames[5, :3, 3]
    upper, fore = elbow / np.linalg.norm(elbow), (wrist - elbow) / np.linalg.norm(wrist - elbow)
    straight = float(np.dot(upper, fore)) > 0.97  # nearly straight elbow: arm angle undefined
    return (
        bool(0.28 < tip[0] < 0.62 and -0.40 < tip[2] < 0.05 and -0.25 < tip[1] < 0.35)
        and not straight
    )


def plan_reaches(config: SyntheticConfig, rng: np.random.Generator) -> ReachPlan:
    """Draw reach targets and timings filling ``config.duration_s``.

    Every reach lasts a duration drawn from ``config.reach_duration_s`` and is followed
    by a pause from ``config.pause_s``; the session starts and ends at rest.
    """
    dh = human_arm_dh(config.arm.upper_arm_m, config.arm.forearm_m, config.arm.hand_m)
    base2body = human_arm_base2body(config.arm.upper_arm_m, config.arm.forearm_m)
    spread = np.radians(_TARGET_SPREAD_DEG)

    def draw_posture() -> FloatArray:
        for _ in range(1000):
            q: FloatArray = NATURAL_POSE_RAD + rng.uniform(-1.0, 1.0, 7) * spread
            if _hand_in_workspace(base2body @ dh_forward_kinematics(dh, q)):
                return q
        raise RuntimeError("could not draw a reach target inside the workspace")  # pragma: no cover

    postures = [draw_posture()]
    starts: list[float] = []
    ends: list[float] = []
    t = float(rng.uniform(*config.pause_s))
    while True:
        duration = float(rng.uniform(*config.reach_duration_s))
        if t + duration > config.duration_s - 0.2:
            break
        starts.append(t)
        ends.append(t + duration)
        previous = postures[-1]
        for _ in range(50):  # targets far enough apart to be a real reach
            q = draw_posture()
            if np.linalg.norm(q - previous) > np.radians(25.0):
                break
        postures.append(q)
        t += duration + float(rng.uniform(*config.pause_s))
    return ReachPlan(np.array(postures), np.array(starts), np.array(ends))


def _minimum_jerk(s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Position, velocity and acceleration of the minimum-jerk profile on s ∈ [0, 1]."""
    s = np.clip(s, 0.0, 1.0)
    pos = s**3 * (10 - 15 * s + 6 * s**2)
    vel = 30 * s**2 * (1 - s) ** 2
    acc = 60 * s * (1 - s) * (1 - 2 * s)
    return pos, vel, acc


def _rot_x(a: FloatArray) -> FloatArray:
    c, s = np.cos(a), np.sin(a)
    out = np.zeros(a.shape + (3, 3))
    out[..., 0, 0] = 1.0
    out[..., 1, 1], out[..., 1, 2], out[..., 2, 1], out[..., 2, 2] = c, -s, s, c
    return out


def _rot_y(a: FloatArray) -> FloatArray:
    c, s = np.cos(a), np.sin(a)
    out = np.zeros(a.shape + (3, 3))
    out[..., 1, 1] = 1.0
    out[..., 0, 0], out[..., 0, 2], out[..., 2, 0], out[..., 2, 2] = c, s, -s, c
    return out


class SubjectMotion:
    """The subject's true motion, evaluated at any true times.

    Parameters
    ----------
    config : SyntheticConfig
    plan : ReachPlan
    sway_phases : ndarray of shape (2,)
        Phases (rad) of the roll and pitch sway.
    """

    def __init__(self, config: SyntheticConfig, plan: ReachPlan, sway_phases: FloatArray) -> None:
        self.config = config
        self.plan = plan
        arm = config.arm
        self.dh = human_arm_dh(arm.upper_arm_m, arm.forearm_m, arm.hand_m)
        self.base2body = human_arm_base2body(arm.upper_arm_m, arm.forearm_m)
        self._sway_phases = np.asarray(sway_phases, float)
        half = arm.shoulder_width_m / 2
        hs = arm.spine_base_to_shoulder_m
        # Torso joints in the torso (= body) frame; shoulders share x so that the body
        # frame computed from the skeleton is exactly the torso frame.
        self.torso_points = {
            KinectJoint.SpineBase: (0.0, 0.0, 0.0),
            KinectJoint.SpineMid: (0.0, 0.0, 0.26),
            KinectJoint.SpineShoulder: (-0.01, 0.0, hs + 0.03),
            KinectJoint.Neck: (0.0, 0.0, hs + 0.10),
            KinectJoint.Head: (0.03, 0.0, hs + 0.25),
            KinectJoint.ShoulderLeft: (0.0, half, hs),
            KinectJoint.ShoulderRight: (0.0, -half, hs),
            # the left arm hangs at the side, slightly bent
            KinectJoint.ElbowLeft: (0.02, half + 0.04, hs - arm.upper_arm_m),
            KinectJoint.WristLeft: (0.14, half + 0.02, hs - arm.upper_arm_m - 0.23),
            KinectJoint.HandLeft: (0.18, half + 0.01, hs - arm.upper_arm_m - 0.30),
            KinectJoint.HandTipLeft: (0.21, half, hs - arm.upper_arm_m - 0.37),
            KinectJoint.ThumbLeft: (0.21, half - 0.03, hs - arm.upper_arm_m - 0.31),
        }
        # Legs (standing) stay fixed in the world.
        self.leg_points = {
            KinectJoint.HipLeft: (0.0, 0.09, -0.04),
            KinectJoint.HipRight: (0.0, -0.09, -0.04),
            KinectJoint.KneeLeft: (0.02, 0.10, -0.47),
            KinectJoint.KneeRight: (0.02, -0.10, -0.47),
            KinectJoint.AnkleLeft: (-0.02, 0.11, -0.88),
            KinectJoint.AnkleRight: (-0.02, -0.11, -0.88),
            KinectJoint.FootLeft: (0.10, 0.12, -0.93),
            KinectJoint.FootRight: (0.10, -0.12, -0.93),
        }

    # -- joint space -------------------------------------------------------------------

    def joint_angles(self, t_s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """q, q̇, q̈ (rad, rad/s, rad/s²) of the right arm, each of shape (n, 7)."""
        t = np.atleast_1d(np.asarray(t_s, float))
        plan = self.plan
        n_reach = plan.start_s.size
        q = np.broadcast_to(plan.postures_rad[0], (t.size, 7)).copy()
        qd = np.zeros((t.size, 7))
        qdd = np.zeros((t.size, 7))
        if n_reach == 0:
            return q, qd, qdd
        # index of the reach that started last at each time
        k = np.searchsorted(plan.start_s, t, side="right") - 1
        started = k >= 0
        kk = np.clip(k, 0, n_reach - 1)
        duration = plan.end_s[kk] - plan.start_s[kk]
        s = (t - plan.start_s[kk]) / duration
        pos, vel, acc = _minimum_jerk(s)
        moving = started & (s < 1.0)
        delta = plan.postures_rad[kk + 1] - plan.postures_rad[kk]
        q_started = plan.postures_rad[kk] + pos[:, None] * delta
        q[started] = q_started[started]
        qd[moving] = (vel[:, None] * delta / duration[:, None])[moving]
        qdd[moving] = (acc[:, None] * delta / duration[:, None] ** 2)[moving]
        return q, qd, qdd

    # -- torso -------------------------------------------------------------------------

    def torso2world(self, t_s: FloatArray) -> FloatArray:
        """Torso pose (n, 4, 4): sway as roll and pitch about SpineBase."""
        t = np.atleast_1d(np.asarray(t_s, float))
        amp = np.radians(self.config.sway_deg)
        w = 2 * np.pi * self.config.sway_hz
        roll = amp * np.sin(w * t + self._sway_phases[0])
        pitch = 0.7 * amp * np.sin(0.77 * w * t + self._sway_phases[1])
        out = np.zeros((t.size, 4, 4))
        out[:, :3, :3] = _rot_y(pitch) @ _rot_x(roll)
        out[:, 3, 3] = 1.0
        return out

    def tcp_at_rest_m(self, q_rad: FloatArray) -> FloatArray:
        """TCP position (3,) in the world for posture ``q_rad`` without sway."""
        shoulder2torso = self.base2body.copy()
        shoulder2torso[:3, 3] = self.torso_points[KinectJoint.ShoulderRight]
        frames = shoulder2torso @ dh_forward_kinematics(self.dh, np.asarray(q_rad, float))
        fingers = hand_points_m(frames, self.config.arm.hand_m)["fingers"]
        tcp_m: FloatArray = 0.5 * (fingers[1, 5] + fingers[0, 5])
        return tcp_m

    # -- everything at once ------------------------------------------------------------

    def evaluate(self, t_s: FloatArray) -> dict[str, FloatArray]:
        """The complete true state at true times ``t_s`` (n,), in the world frame.

        Returns
        -------
        dict with
            ``q_rad``, ``qd_rad_s``, ``qdd_rad_s2`` (n, 7); ``joints_m`` (n, 25, 3) the
            Kinect joints; ``arm_frames`` (n, 8, 4, 4) DH frames in the world;
            ``palm_m`` (n, 3), ``palm_normal`` (n, 3), ``hand_direction`` (n, 3);
            ``fingers_m`` (n, 5, 6, 3) carp, mcp, pip, dip, btip, tip per finger;
            ``torso2world`` (n, 4, 4); ``body2world`` (n, 4, 4) from the skeleton;
            ``tcp2body`` (n, 4, 4); ``tcp_quat_wxyz`` (n, 4) in the body frame, sign
            continuous; ``arm_angle_rad`` (n,) (human convention, reference body z);
            ``arm_angle_yumi_rad`` (n,) (reference body y).
        """
        t = np.atleast_1d(np.asarray(t_s, float))
        n = t.size
        q, qd, qdd = self.joint_angles(t)
        torso2world = self.torso2world(t)
        joints = np.full((n, KINECT_N_JOINTS, 3), np.nan)
        for joint, p in self.torso_points.items():
            joints[:, joint] = torso2world[:, :3, :3] @ np.asarray(p)
        for joint, p in self.leg_points.items():
            joints[:, joint] = p
        shoulder2torso = self.base2body.copy()
        shoulder2torso[:3, 3] = self.torso_points[KinectJoint.ShoulderRight]
        base2world = torso2world @ shoulder2torso
        frames = base2world[:, None] @ dh_forward_kinematics(self.dh, q)
        hand = hand_points_m(frames, self.config.arm.hand_m)
        joints[:, KinectJoint.ElbowRight] = frames[:, 3, :3, 3]
        joints[:, KinectJoint.WristRight] = frames[:, 5, :3, 3]
        joints[:, KinectJoint.HandRight] = hand["palm"]
        joints[:, KinectJoint.HandTipRight] = hand["fingers"][:, 1, 5]  # index fingertip
        joints[:, KinectJoint.ThumbRight] = hand["fingers"][:, 0, 5]

        body2world = body_frames(
            joints[:, KinectJoint.SpineBase],
            joints[:, KinectJoint.SpineMid],
            joints[:, KinectJoint.ShoulderLeft],
            joints[:, KinectJoint.ShoulderRight],
        )
        world2body = np.linalg.inv(body2world)
        tcp2world = tcp_frames(
            hand["fingers"][:, 1, 5], hand["fingers"][:, 0, 5], hand["palm"], frames[:, 5, :3, 3]
        )
        tcp2body = world2body @ tcp2world
        shoulder = joints[:, KinectJoint.ShoulderRight]
        elbow = joints[:, KinectJoint.ElbowRight]
        wrist = joints[:, KinectJoint.WristRight]
        return {
            "t_s": t,
            "q_rad": q,
            "qd_rad_s": qd,
            "qdd_rad_s2": qdd,
            "joints_m": joints,
            "arm_frames": frames,
            "palm_m": hand["palm"],
            "palm_normal": hand["palm_normal"],
            "hand_direction": hand["direction"],
            "fingers_m": hand["fingers"],
            "torso2world": torso2world,
            "body2world": body2world,
            "tcp2body": tcp2body,
            "tcp_quat_wxyz": continuous_quaternions(
                quaternions_wxyz_from_matrices(tcp2body[:, :3, :3])
            ),
            "arm_angle_rad": arm_angle_rad(shoulder, elbow, wrist, body2world[:, :3, 2]),
            "arm_angle_yumi_rad": arm_angle_rad(shoulder, elbow, wrist, body2world[:, :3, 1]),
        }
