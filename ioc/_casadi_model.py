"""Symbolic casadi kinematics and dynamics written from a pinocchio model.

The PyPI ``pin`` wheel ships no ``pinocchio.casadi``, so the recursions are written here from the
model's joint placements, axes and inertias, with pinocchio's conventions: spatial motions are
(linear, angular) in each joint's local frame, the base acceleration is ``-gravity`` in the RNEA,
and the TCP acceleration is the *classical* one (``a + omega x v``) expressed in base-aligned axes
(pinocchio's ``LOCAL_WORLD_ALIGNED``).

Only revolute joints (``JointModelRX/RY/RZ`` and ``JointModelRevoluteUnaligned``) are supported,
which covers both arm models.

References
----------
R. Featherstone, *Rigid Body Dynamics Algorithms*, Springer, 2008 (RNEA, chapter 5).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ..configs import ArmcapError
from ._human_arm import TCP_FRAME

__all__ = ["ArmFunctions", "ModelError", "arm_functions"]


class ModelError(ArmcapError, ValueError):
    """A pinocchio model the casadi writer cannot handle (joint type, frame name)."""


@dataclass(frozen=True, slots=True)
class _Joint:
    parent: int  # index into the joint list, -1 for the base
    rotation: npt.NDArray[np.float64]  # placement in the parent joint frame, (3, 3)
    translation: npt.NDArray[np.float64]  # (3,)
    axis: npt.NDArray[np.float64]  # unit axis in the joint frame, (3,)
    mass_kg: float
    com_m: npt.NDArray[np.float64]  # (3,), joint frame
    inertia_com: npt.NDArray[np.float64]  # (3, 3) about the COM, joint-frame axes


@dataclass(frozen=True, slots=True)
class ArmFunctions:
    """Casadi functions of one arm model; every function takes and returns column vectors.

    Attributes
    ----------
    tcp_pose : casadi.Function
        ``(q) -> (p, R)``: TCP position (3,) in m and rotation (3, 3), base frame.
    tcp_acceleration : casadi.Function
        ``(q, qd, qdd) -> (a)``: classical TCP acceleration (3,) in m/s^2, base-aligned axes.
    mass_matrix : casadi.Function
        ``(q) -> (M)``: joint-space inertia (n, n) in kg m^2.
    rnea : casadi.Function
        ``(q, qd, qdd) -> (tau)``: joint torques (n,) in N m, gravity included.
    kinetic_energy : casadi.Function
        ``(q, qd) -> (ke)``: ``0.5 qd^T M(q) qd`` in J, from one velocity pass.
    knot_terms : casadi.Function
        ``(q, qd, qdd) -> (a_tcp, tau, ke)`` from one shared forward pass (for the OCP).
    n_joints : int
    lower_rad, upper_rad, velocity_limit_rad_s : ndarray of shape (n_joints,)
    joint_names : tuple of str
    natural_q_rad : ndarray of shape (n_joints,)
        A natural pose, the default seed of inverse kinematics.
    joint_positions : casadi.Function
        ``(q) -> (P)``: origins of the joint frames (3, n_joints) in m, base frame.
    arm_angle_joints : tuple of 3 int
        Joints whose origins are the shoulder, elbow and wrist for the arm angle.
    arm_angle_reference : ndarray of shape (3,)
        Reference axis of the arm angle in the base frame.
    """

    tcp_pose: ca.Function
    tcp_acceleration: ca.Function
    mass_matrix: ca.Function
    rnea: ca.Function
    kinetic_energy: ca.Function
    knot_terms: ca.Function
    n_joints: int
    lower_rad: npt.NDArray[np.float64]
    upper_rad: npt.NDArray[np.float64]
    velocity_limit_rad_s: npt.NDArray[np.float64]
    joint_names: tuple[str, ...]
    natural_q_rad: npt.NDArray[np.float64]
    joint_positions: ca.Function
    arm_angle_joints: tuple[int, int, int]
    arm_angle_reference: npt.NDArray[np.float64]


_AXES = {
    "JointModelRX": np.array([1.0, 0.0, 0.0]),
    "JointModelRY": np.array([0.0, 1.0, 0.0]),
    "JointModelRZ": np.array([0.0, 0.0, 1.0]),
}


def _snap(a: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Entries within 1e-12 of 0 or +-1 made exact.

    Placements built from rpy angles of pi/2 carry entries like 6e-17 and 1 - 1e-16, which the
    SX graph must multiply out; exact zeros and ones fold away (YuMi: the per-sample Hessian of
    the OCP's dynamics terms shrinks by about a third), changing results by about 1e-16.
    """
    out = np.array(a, dtype=np.float64)
    for value in (0.0, 1.0, -1.0):
        out[np.abs(out - value) < 1e-12] = value
    return out


def _joints(model: pin.Model) -> list[_Joint]:
    joints = []
    for j in range(1, model.njoints):
        jm = model.joints[j]
        name = jm.shortname()
        if name in _AXES:
            axis = _AXES[name]
        elif name == "JointModelRevoluteUnaligned":
            axis = np.asarray(jm.extract().axis, dtype=np.float64)
        else:
            raise ModelError(
                f"model '{model.name}': joint '{model.names[j]}' is a {name}; "
                "only revolute joints are supported"
            )
        if jm.idx_q != j - 1 or jm.idx_v != j - 1:
            raise ModelError(f"model '{model.name}': joint '{model.names[j]}' is out of order")
        placement = model.jointPlacements[j]
        inertia = model.inertias[j]
        joints.append(
            _Joint(
                parent=model.parents[j] - 1,
                rotation=_snap(placement.rotation),
                translation=_snap(placement.translation),
                axis=axis,
                mass_kg=float(inertia.mass),
                com_m=np.array(inertia.lever),
                inertia_com=np.array(inertia.inertia),
            )
        )
    return joints


def _rotation(axis: npt.NDArray[np.float64], q: ca.SX) -> ca.SX:
    """Rotation by angle q about a constant unit axis (Rodrigues)."""
    c, s = ca.cos(q), ca.sin(q)
    if np.array_equal(axis, [0.0, 0.0, 1.0]):
        return ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))
    if np.array_equal(axis, [1.0, 0.0, 0.0]):
        return ca.vertcat(ca.horzcat(1, 0, 0), ca.horzcat(0, c, -s), ca.horzcat(0, s, c))
    if np.array_equal(axis, [0.0, 1.0, 0.0]):
        return ca.vertcat(ca.horzcat(c, 0, s), ca.horzcat(0, 1, 0), ca.horzcat(-s, 0, c))
    k = ca.DM(np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]]))
    return ca.DM.eye(3) + s * k + (1 - c) * ca.mtimes(k, k)


def _act_inv_motion(
    rot: ca.SX | ca.DM, trans: ca.SX | ca.DM, lin: ca.SX, ang: ca.SX
) -> tuple[ca.SX, ca.SX]:
    """Motion (lin, ang) of the parent frame expressed in the child frame (rot, trans)."""
    rt = rot.T
    return ca.mtimes(rt, lin - ca.cross(trans, ang)), ca.mtimes(rt, ang)


def _act_force(rot: ca.SX, trans: ca.SX, lin: ca.SX, ang: ca.SX) -> tuple[ca.SX, ca.SX]:
    """Force (lin, ang) of the child frame (rot, trans) expressed in the parent frame."""
    f = ca.mtimes(rot, lin)
    return f, ca.mtimes(rot, ang) + ca.cross(trans, f)


def _inertia_times(joint: _Joint, lin: ca.SX, ang: ca.SX) -> tuple[ca.SX, ca.SX]:
    """Spatial momentum I v of a body (pinocchio's Inertia * Motion)."""
    c = ca.DM(joint.com_m)
    f = joint.mass_kg * (lin - ca.cross(c, ang))
    return f, ca.mtimes(ca.DM(joint.inertia_com), ang) + ca.cross(c, f)


class _Pass:
    """One forward pass over the chain: placements, velocities, accelerations."""

    def __init__(
        self,
        joints: list[_Joint],
        q: ca.SX,
        qd: ca.SX | None,
        qdd: ca.SX | None,
        base_acc_lin: npt.NDArray[np.float64],
    ) -> None:
        zero = ca.SX.zeros(3)
        self.rot: list[ca.SX] = []
        self.trans: list[ca.SX] = []
        self.orot: list[ca.SX] = []
        self.otrans: list[ca.SX] = []
        self.v: list[tuple[ca.SX, ca.SX]] = []
        self.a: list[tuple[ca.SX, ca.SX]] = []
        for i, jt in enumerate(joints):
            rot = ca.mtimes(ca.DM(jt.rotation), _rotation(jt.axis, q[i]))
            trans = ca.SX(ca.DM(jt.translation))
            if jt.parent < 0:
                orot, otrans = rot, trans
                v_par = (zero, zero)
                a_par = (ca.SX(ca.DM(base_acc_lin)), zero)
            else:
                p = jt.parent
                orot = ca.mtimes(self.orot[p], rot)
                otrans = ca.mtimes(self.orot[p], trans) + self.otrans[p]
                v_par = self.v[p] if qd is not None else (zero, zero)
                a_par = self.a[p] if qd is not None else (zero, zero)
            self.rot.append(rot)
            self.trans.append(trans)
            self.orot.append(orot)
            self.otrans.append(otrans)
            axis = ca.DM(jt.axis)
            if qd is not None:
                v_lin, v_ang = _act_inv_motion(rot, trans, *v_par)
                v_ang = v_ang + axis * qd[i]
                self.v.append((v_lin, v_ang))
                a_lin, a_ang = _act_inv_motion(rot, trans, *a_par)
                if qdd is not None:
                    a_ang = a_ang + axis * qdd[i]
                # v x (S qd), with S qd purely angular
                w = axis * qd[i]
                a_lin = a_lin + ca.cross(v_lin, w)
                a_ang = a_ang + ca.cross(v_ang, w)
                self.a.append((a_lin, a_ang))

    def torques(self, joints: list[_Joint]) -> ca.SX:
        forces = []
        for i, jt in enumerate(joints):
            v_lin, v_ang = self.v[i]
            a_lin, a_ang = self.a[i]
            f_lin, f_ang = _inertia_times(jt, a_lin, a_ang)
            h_lin, h_ang = _inertia_times(jt, v_lin, v_ang)
            # v x* h
            f_lin = f_lin + ca.cross(v_ang, h_lin)
            f_ang = f_ang + ca.cross(v_ang, h_ang) + ca.cross(v_lin, h_lin)
            forces.append([f_lin, f_ang])
        tau: list[ca.SX] = [ca.SX(0)] * len(joints)  # each set below
        for i in reversed(range(len(joints))):
            jt = joints[i]
            f_lin, f_ang = forces[i]
            tau[i] = ca.dot(ca.DM(jt.axis), f_ang)
            if jt.parent >= 0:
                pl, pa = _act_force(self.rot[i], self.trans[i], f_lin, f_ang)
                forces[jt.parent][0] = forces[jt.parent][0] + pl
                forces[jt.parent][1] = forces[jt.parent][1] + pa
        return ca.vertcat(*tau)

    def kinetic_energy(self, joints: list[_Joint]) -> ca.SX:
        ke = ca.SX(0)
        for i, jt in enumerate(joints):
            v_lin, v_ang = self.v[i]
            h_lin, h_ang = _inertia_times(jt, v_lin, v_ang)
            ke = ke + 0.5 * (ca.dot(v_lin, h_lin) + ca.dot(v_ang, h_ang))
        return ke

    def frame_pose(self, joint: int, placement: pin.SE3) -> tuple[ca.SX, ca.SX]:
        p = ca.mtimes(self.orot[joint], ca.DM(placement.translation)) + self.otrans[joint]
        r = ca.mtimes(self.orot[joint], ca.DM(placement.rotation))
        return p, r

    def frame_classical_acceleration(self, joint: int, placement: pin.SE3) -> ca.SX:
        rot, trans = ca.DM(placement.rotation), ca.DM(placement.translation)
        v_lin, v_ang = _act_inv_motion(rot, trans, *self.v[joint])
        a_lin, _ = _act_inv_motion(rot, trans, *self.a[joint])
        local = a_lin + ca.cross(v_ang, v_lin)
        return ca.mtimes(ca.mtimes(self.orot[joint], rot), local)


def arm_functions(
    model: pin.Model,
    *,
    frame: str = TCP_FRAME,
    natural_q_rad: npt.ArrayLike | None = None,
    arm_angle_joints: tuple[int, int, int] = (0, 3, 5),
    arm_angle_reference: npt.ArrayLike = (0.0, 0.0, 1.0),
) -> ArmFunctions:
    """Build the casadi functions of a revolute-joint chain.

    Parameters
    ----------
    model : pinocchio.Model
        E.g. from :func:`human_arm_model` or :func:`yumi_arm_model`; ``model.gravity`` is used.
    frame : str
        Name of the TCP frame in ``model``.
    natural_q_rad : array_like of shape (n_joints,), optional
        Natural pose (default: zeros clipped to the joint limits).
    arm_angle_joints : tuple of 3 int
        0-based joints whose origins are shoulder, elbow, wrist (default: human DH frames 0, 3, 5).
    arm_angle_reference : array_like of shape (3,)
        Arm-angle reference axis in the base frame.

    Returns
    -------
    functions : ArmFunctions
    """
    if not model.existFrame(frame):
        raise ModelError(f"model '{model.name}': no frame '{frame}'")
    fid = model.getFrameId(frame)
    fjoint = model.frames[fid].parentJoint - 1
    placement = model.frames[fid].placement
    fplace = pin.SE3(_snap(placement.rotation), _snap(placement.translation))
    joints = _joints(model)
    n = len(joints)
    lower = np.array(model.lowerPositionLimit, dtype=np.float64)
    upper = np.array(model.upperPositionLimit, dtype=np.float64)
    natural = np.zeros(n) if natural_q_rad is None else np.asarray(natural_q_rad, dtype=float)
    if natural.shape != (n,):
        raise ModelError(f"natural_q_rad: expected shape ({n},), got {natural.shape}")
    natural = np.clip(natural, lower, upper)
    q, qd, qdd = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("qdd", n)
    no_gravity = np.zeros(3)
    gravity = -np.array(model.gravity.linear)

    kin = _Pass(joints, q, None, None, no_gravity)
    p, r = kin.frame_pose(fjoint, fplace)
    tcp_pose = ca.Function("tcp_pose", [q], [p, r], ["q"], ["p", "R"])
    joint_positions = ca.Function("joint_positions", [q], [ca.horzcat(*kin.otrans)], ["q"], ["P"])

    acc = _Pass(joints, q, qd, qdd, no_gravity)
    a_tcp = acc.frame_classical_acceleration(fjoint, fplace)
    tcp_acceleration = ca.Function(
        "tcp_acceleration", [q, qd, qdd], [a_tcp], ["q", "qd", "qdd"], ["a"]
    )

    dyn = _Pass(joints, q, qd, qdd, gravity)
    tau = dyn.torques(joints)
    rnea = ca.Function("rnea", [q, qd, qdd], [tau], ["q", "qd", "qdd"], ["tau"])

    vel = _Pass(joints, q, qd, None, no_gravity)
    ke = vel.kinetic_energy(joints)
    kinetic_energy = ca.Function("kinetic_energy", [q, qd], [ke], ["q", "qd"], ["ke"])

    inert = _Pass(joints, q, ca.SX.zeros(n), qdd, no_gravity)
    m_q = ca.jacobian(inert.torques(joints), qdd)
    mass_matrix = ca.Function("mass_matrix", [q], [m_q], ["q"], ["M"])

    # One pass with gravity: the TCP acceleration must not include it, so subtract the
    # gravity's contribution (a constant -g in the base frame) from the classical acceleration.
    a_grav = dyn.frame_classical_acceleration(fjoint, fplace) - ca.DM(gravity)
    knot_terms = ca.Function(
        "knot_terms",
        [q, qd, qdd],
        [a_grav, tau, dyn.kinetic_energy(joints)],
        ["q", "qd", "qdd"],
        ["a_tcp", "tau", "ke"],
    )
    return ArmFunctions(
        tcp_pose=tcp_pose,
        tcp_acceleration=tcp_acceleration,
        mass_matrix=mass_matrix,
        rnea=rnea,
        kinetic_energy=kinetic_energy,
        knot_terms=knot_terms,
        n_joints=n,
        lower_rad=lower,
        upper_rad=upper,
        velocity_limit_rad_s=np.array(model.velocityLimit, dtype=np.float64),
        joint_names=tuple(model.names[1:]),
        natural_q_rad=natural,
        joint_positions=joint_positions,
        arm_angle_joints=tuple(int(i) for i in arm_angle_joints),  # type: ignore[arg-type]
        arm_angle_reference=np.asarray(arm_angle_reference, dtype=np.float64),
    )
