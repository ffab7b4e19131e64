"""Forward optimal control: a point-to-point, rest-to-rest arm motion of free duration.

Transcription (method.md, chapter 4, re-done for speed): states [q, qd] at K knots, control
u = q'' constant on each interval, integrated exactly (q is a piecewise quadratic), so the
continuity constraints are polynomial and no integrator is needed. Free final time T (uniform grid
h = T / (K - 1)), start and end TCP pose as equality constraints (position, and the orientation
error vex(R_x R_b^T - I) unless the orientation is left free), qd = 0 at both ends, joint position
(and optionally velocity) bounds. Cost: sum_i alpha_i U_i / scale_i over the terms of
:mod:`._features`; the energy's |x| is an exact slack reformulation (x = s+ - s-, s+, s- >= 0,
minimise s+ + s-) by default or x tanh(x / mu). Solved by IPOPT with exact derivatives; one
solver is built per problem structure and reused for any weights, poses and initial guesses.

Speed (YuMi, 20 intervals, one core, ``tests/benchmarks/bench_ocp.py``): IPOPT's derivatives
come from :mod:`._hessian` (per-sample second derivatives of the dynamics, exact chain rule;
the same matrices as casadi's), with the per-sample functions compiled to C by default
(``casadi_compile``; :mod:`._compiled`): a cold solve takes 32 iterations and 0.27 s of CPU
(gcc -O0, the default), 0.22 s (-O1), 0.72 s in casadi's virtual machine, 1.6 s with casadi's
own Hessian of the mapped intervals.
Tried and not kept: scaling h, qd, u and the slacks to O(1) (32 -> 37-68 iterations), other
barrier strategies (loqo, probing, monotone: 37-77), a limited-memory Hessian (no convergence in
300 iterations), casadi's ``expand`` (1.3x cheaper Hessians than the MX map, 5 s to build).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Any

import casadi as ca
import numpy as np
import numpy.typing as npt

from ..configs import CostWeights, IocConfig
from ._casadi_model import ArmFunctions
from ._features import COST_TERMS, cost_integrals, gauss_legendre, weights_dict
from ._hessian import constraint_jacobian, lagrangian_hessian, objective_gradient

__all__ = [
    "OcpResult",
    "PointToPointOcp",
    "TcpTarget",
    "arm_angle_terms",
    "prepare_ocp",
    "vex_rotation_error",
]

FloatArray = npt.NDArray[np.float64]


def _readonly(a: npt.ArrayLike) -> FloatArray:
    out = np.array(a, dtype=np.float64)
    out.flags.writeable = False
    return out


@dataclass(frozen=True, slots=True)
class TcpTarget:
    """A TCP pose to reach, in the arm model's base frame.

    Attributes
    ----------
    position_m : ndarray of shape (3,)
    rotation : ndarray of shape (3, 3) or None
        TCP orientation (tcp2base rotation); None leaves the orientation free.
    """

    position_m: FloatArray
    rotation: FloatArray | None = None

    def __post_init__(self) -> None:
        p = np.asarray(self.position_m, dtype=np.float64)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValueError(f"position_m: expected 3 finite values in m, got {self.position_m}")
        object.__setattr__(self, "position_m", _readonly(p))
        if self.rotation is not None:
            r = np.asarray(self.rotation, dtype=np.float64)
            if r.shape != (3, 3) or not np.allclose(r @ r.T, np.eye(3), atol=1e-6):
                raise ValueError(f"rotation: expected a (3, 3) rotation matrix, got {r}")
            object.__setattr__(self, "rotation", _readonly(r))

    @classmethod
    def from_joints(
        cls, functions: ArmFunctions, q_rad: npt.ArrayLike, *, orientation: bool = True
    ) -> TcpTarget:
        """The TCP pose at joint angles ``q_rad`` (n_joints,), by forward kinematics."""
        p, r = functions.tcp_pose(np.asarray(q_rad, dtype=np.float64))
        return cls(np.array(p).ravel(), np.array(r) if orientation else None)


@dataclass(frozen=True, slots=True)
class OcpResult:
    """Outcome of one forward OCP solve; a failed solve carries its reason in ``message``.

    Attributes
    ----------
    converged : bool
        IPOPT reported success.
    message : str
        IPOPT's return status, or why no solve was attempted.
    iterations : int
    solve_time_s : float
        Wall time of the IPOPT call (and the IK of the initial guess), seconds.
    duration_s : float
        Final time T, s (NaN when no solve was attempted).
    t_s : ndarray of shape (K,)
    q_rad, qd_rad_s : ndarray of shape (K, n_joints)
        Joint angles and speeds at the knots ``t_s``.
    qdd_rad_s2 : ndarray of shape (K - 1, n_joints)
        Joint accelerations, constant on each interval [t_j, t_j+1).
    tcp_positions_m : ndarray of shape (K, 3)
        Base frame.
    tcp_rotations : ndarray of shape (K, 3, 3)
        tcp2base rotations.
    terms : mapping of str to float
        U_i of every term of :data:`COST_TERMS` (unscaled; the energy with the exact |x|).
    contributions : mapping of str to float
        c_i = alpha_i U_i / scale_i divided by the sum over j.
    weights : mapping of str to float
        The alpha_i used.
    objective : float
        The NLP's objective at the solution (tanh or slack formulation).
    start_error_m, end_error_m : float
        TCP position errors at the ends, m.
    start_error_rad, end_error_rad : float
        TCP orientation errors at the ends, rad (0 when the orientation was free).
    """

    converged: bool
    message: str
    iterations: int
    solve_time_s: float
    duration_s: float
    t_s: FloatArray
    q_rad: FloatArray
    qd_rad_s: FloatArray
    qdd_rad_s2: FloatArray
    tcp_positions_m: FloatArray
    tcp_rotations: FloatArray
    terms: Mapping[str, float]
    contributions: Mapping[str, float]
    weights: Mapping[str, float]
    objective: float
    start_error_m: float = float("nan")
    end_error_m: float = float("nan")
    start_error_rad: float = float("nan")
    end_error_rad: float = float("nan")
    primal: FloatArray = field(default_factory=lambda: _readonly(np.zeros(0)), repr=False)
    dual_x: FloatArray = field(default_factory=lambda: _readonly(np.zeros(0)), repr=False)
    dual_g: FloatArray = field(default_factory=lambda: _readonly(np.zeros(0)), repr=False)

    def __post_init__(self) -> None:
        for name in (
            "t_s",
            "q_rad",
            "qd_rad_s",
            "qdd_rad_s2",
            "tcp_positions_m",
            "tcp_rotations",
            "primal",
            "dual_x",
            "dual_g",
        ):
            object.__setattr__(self, name, _readonly(getattr(self, name)))
        for name in ("terms", "contributions", "weights"):
            object.__setattr__(self, name, MappingProxyType(dict(getattr(self, name))))


#: Initial durations (times the guess) of the retries of a cold solve that IPOPT did not
#: solve cleanly, in order, until one is.
_RETRY_DURATION_FACTORS = (0.85, 1.2, 0.7, 1.5)

#: IPOPT statuses of a cold solve that are not retried: a clean solve, and the budgets
#: the caller set (``ipopt.max_iter``, ``max_cpu_time``), which a retry would only repeat.
_NO_RETRY_STATUSES = frozenset(
    {"Solve_Succeeded", "Maximum_Iterations_Exceeded", "Maximum_CpuTime_Exceeded"}
)

#: Pseudo-random seeds the inverse kinematics tries after the guess and the natural pose.
_IK_SEEDS = 8


def _failed(message: str, n_joints: int, weights: Mapping[str, float], t: float) -> OcpResult:
    nan = float("nan")
    empty = np.zeros((0, n_joints))
    return OcpResult(
        converged=False,
        message=message,
        iterations=0,
        solve_time_s=t,
        duration_s=nan,
        t_s=np.zeros(0),
        q_rad=empty,
        qd_rad_s=empty,
        qdd_rad_s2=empty,
        tcp_positions_m=np.zeros((0, 3)),
        tcp_rotations=np.zeros((0, 3, 3)),
        terms={name: nan for name in COST_TERMS},
        contributions={name: nan for name in COST_TERMS},
        weights=weights,
        objective=nan,
    )


def vex_rotation_error(rotation: Any, target: Any) -> Any:
    """Orientation error vex(R R_b^T - I), the skew part's axial vector (sin(angle) * axis).

    Works on numpy arrays and casadi expressions of shape (3, 3).
    """
    a = ca.mtimes(rotation, ca.transpose(target))
    return 0.5 * ca.vertcat(a[2, 1] - a[1, 2], a[0, 2] - a[2, 0], a[1, 0] - a[0, 1])


def arm_angle_terms(functions: ArmFunctions, q: Any) -> tuple[Any, Any]:
    """``(|p| sin psi, |p| cos psi)`` of the model's arm angle at joint angles ``q``.

    ``psi = atan2(w^T (r x p), r^T p)`` with ``p`` the shoulder-to-elbow vector's part
    across the unit shoulder-to-wrist vector ``w`` and ``r`` the model's reference axis
    (:func:`armcap.capture.arm_angle_rad`, at the origins of ``functions.arm_angle_joints``).
    Both terms are smooth in ``q`` (no atan2): constraints hold the angle with them. Works on
    numpy arrays and casadi expressions.
    """
    joints = functions.joint_positions(q)
    i_s, i_e, i_w = functions.arm_angle_joints
    shoulder, elbow, wrist = joints[:, i_s], joints[:, i_e], joints[:, i_w]
    w = (wrist - shoulder) / ca.norm_2(wrist - shoulder)
    e = elbow - shoulder
    p = e - w * ca.dot(w, e)
    r = ca.DM(functions.arm_angle_reference)
    return ca.dot(w, ca.cross(r, p)), ca.dot(r, p)


def _rotation_angle(r: FloatArray, target: FloatArray) -> float:
    c = 0.5 * (np.trace(r @ target.T) - 1.0)
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def _min_jerk(
    q0: FloatArray, q1: FloatArray, duration_s: float, k: int
) -> tuple[FloatArray, FloatArray, FloatArray]:
    s = np.linspace(0.0, 1.0, k)[:, None]
    d = (q1 - q0)[None, :]
    q = q0 + d * (10 * s**3 - 15 * s**4 + 6 * s**5)
    qd = d * (30 * s**2 - 60 * s**3 + 30 * s**4) / duration_s
    qdd = d * (60 * s - 180 * s**2 + 120 * s**3) / duration_s**2
    return q, qd, qdd


def _along_path(
    s: FloatArray, q_rad: FloatArray, duration_s: float, k: int
) -> tuple[FloatArray, FloatArray]:
    """Knots q, qd (k, n) of the joint path ``q_rad`` at progress ``s``, at rest at both
    ends (central differences inside)."""
    knots_s = np.linspace(0.0, 1.0, k)
    q = np.column_stack([np.interp(knots_s, s, q_rad[:, j]) for j in range(q_rad.shape[1])])
    qd = np.gradient(q, duration_s / (k - 1), axis=0)
    qd[[0, -1]] = 0.0
    return q, qd


def _interval_function(
    fns: ArmFunctions,
    config: IocConfig,
    terms: tuple[str, ...],
    *,
    formulation: str,
) -> ca.Function:
    """Cost, terms and constraints of one interval [t_j, t_j + h] as one small SX function.

    ``formulation`` is "slack", "tanh" or "exact" (|x| by fabs: for reporting only).
    Inputs: h, z0 = [q, qd, u] at t_j (u held on the interval), z1 at t_j + h (its u unused),
    slacks s = [s+; s-] (2 n n_samples, both >= 0 by bounds), alpha (6). Outputs: cost
    (weighted sum of the active terms but the jerk, which couples intervals), U (6, every term,
    jerk 0; NaN if not built), defects (2n, exact integration), slack_g (n n_samples, = 0:
    power - (s+ - s-)), power (n n_samples, the joint powers qd_i tau_i at the samples).

    The slack form |x| = s+ + s- with x = s+ - s- and s+, s- >= 0 is exact at the optimum (a
    positive weight drives min(s+, s-) to 0). Against the form |x| <= s it trades 2 inequality
    constraints per power for 1 equality and 2 simple bounds, which IPOPT treats as diagonal
    terms: the constraint Jacobian halves (12684 to about 6700 nonzeros at 20 intervals).
    """
    n = fns.n_joints
    nodes, gl_weights = gauss_legendre(config.quadrature_points)
    m_per = len(nodes)
    h = ca.SX.sym("h")
    z0, z1 = ca.SX.sym("z0", 3 * n), ca.SX.sym("z1", 3 * n)
    need_tau = "energy" in terms
    slack = formulation == "slack" and need_tau
    s = ca.SX.sym("s", 2 * n * m_per if slack else 0)
    alpha = ca.SX.sym("alpha", len(COST_TERMS))
    q0, qd0, u0 = z0[:n], z0[n : 2 * n], z0[2 * n :]
    q1, qd1 = z1[:n], z1[n : 2 * n]
    a_tcp: list[Any] | None = [] if "hand_acceleration" in terms else None
    ke: list[Any] | None = [] if "geodesic" in terms else None
    power: list[Any] = []
    sample_w: list[Any] = []
    a_s: ca.SX | None
    ke_s: ca.SX | None
    for tau_s, w_s in zip(nodes, gl_weights, strict=True):
        u_s = u0
        qd_s = qd0 + h * tau_s * u0
        q_s = q0 + h * tau_s * qd0 + 0.5 * (h * tau_s) ** 2 * u0
        sample_w.append(w_s * h)
        if need_tau:
            a_s, tau_q, ke_s = fns.knot_terms(q_s, qd_s, u_s)
            power.append(qd_s * tau_q)
        else:
            a_s = fns.tcp_acceleration(q_s, qd_s, u_s) if a_tcp is not None else None
            ke_s = fns.kinetic_energy(q_s, qd_s) if ke is not None else None
        if a_tcp is not None:
            a_tcp.append(a_s)
        if ke is not None:
            ke.append(ke_s)
    abs_power = None
    n_p = n * m_per
    if slack:
        abs_power = [
            s[m * n : (m + 1) * n] + s[n_p + m * n : n_p + (m + 1) * n] for m in range(m_per)
        ]
    elif need_tau and formulation == "tanh":
        abs_power = [x * ca.tanh(x / config.tanh_mu) for x in power]
    values = cost_integrals(
        [h], [u0], sample_w, a_tcp, power if need_tau else None, ke, abs_power=abs_power
    )
    cost = sum(alpha[COST_TERMS.index(name)] * values[name] for name in terms)
    u_all = ca.vertcat(*(values.get(name, ca.SX(np.nan)) for name in COST_TERMS))
    q_next = q0 + h * qd0 + 0.5 * h**2 * u0
    qd_next = qd0 + h * u0
    defects = ca.vertcat(q1 - q_next, qd1 - qd_next)
    power_all = ca.vertcat(*power) if need_tau else ca.SX(0, 1)
    slack_g = power_all - (s[:n_p] - s[n_p:]) if slack else ca.SX(0, 1)
    return ca.Function(
        "interval",
        [h, z0, z1, s, alpha],
        [cost, u_all, defects, slack_g, power_all],
        ["h", "z0", "z1", "s", "alpha"],
        ["cost", "U", "defects", "slack_g", "power"],
    )


def _jerk(x: Any, hrow: Any, n: int) -> Any:
    """Angle-jerk term sum_j |u_{j+1} - u_j|^2 / h_j over the K - 1 interval accelerations."""
    u = x[2 * n :, :-1]
    du = u[:, 1:] - u[:, :-1]
    return ca.sum2(ca.sum1(du * du) / hrow[:, : du.shape[1]])


#: IPOPT relaxes every bound by 1e-8 (relative, ``bound_relax_factor``) and since 3.14 no
#: longer moves its answer back inside them (``honor_original_bounds`` defaults to "no"): a
#: joint resting on its limit came back up to 4e-8 rad beyond it (YuMi inverse kinematics).
_IPOPT_BOUNDS: dict[str, Any] = {"ipopt.honor_original_bounds": "yes"}


class _Structure:
    """One built NLP: fixed knots, active terms, orientation flags.

    The per-interval function is built in SX and mapped over the intervals in an MX graph, so
    casadi differentiates one small function instead of the whole problem (building the
    whole-problem SX Hessian took 3 s at 15 knots and 7 s at 30). Each knot carries its own
    copy of the interval length h, tied by equalities: a single T would couple with every
    variable and make the Hessian a dense arrow.
    """

    def __init__(
        self,
        fns: ArmFunctions,
        config: IocConfig,
        terms: tuple[str, ...],
        start_orientation: bool,
        end_orientation: bool,
    ) -> None:
        n, k = fns.n_joints, config.n_knots
        self.n, self.k = n, k
        interval = _interval_function(fns, config, terms, formulation=config.energy_abs)
        report = _interval_function(fns, config, COST_TERMS, formulation="exact")
        n_s = interval.size1_in(3)
        self.slack = n_s > 0
        self.n_slack = n_s
        rows = 1 + 3 * n
        self.rows = rows
        z = ca.MX.sym("Z", rows, k)
        s_mat = ca.MX.sym("S", n_s, k - 1)
        self.w = ca.vertcat(ca.vec(z), ca.vec(s_mat))
        self.n_w = rows * k + n_s * (k - 1)
        alpha = ca.MX.sym("alpha", len(COST_TERMS))
        p0, r0 = ca.MX.sym("p0", 3), ca.MX.sym("R0", 3, 3)
        p1, r1 = ca.MX.sym("p1", 3), ca.MX.sym("R1", 3, 3)
        params = ca.vertcat(alpha, p0, ca.vec(r0), p1, ca.vec(r1))
        hrow, x = z[0, :], z[1:, :]
        mapped = interval.map(k - 1)
        cost, _, defects, slack_g, _ = mapped(hrow[:-1], x[:, :-1], x[:, 1:], s_mat, alpha)
        objective = ca.sum2(cost)
        extra_f: Any = ca.MX(0)
        if "angle_jerk" in terms:
            extra_f = alpha[COST_TERMS.index("angle_jerk")] * _jerk(x, hrow, n)
            objective = objective + extra_f

        g: list[Any] = [ca.vec(defects), ca.vec(hrow[1:] - hrow[:-1])]
        n_def = 2 * n * (k - 1)
        g_slack = slice(n_def + k - 1, n_def + k - 1 + n_s // 2 * (k - 1)) if self.slack else None
        n_before_ends = n_def + k - 1 + (n_s // 2 * (k - 1) if self.slack else 0)
        lbg: list[FloatArray] = [np.zeros(2 * n * (k - 1)), np.zeros(k - 1)]
        ubg: list[FloatArray] = [np.zeros(2 * n * (k - 1)), np.zeros(k - 1)]
        if self.slack:
            g.append(ca.vec(slack_g))
            lbg.append(np.zeros(n_s // 2 * (k - 1)))
            ubg.append(np.zeros(n_s // 2 * (k - 1)))
        for q_end, p_t, r_t, orient in (
            (x[:n, 0], p0, r0, start_orientation),
            (x[:n, k - 1], p1, r1, end_orientation),
        ):
            p_q, r_q = fns.tcp_pose(q_end)
            g.append(p_q - p_t)
            lbg.append(np.zeros(3))
            ubg.append(np.zeros(3))
            if orient:
                g.append(vex_rotation_error(r_q, r_t))
                lbg.append(np.zeros(3))
                ubg.append(np.zeros(3))
        self.lbg = np.concatenate(lbg)
        self.ubg = np.concatenate(ubg)
        g_ends = ca.vertcat(*g[3 if self.slack else 2 :])

        vmax = fns.velocity_limit_rad_s if config.velocity_limits else np.full(n, np.inf)
        lz = np.empty((rows, k))
        uz = np.empty((rows, k))
        lz[0], uz[0] = config.t_min_s / (k - 1), config.t_max_s / (k - 1)
        lz[1 : n + 1], uz[1 : n + 1] = fns.lower_rad[:, None], fns.upper_rad[:, None]
        lz[n + 1 : 2 * n + 1], uz[n + 1 : 2 * n + 1] = -vmax[:, None], vmax[:, None]
        lz[n + 1 : 2 * n + 1, [0, k - 1]] = 0.0
        uz[n + 1 : 2 * n + 1, [0, k - 1]] = 0.0
        lz[2 * n + 1 :], uz[2 * n + 1 :] = -np.inf, np.inf
        lz[2 * n + 1 :, k - 1] = uz[2 * n + 1 :, k - 1] = 0.0  # no interval after the last knot
        self.lbx = np.concatenate([lz.ravel(order="F"), np.zeros(n_s * (k - 1))])
        self.ubx = np.concatenate([uz.ravel(order="F"), np.full(n_s * (k - 1), np.inf)])

        nlp = {"x": self.w, "p": params, "f": objective, "g": ca.vertcat(*g)}
        opts: dict[str, Any] = {
            "print_time": False,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.tol": config.ipopt_tol,
            "ipopt.max_iter": config.ipopt_max_iter,
            "ipopt.mu_strategy": config.ipopt_mu_strategy,
            "expand": config.casadi_expand,
            **_IPOPT_BOUNDS,
        }
        self.hess_lag: ca.Function | None = None
        if config.structured_hessian:
            self.hess_lag = lagrangian_hessian(
                fns,
                config,
                terms,
                w=self.w,
                z=z,
                s_mat=s_mat,
                params=params,
                alpha=alpha,
                n_g=len(self.lbg),
                g_defects=slice(0, n_def),
                g_slack=g_slack,
                extra_f=extra_f,
                extra_g=g_ends,
                g_extra=slice(n_before_ends, len(self.lbg)),
            )
            opts["hess_lag"] = self.hess_lag
            # the same defects as the interval function's, as plain matrix algebra to
            # differentiate (casadi's Jacobian of the mapped function's output costs a sweep of
            # the whole interval function per direction)
            q_, qd_, u_ = x[:n, :], x[n : 2 * n, :], x[2 * n :, :]
            hh = ca.repmat(hrow[:, :-1], n, 1)
            defects_mx = ca.vertcat(
                q_[:, 1:] - q_[:, :-1] - hh * qd_[:, :-1] - 0.5 * hh * hh * u_[:, :-1],
                qd_[:, 1:] - qd_[:, :-1] - hh * u_[:, :-1],
            )
            g_rows: list[tuple[str, Any]] = [
                ("expr", ca.vec(defects_mx)),
                ("expr", ca.vec(hrow[1:] - hrow[:-1])),
            ]
            if self.slack:
                g_rows.append(("slack", s_mat))
            g_rows.append(("expr", g_ends))
            opts["grad_f"] = objective_gradient(
                fns,
                config,
                terms,
                w=self.w,
                z=z,
                s_mat=s_mat,
                params=params,
                alpha=alpha,
                f=objective,
                extra_f=extra_f,
            )
            opts["jac_g"] = constraint_jacobian(
                fns, config, w=self.w, z=z, params=params, g=nlp["g"], g_rows=g_rows
            )
        self.solver = ca.nlpsol("point_to_point", "ipopt", nlp, opts)
        self._nlp, self._opts = nlp, opts
        self._warm_solver: Any = None
        zr = ca.MX.sym("Z", rows, k)
        _, u_rep, _, _, _ = report.map(k - 1)(
            zr[0, :-1], zr[1:, :-1], zr[1:, 1:], ca.MX(0, k - 1), ca.MX.zeros(len(COST_TERMS))
        )
        jerk_row = ca.MX.zeros(len(COST_TERMS))
        jerk_row[COST_TERMS.index("angle_jerk")] = _jerk(zr[1:, :], zr[0, :], n)
        self.terms_fn = ca.Function("terms", [zr], [ca.sum2(u_rep) + jerk_row], ["Z"], ["U"])
        self.power_fn: ca.Function | None = None
        if self.slack:
            _, _, _, _, power = interval.map(k - 1)(
                zr[0, :-1], zr[1:, :-1], zr[1:, 1:], ca.MX.zeros(n_s, k - 1), ca.MX.zeros(6)
            )
            self.power_fn = ca.Function("power", [zr], [power], ["Z"], ["power"])
        self.terms = terms

    def warm_solver(self) -> Any:
        """Solver that starts from given primal and dual values (built on first use)."""
        if self._warm_solver is None:
            opts: dict[str, Any] = dict(self._opts)
            opts.update(
                {
                    "ipopt.warm_start_init_point": "yes",
                    "ipopt.warm_start_bound_push": 1e-8,
                    "ipopt.warm_start_slack_bound_push": 1e-8,
                    "ipopt.warm_start_mult_bound_push": 1e-8,
                    "ipopt.mu_init": 1e-4,
                }
            )
            self._warm_solver = ca.nlpsol("point_to_point_warm", "ipopt", self._nlp, opts)
        return self._warm_solver

    def pack(self, duration_s: float, q: FloatArray, qd: FloatArray, u: FloatArray) -> FloatArray:
        """Decision vector from knots q, qd (K, n) and interval u (K - 1, n), see :meth:`slacks`."""
        z = np.empty((self.rows, self.k))
        z[0] = duration_s / (self.k - 1)
        u_knots = np.concatenate([u, np.zeros((1, self.n))])
        z[1:] = np.concatenate([q, qd, u_knots], axis=1).T
        return self.with_slacks(z.ravel(order="F"))

    def with_slacks(self, w_knots: FloatArray) -> FloatArray:
        """Append energy slacks consistent with the knots: s+ = max(x, 0), s- = max(-x, 0) plus
        a small margin, x the joint powers, so the guess satisfies the slack equalities (slacks
        of 1e-3 left the first iterations with a primal infeasibility of 4 and short steps)."""
        if self.power_fn is None:
            return np.asarray(w_knots, dtype=np.float64)
        z = np.asarray(w_knots).reshape(self.k, self.rows).T
        x = np.array(self.power_fn(z))
        margin = 1e-3 + 1e-2 * np.abs(x)
        s = np.concatenate([np.maximum(x, 0.0) + margin, np.maximum(-x, 0.0) + margin])
        return np.concatenate([w_knots, s.ravel(order="F")])

    def knots(self, w: FloatArray) -> FloatArray:
        """Knot matrix Z (1 + 3n, K) of a decision vector."""
        return np.asarray(w[: self.rows * self.k]).reshape(self.k, self.rows).T

    def unpack(self, w: FloatArray) -> tuple[float, FloatArray, FloatArray, FloatArray]:
        n = self.n
        z = self.knots(w)
        duration = float(z[0, 0]) * (self.k - 1)
        return duration, z[1 : n + 1].T, z[n + 1 : 2 * n + 1].T, z[2 * n + 1 :, :-1].T


class PointToPointOcp:
    """The forward problem of one arm, built once and solved for any weights and poses.

    Use :func:`prepare_ocp` to make one.
    """

    def __init__(self, functions: ArmFunctions, config: IocConfig, terms: tuple[str, ...]):
        self.functions = functions
        self.config = config
        self.terms = terms
        self._structures: dict[tuple[bool, bool], _Structure] = {}
        self._ik: dict[tuple[bool, bool], Any] = {}

    def _structure(self, start_orientation: bool, end_orientation: bool) -> _Structure:
        key = (start_orientation, end_orientation)
        if key not in self._structures:
            self._structures[key] = _Structure(
                self.functions, self.config, self.terms, start_orientation, end_orientation
            )
        return self._structures[key]

    def inverse_kinematics(
        self,
        target: TcpTarget,
        q_guess_rad: npt.ArrayLike,
        *,
        arm_angle_rad: float | None = None,
        start_rad: npt.ArrayLike | None = None,
    ) -> tuple[bool, FloatArray, str]:
        """Joint angles reaching ``target`` closest to ``q_guess_rad`` (within joint limits).

        With ``arm_angle_rad`` the arm angle (the model's own, :func:`arm_angle_terms`) is
        held at that value too: the redundant arm's swivel, which the pose alone leaves free.
        ``start_rad``: where the (local) solver starts, default ``q_guess_rad``.

        Returns
        -------
        ok : bool
        q_rad : ndarray of shape (n_joints,)
        message : str
            IPOPT's return status.
        """
        orient = target.rotation is not None
        swivel = arm_angle_rad is not None
        fns = self.functions
        if (orient, swivel) not in self._ik:
            q = ca.SX.sym("q", fns.n_joints)
            q_ref = ca.SX.sym("q_ref", fns.n_joints)
            p_t, r_t = ca.SX.sym("p", 3), ca.SX.sym("R", 3, 3)
            cs_t = ca.SX.sym("cs", 2)  # cos, sin of the target arm angle
            p_q, r_q = fns.tcp_pose(q)
            g = [p_q - p_t]
            if orient:
                # vex(R R_t^T - I) is zero at a half turn too, where IPOPT then stops (8 of 9
                # seeds of a YuMi pose did): cos(angle) >= 0 keeps those out.
                g += [vex_rotation_error(r_q, r_t), ca.trace(ca.mtimes(r_q, r_t.T))]
            if swivel:
                # |p| sin(psi - psi_t) = 0 and |p| cos(psi - psi_t) >= 0
                sin_p, cos_p = arm_angle_terms(fns, q)
                g += [
                    sin_p * cs_t[0] - cos_p * cs_t[1],
                    cos_p * cs_t[0] + sin_p * cs_t[1],
                ]
            nlp = {
                "x": q,
                "p": ca.vertcat(q_ref, p_t, ca.vec(r_t), cs_t),
                "f": ca.sumsqr(q - q_ref),
                "g": ca.vertcat(*g),
            }
            opts: dict[str, Any] = {
                "print_time": False,
                "ipopt.print_level": 0,
                "ipopt.sb": "yes",
                "ipopt.tol": 1e-12,
                "ipopt.max_iter": 500,
                **_IPOPT_BOUNDS,
            }
            self._ik[orient, swivel] = ca.nlpsol("ik", "ipopt", nlp, opts)
        solver = self._ik[orient, swivel]
        r_target = target.rotation if orient else np.eye(3)
        psi_t = 0.0 if arm_angle_rad is None else float(arm_angle_rad)
        q0 = np.clip(np.asarray(q_guess_rad, dtype=np.float64), fns.lower_rad, fns.upper_rad)
        p = np.concatenate(
            [
                q0,
                target.position_m,
                np.asarray(r_target).ravel(order="F"),
                [np.cos(psi_t), np.sin(psi_t)],
            ]
        )
        # position; orientation (vex, trace >= 1); arm angle (sine = 0, cosine >= 0)
        lbg = [0.0] * 3 + [0.0, 0.0, 0.0, 1.0] * orient + [0.0, 0.0] * swivel
        ubg = [0.0] * 3 + [0.0, 0.0, 0.0, np.inf] * orient + [0.0, np.inf] * swivel
        x0 = q0 if start_rad is None else np.asarray(start_rad, dtype=np.float64)
        x0 = np.clip(x0, fns.lower_rad, fns.upper_rad)
        sol = solver(x0=x0, p=p, lbx=fns.lower_rad, ubx=fns.upper_rad, lbg=lbg, ubg=ubg)
        q_sol = np.array(sol["x"]).ravel()
        p_sol, r_sol = fns.tcp_pose(q_sol)
        err = float(np.linalg.norm(np.array(p_sol).ravel() - target.position_m))
        if orient:
            err = max(err, _rotation_angle(np.array(r_sol), np.asarray(target.rotation)))
        if swivel:
            sin_p, cos_p = (float(v) for v in arm_angle_terms(fns, q_sol))
            # the angle's error; an elbow on the shoulder-wrist line has no arm angle
            err = max(err, abs(np.angle(np.exp(1j * (np.arctan2(sin_p, cos_p) - psi_t)))))
            err = err if np.hypot(sin_p, cos_p) > 1e-6 else np.inf
        stats = solver.stats()
        ok = bool(stats["success"]) and err < 1e-6
        return ok, np.asarray(q_sol, np.float64), str(stats["return_status"])

    def _ik_seeds(self) -> list[FloatArray]:
        """The natural pose and :data:`_IK_SEEDS` fixed pseudo-random poses within the limits."""
        fns = self.functions
        rng = np.random.default_rng(0)
        return [
            fns.natural_q_rad,
            *rng.uniform(fns.lower_rad, fns.upper_rad, (_IK_SEEDS, fns.n_joints)),
        ]

    def reach_all(
        self,
        target: TcpTarget,
        q_near_rad: npt.ArrayLike,
        *,
        arm_angle_rad: float | None = None,
        distinct_rad: float = np.deg2rad(10.0),
    ) -> list[FloatArray]:
        """The distinct :meth:`inverse_kinematics` solutions from ``q_near_rad``, the natural
        pose and the fixed seeds, nearest ``q_near_rad`` first (empty when none reaches).

        A pose with a held arm angle has several separate solution branches (a YuMi reach
        with a free orientation: wrist joints 0-210 deg apart), and which one the inner
        problem starts from decides where it ends. Each seed's solution (nearest the seed:
        with the objective nearest ``q_near_rad`` from the start, the solver declared a
        reachable arm angle infeasible from all ten starts) is moved as near ``q_near_rad``
        as its neighbourhood allows; solutions within ``distinct_rad`` in every joint count
        as one.
        """
        near = np.asarray(q_near_rad, dtype=np.float64)
        seeds = [near, *self._ik_seeds()]
        found = self._solutions(target, near, seeds, arm_angle_rad, arm_angle_rad, distinct_rad)
        if not found and arm_angle_rad is not None:
            # none of the seeds reached the arm angle: start from solutions 1, 2, 4 and 8 deg
            # either side (the nearest that have one), a step along the arm's self-motion. A
            # YuMi start pose of a processed human reach: no seed reached its arm angle, or
            # -5 and -6 deg from it, while -4 to +4 deg (but 0) and +1 to +6 deg had one to
            # three solutions.
            for step_deg in (1.0, -1.0, 2.0, -2.0, 4.0, -4.0, 8.0, -8.0):
                nearby = arm_angle_rad + np.deg2rad(step_deg)
                found = self._solutions(target, near, seeds, nearby, arm_angle_rad, distinct_rad)
                if found:
                    break
        return sorted(found, key=lambda q: float(np.sum((q - near) ** 2)))

    def _solutions(
        self,
        target: TcpTarget,
        near: FloatArray,
        seeds: list[FloatArray],
        seed_arm_angle_rad: float | None,
        arm_angle_rad: float | None,
        distinct_rad: float,
    ) -> list[FloatArray]:
        """The distinct solutions at ``arm_angle_rad`` (:meth:`reach_all`): each seed's at
        ``seed_arm_angle_rad``, moved to ``arm_angle_rad`` as near ``near`` as the solver
        gets from it (kept as it is where that fails and the two angles are the same)."""
        found: list[FloatArray] = []
        for seed in seeds:
            ok, q_seed, _ = self.inverse_kinematics(target, seed, arm_angle_rad=seed_arm_angle_rad)
            if not ok:
                continue
            ok, q, _ = self.inverse_kinematics(
                target, near, arm_angle_rad=arm_angle_rad, start_rad=q_seed
            )
            if not ok:
                if seed_arm_angle_rad != arm_angle_rad:
                    continue  # the seed's solution holds another arm angle
                q = q_seed
            if all(np.max(np.abs(q - other)) > distinct_rad for other in found):
                found.append(q)
        return found

    def reach(
        self,
        target: TcpTarget,
        q_guess_rad: npt.ArrayLike,
        *,
        arm_angle_rad: float | None = None,
    ) -> tuple[bool, FloatArray, str]:
        """:meth:`inverse_kinematics` from ``q_guess_rad``, then, where that fails, from the
        natural pose and :data:`_IK_SEEDS` fixed pseudo-random poses within the limits (a
        local solver seeded far from the answer can stop short of a reachable pose: a
        YuMi pose 50 deg from the natural one in joint 1 failed from the natural seed)."""
        ok, q, status = self.inverse_kinematics(target, q_guess_rad, arm_angle_rad=arm_angle_rad)
        if ok:
            return ok, q, status
        for seed in self._ik_seeds():
            ok_k, q_k, status_k = self.inverse_kinematics(target, seed, arm_angle_rad=arm_angle_rad)
            if ok_k:
                return ok_k, q_k, status_k
        return ok, q, status

    def parameters(
        self, weights: Mapping[str, float], start: TcpTarget, end: TcpTarget
    ) -> FloatArray:
        """The NLP's parameter vector: alpha_i / scale_i per term, then the two end poses."""
        scales = weights_dict(self.config.scales)
        a_eff = np.array([weights[name] / scales[name] for name in COST_TERMS])
        r0 = np.eye(3) if start.rotation is None else np.asarray(start.rotation)
        r1 = np.eye(3) if end.rotation is None else np.asarray(end.rotation)
        return np.concatenate(
            [a_eff, start.position_m, r0.ravel(order="F"), end.position_m, r1.ravel(order="F")]
        )

    def solve(
        self,
        start: TcpTarget,
        end: TcpTarget,
        weights: CostWeights | Mapping[str, float] | None = None,
        *,
        q_start_guess_rad: npt.ArrayLike | None = None,
        q_end_guess_rad: npt.ArrayLike | None = None,
        initial: OcpResult | None = None,
        duration_guess_s: float | None = None,
        path_guess: tuple[npt.ArrayLike, npt.ArrayLike] | None = None,
    ) -> OcpResult:
        """Solve the point-to-point problem; never raises on a failed solve.

        A cold start (no ``initial``) that IPOPT does not solve cleanly (not
        ``Solve_Succeeded``, nor stopped by an iteration or time budget) is retried from
        other initial durations (:data:`_RETRY_DURATION_FACTORS` times the guess) until one
        is, and the converged attempt of least objective is returned (``solve_time_s`` and
        ``iterations`` over all attempts). The minimum-jerk initial guess is a poor start at
        some durations: a YuMi reach whose optimum is T = 0.777 s failed
        (``Error_In_Step_Computation``, or an "acceptable" T = 1.96 s) from every guess in
        0.77-0.78 s and solved from 0.75 or 0.8 s.

        Parameters
        ----------
        start, end : TcpTarget
            Boundary TCP poses, base frame.
        weights : CostWeights or mapping, optional
            alpha_i per term (default: the config's); nonzero only for terms the problem was
            prepared with.
        q_start_guess_rad, q_end_guess_rad : array_like of shape (n_joints,), optional
            Seeds of the inverse kinematics giving the initial guess's end configurations
            (default: the model's natural pose); with exactly reaching values, IK is skipped.
        initial : OcpResult, optional
            Warm start from a previous solution with the same knots: primal and dual values
            (IPOPT's warm-start mode) when the problem structure is the same, else the knots
            only (the energy slacks restart when the formulations differ).
        duration_guess_s : float, optional
            Initial guess of T (default ``config.t_guess_s``).
        path_guess : (s, q_rad) of shapes (m,) and (m, n_joints), optional
            A cold start's initial joint path instead of the minimum-jerk one between the end
            configurations: ``q_rad[i]`` at progress ``s[i]`` (0 to 1, increasing), e.g. the
            inverse kinematics along a reference motion; its first and last rows must reach
            ``start`` and ``end`` (they are the end configurations, without IK).

        Returns
        -------
        result : OcpResult
        """
        ends: list[FloatArray] = []  # the IK end configurations, found once for all attempts
        path = None
        if path_guess is not None:
            path_s = np.asarray(path_guess[0], dtype=np.float64)
            path_q = np.asarray(path_guess[1], dtype=np.float64)
            if path_q.shape != (path_s.size, self.functions.n_joints) or path_s.size < 2:
                raise ValueError(
                    f"path_guess: expected s (m,) and q (m, {self.functions.n_joints}), got "
                    f"{path_s.shape} and {path_q.shape}"
                )
            path = (path_s, path_q)
            ends.extend([path_q[0], path_q[-1]])

        def solve_once(
            duration_guess_s: float | None, initial: OcpResult | None = None
        ) -> OcpResult:
            return self._solve_once(
                start,
                end,
                weights,
                q_start_guess_rad=q_start_guess_rad,
                q_end_guess_rad=q_end_guess_rad,
                initial=initial,
                duration_guess_s=duration_guess_s,
                ends=ends,
                path=path,
            )

        first = solve_once(duration_guess_s, initial)
        if (
            initial is not None
            or first.message in _NO_RETRY_STATUSES
            or first.iterations == 0  # an unreachable pose
        ):
            return first
        t0 = self.config.t_guess_s if duration_guess_s is None else float(duration_guess_s)
        attempts = [first]
        for factor in _RETRY_DURATION_FACTORS:
            attempts.append(solve_once(t0 * factor))
            if attempts[-1].message == "Solve_Succeeded":
                break
        converged = [r for r in attempts if r.converged]
        best = min(converged, key=lambda r: r.objective) if converged else first
        return replace(
            best,
            solve_time_s=sum(r.solve_time_s for r in attempts),
            iterations=sum(r.iterations for r in attempts),
        )

    def _solve_once(
        self,
        start: TcpTarget,
        end: TcpTarget,
        weights: CostWeights | Mapping[str, float] | None,
        *,
        q_start_guess_rad: npt.ArrayLike | None,
        q_end_guess_rad: npt.ArrayLike | None,
        initial: OcpResult | None = None,
        duration_guess_s: float | None,
        ends: list[FloatArray],
        path: tuple[FloatArray, FloatArray] | None = None,
    ) -> OcpResult:
        """One IPOPT solve of :meth:`solve` (its parameters), from one initial guess.
        ``ends``: the IK end configurations of a cold start; filled here when empty."""
        alpha = weights_dict(self.config.weights if weights is None else weights)
        extra = [name for name, value in alpha.items() if value > 0.0 and name not in self.terms]
        if extra:
            raise ValueError(
                f"weights: terms {extra} are nonzero but the problem was prepared with "
                f"{list(self.terms)}; prepare it with those terms"
            )
        scales = weights_dict(self.config.scales)
        fns = self.functions
        tic = time.perf_counter()
        st = self._structure(start.rotation is not None, end.rotation is not None)
        n_z = st.rows * st.k
        duals: dict[str, FloatArray] = {}
        if initial is not None and initial.primal.shape == (st.n_w,):
            w0 = np.array(initial.primal)
            if initial.dual_x.shape == (st.n_w,) and initial.dual_g.shape == st.lbg.shape:
                duals = {"lam_x0": np.array(initial.dual_x), "lam_g0": np.array(initial.dual_g)}
        elif initial is not None and initial.primal.size >= n_z:
            # same knots, other energy formulation: keep the knots, restart the slacks
            w0 = st.with_slacks(np.array(initial.primal[:n_z]))
        else:
            seed = fns.natural_q_rad
            targets = (("start", start, q_start_guess_rad), ("end", end, q_end_guess_rad))
            for label, target, guess in targets if not ends else ():
                ok, q_ik, status = self.reach(target, seed if guess is None else guess)
                if not ok:
                    ends.clear()
                    return _failed(
                        f"{label} pose unreachable: inverse kinematics failed ({status}) for "
                        f"position {np.round(target.position_m, 4).tolist()} m",
                        fns.n_joints,
                        alpha,
                        time.perf_counter() - tic,
                    )
                ends.append(q_ik)
            t0 = self.config.t_guess_s if duration_guess_s is None else duration_guess_s
            if path is None:
                q, qd, _ = _min_jerk(ends[0], ends[1], t0, st.k)
            else:
                q, qd = _along_path(path[0], path[1], t0, st.k)
            u = np.diff(qd, axis=0) / (t0 / (st.k - 1))
            w0 = st.pack(t0, q, qd, u)
        p = self.parameters(alpha, start, end)
        solver = st.warm_solver() if duals else st.solver
        try:
            sol = solver(x0=w0, p=p, lbx=st.lbx, ubx=st.ubx, lbg=st.lbg, ubg=st.ubg, **duals)
        except RuntimeError as exc:  # evaluation errors inside casadi
            return _failed(f"solver error: {exc}", fns.n_joints, alpha, time.perf_counter() - tic)
        elapsed = time.perf_counter() - tic
        stats = solver.stats()
        w = np.array(sol["x"]).ravel()
        duration, q, qd, u = st.unpack(w)
        values = np.array(st.terms_fn(st.knots(w))).ravel()
        terms = dict(zip(COST_TERMS, values.tolist(), strict=True))
        weighted = {
            name: alpha[name] / scales[name] * terms[name] if alpha[name] > 0 else 0.0
            for name in COST_TERMS
        }
        total = sum(weighted.values())
        contributions = {name: weighted[name] / total for name in COST_TERMS}
        tcp_map = fns.tcp_pose.map(st.k)
        p_all, r_all = tcp_map(q.T)
        positions = np.array(p_all).T
        rotations = np.array(r_all).reshape(3, st.k, 3).transpose(1, 0, 2)
        start_rad = end_rad = 0.0
        if start.rotation is not None:
            start_rad = _rotation_angle(rotations[0], np.asarray(start.rotation))
        if end.rotation is not None:
            end_rad = _rotation_angle(rotations[-1], np.asarray(end.rotation))
        return OcpResult(
            converged=bool(stats["success"]),
            message=str(stats["return_status"]),
            iterations=int(stats["iter_count"]),
            solve_time_s=elapsed,
            duration_s=duration,
            t_s=np.linspace(0.0, duration, st.k),
            q_rad=q,
            qd_rad_s=qd,
            qdd_rad_s2=u,
            tcp_positions_m=positions,
            tcp_rotations=rotations,
            terms=terms,
            contributions=contributions,
            weights=alpha,
            objective=float(sol["f"]),
            start_error_m=float(np.linalg.norm(positions[0] - start.position_m)),
            end_error_m=float(np.linalg.norm(positions[-1] - end.position_m)),
            start_error_rad=start_rad,
            end_error_rad=end_rad,
            primal=w,
            dual_x=np.array(sol["lam_x"]).ravel(),
            dual_g=np.array(sol["lam_g"]).ravel(),
        )


def prepare_ocp(
    functions: ArmFunctions,
    *,
    config: IocConfig | None = None,
    terms: tuple[str, ...] | None = None,
) -> PointToPointOcp:
    """Build the point-to-point OCP of one arm.

    Parameters
    ----------
    functions : ArmFunctions
        From :func:`arm_functions`.
    config : IocConfig, optional
        Knots, energy formulation, IPOPT settings, time bounds, default weights and scales.
    terms : tuple of str, optional
        Cost terms to build (default: those with a nonzero weight in ``config.weights``);
        ``time`` is always included. Terms left out cost nothing per iteration.

    Returns
    -------
    ocp : PointToPointOcp
    """
    config = IocConfig() if config is None else config
    if terms is None:
        alpha = weights_dict(config.weights)
        terms = tuple(name for name in COST_TERMS if alpha[name] > 0.0)
    unknown = sorted(set(terms) - set(COST_TERMS))
    if unknown:
        raise ValueError(f"terms: unknown {unknown}; terms: {', '.join(COST_TERMS)}")
    ordered = tuple(name for name in COST_TERMS if name in terms or name == "time")
    return PointToPointOcp(functions, config, ordered)
