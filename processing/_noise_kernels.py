"""Compiled kernels of the process-noise estimates (numba, cached on disk).

:func:`robust_log_likelihood` runs a causal constant-acceleration Kalman filter over the
Kinect samples of a few points, once per candidate process noise, and sums the Gaussian
log-likelihood of its innovations; an innovation beyond the chi-square gate counts as if
it were at the gate and does not update the filter (the smoother gates it too); three in a
row restart the point. The candidate with the largest sum explains the samples best:
unfollowed motion makes a small process noise miss (large innovations, capped), noise
larger than the Kinect model does not favour a larger one (its predictions, following the
noise, miss more). :func:`scalar_log_likelihoods` is the same for one scalar series (a
coordinate of the trunk's pose, :mod:`._trunk_pose`), :func:`most_likely` its search
over the candidates, and :func:`smooth_series` the Rauch–Tung–Striebel smoother of such a
series under the chosen one. All three filters share :func:`predict_covariance` and
:func:`update_covariance`.

The smoother uses every sample and starts again only after a gap: a trunk that turns
faster than the chosen process noise expects (a real subject's 3 deg per frame) had its
samples gated and its filter restarted, and the frames between swung by up to 16 deg; the
outliers were left out before (the joints' smoother gates the Kinect samples, and each
sample averages three frames of six joints). It is in covariance form rather than the
banded information form of :mod:`._smoother_kernels`: a pose coordinate that never moves
is most likely under a process noise (1e-12) whose inverse the banded Cholesky could not
take (not positive definite).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit

__all__ = [
    "most_likely",
    "predict_covariance",
    "robust_log_likelihood",
    "scalar_log_likelihoods",
    "smooth_series",
    "update_covariance",
]

#: A point whose innovations are gated this many times in a row has lost track and starts
#: again at its next sample, as the online filter does (a filter that stays off after one
#: jump would otherwise pay the capped term for every sample that follows).
_MISSED_IN_ROW = 3

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]
#: A symmetric 3×3 matrix by its upper triangle (p00, p01, p02, p11, p12, p22).
Symmetric3 = tuple[float, float, float, float, float, float]


@njit(cache=True, nogil=True, error_model="numpy")
def robust_log_likelihood(  # pragma: no cover
    t: FloatArray,
    z: FloatArray,
    var: FloatArray,
    process_noise: FloatArray,
    gate: float,
    max_gap_s: float,
    out: FloatArray,
) -> None:
    """Sum over points, samples and candidates of the capped innovation log-likelihood.

    ``t`` (n,) seconds; ``z`` (n, P, 3) positions; ``var`` (n, P) per-coordinate variance,
    non-finite where not measured; ``process_noise`` (m,) candidates (white jerk, m²/s⁵);
    ``gate`` the chi-square threshold (3 dof); a point whose samples are more than
    ``max_gap_s`` apart starts again (no term). Writes ``out`` (m,).
    """
    n, n_p = var.shape
    for iq in range(process_noise.shape[0]):
        q = process_noise[iq]
        total = 0.0
        for p in range(n_p):
            started = False
            t_last = 0.0
            missed = 0  # innovations gated in a row
            x0 = np.zeros(3)
            x1 = np.zeros(3)
            x2 = np.zeros(3)
            p00 = p01 = p02 = p11 = p12 = p22 = 0.0
            for k in range(n):
                v = var[k, p]
                if not (v > 0.0 and v < np.inf):
                    continue
                if not (np.isfinite(z[k, p, 0]) and np.isfinite(z[k, p, 1])
                        and np.isfinite(z[k, p, 2])):  # fmt: skip
                    continue
                dt = t[k] - t_last
                if not started or dt > max_gap_s or missed >= _MISSED_IN_ROW:
                    missed = 0
                    for c in range(3):
                        x0[c] = z[k, p, c]
                        x1[c] = 0.0
                        x2[c] = 0.0
                    p00, p01, p02, p11, p12, p22 = v, 0.0, 0.0, 1.0, 0.0, 100.0
                    started = True
                    t_last = t[k]
                    continue
                t_last = t[k]
                # predict: x = F x, P = F P Fᵀ + q Q(dt)
                h2 = 0.5 * dt * dt
                for c in range(3):
                    x0[c] = x0[c] + dt * x1[c] + h2 * x2[c]
                    x1[c] = x1[c] + dt * x2[c]
                p00, p01, p02, p11, p12, p22 = predict_covariance(
                    p00, p01, p02, p11, p12, p22, dt, q
                )
                s = p00 + v
                d2 = 0.0
                for c in range(3):
                    r = z[k, p, c] - x0[c]
                    d2 += r * r
                d2 /= s
                total += -0.5 * (3.0 * np.log(s) + min(d2, gate))
                if d2 >= gate:
                    missed += 1
                    continue  # gated: no update
                missed = 0
                k0, k1, k2 = p00 / s, p01 / s, p02 / s
                for c in range(3):
                    r = z[k, p, c] - x0[c]
                    x0[c] += k0 * r
                    x1[c] += k1 * r
                    x2[c] += k2 * r
                p00, p01, p02, p11, p12, p22 = update_covariance(p00, p01, p02, p11, p12, p22, s)
        out[iq] = total


@njit(cache=True, nogil=True, inline="always")
def predict_covariance(  # pragma: no cover
    p00: float, p01: float, p02: float, p11: float, p12: float, p22: float, dt: float, q: float
) -> Symmetric3:
    """``F P Fᵀ + q Q(dt)`` of the constant-acceleration model, P symmetric by its upper
    triangle."""
    h2 = 0.5 * dt * dt
    a00 = p00 + 2 * dt * p01 + 2 * h2 * p02 + dt * dt * p11 + 2 * dt * h2 * p12
    a00 += h2 * h2 * p22
    a01 = p01 + dt * p02 + dt * p11 + (h2 + dt * dt) * p12 + dt * h2 * p22
    a02 = p02 + dt * p12 + h2 * p22
    a11 = p11 + 2 * dt * p12 + dt * dt * p22
    a12 = p12 + dt * p22
    d3 = dt * dt * dt
    return (
        a00 + q * d3 * dt * dt / 20.0,
        a01 + q * d3 * dt / 8.0,
        a02 + q * d3 / 6.0,
        a11 + q * d3 / 3.0,
        a12 + q * dt * dt / 2.0,
        p22 + q * dt,
    )


@njit(cache=True, nogil=True, inline="always")
def update_covariance(  # pragma: no cover
    p00: float, p01: float, p02: float, p11: float, p12: float, p22: float, s: float
) -> Symmetric3:
    """P after a position update of innovation variance ``s`` (gain ``P[:, 0] / s``)."""
    k0, k1, k2 = p00 / s, p01 / s, p02 / s
    return (
        p00 - k0 * p00,
        p01 - k0 * p01,
        p02 - k0 * p02,
        p11 - k1 * p01,
        p12 - k1 * p02,
        p22 - k2 * p02,
    )


@njit(cache=True, nogil=True, error_model="numpy")
def scalar_log_likelihoods(  # pragma: no cover
    t: FloatArray,
    z: FloatArray,
    var: FloatArray,
    restart: BoolArray,
    q: FloatArray,
    gate: float,
    max_gap_s: float,
    out: FloatArray,
) -> None:
    """:func:`robust_log_likelihood` of one scalar series, per candidate ``q[i]`` in
    ``out[i]``, its filter also starting again where ``restart`` (m,) is True; ``gate``
    the chi-square threshold of 1 dof."""
    for iq in range(q.shape[0]):
        total = 0.0
        t_last = 0.0
        started = False
        missed = 0
        x0 = x1 = x2 = 0.0
        p00 = p01 = p02 = p11 = p12 = p22 = 0.0
        for k in range(t.shape[0]):
            v = var[k]
            if not (v > 0.0 and v < np.inf and np.isfinite(z[k])):
                continue
            dt = t[k] - t_last
            t_last = t[k]
            if not started or restart[k] or dt > max_gap_s or missed >= _MISSED_IN_ROW:
                x0, x1, x2 = z[k], 0.0, 0.0
                p00, p01, p02, p11, p12, p22 = v, 0.0, 0.0, 1.0, 0.0, 100.0
                started = True
                missed = 0
                continue
            h2 = 0.5 * dt * dt
            x0 = x0 + dt * x1 + h2 * x2
            x1 = x1 + dt * x2
            p00, p01, p02, p11, p12, p22 = predict_covariance(
                p00, p01, p02, p11, p12, p22, dt, q[iq]
            )
            s = p00 + v
            r = z[k] - x0
            d2 = r * r / s
            total += -0.5 * (np.log(s) + min(d2, gate))
            if d2 >= gate:
                missed += 1
                continue
            missed = 0
            x0 += p00 / s * r
            x1 += p01 / s * r
            x2 += p02 / s * r
            p00, p01, p02, p11, p12, p22 = update_covariance(p00, p01, p02, p11, p12, p22, s)
        out[iq] = total


@njit(cache=True, nogil=True)
def most_likely(  # pragma: no cover
    t: FloatArray,
    z: FloatArray,
    var: FloatArray,
    restart: BoolArray,
    q: FloatArray,
    gate: float,
    max_gap_s: float,
    best: IntArray,
) -> None:
    """Per series ``z[c]`` (C, m) with ``var[c]``, the index ``best[c]`` of the most
    likely of the increasing candidates ``q`` (:func:`scalar_log_likelihoods`), by a
    search that halves its step around the best so far: every fourth candidate, then two
    either side, then one (12 likelihoods of 29; the likelihood is smooth and
    single-peaked in log q)."""
    n_q = q.shape[0]
    one = np.empty(1)
    ll = np.empty(1)
    for c in range(z.shape[0]):
        b = -1
        b_ll = -np.inf
        for i in range(0, n_q, 4):
            one[0] = q[i]
            scalar_log_likelihoods(t, z[c], var[c], restart, one, gate, max_gap_s, ll)
            if ll[0] > b_ll:
                b, b_ll = i, ll[0]
        for step in (2, 1):
            centre = b
            for i in (centre - step, centre + step):
                if 0 <= i < n_q:
                    one[0] = q[i]
                    scalar_log_likelihoods(t, z[c], var[c], restart, one, gate, max_gap_s, ll)
                    if ll[0] > b_ll:
                        b, b_ll = i, ll[0]
        best[c] = b


@njit(cache=True, nogil=True, error_model="numpy")
def smooth_series(  # pragma: no cover
    t: FloatArray,
    z: FloatArray,
    var: FloatArray,
    q: float,
    max_gap_s: float,
    out: FloatArray,
    start: BoolArray,
) -> None:
    """Smoothed states of one scalar series at its samples (constant acceleration).

    ``t`` (m,) increasing seconds; ``z`` (m,) samples; ``var`` (m,) their variance (a
    sample that is NaN or has a non-finite variance is skipped); ``q`` the process noise;
    samples more than ``max_gap_s`` apart start the filter again, as
    :func:`scalar_log_likelihoods` starts it (no gate). Writes ``out`` (m, 3) (position,
    velocity, acceleration; NaN at samples skipped) and ``start`` (m,): where the filter
    started. The forward pass keeps, per sample, its prediction and the backward gain
    ``G = P_f[j] Fᵀ P_p[k]⁻¹`` from the previous used sample ``j``; the backward pass is
    ``x_s[j] = x_f[j] + G (x_s[k] - x_p[k])``, not across a start.
    """
    m = t.shape[0]
    x_p = np.empty((m, 3))
    gain = np.empty((m, 3, 3))
    prev = np.full(m, -1)  # the previous used sample, if linked to it
    a = np.empty((3, 3))
    inv = np.empty((3, 3))
    x0 = x1 = x2 = 0.0
    p00 = p01 = p02 = p11 = p12 = p22 = 0.0
    t_last = 0.0
    last = -1
    started = False
    for k in range(m):
        start[k] = False
        out[k, 0] = out[k, 1] = out[k, 2] = np.nan
        v = var[k]
        if not (v > 0.0 and v < np.inf and np.isfinite(z[k])):
            continue
        dt = t[k] - t_last
        if not started or dt > max_gap_s:
            x0, x1, x2 = z[k], 0.0, 0.0  # as scalar_log_likelihoods starts
            p00, p01, p02, p11, p12, p22 = v, 0.0, 0.0, 1.0, 0.0, 100.0
            started = True
            start[k] = True
        else:
            h2 = 0.5 * dt * dt
            # a = P_f[j] Fᵀ, from the filtered covariance before the prediction
            a[0, 0] = p00 + dt * p01 + h2 * p02
            a[0, 1] = p01 + dt * p02
            a[0, 2] = p02
            a[1, 0] = p01 + dt * p11 + h2 * p12
            a[1, 1] = p11 + dt * p12
            a[1, 2] = p12
            a[2, 0] = p02 + dt * p12 + h2 * p22
            a[2, 1] = p12 + dt * p22
            a[2, 2] = p22
            x0 = x0 + dt * x1 + h2 * x2
            x1 = x1 + dt * x2
            p00, p01, p02, p11, p12, p22 = predict_covariance(p00, p01, p02, p11, p12, p22, dt, q)
            x_p[k, 0], x_p[k, 1], x_p[k, 2] = x0, x1, x2
            _symmetric_inverse3(p00, p01, p02, p11, p12, p22, inv)
            for r in range(3):
                for c in range(3):
                    gain[k, r, c] = a[r, 0] * inv[0, c] + a[r, 1] * inv[1, c] + a[r, 2] * inv[2, c]
            prev[k] = last
            s = p00 + v
            r0 = z[k] - x0
            x0 += p00 / s * r0
            x1 += p01 / s * r0
            x2 += p02 / s * r0
            p00, p01, p02, p11, p12, p22 = update_covariance(p00, p01, p02, p11, p12, p22, s)
        out[k, 0], out[k, 1], out[k, 2] = x0, x1, x2  # filtered, then smoothed
        t_last = t[k]
        last = k
    for k in range(m - 1, -1, -1):
        j = prev[k]
        if j < 0:
            continue
        d0 = out[k, 0] - x_p[k, 0]
        d1 = out[k, 1] - x_p[k, 1]
        d2 = out[k, 2] - x_p[k, 2]
        for r in range(3):
            out[j, r] += gain[k, r, 0] * d0 + gain[k, r, 1] * d1 + gain[k, r, 2] * d2


@njit(cache=True, nogil=True, inline="always")
def _symmetric_inverse3(  # pragma: no cover
    p00: float, p01: float, p02: float, p11: float, p12: float, p22: float, out: FloatArray
) -> None:
    """The inverse of the symmetric 3×3 matrix of the upper triangle p00..p22, by
    cofactors, into ``out``."""
    c00 = p11 * p22 - p12 * p12
    c01 = p12 * p02 - p01 * p22
    c02 = p01 * p12 - p11 * p02
    det = p00 * c00 + p01 * c01 + p02 * c02
    out[0, 0] = c00 / det
    out[0, 1] = out[1, 0] = c01 / det
    out[0, 2] = out[2, 0] = c02 / det
    out[1, 1] = (p00 * p22 - p02 * p02) / det
    out[1, 2] = out[2, 1] = (p02 * p01 - p00 * p12) / det
    out[2, 2] = (p00 * p11 - p01 * p01) / det
