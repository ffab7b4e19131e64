"""Bilevel upper-level options: the sum-fixed normalisation, multi-start, their CLI flags."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, TypedDict

import numpy as np
import pytest
from armcap._cli import main
from armcap.configs import IocConfig
from armcap.ioc import (
    ReferenceMotion,
    TcpTarget,
    arm_model_functions,
    fit_weights,
    prepare_ocp,
    write_trajectory_csv,
)

if TYPE_CHECKING:
    from armcap.ioc import ArmFunctions, OcpResult, PointToPointOcp

DOWN = np.diag([1.0, -1.0, -1.0])
THESIS = {"time": 1.0, "energy": 0.02, "geodesic": 0.97, "hand_acceleration": 0.52}
GUESS = dict(THESIS, hand_acceleration=0.52 * 1.6)
START = TcpTarget(np.array([0.35, -0.20, 0.25]), DOWN)
END = TcpTarget(np.array([0.30, -0.45, 0.35]), DOWN)


class _FitOptions(TypedDict):
    free: tuple[str, ...]
    initial: dict[str, float]
    method: Literal["bobyqa", "cobyla", "cobyla+bobyqa", "lm"]
    config: IocConfig
    starts: int


@pytest.fixture(scope="module")
def problem() -> tuple[PointToPointOcp, ArmFunctions, ReferenceMotion]:
    cfg = IocConfig(model="yumi", n_knots=8, fit_max_evals=30)
    fns = arm_model_functions(cfg)
    ocp = prepare_ocp(fns, config=cfg)
    truth = ocp.solve(START, END, THESIS)
    assert truth.converged, truth.message
    return ocp, fns, ReferenceMotion.from_result(truth, fns, n_samples=30)


def test_sum_fixed_bobyqa_keeps_the_sum_and_recovers_the_ratios(
    problem: tuple[PointToPointOcp, ArmFunctions, ReferenceMotion],
) -> None:
    ocp, _, ref = problem
    fit = fit_weights(
        ocp,
        [ref],
        free=("hand_acceleration",),
        initial=GUESS,
        method="bobyqa",
        normalisation="sum_fixed",
        identifiability=False,
    )
    assert fit.converged, fit.message
    assert fit.normalisation == "sum_fixed"
    assert sum(fit.weights.values()) == pytest.approx(sum(GUESS.values()), rel=1e-9)
    assert fit.weights["time"] != pytest.approx(1.0, abs=0.01)  # time was fitted and rescaled
    scaled = fit.weights_time_one
    assert scaled["time"] == 1.0
    assert scaled["hand_acceleration"] == pytest.approx(0.52, rel=0.03)
    # held weights keep their ratios to time
    assert scaled["geodesic"] == pytest.approx(0.97, rel=1e-9)
    assert scaled["energy"] == pytest.approx(0.02, rel=1e-9)
    assert fit.rmse["path_mm"] < 1.0


def test_sum_fixed_cobyla_uses_the_equality_constraint(
    problem: tuple[PointToPointOcp, ArmFunctions, ReferenceMotion],
) -> None:
    ocp, _, ref = problem
    cfg = IocConfig(model="yumi", n_knots=8, fit_max_evals=12)
    fit = fit_weights(
        ocp,
        [ref],
        free=("hand_acceleration",),
        initial=GUESS,
        method="cobyla",
        normalisation="sum_fixed",
        config=cfg,
        identifiability=False,
    )
    assert fit.evaluations == 12 and np.isfinite(fit.loss), fit.message
    assert sum(fit.weights.values()) == pytest.approx(sum(GUESS.values()), rel=1e-9)
    # it moved towards the truth from 0.832 (time = 1)
    assert abs(fit.weights_time_one["hand_acceleration"] - 0.52) < 0.25


def test_multi_start_keeps_the_best_start_and_is_deterministic(
    problem: tuple[PointToPointOcp, ArmFunctions, ReferenceMotion],
) -> None:
    ocp, _, ref = problem
    cfg = IocConfig(model="yumi", n_knots=8, fit_max_evals=10)
    kwargs: _FitOptions = dict(
        free=("hand_acceleration",), initial=GUESS, method="cobyla", config=cfg, starts=3
    )
    fit = fit_weights(ocp, [ref], identifiability=False, **kwargs)
    assert len(fit.starts) == 3
    assert {k: fit.starts[0].initial[k] for k in GUESS} == pytest.approx(GUESS)
    for start in fit.starts[1:]:
        step = np.log(start.initial["hand_acceleration"] / GUESS["hand_acceleration"])
        assert 0.0 < abs(step) <= 1.0
        assert start.initial["geodesic"] == GUESS["geodesic"]
    losses = [s.loss for s in fit.starts]
    best = int(np.argmin(losses))
    assert fit.loss == pytest.approx(losses[best], rel=1e-9)
    assert dict(fit.weights) == dict(fit.starts[best].weights)
    assert fit.evaluations == sum(s.evaluations for s in fit.starts)
    assert fit.message.startswith("best of 3 starts (")
    assert "within 5% of its weight ratios" in fit.message
    again = fit_weights(ocp, [ref], identifiability=False, **kwargs)
    assert [s.loss for s in again.starts] == losses
    assert dict(again.weights) == dict(fit.weights)


def test_option_errors(problem: tuple[PointToPointOcp, ArmFunctions, ReferenceMotion]) -> None:
    ocp, _, ref = problem
    with pytest.raises(ValueError, match="normalisation"):
        fit_weights(ocp, [ref], normalisation="last_fixed")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="starts: expected >= 1"):
        fit_weights(ocp, [ref], starts=0)
    with pytest.raises(ValueError, match="fit_starts"):
        IocConfig(fit_starts=0)
    with pytest.raises(ValueError, match="fit_starts_radius_log"):
        IocConfig(fit_starts_radius_log=0.0)


def test_cli_fit_normalisation_and_starts(
    problem: tuple[PointToPointOcp, ArmFunctions, ReferenceMotion],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    ocp, fns, _ = problem
    csv = write_trajectory_csv(ocp.solve(START, END, THESIS), fns, tmp_path / "r.csv", n_samples=30)
    config = tmp_path / "small.toml"
    config.write_text("[ioc]\nn_knots = 8\nfit_max_evals = 8\n")
    weights = ",".join(f"{k}={v}" for k, v in GUESS.items())
    code = main(
        ["ioc", "fit", str(csv), "--config", str(config), "--model", "yumi"]
        + ["--free", "hand_acceleration", "--weights", weights, "--method", "bobyqa"]
        + ["--normalisation", "sum_fixed", "--starts", "2", "--json"]
    )
    out = json.loads(capsys.readouterr().out.splitlines()[-1])
    assert code in (0, 1)
    assert out["normalisation"] == "sum_fixed"
    assert len(out["starts"]) == 2
    assert out["loss"] == pytest.approx(min(s["loss"] for s in out["starts"]), rel=1e-9)
    assert out["weights_time_one"]["time"] == 1.0
    assert sum(out["weights"].values()) == pytest.approx(sum(GUESS.values()), rel=1e-9)


def test_both_warm_starts_fit_the_truth_and_primal_drops_the_duals(
    problem: tuple[PointToPointOcp, ArmFunctions, ReferenceMotion],
) -> None:
    ocp, _, ref = problem
    base = IocConfig(model="yumi", n_knots=8, fit_max_evals=30)
    fits, solves = {}, {}
    original = ocp.solve
    for warm in ("primal", "primal-dual"):
        cfg = IocConfig(model="yumi", n_knots=8, fit_max_evals=30, fit_warm_start=warm)
        seen: list[bool] = []

        def spy(*args: Any, _seen: list[bool] = seen, **kwargs: Any) -> OcpResult:
            initial = kwargs.get("initial")
            if initial is not None:
                _seen.append(initial.dual_x.size > 0)
            return original(*args, **kwargs)

        ocp.solve = spy  # type: ignore[method-assign]
        try:
            fits[warm] = fit_weights(
                ocp, [ref], free=("hand_acceleration",), initial=GUESS, method="bobyqa",
                config=cfg, identifiability=False,
            )  # fmt: skip
        finally:
            del ocp.solve
        solves[warm] = seen
    assert base.fit_warm_start == "primal"  # the default
    assert solves["primal"] and not any(solves["primal"])  # primal values only
    assert solves["primal-dual"] and all(solves["primal-dual"])
    for fit in fits.values():
        assert fit.converged, fit.message
        assert fit.weights["hand_acceleration"] == pytest.approx(0.52, rel=0.02)
    with pytest.raises(ValueError, match="fit_warm_start"):
        IocConfig(fit_warm_start="dual")  # type: ignore[arg-type]
