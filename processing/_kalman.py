"""Kalman filtering (causal, online) and smoothing (offline) of 3-D point trajectories.

Every coordinate of every point is an independent constant-velocity (state: position,
velocity) or constant-acceleration (position, velocity, acceleration) model driven by
continuous white noise of spectral density ``process_noise`` (acceleration for CV, jerk
for CA; m²/s³ or m²/s⁵), measured in position only. The three coordinates of a point
share their measurement variance, so they share one covariance matrix: the filters carry
``P`` of shape (n_points, d, d) and states of shape (n_points, 3, d).

- :class:`CausalKalman`: the filter frame by frame (live capture), with initialisation at
  the first measurement, chi-square gating of innovations, and gaps predicted with
  growing variance until ``max_gap_s``, after which the point is NaN and re-initialised
  by its next measurement.
- :func:`kalman_filter` and :func:`rts_smooth`: the textbook forward filter and
  Rauch–Tung–Striebel smoother over a whole array (loop over time, vectorised over
  points); the reference for tests.
- :func:`smooth_banded`: the same smoothed means as one sparse solve. The RTS smoother
  computes the maximum a posteriori trajectory of a linear Gaussian model, whose
  information matrix is block tridiagonal, one symmetric positive definite chain per
  point, solved by a compiled block Cholesky recursion over all points at once
  (:mod:`._smoother_kernels`, numba) in O(n) without any per-frame Python.
  Measurements may fall anywhere between the grid nodes: the position there is the
  exact conditional mean of the model between two nodes (a cubic or quintic Hermite
  interpolant), so asynchronous sensors (Kinect at 30 Hz, Leap at ~110 Hz) enter one
  smoother on the output grid.

References
----------
H. E. Rauch, F. Tung, C. T. Striebel, "Maximum likelihood estimates of linear dynamic
systems", AIAA Journal 3(8), 1965.
"""

from __future__ import annotations

import enum
import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np
import numpy.typing as npt
from scipy.stats import chi2

from ._errors import ProcessingError
from ._inputs import finite_points

__all__ = [
    "CausalKalman",
    "KalmanResult",
    "Measurements",
    "MotionModel",
    "SmoothResult",
    "gate_threshold",
    "hermite_weights",
    "kalman_filter",
    "process_covariances",
    "rts_smooth",
    "smooth_banded",
    "state_dim",
    "transition_matrices",
]

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
IntArray = npt.NDArray[np.int64]


class MotionModel(str, enum.Enum):
    """Kinematic model of each coordinate."""

    CONSTANT_VELOCITY = "constant_velocity"
    CONSTANT_ACCELERATION = "constant_acceleration"


def state_dim(model: MotionModel | str) -> int:
    """2 for constant velocity, 3 for constant acceleration."""
    return 2 if MotionModel(model) is MotionModel.CONSTANT_VELOCITY else 3


def transition_matrices(dt_s: FloatArray, model: MotionModel | str) -> FloatArray:
    """State transition matrices F (n, d, d) for steps ``dt_s`` (n,)."""
    dt = np.asarray(dt_s, float)
    d = state_dim(model)
    f = np.zeros(dt.shape + (d, d))
    idx = np.arange(d)
    f[..., idx, idx] = 1.0
    f[..., 0, 1] = dt
    if d == 3:
        f[..., 1, 2] = dt
        f[..., 0, 2] = 0.5 * dt**2
    return f


def process_covariances(
    dt_s: FloatArray, model: MotionModel | str, process_noise: float
) -> FloatArray:
    """Process noise covariances Q (n, d, d) of continuous white noise over ``dt_s``.

    The same matrices as ``filterpy.common.Q_continuous_white_noise(d, dt,
    process_noise)``.
    """
    dt = np.asarray(dt_s, float)
    d = state_dim(model)
    q = np.empty(dt.shape + (d, d))
    if d == 2:
        q[..., 0, 0] = dt**3 / 3
        q[..., 0, 1] = q[..., 1, 0] = dt**2 / 2
        q[..., 1, 1] = dt
    else:
        q[..., 0, 0] = dt**5 / 20
        q[..., 0, 1] = q[..., 1, 0] = dt**4 / 8
        q[..., 0, 2] = q[..., 2, 0] = dt**3 / 6
        q[..., 1, 1] = dt**3 / 3
        q[..., 1, 2] = q[..., 2, 1] = dt**2 / 2
        q[..., 2, 2] = dt
    return q * process_noise


def weak_prior_cov(d: int) -> FloatArray:
    """The smoother's default prior covariance at a chain's start (``d`` states): 1 m,
    10 m/s and 100 m/s² standard deviations."""
    return np.diag([1.0, 100.0, 1e4][:d])


def smoothed_covariances(
    times_s: FloatArray, var_m2: FloatArray, *, model: MotionModel | str, process_noise: float
) -> FloatArray:
    """Posterior covariances of the RTS smoother over chains measured in position only.

    Parameters
    ----------
    times_s : ndarray of shape (n,)
        Increasing times, seconds.
    var_m2 : ndarray of shape (n, m)
        Each of ``m`` chains' per-coordinate measurement variance at each time; ``inf``
        = none.
    model, process_noise
        See the module docstring.

    Returns
    -------
    ndarray of shape (n, m, d, d)
        The covariances of :func:`rts_smooth` after :func:`kalman_filter` from the weak
        prior (:func:`weak_prior_cov`), which do not depend on the measurements' values
        (compiled: 21.8 ms of CPU where those two take 769 ms, for four chains over 10
        minutes at 30 Hz; ``tests/benchmarks/bench_covariances.py``).
    """
    from ._covariance_kernels import smoothed_covariances as kernel

    t = np.asarray(times_s, float)
    dt = np.diff(t, prepend=t[0])
    return kernel(
        transition_matrices(dt, model),
        process_covariances(dt, model, process_noise),
        np.ascontiguousarray(var_m2, dtype=np.float64),
        weak_prior_cov(state_dim(model)),
    )


@functools.lru_cache(maxsize=64)
def gate_threshold(probability: float, dof: int = 3) -> float:
    """Chi-square threshold: a squared Mahalanobis distance above it is an outlier (cached:
    scipy's ``chi2.ppf`` takes 1.5 ms a call, once per smoothing of a session).

    Examples
    --------
    >>> round(gate_threshold(0.999, 3), 2)
    16.27
    """
    return float(chi2.ppf(probability, dof))


def hermite_weights(s: FloatArray, h_s: FloatArray, model: MotionModel | str) -> FloatArray:
    """Weights of the position at fraction ``s`` of a step of ``h_s`` seconds.

    The model's conditional mean of the position between two states x_k, x_{k+1} is
    ``w[..., :d] · x_k + w[..., d:] · x_{k+1}`` (cubic Hermite for constant velocity,
    quintic for constant acceleration).

    Returns
    -------
    w : ndarray of shape (..., 2d)

    Examples
    --------
    >>> import numpy as np
    >>> hermite_weights(np.array(0.0), np.array(0.1), "constant_acceleration").tolist()
    [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    """
    s = np.asarray(s, float)
    h = np.asarray(h_s, float)
    s2, s3 = s * s, s * s * s
    if state_dim(model) == 2:
        return np.stack(
            [2 * s3 - 3 * s2 + 1, h * (s3 - 2 * s2 + s), -2 * s3 + 3 * s2, h * (s3 - s2)], -1
        )
    s4, s5 = s3 * s, s3 * s2
    return np.stack(
        [
            1 - 10 * s3 + 15 * s4 - 6 * s5,
            h * (s - 6 * s3 + 8 * s4 - 3 * s5),
            h * h * 0.5 * (s2 - 3 * s3 + 3 * s4 - s5),
            10 * s3 - 15 * s4 + 6 * s5,
            h * (-4 * s3 + 7 * s4 - 3 * s5),
            h * h * 0.5 * (s3 - 2 * s4 + s5),
        ],
        -1,
    )


# -- forward filter and RTS (reference, loop over time) -------------------------------


@dataclass(frozen=True, slots=True)
class KalmanResult:
    """Output of :func:`kalman_filter`.

    Attributes
    ----------
    x : ndarray of shape (n, n_points, 3, d)
        Filtered states (after the update at each time).
    P : ndarray of shape (n, n_points, d, d)
        Filtered covariances.
    x_pred, P_pred : ndarray
        Predicted states and covariances (before the update).
    nis : ndarray of shape (n, n_points)
        Normalised innovation squared (chi-square with 3 dof under the model); NaN
        where there was no measurement.
    gated : ndarray of shape (n, n_points), bool
        Measurements rejected by the gate.
    """

    x: FloatArray
    P: FloatArray
    x_pred: FloatArray
    P_pred: FloatArray
    nis: FloatArray
    gated: BoolArray


def _update(
    x: FloatArray, p: FloatArray, z: FloatArray, var: FloatArray, threshold: float | None
) -> tuple[FloatArray, FloatArray, FloatArray, BoolArray]:
    """Position-only update of states (J, 3, d), covariances (J, d, d)."""
    ok = np.isfinite(var) & np.all(np.isfinite(z), axis=-1)
    s = p[:, 0, 0] + np.where(ok, var, 0.0)  # innovation variance (J,)
    innov = np.where(ok[:, None], z - x[:, :, 0], 0.0)  # (J, 3)
    nis = np.where(ok, np.sum(innov**2, axis=1) / s, np.nan)
    gated = np.zeros(ok.shape, bool)
    if threshold is not None:
        gated = ok & (nis > threshold)
        ok = ok & ~gated
    k = p[:, :, 0] / s[:, None]  # (J, d)
    k = np.where(ok[:, None], k, 0.0)
    x = x + k[:, None, :] * innov[:, :, None]
    p = p - k[:, :, None] * p[:, None, 0, :]
    return x, p, nis, gated


def kalman_filter(
    times_s: FloatArray,
    z_m: FloatArray,
    var_m2: FloatArray,
    *,
    model: MotionModel | str,
    process_noise: float,
    x0: FloatArray,
    p0: FloatArray,
    gate_probability: float | None = None,
) -> KalmanResult:
    """The forward Kalman filter over a whole array (loop over time).

    Parameters
    ----------
    times_s : ndarray of shape (n,)
        Increasing times, seconds.
    z_m : ndarray of shape (n, n_points, 3)
        Position measurements; NaN = none.
    var_m2 : ndarray of shape (n, n_points)
        Per-coordinate measurement variance; ``inf`` = none.
    model, process_noise
        See the module docstring.
    x0 : ndarray of shape (n_points, 3, d)
        Prior state *at* ``times_s[0]`` (before its measurement).
    p0 : ndarray of shape (d, d) or (n_points, d, d)
    gate_probability : float, optional
        Reject measurements whose innovation exceeds this chi-square quantile.

    Returns
    -------
    KalmanResult
    """
    t = np.asarray(times_s, float)
    z = np.asarray(z_m, float)
    var = np.asarray(var_m2, float)
    n, n_pts = z.shape[:2]
    d = state_dim(model)
    dt = np.diff(t, prepend=t[0])
    fs = transition_matrices(dt, model)
    qs = process_covariances(dt, model, process_noise)
    threshold = None if gate_probability is None else gate_threshold(gate_probability)
    xs = np.empty((n, n_pts, 3, d))
    ps = np.empty((n, n_pts, d, d))
    xp = np.empty_like(xs)
    pp = np.empty_like(ps)
    nis = np.empty((n, n_pts))
    gated = np.empty((n, n_pts), bool)
    x = np.array(x0, float, copy=True)
    p = np.broadcast_to(np.asarray(p0, float), (n_pts, d, d)).copy()
    for k in range(n):
        if k > 0:
            x = np.einsum("ij,pcj->pci", fs[k], x)
            p = fs[k] @ p @ fs[k].T + qs[k]
        xp[k], pp[k] = x, p
        x, p, nis[k], gated[k] = _update(x, p, z[k], var[k], threshold)
        xs[k], ps[k] = x, p
    return KalmanResult(xs, ps, xp, pp, nis, gated)


def rts_smooth(
    times_s: FloatArray,
    filtered: KalmanResult,
    *,
    model: MotionModel | str,
    process_noise: float,
) -> tuple[FloatArray, FloatArray]:
    """Rauch–Tung–Striebel smoothing of a :func:`kalman_filter` result (loop over time).

    Returns
    -------
    x : ndarray of shape (n, n_points, 3, d)
    P : ndarray of shape (n, n_points, d, d)
    """
    t = np.asarray(times_s, float)
    dt = np.diff(t, prepend=t[0])
    fs = transition_matrices(dt, model)
    xs = filtered.x.copy()
    ps = filtered.P.copy()
    for k in range(t.size - 2, -1, -1):
        p_pred = filtered.P_pred[k + 1]
        gain = ps[k] @ fs[k + 1].T @ np.linalg.inv(p_pred)  # (J, d, d)
        x_pred = filtered.x_pred[k + 1]
        xs[k] = xs[k] + np.einsum("pij,pcj->pci", gain, xs[k + 1] - x_pred)
        ps[k] = ps[k] + gain @ (ps[k + 1] - p_pred) @ np.swapaxes(gain, -1, -2)
    return xs, ps


# -- banded smoother ---------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Measurements:
    """Position measurements of some points at their own times.

    Attributes
    ----------
    times_s : ndarray of shape (m,)
        Increasing, on the same time axis as the smoother's grid.
    z_m : ndarray of shape (m, k, 3)
        NaN where missing.
    var_m2 : ndarray of shape (m, k)
        Per-coordinate variance, ``inf`` where missing.
    points : ndarray of shape (k,), int
        Which of the smoother's points each column measures.
    """

    times_s: FloatArray
    z_m: FloatArray
    var_m2: FloatArray
    points: IntArray


@dataclass(frozen=True, slots=True)
class SmoothResult:
    """Output of :func:`smooth_banded`.

    Attributes
    ----------
    x : ndarray of shape (n, n_points, 3, d)
        Smoothed states at the grid times (a strided view of the solution).
    gated : tuple of ndarray of shape (m, k), bool
        Per measurement set, the measurements rejected as outliers.
    residual_d2 : tuple of ndarray of shape (m, k)
        Per measurement set, squared residual over variance, summed over coordinates
        (NaN where no measurement).
    """

    x: FloatArray
    gated: tuple[BoolArray, ...]
    residual_d2: tuple[FloatArray, ...]

    def positions_m(self, valid: BoolArray | None = None) -> FloatArray:
        """The smoothed positions (n, n_points, 3), C-contiguous (one compiled gather out
        of the strided ``x``), NaN where ``valid`` (n, n_points) is False."""
        from . import _smoother_kernels as kern

        n, n_p = self.x.shape[:2]
        ok = np.ones((n, n_p), bool) if valid is None else np.ascontiguousarray(valid, bool)
        out = np.empty((n, n_p, 3))
        kern.positions_where(self.x, ok, out)
        return out


def _place(
    times_s: FloatArray, grid_s: FloatArray, tol_s: float
) -> tuple[IntArray, FloatArray, BoolArray]:
    """Interval index k and fraction s of every time; False where off the grid."""
    n = grid_s.size
    k = np.clip(np.searchsorted(grid_s, times_s, side="right") - 1, 0, max(n - 2, 0))
    inside = (times_s >= grid_s[0] - tol_s) & (times_s <= grid_s[-1] + tol_s)
    if n < 2:
        return k, np.zeros_like(times_s), inside
    h = grid_s[k + 1] - grid_s[k]
    s = np.clip((times_s - grid_s[k]) / h, 0.0, 1.0)
    return k, s, inside


def smooth_banded(
    grid_s: FloatArray,
    measurements: Sequence[Measurements],
    *,
    n_points: int,
    model: MotionModel | str,
    process_noise: float | FloatArray,
    prior_mean: FloatArray | Callable[[IntArray, IntArray], FloatArray] | None = None,
    prior_cov: FloatArray | None = None,
    gate_probability: float | None = None,
    gate_iterations: int = 2,
    edge_tol_s: float = 0.0,
    links: BoolArray | None = None,
) -> SmoothResult:
    """Smoothed states on a time grid from measurements anywhere on it (banded solve).

    Parameters
    ----------
    grid_s : ndarray of shape (n,)
        Strictly increasing output times, seconds (n >= 1).
    measurements : sequence of Measurements
        One set per sensor; times between two grid nodes use the model's interpolant.
    n_points : int
    model : MotionModel or str
    process_noise : float or ndarray of shape (n_points,)
        Spectral density of the driving noise, per point if an array.
    prior_mean : ndarray of shape (n_points, 3, d) or (n, n_points, 3, d), or callable, optional
        Prior mean of the state at ``grid_s[0]`` and at every other segment start (or
        per node); default zeros. A callable ``prior_mean(nodes, points)`` returns the
        means (s, 3, d) at the segment starts (nodes, points) (s,) it is asked for (only
        the starts are ever used: no (n, n_points, 3, d) array is needed).
    prior_cov : ndarray of shape (d, d) or (n_points, d, d), optional
        Default: a weak prior (1 m, 10 m/s, 100 m/s² standard deviations).
    gate_probability : float, optional
        After a solve, measurements whose squared residual over variance (3 dof) exceeds
        this chi-square quantile, and is a local maximum in time, are dropped and the
        system solved again, up to ``gate_iterations`` times. A re-solve only changes
        the trajectory near the measurements whose gating changed (the influence of one
        measurement decays exponentially along the chain), so it solves only windows
        around them, with the rest held fixed, and widens a window until the change at
        its edges is below 1e-8 m: the result equals a full re-solve to that tolerance.
    edge_tol_s : float
        Measurements up to this far before the first / after the last node still count
        (placed on that node).
    links : ndarray of shape (n_points, n - 1), bool, optional
        Whether the dynamics connect node k to k + 1 (default: everywhere). Cutting the
        links across long gaps splits a point's trajectory into independent segments,
        each starting from the prior; a gap of many seconds would otherwise make the
        system numerically singular.

    Returns
    -------
    SmoothResult
        Points without a single usable measurement are NaN throughout. With measurements
        only on the nodes and ``prior_*`` equal to the filter's
        prior, ``x`` equals :func:`rts_smooth`'s means (and filterpy's).

    Notes
    -----
    The system is block tridiagonal per point and solved by a compiled block Cholesky
    (Thomas) recursion over all points at once (:mod:`._smoother_kernels`); on the
    10-minute synthetic session (25 points, 18 000 nodes, constant acceleration, a Leap
    set between the nodes) the whole call, gating included, takes about 0.075 s of CPU
    (one solve about 0.040 s) against 0.15–0.2 s for LAPACK's banded Cholesky alone.
    """
    from . import _smoother_kernels as kern  # numba: imported on first use

    grid = np.ascontiguousarray(grid_s, dtype=float)
    n = grid.size
    d = state_dim(model)
    placed = [_place_set(m, grid, model, edge_tol_s, n) for m in measurements]
    # a point without one usable measurement is unknown: its chain is cut (a prior-only
    # chain of many nodes is numerically singular) and its states returned as NaN
    observed = np.zeros(n_points, bool)
    for p in placed:
        observed[p.points[p.any_ok]] = True
    # the compiled constant-acceleration solver skips them (their columns are never
    # touched); the generic one solves them as chains cut at every node
    fast = d == 3 and n > 1 and _fast_sets(placed)
    solved = observed if fast else np.ones(n_points, bool)
    if not observed.all() and n > 1 and not fast:
        links = np.ones((n_points, n - 1), bool) if links is None else np.array(links, bool)
        links[~observed] = False
    system = _System.build(
        grid, n_points, model, process_noise, prior_mean, prior_cov, links, placed, d, solved,
        fast,
    )  # fmt: skip
    for p in placed:
        system.add(p, p.ok, None, 1.0)
    # the compiled constant-acceleration solve also scores the measurements, with the
    # states at hand, when there is at most one set on the nodes (node-sorted) and one
    # between them
    d2_all = [np.full(p.ok.shape, np.nan) for p in placed]
    on_sets = [i for i, p in enumerate(placed) if p.on_node]
    scored = fast and len(on_sets) <= 1 and all(placed[i].sorted for i in on_sets)
    if scored:
        on = placed[on_sets[0]] if on_sets else None
        off_i = [i for i, p in enumerate(placed) if not p.on_node]
        y = system.solve(on, d2_all[on_sets[0]] if on_sets else None,
                         d2_all[off_i[0]] if off_i else None)  # fmt: skip
    else:
        y = system.solve()
        for p, d2 in zip(placed, d2_all, strict=True):
            kern.residual_d2(y, p.ok, p.node, p.w, p.on_node, p.z, p.var, p.points, d2)
    threshold = None if gate_probability is None else gate_threshold(gate_probability)
    gating = threshold is not None and gate_iterations > 0 and any(np.any(p.ok) for p in placed)
    gated = [np.zeros(p.ok.shape, bool) for p in placed]
    no_windows = (np.zeros(0, np.int64),) * 3
    windows: tuple[IntArray, IntArray, IntArray] | None = None
    for _ in range(gate_iterations if gating else 0):
        assert threshold is not None
        changes: list[tuple[_Placed, IntArray, IntArray, float]] = []
        for i, (p, d2) in enumerate(zip(placed, d2_all, strict=True)):
            # only local maxima in time: an outlier drags its neighbours' residuals up,
            # and they are judged again after the next solve (already gated ones aside);
            # a gated measurement that fits the new solution is taken back. After the
            # first step only the rows the last re-solve rescored (and their neighbours)
            # can change: the others are not judged again
            whole = windows is None or not p.sorted
            judged = no_windows if windows is None or whole else windows
            idx = np.empty(p.ok.size if whole else _window_rows(p, judged), np.int64)
            is_new = np.empty(idx.size, bool)
            cnt = -1
            while cnt < 0:  # -1: the windows' bound was too small (never expected)
                cnt = kern.gate_changes(
                    d2, p.ok, gated[i], threshold, p.node, p.on_node, p.points,
                    *judged, whole, idx, is_new,
                )  # fmt: skip
                if cnt < 0:
                    whole = True
                    idx = np.empty(p.ok.size, np.int64)
                    is_new = np.empty(idx.size, bool)
            if cnt == 0:
                continue
            idx, first = np.unique(idx[:cnt], return_index=True)  # row-major, once each
            is_new = is_new[:cnt][first]
            n_c = p.ok.shape[1]
            gated[i].flat[idx[is_new]] = True
            gated[i].flat[idx[~is_new]] = False
            for sel, sign in ((idx[is_new], -1.0), (idx[~is_new], 1.0)):
                if sel.size:
                    mi, ci = sel // n_c, sel % n_c
                    system.add(p, mi, ci, sign)
                    changes.append((p, mi, ci, sign))
        if not changes:
            break
        touched, windows = system.resolve_windows(y, changes)
        for i, p in enumerate(placed):
            if p.sorted:  # only the rows of the windows' nodes
                kern.residual_d2_windows(
                    y, p.ok, p.node, p.w, p.on_node, p.z, p.var, p.points, *windows, d2_all[i]
                )
            else:
                kern.residual_d2_near(
                    y, p.ok, touched, p.node, p.w, p.on_node, p.z, p.var, p.points, d2_all[i]
                )
    del kern
    out: FloatArray = y.transpose(0, 3, 2, 1)  # (n, d, 3, P) -> (n, P, 3, d), a view
    if not fast:  # the compiled constant-acceleration solve wrote them
        out[:, ~observed] = np.nan
    return SmoothResult(out, tuple(gated), tuple(d2_all))


def _fast_sets(placed: list[_Placed]) -> bool:
    """Whether the compiled constant-acceleration kernels take these sets as they are: at
    most one set between the nodes, each of its points once, its nodes in time order."""
    off = [p for p in placed if not p.on_node]
    if len(off) > 1:
        return False
    return not off or (np.unique(off[0].points).size == off[0].points.size and off[0].sorted)


#: Unit-process-noise Q⁻¹, FᵀQ⁻¹F and FᵀQ⁻¹ of continuous white noise over a step h:
#: entry (i, j) is ``c[i][j] / h**(2d - 1 - i - j)`` (exact; by time reversal FᵀQ⁻¹F is
#: Q⁻¹ with the signs of its odd off-diagonals flipped).
_INVERSE_PROCESS_COEFFICIENTS = {
    2: np.array(
        [
            [[12.0, -6.0], [-6.0, 4.0]],
            [[12.0, 6.0], [6.0, 4.0]],
            [[12.0, -6.0], [6.0, -2.0]],
        ]
    ),
    3: np.array(
        [
            [[720.0, -360.0, 60.0], [-360.0, 192.0, -36.0], [60.0, -36.0, 9.0]],
            [[720.0, 360.0, 60.0], [360.0, 192.0, 36.0], [60.0, 36.0, 9.0]],
            [[720.0, -360.0, 60.0], [360.0, -168.0, 24.0], [60.0, -24.0, 3.0]],
        ]
    ),
}


def _inverse_process_matrices(
    dt: FloatArray, model: MotionModel | str
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Q⁻¹, FᵀQ⁻¹F and FᵀQ⁻¹ (n, d, d) of unit process noise over steps ``dt`` (closed form:
    no products of the large, cancelling entries of Q⁻¹ and F)."""
    from . import _smoother_kernels as kern  # numba: imported on first use

    h = np.ascontiguousarray(dt, dtype=float)
    d = state_dim(model)
    qi, ftqf, ftqi = (np.empty(h.shape + (d, d)) for _ in range(3))
    kern.inverse_process_into(h, _INVERSE_PROCESS_COEFFICIENTS[d], qi, ftqf, ftqi)
    return qi, ftqf, ftqi


@dataclass(frozen=True, slots=True)
class _Placed:
    """One measurement set placed on the grid."""

    w: FloatArray  # (m, 2d) interpolation weights of nodes k and k + 1
    z: FloatArray  # (m, kp, 3)
    var: FloatArray  # (m, kp)
    ok: BoolArray  # (m, kp) usable
    node: IntArray  # (m,) node k (the node itself when on_node)
    points: IntArray  # (kp,) the smoother's point of each column
    on_node: bool  # every measurement sits on a node
    sorted: bool  # nodes in non-decreasing order
    any_ok: BoolArray  # (kp,) columns with a usable measurement


def _place_set(
    m: Measurements, grid: FloatArray, model: MotionModel | str, edge_tol_s: float, n: int
) -> _Placed:
    t = np.asarray(m.times_s, float)
    d = state_dim(model)
    # read-only views always: one compiled signature of each kernel, whoever the caller
    z = _readonly(np.ascontiguousarray(m.z_m, dtype=float))
    var = _readonly(np.ascontiguousarray(m.var_m2, dtype=float))
    pts = np.ascontiguousarray(m.points, dtype=np.int64)
    if n < 2:
        k, s, inside = _place(t, grid, edge_tol_s)
        with np.errstate(invalid="ignore"):
            ok = np.isfinite(var) & finite_points(z) & inside[:, None]
        node = k.astype(np.int64)
        seen = np.asarray(ok.any(axis=0), bool)
        return _Placed(np.zeros((1, 2 * d)), z, var, ok, node, pts, True, False, seen)
    from . import _smoother_kernels as kern

    k = np.empty(t.size, np.int64)
    s = np.empty(t.size)
    ok = np.empty(var.shape, bool)
    any_ok = np.zeros(var.shape[1], bool)
    if kern.place(np.ascontiguousarray(t), grid, float(edge_tol_s), z, var, k, s, ok, any_ok):
        # on the nodes (the last node is reached with s = 1 from the interval before it)
        node = k + (s == 1.0)
        return _Placed(np.zeros((1, 2 * d)), z, var, ok, node, pts, True, _ascending(node), any_ok)
    w_m = np.empty((t.size, 2 * d))  # interpolation weights (hermite_weights)
    kern.hermite_into(s, k, grid, w_m)
    return _Placed(w_m, z, var, ok, k, pts, False, _ascending(k), any_ok)


def _readonly(a: FloatArray) -> FloatArray:
    v = a.view()
    v.flags.writeable = False
    return v


def _ascending(a: IntArray) -> bool:
    return bool(a.size < 2 or np.all(a[1:] >= a[:-1]))


#: A windowed re-solve is accepted when the change of the positions at its edges is
#: below this (m); beyond the edges the change is smaller still. 10 nm is 50 times below
#: the solve's own rounding noise on the stiff trunk chains (equivalent forms of the same
#: system differ by up to 5e-7 m); 1e-10 m took 25 % more window nodes (10.7 against
#: 9.4 ms of re-solving on the 10-minute session).
_WINDOW_TOL_M = 1e-8


@dataclass(frozen=True, slots=True)
class _System:
    """The smoother's linear system in compact form (see :mod:`._smoother_kernels`)."""

    n: int
    d: int
    qi: FloatArray  # (n - 1, d, d) dynamics of unit process noise per interval
    ftqf: FloatArray
    ftqi: FloatArray
    wl: FloatArray  # (n - 1, P) link / q_point
    p0i: FloatArray  # (P, d, d) prior information
    start_id: IntArray  # (n, P) row of prior_r at a segment start, else -1
    prior_r: FloatArray  # (starts, d, 3) prior information times prior mean
    nd_prec: FloatArray  # (n, P) on-node measurement precision sums
    nd_rz: FloatArray  # (n, 3, P)
    slot: IntArray  # (P,) slot of each point in the interval terms, -1 for none
    iv_m: FloatArray  # (n, 2d, 2d, slots) interval terms of off-node measurements
    iv_rz: FloatArray  # (n, 2d, 3, slots)
    links: BoolArray  # (P, n - 1)
    cols: IntArray  # the points solved (the others' columns of the solution are left unset)
    #: the compiled constant-acceleration path: no interval terms (``iv_*`` empty), the
    #: one set between nodes ``off`` enters the kernels as it is, with ``act`` (m, kp) its
    #: measurements in use and ``lo`` (n + 1,) its first row in each interval
    fast: bool
    off: _Placed | None
    act: BoolArray
    lo: IntArray
    st_lo: IntArray  # (n + 1,) the segment starts of node k: rows st_lo[k]: st_lo[k + 1]
    st_p: IntArray  # (starts,) their points (prior_r's rows are in node order)

    @classmethod
    def build(
        cls,
        grid: FloatArray,
        n_points: int,
        model: MotionModel | str,
        process_noise: float | FloatArray,
        prior_mean: FloatArray | Callable[[IntArray, IntArray], FloatArray] | None,
        prior_cov: FloatArray | None,
        links: BoolArray | None,
        placed: list[_Placed],
        d: int,
        solved: BoolArray,
        fast: bool = False,
    ) -> _System:
        n = grid.size
        if prior_cov is None:
            prior_cov = weak_prior_cov(d)
        pc = np.broadcast_to(np.asarray(prior_cov, float), (n_points, d, d))
        p0i = np.ascontiguousarray(np.linalg.inv(pc[:1]) if _all_same(pc) else np.linalg.inv(pc))
        p0i = np.array(np.broadcast_to(p0i, (n_points, d, d)), order="C")  # one signature
        link = np.ones((n_points, max(n - 1, 0)), bool) if links is None else np.asarray(links)
        q_point = np.broadcast_to(np.asarray(process_noise, float), (n_points,))
        qi, ftqf, ftqi = _inverse_process_matrices(np.diff(grid), model)
        wl = np.where(link.T, 1.0 / q_point[None, :], 0.0)
        # a prior wherever a segment starts: node 0 and every node without a link into it
        start_id = np.full((n, n_points), -1, np.int64)
        start_id[0] = np.arange(n_points)
        cut_k, cut_p = np.nonzero(~link.T & solved)
        start_id[cut_k + 1, cut_p] = n_points + np.arange(cut_k.size)
        starts_k = np.concatenate([np.zeros(n_points, np.int64), cut_k + 1])
        starts_p = np.concatenate([np.arange(n_points), cut_p])
        prior_r = np.zeros((starts_k.size, d, 3))
        if prior_mean is not None:
            from . import _smoother_kernels as kern

            if callable(prior_mean):
                ms = np.asarray(prior_mean(starts_k, starts_p), float)
                if ms.shape != (starts_k.size, 3, d):
                    raise ProcessingError(
                        f"smooth_banded: prior_mean(nodes, points) returned shape {ms.shape}, "
                        f"expected {(starts_k.size, 3, d)}"
                    )
                mean_k, mean_p = np.arange(starts_k.size), np.zeros_like(starts_p)
                pm4 = np.ascontiguousarray(ms[:, None])
            else:
                pm = np.asarray(prior_mean, float)
                pm4 = np.ascontiguousarray(pm if pm.ndim == 4 else pm[None])
                mean_k, mean_p = (starts_k if pm.ndim == 4 else 0 * starts_k), starts_p
            kern.prior_rhs(p0i, starts_p, mean_k, mean_p, pm4, prior_r)
        slot = np.full(n_points, -1, np.int64)
        off_set = next((p for p in placed if not p.on_node), None)
        if fast:
            # slot = the point's column in the set between nodes
            iv_shape = (0, 2 * d, 2 * d, 1)
            lo = np.zeros(n + 1, np.int64)
            act = np.zeros((0, 1), bool)
            if off_set is not None:
                slot[off_set.points] = np.arange(off_set.points.size)
                lo = np.searchsorted(off_set.node, np.arange(n + 1)).astype(np.int64)
                act = np.zeros(off_set.ok.shape, bool)
        else:
            off = [p.points for p in placed if not p.on_node]
            off_pts = np.unique(np.concatenate(off)) if off else np.zeros(0, np.int64)
            slot[off_pts] = np.arange(off_pts.size)
            iv_shape = (n, 2 * d, 2 * d, max(off_pts.size, 1))
            lo = np.zeros(0, np.int64)
            act = np.zeros((0, 1), bool)
        return cls(
            n,
            d,
            np.ascontiguousarray(qi),
            np.ascontiguousarray(ftqf),
            np.ascontiguousarray(ftqi),
            np.ascontiguousarray(wl),
            p0i,
            start_id,
            np.ascontiguousarray(prior_r),
            np.zeros((n, n_points)),
            np.zeros((n, 3, n_points)),
            slot,
            np.zeros(iv_shape),
            np.zeros(iv_shape[:2] + (3,) + iv_shape[3:]),
            link,
            np.flatnonzero(solved),
            fast,
            off_set,
            act,
            lo,
            np.searchsorted(starts_k, np.arange(n + 1)).astype(np.int64),
            starts_p.astype(np.int64),
        )

    def add(self, p: _Placed, mi: IntArray | BoolArray, ci: IntArray | None, sign: float) -> None:
        """Add (sign 1) or remove (−1) measurements of one set: the mask ``mi`` (m, kp)
        (``ci`` None), or the rows ``mi`` and columns ``ci`` in row-major order."""
        from . import _smoother_kernels as kern

        if self.fast and p is self.off:
            # the kernels sum these measurements themselves
            if ci is None:
                self.act[mi] = sign > 0
            else:
                self.act[mi, ci] = sign > 0
            return
        args = (p.node, p.w, p.on_node, p.z, p.var, p.points, sign, self.nd_prec, self.nd_rz,
                self.slot, self.iv_m, self.iv_rz)  # fmt: skip
        if ci is None:
            kern.accumulate(cast(BoolArray, mi), *args)  # ci None: mi is the mask
        else:
            kern.accumulate_at(cast(IntArray, mi), ci, *args)

    def _args(
        self,
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, IntArray]:
        return (self.qi, self.ftqf, self.ftqi, self.wl, self.p0i, self.start_id)

    def _off_args(self) -> tuple[IntArray, FloatArray, FloatArray, FloatArray, BoolArray]:
        """The set between nodes as the fast kernels take it (dummies if there is none)."""
        if self.off is None:
            z, var = _readonly(np.zeros((1, 1, 3))), _readonly(np.ones((1, 1)))
            return (self.lo, np.zeros((1, 6)), z, var, self.act)
        return (self.lo, self.off.w, self.off.z, self.off.var, self.act)

    def solve(
        self,
        on: _Placed | None = None,
        on_d2: FloatArray | None = None,
        off_d2: FloatArray | None = None,
    ) -> FloatArray:
        """States (n, d, 3, P) of the whole system.

        On the fast path, also the residuals (as ``residual_d2``) of the usable
        measurements of the node-sorted set ``on`` into ``on_d2`` and of the set between
        nodes into ``off_d2``, when given.
        """
        from . import _smoother_kernels as kern

        n_p = self.wl.shape[1] if self.n > 1 else self.p0i.shape[0]
        x = np.empty((self.n, self.d, 3, n_p))
        g_buf, g = _take_gains((self.n, self.d, self.d, n_p))
        wl = self.wl if self.n > 1 else np.zeros((1, n_p))
        dyn = (self.qi, self.ftqf, self.ftqi) if self.n > 1 else _empty_dynamics(self.d)
        scratch = np.zeros((4, self.d, 3, n_p))
        args = (self.p0i, self.start_id, self.prior_r, self.nd_prec, self.nd_rz, self.slot)
        if self.fast:
            solved = np.zeros(n_p, bool)
            solved[self.cols] = True
            lo, w, z, var, act = self._off_args()
            none_i, none_f = np.zeros(0, np.int64), np.zeros((0, 1))
            if on is None or on_d2 is None:
                on_args: tuple[
                    IntArray, FloatArray, FloatArray, BoolArray, IntArray, FloatArray
                ] = (
                    none_i,
                    _readonly(np.zeros((0, 1, 3))),
                    _readonly(none_f),
                    np.zeros((0, 1), bool),
                    none_i,
                    none_f,
                )
            else:
                on_lo = np.searchsorted(on.node, np.arange(self.n + 1)).astype(np.int64)
                on_args = (on_lo, on.z, on.var, on.ok, on.points, on_d2)
            off_pts = self.off.points if self.off is not None else none_i
            # one tuple: mypy mis-maps a second *tuple after positional arguments
            bad = kern.chain_solve3(
                x, g, np.zeros((4, 24, n_p)), np.zeros((3, 3, n_p)), *(*dyn, wl, self.p0i,
                self.st_lo, self.st_p, self.prior_r, self.nd_prec, self.nd_rz, self.slot,
                lo, w, z, var, act, np.flatnonzero(self.slot >= 0), solved,
                np.flatnonzero(~solved), off_pts, none_f if off_d2 is None else off_d2,
                *on_args),
            )  # fmt: skip
        else:
            # one tuple: mypy mis-maps a second *tuple after a positional argument
            bad = kern.chain_solve(x, g, scratch, *(*dyn, wl, *args), self.iv_m, self.iv_rz)
        _GAINS["buf"] = g_buf
        if bad >= 0:
            raise np.linalg.LinAlgError(
                f"smooth_banded: the information matrix is not positive definite at node {bad}"
            )
        return x

    def resolve_windows(
        self,
        y: FloatArray,
        changes: list[tuple[_Placed, IntArray, IntArray, float]],
        width: int = 64,
    ) -> tuple[BoolArray, tuple[IntArray, IntArray, IntArray]]:
        """Update ``y`` (in place) after the measurement changes (already applied to the
        system); returns the (n, P) nodes updated and the same as windows (point, first
        node, last node), disjoint per point.

        ``y`` solved the system before the change; the residual of the changed system is
        sign·w·(z − wᵀy)/σ² at the changed measurements' nodes. The correction is solved
        only on windows of nodes around them, the rest of ``y`` held fixed; a window
        whose correction has not died out at its edges is widened and solved again, up
        to the whole trajectory of its point.
        """
        from . import _smoother_kernels as kern

        n, d = self.n, self.d
        # residual contributions: (point, node, state, values (3,)) of every change
        r_pt, r_node, r_state, r_val = [], [], [], []
        for p, mi, ci, sign in changes:  # rows and columns of each change, row-major
            pred = np.empty((mi.size, 3))
            kern.predict(y, mi, ci, p.node, p.w, p.on_node, p.points, pred)
            res = (p.z[mi, ci] - pred) * (sign / p.var[mi, ci])[:, None]
            pts, nodes = p.points[ci], p.node[mi]
            if p.on_node:
                r_pt.append(pts)
                r_node.append(nodes)
                r_state.append(np.zeros(mi.size, np.int64))
                r_val.append(res)
                continue
            for a in range(2 * d):
                r_pt.append(pts)
                r_node.append(nodes + a // d)
                r_state.append(np.full(mi.size, a % d, np.int64))
                r_val.append(p.w[mi, a, None] * res)
        point = np.concatenate(r_pt)
        node = np.concatenate(r_node)
        state = np.concatenate(r_state)
        vals = np.concatenate(r_val)
        key = point * n + node
        widths = np.full(key.size, width, np.int64)
        touched = np.zeros((n, self.wl.shape[1] if n > 1 else 1), bool)
        prev: tuple[IntArray, IntArray, IntArray, FloatArray] | None = None
        while True:
            lo = point * n + np.maximum(node - widths, 0)
            hi = point * n + np.minimum(node + widths, n - 1)
            order = np.argsort(lo, kind="stable")
            lo_s, hi_s = lo[order], hi[order]
            start = np.ones(lo_s.size, bool)
            start[1:] = (lo_s[1:] > np.maximum.accumulate(hi_s)[:-1] + 1) | (
                lo_s[1:] // n != lo_s[:-1] // n
            )
            win_of = np.cumsum(start) - 1  # window of each (sorted) change
            w_lo = lo_s[start]
            w_hi = np.maximum.reduceat(hi_s, np.flatnonzero(start))
            w_pt = w_lo // n
            n_blk = w_hi - w_lo + 1
            offs = np.cumsum(n_blk) - n_blk
            total = int(n_blk.sum())
            r = np.zeros((total, d, 3))
            at = offs[win_of] + key[order] - w_lo[win_of]
            np.add.at(r, (at, state[order]), vals[order])
            delta = np.empty((total, d, 3))
            # a window the last round solved as it is now (same nodes, so the same changes
            # and right-hand side) keeps its solution: only the widened or merged ones are
            # solved again (each window's solve is independent of the others)
            todo = _unsolved_windows(w_lo, w_hi, offs, delta, prev)
            win = (w_pt[todo], (w_lo % n)[todo], (w_hi % n)[todo], offs[todo], r,
                   delta[..., None])  # fmt: skip
            if self.fast:
                bad = kern.window_solve3(
                    *win, np.empty((total, d, d, 1)), np.zeros((2, 3, 3, 1)), *self._args(),
                    self.prior_r, self.nd_prec, self.nd_rz, self.slot, *self._off_args(),
                )  # fmt: skip
            else:
                bad = kern.window_solve(
                    *win, np.empty((total, d, d, 1)), np.zeros((4, d, 3, 1)), *self._args(),
                    self.nd_prec, self.slot, self.iv_m,
                )  # fmt: skip
            if bad >= 0:
                raise np.linalg.LinAlgError(
                    "smooth_banded: a re-solve window is not positive definite"
                )
            # edge check: the largest position change within a few nodes of each inner edge
            # per node of the windows (numpy's max over a trailing axis of 3 is slow)
            pos = np.maximum(np.maximum(np.abs(delta[:, 0, 0]), np.abs(delta[:, 0, 1])),
                             np.abs(delta[:, 0, 2]))  # fmt: skip
            edge = np.maximum(1, np.minimum(8, n_blk // 4))
            fail = np.zeros(w_lo.size, bool)
            worst = np.zeros(w_lo.size)
            for first in (True, False):
                inner = (w_lo % n > 0) if first else (w_hi % n < n - 1)
                idx = np.flatnonzero(inner)
                if idx.size == 0:
                    continue
                e = edge[idx]
                base = offs[idx] if first else offs[idx] + n_blk[idx] - e
                e_off = np.cumsum(e) - e
                sel = np.repeat(base, e) + np.arange(int(e.sum())) - np.repeat(e_off, e)
                at_edge = np.maximum.reduceat(pos[sel], e_off)
                worst[idx] = np.maximum(worst[idx], at_edge)
                fail[idx] |= at_edge > _WINDOW_TOL_M
            if not np.any(fail):
                kern.add_windows(y, delta, touched, w_pt, w_lo % n, w_hi % n, offs)
                return touched, (w_pt, w_lo % n, w_hi % n)
            prev = (w_lo, w_hi, offs, delta)
            # widen by the decay seen so far: edge / peak fell over half the window width
            peak = np.maximum.reduceat(pos, offs)
            with np.errstate(divide="ignore", invalid="ignore"):
                need = np.log(peak / _WINDOW_TOL_M) / np.log(peak / worst)
            grow = np.clip(np.nan_to_num(1.25 * need, nan=2.0, posinf=8.0), 2.0, 8.0)
            widths[order] = np.ceil(widths[order] * np.where(fail[win_of], grow[win_of], 1.0))


#: The solves' gains (scratch, every element written before it is read) kept between
#: calls: a fresh (n, d, d, P) array is 32 MB on the 10-minute session, and whether its
#: pages were faulted in afresh depended on glibc's adaptive mmap threshold (0 to ~3500
#: minor faults per process_session, up to ~3 ms of CPU; with the kept buffer, 0 every
#: time). One buffer, the largest so far; a solve takes it out while it runs
#: (``dict.pop`` is atomic), so concurrent solves in other threads allocate their own.
_GAINS: dict[str, FloatArray] = {}


def _take_gains(shape: tuple[int, int, int, int]) -> tuple[FloatArray, FloatArray]:
    """The kept buffer (1-D; a new one when it is missing or too small) and a C-contiguous
    float64 view of it of ``shape`` (uninitialised); put the buffer back into ``_GAINS``
    after the solve."""
    size = shape[0] * shape[1] * shape[2] * shape[3]
    buf = _GAINS.pop("buf", None)
    if buf is None or buf.size < size:
        buf = np.empty(max(size, 1))
    return buf, buf[:size].reshape(shape)


def _unsolved_windows(
    w_lo: IntArray,
    w_hi: IntArray,
    offs: IntArray,
    delta: FloatArray,
    prev: tuple[IntArray, IntArray, IntArray, FloatArray] | None,
) -> IntArray:
    """The windows (indices) of a re-solve round left to solve: those of the last round
    ``prev`` (its ``w_lo``, ``w_hi``, ``offs``, ``delta``) with the same first and last
    node have their rows of ``delta`` copied from it instead."""
    if prev is None or prev[0].size == 0:
        return np.arange(w_lo.size)
    p_lo, p_hi, p_offs, p_delta = prev
    j = np.minimum(np.searchsorted(p_lo, w_lo), p_lo.size - 1)  # both sorted by w_lo
    same = (p_lo[j] == w_lo) & (p_hi[j] == w_hi)
    for i in np.flatnonzero(same):
        rows = int(w_hi[i] - w_lo[i]) + 1
        delta[offs[i] : offs[i] + rows] = p_delta[p_offs[j[i]] : p_offs[j[i]] + rows]
    return np.flatnonzero(~same)


def _window_rows(p: _Placed, windows: tuple[IntArray, IntArray, IntArray]) -> int:
    """An upper bound of the measurements :func:`gate_changes` judges in ``windows``."""
    w_pt, w_lo, w_hi = windows
    lo = np.searchsorted(p.node, w_lo - (0 if p.on_node else 1))
    hi = np.searchsorted(p.node, w_hi, side="right")
    per_row = np.count_nonzero(p.points[:, None] == w_pt[None, :], axis=0)
    return int(np.sum((hi - lo + 2) * per_row))


def _all_same(a: FloatArray) -> bool:
    return bool(a.shape[0] <= 1 or np.all(a == a[:1]))


def _empty_dynamics(d: int) -> tuple[FloatArray, FloatArray, FloatArray]:
    z = np.zeros((1, d, d))
    return z, z, z


# -- causal filter (online) -------------------------------------------------------------


class CausalKalman:
    """The Kalman filter frame by frame, for live capture.

    Each point starts at its first measurement (position = measurement, velocity and
    acceleration 0 with wide variances). ``predict(t_s)`` then ``update(z, var)`` per
    sensor frame. A point with no accepted measurement for more than ``max_gap_s`` reads
    NaN and restarts at its next measurement.

    Parameters
    ----------
    n_points : int
    model : MotionModel or str
    process_noise : float or ndarray of shape (n_points,)
    gate_probability : float or None
        Chi-square gate on the innovation (3 dof); None disables gating.
    max_gap_s : float
    init_velocity_std, init_acceleration_std : float
        Initial standard deviations (m/s, m/s²).

    Attributes
    ----------
    x : ndarray of shape (n_points, 3, d)
    P : ndarray of shape (n_points, d, d)
    n_gated : int
        Measurements rejected so far.
    """

    def __init__(
        self,
        n_points: int,
        *,
        model: MotionModel | str = MotionModel.CONSTANT_ACCELERATION,
        process_noise: float | FloatArray = 50.0,
        gate_probability: float | None = 0.999,
        max_gap_s: float = 0.25,
        init_velocity_std: float = 1.0,
        init_acceleration_std: float = 10.0,
    ) -> None:
        self.model = MotionModel(model)
        self.d = state_dim(self.model)
        self.n_points = int(n_points)
        self.process_noise = np.broadcast_to(
            np.asarray(process_noise, float), (int(n_points),)
        ).copy()
        self.threshold = None if gate_probability is None else gate_threshold(gate_probability)
        self.max_gap_s = float(max_gap_s)
        self._init_var = np.array([0.0, init_velocity_std**2, init_acceleration_std**2][: self.d])
        self.x = np.full((self.n_points, 3, self.d), np.nan)
        self.P = np.full((self.n_points, self.d, self.d), np.nan)
        self.t_s: float | None = None
        self.last_update_s = np.full(self.n_points, -np.inf)
        self.n_gated = 0
        self._rejected_in_row = np.zeros(self.n_points, np.int64)

    @property
    def alive(self) -> BoolArray:
        """Points with an estimate (measured within ``max_gap_s`` of the current time)."""
        if self.t_s is None:
            return np.zeros(self.n_points, bool)
        return (self.t_s - self.last_update_s) <= self.max_gap_s

    def predict(self, t_s: float) -> None:
        """Advance every point to time ``t_s`` (no-op for times not after the current)."""
        if self.t_s is None:
            self.t_s = float(t_s)
            return
        dt = float(t_s) - self.t_s
        if dt <= 0:
            return
        f = transition_matrices(np.array(dt), self.model)
        q = process_covariances(np.array(dt), self.model, 1.0)
        self.x = np.einsum("ij,pcj->pci", f, self.x)
        self.P = f @ self.P @ f.T + self.process_noise[:, None, None] * q
        self.t_s = float(t_s)

    def update(self, z_m: FloatArray, var_m2: FloatArray) -> BoolArray:
        """Update with position measurements of every point at the current time.

        Parameters
        ----------
        z_m : ndarray of shape (n_points, 3)
            NaN where not measured.
        var_m2 : ndarray of shape (n_points,)
            ``inf`` where not measured.

        Returns
        -------
        gated : ndarray of shape (n_points,), bool
        """
        if self.t_s is None:
            raise RuntimeError("CausalKalman.update before the first predict(t_s)")
        z = np.asarray(z_m, float)
        var = np.asarray(var_m2, float)
        ok = np.isfinite(var) & np.all(np.isfinite(z), axis=-1)
        # (re)start points that have no estimate
        start = ok & ~self.alive
        # a point whose measurements are rejected several times in a row has lost track
        start |= ok & (self._rejected_in_row >= 3)
        if np.any(start):
            x0 = np.zeros((int(start.sum()), 3, self.d))
            x0[:, :, 0] = z[start]
            p0 = np.zeros((int(start.sum()), self.d, self.d))
            idx = np.arange(self.d)
            p0[:, idx, idx] = self._init_var
            p0[:, 0, 0] = var[start]
            self.x[start] = x0
            self.P[start] = p0
            self.last_update_s[start] = self.t_s
            self._rejected_in_row[start] = 0
        rest = ok & ~start
        x, p, _, gated = _update(
            np.where(rest[:, None, None], self.x, 0.0),
            np.where(rest[:, None, None], self.P, 1.0),
            z,
            np.where(rest, var, np.inf),
            self.threshold,
        )
        accepted = rest & ~gated
        self.x[rest] = x[rest]
        self.P[rest] = p[rest]
        self.last_update_s[accepted] = self.t_s
        self._rejected_in_row[accepted] = 0
        self._rejected_in_row[gated] += 1
        self.n_gated += int(gated.sum())
        return gated

    def positions(self) -> FloatArray:
        """Current position estimates (n_points, 3); NaN for points without one."""
        out = self.x[:, :, 0].copy()
        out[~self.alive] = np.nan
        return out

    def position_variance(self) -> FloatArray:
        """Current per-coordinate position variance (n_points,); inf without an estimate."""
        var = self.P[:, 0, 0].copy()
        var[~self.alive] = np.inf
        return var
