"""Compiled kernels of the trunk pose (numba, cached on disk).

- :func:`block_means`: the trunk's samples averaged over blocks of a fixed duration;
- :func:`pose_coordinates`, :func:`poses_from_coordinates`: poses to six coordinates
  (rotation vector and shift along a reference pose's axes) and back;
- :func:`interpolate`: smoothed states (position, velocity, acceleration of the
  constant-acceleration model, from
  :func:`~armcap.processing._noise_kernels.smooth_series`) onto other times (the model's
  quintic Hermite).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit

__all__ = ["block_means", "interpolate", "pose_coordinates", "poses_from_coordinates"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]


@njit(cache=True, nogil=True)
def pose_coordinates(  # pragma: no cover
    poses: FloatArray, rot_ref: FloatArray, o_ref: FloatArray, out: FloatArray
) -> None:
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
def poses_from_coordinates(  # pragma: no cover
    coords: FloatArray, rot_ref: FloatArray, o_ref: FloatArray, valid: BoolArray, out: FloatArray
) -> None:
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
def block_means(  # pragma: no cover
    t: FloatArray,
    z: FloatArray,
    var: FloatArray,
    gated: BoolArray,
    joints: IntArray,
    block_s: float,
    t_b: FloatArray,
    z_b: FloatArray,
    w_b: FloatArray,
) -> int:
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
def _close_block(  # pragma: no cover
    b: int, frames: int, t_b: FloatArray, z_b: FloatArray, w_b: FloatArray
) -> None:
    t_b[b] /= frames
    for j in range(w_b.shape[1]):
        for c in range(3):
            z_b[b, j, c] = z_b[b, j, c] / w_b[b, j] if w_b[b, j] > 0.0 else np.nan


@njit(cache=True, nogil=True)
def interpolate(  # pragma: no cover
    t_s: FloatArray,
    states: FloatArray,
    first: BoolArray,
    grid: FloatArray,
    max_gap_s: float,
    out: FloatArray,
) -> None:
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
