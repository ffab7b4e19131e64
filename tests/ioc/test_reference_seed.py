"""References made by the model carry its end joint angles, which seed the fit's IK.

A motion generated with its start orientation left free ends in a full pose whose inverse
kinematics failed from the default seed when the fit solved for it (measured: the
demo's reach 0.35,-0.20,0.25 -> 0.30,-0.42,0.33 never got past the start weights).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from armcap.configs import IocConfig
from armcap.ioc import (
    ReferenceMotion,
    TcpTarget,
    arm_model_functions,
    fit_weights,
    prepare_ocp,
    write_trajectory_csv,
)

THESIS = {"time": 1.0, "energy": 0.02, "geodesic": 0.97, "hand_acceleration": 0.52}


def test_csv_reference_carries_the_end_joint_angles_and_the_fit_starts(tmp_path: Path) -> None:
    cfg = IocConfig(model="yumi", n_knots=8, fit_max_evals=6)
    fns = arm_model_functions(cfg)
    ocp = prepare_ocp(fns, config=cfg)
    truth = ocp.solve(TcpTarget(np.array([0.35, -0.20, 0.25])),
                      TcpTarget(np.array([0.30, -0.42, 0.33])), THESIS)  # fmt: skip
    assert truth.converged, truth.message
    path = tmp_path / "reach.csv"
    write_trajectory_csv(truth, fns, path)
    ref = ReferenceMotion.from_csv(path)
    assert ref.q_start_rad is not None and ref.q_end_rad is not None
    np.testing.assert_allclose(ref.q_start_rad, truth.q_rad[0], atol=1e-8)
    np.testing.assert_allclose(ref.q_end_rad, truth.q_rad[-1], atol=1e-8)
    assert ref.start_rotation is not None  # the full pose is a target now
    fit = fit_weights(ocp, [ref], free=("hand_acceleration",),
                      initial=dict(THESIS, hand_acceleration=0.8), method="bobyqa")  # fmt: skip
    assert "start weights failed" not in fit.message
    assert fit.evaluations > 0
