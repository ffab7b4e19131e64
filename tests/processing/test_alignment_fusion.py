"""Clock fits, time-stamp clean-up, resampling, lag estimate; fusion rules and variances."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import numpy.typing as npt
import pytest
from armcap.capture import SyntheticSession, TrackingState
from armcap.processing import (
    check_time_stamps,
    estimate_lag_ns,
    fit_clock,
    fuse_positions,
    fused_joint_indices,
    kinect_variance_m2,
    leap_clock_from_offset,
    leap_kinect_offset_m,
    leap_variance_m2,
    measure_rate_hz,
    resample_linear,
)


def test_clock_fit_recovers_drift_and_minimum_latency(
    session_factory: Callable[..., SyntheticSession],
) -> None:
    s = session_factory(20.0, 0)
    truth = s.truth
    for stream, t_true, lat_min_ms in (
        (s.kinect, truth.kinect_t_s, 20.0),
        (s.leap, truth.leap_t_s, 4.0),
    ):
        fit = fit_clock(stream.device_time_ns, stream.host_time_ns)
        err_ms = (
            fit.host_from_device(stream.device_time_ns) - truth.host_ns_from_true_s(t_true)
        ) / 1e6
        # the fitted line is the lower envelope: true time + the smallest latency
        assert np.mean(err_ms) == pytest.approx(lat_min_ms, abs=0.5)
        assert np.std(err_ms) < 0.2
    leap_fit = fit_clock(s.leap.device_time_ns, s.leap.host_time_ns)
    assert leap_fit.drift_ppm == pytest.approx(-truth.leap_drift_ppm, abs=5.0)


def test_calibration_offset_pins_the_leap_to_the_kinect(
    session_factory: Callable[..., SyntheticSession],
    offset_of: Callable[[SyntheticSession], int],
) -> None:
    s = session_factory(20.0, 0)
    truth = s.truth
    k_fit = fit_clock(s.kinect.device_time_ns, s.kinect.host_time_ns)
    l_fit = leap_clock_from_offset(
        fit_clock(s.leap.device_time_ns, s.leap.host_time_ns), k_fit, offset_of(s)
    )
    k_err = k_fit.host_from_device(s.kinect.device_time_ns) - truth.host_ns_from_true_s(
        truth.kinect_t_s
    )
    l_err = l_fit.host_from_device(s.leap.device_time_ns) - truth.host_ns_from_true_s(
        truth.leap_t_s
    )
    # both streams now share one bias (the Kinect's latency): relative error < 0.3 ms
    assert abs(np.mean(l_err) - np.mean(k_err)) < 0.3e6
    assert l_fit.method == "pinned"


def test_clock_fit_without_host_times_uses_the_device_clock() -> None:
    dev = np.arange(10) * 33_000_000 + 5
    fit = fit_clock(dev, None)
    assert fit.method == "device_clock"
    np.testing.assert_array_equal(fit.host_from_device(dev), dev)


def test_time_stamp_checks_and_rates() -> None:
    r = check_time_stamps(np.array([0, 10, 10, 5, 20, 20, 30]), stream="leap")
    assert r.keep.tolist() == [True, True, False, False, True, False, True]
    assert (r.n_duplicates, r.n_out_of_order, r.n_dropped) == (2, 1, 3)
    assert measure_rate_hz(np.arange(0, 2 * 10**9, 9_000_000)) == pytest.approx(111.11, rel=1e-3)
    assert np.isnan(measure_rate_hz(np.array([5])))


def test_resampling_interpolates_only_across_short_gaps() -> None:
    t = np.array([0, 10, 20, 30, 200, 210], dtype=np.int64) * 1_000_000
    v = np.column_stack([t / 1e9, np.zeros(6), np.zeros(6)])
    v[2] = np.nan  # a 20 ms gap between 10 and 30
    dst = np.array([5, 20, 30, 100, 205, 300], dtype=np.int64) * 1_000_000
    out, interp = resample_linear(t, v, dst, max_gap_s=0.05)
    np.testing.assert_allclose(out[[0, 1, 2, 4], 0], [0.005, 0.020, 0.030, 0.205])
    assert np.isnan(out[3]).all() and np.isnan(out[5]).all()  # 170 ms gap, past the end
    assert interp.tolist() == [True, True, False, False, True, False]


def test_lag_estimate_finds_a_known_shift() -> None:
    rng = np.random.default_rng(0)
    t = np.arange(0, 20e9, 33.3e6).astype(np.int64)
    t_other = np.arange(0, 20e9, 9e6).astype(np.int64)

    def path(t_ns: npt.NDArray[np.int64]) -> npt.NDArray[np.float64]:
        s = t_ns / 1e9
        return np.column_stack([0.2 * np.sin(2.1 * s), 0.1 * np.cos(1.3 * s), 0.05 * s])

    ref = path(t) + rng.normal(0, 0.002, (t.size, 3))
    other = path(t_other - 17_000_000) + 0.01  # 17 ms late, with an offset
    lag, rms = estimate_lag_ns(t, ref, t_other, other)
    assert lag == pytest.approx(17_000_000, abs=1_000_000)
    assert rms < 0.005


def test_lag_estimate_scores_every_lag_on_the_same_samples() -> None:
    """A reference whose last frames are far off (a smoother's end mid-motion) does not
    move the lag: every lag is scored on the samples the other stream covers at all of
    them. Before, those frames counted only at the lags where the other stream reached
    them, and the estimate went to the search's edge."""
    t = np.arange(0, 5e9, 33.3e6).astype(np.int64)
    t_other = np.arange(0, 5e9, 9e6).astype(np.int64)

    def path(t_ns: npt.NDArray[np.int64]) -> npt.NDArray[np.float64]:
        s = t_ns / 1e9
        return np.column_stack([0.2 * np.sin(2.1 * s), 0.1 * np.cos(1.3 * s), 0.05 * s])

    ref = path(t)
    ref[-4:] += [0.3, 0.0, 0.0]  # 30 cm off at the end
    other = path(t_other - 12_000_000)  # 12 ms late
    lag, _ = estimate_lag_ns(t, ref, t_other, other)
    assert lag == pytest.approx(12_000_000, abs=1_000_000)


def test_lag_estimate_is_not_told_without_a_clear_minimum() -> None:
    """(0, NaN) where the cost has no minimum 1 % deep within 45 ms either side: a hand at
    rest, or a lag at the edge of the search range (found once the range is wider)."""
    rng = np.random.default_rng(1)
    t = np.arange(0, 10e9, 33.3e6).astype(np.int64)
    t_other = np.arange(0, 10e9, 9e6).astype(np.int64)
    still = rng.normal(0, 0.01, (t.size, 3))
    lag, rms = estimate_lag_ns(t, still, t_other, np.zeros((t_other.size, 3)))
    assert lag == 0 and np.isnan(rms)

    def path(t_ns: npt.NDArray[np.int64]) -> npt.NDArray[np.float64]:
        s = t_ns / 1e9
        return np.column_stack([0.2 * np.sin(2.1 * s), 0.1 * np.cos(1.3 * s), 0.05 * s])

    late = path(t_other - 140_000_000)  # 140 ms late: 10 ms inside the default range
    assert estimate_lag_ns(t, path(t), t_other, late)[0] == 0
    lag, _ = estimate_lag_ns(t, path(t), t_other, late, max_lag_s=0.3)
    assert lag == pytest.approx(140_000_000, abs=1_000_000)


def test_leap_kinect_offset_is_the_median_difference_of_tracked_pairs() -> None:
    """The length of the median of Leap − Kinect over the wrist, palm and tips: the noise
    and the Inferred samples' errors are left out, the pairs must be close in time, and
    without pairs it is NaN."""
    rng = np.random.default_rng(3)
    n, m = 300, 1100
    kinect_t = np.arange(n, dtype=np.int64) * 33_333_333
    leap_t = np.arange(m, dtype=np.int64) * 9_000_000
    true_k = rng.normal(0.0, 0.2, (n, 25, 3))
    kinect = true_k + rng.normal(0.0, 0.02, (n, 25, 3))
    conf = np.ones((n, 25))
    near = np.clip(np.round(leap_t / 33_333_333).astype(int), 0, n - 1)
    joints = list(fused_joint_indices("right"))
    offset = np.array([0.03, -0.04, 0.0])  # 5 cm
    leap = true_k[near][:, joints] + offset + rng.normal(0.0, 0.003, (m, 5, 3))
    leap[:, 0] += 0.5  # the elbow, a Leap guess, is not compared
    conf[::3, joints] = 0.5  # Inferred: far off, and left out
    kinect[::3][:, joints] += 0.3
    args = (kinect_t, kinect, conf, leap_t, leap)
    value = leap_kinect_offset_m(*args, arm="right", max_dt_ns=16e6)
    assert value == pytest.approx(0.05, abs=0.003)
    later = leap_t + 10**9 * 20  # no Kinect sample within the tolerance
    assert np.isnan(leap_kinect_offset_m(*args[:3], later, leap, arm="right", max_dt_ns=16e6))


def test_inverse_variance_fusion() -> None:
    pk = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0], [np.nan] * 3, [np.nan] * 3])
    pl = np.array([[1.0, 0.0, 0.0], [np.nan] * 3, [2.0, 2.0, 2.0], [np.nan] * 3])
    vk = np.array([4.0, 1.0, np.inf, np.inf])
    vl = np.array([1.0, np.inf, 0.5, np.inf])
    fused, var = fuse_positions(pk, vk, pl, vl)
    np.testing.assert_allclose(fused[0], [0.8, 0, 0])
    assert var[0] == pytest.approx(0.8)  # below either input's variance
    np.testing.assert_allclose(fused[1], pk[1])  # single-sensor points pass through
    np.testing.assert_allclose(fused[2], pl[2])
    assert var[1] == 1.0 and var[2] == 0.5
    assert np.isnan(fused[3]).all() and np.isinf(var[3])


def test_thesis_blend_and_convex_hull() -> None:
    rng = np.random.default_rng(2)
    pk, pl = rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    c = rng.uniform(0, 1, 50)
    vk, vl = rng.uniform(0.1, 1, 50), rng.uniform(0.1, 1, 50)
    blend, _ = fuse_positions(pk, vk, pl, vl, leap_confidence=c, method="thesis_blend")
    np.testing.assert_allclose(blend, (1 - c)[:, None] * pk + c[:, None] * pl)
    for method in ("thesis_blend", "inverse_variance"):
        f, _ = fuse_positions(pk, vk, pl, vl, leap_confidence=c, method=method)
        # on the segment between the two inputs
        lam = np.sum((f - pk) * (pl - pk), axis=1) / np.sum((pl - pk) ** 2, axis=1)
        assert np.all((lam >= -1e-12) & (lam <= 1 + 1e-12))
        np.testing.assert_allclose(f, pk + lam[:, None] * (pl - pk), atol=1e-12)
    with pytest.raises(ValueError, match="leap_confidence"):
        fuse_positions(pk, vk, pl, vl, method="thesis_blend")
    with pytest.raises(ValueError, match="unknown method"):
        fuse_positions(pk, vk, pl, vl, method="average")  # type: ignore[arg-type]


def test_sensor_variances() -> None:
    state = np.full((2, 25), TrackingState.Tracked, np.uint8)
    state[1, 11] = TrackingState.Inferred
    state[1, 3] = TrackingState.NotTracked
    var = kinect_variance_m2(state)
    assert var[0, 0] < var[0, 8] < var[0, 11] < var[0, 23]  # noise grows along the chain
    assert var[1, 11] == pytest.approx(9 * var[0, 11])
    assert np.isinf(var[1, 3])
    pts = np.zeros((3, 5, 3))
    pts[:, :, 1] = [[0.2], [0.2], [0.55]]
    lv = leap_variance_m2(np.array([1.0, 0.5, 1.0]), pts)
    assert lv[1, 2] == pytest.approx(4 * lv[0, 2])  # confidence 0.5: sigma x2
    assert lv[2, 2] > lv[0, 2]  # far from the device
    assert lv[0, 0] > lv[0, 2]  # the elbow is a guess
    assert np.all(np.isinf(leap_variance_m2(np.zeros(1), pts[:1])))


def test_kinect_variance_and_confidence_lookups_equal_the_definitions() -> None:
    """uint8 states go through a table of every possible state; the result is bitwise the
    per-element definition (any other dtype still takes it)."""
    from armcap.processing import kinect_confidence, kinect_variance_m2
    from armcap.processing._fusion import kinect_sigma_m

    rng = np.random.default_rng(2)
    states = rng.integers(0, 256, size=(300, 25)).astype(np.uint8)  # >= 256 frames: table
    states[:100] = rng.integers(0, 3, size=(100, 25))
    kw = dict(spine_m=0.004, hand_m=0.03, inferred_factor=2.5)
    sigma = kinect_sigma_m(spine_m=0.004, hand_m=0.03)
    factor = np.where(states == 1, 2.5, 1.0)
    expected = np.where(states == 0, np.inf, (sigma[None, :] * factor) ** 2)
    np.testing.assert_array_equal(kinect_variance_m2(states, **kw), expected)
    np.testing.assert_array_equal(kinect_variance_m2(states.astype(np.int64), **kw), expected)
    np.testing.assert_array_equal(kinect_variance_m2(states[:1], **kw), expected[:1])
    conf = np.select([states == 2, states == 1], [1.0, 0.5], 0.0)
    np.testing.assert_array_equal(kinect_confidence(states), conf)
    np.testing.assert_array_equal(kinect_confidence(states.astype(np.int16)), conf)
    assert set(np.unique(conf)) == {0.0, 0.5, 1.0}
