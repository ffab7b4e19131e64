"""Clock offset between the Kinect and Leap device clocks, against the synthetic ground truth."""

from __future__ import annotations

import dataclasses
from functools import cache
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest
from armcap.calibration import (
    CalibrationError,
    ClockOffset,
    estimate_clock_offset,
    kinect_skeleton_points,
    leap_skeleton_points,
)
from armcap.capture import SyntheticSession, TrackingState, generate_session
from armcap.configs import CalibrationConfig, KinectSimConfig, LeapSimConfig, SyntheticConfig


@cache
def _session(seed: int, duration_s: float = 60.0, **leap: Any) -> SyntheticSession:
    return generate_session(
        SyntheticConfig(duration_s=duration_s, seed=seed, leap=LeapSimConfig(**leap))
    )


def _points(
    session: SyntheticSession,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    kp, states = kinect_skeleton_points(session.kinect.positions_m, session.kinect.tracking_state)
    kp = np.where((states == TrackingState.Tracked)[..., None], kp, np.nan)
    lp = leap_skeleton_points(
        session.leap.wrist_m, session.leap.palm_position_m, session.leap.finger_tips_m
    )
    return kp, lp


def _true_offset_ns(session: SyntheticSession, reference_leap_ns: int) -> float:
    """kinect_device − leap_device at the instant the Leap clock reads reference_leap_ns."""
    truth = session.truth
    t_s: float = truth.true_s_from_leap_device_ns(np.array([reference_leap_ns]))[0]
    return truth.kinect_clock_offset_ns + t_s * 1e9 - reference_leap_ns


def _estimate(session: SyntheticSession, **kwargs: Any) -> ClockOffset:
    kp, lp = _points(session)
    return estimate_clock_offset(
        session.kinect.device_time_ns,
        kp,
        session.leap.device_time_ns,
        lp,
        leap_weights=session.leap.confidence,
        **kwargs,
    )


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_offset_within_5_ms_of_truth(seed: int) -> None:
    session = _session(seed)
    clock = _estimate(session)
    error_ms = (clock.offset_ns - _true_offset_ns(session, clock.reference_leap_ns)) / 1e6
    assert abs(error_ms) < 5.0
    assert clock.converged and clock.peak_correlation > 0.8
    # the default clocks differ by about 2259 s: the whole lag range was searched
    assert abs(clock.offset_ns - 2_258_889_000_000) < 2_000_000_000


def test_speed_alone_is_coarser_but_close() -> None:
    session = _session(0)
    clock = _estimate(session, refine_by_positions=False)
    error_ms = (clock.offset_ns - _true_offset_ns(session, clock.reference_leap_ns)) / 1e6
    assert abs(error_ms) < 30.0
    assert clock.method == "speed-correlation"


def test_host_time_prior_and_window() -> None:
    session = _session(1)
    k, lp = session.kinect, session.leap
    prior = int(
        np.median(k.device_time_ns - k.host_time_ns)
        - np.median(lp.device_time_ns - lp.host_time_ns)
    )
    clock = _estimate(session, initial_offset_ns=prior, search_window_s=0.5)
    error_ms = (clock.offset_ns - _true_offset_ns(session, clock.reference_leap_ns)) / 1e6
    assert abs(error_ms) < 5.0
    # a window that excludes the truth cannot find it
    with pytest.raises(CalibrationError, match="no lag within the search window"):
        _estimate(session, initial_offset_ns=prior + 10**11, search_window_s=0.5)


def test_offset_of_several_seconds_and_its_direction() -> None:
    session = _session(2)
    kp, lp = _points(session)
    base = _estimate(session)
    shift = 7_250_000_000  # the Leap clock reads 7.25 s earlier
    clock = estimate_clock_offset(
        session.kinect.device_time_ns, kp, session.leap.device_time_ns - shift, lp
    )
    # Kinect minus Leap grows by exactly the shift; no drift is fitted, so the reference
    # instant does not matter
    assert not clock.drift_fitted
    assert abs(clock.offset_ns - base.offset_ns - shift) < 3_000_000
    assert clock.reference_leap_ns == pytest.approx(base.reference_leap_ns - shift, abs=5e7)


def test_long_leap_gaps() -> None:
    """Dropouts of 1-3 s, several per minute: the masked correlation ignores them."""
    session = _session(3, dropout_rate_hz=0.08, dropout_duration_s=(1.0, 3.0))
    assert (~session.leap.present).mean() > 0.1
    clock = _estimate(session)
    error_ms = (clock.offset_ns - _true_offset_ns(session, clock.reference_leap_ns)) / 1e6
    assert abs(error_ms) < 5.0


def test_drift_over_a_long_session() -> None:
    """600 ppm over 2 min is 72 ms end to end: only a drift fit keeps both ends right."""
    session = generate_session(
        SyntheticConfig(
            duration_s=120.0,
            seed=4,
            kinect=KinectSimConfig(noise_hand_m=0.01),
            leap=LeapSimConfig(drift_ppm=600.0),
        )
    )
    clock = _estimate(session, fit_drift=True)
    assert clock.drift_fitted and len(clock.window_offsets_ns) >= 4
    # the Leap clock runs fast, so the Kinect clock runs slow relative to it
    assert clock.drift_ppm == pytest.approx(-600.0, abs=60.0)
    lt = session.leap.device_time_ns
    for leap_ns in (int(lt[100]), int(lt[-100])):
        err_ms = (
            clock.kinect_ns_from_leap_ns(leap_ns) - leap_ns - _true_offset_ns(session, leap_ns)
        ) / 1e6
        assert abs(err_ms) < 5.0


def test_clock_offset_maps_invert() -> None:
    clock = ClockOffset(offset_ns=-123_456_789_012, drift_ppm=37.5, reference_leap_ns=5 * 10**12)
    leap = np.array([5 * 10**12 - 10**11, 5 * 10**12, 5 * 10**12 + 3 * 10**11])
    back = clock.leap_ns_from_kinect_ns(clock.kinect_ns_from_leap_ns(leap))
    assert np.abs(back - leap).max() <= 1
    assert clock.kinect_ns_from_leap_ns(5 * 10**12) == 5 * 10**12 - 123_456_789_012


def test_bad_input_messages() -> None:
    session = _session(0)
    kp, lp = _points(session)
    kt, lt = session.kinect.device_time_ns, session.leap.device_time_ns
    with pytest.raises(CalibrationError, match="kinect: times must be a 1-D array of int"):
        estimate_clock_offset(kt.astype(float), kp, lt, lp)
    with pytest.raises(CalibrationError, match=r"leap: points must have shape"):
        estimate_clock_offset(kt, kp, lt, lp[:-1])
    bad = kt.copy()
    bad[10] = bad[9]
    with pytest.raises(CalibrationError, match="kinect: frame 10: time stamps are not strictly"):
        estimate_clock_offset(bad, kp, lt, lp)
    with pytest.raises(CalibrationError, match="same points in the same order"):
        estimate_clock_offset(kt, kp[:, :2], lt, lp)
    with pytest.raises(CalibrationError, match="seen by both"):
        estimate_clock_offset(kt, kp, lt, np.full_like(lp, np.nan))


def test_periodic_motion_is_flagged() -> None:
    """A pure sinusoid has a correlation peak every period: not converged, with a warning."""
    t = np.arange(0, 40.0, 1 / 30)
    x = np.stack([0.2 * np.sin(2 * np.pi * 0.5 * t), np.zeros_like(t), np.ones_like(t)], axis=1)
    tl = np.arange(0, 40.0, 1 / 100)
    xl = np.stack([0.2 * np.sin(2 * np.pi * 0.5 * tl), np.zeros_like(tl), np.ones_like(tl)], axis=1)
    with pytest.warns(UserWarning, match="ambiguous"):
        clock = estimate_clock_offset(
            (t * 1e9).astype(np.int64),
            x,
            (tl * 1e9).astype(np.int64),
            xl,
            refine_by_positions=False,
        )
    assert not clock.converged
    assert clock.second_peak_ratio > 0.9


def test_config_fields_are_used() -> None:
    session = _session(0)
    cfg = dataclasses.replace(CalibrationConfig(), clock_min_overlap_s=1000.0)
    with pytest.raises(CalibrationError, match="clock_min_overlap_s"):
        _estimate(session, config=cfg)
