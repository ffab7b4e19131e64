"""The thesis's forward method, re-implemented with SciPy, as a baseline for speed and cost.

method.md, chapter 4: the thesis solved the point-to-point problem with Matlab ``fmincon`` (SQP)
and finite-difference gradients over direct multiple shooting integrated by ``ode45``, with the
joint accelerations given at five control nodes and interpolated by shape-preserving cubics. Here:
``scipy.optimize.minimize(method="SLSQP")`` with its finite-difference gradients, shooting
segments integrated by ``solve_ivp`` RK45, and a ``PchipInterpolator`` through five control
nodes on normalised time. The four segments between the five nodes are the shooting intervals;
the cost integral is an extra ODE state, the energy's |x| is the thesis's x tanh(x / mu).

Decision vector: T, q at node 0 (its speed is 0), (q, qd) at nodes 1 to 3, and the five control
nodes' accelerations. Constraints: start and end TCP pose (position and vex orientation error),
zero end speed, continuity of (q, qd) between segments; joint position and speed bounds at the
shooting nodes (the thesis's limits were also only imposed where they were evaluated).

Use :func:`dense_cost` to compare any trajectory's cost on one accurate footing.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.integrate import solve_ivp
from scipy.interpolate import PchipInterpolator
from scipy.optimize import minimize

from ._casadi_model import ArmFunctions
from ._features import COST_TERMS
from ._ocp import TcpTarget, _min_jerk, _rotation_angle

__all__ = ["ThesisResult", "dense_cost", "ocp_trajectory", "solve_thesis_method"]

FloatArray = npt.NDArray[np.float64]

N_NODES = 5
"""Control nodes of the thesis (and shooting nodes at the same normalised times)."""


@dataclass(frozen=True, slots=True)
class ThesisResult:
    """Outcome of :func:`solve_thesis_method`.

    Attributes
    ----------
    converged : bool
        SLSQP reported success.
    message : str
    iterations : int
        SLSQP iterations.
    simulations : int
        Full multiple-shooting simulations (each integrates all four segments).
    cpu_s : float
        Process CPU time of the whole solve, s.
    duration_s : float
    x : ndarray
        The decision vector.
    objective : float
        The NLP's cost at the solution (tanh energy, RK45 integral).
    trajectory : callable
        ``t_s (m,) -> (q (m, n), qd (m, n), qdd (m, n))`` of the solution, re-simulated.
    start_error_m, end_error_m, start_error_rad, end_error_rad, end_speed_rad_s : float
    """

    converged: bool
    message: str
    iterations: int
    simulations: int
    cpu_s: float
    duration_s: float
    x: FloatArray
    objective: float
    trajectory: Callable[[FloatArray], tuple[FloatArray, FloatArray, FloatArray]]
    start_error_m: float
    end_error_m: float
    start_error_rad: float
    end_error_rad: float
    end_speed_rad_s: float


class _Shooting:
    def __init__(
        self,
        fns: ArmFunctions,
        alpha: FloatArray,
        mu: float,
        rtol: float,
        atol: float,
    ) -> None:
        self.fns, self.alpha, self.mu = fns, alpha, mu
        self.rtol, self.atol = rtol, atol
        self.n = fns.n_joints
        self.s_nodes = np.linspace(0.0, 1.0, N_NODES)
        self.simulations = 0
        # objective and constraint finite differences step to the same points: share them
        self._cache: dict[bytes, tuple[list[FloatArray], float, list[Any]]] = {}
        self._knot = fns.knot_terms

    def split(self, x: FloatArray) -> tuple[float, list[FloatArray], FloatArray]:
        n = self.n
        duration = float(x[0])
        states = [np.concatenate([x[1 : 1 + n], np.zeros(n)])]
        off = 1 + n
        for _ in range(N_NODES - 2):
            states.append(np.asarray(x[off : off + 2 * n]))
            off += 2 * n
        u_nodes = np.asarray(x[off:]).reshape(N_NODES, n)
        return duration, states, u_nodes

    def integrand(self, q: FloatArray, qd: FloatArray, u: FloatArray) -> float:
        a_dm, tau, ke = self._knot(q, qd, u)
        a = np.asarray(a_dm).ravel()
        power = qd * np.asarray(tau).ravel()
        al = self.alpha
        value = float(al[0])
        value += al[1] * float(u @ u)
        value += al[3] * float(a @ a)
        value += al[4] * 2.0 * float(ke)
        value += al[5] * float(np.sum(power * np.tanh(power / self.mu)))
        return float(value)

    def rhs(self, duration: float, control: PchipInterpolator) -> Callable[[float, Any], Any]:
        n = self.n

        def f(s: float, y: FloatArray) -> FloatArray:
            q, qd = y[:n], y[n : 2 * n]
            u = control(s)
            out = np.empty(2 * n + 1)
            out[:n] = duration * qd
            out[n : 2 * n] = duration * u
            out[2 * n] = duration * self.integrand(q, qd, u)
            return out

        return f

    def simulate(
        self, x: FloatArray, *, dense: bool = False
    ) -> tuple[list[FloatArray], float, list[Any]]:
        """End states of the four segments, the cost integral, and dense outputs."""
        key = np.asarray(x).tobytes()
        if not dense and key in self._cache:
            return self._cache[key]
        self.simulations += 1
        duration, states, u_nodes = self.split(x)
        control = PchipInterpolator(self.s_nodes, u_nodes, axis=0)
        f = self.rhs(duration, control)
        ends, cost, sols = [], 0.0, []
        for j in range(N_NODES - 1):
            y0 = np.concatenate([states[j], [0.0]])
            sol = solve_ivp(
                f,
                (self.s_nodes[j], self.s_nodes[j + 1]),
                y0,
                method="RK45",
                rtol=self.rtol,
                atol=self.atol,
                dense_output=dense,
            )
            y_end = sol.y[:, -1]
            ends.append(y_end[: 2 * self.n])
            cost += float(y_end[-1])
            sols.append(sol)
        out = (ends, cost, sols)
        if not dense:
            if len(self._cache) > 4 * len(x):
                self._cache.clear()
            self._cache[key] = out
        return out


def _pose_error(fns: ArmFunctions, q: FloatArray, target: TcpTarget) -> FloatArray:
    p, r = fns.tcp_pose(q)
    err = [np.asarray(p).ravel() - target.position_m]
    if target.rotation is not None:
        a = np.asarray(r) @ np.asarray(target.rotation).T
        err.append(0.5 * np.array([a[2, 1] - a[1, 2], a[0, 2] - a[2, 0], a[1, 0] - a[0, 1]]))
    return np.concatenate(err)


def solve_thesis_method(
    functions: ArmFunctions,
    start: TcpTarget,
    end: TcpTarget,
    weights: Mapping[str, float],
    *,
    q_start_rad: npt.ArrayLike,
    q_end_rad: npt.ArrayLike,
    duration_guess_s: float = 1.0,
    t_bounds_s: tuple[float, float] = (0.05, 20.0),
    tanh_mu: float = 0.01,
    rtol: float = 1e-6,
    atol: float = 1e-8,
    fd_step: float = 1e-6,
    ftol: float = 1e-6,
    max_iter: int = 200,
) -> ThesisResult:
    """Solve the point-to-point problem the thesis's way (SLSQP, FD gradients, RK45 shooting).

    Parameters
    ----------
    functions : ArmFunctions
    start, end : TcpTarget
        Boundary poses, base frame.
    weights : mapping of str to float
        alpha_i over :data:`COST_TERMS` (already divided by any normalisation scale);
        ``angle_jerk`` is not supported (pchip accelerations have no smooth jerk integral).
    q_start_rad, q_end_rad : array_like of shape (n_joints,)
        End configurations of the initial guess (e.g. the IK solutions the OCP starts from);
        the guess between them is the same minimum-jerk interpolation.
    duration_guess_s : float
    rtol, atol : float
        RK45 tolerances. ode45's defaults (1e-3, 1e-6) make finite differences of step 1e-6 noise.
    fd_step : float
        SLSQP's finite-difference step ``eps``.
    ftol, max_iter : float, int
        SLSQP's stopping tolerance and iteration limit.

    Returns
    -------
    result : ThesisResult
    """
    if weights.get("angle_jerk", 0.0) > 0.0:
        raise ValueError("weights: angle_jerk is not supported by the thesis-method baseline")
    tic = time.process_time()
    fns = functions
    n = fns.n_joints
    alpha = np.array([float(weights.get(name, 0.0)) for name in COST_TERMS])
    shoot = _Shooting(fns, alpha, tanh_mu, rtol, atol)
    q0 = np.asarray(q_start_rad, dtype=np.float64)
    q1 = np.asarray(q_end_rad, dtype=np.float64)
    q, qd, qdd = _min_jerk(q0, q1, duration_guess_s, N_NODES)
    x0 = [np.array([duration_guess_s]), q[0]]
    for j in range(1, N_NODES - 1):
        x0.append(np.concatenate([q[j], qd[j]]))
    x0.append(qdd.ravel())
    x_init = np.concatenate(x0)
    vmax = fns.velocity_limit_rad_s
    bounds = [t_bounds_s] + list(zip(fns.lower_rad, fns.upper_rad, strict=True))
    for _ in range(N_NODES - 2):
        bounds += list(zip(fns.lower_rad, fns.upper_rad, strict=True))
        bounds += list(zip(-vmax, vmax, strict=True))
    bounds += [(None, None)] * (N_NODES * n)

    def objective(x: FloatArray) -> float:
        return shoot.simulate(x)[1]

    def constraints(x: FloatArray) -> FloatArray:
        ends, _, _ = shoot.simulate(x)
        _, states, _ = shoot.split(x)
        g = [_pose_error(fns, states[0][:n], start)]
        for j in range(N_NODES - 2):
            g.append(ends[j] - states[j + 1])
        g.append(_pose_error(fns, ends[-1][:n], end))
        g.append(ends[-1][n:])
        return np.concatenate(g)

    sol = minimize(
        objective,
        x_init,
        method="SLSQP",
        bounds=bounds,
        constraints=[{"type": "eq", "fun": constraints}],
        options={"maxiter": max_iter, "ftol": ftol, "eps": fd_step},
    )
    x = np.asarray(sol.x)
    ends, cost, _ = shoot.simulate(x)
    _, _, sols = shoot.simulate(x, dense=True)
    cpu = time.process_time() - tic
    duration, states, u_nodes = shoot.split(x)
    control = PchipInterpolator(shoot.s_nodes, u_nodes, axis=0)

    def trajectory(t_s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        s = np.clip(np.asarray(t_s, dtype=np.float64) / duration, 0.0, 1.0)
        seg = np.minimum((s * (N_NODES - 1)).astype(int), N_NODES - 2)
        y = np.stack([sols[j].sol(si) for j, si in zip(seg, s, strict=True)])
        return y[:, :n], y[:, n : 2 * n], control(s)

    def angle(q_end: FloatArray, target: TcpTarget) -> float:
        if target.rotation is None:
            return 0.0
        _, r = fns.tcp_pose(q_end)
        return _rotation_angle(np.asarray(r), np.asarray(target.rotation))

    p_start = np.asarray(fns.tcp_pose(states[0][:n])[0]).ravel()
    p_end = np.asarray(fns.tcp_pose(ends[-1][:n])[0]).ravel()
    return ThesisResult(
        converged=bool(sol.success),
        message=str(sol.message),
        iterations=int(sol.nit),
        simulations=shoot.simulations,
        cpu_s=cpu,
        duration_s=duration,
        x=x,
        objective=float(cost),
        trajectory=trajectory,
        start_error_m=float(np.linalg.norm(p_start - start.position_m)),
        end_error_m=float(np.linalg.norm(p_end - end.position_m)),
        start_error_rad=angle(states[0][:n], start),
        end_error_rad=angle(ends[-1][:n], end),
        end_speed_rad_s=float(np.max(np.abs(ends[-1][n:]))),
    )


def dense_cost(
    functions: ArmFunctions,
    trajectory: Callable[[FloatArray], tuple[FloatArray, FloatArray, FloatArray]],
    duration_s: float,
    weights: Mapping[str, float],
    *,
    breaks: int = 20,
    per_break: int = 10,
    points: int = 3,
) -> float:
    """The cost sum_i alpha_i U_i of a trajectory by dense Gauss-Legendre quadrature, exact |x|.

    ``trajectory(t_s) -> (q, qd, qdd)`` (each (m, n_joints)); the time axis is split into
    ``breaks * per_break`` equal pieces (align ``breaks`` with a piecewise trajectory's knots)
    with ``points`` Gauss-Legendre samples each. The angle jerk is not evaluated.
    """
    if weights.get("angle_jerk", 0.0) > 0.0:
        raise ValueError("weights: dense_cost does not evaluate the angle jerk")
    x, w = np.polynomial.legendre.leggauss(points)
    pieces = breaks * per_break
    h = duration_s / pieces
    # nodes strictly inside each piece, so a piecewise trajectory is sampled on one side
    t = (np.arange(pieces)[:, None] + 0.5 * (x[None, :] + 1.0)) * h
    wt = np.tile(0.5 * w * h, pieces)
    q, qd, u = trajectory(t.ravel())
    m = len(wt)
    a_dm, tau_dm, ke_dm = functions.knot_terms.map(m)(q.T, qd.T, u.T)
    a, tau, ke = np.asarray(a_dm), np.asarray(tau_dm), np.asarray(ke_dm).ravel()
    integrands = {
        "time": np.ones(m),
        "angle_acceleration": np.sum(u * u, axis=1),
        "hand_acceleration": np.sum(a * a, axis=0),
        "geodesic": 2.0 * ke,
        "energy": np.sum(np.abs(qd.T * tau), axis=0),
    }
    return float(sum(weights.get(k, 0.0) * float(np.sum(wt * v)) for k, v in integrands.items()))


def ocp_trajectory(
    result: Any,
) -> Callable[[FloatArray], tuple[FloatArray, FloatArray, FloatArray]]:
    """``t_s -> (q, qd, qdd)`` of an :class:`OcpResult` (piecewise-quadratic joint angles)."""
    n_int = len(result.t_s) - 1
    h = result.duration_s / n_int

    def trajectory(t_s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        t = np.clip(np.asarray(t_s, dtype=np.float64), 0.0, result.duration_s)
        j = np.minimum((t / h).astype(int), n_int - 1)
        tau = (t - j * h)[:, None]
        u = result.qdd_rad_s2[j]
        qd = result.qd_rad_s[j] + tau * u
        q = result.q_rad[j] + tau * result.qd_rad_s[j] + 0.5 * tau**2 * u
        return q, qd, u

    return trajectory
