"""The compiled coverage sweep equals the straightforward numpy computation it replaced."""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt
import pytest
from armcap.processing._pipeline import _coverage_sweep

N_J = 25

BoolArray = npt.NDArray[np.bool_]
FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


def _neighbours(times_ns: IntArray, use: BoolArray, grid_ns: IntArray) -> tuple[IntArray, IntArray]:
    """numpy reference: next usable sample at/after each grid time, last one before."""
    m = times_ns.size
    idx = np.arange(m)[:, None]
    nxt = np.empty((m + 1, use.shape[1]), np.int64)
    nxt[-1] = m
    nxt[:-1] = np.where(use, idx, m)
    nxt = np.minimum.accumulate(nxt[::-1], axis=0)[::-1]
    prv = np.empty((m + 1, use.shape[1]), np.int64)
    prv[0] = -1
    prv[1:] = np.maximum.accumulate(np.where(use, idx, -1), axis=0)
    pos = np.searchsorted(times_ns, grid_ns, side="left")
    n_idx, p_idx = nxt[pos], prv[pos]
    n_idx[n_idx == m] = -1
    return n_idx, p_idx


def _reference(
    grid_ns: IntArray,
    sources: list[tuple[IntArray, BoolArray, FloatArray, IntArray]],
    tol_ns: float,
    max_gap_ns: float,
) -> dict[str, Any]:
    """The pipeline's former numpy coverage (sources: (times, use, conf, joints))."""
    n = grid_ns.size
    shape = (n, N_J)
    g = grid_ns.astype(np.float64)[:, None]
    t_n, t_p = np.full(shape, np.inf), np.full(shape, -np.inf)
    c_n, c_p = np.zeros(shape), np.zeros(shape)
    src_n, src_p = np.full(shape, -1), np.full(shape, -1)
    idx_n, idx_p = np.zeros(shape, np.int64), np.zeros(shape, np.int64)
    last_near = np.zeros(shape, bool)
    for s_id, (times, use, conf, joints) in enumerate(sources):
        n_idx, p_idx = _neighbours(times, use, grid_ns)
        t = times.astype(np.float64)
        cols = np.arange(use.shape[1])[None, :]
        has_n, has_p = n_idx >= 0, p_idx >= 0
        tn = np.where(has_n, t[n_idx], np.inf)
        tp = np.where(has_p, t[p_idx], -np.inf)
        cn = np.where(has_n, conf[n_idx, cols], 0.0)
        cp = np.where(has_p, conf[p_idx, cols], 0.0)
        bn = tn < t_n[:, joints]
        bp = has_p & (tp >= t_p[:, joints])
        for a, b, sel in ((t_n, tn, bn), (c_n, cn, bn), (idx_n, n_idx, bn)):
            a[:, joints] = np.where(sel, b, a[:, joints])
        for a, b, sel in ((t_p, tp, bp), (c_p, cp, bp), (idx_p, p_idx, bp)):
            a[:, joints] = np.where(sel, b, a[:, joints])
        src_n[:, joints] = np.where(bn, s_id, src_n[:, joints])
        src_p[:, joints] = np.where(bp, s_id, src_p[:, joints])
        last_near = np.zeros(shape, bool)
        last_near[:, joints] = np.minimum(tn - g, g - tp) <= tol_ns
    d_n, d_p = t_n - g, g - t_p
    measured = np.minimum(d_n, d_p) <= tol_ns
    with np.errstate(invalid="ignore"):
        bridged = ~measured & np.isfinite(d_n) & np.isfinite(d_p) & ((t_n - t_p) <= max_gap_ns)
    near = np.maximum(np.where(d_n <= tol_ns, c_n, 0.0), np.where(d_p <= tol_ns, c_p, 0.0))
    conf = np.where(measured, near, np.where(bridged, 0.5 * np.minimum(c_n, c_p), 0.0))
    runs = int(np.count_nonzero(bridged[1:] & ~bridged[:-1]) + np.count_nonzero(bridged[0]))
    use_next = d_n <= d_p
    return dict(
        measured=measured,
        bridged=bridged,
        confidence=conf,
        leap_near=last_near,
        near_src=np.where(use_next, src_n, src_p),
        near_idx=np.where(use_next, idx_n, idx_p),
        runs=runs,
    )


def _session(
    rng: np.random.Generator, n_k: int = 400, n_l: int = 1500
) -> tuple[IntArray, BoolArray, FloatArray, IntArray, BoolArray, FloatArray]:
    k_t = np.cumsum(rng.integers(20_000_000, 47_000_000, n_k)) + 10**15
    k_use = rng.random((n_k, N_J)) > 0.15
    k_use[100:160, 3:9] = False  # a long gap
    k_conf = np.where(rng.random((n_k, N_J)) > 0.3, 1.0, 0.5)
    l_t = np.sort(rng.integers(k_t[0] - 10**8, k_t[-1] + 10**8, n_l))
    l_t[10:20] = k_t[40:50]  # ties with the Kinect
    l_t = np.sort(l_t)
    l_use = rng.random((n_l, 5)) > 0.4
    l_use[700:1000] = False
    l_conf = rng.random(n_l)
    return k_t, k_use, k_conf, l_t, l_use, l_conf


@pytest.mark.parametrize("with_leap", [True, False])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_coverage_sweep_equals_numpy_reference(seed: int, with_leap: bool) -> None:
    rng = np.random.default_rng(seed)
    k_t, k_use, k_conf, l_t, l_use, l_conf = _session(rng)
    # a grid on the Kinect times, extending past both ends
    grid = np.concatenate([[k_t[0] - 50_000_000], k_t[::2], [k_t[-1] + 70_000_000]])
    joints = np.array([7, 6, 21, 22, 23]) if seed != 1 else np.array([11, 10, 23, 24, 22])
    tol, gap = 16_666_666.5, 250e6
    got = _coverage_sweep(
        grid, k_t, k_use, k_conf, l_t if with_leap else None, l_use if with_leap else None,
        l_conf, joints, tol_ns=tol, max_gap_ns=gap,
    )  # fmt: skip
    sources = [(k_t, k_use, k_conf, np.arange(N_J))]
    if with_leap:
        sources.append((l_t, l_use, np.repeat(l_conf[:, None], 5, axis=1), joints))
    ref = _reference(grid, sources, tol, gap)
    assert ref["runs"] > 0 and np.any(ref["bridged"]) and not np.all(ref["measured"])
    assert got.runs == ref["runs"]
    for name in ("measured", "bridged", "confidence", "near_src", "near_idx"):
        np.testing.assert_array_equal(getattr(got, name), ref[name], err_msg=name)
    if with_leap:
        assert np.any(ref["near_src"] == 1) and np.any(ref["leap_near"])
        np.testing.assert_array_equal(got.leap_near, ref["leap_near"])
    else:
        assert not np.any(got.leap_near)


def test_coverage_sweep_without_usable_samples_is_all_missing() -> None:
    grid = np.arange(10, dtype=np.int64) * 33_000_000
    k_t = grid.copy()
    got = _coverage_sweep(
        grid, k_t, np.zeros((10, N_J), bool), np.ones((10, N_J)), None, None, np.zeros(0),
        np.array([7, 6, 21, 22, 23]), tol_ns=16e6, max_gap_ns=250e6,
    )  # fmt: skip
    assert not np.any(got.valid) and got.runs == 0
    assert np.all(got.near_src == -1) and np.all(got.confidence == 0.0)


def test_near_pairs_equal_near_per_label_with_host_sized_stamps() -> None:
    from armcap.processing._pipeline import _near, _near_pairs

    rng = np.random.default_rng(4)
    base = 1_765_000_000_000_000_000  # host stamps beyond float64's exact integers
    grid = base + np.cumsum(rng.integers(30_000_000, 36_000_000, 500))
    tol = 16_666_666.5
    times = np.sort(rng.choice(grid, 40, replace=False)) + rng.integers(-20_000_000, 20_000_000, 40)
    times[:3] = grid[10] + np.array([-16_666_666, 16_666_666, 16_666_667])  # at the edge
    labels = rng.integers(0, 3, 40)
    nodes, lab = _near_pairs(grid, times, labels, tol)
    got = np.zeros((grid.size, 3), bool)
    got[nodes, lab] = True
    for j in range(3):
        np.testing.assert_array_equal(got[:, j], _near(grid, np.sort(times[labels == j]), tol))
    assert got.sum() >= 30
