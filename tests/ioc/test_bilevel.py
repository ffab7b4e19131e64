"""Bilevel IOC: weight recovery from a synthetic optimal motion, identifiability, CSV reference."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from armcap.configs import IocConfig
from armcap.ioc import (
    TRAJECTORY_COLUMNS,
    ReferenceFormatError,
    ReferenceMotion,
    TcpTarget,
    arm_model_functions,
    fit_weights,
    prepare_ocp,
    write_trajectory_csv,
)

DOWN = np.diag([1.0, -1.0, -1.0])
THESIS = {"time": 1.0, "energy": 0.02, "geodesic": 0.97, "hand_acceleration": 0.52}


@pytest.mark.slow
def test_recovers_hand_acceleration_weight_from_csv_reference(tmp_path: Path) -> None:
    cfg = IocConfig(model="yumi", n_knots=10, fit_max_evals=40)
    fns = arm_model_functions(cfg)
    ocp = prepare_ocp(fns, config=cfg)
    start = TcpTarget(np.array([0.35, -0.20, 0.25]), DOWN)
    end = TcpTarget(np.array([0.30, -0.45, 0.35]), DOWN)
    truth = ocp.solve(start, end, THESIS)
    assert truth.converged
    csv = write_trajectory_csv(truth, fns, tmp_path / "reach.csv", n_samples=40)
    header = csv.read_text().splitlines()[0].split(",")
    assert tuple(header) == TRAJECTORY_COLUMNS
    ref = ReferenceMotion.from_csv(csv)
    assert ref.duration_s == pytest.approx(truth.duration_s, rel=1e-6)
    assert ref.start_rotation is not None
    np.testing.assert_allclose(ref.start_rotation, DOWN, atol=1e-6)

    guess = dict(THESIS, hand_acceleration=0.52 * 1.6)
    fit = fit_weights(ocp, [ref], free=("hand_acceleration",), initial=guess, method="cobyla")
    assert fit.converged, fit.message
    assert fit.weights["hand_acceleration"] == pytest.approx(0.52, rel=0.02)
    assert fit.weights["geodesic"] == 0.97  # fixed weights stay put
    assert fit.rmse["path_mm"] < 1.0 and fit.rmse["duration_s"] < 1e-3
    assert fit.rmse["arm_angle_deg"] < 0.5
    report = fit.identifiability
    assert report is not None and report.determined == (True,)
    assert report.singular_values[0] > 1.0
    assert "determined: +1.00 log hand_acceleration" in report.describe()[0]


def test_reference_csv_errors(tmp_path: Path) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("t_s,tcp_x_m,tcp_y_m\n0,0,0\n1,1,1\n")
    with pytest.raises(ReferenceFormatError, match=r"lacks the column\(s\) 'tcp_z_m'"):
        ReferenceMotion.from_csv(bad)
    flat = tmp_path / "flat.csv"
    flat.write_text("t_s,tcp_x_m,tcp_y_m,tcp_z_m\n0,0,0,0\n0,1,1,1\n")
    with pytest.raises(ReferenceFormatError, match="does not increase"):
        ReferenceMotion.from_csv(flat)


def test_fit_argument_errors() -> None:
    cfg = IocConfig(model="yumi", n_knots=5)
    ocp = prepare_ocp(arm_model_functions(cfg), config=cfg)
    ref = ReferenceMotion(np.linspace(0, 1, 3), np.zeros((3, 3)), np.zeros(3), 1.0)
    with pytest.raises(ValueError, match="free"):
        fit_weights(ocp, [ref], free=("speed",))
    with pytest.raises(ValueError, match="at least one reference"):
        fit_weights(ocp, [])
    with pytest.raises(ValueError, match="'angle_jerk' must be > 0"):
        fit_weights(ocp, [ref], free=("angle_jerk",))
