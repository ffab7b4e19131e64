"""Kalman filter, RTS and banded smoother: filterpy equivalence, consistency, gating, gaps."""

from __future__ import annotations

from typing import TypedDict

import numpy as np
import numpy.typing as npt
import pytest
from armcap.processing import (
    CausalKalman,
    Measurements,
    SmoothResult,
    gate_threshold,
    kalman_filter,
    process_covariances,
    rts_smooth,
    smooth_banded,
    state_dim,
    transition_matrices,
)
from filterpy.common import Q_continuous_white_noise
from filterpy.kalman import KalmanFilter

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


class _SmoothKw(TypedDict):
    """The keywords of smooth_banded a test's solves share."""

    n_points: int
    model: str
    process_noise: float


class _GatedKw(TypedDict):
    model: str
    process_noise: float
    gate_probability: float


def _data(
    rng: np.random.Generator,
    n: int = 150,
    n_pts: int = 2,
    missing: float = 0.1,
    with_truth: bool = False,
) -> tuple[FloatArray, ...]:
    t = np.cumsum(rng.uniform(0.02, 0.05, n))
    t -= t[0]
    truth = np.stack([np.sin(t + p) for p in range(n_pts)], axis=1)[:, :, None] * [1, 0.5, -1]
    var = rng.uniform(1e-4, 4e-4, (n, n_pts))
    var[rng.random((n, n_pts)) < missing] = np.inf
    sd = np.sqrt(np.where(np.isfinite(var), var, 0.0))
    z = truth + rng.normal(size=truth.shape) * sd[..., None]
    z[~np.isfinite(var)] = np.nan
    return (t, z, var, truth) if with_truth else (t, z, var)


def _filterpy(
    t: FloatArray,
    z: FloatArray,
    var: FloatArray,
    model: str,
    q: float,
    x0: FloatArray,
    p0: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """filterpy KalmanFilter.batch_filter + rts_smoother, one coordinate at a time."""
    d = state_dim(model)
    dt = np.diff(t, prepend=t[0])
    fs = list(transition_matrices(dt, model))
    qs = [Q_continuous_white_noise(d, step, q) for step in dt]
    fs[0], qs[0] = np.eye(d), np.zeros((d, d))  # x0, P0 are the prior at t[0]
    n, n_pts = var.shape
    filt = np.empty((n, n_pts, 3, d))
    smooth = np.empty((n, n_pts, 3, d))
    for p in range(n_pts):
        for c in range(3):
            kf = KalmanFilter(dim_x=d, dim_z=1)
            kf.x = x0[p, c].reshape(d, 1).copy()
            kf.P = p0.copy()
            kf.H = np.eye(1, d)
            zs = [
                None if not np.isfinite(var[k, p]) else np.array([[z[k, p, c]]]) for k in range(n)
            ]
            rs = [np.array([[var[k, p] if np.isfinite(var[k, p]) else 1.0]]) for k in range(n)]
            mu, cov, _, _ = kf.batch_filter(zs, Fs=fs, Qs=qs, Rs=rs)
            xs, _, _, _ = kf.rts_smoother(mu, cov, Fs=fs, Qs=qs)
            filt[:, p, c] = mu[:, :, 0]
            smooth[:, p, c] = xs[:, :, 0]
    return filt, smooth


@pytest.mark.parametrize(
    ("model", "q"), [("constant_acceleration", 50.0), ("constant_velocity", 2.0)]
)
def test_filter_rts_and_banded_smoother_equal_filterpy(model: str, q: float) -> None:
    rng = np.random.default_rng(3)
    t, z, var = _data(rng)
    d = state_dim(model)
    x0 = np.zeros((z.shape[1], 3, d))
    x0[:, :, 0] = 0.1
    p0 = np.diag([1.0, 1.0, 10.0][:d])
    ref_filt, ref_smooth = _filterpy(t, z, var, model, q, x0, p0)

    ours = kalman_filter(t, z, var, model=model, process_noise=q, x0=x0, p0=p0)
    np.testing.assert_allclose(ours.x, ref_filt, rtol=0, atol=1e-9)
    xs, _ = rts_smooth(t, ours, model=model, process_noise=q)
    np.testing.assert_allclose(xs, ref_smooth, rtol=0, atol=1e-9)
    banded = smooth_banded(
        t,
        [Measurements(t, z, var, np.arange(z.shape[1]))],
        n_points=z.shape[1],
        model=model,
        process_noise=q,
        prior_mean=x0,
        prior_cov=p0,
    )
    # positions, the estimates the pipeline uses, to 1e-9; the higher derivatives of a
    # stiff system agree to fewer digits (both are at round-off of the information matrix)
    np.testing.assert_allclose(banded.x[..., 0], ref_smooth[..., 0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(banded.x[..., 1], ref_smooth[..., 1], rtol=0, atol=1e-7)


def test_process_covariances_equal_filterpy() -> None:
    for model, d in (("constant_velocity", 2), ("constant_acceleration", 3)):
        q = process_covariances(np.array([0.033, 0.2]), model, 7.0)
        for k, dt in enumerate((0.033, 0.2)):
            np.testing.assert_allclose(q[k], Q_continuous_white_noise(d, dt, 7.0), rtol=1e-12)


def test_filter_is_consistent_nis_and_nees() -> None:
    """Data drawn from the model: NIS ~ chi2(3), NEES ~ chi2(3 * d) on average."""
    rng = np.random.default_rng(11)
    model, q, n, n_pts, r = "constant_acceleration", 20.0, 400, 30, 1e-4
    d = state_dim(model)
    dt = np.full(n, 1 / 30)
    t = np.cumsum(dt) - dt[0]
    f = transition_matrices(dt, model)
    qm = process_covariances(dt, model, q)
    x = np.zeros((n, n_pts, 3, d))
    p0 = np.diag([1e-2, 1e-2, 1e-2])
    x[0] = rng.multivariate_normal(np.zeros(d), p0, (n_pts, 3))
    for k in range(1, n):
        x[k] = np.einsum("ij,pcj->pci", f[k], x[k - 1])
        x[k] += rng.multivariate_normal(np.zeros(d), qm[k], (n_pts, 3))
    z = x[..., 0] + rng.normal(0, np.sqrt(r), (n, n_pts, 3))
    var = np.full((n, n_pts), r)
    res = kalman_filter(t, z, var, model=model, process_noise=q, x0=np.zeros((n_pts, 3, d)), p0=p0)
    nis = res.nis[50:]
    assert np.mean(nis) == pytest.approx(3.0, rel=0.05)
    err = x - res.x  # (n, P, 3, d)
    p_inv = np.linalg.inv(res.P)
    nees = np.einsum("npci,npij,npcj->np", err, p_inv, err)[50:]
    assert np.mean(nees) == pytest.approx(3.0 * d, rel=0.05)


def test_banded_smoother_gates_outliers() -> None:
    rng = np.random.default_rng(5)
    t, z, var, truth = _data(rng, n=300, n_pts=1, missing=0.0, with_truth=True)
    z_bad = z.copy()
    bad = [40, 120, 121, 250]
    z_bad[bad, 0] += [0.2, -0.15, 0.0]
    sets = [Measurements(t, z_bad, var, np.arange(1))]
    kw: _SmoothKw = dict(n_points=1, model="constant_acceleration", process_noise=50.0)
    gated = smooth_banded(t, sets, gate_probability=0.999, **kw)
    clean = smooth_banded(t, [Measurements(t, z, var, np.arange(1))], **kw)
    assert set(np.flatnonzero(gated.gated[0][:, 0])) >= set(bad)
    assert np.count_nonzero(gated.gated[0]) <= len(bad) + 3
    # the outliers leave no trace: the result is as good as without them
    plain = smooth_banded(t, sets, **kw)  # no gating

    def rmse(x: FloatArray) -> float:
        return float(np.sqrt(np.mean((x[..., 0] - truth) ** 2)))

    assert rmse(gated.x) < 1.1 * rmse(clean.x)
    assert rmse(plain.x) > 1.5 * rmse(clean.x)
    assert gate_threshold(0.999, 3) == pytest.approx(16.266, abs=1e-3)


def test_off_grid_measurements_match_the_union_grid() -> None:
    """Measurements between the nodes enter through the model's exact interpolant."""
    rng = np.random.default_rng(1)
    t, z, var = _data(rng, n=400, n_pts=1, missing=0.0)
    kw: _SmoothKw = dict(n_points=1, model="constant_acceleration", process_noise=50.0)
    full = smooth_banded(t, [Measurements(t, z, var, np.arange(1))], **kw).x[..., 0]
    grid = t[::4]
    sub = smooth_banded(grid, [Measurements(t, z, var, np.arange(1))], **kw).x[..., 0]
    # the same up to the neglected variance of the position between two nodes (0.1 mm at
    # most against 10 mm noise), except at the end, where samples after the last node
    # are dropped
    diff = np.abs(sub[:-10] - full[::4][:-10])
    assert np.max(diff) < 1e-4
    assert np.median(diff) < 2e-5


def test_causal_filter_predicts_gaps_then_gives_nan_and_restarts() -> None:
    kf = CausalKalman(2, model="constant_velocity", process_noise=1.0, max_gap_s=0.25)
    var = np.array([1e-4, 1e-4])
    for k in range(30):
        t = k / 30
        kf.predict(t)
        kf.update(np.array([[t, 0.0, 0.0], [1.0, 1.0, 1.0]]), var)
    # point 0 moves at 1 m/s: during a short gap the estimate extrapolates, variance grows
    v0 = kf.position_variance()[0]
    kf.predict(29 / 30 + 0.2)
    assert kf.positions()[0, 0] == pytest.approx(29 / 30 + 0.2, abs=0.01)
    assert kf.position_variance()[0] > 10 * v0
    # beyond max_gap_s: NaN (and infinite variance), then a restart at the next measurement
    kf.predict(29 / 30 + 0.5)
    assert np.all(np.isnan(kf.positions()))
    assert np.all(np.isinf(kf.position_variance()))
    kf.update(np.array([[5.0, 0.0, 0.0], [np.nan] * 3]), np.array([1e-4, np.inf]))
    pos = kf.positions()
    assert pos[0, 0] == pytest.approx(5.0)
    assert np.all(np.isnan(pos[1]))


def test_causal_filter_gates_a_spike() -> None:
    kf = CausalKalman(1, process_noise=50.0, gate_probability=0.999)
    for k in range(60):
        kf.predict(k / 30)
        z = np.array([[0.0, 0.0, 0.0]])
        if k == 40:
            z = z + 0.5
        gated = kf.update(z, np.array([1e-4]))
        assert gated[0] == (k == 40)
    assert kf.n_gated == 1
    assert abs(kf.positions()[0, 0]) < 0.01


@pytest.mark.parametrize("model", ["constant_velocity", "constant_acceleration"])
def test_a_point_never_measured_is_nan_and_leaves_the_others_alone(model: str) -> None:
    rng = np.random.default_rng(3)
    t = np.arange(300) / 30.0
    truth = np.stack([np.sin(t), np.cos(t), 0.5 * t], axis=-1)  # (n, 3)
    z = truth[:, None, :] + rng.normal(0.0, 0.01, (300, 3, 3))
    z[:, 1] = np.nan  # never measured (a joint outside the field of view all session)
    z[100:160, 2] = np.nan  # a two-second gap
    var = np.full((300, 3), 1e-4)
    both = smooth_banded(
        t, [Measurements(t, z, var, np.arange(3))], n_points=3, model=model, process_noise=1.0
    ).x[..., 0]
    assert np.all(np.isnan(both[:, 1]))
    assert np.all(np.isfinite(both[:, [0, 2]]))
    alone = smooth_banded(
        t,
        [Measurements(t, z[:, [0, 2]], var[:, [0, 2]], np.arange(2))],
        n_points=2,
        model=model,
        process_noise=1.0,
    ).x[..., 0]
    np.testing.assert_allclose(both[:, [0, 2]], alone, atol=1e-9)
    assert np.sqrt(np.mean((both[:, 0] - truth) ** 2)) < 0.01  # smoothed below the noise


@pytest.mark.parametrize("model", ["constant_acceleration", "constant_velocity"])
def test_kept_gain_buffer_holds_nothing_between_solves(model: str) -> None:
    """The solves reuse one gain buffer: a buffer full of NaN, or left over from a larger
    or smaller problem, gives bitwise the same states as a fresh one."""
    import armcap.processing._kalman as kalman

    rng = np.random.default_rng(11)
    small = _data(rng, n=120, n_pts=2)
    large = _data(rng, n=400, n_pts=3)
    kw: _GatedKw = dict(model=model, process_noise=50.0, gate_probability=0.999)

    def solve(data: tuple[FloatArray, ...], n_pts: int) -> SmoothResult:
        t, z, var = data
        return smooth_banded(t, [Measurements(t, z, var, np.arange(n_pts))], n_points=n_pts, **kw)

    kalman._GAINS.clear()
    fresh = solve(small, 2).x
    assert np.isfinite(fresh).all()
    kalman._GAINS["buf"] = np.full(10**5, np.nan)  # larger than needed, all NaN
    np.testing.assert_array_equal(solve(small, 2).x, fresh)
    big = solve(large, 3).x
    assert kalman._GAINS["buf"].size >= 10**5
    np.testing.assert_array_equal(solve(small, 2).x, fresh)
    kalman._GAINS["buf"] = np.full(7, np.nan)  # too small: replaced
    np.testing.assert_array_equal(solve(large, 3).x, big)
    assert kalman._GAINS["buf"].size == 400 * 3 * state_dim(model) ** 2


def test_window_rounds_keep_the_windows_they_solved_already(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A widening round solves only the widened (or merged) windows; the others keep
    their solution: the result is bitwise that of solving every window every round."""
    import armcap.processing._kalman as kalman

    rng = np.random.default_rng(8)
    t, z, var = _data(rng, n=3000, n_pts=3, missing=0.05)
    # point 1 mostly unmeasured: its corrections decay slowly, so its windows widen
    # while most of the others pass at once (with little process noise, widened windows
    # would merge with their neighbours instead)
    var[rng.random(t.size) < 0.8, 1] = np.inf
    z[~np.isfinite(var)] = np.nan
    z[rng.random(z.shape[:2]) < 0.01] += 0.3  # outliers
    sets = [Measurements(t, z, var, np.arange(3))]
    kw: _SmoothKw = dict(n_points=3, model="constant_acceleration", process_noise=5000.0)
    kept: list[int] = []
    real = kalman._unsolved_windows

    def spy(
        w_lo: IntArray,
        w_hi: IntArray,
        offs: IntArray,
        delta: FloatArray,
        prev: tuple[IntArray, IntArray, IntArray, FloatArray] | None,
    ) -> IntArray:
        todo = real(w_lo, w_hi, offs, delta, prev)
        kept.append(w_lo.size - todo.size)
        return todo

    monkeypatch.setattr(kalman, "_unsolved_windows", spy)
    fast = smooth_banded(t, sets, gate_probability=0.999, **kw)
    assert len(kept) > 2 and sum(kept) > 0  # rounds widened, and windows were kept
    monkeypatch.setattr(kalman, "_unsolved_windows", lambda w_lo, *_: np.arange(w_lo.size))
    every = smooth_banded(t, sets, gate_probability=0.999, **kw)
    np.testing.assert_array_equal(fast.x, every.x)
    for a, b in zip(fast.gated, every.gated, strict=True):
        np.testing.assert_array_equal(a, b)
    assert np.count_nonzero(fast.gated[0]) > 20


@pytest.mark.parametrize(
    ("model", "q"), [("constant_acceleration", 50.0), ("constant_velocity", 2.0)]
)
def test_compiled_smoothed_covariances_equal_rts_smooth(model: str, q: float) -> None:
    # the compiled covariance-only smoother against kalman_filter + rts_smooth: irregular
    # times, frames without a measurement (inf) and chains of different noise
    from armcap.processing._kalman import smoothed_covariances, weak_prior_cov

    rng = np.random.default_rng(5)
    n, m = 200, 3
    t = np.cumsum(rng.uniform(0.01, 0.05, n))
    var = rng.uniform(1e-6, 1e-3, (n, m))
    var[rng.random((n, m)) < 0.2] = np.inf
    d = state_dim(model)
    filtered = kalman_filter(
        t,
        np.zeros((n, m, 3)),
        var,
        model=model,
        process_noise=q,
        x0=np.zeros((m, 3, d)),
        p0=weak_prior_cov(d),
    )
    _, expected = rts_smooth(t, filtered, model=model, process_noise=q)
    got = smoothed_covariances(t, var, model=model, process_noise=q)
    np.testing.assert_allclose(got, expected, rtol=1e-6, atol=1e-12)
    assert np.all(np.diff(got[:, 0, 0, 0])[:5] != 0)  # not a constant: the chains differ


def test_gate_threshold_is_cached_and_the_weak_prior_is_fresh() -> None:
    # scipy's chi-square quantile costs 1.5 ms a call: the threshold is computed once per
    # (probability, dof); the prior covariance is a new array each time (callers may
    # write to theirs)
    from armcap.processing._kalman import weak_prior_cov

    hits = gate_threshold.cache_info().hits
    assert gate_threshold(0.987, 3) == gate_threshold(0.987, 3)
    assert gate_threshold.cache_info().hits == hits + 1
    assert weak_prior_cov(3) is not weak_prior_cov(3)
    np.testing.assert_array_equal(weak_prior_cov(2), np.diag([1.0, 100.0]))
