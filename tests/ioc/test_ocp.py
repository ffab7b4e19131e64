"""Forward OCP: boundary poses, rest-to-rest, limits, energy formulations, failures as values."""

from __future__ import annotations

from typing import TYPE_CHECKING, Literal, TypedDict

import numpy as np
import pytest
from armcap.configs import CostWeights, IocConfig
from armcap.ioc import COST_TERMS, TcpTarget, arm_model_functions, prepare_ocp

if TYPE_CHECKING:
    from armcap.ioc import ArmFunctions, OcpResult, PointToPointOcp
    from typing_extensions import Unpack

DOWN = np.diag([1.0, -1.0, -1.0])  # YuMi TCP z pointing down


class _ConfigOptions(TypedDict, total=False):
    energy_abs: Literal["slack", "tanh"]
    ipopt_max_iter: int


def _yumi_problem(
    **config: Unpack[_ConfigOptions],
) -> tuple[PointToPointOcp, TcpTarget, TcpTarget]:
    cfg = IocConfig(model="yumi", n_knots=15, **config)
    ocp = prepare_ocp(arm_model_functions(cfg), config=cfg)
    start = TcpTarget(np.array([0.35, -0.20, 0.25]), DOWN)
    end = TcpTarget(np.array([0.30, -0.45, 0.35]), DOWN)
    return ocp, start, end


def _assert_valid(result: OcpResult, start: TcpTarget, end: TcpTarget, fns: ArmFunctions) -> None:
    r = result
    assert r.converged, r.message
    assert r.start_error_m < 1e-4 and r.end_error_m < 1e-4
    np.testing.assert_allclose(r.tcp_positions_m[0], start.position_m, atol=1e-4)
    np.testing.assert_allclose(r.tcp_positions_m[-1], end.position_m, atol=1e-4)
    if start.rotation is not None:
        assert r.start_error_rad < 1e-4
        np.testing.assert_allclose(r.tcp_rotations[0], start.rotation, atol=1e-4)
    if end.rotation is not None:
        assert r.end_error_rad < 1e-4
    np.testing.assert_allclose(r.qd_rad_s[[0, -1]], 0.0, atol=1e-9)
    assert np.all(r.q_rad >= fns.lower_rad) and np.all(r.q_rad <= fns.upper_rad)  # not 1e-8 off
    assert 0.05 < r.duration_s < 20.0
    np.testing.assert_allclose(r.t_s[[0, -1]], [0.0, r.duration_s])
    assert sum(r.contributions.values()) == pytest.approx(1.0)
    assert r.iterations > 0 and r.solve_time_s > 0.0


def _dense_hand_acceleration(result: OcpResult, fns: ArmFunctions, m: int = 30) -> float:
    """Integral of |a_tcp|^2 by dense sampling of the piecewise-quadratic joint trajectory."""
    r = result
    h = r.duration_s / (len(r.t_s) - 1)
    total = 0.0
    for j in range(len(r.t_s) - 1):
        u = r.qdd_rad_s2[j]
        for s in (np.arange(m) + 0.5) / m:
            qd = r.qd_rad_s[j] + h * s * u
            q = r.q_rad[j] + h * s * r.qd_rad_s[j] + 0.5 * (h * s) ** 2 * u
            a = np.array(fns.tcp_acceleration(q, qd, u)).ravel()
            total += float(a @ a) * h / m
    return total


def test_yumi_point_to_point_meets_constraints_and_slack_matches_tanh() -> None:
    ocp, start, end = _yumi_problem()
    slack = ocp.solve(start, end)
    _assert_valid(slack, start, end, ocp.functions)
    assert set(slack.terms) == set(COST_TERMS)
    # the integrals are not gamed between quadrature samples
    dense = _dense_hand_acceleration(slack, ocp.functions)
    assert slack.terms["hand_acceleration"] == pytest.approx(dense, rel=0.02)
    # the joints integrate consistently: knot positions follow from speeds and accelerations
    h = slack.duration_s / (len(slack.t_s) - 1)
    u = slack.qdd_rad_s2
    predicted = slack.q_rad[:-1] + h * slack.qd_rad_s[:-1] + 0.5 * h * h * u
    np.testing.assert_allclose(slack.q_rad[1:], predicted, atol=1e-6)

    # The thesis's x tanh(x / mu) reaches the same optimum. Cold, IPOPT stalls on it (1000
    # iterations without convergence at 15 knots, where the slack form takes about 55), so it
    # is warm-started from the slack solution here.
    ocp_tanh, _, _ = _yumi_problem(energy_abs="tanh", ipopt_max_iter=600)
    tanh = ocp_tanh.solve(start, end, initial=slack)
    _assert_valid(tanh, start, end, ocp_tanh.functions)
    assert tanh.duration_s == pytest.approx(slack.duration_s, rel=1e-3)
    weights = CostWeights()
    exact = [sum(getattr(weights, n) * r.terms[n] for n in COST_TERMS) for r in (slack, tanh)]
    assert exact[1] == pytest.approx(exact[0], rel=1e-3)
    # tanh underestimates |x|, so its objective lies a little below the exact optimum
    assert tanh.objective <= slack.objective + 1e-6
    np.testing.assert_allclose(tanh.tcp_positions_m, slack.tcp_positions_m, atol=2e-3)

    warm = ocp.solve(start, end, initial=slack)
    assert warm.converged and warm.iterations <= slack.iterations
    assert warm.duration_s == pytest.approx(slack.duration_s, rel=1e-4)


def test_human_reach_with_position_only_end() -> None:
    cfg = IocConfig(model="human", n_knots=15)
    fns = arm_model_functions(cfg)
    ocp = prepare_ocp(fns, config=cfg)
    q0 = fns.natural_q_rad
    start = TcpTarget.from_joints(fns, q0)
    end = TcpTarget.from_joints(
        fns, q0 + np.deg2rad([-30.0, 20.0, 10.0, 30.0, 0, 0, 0]), orientation=False
    )
    result = ocp.solve(start, end, q_end_guess_rad=q0)
    _assert_valid(result, start, end, fns)
    assert result.end_error_rad == 0.0
    # asymmetric bell: the TCP speed rises from rest to one interior peak and falls back
    speed = np.linalg.norm(np.diff(result.tcp_positions_m, axis=0), axis=1)
    peak = int(np.argmax(speed))
    assert 0 < peak < len(speed) - 1
    assert speed[peak] > 3 * max(speed[0], speed[-1])


def test_more_time_weight_gives_a_faster_motion() -> None:
    ocp, start, end = _yumi_problem()
    base = ocp.solve(start, end)
    fast = ocp.solve(
        start,
        end,
        {"time": 4.0, "energy": 0.02, "geodesic": 0.97, "hand_acceleration": 0.52},
        initial=base,
    )
    assert base.converged and fast.converged
    assert fast.duration_s < base.duration_s
    assert fast.contributions["time"] > base.contributions["time"]


def test_unreachable_target_is_a_failed_result() -> None:
    ocp, start, _ = _yumi_problem()
    far = TcpTarget(np.array([2.0, 0.0, 0.3]))
    result = ocp.solve(start, far)
    assert not result.converged
    assert "end pose unreachable" in result.message
    assert np.isnan(result.duration_s) and result.q_rad.shape == (0, 7)


def test_bad_requests_raise() -> None:
    ocp, start, end = _yumi_problem()
    with pytest.raises(ValueError, match="angle_jerk"):
        ocp.solve(start, end, {"time": 1.0, "angle_jerk": 1.0})
    with pytest.raises(ValueError, match="unknown cost term"):
        ocp.solve(start, end, {"speed": 1.0})
    with pytest.raises(ValueError, match="position_m"):
        TcpTarget(np.array([0.0, 1.0]))
    with pytest.raises(ValueError, match="rotation"):
        TcpTarget(np.zeros(3), 2.0 * np.eye(3))


#: A YuMi reach (joint angles, degrees) whose end pose the inverse kinematics missed from
#: the natural pose (it stopped at a half-turn error of the orientation, where the vex
#: error is zero too) and whose OCP failed from initial durations near its optimum.
_FAR_START_DEG = [-51.37, -32.63, 0.70, -26.30, 72.64, 44.38, -34.51]
_FAR_END_DEG = [-46.88, -32.63, 12.14, -29.52, 102.46, 42.63, -26.97]


def _far_reach() -> tuple[PointToPointOcp, ArmFunctions, TcpTarget, TcpTarget]:
    cfg = IocConfig(model="yumi")
    fns = arm_model_functions(cfg)
    start = TcpTarget.from_joints(fns, np.deg2rad(_FAR_START_DEG))
    end = TcpTarget.from_joints(fns, np.deg2rad(_FAR_END_DEG))
    return prepare_ocp(fns, config=cfg), fns, start, end


def test_poses_far_from_the_natural_one_are_reached() -> None:
    # Without joint-angle guesses the inverse kinematics starts from the natural pose,
    # from which it fails here; then it tries other seeds ("end pose unreachable" before).
    ocp, fns, start, end = _far_reach()
    result = ocp.solve(start, end)
    _assert_valid(result, start, end, fns)
    assert result.start_error_rad < 1e-6 and result.end_error_rad < 1e-6


def test_a_joint_resting_on_its_limit_comes_back_on_it_not_beyond() -> None:
    # IPOPT relaxes bounds by 1e-8 and (since 3.14) does not project its answer back by
    # default: these YuMi poses, each with one joint on a limit, came back 1.5e-8 to 4e-8
    # rad beyond it.
    cfg = IocConfig(model="yumi")
    fns = arm_model_functions(cfg)
    ocp = prepare_ocp(fns, config=cfg)
    lo, hi = fns.lower_rad, fns.upper_rad
    rng = np.random.default_rng(0)
    on_limit = 0
    for trial in range(14):
        q = lo + (hi - lo) * rng.uniform(0.1, 0.9, lo.size)
        j = trial % lo.size
        q[j] = hi[j] if trial % 2 else lo[j]
        guess = q.copy()
        guess[j] += 0.3 if trial % 2 else -0.3  # clipped onto the limit: the closest
        ok, q_sol, message = ocp.inverse_kinematics(
            TcpTarget.from_joints(fns, q), guess, start_rad=(lo + hi) / 2
        )
        assert np.all(q_sol >= lo) and np.all(q_sol <= hi), (trial, message, q_sol - q)
        on_limit += ok and np.min(np.minimum(q_sol - lo, hi - q_sol)) < 1e-9
    assert on_limit >= 2  # the case exists: solved poses with a joint on a limit


def test_a_cold_solve_is_retried_from_other_durations() -> None:
    ocp, fns, start, end = _far_reach()
    q0, q1 = np.deg2rad(_FAR_START_DEG), np.deg2rad(_FAR_END_DEG)
    clean = ocp.solve(start, end, q_start_guess_rad=q0, q_end_guess_rad=q1)
    assert clean.message == "Solve_Succeeded"
    # From a guess at the optimum itself IPOPT fails (measured: Error_In_Step_Computation
    # from 0.776-0.778 s, a worse "acceptable" 1.96 s from 0.777 s): solve() retries.
    for guess_s in (clean.duration_s, round(clean.duration_s, 3)):
        r = ocp.solve(
            start, end, q_start_guess_rad=q0, q_end_guess_rad=q1, duration_guess_s=guess_s
        )
        assert r.message == "Solve_Succeeded", (guess_s, r.message)
        assert r.duration_s == pytest.approx(clean.duration_s, abs=1e-3)
        assert r.objective == pytest.approx(clean.objective, rel=1e-4)


def test_a_path_guess_starts_the_solve_on_that_path() -> None:
    ocp, start, end = _yumi_problem()
    fns = ocp.functions
    cold = ocp.solve(start, end)
    _assert_valid(cold, start, end, fns)
    # the solution itself as the guess, sampled at other progress values than the knots
    s = np.linspace(0.0, 1.0, 40)
    knots_s = cold.t_s / cold.duration_s
    path_q = np.column_stack([np.interp(s, knots_s, cold.q_rad[:, j]) for j in range(7)])
    again = ocp.solve(start, end, path_guess=(s, path_q), duration_guess_s=cold.duration_s)
    _assert_valid(again, start, end, fns)
    assert again.objective == pytest.approx(cold.objective, rel=1e-5)
    assert again.iterations < cold.iterations  # it starts next to the optimum
    np.testing.assert_allclose(again.q_rad, cold.q_rad, atol=1e-3)
    with pytest.raises(ValueError, match="path_guess"):
        ocp.solve(start, end, path_guess=(s, path_q[:, :6]))
