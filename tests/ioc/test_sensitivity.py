"""Exact loss derivatives from the NLP sensitivities, and the Gauss-Newton ("lm") upper level."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np
import pytest
from armcap.configs import IocConfig
from armcap.ioc import (
    ReferenceMotion,
    TcpTarget,
    arm_model_functions,
    fit_weights,
    prepare_ocp,
    write_trajectory_csv,
)
from armcap.ioc._sensitivity import log_weight_jacobian, residual_function

if TYPE_CHECKING:
    from armcap.ioc import PointToPointOcp

DOWN = np.diag([1.0, -1.0, -1.0])
THESIS = {"time": 1.0, "energy": 0.02, "geodesic": 0.97, "hand_acceleration": 0.52}
FAR = {"time": 1.0, "energy": 0.02 * 1.3, "geodesic": 0.97 * 0.8, "hand_acceleration": 0.65}
START = TcpTarget(np.array([0.35, -0.20, 0.25]), DOWN)
END = TcpTarget(np.array([0.30, -0.45, 0.35]), DOWN)
FREE = ("energy", "geodesic", "hand_acceleration")


@pytest.fixture(scope="module")
def problem() -> tuple[PointToPointOcp, ReferenceMotion]:
    cfg = IocConfig(model="yumi", n_knots=10, ipopt_tol=1e-10)
    ocp = prepare_ocp(arm_model_functions(cfg), config=cfg)
    truth = ocp.solve(START, END, THESIS)
    assert truth.converged, truth.message
    return ocp, ReferenceMotion.from_result(truth, ocp.functions, n_samples=40)


def test_residual_jacobian_matches_central_differences_of_solves(
    problem: tuple[PointToPointOcp, ReferenceMotion],
) -> None:
    ocp, ref = problem
    cfg = ocp.config
    at = ocp.solve(START, END, FAR)
    fn = residual_function(
        ocp, START, END, ref.s, ref.tcp_positions_m, ref.arm_angle_rad, ref.duration_s, cfg
    )
    r, jac = log_weight_jacobian(ocp, at, START, END, fn, FREE)
    assert jac.shape == (r.size, 3)
    step = 1e-4
    for col, name in enumerate(FREE):
        rs = []
        for sign in (1.0, -1.0):
            w = dict(FAR)
            w[name] *= np.exp(sign * step)
            moved = ocp.solve(START, END, w, initial=at)
            assert moved.converged
            rs.append(np.asarray(fn(moved.primal)[0]).ravel())
        fd = (rs[0] - rs[1]) / (2 * step)
        assert np.abs(fd).max() > 0.1  # the weight does move the motion
        np.testing.assert_allclose(jac[:, col], fd, atol=0.02 * np.abs(fd).max())
    # time, held in the fits, moves the motion too (mostly its duration)
    _, jt = log_weight_jacobian(ocp, at, START, END, fn, ("time",))
    assert np.abs(jt).max() > 0.1


@pytest.mark.parametrize("normalisation", ["first_fixed", "sum_fixed"])
def test_lm_recovers_three_weights_in_fewer_evaluations_than_bobyqa(
    problem: tuple[PointToPointOcp, ReferenceMotion],
    normalisation: Literal["first_fixed", "sum_fixed"],
) -> None:
    ocp, ref = problem
    fits = {
        method: fit_weights(
            ocp,
            [ref],
            free=FREE,
            initial=FAR,
            method=method,
            normalisation=normalisation,
        )
        for method in ("lm", "bobyqa")
    }
    lm, bobyqa = fits["lm"], fits["bobyqa"]
    assert lm.converged, lm.message
    assert lm.method == "lm"
    got = lm.weights_time_one
    for name in FREE:
        assert got[name] == pytest.approx(THESIS[name], rel=0.02)
    assert lm.rmse["path_mm"] < 0.05
    assert lm.evaluations < bobyqa.evaluations / 2
    # the exact identifiability report: the SVD of the Jacobian by small central differences
    # (the default report's 5 % steps see the loss's curvature: its middle value differs)
    assert lm.identifiability is not None and bobyqa.identifiability is not None
    fn = residual_function(
        ocp, START, END, ref.s, ref.tcp_positions_m, ref.arm_angle_rad, ref.duration_s,
        ocp.config,
    )  # fmt: skip
    at = ocp.solve(START, END, lm.weights)
    cols = []
    for name in FREE:
        rs = []
        for sign in (1.0, -1.0):
            w = dict(lm.weights)
            w[name] *= np.exp(sign * 1e-4)
            rs.append(np.asarray(fn(ocp.solve(START, END, w, initial=at).primal)[0]).ravel())
        cols.append((rs[0] - rs[1]) / 2e-4)
    sv = np.linalg.svd(np.stack(cols, axis=1), compute_uv=False)
    np.testing.assert_allclose(lm.identifiability.singular_values, sv, rtol=0.03)
    assert lm.identifiability.determined == bobyqa.identifiability.determined


def test_an_unknown_upper_level_method_is_a_clear_error(
    problem: tuple[PointToPointOcp, ReferenceMotion],
) -> None:
    ocp, ref = problem
    with pytest.raises(ValueError, match="method: expected one of"):
        fit_weights(ocp, [ref], method="newton")  # type: ignore[arg-type]


def test_lm_at_the_default_inner_tolerance_still_recovers_the_weights(tmp_path: Path) -> None:
    # the case of `armcap ioc generate` + `ioc fit --method lm` with the default config (IPOPT
    # tol 1e-6): "lm" tightens its inner solves (at 1e-6 it stopped 20 % off here)
    cfg = IocConfig(model="yumi")
    assert cfg.ipopt_tol > 1e-8
    ocp = prepare_ocp(arm_model_functions(cfg), config=cfg)
    start_pose = TcpTarget(np.array([0.35, -0.2, 0.25]))  # orientation free
    end_pose = TcpTarget(np.array([0.3, -0.42, 0.33]))
    truth = ocp.solve(start_pose, end_pose, THESIS)
    assert truth.converged
    csv = write_trajectory_csv(truth, ocp.functions, tmp_path / "m.csv")
    ref = ReferenceMotion.from_csv(csv)  # as `ioc fit m.csv` reads it
    start = {"time": 1.0, "energy": 0.03, "geodesic": 0.8, "hand_acceleration": 0.7}
    fit = fit_weights(ocp, [ref], free=FREE, initial=start, method="lm", identifiability=False)
    assert fit.converged, fit.message
    for name in FREE:
        assert fit.weights[name] == pytest.approx(THESIS[name], rel=0.02)
