"""The structured Hessian and constraint Jacobian of the OCP equal casadi's own, entry by entry."""

from __future__ import annotations

from typing import Literal

import casadi as ca
import numpy as np
import pytest
from armcap.configs import IocConfig
from armcap.ioc import COST_TERMS, arm_model_functions, prepare_ocp


@pytest.mark.parametrize(
    ("model", "energy_abs", "all_terms", "orientation", "compile_c"),
    [
        ("yumi", "slack", False, (True, True), True),
        ("yumi", "slack", False, (True, True), False),  # casadi's virtual machine
        ("yumi", "tanh", True, (True, False), True),
        ("human", "slack", True, (False, False), True),
    ],
)
def test_structured_derivatives_match_casadi(
    model: Literal["human", "yumi"],
    energy_abs: Literal["slack", "tanh"],
    all_terms: bool,
    orientation: tuple[bool, bool],
    compile_c: bool,
) -> None:
    cfg = IocConfig(model=model, n_knots=5, energy_abs=energy_abs, casadi_compile=compile_c)
    ocp = prepare_ocp(arm_model_functions(cfg), config=cfg, terms=COST_TERMS if all_terms else None)
    st = ocp._structure(*orientation)  # noqa: SLF001 - the internal NLP is what is checked
    assert st.hess_lag is not None
    x_sym, p_sym = st._nlp["x"], st._nlp["p"]  # noqa: SLF001
    sigma, lam = ca.MX.sym("sigma"), ca.MX.sym("lam", len(st.lbg))
    lag = sigma * st._nlp["f"] + ca.dot(lam, st._nlp["g"])  # noqa: SLF001
    reference = ca.Function("h", [x_sym, p_sym, sigma, lam], [ca.triu(ca.hessian(lag, x_sym)[0])])
    rng = np.random.default_rng(7)
    for _ in range(2):
        x = rng.normal(size=st.n_w)
        x[: st.rows * st.k : st.rows] = rng.uniform(0.05, 0.5)  # interval lengths h > 0
        args = [
            x,
            rng.normal(size=p_sym.shape[0]),
            rng.uniform(0.1, 2.0),
            rng.normal(size=lam.shape[0]),
        ]
        expected = np.array(reference(*args))
        got = np.array(st.hess_lag(*args))
        np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())
    assert st.hess_lag.sparsity_out(0).nnz() == reference.sparsity_out(0).nnz()
    # the structured objective gradient (IPOPT's grad_f) against casadi's
    grad_f = st._opts["grad_f"]  # noqa: SLF001
    f_sym = st._nlp["f"]  # noqa: SLF001
    grad_ref = ca.Function("gf", [x_sym, p_sym], [f_sym, ca.gradient(f_sym, x_sym)])
    args = [x, rng.normal(size=p_sym.shape[0])]
    f_ref, gf_ref = grad_ref(*args)
    f_val, gf_val = grad_f(*args)
    assert float(f_val) == pytest.approx(float(f_ref), rel=1e-12)
    expected = np.array(gf_ref).ravel()
    np.testing.assert_allclose(
        np.array(gf_val).ravel(), expected, atol=1e-9 * np.abs(expected).max()
    )
    # the structured constraint Jacobian (IPOPT's jac_g) against casadi's
    jac_g = st._opts["jac_g"]  # noqa: SLF001
    jac_ref = ca.Function("j", [x_sym, p_sym], [ca.jacobian(st._nlp["g"], x_sym)])  # noqa: SLF001
    args = [x, rng.normal(size=p_sym.shape[0])]
    expected = np.array(jac_ref(*args))
    g_val, got = jac_g(*args)
    np.testing.assert_allclose(
        np.array(got), expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max()
    )
    np.testing.assert_allclose(
        np.array(g_val).ravel(),
        np.array(ca.Function("g", [x_sym, p_sym], [st._nlp["g"]])(*args)).ravel(),  # noqa: SLF001
    )
