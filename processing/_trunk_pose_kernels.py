"""Compiled kernels of the trunk pose (numba, cached on disk).

- :func:`block_means`: the trunk's samples averaged over blocks of a fixed duration;
- :func:`pose_coordinates`, :func:`poses_from_coordinates`: poses to six coordinates
  (rotation vector and shift along a reference pose's axes) and back;
- :func:`smooth_series`: the Rauch–Tung–Striebel smoother of one scalar series under the
  constant-acceleration model (white jerk ``q``), measured in position, in covariance
  form: the causal filter of
  :func:`~armcap.processing._noise_kernels.scalar_log_likelihoods` (which chooses ``q``)
  without its gate, then the backward pass of the means; the smoothed state (position,
  velocity, acceleration) at every sample;
- :func:`interpolate`: those states onto other times (the model's quintic Hermite).

The smoothing uses every sample and starts again only after a gap: a trunk that turns
faster than the chosen process noise expects (a real subject's 3 deg per frame) had its
samples gated and its filter restarted, and the frames between swung by up to 16 deg; the
outliers were left out before (the joints' smoother gates the Kinect samples, and each
sample here averages three frames of six joints). The smoothing does not pass back across
a start.

Covariance form rather than the banded information form of :mod:`._smoother_kernels`: a
pose coordinate that never moves is most likely under a process noise (1e-12) whose
inverse the banded Cholesky could not take (not positive definite).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = [
    "block_means",
    "interpolate",
    "pose_coordinates",
    "poses_from_coordinates",
    "smooth_series",
]


@njit(cache=True, nogil=True, error_model="numpy")
def smooth_series(t, z, var, q, max_gap_s, out, start):  # pragma: no cover
    """Smoothed states of the series at its samples.

    ``t`` (m,) increasing seconds; ``z`` (m,) samples; ``var`` (m,) their variance (a
    sample that is NaN or has a non-finite variance is skipped); ``q`` the process noise;
    samples more than ``max_gap_s`` apart start the filter again. Writes ``out`` (m, 3)
    (NaN at samples skipped) and ``start`` (m,): where the filter started. The
    forward pass keeps, per sample, its prediction and the backward gain
    ``G = P_f[j] Fᵀ P_p[k]⁻¹`` from the previous used sample ``j``; the backward pass is
    ``x_s[j] = x_f[j] + G (x_s[k] - x_p[k])``.
    """
    m = t.shape[0]
    x_p = np.empty((m, 3))
    gain = np.empty((m, 3, 3))
    prev = np.full(m, -1)  # the previous used sample, if linked to it
    x = np.zeros(3)
    p = np.zeros((3, 3))
    p_last = np.zeros((3, 3))
    a = np.zeros((3, 3))
    inv = np.zeros((3, 3))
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
            _start(x, p, z[k], v)
            started = True
            start[k] = True
        else:
            for r in range(3):
                for c in range(3):
                    p_last[r, c] = p[r, c]
            _predict(x, p, a, dt, q)
            x_p[k, 0], x_p[k, 1], x_p[k, 2] = x[0], x[1], x[2]
            # G = P_last Fᵀ P⁻¹ (a = P_last Fᵀ)
            h2 = 0.5 * dt * dt
            for r in range(3):
                a[r, 0] = p_last[r, 0] + dt * p_last[r, 1] + h2 * p_last[r, 2]
                a[r, 1] = p_last[r, 1] + dt * p_last[r, 2]
                a[r, 2] = p_last[r, 2]
            _inverse3(p, inv)
            for r in range(3):
                for c in range(3):
                    gain[k, r, c] = a[r, 0] * inv[0, c] + a[r, 1] * inv[1, c] + a[r, 2] * inv[2, c]
            prev[k] = last
            _update(x, p, z[k], p[0, 0] + v)
        out[k, 0], out[k, 1], out[k, 2] = x[0], x[1], x[2]  # filtered, then smoothed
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


@njit(cache=True, nogil=True)
def _start(x, p, z, v):  # pragma: no cover
    """At rest at the sample, as the trunk's process-noise kernel starts a point."""
    x[0], x[1], x[2] = z, 0.0, 0.0
    for r in range(3):
        for c in range(3):
            p[r, c] = 0.0
    p[0, 0], p[1, 1], p[2, 2] = v, 1.0, 100.0


@njit(cache=True, nogil=True)
def _predict(x, p, a, dt, q):  # pragma: no cover
    """x ← F x, P ← F P Fᵀ + q Q(dt) (``a`` scratch)."""
    h2 = 0.5 * dt * dt
    x[0] = x[0] + dt * x[1] + h2 * x[2]
    x[1] = x[1] + dt * x[2]
    for col in range(3):  # a = F P
        a[0, col] = p[0, col] + dt * p[1, col] + h2 * p[2, col]
        a[1, col] = p[1, col] + dt * p[2, col]
        a[2, col] = p[2, col]
    for r in range(3):  # P = a Fᵀ
        p[r, 0] = a[r, 0] + dt * a[r, 1] + h2 * a[r, 2]
        p[r, 1] = a[r, 1] + dt * a[r, 2]
        p[r, 2] = a[r, 2]
    d3 = dt * dt * dt
    p[0, 0] += q * d3 * dt * dt / 20.0
    p[0, 1] += q * d3 * dt / 8.0
    p[0, 2] += q * d3 / 6.0
    p[1, 1] += q * d3 / 3.0
    p[1, 2] += q * dt * dt / 2.0
    p[2, 2] += q * dt
    p[1, 0] = p[0, 1]
    p[2, 0] = p[0, 2]
    p[2, 1] = p[1, 2]


@njit(cache=True, nogil=True)
def _update(x, p, z, s):  # pragma: no cover
    """The position update with innovation variance ``s``."""
    k0, k1, k2 = p[0, 0] / s, p[0, 1] / s, p[0, 2] / s
    r = z - x[0]
    x[0] += k0 * r
    x[1] += k1 * r
    x[2] += k2 * r
    r0, r1, r2 = p[0, 0], p[0, 1], p[0, 2]
    p[0, 0] -= k0 * r0
    p[0, 1] -= k0 * r1
    p[0, 2] -= k0 * r2
    p[1, 1] -= k1 * r1
    p[1, 2] -= k1 * r2
    p[2, 2] -= k2 * r2
    p[1, 0] = p[0, 1]
    p[2, 0] = p[0, 2]
    p[2, 1] = p[1, 2]


@njit(cache=True, nogil=True)
def _inverse3(m, out):  # pragma: no cover
    """The inverse of a 3×3 matrix by cofactors."""
    c00 = m[1, 1] * m[2, 2] - m[1, 2] * m[2, 1]
    c01 = m[1, 2] * m[2, 0] - m[1, 0] * m[2, 2]
    c02 = m[1, 0] * m[2, 1] - m[1, 1] * m[2, 0]
    det = m[0, 0] * c00 + m[0, 1] * c01 + m[0, 2] * c02
    out[0, 0] = c00 / det
    out[1, 0] = c01 / det
    out[2, 0] = c02 / det
    out[0, 1] = (m[0, 2] * m[2, 1] - m[0, 1] * m[2, 2]) / det
    out[1, 1] = (m[0, 0] * m[2, 2] - m[0, 2] * m[2, 0]) / det
    out[2, 1] = (m[0, 1] * m[2, 0] - m[0, 0] * m[2, 1]) / det
    out[0, 2] = (m[0, 1] * m[1, 2] - m[0, 2] * m[1, 1]) / det
    out[1, 2] = (m[0, 2] * m[1, 0] - m[0, 0] * m[1, 2]) / det
    out[2, 2] = (m[0, 0] * m[1, 1] - m[0, 1] * m[1, 0]) / det


@njit(cache=True, nogil=True)
def pose_coordinates(poses, rot_ref, o_ref, out):  # pragma: no cover
    """The pose coordinates ``out`` (k, 6) of ``poses`` (k, 4, 4) along the axes of
    ``(rot_ref, o_ref)``: the rotation vector of ``rot_refᵀ R`` (angles below π) and
    ``rot_refᵀ (o - o_ref)``."""
    rel = np.empty((3, 3))
    for k in range(poses.shape[0]):
        for i in range(3):
            for j in range(3):
                rel[i, j] = (
                    rot_ref[0, i] * poses[k, 0, j] + rot_ref[1, i] * poses[k, 1, j]
                    + rot_ref[2, i] * poses[k, 2, j]
                )  # fmt: skip
        c = 0.5 * (rel[0, 0] + rel[1, 1] + rel[2, 2] - 1.0)
        angle = np.arccos(min(1.0, max(-1.0, c)))
        # angle / (2 sin angle), by its series near 0
        f = 0.5 + angle * angle / 12.0 if angle < 1e-4 else 0.5 * angle / np.sin(angle)
        out[k, 0] = f * (rel[2, 1] - rel[1, 2])
        out[k, 1] = f * (rel[0, 2] - rel[2, 0])
        out[k, 2] = f * (rel[1, 0] - rel[0, 1])
        for i in range(3):
            out[k, 3 + i] = (
                rot_ref[0, i] * (poses[k, 0, 3] - o_ref[0])
                + rot_ref[1, i] * (poses[k, 1, 3] - o_ref[1])
                + rot_ref[2, i] * (poses[k, 2, 3] - o_ref[2])
            )


@njit(cache=True, nogil=True)
def poses_from_coordinates(coords, rot_ref, o_ref, valid, out):  # pragma: no cover
    """The inverse of :func:`pose_coordinates`: ``out`` (n, 4, 4) from ``coords`` (6, n)
    where ``valid`` (n,) (Rodrigues' formula); the other rows are left as they are."""
    r = np.empty((3, 3))
    for k in range(coords.shape[1]):
        if not valid[k]:
            continue
        wx, wy, wz = coords[0, k], coords[1, k], coords[2, k]
        angle = np.sqrt(wx * wx + wy * wy + wz * wz)
        if angle < 1e-8:
            a = 1.0 - angle * angle / 6.0
            b = 0.5 - angle * angle / 24.0
        else:
            a = np.sin(angle) / angle
            b = (1.0 - np.cos(angle)) / (angle * angle)
        r[0, 0] = 1.0 - b * (wy * wy + wz * wz)
        r[0, 1] = -a * wz + b * wx * wy
        r[0, 2] = a * wy + b * wx * wz
        r[1, 0] = a * wz + b * wx * wy
        r[1, 1] = 1.0 - b * (wx * wx + wz * wz)
        r[1, 2] = -a * wx + b * wy * wz
        r[2, 0] = -a * wy + b * wx * wz
        r[2, 1] = a * wx + b * wy * wz
        r[2, 2] = 1.0 - b * (wx * wx + wy * wy)
        for i in range(3):
            for j in range(3):
                out[k, i, j] = (
                    rot_ref[i, 0] * r[0, j] + rot_ref[i, 1] * r[1, j] + (rot_ref[i, 2] * r[2, j])
                )
            out[k, i, 3] = (
                o_ref[i]
                + rot_ref[i, 0] * coords[3, k]
                + (rot_ref[i, 1] * coords[4, k] + rot_ref[i, 2] * coords[5, k])
            )


@njit(cache=True, nogil=True)
def block_means(t, z, var, gated, joints, block_s, t_b, z_b, w_b):  # pragma: no cover
    """Inverse-variance means of samples over consecutive blocks of ``block_s`` seconds.

    ``t`` (m,) increasing; ``z`` (m, J, 3); ``var`` (m, J); ``gated`` (m, J) bool (a
    sample that is gated, has a non-finite or non-positive variance or a NaN coordinate
    is none); ``joints`` (T,) the joints to average. Blocks start at the first frame with
    a sample; a block without any is left out. Writes the blocks' times ``t_b`` (the mean
    of their frames' with a sample), means ``z_b`` (B, T, 3) (NaN for a joint without
    samples) and summed weights ``w_b`` (B, T); returns their count B.
    """
    m = t.shape[0]
    n_j = joints.shape[0]
    w = np.zeros(n_j)
    nb = -1
    current = -1
    frames = 0
    t0 = 0.0
    started = False
    for k in range(m):
        any_w = False
        for i in range(n_j):
            j = joints[i]
            v = var[k, j]
            ok = v > 0.0 and v < np.inf and not gated[k, j]
            ok = ok and np.isfinite(z[k, j, 0]) and np.isfinite(z[k, j, 1])
            ok = ok and np.isfinite(z[k, j, 2])
            w[i] = 1.0 / v if ok else 0.0
            any_w = any_w or ok
        if not any_w:
            continue
        if not started:
            t0 = t[k]
            started = True
        b = int(np.floor((t[k] - t0) / block_s))
        if b != current:
            if nb >= 0:
                _close_block(nb, frames, t_b, z_b, w_b)
            nb += 1
            current = b
            frames = 0
            t_b[nb] = 0.0
            for i in range(n_j):
                w_b[nb, i] = 0.0
                for c in range(3):
                    z_b[nb, i, c] = 0.0
        frames += 1
        t_b[nb] += t[k]
        for i in range(n_j):
            wk = w[i]
            if wk > 0.0:
                w_b[nb, i] += wk
                for c in range(3):
                    z_b[nb, i, c] += wk * z[k, joints[i], c]
    if nb >= 0:
        _close_block(nb, frames, t_b, z_b, w_b)
    return nb + 1


@njit(cache=True, nogil=True)
def _close_block(b, frames, t_b, z_b, w_b):  # pragma: no cover
    t_b[b] /= frames
    for j in range(w_b.shape[1]):
        for c in range(3):
            z_b[b, j, c] = z_b[b, j, c] / w_b[b, j] if w_b[b, j] > 0.0 else np.nan


@njit(cache=True, nogil=True)
def interpolate(t_s, states, first, grid, max_gap_s, out):  # pragma: no cover
    """Positions ``out`` (C, n) at ``grid`` (n,) from smoothed states ``states`` (C, m, 3)
    at ``t_s`` (m,): the model's quintic Hermite interpolant between two samples the
    smoothing linked (``first[k+1]`` False), the Taylor expansion of the nearest sample up
    to ``max_gap_s`` beyond the ends or before a start, NaN elsewhere."""
    m = t_s.shape[0]
    n_c = states.shape[0]
    k = -1  # the last sample at or before the node
    for i in range(grid.shape[0]):
        g = grid[i]
        while k + 1 < m and t_s[k + 1] <= g:
            k += 1
        if 0 <= k < m - 1 and not first[k + 1]:
            h = t_s[k + 1] - t_s[k]
            s = (g - t_s[k]) / h
            s2 = s * s
            s3 = s2 * s
            s4 = s3 * s
            s5 = s4 * s
            a0 = 1 - 10 * s3 + 15 * s4 - 6 * s5
            a1 = h * (s - 6 * s3 + 8 * s4 - 3 * s5)
            a2 = h * h * 0.5 * (s2 - 3 * s3 + 3 * s4 - s5)
            b0 = 10 * s3 - 15 * s4 + 6 * s5
            b1 = h * (-4 * s3 + 7 * s4 - 3 * s5)
            b2 = h * h * 0.5 * (s3 - 2 * s4 + s5)
            for c in range(n_c):
                out[c, i] = (
                    a0 * states[c, k, 0] + a1 * states[c, k, 1] + a2 * states[c, k, 2]
                    + b0 * states[c, k + 1, 0] + b1 * states[c, k + 1, 1]
                    + b2 * states[c, k + 1, 2]
                )  # fmt: skip
            continue
        # the nearer of the samples around the node that it can be extrapolated from
        j = -1
        if k >= 0 and g - t_s[k] <= max_gap_s:
            j = k
        after = k + 1 < m and t_s[k + 1] - g <= max_gap_s
        if after and (j < 0 or t_s[k + 1] - g < g - t_s[k]):
            j = k + 1
        for c in range(n_c):
            if j < 0:
                out[c, i] = np.nan
            else:
                dt = g - t_s[j]
                out[c, i] = states[c, j, 0] + dt * states[c, j, 1] + 0.5 * dt * dt * states[c, j, 2]
