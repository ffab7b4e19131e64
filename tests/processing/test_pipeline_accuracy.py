"""The default pipeline against the synthetic ground truth and against the baselines."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, cast

import numpy as np
import pytest
from armcap.capture import SyntheticSession
from armcap.configs import KinectSimConfig, LeapSimConfig, ProcessingConfig
from armcap.processing import FrameFlag, ProcessedSession, baseline_session, process_session

CASES = [
    pytest.param(0, {}, id="seed0-default"),
    pytest.param(1, {"kinect": KinectSimConfig(noise_hand_m=0.035)}, id="seed1-noisy-kinect"),
    pytest.param(
        2,
        {"leap": LeapSimConfig(noise_m=0.0025, dropout_rate_hz=0.4)},
        id="seed2-noisy-leap-dropouts",
    ),
]


@pytest.mark.parametrize(("seed", "overrides"), CASES)
def test_default_pipeline_beats_baselines_and_meets_targets(
    session_factory: Callable[..., SyntheticSession],
    metrics_of: Callable[[ProcessedSession, SyntheticSession], dict[str, float]],
    offset_of: Callable[[SyntheticSession], int],
    seed: int,
    overrides: dict[str, KinectSimConfig | LeapSimConfig],
) -> None:
    s = session_factory(20.0, seed, **overrides)
    offset = offset_of(s)
    l2k = s.truth.leap2kinect
    default = metrics_of(
        process_session(s.kinect, s.leap, leap2kinect=l2k, clock_offset_ns=offset), s
    )
    kinect = metrics_of(baseline_session(s.kinect, method="kinect_only"), s)
    thesis = metrics_of(
        baseline_session(
            s.kinect, s.leap, method="thesis_blend", leap2kinect=l2k, clock_offset_ns=offset
        ),
        s,
    )
    for key in ("tcp_mm", "ori_deg", "psi_deg"):
        assert default[key] < kinect[key], (key, default, kinect)
        assert default[key] < thesis[key], (key, default, thesis)
    # target 5 mm; measured with the trunk-fit body frame 2.25 / 3.30 / 2.96 mm (with the
    # four-joint frame of the definition 2.64 / 3.68 / 3.66)
    assert default["tcp_leap_mm"] <= 4.0, default
    assert default["psi_deg"] <= 3.0, default
    assert default["valid_tcp"] > 0.97


def test_kinect_only_session_is_smoothed_and_flagged(
    session_factory: Callable[..., SyntheticSession],
    metrics_of: Callable[[ProcessedSession, SyntheticSession], dict[str, float]],
) -> None:
    s = session_factory(20.0, 0)
    smoothed = process_session(s.kinect)
    raw = baseline_session(s.kinect, method="kinect_only")
    m_s, m_r = metrics_of(smoothed, s), metrics_of(raw, s)
    assert smoothed.summary.kinect_only
    assert np.all(smoothed.frame_flags & FrameFlag.KINECT_ONLY)
    assert not np.any(smoothed.leap_sees_hand)
    for key in ("tcp_mm", "ori_deg", "psi_deg"):
        assert m_s[key] < m_r[key], key


def test_estimated_lag_close_to_calibrated_offset(
    session_factory: Callable[..., SyntheticSession],
    metrics_of: Callable[[ProcessedSession, SyntheticSession], dict[str, float]],
    offset_of: Callable[[SyntheticSession], int],
) -> None:
    s = session_factory(20.0, 0)
    l2k = s.truth.leap2kinect
    est = process_session(s.kinect, s.leap, leap2kinect=l2k)
    cal = process_session(s.kinect, s.leap, leap2kinect=l2k, clock_offset_ns=offset_of(s))
    assert est.summary.clock_source == "estimated"
    assert cal.summary.clock_source == "calibration"
    # host-only alignment is off by the difference of the sensors' smallest latencies
    # (Kinect 20 ms, Leap 4 ms: -16 ms); the estimate recovers most of it
    assert -22.0 < est.summary.leap_lag_ms < -8.0
    assert metrics_of(est, s)["tcp_leap_mm"] < 1.3 * metrics_of(cal, s)["tcp_leap_mm"]


def test_fixed_rate_output_grid(
    session_factory: Callable[..., SyntheticSession], offset_of: Callable[[SyntheticSession], int]
) -> None:
    s = session_factory(20.0, 0)
    cfg = dataclasses.replace(ProcessingConfig(), resample="fixed", output_rate_hz=50.0)
    r = process_session(
        s.kinect,
        s.leap,
        leap2kinect=s.truth.leap2kinect,
        clock_offset_ns=offset_of(s),
        config=cfg,
    )
    assert np.all(np.abs(np.diff(r.time_ns) - 20_000_000) <= 1)
    assert len(r) == pytest.approx(len(s.kinect) * 50 / 30, rel=0.03)
    assert r.summary.valid_tcp_fraction > 0.97


def test_trunk_process_noise_raised_where_the_trunk_moves_faster(
    session_factory: Callable[..., SyntheticSession], offset_of: Callable[[SyntheticSession], int]
) -> None:
    """A subject who sways 6 deg at 0.6 Hz (four times the default world's): at the
    default trunk process noise the smoother cannot follow and gates the trunk, the body
    frame of the smoothed trunk (``"trunk_fit"``) lags and the TCP is centimetres off; the
    consistency test raises it. (The ``"trunk_pose"`` frame, from the trunk's samples,
    does not lag: test_trunk_pose.py.)"""
    s = session_factory(20.0, 0, sway_deg=6.0, sway_hz=0.6)
    kw: dict[str, Any] = {"leap2kinect": s.truth.leap2kinect, "clock_offset_ns": offset_of(s)}
    fixed = process_session(
        s.kinect,
        s.leap,
        **kw,
        config=ProcessingConfig(trunk_max_gated_fraction=1.0, body_frame="trunk_fit"),
    )
    adapted = process_session(
        s.kinect, s.leap, **kw, config=ProcessingConfig(body_frame="trunk_fit")
    )
    default_q = ProcessingConfig().process_noise_torso
    assert fixed.summary.process_noise_torso == default_q
    assert adapted.summary.process_noise_torso > 100 * default_q
    assert adapted.summary.outliers_gated < 0.1 * fixed.summary.outliers_gated

    def tcp_mm(r: ProcessedSession) -> float:
        true = s.truth.kinect_truth()["tcp2body"][:, :3, 3]
        err = np.linalg.norm(r.tcp2body[:, :3, 3] - true, axis=1)[r.leap_sees_hand]
        return cast(float, 1e3 * np.sqrt(np.nanmean(err**2)))

    assert tcp_mm(fixed) > 10.0
    assert tcp_mm(adapted) < 5.0


def test_trunk_process_noise_kept_where_the_model_fits(
    session_factory: Callable[..., SyntheticSession], offset_of: Callable[[SyntheticSession], int]
) -> None:
    s = session_factory(20.0, 0)
    kw: dict[str, Any] = {"leap2kinect": s.truth.leap2kinect, "clock_offset_ns": offset_of(s)}
    adapted = process_session(s.kinect, s.leap, **kw)
    fixed = process_session(
        s.kinect, s.leap, **kw, config=ProcessingConfig(trunk_max_gated_fraction=1.0)
    )
    assert adapted.summary.process_noise_torso == ProcessingConfig().process_noise_torso
    assert np.array_equal(adapted.positions_m, fixed.positions_m, equal_nan=True)
    with pytest.raises(ValueError, match="trunk_max_gated_fraction"):
        ProcessingConfig(trunk_max_gated_fraction=0.0)


def test_trunk_process_noise_kept_where_the_trunk_is_noisier_not_faster(
    session_factory: Callable[..., SyntheticSession], offset_of: Callable[[SyntheticSession], int]
) -> None:
    """Kinect trunk noise 1.2x the model's: the test fires, but the most likely process
    noise stays near the still subject's (3e-4 against the default 1e-4 on seeds 0-2,
    where a trunk swaying 6 deg at 0.6 Hz gives 0.3): raising it toward the arms' would
    let the body frame follow the noise (TCP 9 mm instead of 4)."""
    s = session_factory(20.0, 0, kinect=KinectSimConfig(noise_hand_m=0.035, noise_spine_m=0.006))
    r = process_session(
        s.kinect, s.leap, leap2kinect=s.truth.leap2kinect, clock_offset_ns=offset_of(s)
    )
    assert r.summary.process_noise_torso <= 10 * ProcessingConfig().process_noise_torso
    true = s.truth.kinect_truth()["tcp2body"][:, :3, 3]
    err = np.linalg.norm(r.tcp2body[:, :3, 3] - true, axis=1)[r.leap_sees_hand]
    assert 1e3 * np.sqrt(np.nanmean(err**2)) < 5.0
