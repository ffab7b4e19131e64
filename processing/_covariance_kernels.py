"""Compiled posterior covariances of position-measured chains (numba, cached on disk).

:func:`~armcap.processing._kalman.smoothed_covariances` needs only the covariances of the
Rauch–Tung–Striebel smoother, not its means, for a few chains of one coordinate each
(a frame's measurement variance per chain, ``inf`` where none): the forward filter's
predicted and updated covariances, then the backward pass. The numpy
:func:`~armcap.processing.kalman_filter` and :func:`~armcap.processing.rts_smooth` take
769 ms of CPU for four chains over 10 minutes at 30 Hz (a Python loop over the frames,
the means carried along); this kernel 21.8 ms, 35 times less
(``tests/benchmarks/bench_covariances.py``, best of 5, one CPU of a shared machine), its
small products and the Cholesky solve of the backward gain written out so that nothing
is allocated per frame (numpy's ``@`` and ``inv`` inside the kernel: 274 ms).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit

__all__ = ["smoothed_covariances"]

FloatArray = npt.NDArray[np.float64]

_jit = njit(cache=True, nogil=True, error_model="numpy")


@_jit
def _product(a: FloatArray, b: FloatArray, out: FloatArray) -> None:  # pragma: no cover
    """``out = a @ b`` for small square matrices, without allocating."""
    d = a.shape[0]
    for i in range(d):
        for j in range(d):
            acc = 0.0
            for k in range(d):
                acc += a[i, k] * b[k, j]
            out[i, j] = acc


@_jit
def _solve_spd(a: FloatArray, b: FloatArray, work: FloatArray) -> None:  # pragma: no cover
    """``b = a⁻¹ b`` in place for a small symmetric positive definite ``a`` (Cholesky
    into ``work``)."""
    d = a.shape[0]
    for j in range(d):
        acc = a[j, j]
        for k in range(j):
            acc -= work[j, k] * work[j, k]
        work[j, j] = np.sqrt(acc)
        for i in range(j + 1, d):
            acc = a[i, j]
            for k in range(j):
                acc -= work[i, k] * work[j, k]
            work[i, j] = acc / work[j, j]
    for c in range(b.shape[1]):
        for i in range(d):  # forward: L y = b
            acc = b[i, c]
            for k in range(i):
                acc -= work[i, k] * b[k, c]
            b[i, c] = acc / work[i, i]
        for i in range(d - 1, -1, -1):  # backward: Lᵀ x = y
            acc = b[i, c]
            for k in range(i + 1, d):
                acc -= work[k, i] * b[k, c]
            b[i, c] = acc / work[i, i]


@_jit
def smoothed_covariances(
    f: FloatArray, q: FloatArray, var_m2: FloatArray, p0: FloatArray
) -> FloatArray:  # pragma: no cover - compiled
    """Smoothed covariances (n, m, d, d) of ``m`` chains over ``n`` frames.

    ``f``, ``q``: (n, d, d) transition and process covariances into each frame (row 0
    unused); ``var_m2``: (n, m) position measurement variances (``inf``: none);
    ``p0``: (d, d) prior covariance at frame 0, before its measurement.
    """
    n, m = var_m2.shape
    d = p0.shape[0]
    ft = np.ascontiguousarray(f.transpose(0, 2, 1))
    predicted = np.empty((n, m, d, d))
    smoothed = np.empty((n, m, d, d))  # the filter's updated ones, then smoothed in place
    fp = np.empty((d, d))
    gain = np.empty((d, d))
    diff = np.empty((d, d))
    work = np.empty((d, d))
    for c in range(m):
        p = predicted[0, c]
        p[:, :] = p0
        for k in range(n):
            if k > 0:  # predict: F P Fᵀ + Q
                _product(f[k], smoothed[k - 1, c], fp)
                _product(fp, ft[k], predicted[k, c])
                for i in range(d):
                    for j in range(d):
                        predicted[k, c, i, j] += q[k, i, j]
            p = predicted[k, c]
            u = smoothed[k, c]
            u[:, :] = p
            r = var_m2[k, c]
            if np.isfinite(r):  # update with a position measurement
                s = p[0, 0] + r
                for i in range(d):
                    for j in range(d):
                        u[i, j] = p[i, j] - p[i, 0] * p[0, j] / s
        for k in range(n - 2, -1, -1):
            # gain G = U Fᵀ P⁻¹, i.e. Gᵀ = P⁻¹ F U (P, U symmetric)
            _product(f[k + 1], smoothed[k, c], gain)
            _solve_spd(predicted[k + 1, c], gain, work)
            for i in range(d):
                for j in range(d):
                    diff[i, j] = smoothed[k + 1, c, i, j] - predicted[k + 1, c, i, j]
            # U + G (S - P) Gᵀ, with G = gainᵀ
            for i in range(d):
                for j in range(d):
                    acc = 0.0
                    for a in range(d):
                        for b in range(d):
                            acc += gain[a, i] * diff[a, b] * gain[b, j]
                    smoothed[k, c, i, j] += acc
    return smoothed
