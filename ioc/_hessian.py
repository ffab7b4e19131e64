"""Exact derivatives of the OCP for IPOPT, assembled from per-sample derivatives.

IPOPT's Hessian of the Lagrangian (:func:`lagrangian_hessian`), constraint Jacobian
(:func:`constraint_jacobian`) and objective gradient (:func:`objective_gradient`).

casadi's own Hessian of the mapped interval function (forward over reverse through the MX map)
cost about 30 ms per IPOPT iteration at 20 intervals, two thirds of a solve. Almost all of it is
the dynamics at the quadrature samples, a scalar function Phi of 22 numbers per sample: the
sample's joint angles, speeds and acceleration (q, qd, u) and the interval length h,

    Phi = h * (c_a |a_tcp|^2 + c_k ke + c_e sum x tanh(x / mu)) + lam^T x,    x = qd * tau,

whose coefficients c carry the cost weight, quadrature weight and IPOPT's objective factor
sigma, and lam the multipliers of the slack equalities. Its gradient G and Hessian H come from
one small SX function evaluated for all samples at once (one ``map``). The interval's Hessian is
then the exact second-order chain rule through the polynomial map v -> (q_s, qd_s, u_s, h) from
the knot variables v = (h, q, qd, u): the Hessian with respect to v of

    Q(v) = G^T (y(v) - y(v0)) + 1/2 (y(v) - y(v0))^T H (y(v) - y(v0))    at v = v0,

plus the cheap remaining terms of the interval (time, angle acceleration, the bilinear h * slack
energy, the integration defects), built by casadi in SX. Jerk and end-pose constraints are
added by casadi's own SX Hessian. The result is the same matrix as casadi's (a test checks it to
1e-9) with the block structure explicit: one dense 22 x 22 block per knot, and a h-slack column.
The gradient and the slack rows of the Jacobian (the joint powers) use the same chain rule with
per-sample first derivatives. With ``config.casadi_compile`` (the default) the per-sample
functions run as compiled C (:mod:`._compiled`): per 20-interval YuMi iteration the Hessian
takes about 2.3 ms at gcc -O0 and 1.3 ms at -O1 instead of 9.3 ms in casadi's virtual machine
(casadi's MX Hessian: 30 ms).
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from ..configs import IocConfig
from ._casadi_model import ArmFunctions
from ._compiled import compiled_if_configured
from ._features import COST_TERMS, gauss_legendre

__all__ = ["constraint_jacobian", "lagrangian_hessian", "objective_gradient"]

#: Common subexpression elimination of the per-sample SX graphs: 7 % fewer instructions, and
#: C that ``gcc -O1`` turns into 2.5x faster code (0.7 ms against 1.7 ms per 40 samples).
_CSE = {"cse": True}


def _sample_function(
    fns: ArmFunctions, config: IocConfig, terms: tuple[str, ...], formulation: str
) -> ca.Function:
    """(y = [q, qd, u, h], c (3), lam (n)) -> (G (22), H (22, 22)) of Phi (module docstring)."""
    n = fns.n_joints
    y = ca.SX.sym("y", 3 * n + 1)
    c = ca.SX.sym("c", 3)
    lam = ca.SX.sym("lam", n)
    q, qd, u, h = y[:n], y[n : 2 * n], y[2 * n : 3 * n], y[3 * n]
    a_part: Any = 0
    b_part: Any = 0
    a_s: ca.SX | None
    ke: ca.SX | None
    if "energy" in terms:
        a_s, tau, ke = fns.knot_terms(q, qd, u)
        x = qd * tau
        if formulation == "tanh":
            a_part = a_part + c[2] * ca.sum1(x * ca.tanh(x / config.tanh_mu))
        else:
            b_part = ca.dot(lam, x)
    else:
        a_s = fns.tcp_acceleration(q, qd, u) if "hand_acceleration" in terms else None
        ke = fns.kinetic_energy(q, qd) if "geodesic" in terms else None
    if "hand_acceleration" in terms:
        assert a_s is not None
        a_part = a_part + c[0] * ca.dot(a_s, a_s)
    if "geodesic" in terms:
        assert ke is not None
        a_part = a_part + c[1] * ke
    phi = h * a_part + b_part
    hess, grad = ca.hessian(phi, y)
    return ca.Function(
        "ocp_sample_derivatives",
        [y, c, lam],
        [grad, hess],
        ["y", "c", "lam"],
        ["G", "H"],
        _CSE,
    )


def _sample_points(v: Any, n: int, nodes: np.ndarray) -> list[Any]:
    """y = [q_s, qd_s, u_s, h] at the quadrature samples of an interval, from v = (h, q, qd, u)."""
    h, q0, qd0, u0 = v[0], v[1 : n + 1], v[n + 1 : 2 * n + 1], v[2 * n + 1 : 3 * n + 1]
    out = []
    for tau in nodes:
        dt = h * tau
        out.append(ca.vertcat(q0 + dt * qd0 + 0.5 * dt**2 * u0, qd0 + dt * u0, u0, h))
    return out


def _interval_chain(
    n: int, config: IocConfig, terms: tuple[str, ...], formulation: str, n_s: int
) -> ca.Function:
    """Hessian of one interval's Lagrangian in (v, s) given the samples' G and H."""
    nodes, gl_w = gauss_legendre(config.quadrature_points)
    m = len(nodes)
    rows = 3 * n + 1
    v, v0 = ca.SX.sym("v", rows), ca.SX.sym("v0", rows)
    s = ca.SX.sym("s", n_s)
    alpha = ca.SX.sym("alpha", len(COST_TERMS))
    sigma = ca.SX.sym("sigma")
    lam_d = ca.SX.sym("lam_d", 2 * n)
    g_in = ca.SX.sym("G", rows, m)
    h_in = ca.SX.sym("H", rows, rows * m)
    y, y0 = _sample_points(v, n, nodes), _sample_points(v0, n, nodes)
    total: Any = 0
    for j in range(m):
        d = y[j] - y0[j]
        hj = h_in[:, j * rows : (j + 1) * rows]
        total = total + ca.dot(g_in[:, j], d) + 0.5 * ca.dot(d, ca.mtimes(hj, d))
    h, qd0, u0 = v[0], v[n + 1 : 2 * n + 1], v[2 * n + 1 :]
    rest: Any = 0
    if "angle_acceleration" in terms:
        rest = rest + alpha[COST_TERMS.index("angle_acceleration")] * h * ca.dot(u0, u0)
    if n_s:
        n_p = n_s // 2
        ws = ca.vertcat(*[ca.DM.ones(n) * w for w in gl_w])
        rest = rest + alpha[COST_TERMS.index("energy")] * h * ca.dot(ws, s[:n_p] + s[n_p:])
    # defects q1 - q - h qd - h^2/2 u, qd1 - qd - h u (z1 enters linearly)
    defects = ca.vertcat(-h * qd0 - 0.5 * h**2 * u0, -h * u0)
    lag = sigma * rest + ca.dot(lam_d, defects) + total
    hess = ca.hessian(lag, ca.vertcat(v, s))[0]
    h_vv = ca.substitute(ca.triu(hess[:rows, :rows]), v0, v)
    h_vs = ca.substitute(hess[:rows, rows:], v0, v)
    return ca.Function(
        "ocp_interval_hessian",
        [v, s, alpha, sigma, lam_d, g_in, h_in],
        [h_vv, h_vs],
        ["v", "s", "alpha", "sigma", "lam_d", "G", "H"],
        ["H_vv", "H_vs"],
    )


def lagrangian_hessian(
    fns: ArmFunctions,
    config: IocConfig,
    terms: tuple[str, ...],
    *,
    w: ca.MX,
    z: ca.MX,
    s_mat: ca.MX,
    params: ca.MX,
    alpha: ca.MX,
    n_g: int,
    g_defects: slice,
    g_slack: slice | None,
    extra_f: Any,
    extra_g: Any,
    g_extra: slice,
) -> ca.Function:
    """The ``hess_lag`` function for casadi's IPOPT interface: (x, p, lam_f, lam_g) -> triu H.

    Parameters
    ----------
    fns, config, terms
        As the OCP was built; ``config.energy_abs`` picks the formulation.
    w, z, s_mat, params, alpha : casadi.MX
        The NLP's decision vector, its knot matrix Z (1 + 3n, K) and slack matrix S, the
        parameter vector and its cost-weight part (symbols the NLP was built from).
    n_g : int
        Number of constraints.
    g_defects, g_slack : slice
        Rows of the integration defects (2n per interval) and slack equalities in g.
    extra_f, extra_g : casadi.MX
        Objective and constraint parts not covered by the intervals (jerk, end poses), which
        casadi differentiates itself; ``g_extra`` their rows in g.
    """
    n, k = fns.n_joints, config.n_knots
    rows = 3 * n + 1
    formulation = config.energy_abs
    nodes, gl_w = gauss_legendre(config.quadrature_points)
    m = len(nodes)
    n_s = s_mat.shape[0]
    sample = compiled_if_configured(_sample_function(fns, config, terms, formulation), config)
    chain = _interval_chain(n, config, terms, formulation, n_s)
    sigma = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", n_g)

    # samples of all intervals, column j * m + i for interval j, sample i
    vs = ca.MX.sym("v", rows)
    sample_points = ca.Function(
        "ocp_sample_points", [vs], [ca.horzcat(*_sample_points(vs, n, nodes))]
    )
    y_all = sample_points.map(k - 1)(z[:, :-1])  # (rows, m (K - 1))
    coef = []
    for name, factor in (("hand_acceleration", 1.0), ("geodesic", 2.0), ("energy", 1.0)):
        coef.append(alpha[COST_TERMS.index(name)] * factor)
    c_base = ca.vertcat(*coef) * sigma  # (3,)
    c_all = ca.kron(ca.DM(np.tile(gl_w, k - 1)).T, c_base)  # (3, m (K - 1))
    if g_slack is not None:
        lam_s = ca.reshape(lam_g[g_slack], n, m * (k - 1))
    else:
        lam_s = ca.MX.zeros(n, m * (k - 1))
    g_all, h_all = sample.map(m * (k - 1))(y_all, c_all, lam_s)
    lam_d = ca.reshape(lam_g[g_defects], 2 * n, k - 1)
    h_vv, h_vs = chain.map(k - 1)(z[:, :-1], s_mat, alpha, sigma, lam_d, g_all, h_all)
    h_zz = ca.diagcat(*ca.horzsplit(h_vv, rows), ca.MX(rows, rows))
    h_zs = None
    if n_s:
        h_zs = ca.vertcat(ca.diagcat(*ca.horzsplit(h_vs, n_s)), ca.MX(rows, n_s * (k - 1)))
    n_z = rows * k
    n_w = w.shape[0]
    top = ca.horzcat(h_zz, h_zs) if h_zs is not None else h_zz
    h_main = ca.vertcat(top, ca.MX(n_w - n_z, n_w)) if n_w > n_z else top
    lam_extra = lam_g[g_extra]
    lag_extra = sigma * extra_f + ca.dot(lam_extra, extra_g)
    h_extra = ca.triu(ca.hessian(lag_extra, w)[0])
    hess = ca.triu(h_main) + h_extra
    return ca.Function(
        "nlp_hess_l",
        [w, params, sigma, lam_g],
        [hess],
        ["x", "p", "lam_f", "lam_g"],
        ["triu_hess_gamma_x_x"],
    )


def _power_jacobian_function(fns: ArmFunctions) -> ca.Function:
    """(y = [q, qd, u, h]) -> d(qd * tau)/dy (n, 3n + 1) at one sample."""
    n = fns.n_joints
    y = ca.SX.sym("y", 3 * n + 1)
    _, tau, _ = fns.knot_terms(y[:n], y[n : 2 * n], y[2 * n : 3 * n])
    jac = ca.jacobian(y[n : 2 * n] * tau, y)
    return ca.Function("ocp_sample_power_jacobian", [y], [jac], ["y"], ["J"], _CSE)


def constraint_jacobian(
    fns: ArmFunctions,
    config: IocConfig,
    *,
    w: ca.MX,
    z: ca.MX,
    params: ca.MX,
    g: ca.MX,
    g_rows: list[tuple[str, Any]],
) -> ca.Function:
    """The ``jac_g`` function for casadi's IPOPT interface: (x, p) -> (g, jac_g_x).

    The slack equalities' rows (the joint powers at the samples) come from per-sample power
    Jacobians (compiled with ``config.casadi_compile``) and the chain rule through the
    knot-to-sample map; every other row is cheap and differentiated by casadi.

    Parameters
    ----------
    w, z, params, g : casadi.MX
        Decision vector, its knot matrix (1 + 3n, K), parameters, all constraints.
    g_rows : list of (kind, expression)
        The constraint blocks in the order of ``g``: kind ``"slack"`` for the slack equalities
        (given as the slack matrix S, (2 n_p, K - 1)), anything else an MX expression that casadi
        differentiates.
    """
    n, k = fns.n_joints, config.n_knots
    rows = 3 * n + 1
    nodes, _ = gauss_legendre(config.quadrature_points)
    m = len(nodes)
    power_jac = compiled_if_configured(_power_jacobian_function(fns), config)
    v = ca.SX.sym("v", rows)
    jy = ca.SX.sym("Jy", n, rows * m)
    lin = ca.vertcat(
        *[
            ca.mtimes(jy[:, i * rows : (i + 1) * rows], y_i)
            for i, y_i in enumerate(_sample_points(v, n, nodes))
        ]
    )
    chain = ca.Function("ocp_interval_power_jacobian", [v, jy], [ca.jacobian(lin, v)])
    vs = ca.MX.sym("v", rows)
    sample_points = ca.Function(
        "ocp_sample_points", [vs], [ca.horzcat(*_sample_points(vs, n, nodes))]
    )
    blocks = []
    for kind, expr in g_rows:
        if kind != "slack":
            blocks.append(ca.jacobian(expr, w))
            continue
        s_mat = expr
        n_s = s_mat.shape[0]
        n_p = n_s // 2
        y_all = sample_points.map(k - 1)(z[:, :-1])
        j_all = power_jac.map(m * (k - 1))(y_all)  # (n, rows m (K - 1))
        j_int = chain.map(k - 1)(z[:, :-1], j_all)  # (n_p, rows (K - 1))
        j_z = ca.horzcat(ca.diagcat(*ca.horzsplit(j_int, rows)), ca.MX(n_p * (k - 1), rows))
        eye = ca.DM.eye(n_p)
        j_s = ca.diagcat(*([ca.horzcat(-eye, eye)] * (k - 1)))
        blocks.append(ca.horzcat(j_z, ca.MX(j_s)))
    return ca.Function(
        "nlp_jac_g", [w, params], [g, ca.vertcat(*blocks)], ["x", "p"], ["g", "jac_g_x"]
    )


def _sample_gradient_function(
    fns: ArmFunctions, config: IocConfig, terms: tuple[str, ...], formulation: str
) -> ca.Function:
    """(y = [q, qd, u, h], c (3)) -> gradient of h A (module docstring) at one sample."""
    n = fns.n_joints
    y = ca.SX.sym("y", 3 * n + 1)
    c = ca.SX.sym("c", 3)
    q, qd, u, h = y[:n], y[n : 2 * n], y[2 * n : 3 * n], y[3 * n]
    a_part = ca.SX(0)
    if "energy" in terms and formulation == "tanh":
        _, tau, _ = fns.knot_terms(q, qd, u)
        x = qd * tau
        a_part = a_part + c[2] * ca.sum1(x * ca.tanh(x / config.tanh_mu))
    if "hand_acceleration" in terms:
        a_s = fns.tcp_acceleration(q, qd, u)
        a_part = a_part + c[0] * ca.dot(a_s, a_s)
    if "geodesic" in terms:
        a_part = a_part + c[1] * fns.kinetic_energy(q, qd)
    grad = ca.gradient(h * a_part, y)
    return ca.Function("ocp_sample_gradient", [y, c], [grad], ["y", "c"], ["G"], _CSE)


def objective_gradient(
    fns: ArmFunctions,
    config: IocConfig,
    terms: tuple[str, ...],
    *,
    w: ca.MX,
    z: ca.MX,
    s_mat: ca.MX,
    params: ca.MX,
    alpha: ca.MX,
    f: ca.MX,
    extra_f: Any,
) -> ca.Function:
    """The ``grad_f`` function for casadi's IPOPT interface: (x, p) -> (f, grad_f_x).

    Per-sample gradients of the dynamics terms (compiled with ``config.casadi_compile``), the
    chain rule through the knot-to-sample map, the cheap interval terms by casadi; ``extra_f``
    (the jerk) is differentiated by casadi.
    """
    n, k = fns.n_joints, config.n_knots
    rows = 3 * n + 1
    formulation = config.energy_abs
    nodes, gl_w = gauss_legendre(config.quadrature_points)
    m = len(nodes)
    n_s = s_mat.shape[0]
    sample = compiled_if_configured(
        _sample_gradient_function(fns, config, terms, formulation), config
    )
    v = ca.SX.sym("v", rows)
    s = ca.SX.sym("s", n_s)
    a_sx = ca.SX.sym("alpha", len(COST_TERMS))
    g_in = ca.SX.sym("G", rows, m)
    total: Any = 0
    for i, y_i in enumerate(_sample_points(v, n, nodes)):
        total = total + ca.dot(g_in[:, i], y_i)
    h, u0 = v[0], v[2 * n + 1 :]
    total = total + a_sx[COST_TERMS.index("time")] * h
    if "angle_acceleration" in terms:
        total = total + a_sx[COST_TERMS.index("angle_acceleration")] * h * ca.dot(u0, u0)
    if n_s:
        n_p = n_s // 2
        ws = ca.vertcat(*[ca.DM.ones(n) * wi for wi in gl_w])
        total = total + a_sx[COST_TERMS.index("energy")] * h * ca.dot(ws, s[:n_p] + s[n_p:])
    chain = ca.Function(
        "ocp_interval_gradient", [v, s, a_sx, g_in], [ca.gradient(total, ca.vertcat(v, s))]
    )
    vs = ca.MX.sym("v", rows)
    sample_points = ca.Function(
        "ocp_sample_points", [vs], [ca.horzcat(*_sample_points(vs, n, nodes))]
    )
    y_all = sample_points.map(k - 1)(z[:, :-1])
    coef = [alpha[COST_TERMS.index("hand_acceleration")], 2.0 * alpha[COST_TERMS.index("geodesic")]]
    coef.append(alpha[COST_TERMS.index("energy")])
    c_all = ca.kron(ca.DM(np.tile(gl_w, k - 1)).T, ca.vertcat(*coef))
    g_all = sample.map(m * (k - 1))(y_all, c_all)
    grads = chain.map(k - 1)(z[:, :-1], s_mat, alpha, g_all)  # (rows + n_s, K - 1)
    g_z = ca.vec(ca.horzcat(grads[:rows, :], ca.MX.zeros(rows, 1)))
    parts = [g_z] + ([ca.vec(grads[rows:, :])] if n_s else [])
    grad = ca.vertcat(*parts)
    if not (isinstance(extra_f, ca.MX) and extra_f.is_zero()):
        grad = grad + ca.gradient(extra_f, w)
    return ca.Function("nlp_grad_f", [w, params], [f, grad], ["x", "p"], ["f", "grad_f_x"])
