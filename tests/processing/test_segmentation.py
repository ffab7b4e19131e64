"""segment_motions: rest-to-rest motions against synthetic ground truth and edge cases."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pytest
from armcap.capture import FrameSource, KinectJoint, SyntheticSession, generate_session
from armcap.configs import DatasetConfig, ProcessingConfig, SyntheticConfig
from armcap.processing import (
    ArmJointAngles,
    JointFlag,
    MotionSegment,
    ProcessedSession,
    arm_joint_angles,
    arm_points_in_body,
    leap_turn_quat_wxyz,
    process_session,
    segment_motions,
    shoulder_in_body,
    tcp_axis_points_m,
    tcp_leap_seen,
    tcp_sigma_m,
    tcp_speed_m_s,
)
from armcap.processing import _segmentation as segmentation
from armcap.processing._errors import ProcessingError
from armcap.processing._segmentation import _bend_matrix, _floor_sigma_m, _rest_noise_m2

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
#: Times (ns), processed TCP, true boundaries (int ns) and true TCP (:func:`_processed_tcp`).
ProcessedTcp = tuple[IntArray, FloatArray, IntArray, FloatArray]

CONFIG = DatasetConfig()
#: The processing config whose smoother ``armcap dataset segment`` hands to segment_motions.
SMOOTHER = ProcessingConfig()


def _min_jerk_track(
    spans_s: Sequence[tuple[float, float]],
    *,
    rate_hz: float = 30.0,
    duration_s: float = 8.0,
    amplitude_m: float = 0.25,
) -> tuple[IntArray, FloatArray]:
    t_ns = np.arange(0, int(duration_s * 1e9), int(1e9 / rate_hz), dtype=np.int64)
    t = t_ns / 1e9
    x = np.zeros(t.size)
    for k, (a, b) in enumerate(spans_s):
        s = np.clip((t - a) / (b - a), 0, 1)
        x += (-1) ** k * amplitude_m * s**3 * (10 - 15 * s + 6 * s**2)
    return t_ns, np.column_stack([x, 0.5 * x, np.zeros_like(x)])


def _match(found: Sequence[MotionSegment], truth_ns: IntArray | FloatArray) -> FloatArray:
    """Per true segment the (start, end) errors in ms; asserts a one-to-one match."""
    assert len(found) == len(truth_ns), (len(found), len(truth_ns))
    errors: list[float] = []
    for (a, b), seg in zip(truth_ns, found, strict=True):
        assert seg.start_ns < b and seg.end_ns > a
        errors += [abs(seg.start_ns - a) / 1e6, abs(seg.end_ns - b) / 1e6]
    return np.array(errors)


def _truth_tcp(seed: int, duration_s: float = 16.0) -> tuple[IntArray, FloatArray, IntArray]:
    session = generate_session(SyntheticConfig(duration_s=duration_s, seed=seed))
    truth = session.truth
    t = truth.kinect_t_s
    tcp = truth.motion.evaluate(t)["tcp2body"][:, :3, 3]
    return truth.host_ns_from_true_s(t), tcp, truth.host_ns_from_true_s(truth.segments_s)


def test_min_jerk_reaches_are_found_exactly() -> None:
    spans = [(1.0, 2.2), (3.0, 4.5), (5.1, 6.0)]
    t, p = _min_jerk_track(spans)
    found = segment_motions(t, p, config=CONFIG)
    errors = _match(found, (np.array(spans) * 1e9).astype(np.int64))
    assert errors.max() < 5.0
    assert [s.index for s in found] == [0, 1, 2]
    assert all(s.peak_speed_m_s > 0.2 and s.distance_m > 0.2 for s in found)


def test_progress_is_called_once_per_fitted_run_and_changes_nothing() -> None:
    spans = [(1.0, 2.2), (3.0, 4.5), (5.1, 6.0)]
    t, p = _min_jerk_track(spans)
    calls: list[tuple[int, int]] = []
    found = segment_motions(t, p, config=CONFIG, progress=lambda d, n: calls.append((d, n)))
    assert calls == [(1, 3), (2, 3), (3, 3)]
    assert found == segment_motions(t, p, config=CONFIG)


def test_a_reach_whose_end_the_tracking_lost_is_found() -> None:
    # The TCP is lost (NaN) for 0.5 s from 0.2 s before the second reach's end: longer
    # than segment_max_gap_s, so the speed has a gap there. The fit still finds the end
    # from the frames around the gap; the distance, which needs the position at the end,
    # used to be NaN (no frame within 100 ms of it) and the reach was dropped (synthetic
    # seed 69, processed, below).
    spans = [(1.0, 2.2), (3.0, 4.5), (5.1, 6.0)]
    t, p = _min_jerk_track(spans)
    lost = (t / 1e9 > 4.3) & (t / 1e9 < 4.8)
    p[lost] = np.nan
    assert (lost.sum() - 1) / 30.0 > CONFIG.segment_max_gap_s
    found = segment_motions(t, p, config=CONFIG)
    errors = _match(found, (np.array(spans) * 1e9).astype(np.int64))
    assert errors.max() < 5.0
    assert found[1].distance_m == pytest.approx(0.25 * np.hypot(1.0, 0.5), rel=1e-3)


@pytest.mark.parametrize("seed", [0, 3])
def test_true_tcp_of_synthetic_sessions_within_50_ms(seed: int) -> None:
    times, tcp, truth = _truth_tcp(seed)
    errors = _match(segment_motions(times, tcp, config=CONFIG), truth)
    assert errors.max() < 50.0


def test_the_next_reachs_slow_onset_does_not_hold_a_reach_end() -> None:
    # Seed 290's true TCP: reach 3 (7.12-8.84 s, 27 mm, peak 35 mm/s) rests 0.42 s before
    # the next reach, whose speed crosses the start threshold 0.15 s after it began (0.4 mm
    # on). The fit window reached up to that crossing, and reach 3 ended 378 ms late; it
    # now ends where the next reach's first guess starts.
    times, tcp, truth = _truth_tcp(290, duration_s=30.0)
    errors = _match(segment_motions(times, tcp, config=CONFIG), truth)
    assert errors.max() < 5.0
    before_next = times < truth[4, 0]  # the same data without the next reach
    alone = segment_motions(times[before_next], tcp[before_next], config=CONFIG)
    assert alone[3].end_ns == pytest.approx(
        segment_motions(times, tcp, config=CONFIG)[3].end_ns, abs=2e6
    )


@pytest.mark.parametrize("order", [2, 3])
def test_bend_matrix_is_the_integral_of_the_squared_derivative(order: int) -> None:
    poly = np.polynomial.Polynomial(np.random.default_rng(order).normal(size=5))
    squared = poly.deriv(order) ** 2
    integral = squared.integ()(1.0) - squared.integ()(0.0)  # exact, over m in [0, 1]
    coef = np.asarray(poly.coef, dtype=np.float64)
    assert coef @ _bend_matrix(4, order=order) @ coef == pytest.approx(integral, rel=1e-12)
    assert not _bend_matrix(4, order=order)[:order].any()  # lower powers are free


@pytest.mark.parametrize("seed", [8, 44, 61])
def test_bend_change_prior_meets_50_ms_on_white_noise_where_the_bend_prior_did_not(
    seed: int,
) -> None:
    # The true TCP plus 1 mm RMS white noise: the bend prior lets a curved path start
    # with almost no speed, so a slow reach's start or end slides by 0.2-0.4 s; a prior
    # on the change of the bend leaves the evenly bent path of a joint-space reach free
    # and pins its ends (seeds 0-95: 1 boundary beyond 50 ms against 47).
    times, tcp, truth = _truth_tcp(seed, duration_s=20.0)
    noisy = tcp + np.random.default_rng(seed).normal(0.0, 1e-3 / np.sqrt(3.0), tcp.shape)
    change = DatasetConfig(segment_path_prior="bend_change")
    assert _match(segment_motions(times, noisy, config=CONFIG), truth).max() > 100.0
    assert _match(segment_motions(times, noisy, config=change), truth).max() < 50.0
    # noise-free, its model error stays as small as the bend prior's (worst 6.3 ms)
    assert _match(segment_motions(times, tcp, config=change), truth).max() < 10.0


def test_path_prior_scales_must_be_positive() -> None:
    with pytest.raises(ValueError, match="segment_bend_prior: expected > 0"):
        DatasetConfig(segment_bend_prior=0.0)
    with pytest.raises(ValueError, match="segment_bend_change_prior: expected > 0"):
        DatasetConfig(segment_bend_change_prior=-1.0)


def test_tcp_with_3mm_noise_finds_every_segment_and_nothing_else() -> None:
    # The processed TCP: true TCP plus 3 mm white noise per axis at the Kinect rate.
    times, tcp, truth = _truth_tcp(1, duration_s=20.0)
    noisy = tcp + np.random.default_rng(7).normal(0.0, 0.003, tcp.shape)
    errors = _match(segment_motions(times, noisy, config=CONFIG), truth)
    # Measured over 6 seeds x 30 s: median ~15 ms, 90 % within 45 ms, worst ~120 ms.
    assert np.median(errors) < 30.0
    assert errors.max() < 150.0


def _processed(
    seed: int, duration_s: float = 30.0
) -> tuple[SyntheticSession, ProcessedSession, FloatArray]:
    """A synthetic session processed as ``armcap demo`` does (true calibration and clock
    offset): the session, the result, and the true reach boundaries on its time base."""
    session = generate_session(SyntheticConfig(duration_s=duration_s, seed=seed))
    truth = session.truth
    first = int(session.leap.device_time_ns[0])
    t0_s = float(truth.true_s_from_leap_device_ns(np.array([first]))[0])
    offset_ns = int(round(t0_s * 1e9)) + truth.kinect_clock_offset_ns - first
    result = process_session(
        session.kinect, session.leap, leap2kinect=truth.leap2kinect, clock_offset_ns=offset_ns
    )
    truth_ns = np.interp(truth.segments_s, truth.kinect_t_s, result.time_ns.astype(float))
    return session, result, truth_ns


def _processed_tcp(seed: int, duration_s: float = 30.0) -> ProcessedTcp:
    """Times, processed TCP, true boundaries (int ns) and true TCP of :func:`_processed`."""
    session, result, truth_ns = _processed(seed, duration_s)
    truth = session.truth
    true_tcp = truth.motion.evaluate(truth.kinect_t_s)["tcp2body"][:, :3, 3]
    return (
        result.time_ns,
        result.tcp2body[:, :3, 3],
        np.round(truth_ns).astype(np.int64),
        true_tcp,
    )


@pytest.fixture(scope="module")
def processed() -> dict[int, ProcessedTcp]:
    return {seed: _processed_tcp(seed) for seed in (0, 4, 5, 9, 10)}


@pytest.mark.parametrize("seed", [4, 10])
def test_processed_tcp_boundaries_within_50_ms(
    processed: dict[int, ProcessedTcp], seed: int
) -> None:
    # The target, on sessions whose pauses the processing tracks to millimetres.
    times, tcp, truth, _ = processed[seed]
    errors = _match(segment_motions(times, tcp, config=CONFIG), truth)
    assert errors.max() < 50.0


@pytest.mark.parametrize("seed", [0, 5, 9])
def test_processed_tcp_finds_every_reach_and_nothing_else(
    processed: dict[int, ProcessedTcp], seed: int
) -> None:
    # ~2-4 mm TCP error, with centimetre excursions in some pauses (seed 9: two pauses
    # where the speed never falls below the stop threshold, which joined reaches 1-2 and
    # 5-6 into one before the split); the first ~100 ms of a reach move < 1 mm.
    times, tcp, truth, true_tcp = processed[seed]
    assert 1.0 < 1e3 * np.sqrt(np.mean(np.sum((tcp - true_tcp) ** 2, axis=1))) < 5.0
    errors = _match(segment_motions(times, tcp, config=CONFIG), truth)
    # The TCP alone with uniform weights (the CLI fits more: tests/datasets/test_segment.py).
    # Measured over seeds 0-95 (2496 boundaries, body frame "trunk_pose"): median 7.2 ms,
    # 126 beyond 50 ms ("trunk_fit": 9.1 ms, 142); these 3 seeds: worst 407 ms (seed 9,
    # the Kinect-only hand drifting after a reach; 156 ms with "trunk_fit", while the
    # worst over 0-95 went from 1907 to 1913 ms).
    assert np.median(errors) < 20.0
    assert errors.max() < 500.0


def _wobbly_pause_track(wobble_m: float) -> tuple[IntArray, FloatArray]:
    """Two reaches with a pause of 0.9 s in which the TCP swings like tracking error."""
    t_ns, p = _min_jerk_track([(1.0, 2.2), (3.1, 4.3)], duration_s=6.0)
    t = t_ns / 1e9
    inside = (t > 2.2) & (t < 3.1)
    phase = (t[inside] - 2.2) / 0.9
    radius = wobble_m * np.clip(np.minimum(phase, 1 - phase) / 0.15, 0, 1)
    angle = 2 * np.pi * 1.5 * phase
    p = p.copy()
    p[inside, 1] += radius * np.sin(angle)  # a figure of eight across the reach
    p[inside, 2] += radius * np.sin(2 * angle) / 2
    return t_ns, p


def test_error_swing_in_a_pause_does_not_join_two_reaches() -> None:
    t, p = _wobbly_pause_track(0.008)
    grid, speed = tcp_speed_m_s(t, p, smoothing_s=0.1, max_gap_s=0.3)
    pause = (grid > 2.3e9) & (grid < 2.8e9)
    assert speed[pause].max() > CONFIG.segment_start_speed_m_s  # looks like a motion
    # Hysteresis alone (no split) joins the reaches and the swing into one motion, there
    # and back, which then travels too little to count: nothing is found.
    joined = segment_motions(t, p, config=DatasetConfig(segment_split_ratio=0.0))
    assert joined == ()
    found = segment_motions(t, p, config=CONFIG)
    errors = _match(found, np.array([[1.0e9, 2.2e9], [3.1e9, 4.3e9]]).astype(np.int64))
    # Found apart; the swing (8 mm, faster than a reach's start) still drags the inner
    # boundaries (measured 200 and 160 ms; the outer ones 25 and 5 ms).
    assert errors[[0, 3]].max() < 50.0
    assert errors.max() < 300.0


def test_reach_with_two_speed_peaks_is_one_motion() -> None:
    # A slow first sub-movement blending into a faster second: one rest-to-rest motion.
    t_ns = np.arange(0, 5_000_000_000, 33_333_333, dtype=np.int64)
    t = t_ns / 1e9
    s1 = np.clip((t - 1.0) / 0.8, 0, 1)
    s2 = np.clip((t - 1.6) / 0.8, 0, 1)
    x = 0.04 * s1**3 * (10 - 15 * s1 + 6 * s1**2) + 0.15 * s2**3 * (10 - 15 * s2 + 6 * s2**2)
    p = np.column_stack([x, np.zeros_like(x), np.zeros_like(x)])
    grid, speed = tcp_speed_m_s(t_ns, p, smoothing_s=0.1, max_gap_s=0.3)
    inner = (grid > 1.2e9) & (grid < 2.0e9)
    assert np.count_nonzero(np.diff(np.sign(np.diff(speed[inner]))) > 0) >= 1  # a dip
    found = segment_motions(t_ns, p, config=CONFIG)
    assert len(found) == 1
    assert abs(found[0].start_ns - 1.0e9) < 60e6 and abs(found[0].end_ns - 2.4e9) < 60e6


def test_processed_tcp_without_the_bend_prior_drifts_early_and_late(
    processed: dict[int, ProcessedTcp],
) -> None:
    # The failure the prior fixes: a flexible path that barely moves at first explains
    # millimetre drift as an early start (and, mirrored, a late end).
    times, tcp, truth, _ = processed[0]
    loose = DatasetConfig(segment_bend_prior=1e6)
    found = segment_motions(times, tcp, config=loose)
    # each found motion against the true one it overlaps (the first reach's start drifts
    # into the session's first 0.15 s, which leaves it no rest before: it is dropped)
    pairs = [(s, [a, b]) for s in found for a, b in truth if s.start_ns < b and s.end_ns > a]
    assert len(pairs) == len(found) >= len(truth) - 1
    start_ms = np.array([s.start_ns - t[0] for s, t in pairs]) / 1e6
    end_ms = np.array([s.end_ns - t[1] for s, t in pairs]) / 1e6
    assert start_ms.min() < -150.0 and end_ms.max() > 150.0
    # ... and the true TCP still needs none: its pauses are noise-free.
    times, _, truth, true_tcp = processed[0]
    assert _match(segment_motions(times, true_tcp, config=CONFIG), truth).max() < 5.0


def test_rest_noise_is_measured_in_the_pauses() -> None:
    times, tcp, _ = _truth_tcp(2)
    t_s = (times - times[0]) / 1e9
    grid, speed = tcp_speed_m_s(times, tcp, smoothing_s=0.1, max_gap_s=0.3)
    motions = [(a, b) for a, b in _runs_above(speed, 0.02)]
    grid_s = (grid - times[0]) / 1e9
    valid = np.ones(t_s.size, bool)
    assert _rest_noise_m2(t_s, tcp, valid, grid_s, motions, CONFIG) < 1e-20  # at rest: still
    noisy = tcp + np.random.default_rng(3).normal(0.0, 0.002, tcp.shape)
    noise = _rest_noise_m2(t_s, noisy, valid, grid_s, motions, CONFIG)
    assert 0.7 * 0.002**2 < noise < 1.3 * 0.002**2
    assert _rest_noise_m2(t_s, noisy, ~valid, grid_s, motions, CONFIG) == 0.0


def _runs_above(speed: FloatArray, threshold: float) -> list[tuple[int, int]]:
    above = np.concatenate(([False], np.nan_to_num(speed) > threshold, [False]))
    edges = np.flatnonzero(np.diff(above.astype(np.int8)))
    return list(zip(edges[::2], edges[1::2] - 1, strict=True))


def test_motion_in_progress_at_the_first_or_last_frame_is_not_rest_to_rest() -> None:
    t, p = _min_jerk_track([(-0.5, 0.6), (2.0, 3.0), (7.5, 8.5)])
    found = segment_motions(t, p, config=CONFIG)
    assert len(found) == 1
    assert abs(found[0].start_ns - 2.0e9) < 5e6 and abs(found[0].end_ns - 3.0e9) < 5e6


def test_a_reach_that_comes_to_rest_just_before_the_last_frame_is_found() -> None:
    # 0.17 s of rest after it (more than segment_min_pause_s); synthetic seed 48 is where
    # the former rule, counted from the smoothed speed's end, dropped such a reach
    t, p = _min_jerk_track([(2.0, 3.0), (6.9, 7.8)])
    found = segment_motions(t, p, config=CONFIG)
    errors = _match(found, (np.array([(2.0, 3.0), (6.9, 7.8)]) * 1e9).astype(np.int64))
    assert errors.max() < 5.0


def test_min_jerk_extent_inverts_the_speed_profile() -> None:
    from armcap.processing._segmentation import _min_jerk_extent

    t0, t1, peak = 1.0, 2.9, 0.04
    tau = np.array([0.2, 0.7])
    speed = peak * 16 * tau**2 * (1 - tau) ** 2
    a, b = t0 + tau * (t1 - t0)
    assert _min_jerk_extent(a, b, speed[0], speed[1], peak) == pytest.approx((t0, t1))
    assert _min_jerk_extent(a, b, float("nan"), peak, peak) == (a, b)  # no flank: as given


def test_kinect_only_excursion_in_a_pause_is_not_a_motion() -> None:
    # between two Leap-seen reaches, 0.9 s that only the Kinect saw (noise 25 mm) carry a
    # 7 cm excursion there and back, as an occluded Kinect hand does: 2.8 times the
    # Kinect's noise (below segment_min_distance_sigmas, 5), not a motion; without the
    # test it is two
    spans = [(1.0, 2.2), (5.0, 6.2)]
    t, p = _min_jerk_track(spans)
    t_s = t / 1e9
    kinect = (t_s > 2.8) & (t_s < 3.7)
    bump = np.clip((t_s - 2.9) / 0.35, 0, 1) - np.clip((t_s - 3.25) / 0.35, 0, 1)
    p = p.copy()
    p[:, 2] += 0.07 * (3 * bump**2 - 2 * bump**3)
    cfg = ProcessingConfig()
    sigma = np.where(kinect, cfg.kinect_sigma_hand_m, cfg.leap_sigma_m)
    truth = (np.array(spans) * 1e9).astype(np.int64)
    assert _match(segment_motions(t, p, config=CONFIG, sigma_m=sigma), truth).max() < 5.0
    rejected: list[MotionSegment] = []
    segment_motions(t, p, config=CONFIG, sigma_m=sigma, rejected=rejected)
    assert len(rejected) == 2 and all(m.index == -1 for m in rejected)
    assert all(2.8e9 < m.start_ns < m.end_ns < 3.8e9 for m in rejected)
    off = DatasetConfig(segment_min_distance_sigmas=0.0)
    assert len(segment_motions(t, p, config=off, sigma_m=sigma)) == 4
    with pytest.raises(ValueError, match="segment_min_distance_sigmas"):
        DatasetConfig(segment_min_distance_sigmas=-1.0)


def test_rest_only_and_tiny_jitter_give_no_segments() -> None:
    t = np.arange(0, 5_000_000_000, 33_333_333, dtype=np.int64)
    still = np.tile([0.3, 0.1, 0.2], (t.size, 1))
    assert segment_motions(t, still, config=CONFIG) == ()
    jitter = still + np.random.default_rng(0).normal(0, 0.001, still.shape)
    assert segment_motions(t, jitter, config=CONFIG) == ()


def test_long_gap_ends_motion_and_nan_frames_are_tolerated() -> None:
    spans = [(1.0, 2.2), (3.0, 4.5)]
    t, p = _min_jerk_track(spans)
    p = p.copy()
    p[10:14] = np.nan  # a short gap at rest
    found = segment_motions(t, p, config=CONFIG)
    assert len(found) == 2
    grid, speed = tcp_speed_m_s(t, p, smoothing_s=0.1, max_gap_s=0.05)
    assert np.isnan(speed[(grid >= t[10]) & (grid <= t[13])]).all()


def test_min_duration_and_min_distance_drop_blips() -> None:
    t, p = _min_jerk_track([(1.0, 1.25)], amplitude_m=0.004)
    assert segment_motions(t, p, config=CONFIG) == ()


def test_bad_inputs_name_the_problem() -> None:
    t = np.array([0, 10, 10, 20], dtype=np.int64)
    with pytest.raises(ProcessingError, match="not strictly increasing at frame 2"):
        segment_motions(t, np.zeros((4, 3)), config=CONFIG)
    with pytest.raises(ProcessingError, match=r"expected shape \(3, 3\)"):
        segment_motions(np.arange(3), np.zeros((3, 2)), config=CONFIG)
    with pytest.raises(ValueError, match="segment_stop_speed_m_s must not exceed"):
        DatasetConfig(segment_start_speed_m_s=0.01, segment_stop_speed_m_s=0.02)


# -- per-frame noise (sigma_m) ----------------------------------------------------------


def test_tcp_sigma_follows_the_leap_flags_of_the_tcp_joints() -> None:
    flags = np.zeros((4, 25), dtype=np.uint8)
    tip, thumb = int(KinectJoint.HandTipRight), int(KinectJoint.ThumbRight)
    flags[0, [tip, thumb]] = JointFlag.LEAP
    flags[1, tip] = JointFlag.LEAP  # the thumb from the Kinect alone: Kinect noise
    flags[2, [tip, thumb]] = JointFlag.LEAP | JointFlag.INTERPOLATED
    flags[3, [int(KinectJoint.HandTipLeft), int(KinectJoint.ThumbLeft)]] = JointFlag.LEAP
    cfg = ProcessingConfig()
    leap, kinect = cfg.leap_sigma_m, cfg.kinect_sigma_hand_m
    np.testing.assert_array_equal(
        tcp_sigma_m(flags, arm="right", config=cfg), [leap, kinect, leap, kinect]
    )
    np.testing.assert_array_equal(
        tcp_sigma_m(flags, arm="left", config=cfg), [kinect, kinect, kinect, leap]
    )
    np.testing.assert_array_equal(tcp_leap_seen(flags, arm="right"), [True, False, True, False])
    with pytest.raises(ProcessingError, match=r"joint_flags: expected shape \(n, 25\)"):
        tcp_sigma_m(flags[:, :10], arm="right", config=cfg)
    with pytest.raises(ProcessingError, match="arm: expected 'right' or 'left', got 'up'"):
        tcp_sigma_m(flags, arm="up", config=cfg)


def test_tcp_and_arm_point_sigma_grow_where_the_kinect_was_not_sure() -> None:
    # Frames only the Kinect saw, with the fused confidence below 1 (an Inferred sample,
    # 0.5, or a bridged gap): its noise times kinect_inferred_factor, as the smoother has
    # it; where the Leap contributed, the Leap's noise whatever the Kinect's state.
    n = 4
    tip, thumb = int(KinectJoint.HandTipRight), int(KinectJoint.ThumbRight)
    flags = np.zeros((n, 25), dtype=np.uint8)
    flags[3, [tip, thumb]] = JointFlag.LEAP
    confidence = np.ones((n, 25))
    confidence[1, thumb] = 0.5  # Inferred
    confidence[2, tip] = 0.25  # bridged
    confidence[3, [tip, thumb]] = 0.5
    cfg = ProcessingConfig(kinect_inferred_factor=4.0)
    kinect, leap = cfg.kinect_sigma_hand_m, cfg.leap_sigma_m
    np.testing.assert_allclose(
        tcp_sigma_m(flags, arm="right", config=cfg, confidence=confidence),
        [kinect, 4 * kinect, 4 * kinect, leap],
    )
    np.testing.assert_allclose(  # the left arm's joints were sure
        tcp_sigma_m(flags, arm="left", config=cfg, confidence=confidence), [kinect] * n
    )
    elbow, wrist = int(KinectJoint.ElbowRight), int(KinectJoint.WristRight)
    confidence[0, elbow] = confidence[0, wrist] = 0.5
    flags[0, wrist] = JointFlag.LEAP
    joints = np.random.default_rng(1).normal(0, 0.3, (n, 25, 3))
    body2kinect = np.tile(np.eye(4), (n, 1, 1))
    _, sure = arm_points_in_body(joints, body2kinect, flags, arm="right", config=cfg)
    _, unsure = arm_points_in_body(
        joints, body2kinect, flags, arm="right", config=cfg, confidence=confidence
    )
    expected = sure.copy()
    expected[0, 0] *= 4.0  # the elbow, Kinect only; the wrist had the Leap
    np.testing.assert_allclose(unsure, expected)
    with pytest.raises(ProcessingError, match=r"expected shape \(4, 25\), got \(4, 3\)"):
        tcp_sigma_m(flags, arm="right", config=cfg, confidence=confidence[:, :3])
    with pytest.raises(ProcessingError, match=r"confidence: expected shape \(4, 25\)"):
        arm_points_in_body(
            joints, body2kinect, flags, arm="right", config=cfg, confidence=confidence[:2]
        )


def test_uniform_sigma_changes_nothing() -> None:
    # In the fit only ratios matter: a constant sigma is the default behaviour, exactly,
    # unless the noise floor of the speed (absolute: 2 sigma per second) cuts a motion.
    t, p = _min_jerk_track([(1.0, 2.2), (3.0, 4.5)])
    p = p + np.random.default_rng(3).normal(0, 0.002, p.shape)
    p[10] = np.nan
    sigma = np.full(t.size, 0.04)
    sigma[10] = np.nan  # allowed where the position is missing
    no_floor = dataclasses.replace(CONFIG, segment_noise_floor_sigmas=0.0)
    assert segment_motions(t, p, config=no_floor, sigma_m=sigma) == segment_motions(
        t, p, config=no_floor
    )


def test_bad_sigma_is_a_clear_error() -> None:
    t, p = _min_jerk_track([(1.0, 2.2)])
    with pytest.raises(
        ProcessingError, match=rf"sigma_m: expected shape \({t.size},\), got \(3,\)"
    ):
        segment_motions(t, p, config=CONFIG, sigma_m=np.ones(3))
    sigma = np.ones(t.size)
    sigma[7] = 0.0
    with pytest.raises(ProcessingError, match="sigma_m: frame 7 has a position but sigma 0.0"):
        segment_motions(t, p, config=CONFIG, sigma_m=sigma)


def test_biased_kinect_only_frames_in_a_pause_weigh_less() -> None:
    # A reach ends at 2.2 s; in the pause after it, 0.4 s of frames (Kinect only) carry a
    # bias growing from 0 to 1 cm. Weighted by their noise they no longer drag the end.
    spans = [(1.0, 2.2), (4.0, 5.2)]
    t, p = _min_jerk_track(spans)
    p = p + np.random.default_rng(5).normal(0, 0.001, p.shape)
    t_s = t / 1e9
    bad = (t_s > 2.2) & (t_s < 2.6)
    p[bad, 0] += 0.01 * (t_s[bad] - 2.2) / 0.4
    sigma = np.where(bad, ProcessingConfig().kinect_sigma_hand_m, ProcessingConfig().leap_sigma_m)
    truth = (np.array(spans) * 1e9).astype(np.int64)
    weighted = _match(segment_motions(t, p, config=CONFIG, sigma_m=sigma), truth)
    uniform = _match(segment_motions(t, p, config=CONFIG), truth)
    assert weighted[1] < 20.0 < uniform[1]  # the first reach's end
    assert weighted.max() < 20.0


def test_processed_tcp_with_leap_flags_meets_50_ms_where_uniform_did_not() -> None:
    # Seed 7: the Leap lost the hand around reaches 5 and 6; the Kinect-only hand in the
    # pause between them put a boundary 0.4 s off without the per-frame noise.
    _, result, truth_ns = _processed(7)
    tcp = np.where(result.valid_tcp[:, None], result.tcp_position_m, np.nan)
    sigma = tcp_sigma_m(result.joint_flags, arm=result.arm, config=ProcessingConfig())
    assert 0 < np.mean(sigma > ProcessingConfig().leap_sigma_m) < 0.2  # some Kinect-only
    weighted = _match(segment_motions(result.time_ns, tcp, config=CONFIG, sigma_m=sigma), truth_ns)
    uniform = _match(segment_motions(result.time_ns, tcp, config=CONFIG), truth_ns)
    assert weighted.max() < 50.0
    assert uniform.max() > 200.0


def _joint_fit_inputs(
    result: ProcessedSession, *, confidence: bool = True
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """TCP sigma, extra points and their sigma as ``armcap dataset segment`` builds them
    (without ``confidence``: every Kinect sample weighed as Tracked)."""
    sigma, points, points_sigma = _sigma_and_points(result, confidence=confidence)
    axes = tcp_axis_points_m(np.where(result.valid_tcp[:, None], result.tcp_quat_wxyz, np.nan))
    extra = np.concatenate([points, axes], axis=1)
    extra_sigma = np.concatenate([points_sigma, np.repeat(sigma[:, None], 3, axis=1)], axis=1)
    return sigma, extra, extra_sigma


def _sigma_and_points(
    result: ProcessedSession, *, confidence: bool = True
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """TCP sigma, the arm points in the body frame and their sigma, as the CLI's."""
    cfg = ProcessingConfig()
    conf = result.confidence if confidence else None
    sigma = tcp_sigma_m(result.joint_flags, arm=result.arm, config=cfg, confidence=conf)
    points, points_sigma = arm_points_in_body(
        result.positions_m,
        result.body2kinect,
        result.joint_flags,
        arm=result.arm,
        config=cfg,
        confidence=conf,
    )
    return sigma, points, points_sigma


def _arm_joints(result: ProcessedSession, *, confidence: bool = True) -> ArmJointAngles:
    """The arm's joint angles as ``armcap dataset segment`` estimates them."""
    sigma, points, points_sigma = _sigma_and_points(result, confidence=confidence)
    valid = result.valid_tcp[:, None]
    return arm_joint_angles(
        shoulder_in_body(result.positions_m, result.body2kinect, arm=result.arm),
        points,
        points_sigma,
        np.where(valid, result.tcp_position_m, np.nan),
        np.where(valid, result.tcp_quat_wxyz, np.nan),
        sigma,
        arm=result.arm,
    )


def _segment_as_the_cli(
    result: ProcessedSession,
    config: DatasetConfig = CONFIG,
    *,
    confidence: bool = True,
    smoother: ProcessingConfig | None = SMOOTHER,
) -> tuple[MotionSegment, ...]:
    """segment_motions on a processed session as ``armcap dataset segment`` runs it
    (``smoother`` None: the noise floor from the frames' own noise)."""
    tcp = np.where(result.valid_tcp[:, None], result.tcp_position_m, np.nan)
    sigma, extra, extra_sigma = _joint_fit_inputs(result, confidence=confidence)
    joints = _arm_joints(result, confidence=confidence) if config.segment_joint_refinement else None
    return segment_motions(
        result.time_ns,
        tcp,
        config=config,
        sigma_m=sigma,
        extra_positions_m=extra,
        extra_sigma_m=extra_sigma,
        arm_joints=joints,
        elbow_index=0,
        turn_quat_wxyz=_turn_quat(result),
        smoother=smoother,
    )


def _turn_quat(result: ProcessedSession) -> FloatArray:
    """The TCP's orientation where the Leap saw the hand (NaN elsewhere), as the CLI's."""
    seen = tcp_leap_seen(result.joint_flags, arm=result.arm) & result.valid_tcp
    return leap_turn_quat_wxyz(result.tcp_quat_wxyz, seen)


def _processed_file(
    tmp_path: Path, *, seed: int, duration_s: float
) -> tuple[Path, ProcessedSession]:
    """A synthetic session recorded and processed to ``tmp_path/processed.mcap`` as the
    CLI's users make one: the file and the processing result."""
    from armcap.capture import record_session
    from armcap.configs import CaptureConfig
    from armcap.processing import process_file

    session = generate_session(SyntheticConfig(duration_s=duration_s, seed=seed))
    raw, out = tmp_path / "raw.mcap", tmp_path / "processed.mcap"
    sources: list[FrameSource] = [session.kinect_source(), session.leap_source()]
    record_session(sources, raw, config=CaptureConfig(fsync=False))
    return out, process_file(raw, out, leap2kinect=session.truth.leap2kinect, fsync=False)


def test_dataset_segment_weighs_the_tcp_by_the_fused_joint_flags(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # `armcap dataset segment` on a processed file reads /fused/joints' Leap flags and the
    # elbow, wrist and hand (into the body frame of /derived/body_frame) and segments
    # exactly as segment_motions does with tcp_sigma_m and arm_points_in_body.
    import json

    from armcap._cli import main

    out, result = _processed_file(tmp_path, seed=7, duration_s=30.0)
    assert main(["dataset", "segment", str(out), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert "weighted by the Leap flags of /fused/joints" in data["source"]
    assert "fitted with its elbow, wrist and hand and the TCP's orientation" in data["source"]
    assert "then refined in joint space (the arm model by inverse kinematics" in data["source"]
    tcp = np.where(result.valid_tcp[:, None], result.tcp_position_m, np.nan)
    sigma, _, _ = _joint_fit_inputs(result)
    expected = _segment_as_the_cli(result)
    tcp_only = segment_motions(result.time_ns, tcp, config=CONFIG, sigma_m=sigma)
    uniform = segment_motions(result.time_ns, tcp, config=CONFIG)
    got = [(s["start_ns"], s["end_ns"]) for s in data["segments"]]
    assert got == [(s.start_ns, s.end_ns) for s in expected]
    assert got != [(s.start_ns, s.end_ns) for s in tcp_only]
    assert got != [(s.start_ns, s.end_ns) for s in uniform]
    # the joint-space refinement is on by default, and off by the config
    without = DatasetConfig(segment_joint_refinement=False)
    points_fit = [(s.start_ns, s.end_ns) for s in _segment_as_the_cli(result, without)]
    assert got != points_fit
    off = tmp_path / "off.toml"
    off.write_text("[datasets]\nsegment_joint_refinement = false\n")
    assert main(["dataset", "segment", str(out), "--json", "--config", str(off)]) == 0
    data = json.loads(capsys.readouterr().out)
    assert "joint space" not in data["source"]
    assert [(s["start_ns"], s["end_ns"]) for s in data["segments"]] == points_fit


def test_dataset_segment_takes_the_noise_model_the_file_was_processed_with(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    # A file processed with its own [processing] config: the segmentation's frame noises
    # and its noise floor's smoother are that config's (the file's armcap.processing
    # record), not the command's defaults.
    import json

    import armcap.processing
    from armcap._cli import main
    from armcap.capture import record_session
    from armcap.configs import CaptureConfig
    from armcap.processing import process_file

    session = generate_session(SyntheticConfig(duration_s=12.0, seed=4))
    raw, out = tmp_path / "raw.mcap", tmp_path / "processed.mcap"
    record_session(
        [session.kinect_source(), session.leap_source()], raw, config=CaptureConfig(fsync=False)
    )
    custom = ProcessingConfig(leap_sigma_m=0.003, process_noise=20.0)
    process_file(raw, out, leap2kinect=session.truth.leap2kinect, config=custom, fsync=False)
    seen: list[object] = []
    segment = armcap.processing.segment_motions

    def spy(*args: object, **kwargs: object) -> tuple[MotionSegment, ...]:
        seen.append(kwargs["smoother"])
        seen.append(kwargs["sigma_m"])
        return segment(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(armcap.processing, "segment_motions", spy)
    assert main(["dataset", "segment", str(out), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert "(the noise model the file was processed with)" in data["source"]
    assert seen[0] == custom
    sigma = np.asarray(seen[1])
    assert np.isclose(np.nanmin(sigma), custom.leap_sigma_m)  # the Leap-seen frames'


def test_segment_noise_model_falls_back_to_the_config_and_says_why() -> None:
    from types import SimpleNamespace

    from armcap._cli_dataset import _processing_config_of
    from armcap.processing import METADATA_PROCESSING

    fallback = ProcessingConfig(process_noise=7.0)

    def of(record: dict[str, str] | None) -> tuple[ProcessingConfig, str]:
        reader = SimpleNamespace(metadata={} if record is None else {METADATA_PROCESSING: record})
        return _processing_config_of(reader, fallback)

    cfg, why = of(None)
    assert cfg is fallback and why.endswith("the file has no record")
    cfg, why = of({"config_toml": "[processing]\nprocess_noise = 3.0\n"})
    assert cfg == ProcessingConfig(process_noise=3.0)
    cfg, why = of({"config_toml": "[processing]\nfuture_key = 1\n"})
    assert cfg is fallback
    assert "'armcap.processing' config is unreadable" in why and "future_key" in why
    cfg, why = of({"config_toml": "[processing\n"})
    assert cfg is fallback and "unreadable" in why


def test_dataset_segment_without_joint_angles_says_why_and_keeps_the_points_fit(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    # Where the inverse kinematics cannot run (here: made to fail as it does when no
    # frame has every point), the command says so and segments with the points' fit.
    import json

    import armcap.processing
    from armcap._cli import main

    out, result = _processed_file(tmp_path, seed=4, duration_s=12.0)

    def fail(*args: object, **kwargs: object) -> ArmJointAngles:
        raise ProcessingError("arm_joint_angles: no frame has the shoulder (test)")

    monkeypatch.setattr(armcap.processing, "arm_joint_angles", fail)
    assert main(["dataset", "segment", str(out), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert "; not refined in joint space (arm_joint_angles: no frame has" in data["source"]
    without = DatasetConfig(segment_joint_refinement=False)
    expected = [(s.start_ns, s.end_ns) for s in _segment_as_the_cli(result, without)]
    assert [(s["start_ns"], s["end_ns"]) for s in data["segments"]] == expected
    assert not any(s["joint_space"] for s in data["segments"])


# -- joint fit of several arm points (extra_positions_m) --------------------------------


def test_arm_points_are_the_fused_elbow_wrist_and_hand_in_the_body_frame() -> None:
    rng = np.random.default_rng(2)
    n = 5
    joints = rng.normal(0, 0.3, (n, 25, 3))
    angle = rng.uniform(-np.pi, np.pi, n)
    body2kinect = np.tile(np.eye(4), (n, 1, 1))
    body2kinect[:, 0, 0], body2kinect[:, 0, 1] = np.cos(angle), -np.sin(angle)
    body2kinect[:, 1, 0], body2kinect[:, 1, 1] = np.sin(angle), np.cos(angle)
    body2kinect[:, :3, 3] = rng.normal(0, 1, (n, 3))
    flags = np.zeros((n, 25), dtype=np.uint8)
    flags[1, int(KinectJoint.WristLeft)] = JointFlag.LEAP
    cfg = ProcessingConfig()
    points, sigma = arm_points_in_body(joints, body2kinect, flags, arm="left", config=cfg)
    idx = [int(KinectJoint[j]) for j in ("ElbowLeft", "WristLeft", "HandLeft")]
    homogeneous = np.concatenate([joints[:, idx], np.ones((n, 3, 1))], axis=2)
    expected = np.einsum("nij,nkj->nki", np.linalg.inv(body2kinect), homogeneous)[..., :3]
    np.testing.assert_allclose(points, expected, atol=1e-12)
    assert sigma.shape == (n, 3)
    # The smoother's noises: the Kinect's along the arm (elbow 0.4, wrist 0.6, hand 0.8
    # of the way from the spine's 5 mm to the hand tip's 25 mm), fused with the Leap
    # wrist's (1.5 times the palm's 2 mm) where the Leap contributed.
    kinect = np.array([0.013, 0.017, 0.021])
    np.testing.assert_allclose(np.delete(sigma, 1, axis=0), np.tile(kinect, (n - 1, 1)))
    np.testing.assert_allclose(sigma[1], [0.013, (0.017**-2 + 0.003**-2) ** -0.5, 0.021])
    with pytest.raises(ProcessingError, match=r"body2kinect: expected shape \(5, 4, 4\)"):
        arm_points_in_body(joints, body2kinect[:4], flags, arm="left", config=cfg)
    with pytest.raises(ProcessingError, match="arm: expected 'right' or 'left', got 'up'"):
        arm_points_in_body(joints, body2kinect, flags, arm="up", config=cfg)


def test_joint_fit_on_true_arm_points_stays_exact() -> None:
    # The true TCP with the true elbow, wrist and hand: one (start, end) fits all exactly.
    session = generate_session(SyntheticConfig(duration_s=16.0, seed=0))
    truth = session.truth
    ev = truth.motion.evaluate(truth.kinect_t_s)
    world2body = np.linalg.inv(ev["body2world"])
    idx = [int(KinectJoint[j]) for j in ("ElbowRight", "WristRight", "HandRight")]
    points = np.einsum("nij,nkj->nki", world2body[:, :3, :3], ev["joints_m"][:, idx])
    points += world2body[:, None, :3, 3]
    times = truth.host_ns_from_true_s(truth.kinect_t_s)
    found = segment_motions(
        times, ev["tcp2body"][:, :3, 3], config=CONFIG, extra_positions_m=points
    )
    assert _match(found, truth.host_ns_from_true_s(truth.segments_s)).max() < 5.0


def _signed_errors_s(found: Sequence[MotionSegment], truth_ns: FloatArray) -> FloatArray:
    """(start, end) errors in seconds, signed, per true segment (one-to-one)."""
    assert len(found) == len(truth_ns)
    return np.array([[(s.start_ns - a) / 1e9, (s.end_ns - b) / 1e9] for s, (a, b) in zip(
        found, truth_ns, strict=True)])  # fmt: skip


def test_boundary_standard_errors_match_the_errors_against_ground_truth() -> None:
    # The standard error of each refined start and end (the curvature of the joint-space
    # fit's cost, the angles' noise in the pauses, frames correlated over
    # segment_joint_noise_correlation_s) against the boundaries' true errors, on processed
    # sessions fitted as the CLI fits. Measured on seeds 0-95 (2496 boundaries): median
    # |z| 0.64 (0.67 for a normal), |z| > 2 3.9 % (4.6), |z| > 3 0.68 % (0.27): the tails
    # heavier than normal; since the joint fit's standard errors are scaled by the root of
    # its reduced chi-square where above 1: 0.56, 1.8 %, 0.12 %, conservative in the bulk,
    # the tails within a normal's. These seeds: 0.47, 3.2 %, 0.6 % (1 of 158), RMS 0.84.
    z: list[FloatArray] = []
    sigma_ms: list[FloatArray] = []
    for seed in range(6):
        _, result, truth_ns = _processed(seed)
        found = _segment_as_the_cli(result)
        sigma_s = np.array([[s.start_sigma_s, s.end_sigma_s] for s in found])
        z.append((_signed_errors_s(found, truth_ns) / sigma_s).ravel())
        sigma_ms.append(1e3 * sigma_s.ravel())
    abs_z, sigmas = np.abs(np.concatenate(z)), np.concatenate(sigma_ms)
    assert np.all(np.isfinite(abs_z)) and abs_z.size > 150
    assert 0.4 < np.median(abs_z) < 0.9
    assert 0.7 < np.sqrt(np.mean(abs_z**2)) < 1.4
    assert np.mean(abs_z > 3.0) < 0.03
    assert 3.0 < np.median(sigmas) < 10.0  # measured 5.1 ms on seeds 0-95 and on these


@pytest.mark.parametrize(("bend_prior", "low", "high"), [(1e3, 1.8, 2.2), (0.3, 1.2, 1.8)])
def test_boundary_standard_errors_grow_with_the_noise(
    bend_prior: float, low: float, high: float
) -> None:
    # The same noise twice as large. Without the bend prior (a prior of 1000 path lengths
    # is none) the standard errors double; with it they grow less, because the prior's
    # weight is set against the measured noise and holds the path stiffer where the data
    # say less (measured: 1.92 and 1.49 on this session).
    config = DatasetConfig(segment_bend_prior=bend_prior)
    times, tcp, truth = _truth_tcp(1, duration_s=20.0)
    noise = np.random.default_rng(3).normal(0.0, 0.002, tcp.shape)
    medians = []
    for scale in (1.0, 2.0):
        found = segment_motions(times, tcp + scale * noise, config=config)
        _match(found, truth)  # the same reaches
        medians.append(np.median([[s.start_sigma_s, s.end_sigma_s] for s in found]))
    assert low < medians[1] / medians[0] < high, medians


def test_noise_free_boundaries_have_zero_standard_error() -> None:
    # Only noise enters it, not the model's own error (the true TCP: boundaries up to
    # 6.3 ms off on seeds 0-95), which is documented on MotionSegment.
    times, tcp, truth = _truth_tcp(0)
    found = segment_motions(times, tcp, config=CONFIG)
    assert max(max(s.start_sigma_s, s.end_sigma_s) for s in found) < 1e-4


def test_joint_fit_meets_50_ms_where_the_tcp_alone_did_not() -> None:
    # Seed 8: reaches whose first ~150 ms move the TCP less than 1 mm against ~2 mm of
    # slowly drifting TCP error; the TCP alone put a start 214 ms late (reach 6: 6 cm in
    # 0.96 s, the elbow and wrist moving 2 mm in those 150 ms). With the elbow, wrist,
    # hand and the TCP's orientation, as `armcap dataset segment` fits them, every
    # boundary of the session is within 50 ms (measured: 29 ms; 18 ms after the
    # joint-space refinement, which the CLI adds).
    _, result, truth_ns = _processed(8)
    tcp = np.where(result.valid_tcp[:, None], result.tcp_position_m, np.nan)
    sigma, extra, extra_sigma = _joint_fit_inputs(result)
    tcp_only = _match(segment_motions(result.time_ns, tcp, config=CONFIG, sigma_m=sigma), truth_ns)
    arm_only = segment_motions(
        result.time_ns,
        tcp,
        config=CONFIG,
        sigma_m=sigma,
        extra_positions_m=extra[:, :3],
        extra_sigma_m=extra_sigma[:, :3],
    )
    errors = _match(_segment_as_the_cli(result), truth_ns)
    assert tcp_only.max() > 200.0
    assert _match(arm_only, truth_ns).max() < tcp_only.max() / 2  # the arm points alone
    assert errors.max() < 50.0
    assert np.median(errors) < 20.0


def test_arm_point_noise_from_the_fusion_fixes_a_kinect_only_reach_end() -> None:
    # Seed 21, reach 0: its last ~300 ms only the Kinect saw the hand (hand and wrist
    # 1-2 cm off, the elbow still within 5 mm). With the hand's noise for every
    # Kinect-only joint the elbow weighed 156 times less there than where the Leap
    # contributed and the end was 55 ms early; with each joint's own fused noise (the
    # elbow's barely changes with the Leap) it is 35 ms early. The rest unchanged.
    _, result, truth_ns = _processed(21)
    times = result.time_ns
    tcp = np.where(result.valid_tcp[:, None], result.tcp_position_m, np.nan)
    sigma, extra, extra_sigma = _joint_fit_inputs(result)
    cfg = ProcessingConfig()
    side = "Right" if result.arm == "right" else "Left"
    arm = [int(KinectJoint[j + side]) for j in ("Elbow", "Wrist", "Hand")]
    leap = (result.joint_flags[:, arm] & np.uint8(JointFlag.LEAP)) != 0
    hand_rule = extra_sigma.copy()
    hand_rule[:, :3] = np.where(leap, cfg.leap_sigma_m, cfg.kinect_sigma_hand_m)
    errors = {}
    for name, points_sigma in (("hand", hand_rule), ("fused", extra_sigma)):
        found = segment_motions(
            times,
            tcp,
            config=CONFIG,
            sigma_m=sigma,
            extra_positions_m=extra,
            extra_sigma_m=points_sigma,
        )
        errors[name] = _match(found, truth_ns)
    assert errors["hand"][1] > 50.0  # reach 0's end
    assert errors["fused"][1] < 45.0
    np.testing.assert_allclose(errors["fused"][4:], errors["hand"][4:], atol=3.0)


def test_no_extra_points_is_the_tcp_fit_exactly() -> None:
    # extra_positions_m of shape (n, 0, 3) is the default; a point never valid is ignored.
    t, p = _min_jerk_track([(1.0, 2.2), (3.0, 4.5)])
    p = p + np.random.default_rng(4).normal(0, 0.002, p.shape)
    expected = segment_motions(t, p, config=CONFIG)
    assert segment_motions(t, p, config=CONFIG, extra_positions_m=np.zeros((t.size, 0, 3))) == (
        expected
    )
    nowhere = np.full((t.size, 1, 3), np.nan)
    assert segment_motions(t, p, config=CONFIG, extra_positions_m=nowhere) == expected


def test_bad_extra_points_are_a_clear_error() -> None:
    t, p = _min_jerk_track([(1.0, 2.2)])
    with pytest.raises(
        ProcessingError, match=rf"extra_positions_m: expected shape \({t.size}, k, 3\)"
    ):
        segment_motions(t, p, config=CONFIG, extra_positions_m=np.zeros((t.size, 3)))
    with pytest.raises(ProcessingError, match="extra_sigma_m: given without extra_positions_m"):
        segment_motions(t, p, config=CONFIG, extra_sigma_m=np.ones((t.size, 1)))
    extra = p[:, None, :] * 0.5
    with pytest.raises(ProcessingError, match=rf"extra_sigma_m: expected shape \({t.size}, 1\)"):
        segment_motions(t, p, config=CONFIG, extra_positions_m=extra, extra_sigma_m=np.ones(3))
    sigma = np.ones((t.size, 1))
    sigma[4, 0] = -1.0
    with pytest.raises(ProcessingError, match=r"extra_sigma_m\[:, 0\]: frame 4 has a position"):
        segment_motions(t, p, config=CONFIG, extra_positions_m=extra, extra_sigma_m=sigma)


def test_leap_turn_quat_is_the_tcp_orientation_where_the_leap_saw_the_hand() -> None:
    quat = np.array([[1.0, 0, 0, 0], [0.0, 1, 0, 0], [0.0, 0, 1, 0]])
    out = leap_turn_quat_wxyz(quat, np.array([True, False, True]))
    np.testing.assert_array_equal(out[[0, 2]], quat[[0, 2]])
    assert np.isnan(out[1]).all()
    with pytest.raises(ProcessingError, match="leap_seen"):
        leap_turn_quat_wxyz(quat, np.array([True, False]))
    with pytest.raises(ProcessingError, match=r"\(n, 4\)"):
        leap_turn_quat_wxyz(quat[:, :3], np.ones(3, dtype=bool))


def test_tcp_axis_points_are_the_rotation_columns_times_the_lever() -> None:
    from armcap.capture import quaternions_wxyz_from_matrices

    angle = np.linspace(0.1, 2.0, 4)
    rot = np.tile(np.eye(3), (4, 1, 1))
    rot[:, 0, 0], rot[:, 0, 2] = np.cos(angle), np.sin(angle)
    rot[:, 2, 0], rot[:, 2, 2] = -np.sin(angle), np.cos(angle)
    quat = quaternions_wxyz_from_matrices(rot)
    quat[2] = np.nan
    axes = tcp_axis_points_m(quat, lever_m=0.2)
    for a in range(3):
        np.testing.assert_allclose(axes[[0, 1, 3], a], 0.2 * rot[[0, 1, 3], :, a], atol=1e-12)
    assert np.isnan(axes[2]).all()
    with pytest.raises(ProcessingError, match=r"tcp_quat_wxyz: expected shape \(n, 4\)"):
        tcp_axis_points_m(quat[:, :3])
    with pytest.raises(ProcessingError, match="lever_m: expected > 0, got 0.0"):
        tcp_axis_points_m(quat, lever_m=0.0)


@pytest.mark.parametrize(
    ("seed", "worst_ms"),
    [(35, 100.0), (44, 50.0), (48, 100.0), (60, 50.0), (69, 50.0), (76, 150.0)],
)
def test_sessions_with_kinect_only_pauses_and_slow_reaches(seed: int, worst_ms: float) -> None:
    """Synthetic seeds where, fitted as ``armcap dataset segment`` does, the occluded
    Kinect hand's excursions in pauses that the Leap did not see counted as motions (35:
    an 11 cm swing there and back, 48: the 4 cm the TCP moves as the Leap first sees the
    hand, 60: a 6.6 cm swing at the end), a reach that came to rest 0.19 s before the
    last frame was dropped (48), a 37 mm reach in 1.9 s started 227 ms late (44; now
    31 ms), and the Kinect-only start-up noise that the hysteresis joined to the first
    reach made it a motion in progress at the first frame, dropped (76), and a reach
    whose end fell inside a 0.47 s gap of the TCP was dropped (69). Measured now: every
    reach, nothing else; worst boundary 57, 23, 91, 37, 35, 22 ms (62, 48, 91, 40, 36,
    93 without the joint-space refinement)."""
    _, result, truth_ns = _processed(seed)
    assert _match(_segment_as_the_cli(result), truth_ns).max() < worst_ms


# -- joint-space refinement (arm_joints) ------------------------------------------------


def _true_angles(seed: int, duration_s: float = 16.0, noise_deg: float = 0.1) -> ArmJointAngles:
    """The synthetic arm's true angles plus white noise, each frame's information the
    identity."""
    session = generate_session(SyntheticConfig(duration_s=duration_s, seed=seed))
    truth = session.truth
    q = truth.motion.evaluate(truth.kinect_t_s)["q_rad"]
    q = q + np.random.default_rng(seed).normal(0.0, np.radians(noise_deg), q.shape)
    arm = session.config.arm
    return ArmJointAngles(
        q_rad=q,
        information=np.broadcast_to(np.eye(7), (q.shape[0], 7, 7)).copy(),
        residual_m=np.zeros(q.shape[0]),
        shoulder_m=np.zeros(3),
        upper_arm_m=arm.upper_arm_m,
        forearm_m=arm.forearm_m,
        hand_m=arm.hand_m,
    )


def test_joint_refinement_on_the_true_angles_is_near_exact() -> None:
    # The joint-space model is the synthetic reach itself (every joint on one
    # minimum-jerk profile): on the true angles plus 0.1 degrees of white noise every
    # boundary is within 3 ms (measured 1.9, median 0.69), where the points' fit on the
    # noise-free TCP is up to 2.6 ms off (median 0.83; up to 6.3 ms on seeds 0-95).
    times, tcp, truth = _truth_tcp(2)
    cartesian = _match(segment_motions(times, tcp, config=CONFIG), truth)
    found = segment_motions(times, tcp, config=CONFIG, arm_joints=_true_angles(2))
    assert all(m.joint_space for m in found)
    joint = _match(found, truth)
    assert joint.max() < 3.0 and np.median(joint) < np.median(cartesian)


def test_joint_fit_standard_errors_grow_with_its_reduced_chi_square(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # A joint fit worse than the pauses' noise explains (reduced chi-square above 1) has
    # its standard errors scaled by the chi-square's root; one at or below 1 keeps them.
    times, tcp, _ = _truth_tcp(2)
    angles = _true_angles(2)
    refine = segmentation._refine_joints

    def sigmas(chi2: float) -> tuple[FloatArray, FloatArray]:
        def forced(*args: object, **kwargs: object) -> tuple[float, float, float, float, float]:
            j0, j1, s0, s1, _ = refine(*args, **kwargs)  # type: ignore[arg-type]
            return j0, j1, s0, s1, chi2

        monkeypatch.setattr(segmentation, "_refine_joints", forced)
        found = segment_motions(times, tcp, config=CONFIG, arm_joints=angles)
        assert all(m.joint_space for m in found)
        bounds = np.array([(m.start_ns, m.end_ns) for m in found], dtype=np.float64)
        return bounds, np.array([(m.start_sigma_s, m.end_sigma_s) for m in found])

    bounds_low, low = sigmas(0.5)
    bounds_one, one = sigmas(1.0)
    bounds_high, high = sigmas(4.0)
    np.testing.assert_array_equal(bounds_low, bounds_high)  # the boundaries stay
    np.testing.assert_array_equal(bounds_one, bounds_high)
    np.testing.assert_array_equal(low, one)
    np.testing.assert_allclose(high, 2.0 * one, rtol=1e-12)
    assert np.all(one > 0)


@pytest.mark.parametrize("seed", [65, 76])
def test_joint_refinement_meets_50_ms_where_the_points_fit_did_not(seed: int) -> None:
    # Processed sessions fitted as `armcap dataset segment` fits them, with and without
    # the joint-space refinement. Seed 65: worst boundary 60 ms without, 7 with; seed 76
    # (a reach end that only the Kinect saw): 93 and 22. Seeds 0-95: 20 boundaries beyond
    # 50 ms without, 6 with; median 6.4 and 3.1 ms.
    _, result, truth_ns = _processed(seed)
    without = DatasetConfig(segment_joint_refinement=False)
    points_fit = _match(_segment_as_the_cli(result, without), truth_ns)
    refined = _match(_segment_as_the_cli(result), truth_ns)
    assert points_fit.max() > 50.0 > refined.max()
    assert np.median(refined) < np.median(points_fit)


def test_joint_refinement_off_or_without_angles_is_the_points_fit() -> None:
    times, tcp, _ = _truth_tcp(2)
    noisy = tcp + np.random.default_rng(8).normal(0.0, 0.002, tcp.shape)
    expected = segment_motions(times, noisy, config=CONFIG)
    off = DatasetConfig(segment_joint_refinement=False)
    angles = _true_angles(2)
    assert segment_motions(times, noisy, config=off, arm_joints=angles) == expected
    assert segment_motions(times, noisy, config=CONFIG, arm_joints=angles) != expected
    # frames without angles (NaN, or no information) are left out; none at all: the points' fit
    nowhere = dataclasses.replace(angles, q_rad=np.full_like(angles.q_rad, np.nan))
    assert segment_motions(times, noisy, config=CONFIG, arm_joints=nowhere) == expected
    no_info = dataclasses.replace(angles, information=np.zeros_like(angles.information))
    assert segment_motions(times, noisy, config=CONFIG, arm_joints=no_info) == expected


def test_bad_arm_joints_are_a_clear_error() -> None:
    times, tcp, _ = _truth_tcp(2)
    angles = _true_angles(2)
    short = dataclasses.replace(angles, q_rad=angles.q_rad[:-1])
    with pytest.raises(ProcessingError, match=rf"arm_joints: expected angles \({times.size}, 7\)"):
        segment_motions(times, tcp, config=CONFIG, arm_joints=short)


def test_joint_refinement_is_kept_only_where_the_arm_model_fits() -> None:
    # Seed 65 processed: every motion's joint-space fit has a reduced chi-square below
    # the default 10 (seeds 0-95: at most 8.3), so every one is refined; with a limit
    # no fit meets, each keeps the fit to the points, standard errors included.
    _, result, _ = _processed(65)
    refined = _segment_as_the_cli(result)
    assert refined and all(m.joint_space for m in refined)
    strict = _segment_as_the_cli(result, DatasetConfig(segment_joint_max_chi2=1e-9))
    points_fit = _segment_as_the_cli(result, DatasetConfig(segment_joint_refinement=False))
    assert strict == points_fit and not any(m.joint_space for m in strict)


def test_joint_refinement_is_kept_only_where_its_boundaries_are_well_determined() -> None:
    # A standard error above segment_joint_max_sigma_s keeps the fit to the points (seed
    # 65's largest joint-space standard error is below 0.05 s; at a limit of 1 ms none
    # is kept).
    _, result, _ = _processed(65)
    refined = _segment_as_the_cli(result)
    assert max(max(m.start_sigma_s, m.end_sigma_s) for m in refined) < 0.05
    strict = _segment_as_the_cli(result, DatasetConfig(segment_joint_max_sigma_s=1e-3))
    points_fit = _segment_as_the_cli(result, DatasetConfig(segment_joint_refinement=False))
    kept = [m.joint_space for m in strict]
    loose = [m for m, k in zip(refined, kept, strict=True) if not k]
    assert not all(kept) and all(max(m.start_sigma_s, m.end_sigma_s) > 1e-3 for m in loose)
    assert [m for m in strict if not m.joint_space] == [
        m for m, k in zip(points_fit, kept, strict=True) if not k
    ]


def test_a_kinect_only_reach_that_moves_the_elbow_is_not_taken_for_noise() -> None:
    # Seed 99 (fresh, not used to develop the method): a reach that only the Kinect saw
    # moves the TCP less than 5 times the Kinect's 25 mm, and the noise test dropped it;
    # its elbow moved more than twice its own noise, which the Kinect hand's swings in
    # a pause do not (synthetic: 0.95 times at most), so it is kept.
    _, result, truth_ns = _processed(99)
    found = _segment_as_the_cli(result)
    assert _match(found, truth_ns).max() < 500.0  # every reach, nothing else
    rejected: list[MotionSegment] = []
    tcp = np.where(result.valid_tcp[:, None], result.tcp_position_m, np.nan)
    sigma, extra, extra_sigma = _joint_fit_inputs(result)
    off = DatasetConfig(segment_min_elbow_sigmas=0.0)
    without = segment_motions(
        result.time_ns,
        tcp,
        config=off,
        sigma_m=sigma,
        extra_positions_m=extra,
        extra_sigma_m=extra_sigma,
        arm_joints=_arm_joints(result),
        elbow_index=0,
        rejected=rejected,
    )
    assert len(without) == len(found) - 1 and rejected
    with pytest.raises(ProcessingError, match="elbow_index: 9 is not a point of extra_positions_m"):
        segment_motions(result.time_ns, tcp, config=CONFIG, extra_positions_m=extra, elbow_index=9)


def test_inferred_kinect_samples_weigh_less_as_the_smoother_weighs_them() -> None:
    # Seed 96: the last reach ends where only the Kinect saw the hand, and Inferred (an
    # occlusion burst, biased): 78 ms off with every sample weighed as Tracked, 11 ms with
    # the fused confidence (every boundary of the session within 50 ms).
    # (without the speed's noise floor, which fixes seed 130 by itself)
    config = dataclasses.replace(CONFIG, segment_noise_floor_sigmas=0.0)
    _, result, truth_ns = _processed(96)
    assert _match(_segment_as_the_cli(result, config, confidence=False), truth_ns).max() > 60.0
    assert _match(_segment_as_the_cli(result, config), truth_ns).max() < 20.0
    # Seed 130: its first two reaches, Kinect only and Inferred around the first one's
    # end: with every sample weighed as Tracked one extra motion, and the segment over the
    # second reach 1.9 s off; with the confidence, one segment per reach, the second
    # within 32 ms. Since a dropped run no longer bounds a better determined boundary
    # (below), the Tracked weighting finds one segment per reach here too (the second
    # within 47 ms).
    _, result, truth_ns = _processed(130)
    for confidence in (False, True):
        errors = _match(_segment_as_the_cli(result, config, confidence=confidence), truth_ns)
        assert errors[2:4].max() < 50.0


def test_a_reach_that_a_gap_of_the_tcp_cuts_off_is_found() -> None:
    # Seed 164: the TCP is lost from 19.30 s to 19.93 s, over the end of the pause before
    # reach 8 and its start (19.81 s); the fitted start (the joint-space model, from the
    # rest of the reach) lies in the gap, and the start position is taken from the rest
    # before it. Seed 119: the TCP is lost from 10.67 s to 10.97 s, near reach 4's end
    # (11.13 s), which cut its speed's run off at the gap; its fitted end lies beyond the
    # fit window, up to the next run. Both reaches were lost before.
    _, result, truth_ns = _processed(164)
    t_s = (result.time_ns - result.time_ns[0]) / 1e9
    start_s = (truth_ns[8, 0] - result.time_ns[0]) / 1e9
    assert not result.valid_tcp[(t_s > start_s - 0.5) & (t_s < start_s + 0.1)].any()
    assert _match(_segment_as_the_cli(result), truth_ns).max() < 20.0
    _, result, truth_ns = _processed(119)
    t_s = (result.time_ns - result.time_ns[0]) / 1e9
    end_s = (truth_ns[4, 1] - result.time_ns[0]) / 1e9
    assert not result.valid_tcp[(t_s > end_s - 0.45) & (t_s < end_s - 0.17)].any()
    errors = _match(_segment_as_the_cli(result), truth_ns)
    assert errors[8:10].max() < 50.0  # reach 4's start and end


def test_a_dropped_noise_blip_does_not_hold_its_neighbours_boundaries() -> None:
    # A run whose motion is dropped (too short, or below the noise) bounds its
    # neighbours' boundaries by its own fitted extent, not by its run's: seed 187's 0.17 s
    # blip before reach 5 (Kinect only) held the reach's start 122 ms late; seeds 35 and
    # 48 had a boundary each 62 and 91 ms off for the same reason. Now every boundary of
    # seeds 35 and 48 is within 50 ms (40 and 35 measured), and reach 5's start 19 ms.
    for seed in (35, 48):
        _, result, truth_ns = _processed(seed)
        assert _match(_segment_as_the_cli(result), truth_ns).max() < 50.0
    _, result, truth_ns = _processed(187)
    found = _segment_as_the_cli(result)
    assert len(found) == len(truth_ns)
    assert abs(found[5].start_ns - truth_ns[5, 0]) < 50e6


def test_a_dropped_run_does_not_bound_a_better_determined_boundary() -> None:
    # Seed 362's reach 7 (17.28-18.90 s): in the pause before it the Inferred Kinect hand
    # swung 6 cm out and back (16.7-17.4 s, only the Kinect saw it); that run's motion was
    # dropped as noise, but its fitted end (17.54 s, ±36 ms) still bounded the reach's
    # start, fitted at 17.27 s (±15 ms): found 233 ms late (±248 ms). Now 14 ms, and every
    # boundary of the session within 50 ms (15 ms measured).
    _, result, truth_ns = _processed(362)
    errors = _match(_segment_as_the_cli(result), truth_ns).reshape(-1, 2)
    assert errors[7, 0] < 50.0
    assert errors.max() < 50.0


@pytest.mark.parametrize(("seed", "reach", "side"), [(90, 10, 0), (104, 1, 0), (264, 11, 1)])
def test_a_boundary_is_refitted_with_its_neighbours_in_the_model(
    seed: int, reach: int, side: int
) -> None:
    # Kinect-only boundaries whose motion's own joint-space fit had few frames of rest
    # (54, 70 and 68 ms off): refitted with the neighbouring reaches' minimum-jerk steps in
    # the model, every boundary of these sessions is within 50 ms (21, 30 and 20 ms
    # measured); boundaries with a standard error of at most segment_chain_min_sigma_s,
    # and those fitted to the points, are left as they were.
    _, result, truth_ns = _processed(seed)
    single_config = dataclasses.replace(CONFIG, segment_chain_min_sigma_s=-1.0)
    single = _segment_as_the_cli(result, single_config)
    chained = _segment_as_the_cli(result)
    assert _match(single, truth_ns).reshape(-1, 2)[reach, side] > 50.0
    assert _match(chained, truth_ns).max() < 50.0
    assert len(single) == len(chained)
    limit = CONFIG.segment_chain_min_sigma_s
    moved = 0
    for a, b in zip(single, chained, strict=True):
        for sigma, before, after in (
            (a.start_sigma_s, a.start_ns, b.start_ns),
            (a.end_sigma_s, a.end_ns, b.end_ns),
        ):
            if not (a.joint_space and sigma > limit):
                assert after == before
            moved += after != before
    assert moved > 0


@pytest.mark.parametrize("seed", [119, 165, 187])
def test_kinect_only_pause_noise_no_longer_extends_a_motion(seed: int) -> None:
    # Where only the Kinect saw the resting hand, the smoothed TCP's speed is often above
    # the stop threshold: the run went on through the pause into the next reach (seed
    # 119: a start 0.80 s early) or to the end of the session (seed 187: 222 and 267 ms),
    # and seed 165's last reach ended 120 ms late. Cut at the speed's noise floor (2 sigma
    # per second), every boundary of these sessions is within 50 ms (42, 11, 26 measured).
    # Without the floor, here also without the chained joint-space refinement, which by
    # itself brings seeds 165 and 187 to 75 and 34 ms.
    _, result, truth_ns = _processed(seed)
    off = dataclasses.replace(
        CONFIG, segment_noise_floor_sigmas=0.0, segment_chain_min_sigma_s=-1.0
    )
    assert _match(_segment_as_the_cli(result, off), truth_ns).max() > 100.0
    assert _match(_segment_as_the_cli(result), truth_ns).max() < 50.0


def test_a_motion_is_cut_where_its_speed_falls_to_the_noise_floor() -> None:
    from armcap.processing._segmentation import _cut_to_noise_floor

    # A reach's speed bell (peak 0.4 m/s, Leap: floor 0.015), then a Kinect-only pause
    # whose speed noise (0.03-0.04 m/s) stays above the stop threshold but below its floor
    # (0.05): the motion spans the bell from its last point at the floor before the peak
    # to its first one after it.
    bell = 0.4 * np.sin(np.linspace(0, np.pi, 21)) ** 2
    speed = np.concatenate([bell[:-1], [0.012], np.full(15, 0.035)])
    floor = np.concatenate([np.full(21, 0.015), np.full(15, 0.05)])
    assert _cut_to_noise_floor(speed, 0, speed.size - 1, floor) == (1, 19)
    # the noisy part first: the motion starts where the speed last was at the floor
    assert _cut_to_noise_floor(speed[::-1], 0, speed.size - 1, floor[::-1]) == (16, 34)
    # a slow motion whose peak is less than 3 times the floor is left whole
    slow = np.full(speed.size, 0.05)
    assert _cut_to_noise_floor(np.minimum(speed, 0.14), 0, speed.size - 1, slow) == (0, 35)
    # NaN counts as falling to the floor
    gap = speed.copy()
    gap[5] = np.nan
    assert _cut_to_noise_floor(gap, 0, speed.size - 1, floor)[0] == 5


def _turn_track(
    angle_rad: float, duration_s: float = 1.2
) -> tuple[IntArray, FloatArray, FloatArray, FloatArray]:
    """A TCP resting at one point while it turns by ``angle_rad`` about an oblique axis, on
    a minimum-jerk profile from 1.0 s on, at 100 Hz for 3.5 s: times, positions,
    quaternions, and the TCP's axes (:func:`tcp_axis_points_m`). Positions and axes with
    0.3 mm of noise: the fit weighs each point by its pauses' noise."""
    t_ns = np.arange(0, int(3.5e9), int(1e7), dtype=np.int64)
    s = np.clip((t_ns / 1e9 - 1.0) / duration_s, 0, 1)
    half = 0.5 * angle_rad * s**3 * (10 - 15 * s + 6 * s**2)
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    quat = np.column_stack([np.cos(half), np.sin(half)[:, None] * axis])
    rng = np.random.default_rng(5)
    positions = np.tile([0.3, -0.2, 0.1], (t_ns.size, 1)) + rng.normal(0.0, 3e-4, (t_ns.size, 3))
    axes_m = tcp_axis_points_m(quat)
    return t_ns, positions, quat, axes_m + rng.normal(0.0, 3e-4, axes_m.shape)


def test_a_turn_on_the_spot_is_a_reach() -> None:
    # 45 degrees of turn with the TCP at rest: its position's speed never rises, its
    # turn's (at segment_turn_lever_m, 5 cm: 3.9 cm of travel) does. Its boundaries are
    # fitted to the TCP's axes, as the CLI fits them.
    t, p, quat, axes = _turn_track(np.radians(45.0))
    assert segment_motions(t, p, config=CONFIG, extra_positions_m=axes) == ()
    found = segment_motions(t, p, config=CONFIG, turn_quat_wxyz=quat, extra_positions_m=axes)
    assert _match(found, np.array([[1.0e9, 2.2e9]])).max() < 10.0
    assert found[0].distance_m < 1e-3  # the TCP's own: its noise
    # the turn's peak: the lever times 1.875 x 45 degrees / 1.2 s, less the smoothing's
    # (sigma 0.1 s) loss at a minimum-jerk peak, sigma^2 / 2 x 30 / 1.2 s^2 of 1.875
    smoothed = 1.0 - 0.1**2 / 2 * 30 / 1.2**2 / 1.875
    peak = 0.05 * 1.875 * np.radians(45.0) / 1.2 * smoothed
    assert found[0].peak_speed_m_s == pytest.approx(peak, rel=0.01)
    # where the orientation is NaN (too noisy to count), or the lever 0: the TCP alone
    nan = np.full_like(quat, np.nan)
    assert segment_motions(t, p, config=CONFIG, turn_quat_wxyz=nan, extra_positions_m=axes) == ()
    off = dataclasses.replace(CONFIG, segment_turn_lever_m=0.0)
    assert segment_motions(t, p, config=off, turn_quat_wxyz=quat, extra_positions_m=axes) == ()
    # a turn of 9 degrees in 0.8 s moves the lever's point 7.9 mm, less than
    # segment_min_distance_m: with thresholds low enough to see it (its peak at the lever,
    # 1.6 cm/s, is below the default start), dropped; kept with a minimum of 5 mm
    t, p, quat, axes = _turn_track(np.radians(9.0), duration_s=0.8)
    low = dataclasses.replace(CONFIG, segment_start_speed_m_s=0.01, segment_stop_speed_m_s=0.005)
    assert segment_motions(t, p, config=low, turn_quat_wxyz=quat, extra_positions_m=axes) == ()
    near = dataclasses.replace(low, segment_min_distance_m=0.005)
    found = segment_motions(t, p, config=near, turn_quat_wxyz=quat, extra_positions_m=axes)
    assert _match(found, np.array([[1.0e9, 1.8e9]])).max() < 20.0
    with pytest.raises(ProcessingError, match=r"turn_quat_wxyz: expected shape \(350, 4\)"):
        segment_motions(t, p, config=CONFIG, turn_quat_wxyz=quat[:, :3])
    with pytest.raises(ProcessingError, match="turn_quat_wxyz"):  # checked with the turns off
        segment_motions(t, p, config=off, turn_quat_wxyz=quat[:, :3])


def test_turn_speed_is_the_lever_times_the_angular_speed() -> None:
    from armcap.processing._segmentation import _turn_speed_m_s

    # 1.5 rad/s about an oblique axis: 7.5 cm/s at the 5 cm lever, whatever the axis,
    # times the Gaussian smoothing's gain at that rate, exp(-(1.5 rad/s x 0.1 s)^2 / 2)
    t_ns = np.arange(0, int(2e9), int(1e7), dtype=np.int64)
    half = 0.5 * 1.5 * t_ns / 1e9
    axis = np.array([2.0, -1.0, 2.0]) / 3.0
    quat = np.column_stack([np.cos(half), np.sin(half)[:, None] * axis])
    speed = _turn_speed_m_s(t_ns, tcp_axis_points_m(quat, lever_m=0.05), CONFIG)
    gain = np.exp(-((1.5 * CONFIG.segment_smoothing_s) ** 2) / 2)
    np.testing.assert_allclose(speed[50:-50], 0.075 * gain, rtol=2e-3)  # 4 sigma in


def test_a_turn_that_the_leap_saw_is_found_on_a_processed_session() -> None:
    # Seed 102's reach 4: the forearm turns 45 degrees and the TCP moves 1.1 cm; by the
    # TCP's speed it was missed. With the turns where the Leap saw the hand, every reach
    # of the session is found and every boundary is within 50 ms (37 ms measured; reach
    # 4's, 14 and 13 ms).
    _, result, truth_ns = _processed(102)
    off = dataclasses.replace(CONFIG, segment_turn_lever_m=0.0)
    found = _segment_as_the_cli(result, off)
    assert len(found) == len(truth_ns) - 1
    assert not any(m.start_ns < truth_ns[4, 1] and m.end_ns > truth_ns[4, 0] for m in found)
    errors = _match(_segment_as_the_cli(result), truth_ns)
    assert errors.max() < 50.0


def test_a_fit_that_leaves_its_run_is_not_a_motion() -> None:
    # The 10-minute seed 3, 450-550 s: after reach 218 ends (500.39 s), a Kinect-only
    # blip of speed (500.44-501.21 s) was fitted to the next reach, 501.26-502.22 s, and
    # kept as a motion of its own, holding reach 219's start (501.43 s) 0.54 s late. A
    # motion must overlap the run it was detected from: now one motion per reach, every
    # boundary within 50 ms.
    _, result, truth_ns = _processed(3, 600.0)
    t_s = (result.time_ns - result.time_ns[0]) / 1e9
    keep = (t_s >= 450.0) & (t_s < 550.0)
    per_frame = "time_ns positions_m confidence joint_flags body2kinect tcp2body tcp_quat_wxyz"
    per_frame += " arm_angle_rad frame_flags"
    part = dataclasses.replace(
        result, **{name: getattr(result, name)[keep] for name in per_frame.split()}
    )
    inside = (truth_ns[:, 0] > part.time_ns[0]) & (truth_ns[:, 1] < part.time_ns[-1])
    assert _match(_segment_as_the_cli(part), truth_ns[inside]).max() < 50.0


def test_a_resting_real_leap_hand_turns_below_the_start_threshold(data_dir: Path) -> None:
    # The real pinch recording (2.35 s at 57 Hz, the hand at rest while the fingers pinch):
    # its palm frame's turn speed at the default lever stays below the start threshold, as
    # its position's speed does (measured: turn median 4.0 mm/s, largest 18; position
    # 3.7 and 11), so the turns add no motion where the Leap sees a resting hand.
    from armcap.capture import LeapPlaybackReader
    from armcap.processing._segmentation import _turn_speed_m_s

    with LeapPlaybackReader(data_dir / "leap-playback" / "pinch-57fps.json.lz") as reader:
        hands = [(f.device_time_ns, f.hands[0]) for f in reader.frames()]
    t_ns = np.array([t for t, _ in hands], dtype=np.int64)
    direction = np.array([h.direction for _, h in hands])
    normal = np.array([h.palm_normal for _, h in hands])
    basis = np.stack([direction, normal, np.cross(direction, normal)], axis=1)
    turn = _turn_speed_m_s(t_ns, CONFIG.segment_turn_lever_m * basis, CONFIG)
    _, position = tcp_speed_m_s(
        t_ns, np.array([h.palm_position_m for _, h in hands]), smoothing_s=0.1, max_gap_s=0.3
    )
    inner = slice(t_ns.size // 5, -t_ns.size // 5)  # clear of the filter's edges
    assert turn[inner].max() < CONFIG.segment_start_speed_m_s
    assert position[inner].max() < CONFIG.segment_start_speed_m_s
    assert np.median(turn[inner]) < 2 * np.median(position[inner])
    # a turn of the same hand's frame by 45 degrees in 1.2 s would stand far above it
    assert turn[inner].max() < 0.5 * CONFIG.segment_turn_lever_m * 1.875 * np.radians(45.0) / 1.2


def test_a_dropped_part_of_a_reach_does_not_bound_it() -> None:
    # Seed 242's reach 11 (23.46-24.95 s, Kinect-only but for its end): the detection
    # split off its Leap-seen tail (24.65-24.82 s), whose motion was dropped; the reach's
    # fit ended at 24.92 s, but the dropped run still bounded it, and its end was found
    # 0.30 s early. The dropped run's own fit found the same reach (23.58-24.94 s): now it
    # bounds nothing, and every boundary of the session is within 50 ms (32 ms measured).
    _, result, truth_ns = _processed(242)
    errors = _match(_segment_as_the_cli(result), truth_ns).reshape(-1, 2)
    assert errors[11, 1] < 50.0
    assert errors.max() < 50.0


# -- the noise floor where the neighbours are less noisy (smoother) ------------------------


def _velocity_sd_filterpy(t_s: FloatArray, sigma_m: FloatArray, q: float) -> FloatArray:
    """Posterior SD of the velocity of one coordinate smoothed by filterpy's RTS smoother
    (constant acceleration, white jerk of spectral density ``q``)."""
    from filterpy.common import Q_continuous_white_noise
    from filterpy.kalman import KalmanFilter

    kf = KalmanFilter(dim_x=3, dim_z=1)
    kf.P = np.diag([1.0, 100.0, 1e4])
    kf.H = np.array([[1.0, 0.0, 0.0]])
    dt = np.diff(t_s, prepend=t_s[0])
    fs = [np.array([[1.0, d, d * d / 2], [0.0, 1.0, d], [0.0, 0.0, 1.0]]) for d in dt]
    qs = [Q_continuous_white_noise(3, d, q) for d in dt]
    rs = [np.array([[s * s]]) for s in sigma_m]
    means, covs, _, _ = kf.batch_filter(np.zeros(t_s.size), Fs=fs, Qs=qs, Rs=rs)
    smoothed_covs: FloatArray = kf.rts_smoother(means, covs, Fs=fs, Qs=qs)[1]
    return np.sqrt(smoothed_covs[:, 1, 1])


def test_noise_floor_sigma_shrinks_where_the_smoother_has_less_noisy_neighbours() -> None:
    # 0.23 s of Inferred Kinect frames (75 mm) inside Leap-seen ones (2 mm), as seed 237's
    # dropout: their floor's sigma is theirs times the smoothed velocity's posterior SD
    # over that of a chain of 75 mm frames only (filterpy's RTS); every other frame, and
    # a session of one noise, keeps its own.
    cfg = ProcessingConfig()
    t_ns = np.arange(300) * 33_333_333
    t_s = t_ns / 1e9
    sigma = np.full(300, cfg.leap_sigma_m)
    dropout = slice(150, 157)
    sigma[dropout] = 3 * cfg.kinect_sigma_hand_m
    valid = np.ones(300, bool)
    floor = _floor_sigma_m(t_ns, sigma, valid, cfg)
    expected = _velocity_sd_filterpy(t_s, sigma, cfg.process_noise) / _velocity_sd_filterpy(
        t_s, np.full(300, sigma[150]), cfg.process_noise
    )
    np.testing.assert_allclose(floor[dropout] / sigma[dropout], expected[dropout], rtol=1e-6)
    assert np.all((expected[dropout] > 0.25) & (expected[dropout] < 0.45))  # about a third
    kept = np.delete(floor, np.r_[dropout]) / np.delete(sigma, np.r_[dropout])
    np.testing.assert_allclose(kept, 1.0, rtol=1e-12)
    np.testing.assert_array_equal(_floor_sigma_m(t_ns, np.full(300, 0.025), valid, cfg), 0.025)
    # an invalid frame keeps its sigma (NaN) and has no measurement in either chain
    valid[10] = False
    sigma[10] = np.nan
    assert np.isnan(_floor_sigma_m(t_ns, sigma, valid, cfg)[10])


def test_noise_floor_sigma_interpolates_between_levels_of_a_continuous_noise() -> None:
    # More distinct sigmas than chains: a frame between two levels gets its "as noisy
    # everywhere" velocity SD by log-log interpolation, within 0.1 % of the exact chain's
    # (2e-8 measured: the continuous-time power law; the nearest level's, 31.6 mm, would
    # be 2.5 % off).
    cfg = ProcessingConfig()
    rng = np.random.default_rng(3)
    t_ns = np.arange(400) * 33_333_333
    sigma = np.full(400, cfg.leap_sigma_m)
    sigma[100:300] = rng.uniform(0.01, 0.05, 200)  # 200 levels
    sigma[200] = 0.03
    floor = _floor_sigma_m(t_ns, sigma, np.ones(400, bool), cfg)
    t_s = t_ns / 1e9
    exact = (
        _velocity_sd_filterpy(t_s, sigma, cfg.process_noise)[200]
        / _velocity_sd_filterpy(t_s, np.full(400, 0.03), cfg.process_noise)[200]
    )
    assert exact < 0.95  # its neighbours do lower it
    assert floor[200] / sigma[200] == pytest.approx(exact, rel=1e-3)


def test_a_leap_dropout_inside_a_reach_does_not_end_it() -> None:
    # Seed 237's reach 10 (23.26-25.22 s, Leap-seen) has a 0.23 s Leap dropout of Inferred
    # Kinect hands (sigma 75 mm): the noise floor there, 2 sigma per second, stood above
    # the reach's speed and cut its end 0.73 s early. With the smoother's posterior the
    # dropout's floor is about a third of that, and every boundary is within 50 ms (14 ms
    # measured).
    _, result, truth_ns = _processed(237)
    before = _match(_segment_as_the_cli(result, smoother=None), truth_ns).reshape(-1, 2)
    assert before[10, 1] > 500.0
    errors = _match(_segment_as_the_cli(result), truth_ns).reshape(-1, 2)
    assert errors.max() < 50.0


def test_a_boundary_moved_off_its_fit_has_that_in_its_standard_error(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # A boundary that its neighbour moves off its fit (motions may not overlap) has the move
    # added to its standard error in quadrature: the fit and the neighbour disagree by that
    # much. (Seed 241's reach 5 end was such a case, 73 ms early at ±29 ms, ±100 ms with the
    # move, until a dropped run no longer bounded a better determined boundary; the
    # 10-minute seed 0's reach 152 start still is: 231 ms late, ±279 -> ±487 ms.) Here the
    # second reach's fit is made to start 0.3 s before the first one's end.
    t, p = _min_jerk_track([(1.0, 2.2), (3.0, 4.5)])
    refine = segmentation._refine

    def overlapping(*args: object, **kwargs: object) -> tuple[float, float, float, float]:
        start_s, end_s, sd0, sd1 = refine(*args, **kwargs)  # type: ignore[arg-type]
        return (1.9, end_s, 0.01, sd1) if start_s > 2.5 else (start_s, end_s, sd0, sd1)

    monkeypatch.setattr(segmentation, "_refine", overlapping)
    first, second = segment_motions(t, p, config=CONFIG)
    # moved from 1.9 s past the first one's end, to where the first's run ends
    assert second.start_ns >= first.end_ns
    move_s = (second.start_ns - t[0]) / 1e9 - 1.9
    assert second.start_sigma_s == pytest.approx(np.hypot(0.01, move_s), rel=1e-6)
    assert first.end_sigma_s == 0.0  # left where its (noise-free) fit put it
