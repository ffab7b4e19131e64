"""The compiled smoother: windowed gating re-solves equal a full solve without the outliers."""

from __future__ import annotations

from typing import Any, TypedDict

import numpy as np
import numpy.typing as npt
import pytest
from armcap.processing import Measurements, ProcessingError, smooth_banded

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
IntArray = npt.NDArray[np.int64]


class _SmoothKw(TypedDict):
    """The keywords of smooth_banded a test's solves share."""

    n_points: int
    model: str
    process_noise: float


class _LinkedKw(_SmoothKw):
    links: BoolArray


class _GatedKw(_SmoothKw):
    gate_probability: float
    gate_iterations: int


def _sines(
    n: int, n_pts: int, rng: np.random.Generator
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Times (30 Hz), sinusoidal truth (n, n_pts, 3), its measurements (1 cm noise) and
    their variance (n, n_pts)."""
    t = np.arange(n) / 30.0
    truth = np.stack([np.sin(t + p) for p in range(n_pts)], axis=1)[:, :, None] * [1, 0.5, -1]
    z = truth + rng.normal(0, 1e-2, truth.shape)
    return t, truth, z, np.full((n, n_pts), 1e-4)


@pytest.mark.parametrize("model", ["constant_acceleration", "constant_velocity"])
def test_windowed_gating_equals_a_full_solve_without_the_gated(model: str) -> None:
    rng = np.random.default_rng(7)
    n, n_pts = 600, 3
    t, truth, z, var = _sines(n, n_pts, rng)
    z[[50, 300, 301, 480], [0, 1, 1, 2]] += 0.3  # outliers
    t_off = t[:-1] + 0.013  # a second, off-node sensor on point 1
    z_off = truth[:-1, 1:2] + rng.normal(0, 3e-3, (n - 1, 1, 3))
    var_off = np.full((n - 1, 1), 9e-6)
    sets = [
        Measurements(t, z, var, np.arange(n_pts)),
        Measurements(t_off, z_off, var_off, np.array([1])),
    ]
    kw: _SmoothKw = dict(n_points=n_pts, model=model, process_noise=50.0)
    gated = smooth_banded(t, sets, gate_probability=0.999, **kw)
    assert np.count_nonzero(gated.gated[0]) >= 4
    clean_var = np.where(gated.gated[0], np.inf, var)
    clean_off = np.where(gated.gated[1], np.inf, var_off)
    full = smooth_banded(
        t,
        [
            Measurements(t, z, clean_var, np.arange(n_pts)),
            Measurements(t_off, z_off, clean_off, np.array([1])),
        ],
        **kw,
    )
    np.testing.assert_allclose(gated.x[..., 0], full.x[..., 0], rtol=0, atol=1e-9)


def test_one_set_between_nodes_equals_the_same_measurements_split_in_two_sets() -> None:
    # one off-node set goes to the fast kernels as it is (terms summed in the solve); two
    # go through the accumulated interval terms: the same system, so the same solution
    rng = np.random.default_rng(3)
    n, n_pts = 400, 4
    t = np.arange(n) / 30.0
    truth = np.stack([np.cos(2 * t + p) for p in range(n_pts)], axis=1)[:, :, None] * [1, -1, 2]
    z = truth + rng.normal(0, 1e-2, truth.shape)
    var = np.full((n, n_pts), 1e-4)
    z[:, 3] = np.nan  # point 3 is never measured: NaN in both
    t_off = np.sort(rng.uniform(t[0], t[-1], 3 * n))
    z_off = np.stack([np.cos(2 * t_off + p) for p in (1, 2)], axis=1)[:, :, None] * [1, -1, 2]
    z_off = z_off + rng.normal(0, 3e-3, z_off.shape)
    z_off[::97, 0] += 0.2  # outliers for the gate
    var_off = np.full(z_off.shape[:2], 9e-6)
    kinect = Measurements(t, z, var, np.arange(n_pts))
    kw: _SmoothKw = dict(n_points=n_pts, model="constant_acceleration", process_noise=50.0)
    one = smooth_banded(
        t,
        [kinect, Measurements(t_off, z_off, var_off, np.array([1, 2]))],
        gate_probability=0.999,
        **kw,
    )
    halves = [
        Measurements(t_off[i::2], z_off[i::2], var_off[i::2], np.array([1, 2])) for i in range(2)
    ]
    # the gating of the one-set solve, applied up front to the split sets
    gated = one.gated[1]
    halves = [
        Measurements(h.times_s, h.z_m, np.where(gated[i::2], np.inf, h.var_m2), h.points)
        for i, h in enumerate(halves)
    ]
    split = smooth_banded(
        t, [Measurements(t, z, np.where(one.gated[0], np.inf, var), np.arange(n_pts)), *halves],
        **kw,
    )  # fmt: skip
    assert np.count_nonzero(gated) >= 5
    assert np.all(np.isnan(one.x[:, 3])) and np.all(np.isnan(split.x[:, 3]))
    # the windowed gating re-solves stop once the change at their edges is below 1e-8 m;
    # on this short session the positions agree to 1e-9 m (the states beyond, such as
    # accelerations, to a relative 1e-9)
    np.testing.assert_allclose(one.x[:, :3, :, 0], split.x[:, :3, :, 0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(one.x[:, :3], split.x[:, :3], rtol=1e-9, atol=1e-9)


def test_prior_by_callable_equals_the_per_node_array_and_is_asked_only_at_segment_starts() -> None:
    rng = np.random.default_rng(5)
    n, n_pts = 300, 3
    t = np.arange(n) / 30.0
    z = rng.normal(0, 0.1, (n, n_pts, 3))
    var = np.full((n, n_pts), 1e-4)
    var[100:140, 1] = np.inf  # a gap: point 1's chain cut there
    links = np.ones((n_pts, n - 1), bool)
    links[1, 99:140] = False
    per_node = rng.normal(0, 0.5, (n, n_pts, 3, 3))
    asked: list[tuple[IntArray, IntArray]] = []

    def prior(nodes: IntArray, points: IntArray) -> FloatArray:
        asked.append((nodes.copy(), points.copy()))
        return per_node[nodes, points]

    kw: _LinkedKw = dict(
        n_points=n_pts, model="constant_acceleration", process_noise=50.0, links=links
    )
    meas = [Measurements(t, z, var, np.arange(n_pts))]
    by_array = smooth_banded(t, meas, prior_mean=per_node, **kw)
    by_call = smooth_banded(t, meas, prior_mean=prior, **kw)
    np.testing.assert_array_equal(by_call.x, by_array.x)
    ((nodes, points),) = asked
    starts = {(0, p) for p in range(n_pts)} | {(k, 1) for k in range(100, 141)}
    assert set(zip(nodes.tolist(), points.tolist(), strict=True)) == starts
    with pytest.raises(ProcessingError, match=r"prior_mean\(nodes, points\) returned shape"):
        smooth_banded(t, meas, prior_mean=lambda k, p: np.zeros((k.size, 3)), **kw)


def test_positions_are_the_states_first_component_c_ordered_and_nan_where_not_valid() -> None:
    rng = np.random.default_rng(2)
    n, n_pts = 200, 4
    t = np.arange(n) / 30.0
    z = rng.normal(0, 0.1, (n, n_pts, 3))
    res = smooth_banded(
        t,
        [Measurements(t, z, np.full((n, n_pts), 1e-4), np.arange(n_pts))],
        n_points=n_pts,
        model="constant_acceleration",
        process_noise=50.0,
    )
    valid = rng.uniform(size=(n, n_pts)) > 0.3
    pos = res.positions_m(valid)
    assert pos.flags.c_contiguous and pos.shape == (n, n_pts, 3)
    np.testing.assert_array_equal(pos[valid], res.x[..., 0][valid])
    assert np.all(np.isnan(pos[~valid]))
    np.testing.assert_array_equal(res.positions_m(), res.x[..., 0])


@pytest.mark.parametrize("order", ["sorted", "with_nan", "shuffled"])
def test_compiled_placement_equals_searchsorted_and_clip(order: str) -> None:
    import armcap.processing._smoother_kernels as kern
    from armcap.processing._kalman import _place

    rng = np.random.default_rng(1)
    grid = np.cumsum(rng.uniform(0.02, 0.04, 500))
    t = np.sort(rng.uniform(grid[0] - 0.1, grid[-1] + 0.1, 2000))
    t[[3, 4, 5]] = grid[[3, 0, -1]] if order == "shuffled" else grid[3]
    if order == "with_nan":
        t[::37] = np.nan
    if order == "shuffled":
        rng.shuffle(t)
    k, s, inside = _place(t, grid, 0.01)
    k2, s2, ok = np.empty(t.size, np.int64), np.empty(t.size), np.empty((t.size, 1), bool)
    any_ok = np.zeros(1, bool)
    kern.place(t, grid, 0.01, np.zeros((t.size, 1, 3)), np.ones((t.size, 1)), k2, s2, ok, any_ok)
    np.testing.assert_array_equal(k2, k)
    np.testing.assert_array_equal(s2, s)
    np.testing.assert_array_equal(ok[:, 0], inside)
    assert any_ok[0] == inside.any()
    assert 0 < np.count_nonzero(inside) < t.size


def test_compiled_gate_changes_equal_the_numpy_rule() -> None:
    import armcap.processing._smoother_kernels as kern

    rng = np.random.default_rng(6)
    d2 = rng.chisquare(3, (3000, 4)) * rng.choice([1.0, 8.0], (3000, 4), p=[0.97, 0.03])
    d2[rng.uniform(size=d2.shape) < 0.05] = np.nan
    ok = np.isfinite(d2) & (rng.uniform(size=d2.shape) < 0.95)
    gated = ok & (rng.uniform(size=d2.shape) < 0.02)
    threshold = 16.27
    with np.errstate(invalid="ignore"):  # the rule as numpy (smooth_banded before)
        over = d2 > threshold
        new = ok & over & ~gated
        d2f = np.where(np.isfinite(d2) & ~gated, d2, -np.inf)
        local = np.ones(d2f.shape, bool)
        local[1:] = d2f[1:] >= d2f[:-1]
        local[:-1] &= d2f[:-1] >= d2f[1:]
        new &= local
        back = gated & ~over
    # the changes as a list (row-major), the flags left as they were
    g = gated.copy()
    idx, is_new = np.empty(ok.size, np.int64), np.empty(ok.size, bool)
    none = np.zeros(0, np.int64)
    nodes = np.arange(ok.shape[0])
    cnt = kern.gate_changes(d2, ok, g, threshold, nodes, True, np.arange(4), none, none, none,
                            True, idx, is_new)  # fmt: skip
    np.testing.assert_array_equal(g, gated)
    np.testing.assert_array_equal(idx[:cnt][is_new[:cnt]], np.flatnonzero(new))
    np.testing.assert_array_equal(idx[:cnt][~is_new[:cnt]], np.flatnonzero(back))
    assert cnt == new.sum() + back.sum() and new.sum() > 10 and back.sum() > 5
    # applied, the flags become (gated | new) & ~back
    g.flat[idx[:cnt][is_new[:cnt]]] = True
    g.flat[idx[:cnt][~is_new[:cnt]]] = False
    np.testing.assert_array_equal(g, (gated | new) & ~back)
    g = gated.copy()
    # judged in windows only: the changes in them, and -1 when the output is too small
    w_pt, w_lo, w_hi = np.array([1, 2]), np.array([100, 0]), np.array([900, 2999])
    cnt = kern.gate_changes(d2, ok, g, threshold, nodes, True, np.arange(4), w_pt, w_lo, w_hi,
                            False, idx, is_new)  # fmt: skip
    in_win = np.zeros(ok.shape, bool)
    in_win[99:902, 1] = in_win[:, 2] = True
    got = np.unique(idx[:cnt])
    np.testing.assert_array_equal(got, np.flatnonzero((new | back) & in_win))
    small = np.empty(3, np.int64)
    assert kern.gate_changes(d2, ok, g, threshold, nodes, True, np.arange(4), w_pt, w_lo, w_hi,
                             False, small, is_new) == -1  # fmt: skip


@pytest.mark.parametrize("iterations", [2, 5])
def test_gating_judges_only_near_the_last_windows_bitwise_as_judging_all(
    monkeypatch: pytest.MonkeyPatch, iterations: int
) -> None:
    """After the first gating step only the measurements the windowed re-solve rescored
    (and their neighbours) are judged again: bitwise the result of judging all of them."""
    import armcap.processing._smoother_kernels as kern

    rng = np.random.default_rng(12)
    n, n_pts = 1500, 4
    t, truth, z, var = _sines(n, n_pts, rng)
    z[rng.random((n, n_pts)) < 0.01] += 0.2  # outliers, some next to each other
    z[rng.random((n, n_pts)) < 0.02] += 0.04  # borderline ones
    t_off = np.sort(rng.uniform(t[0], t[-1], 3 * n))
    z_off = np.sin(t_off + 1)[:, None, None] * [1, 0.5, -1] + rng.normal(0, 3e-3, (3 * n, 1, 3))
    z_off[rng.random(3 * n) < 0.01] += 0.1
    sets = [Measurements(t, z, var, np.arange(n_pts)), Measurements(t_off, z_off,
            np.full((3 * n, 1), 9e-6), np.array([1]))]  # fmt: skip
    kw: _GatedKw = dict(n_points=n_pts, model="constant_acceleration", process_noise=50.0,
              gate_probability=0.999, gate_iterations=iterations)  # fmt: skip
    calls: list[bool] = []
    real = kern.gate_changes

    def spy(*args: Any) -> int:
        calls.append(args[10])  # whole
        return real(*args)

    monkeypatch.setattr(kern, "gate_changes", spy)
    windowed = smooth_banded(t, sets, **kw)
    assert False in calls  # judged in windows at least once
    # the arguments as one tuple: mypy cannot place True between two unpacked tuples
    monkeypatch.setattr(kern, "gate_changes", lambda *a: real(*(*a[:10], True, *a[11:])))
    every = smooth_banded(t, sets, **kw)
    np.testing.assert_array_equal(windowed.x, every.x)
    for a, b in zip(windowed.gated + windowed.residual_d2, every.gated + every.residual_d2,
                    strict=True):  # fmt: skip
        np.testing.assert_array_equal(a, b)
    assert np.count_nonzero(windowed.gated[0]) > 20 and np.count_nonzero(windowed.gated[1]) > 5


def test_residuals_scored_in_the_solve_equal_the_residuals_of_the_states() -> None:
    from armcap.processing import hermite_weights

    rng = np.random.default_rng(9)
    n, n_pts = 300, 3
    t = np.arange(n) / 30.0
    z = rng.normal(0, 0.1, (n, n_pts, 3))
    var = np.full((n, n_pts), 1e-4)
    var[::17, 1] = np.inf  # unusable: NaN residual
    t_off = np.sort(rng.uniform(t[0], t[-1], 700))
    z_off = rng.normal(0, 0.1, (700, 1, 3))
    var_off = np.full((700, 1), 4e-6)
    sets = [
        Measurements(t, z, var, np.arange(n_pts)),
        Measurements(t_off, z_off, var_off, np.array([2])),
    ]
    res = smooth_banded(t, sets, n_points=n_pts, model="constant_acceleration", process_noise=50.0)
    on_d2, off_d2 = res.residual_d2
    want_on = np.sum((z - res.x[..., 0]) ** 2, axis=-1) / var
    np.testing.assert_allclose(on_d2[np.isfinite(var)], want_on[np.isfinite(var)], rtol=1e-12)
    assert np.all(np.isnan(on_d2[~np.isfinite(var)]))
    k = np.clip(np.searchsorted(t, t_off, side="right") - 1, 0, n - 2)
    w = hermite_weights(
        (t_off - t[k]) / (t[k + 1] - t[k]), t[k + 1] - t[k], "constant_acceleration"
    )
    xs = res.x[:, 2]  # (n, 3, d)
    pred = np.einsum("ma,mca->mc", w[:, :3], xs[k]) + np.einsum("ma,mca->mc", w[:, 3:], xs[k + 1])
    want_off = np.sum((z_off[:, 0] - pred) ** 2, axis=-1) / var_off[:, 0]
    np.testing.assert_allclose(off_d2[:, 0], want_off, rtol=1e-9)
