"""Baseline motions over the same endpoints as an optimal one, and how they compare.

The thesis compared its optimal motions on the robot with the controller's MoveJ (linear in
joint space) and MoveL (linear in Cartesian space) (method.md, chapter 6). Here both baselines
start and end in the optimal motion's joint configurations (MoveL: its start configuration and
end pose), last as long, and follow one timing law s(t) on [0, 1]:

- ``"minimum_jerk"`` (default): s = 10 tau^3 - 15 tau^4 + 6 tau^5, tau = t / T, rest to rest
  with a symmetric bell-shaped speed (a robot controller's own MoveJ/MoveL profile is a
  trapezoid-like ramp, also symmetric);
- ``"constant"``: s = tau, constant speed, which is not rest to rest (the speed jumps at the ends).

MoveJ: q(t) = q0 + s(t) (q1 - q0). MoveL: the TCP on the straight line p0 + s (p1 - p0) with the
orientation slerped from R0 to R1, joint angles by damped least-squares inverse kinematics at
``path_samples`` points of s, each started from the previous one (so the redundancy is resolved
by continuity: the end configuration reaches the end pose but may differ from the optimal
one's), interpolated by a cubic spline in s and timed by s(t).

Every motion is compared by :func:`motion_metrics`: duration, TCP path length, peak TCP speed,
and the cost terms U_i of the OCP evaluated on it the way the OCP evaluates them (constant joint
acceleration per interval of its knot grid, Gauss-Legendre quadrature inside each interval, the
energy's exact |x|), so that an optimal motion's terms equal its solver's.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Literal

import casadi as ca
import numpy as np
import numpy.typing as npt
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation, Slerp

from ..capture import arm_angle_rad, quaternions_wxyz_from_matrices
from ..configs import ArmcapError, CostWeights, IocConfig
from ..datasets import TRAJECTORY_COLUMNS
from ._casadi_model import ArmFunctions
from ._features import COST_TERMS, cost_integrals, gauss_legendre, weights_dict
from ._ocp import OcpResult, vex_rotation_error

__all__ = [
    "BaselineError",
    "JointTrajectory",
    "MotionMetrics",
    "cartesian_linear_motion",
    "format_comparison",
    "joint_linear_motion",
    "motion_metrics",
    "optimal_motion",
    "tcp_speed_profile",
    "trajectory_cost_terms",
    "write_joint_trajectory_csv",
]

FloatArray = npt.NDArray[np.float64]
Profile = Literal["minimum_jerk", "constant"]


class BaselineError(ArmcapError, ValueError):
    """A baseline that cannot be built (inverse kinematics fails along the line, bad input)."""


def _readonly(a: npt.ArrayLike) -> FloatArray:
    out = np.array(a, dtype=np.float64)
    out.flags.writeable = False
    return out


@dataclass(frozen=True, slots=True)
class JointTrajectory:
    """A joint trajectory sampled at given times.

    Attributes
    ----------
    name : str
    t_s : ndarray of shape (m,)
        From 0 to the duration, s.
    q_rad, qd_rad_s, qdd_rad_s2 : ndarray of shape (m, n_joints)
        Joint angles, speeds and accelerations at ``t_s``.
    """

    name: str
    t_s: FloatArray
    q_rad: FloatArray
    qd_rad_s: FloatArray
    qdd_rad_s2: FloatArray

    def __post_init__(self) -> None:
        for f in ("t_s", "q_rad", "qd_rad_s", "qdd_rad_s2"):
            object.__setattr__(self, f, _readonly(getattr(self, f)))

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0])


def _timing(tau: FloatArray, profile: Profile, duration_s: float) -> tuple[FloatArray, ...]:
    """s(tau), ds/dt, d2s/dt2 of the timing law."""
    if profile == "minimum_jerk":
        s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
        sd = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / duration_s
        sdd = (60 * tau - 180 * tau**2 + 120 * tau**3) / duration_s**2
    elif profile == "constant":
        s, sd, sdd = tau, np.full_like(tau, 1.0 / duration_s), np.zeros_like(tau)
    else:
        raise BaselineError(f"profile: expected 'minimum_jerk' or 'constant', got '{profile}'")
    return s, sd, sdd


def _times(t_s: npt.ArrayLike, duration_s: float) -> FloatArray:
    t = np.asarray(t_s, dtype=np.float64)
    if t.ndim != 1 or len(t) < 2 or not duration_s > 0.0:
        raise BaselineError(f"t_s: expected >= 2 times over a duration > 0, got {t.shape}")
    return np.clip(t, 0.0, duration_s)


def optimal_motion(
    result: OcpResult, t_s: npt.ArrayLike, *, name: str = "optimal"
) -> JointTrajectory:
    """An OCP solution at times ``t_s`` (its exact piecewise-quadratic trajectory).

    At a knot, the acceleration is that of the interval starting there (the last knot takes the
    last interval's).
    """
    if not result.converged or len(result.t_s) < 2:
        raise BaselineError(f"{name}: not a converged solve ({result.message})")
    t = _times(t_s, result.duration_s)
    n_int = len(result.t_s) - 1
    h = result.duration_s / n_int
    j = np.minimum((t / h + 1e-9).astype(int), n_int - 1)
    tau = (t - j * h)[:, None]
    u = result.qdd_rad_s2[j]
    q = result.q_rad[j] + tau * result.qd_rad_s[j] + 0.5 * tau**2 * u
    qd = result.qd_rad_s[j] + tau * u
    return JointTrajectory(name, t, q, qd, u)


def joint_linear_motion(
    q_start_rad: npt.ArrayLike,
    q_end_rad: npt.ArrayLike,
    duration_s: float,
    t_s: npt.ArrayLike,
    *,
    profile: Profile = "minimum_jerk",
    name: str = "movej",
) -> JointTrajectory:
    """MoveJ baseline: q = q0 + s(t) (q1 - q0) (module docstring), sampled at ``t_s``."""
    q0 = np.asarray(q_start_rad, dtype=np.float64)
    d = np.asarray(q_end_rad, dtype=np.float64) - q0
    t = _times(t_s, duration_s)
    s, sd, sdd = _timing(t / duration_s, profile, duration_s)
    return JointTrajectory(name, t, q0 + s[:, None] * d, sd[:, None] * d, sdd[:, None] * d)


@dataclass(frozen=True, slots=True)
class _CartesianPath:
    s: FloatArray
    q_rad: FloatArray


def _dls_ik_path(
    functions: ArmFunctions,
    q_start: FloatArray,
    positions: FloatArray,
    rotations: FloatArray,
    *,
    damping: float = 1e-3,
    tol: float = 1e-10,
    max_iter: int = 100,
) -> FloatArray:
    """Damped least-squares IK along a sequence of poses, each from the previous solution."""
    q = ca.SX.sym("q", functions.n_joints)
    r_t = ca.SX.sym("R_t", 3, 3)
    p, r = functions.tcp_pose(q)
    err = ca.vertcat(p, vex_rotation_error(r, r_t))
    f = ca.Function("pose_error", [q, r_t], [err, ca.jacobian(err, q)])
    lo, hi = functions.lower_rad, functions.upper_rad
    out = np.empty((len(positions), functions.n_joints))
    qk = np.array(q_start, dtype=np.float64)
    eye = np.eye(6)
    for i, (p_t, rot_t) in enumerate(zip(positions, rotations, strict=True)):
        target = np.concatenate([p_t, np.zeros(3)])
        for _ in range(max_iter):
            e_val, j_val = f(qk, rot_t)
            e = target - np.array(e_val).ravel()
            if e @ e < tol**2:
                break
            jac = np.array(j_val)
            step = jac.T @ np.linalg.solve(jac @ jac.T + damping**2 * eye, e)
            qk = np.clip(qk + step, lo, hi)
        else:
            raise BaselineError(
                f"movel: inverse kinematics failed at path sample {i} of {len(positions)} "
                f"(TCP {np.round(p_t, 4).tolist()} m; residual {np.sqrt(e @ e):.2e}): the "
                "straight line leaves the workspace or the joint limits"
            )
        out[i] = qk
    return out


def cartesian_linear_motion(
    functions: ArmFunctions,
    q_start_rad: npt.ArrayLike,
    q_end_rad: npt.ArrayLike,
    duration_s: float,
    t_s: npt.ArrayLike,
    *,
    profile: Profile = "minimum_jerk",
    path_samples: int = 101,
    name: str = "movel",
) -> JointTrajectory:
    """MoveL baseline: a straight TCP line with slerped orientation (module docstring).

    Raises
    ------
    BaselineError
        Inverse kinematics fails somewhere along the line.
    """
    q0 = np.asarray(q_start_rad, dtype=np.float64)
    q1 = np.asarray(q_end_rad, dtype=np.float64)
    (p0_dm, r0), (p1_dm, r1) = (functions.tcp_pose(q0), functions.tcp_pose(q1))
    p0, p1 = np.array(p0_dm).ravel(), np.array(p1_dm).ravel()
    sigma = np.linspace(0.0, 1.0, path_samples)
    slerp = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([np.array(r0), np.array(r1)])))
    rotations = slerp(sigma).as_matrix()
    positions = p0 + sigma[:, None] * (p1 - p0)
    q_path = _dls_ik_path(functions, q0, positions, rotations)
    spline = CubicSpline(sigma, q_path, axis=0)
    t = _times(t_s, duration_s)
    s, sd, sdd = _timing(t / duration_s, profile, duration_s)
    dq, ddq = spline(s, 1), spline(s, 2)
    return JointTrajectory(
        name,
        t,
        spline(s),
        dq * sd[:, None],
        ddq * (sd**2)[:, None] + dq * sdd[:, None],
    )


def _interval_terms(functions: ArmFunctions, quadrature_points: int) -> ca.Function:
    n = functions.n_joints
    nodes, gl_w = gauss_legendre(quadrature_points)
    h = ca.SX.sym("h")
    q0, qd0, u0 = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("u", n)
    a_tcp, power, ke, weights = [], [], [], []
    for tau, w in zip(nodes, gl_w, strict=True):
        qd_s = qd0 + h * tau * u0
        q_s = q0 + h * tau * qd0 + 0.5 * (h * tau) ** 2 * u0
        a_s, tau_q, ke_s = functions.knot_terms(q_s, qd_s, u0)
        a_tcp.append(a_s)
        power.append(qd_s * tau_q)
        ke.append(ke_s)
        weights.append(w * h)
    values = cost_integrals([h], [u0], weights, a_tcp, power, ke)
    out = ca.vertcat(*(values[name] for name in COST_TERMS))
    return ca.Function("interval_terms", [h, q0, qd0, u0], [out])


def trajectory_cost_terms(
    functions: ArmFunctions, trajectory: JointTrajectory, *, quadrature_points: int = 2
) -> dict[str, float]:
    """The OCP's cost terms U_i of a trajectory sampled on a uniform knot grid.

    On each interval [t_j, t_j+1] the joint acceleration is taken constant,
    u_j = (qd_j+1 - qd_j) / h (the OCP's own representation, exact for an OCP solution sampled
    at its knots), and the integrals are computed as in the OCP (module docstring); the jerk is
    sum_j |u_j+1 - u_j|^2 / h.

    Returns
    -------
    terms : dict of str to float
        U_i over :data:`COST_TERMS` (unweighted, unscaled).
    """
    t = trajectory.t_s
    h_all = np.diff(t)
    if len(t) < 3 or not np.allclose(h_all, h_all[0], rtol=1e-6):
        raise BaselineError(f"{trajectory.name}: expected >= 3 uniformly spaced samples")
    h = float(h_all[0])
    u = np.diff(trajectory.qd_rad_s, axis=0) / h
    k = len(t) - 1
    fn = _interval_terms(functions, quadrature_points).map(k)
    values = np.array(
        fn(np.full((1, k), h), trajectory.q_rad[:-1].T, trajectory.qd_rad_s[:-1].T, u.T)
    ).sum(axis=1)
    terms = dict(zip(COST_TERMS, values.tolist(), strict=True))
    du = np.diff(u, axis=0)
    terms["angle_jerk"] = float(np.sum(du * du) / h)
    return terms


def tcp_speed_profile(
    functions: ArmFunctions, trajectory: JointTrajectory
) -> tuple[FloatArray, FloatArray]:
    """TCP positions (m, 3) and speeds (m,) in m/s at the samples, base frame.

    The speed is |J(q) qd|, by a central difference of the TCP position along qd.
    """
    m = len(trajectory.t_s)
    pose = functions.tcp_pose.map(m)
    q, qd = trajectory.q_rad, trajectory.qd_rad_s
    scale = np.maximum(np.linalg.norm(qd, axis=1, keepdims=True), 1e-12)
    eps = 1e-6 / scale
    p = np.array(pose(q.T)[0]).T
    p_plus = np.array(pose((q + eps * qd).T)[0]).T
    p_minus = np.array(pose((q - eps * qd).T)[0]).T
    speed = np.linalg.norm(p_plus - p_minus, axis=1) / (2 * eps.ravel())
    return p, speed


@dataclass(frozen=True, slots=True)
class MotionMetrics:
    """How a motion compares (see :func:`motion_metrics`).

    Attributes
    ----------
    name : str
    duration_s : float
    path_length_m : float
        Length of the TCP path, m.
    peak_speed_m_s : float
        Largest TCP speed, m/s.
    peak_time_fraction : float
        Time of the peak speed over the duration.
    terms : mapping of str to float
        U_i of :data:`COST_TERMS`.
    cost : float
        sum_i alpha_i U_i / scale_i with the given weights and scales.
    """

    name: str
    duration_s: float
    path_length_m: float
    peak_speed_m_s: float
    peak_time_fraction: float
    terms: Mapping[str, float]
    cost: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "terms", MappingProxyType(dict(self.terms)))


def motion_metrics(
    functions: ArmFunctions,
    knots: JointTrajectory,
    dense: JointTrajectory,
    *,
    weights: CostWeights | Mapping[str, float],
    config: IocConfig | None = None,
) -> MotionMetrics:
    """Metrics of one motion given on the OCP's knot grid (cost terms) and densely (path, speed).

    Parameters
    ----------
    functions : ArmFunctions
    knots : JointTrajectory
        The motion at uniformly spaced knots (e.g. the OCP's ``n_knots``).
    dense : JointTrajectory
        The same motion at many uniformly spaced times (path length, peak speed).
    weights : CostWeights or mapping
        alpha_i of the total cost.
    config : IocConfig, optional
        Quadrature points and the term scales (default ``IocConfig()``).
    """
    config = IocConfig() if config is None else config
    alpha = weights_dict(weights)
    scales = weights_dict(config.scales)
    terms = trajectory_cost_terms(functions, knots, quadrature_points=config.quadrature_points)
    p, speed = tcp_speed_profile(functions, dense)
    i_peak = int(np.argmax(speed))
    return MotionMetrics(
        name=knots.name,
        duration_s=knots.duration_s,
        path_length_m=float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1))),
        peak_speed_m_s=float(speed[i_peak]),
        peak_time_fraction=float(dense.t_s[i_peak] / dense.duration_s),
        terms=terms,
        cost=float(sum(alpha[n] / scales[n] * terms[n] for n in COST_TERMS if alpha[n] > 0)),
    )


_SHORT = {
    "time": "U_T s",
    "angle_acceleration": "U_qdd",
    "angle_jerk": "U_qddd",
    "hand_acceleration": "U_xdd",
    "geodesic": "U_geod",
    "energy": "U_energy",
}


def format_comparison(metrics: Sequence[MotionMetrics]) -> str:
    """A plain-text table, one row per motion: duration, path, peak speed, terms, cost."""
    cols = ["motion", "T s", "path m", "peak m/s", "peak at", *_SHORT.values(), "cost"]
    rows = [
        [
            m.name,
            f"{m.duration_s:.3f}",
            f"{m.path_length_m:.4f}",
            f"{m.peak_speed_m_s:.3f}",
            f"{m.peak_time_fraction:.2f}",
            *(f"{m.terms[n]:.4g}" for n in _SHORT),
            f"{m.cost:.4g}",
        ]
        for m in metrics
    ]
    widths = [max(len(c), *(len(r[i]) for r in rows)) for i, c in enumerate(cols)]
    lines = ["  ".join(c.rjust(w) for c, w in zip(cols, widths, strict=True))]
    lines += ["  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    return "\n".join(lines)


def write_joint_trajectory_csv(
    functions: ArmFunctions, trajectory: JointTrajectory, path: str | Path
) -> Path:
    """Write a 7-joint trajectory in the CSV layout of ``ioc generate`` (``TRAJECTORY_COLUMNS``).

    Columns ``t_s, q1..q7`` (rad), the TCP position (m) and orientation (wxyz, sign continuous)
    in the base frame, and the arm angle (rad) in the model's convention.
    """
    q = trajectory.q_rad
    if q.shape[1] != 7:
        raise BaselineError(f"{path}: expected 7 joints, got {q.shape[1]}")
    m = len(trajectory.t_s)
    p_all, r_all = functions.tcp_pose.map(m)(q.T)
    rotations = np.array(r_all).reshape(3, m, 3).transpose(1, 0, 2)
    quat = quaternions_wxyz_from_matrices(rotations)
    for i in range(1, m):
        if quat[i] @ quat[i - 1] < 0:
            quat[i] = -quat[i]
    joints = np.array(functions.joint_positions.map(m)(q.T)).reshape(3, m, -1)
    i_s, i_e, i_w = functions.arm_angle_joints
    psi = arm_angle_rad(
        joints[:, :, i_s].T, joints[:, :, i_e].T, joints[:, :, i_w].T, functions.arm_angle_reference
    )
    table = np.column_stack([trajectory.t_s, q, np.array(p_all).T, quat, psi])
    path = Path(path)
    np.savetxt(
        path, table, delimiter=",", header=",".join(TRAJECTORY_COLUMNS), comments="", fmt="%.9g"
    )
    return path
