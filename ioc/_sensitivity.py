"""Exact derivatives of the bilevel loss with respect to the log cost weights.

The lower level's solution w*(alpha) is a smooth function of the weights wherever its active
set does not change. Differentiating its KKT conditions (casadi's convention L = f + lam^T g)

    grad_w f(w*, alpha) + J(w*)^T lam* + (active bounds) = 0,    g(w*) = 0,

gives one sparse linear system per weight (Fiacco 1976; the NLP sensitivities that sIPOPT and
casadi's own ``nlpsol`` derivatives compute):

    [ H_FF   J_F^T  ] [ dw_F ]     [ d grad_F f / d log alpha_i ]
    [ J_F    -delta ] [ dlam ] = - [ 0                          ]

over the variables F not held at a bound, with H the Hessian of the Lagrangian and J the
constraint Jacobian at the solution (the same exact functions IPOPT used). The objective is linear
in each alpha_i, so its right-hand side is alpha_i times the objective gradient with only term i
switched on. The loss's residuals (:mod:`._bilevel`: TCP path in mm and arm angle in degrees on
normalised time, duration) are casadi expressions of the knots, so their Jacobian with respect
to w is exact too; the chain rule gives the residuals' Jacobian with respect to the log weights
at the cost of one sparse factorisation per reference, next to the inner solve itself.

References
----------
Fiacco, A. V. (1976). Sensitivity analysis for nonlinear programming using penalty methods.
Mathematical Programming 10, 287-311.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import numpy.typing as npt
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..configs import IocConfig
from ._features import COST_TERMS
from ._ocp import OcpResult, PointToPointOcp, TcpTarget

__all__ = ["log_weight_jacobian", "residual_function", "weight_sensitivity"]

FloatArray = npt.NDArray[np.float64]

#: Regularisation of the KKT system's dual block (see weight_sensitivity).
_DUAL_REGULARISATION = 1e-10


def _full_symmetric(triu: sp.spmatrix) -> sp.csc_matrix:
    triu = sp.csc_matrix(triu)
    return sp.csc_matrix(triu + sp.triu(triu, k=1).T)


def weight_sensitivity(
    ocp: PointToPointOcp,
    result: OcpResult,
    start: TcpTarget,
    end: TcpTarget,
    terms: tuple[str, ...],
) -> FloatArray:
    """dw* / dlog(alpha_i) of a converged solution, for the named terms.

    Parameters
    ----------
    ocp : PointToPointOcp
        The problem ``result`` was solved from.
    result : OcpResult
        A converged solve (its primal and dual values are used).
    start, end : TcpTarget
        The poses it was solved for.
    terms : tuple of str
        Terms of :data:`COST_TERMS` with alpha_i > 0.

    Returns
    -------
    ndarray of shape (n_w, len(terms))
        Columns in the order of ``terms``; zero rows for variables held at a bound.

    Raises
    ------
    np.linalg.LinAlgError
        The KKT matrix is singular (no strict local minimum, or degenerate constraints).
    """
    st = ocp._structure(start.rotation is not None, end.rotation is not None)  # noqa: SLF001
    w = np.asarray(result.primal)
    lam_g, lam_x = np.asarray(result.dual_g), np.asarray(result.dual_x)
    p = ocp.parameters(result.weights, start, end)
    solver = st.solver
    hess = _full_symmetric(solver.get_function("nlp_hess_l")(w, p, 1.0, lam_g).tocsc())
    g_out, jac_out = solver.get_function("nlp_jac_g")(w, p)
    g_val = np.asarray(g_out).ravel()
    jac = sp.csc_matrix(jac_out.tocsc())
    grad_f = solver.get_function("nlp_grad_f")
    # active bounds: the multiplier exceeds the distance to the bound (interior-point
    # complementarity lam * gap ~ mu: active ones have lam >> gap, inactive ones gap >> lam)
    gap = np.minimum(w - st.lbx, st.ubx - w)
    held = (st.lbx == st.ubx) | (np.abs(lam_x) > gap)
    free = np.flatnonzero(~held)
    g_gap = np.minimum(np.abs(g_val - st.lbg), np.abs(st.ubg - g_val))
    active = np.flatnonzero((st.lbg == st.ubg) | (np.abs(lam_g) > g_gap))
    j_f = jac[active][:, free]
    # The active constraints can be redundant: with the energy's slack split, a joint at rest
    # over several intervals has both slacks at zero at every sample, so "joint power = 0"
    # holds there twice over with the integration defects. A tiny regularisation of the dual
    # block (as IPOPT's delta_c) makes the system nonsingular without changing the primal
    # solution of the consistent system (measured: the residuals' Jacobian equal to that of
    # a null-space solve to 1e-6 relative; both 3e-4 from central differences of solves).
    n_free, n_act = free.size, active.size
    kkt = sp.bmat(
        [[hess[free][:, free], j_f.T], [j_f, -_DUAL_REGULARISATION * sp.eye(n_act)]],
        format="csc",
    )
    n_alpha = len(COST_TERMS)
    rhs = np.zeros((n_free + n_act, len(terms)))
    for col, name in enumerate(terms):
        p_i = p.copy()
        p_i[:n_alpha] = 0.0
        i = COST_TERMS.index(name)
        p_i[i] = p[i]  # alpha_i / scale_i: d/dlog(alpha_i) of an objective linear in alpha_i
        rhs[:n_free, col] = -np.asarray(grad_f(w, p_i)[1]).ravel()[free]
    try:
        lu = spla.splu(kkt)
    except RuntimeError as exc:  # "Factor is exactly singular"
        raise np.linalg.LinAlgError(f"KKT matrix of the inner solution: {exc}") from exc
    dx = lu.solve(rhs)
    out = np.zeros((w.size, len(terms)))
    out[free] = dx[:n_free]
    return out


def residual_function(
    ocp: PointToPointOcp,
    start: TcpTarget,
    end: TcpTarget,
    s: npt.ArrayLike,
    tcp_positions_m: npt.ArrayLike,
    arm_angle_rad: npt.ArrayLike,
    duration_s: float,
    config: IocConfig,
) -> ca.Function:
    """The loss's residuals of one reference as a casadi function of the NLP's variables.

    w -> (r, dr/dw), r = [sqrt(c_path / m) (p(s) - p_ref) in mm, sqrt(c_angle / m_psi) times the
    wrapped arm-angle error in degrees at the m_psi samples where the reference has one,
    sqrt(c_duration) (T - T_ref)]: the residuals of :mod:`._bilevel` with a fixed layout (a model
    arm angle that is undefined, elbow straight, is not dropped here).
    """
    st = ocp._structure(start.rotation is not None, end.rotation is not None)  # noqa: SLF001
    fns = ocp.functions
    n, k, rows = st.n, st.k, st.rows
    s_arr = np.clip(np.asarray(s, dtype=np.float64), 0.0, 1.0)
    ref_p = np.asarray(tcp_positions_m, dtype=np.float64)
    ref_psi = np.asarray(arm_angle_rad, dtype=np.float64)
    w = ca.MX.sym("w", st.n_w)
    z = ca.reshape(w[: rows * k], rows, k)
    h = z[0, 0]
    n_int = k - 1
    j = np.minimum((s_arr * n_int).astype(int), n_int - 1)
    frac = s_arr * n_int - j
    tau = ca.repmat(ca.DM(frac).T, n, 1) * h  # (n, m)
    q0, qd0, u0 = z[1 : n + 1, j], z[n + 1 : 2 * n + 1, j], z[2 * n + 1 :, j]
    q = q0 + tau * qd0 + 0.5 * tau * tau * u0
    m = s_arr.size
    p_all, _ = fns.tcp_pose.map(m)(q)
    joints = fns.joint_positions.map(m)(q)  # (3, m * n_points)
    n_pts = joints.shape[1] // m
    i_s, i_e, i_w = fns.arm_angle_joints
    shoulder = joints[:, [c * n_pts + i_s for c in range(m)]]
    elbow = joints[:, [c * n_pts + i_e for c in range(m)]]
    wrist = joints[:, [c * n_pts + i_w for c in range(m)]]
    axis = wrist - shoulder
    axis = axis / ca.repmat(ca.sqrt(ca.sum1(axis * axis)), 3, 1)
    e = elbow - shoulder
    perp = e - axis * ca.repmat(ca.sum1(e * axis), 3, 1)
    ref_axis = np.asarray(fns.arm_angle_reference, dtype=np.float64)
    ref = ca.repmat(ca.DM(ref_axis / np.linalg.norm(ref_axis)), 1, m)
    psi = ca.atan2(ca.sum1(axis * ca.cross(ref, perp)), ca.sum1(ref * perp))  # (1, m)
    known = np.flatnonzero(np.isfinite(ref_psi))
    parts = [np.sqrt(config.loss_path_weight / m) * 1e3 * ca.vec(p_all - ca.DM(ref_p).T)]
    if known.size:
        d = psi[known] - ca.DM(ref_psi[known]).T
        wrapped = ca.atan2(ca.sin(d), ca.cos(d)) * (180.0 / np.pi)
        parts.append(np.sqrt(config.loss_arm_angle_weight / known.size) * ca.vec(wrapped))
    parts.append(np.sqrt(config.loss_duration_weight) * (h * n_int - duration_s))
    r = ca.vertcat(*parts)
    return ca.Function("loss_residuals", [w], [r, ca.jacobian(r, w)], ["w"], ["r", "J"])


def log_weight_jacobian(
    ocp: PointToPointOcp,
    result: OcpResult,
    start: TcpTarget,
    end: TcpTarget,
    residuals: ca.Function,
    names: tuple[str, ...],
) -> tuple[FloatArray, FloatArray]:
    """Residuals and their Jacobian with respect to log(alpha_i), i in ``names``."""
    r, dr_dw = residuals(result.primal)
    dw = weight_sensitivity(ocp, result, start, end, names)
    return np.asarray(r).ravel(), np.asarray(dr_dw.tocsc() @ dw)
