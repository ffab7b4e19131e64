"""Weight recovery: references made by the forward problem with the thesis's final YuMi weights.

T + 0.020 energy + 0.97 geodesic + 0.52 hand acceleration (method.md). Fits start from the
thesis's own BOBYQA start alpha_0 = [1, 0.02, 1, 0.7] (time, energy, geodesic, hand
acceleration; method.md, "Reported results"), with the three weights free in log space. Ten knots
keep each inner solve short; the two fits take about 10 and 25 s of CPU.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np
import pytest
from armcap.configs import IocConfig
from armcap.ioc import ReferenceMotion, TcpTarget, arm_model_functions, fit_weights, prepare_ocp

if TYPE_CHECKING:
    from armcap.ioc import PointToPointOcp

DOWN = np.diag([1.0, -1.0, -1.0])  # YuMi TCP z pointing down
THESIS = {"time": 1.0, "energy": 0.02, "geodesic": 0.97, "hand_acceleration": 0.52}
START = {"time": 1.0, "energy": 0.02, "geodesic": 1.0, "hand_acceleration": 0.7}
FREE = ("energy", "geodesic", "hand_acceleration")
#: Endpoint pairs (m, yumi_body frame): a reach out and up, and one in and down.
MOTIONS = (
    ((0.35, -0.20, 0.25), (0.30, -0.45, 0.35)),
    ((0.45, -0.10, 0.30), (0.30, -0.35, 0.15)),
)


@pytest.fixture(scope="module")
def problem() -> tuple[PointToPointOcp, list[ReferenceMotion]]:
    cfg = IocConfig(model="yumi", n_knots=10, fit_max_evals=150)
    fns = arm_model_functions(cfg)
    ocp = prepare_ocp(fns, config=cfg)
    refs: list[ReferenceMotion] = []
    for i, (a, b) in enumerate(MOTIONS):
        truth = ocp.solve(TcpTarget(np.array(a), DOWN), TcpTarget(np.array(b), DOWN), THESIS)
        assert truth.converged, truth.message
        refs.append(ReferenceMotion.from_result(truth, fns, n_samples=30, name=f"motion{i}"))
    return ocp, refs


def _ratios(weights: Mapping[str, float]) -> dict[str, float]:
    return {n: weights[n] / weights["time"] / THESIS[n] for n in FREE}


@pytest.mark.slow
def test_joint_fit_of_two_motions_recovers_the_thesis_weights(
    problem: tuple[PointToPointOcp, list[ReferenceMotion]],
) -> None:
    ocp, refs = problem
    fit = fit_weights(ocp, refs, free=FREE, initial=START, method="bobyqa")
    assert fit.converged, fit.message
    for name, ratio in _ratios(fit.weights).items():
        assert ratio == pytest.approx(1.0, abs=0.05), (name, dict(fit.weights))
    assert fit.rmse["path_mm"] < 1.0 and fit.rmse["duration_s"] < 1e-3
    assert fit.rmse["arm_angle_deg"] < 0.5
    for result, ref in zip(fit.results, refs, strict=True):
        assert result.duration_s == pytest.approx(ref.duration_s, abs=1e-3)
    report = fit.identifiability
    assert report is not None and len(report.singular_values) == 3
    # hand acceleration is the best determined weight: the strongest direction is mostly it
    assert abs(report.directions[0][FREE.index("hand_acceleration")]) > 0.9


@pytest.mark.slow
def test_one_motion_matches_and_names_the_undetermined_direction(
    problem: tuple[PointToPointOcp, list[ReferenceMotion]],
) -> None:
    ocp, refs = problem
    fit = fit_weights(ocp, [refs[1]], free=FREE, initial=START, method="bobyqa")
    assert fit.converged, fit.message
    assert fit.rmse["path_mm"] < 1.0 and fit.rmse["duration_s"] < 1e-3
    report = fit.identifiability
    assert report is not None
    assert report.determined[-1] is False and report.determined[0] is True
    assert report.singular_values[-1] < report.threshold * report.singular_values[0]
    # the weakest direction is mostly the energy weight (its motion effect is tiny)
    weakest = report.directions[-1]
    assert abs(weakest[FREE.index("energy")]) > 0.8
    line = report.describe()[-1]
    assert "undetermined" in line and "log energy" in line
