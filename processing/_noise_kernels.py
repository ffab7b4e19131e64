"""Compiled kernel of the trunk's process-noise estimate (numba, cached on disk).

:func:`robust_log_likelihood` runs a causal constant-acceleration Kalman filter over the
Kinect samples of a few points, once per candidate process noise, and sums the Gaussian
log-likelihood of its innovations; an innovation beyond the chi-square gate counts as if
it were at the gate and does not update the filter (the smoother gates it too); three in a
row restart the point. The
candidate with the largest sum explains the samples best: unfollowed motion makes a small
process noise miss (large innovations, capped), noise larger than the Kinect model does
not favour a larger one (its predictions, following the noise, miss more).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["robust_log_likelihood"]

#: A point whose innovations are gated this many times in a row has lost track and starts
#: again at its next sample, as the online filter does (a filter that stays off after one
#: jump would otherwise pay the capped term for every sample that follows).
_MISSED_IN_ROW = 3


@njit(cache=True, nogil=True, error_model="numpy")
def robust_log_likelihood(t, z, var, process_noise, gate, max_gap_s, out):  # pragma: no cover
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
                a00 = p00 + 2 * dt * p01 + 2 * h2 * p02 + dt * dt * p11 + 2 * dt * h2 * p12
                a00 += h2 * h2 * p22
                a01 = p01 + dt * p02 + dt * p11 + (h2 + dt * dt) * p12 + dt * h2 * p22
                a02 = p02 + dt * p12 + h2 * p22
                a11 = p11 + 2 * dt * p12 + dt * dt * p22
                a12 = p12 + dt * p22
                a22 = p22
                d3 = dt * dt * dt
                p00 = a00 + q * d3 * dt * dt / 20.0
                p01 = a01 + q * d3 * dt / 8.0
                p02 = a02 + q * d3 / 6.0
                p11 = a11 + q * d3 / 3.0
                p12 = a12 + q * dt * dt / 2.0
                p22 = a22 + q * dt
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
                p22 -= k2 * p02
                p12 -= k1 * p02
                p11 -= k1 * p01
                p02 -= k0 * p02
                p01 -= k0 * p01
                p00 -= k0 * p00
        out[iq] = total
