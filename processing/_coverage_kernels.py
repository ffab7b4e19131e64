"""Compiled coverage of the output grid by the measurements (numba, cached on disk).

For every grid node and Kinect joint, the pipeline needs the next usable sample at or
after the node and the last usable one before it, over the union of the Kinect's samples
of the joint and (for the fused joints) the Leap's, and from them: measured (a sample
within ``tol_ns``), bridged (a gap of at most ``max_gap_ns`` around the node), the
confidence, the Leap-nearness flag and the nearest sample. The numpy version needed a
dozen (frames × 25) temporaries per source; here one backward sweep finds the next
samples and one forward sweep the previous ones and everything derived, with the joints
innermost (rows of the inputs and outputs are read and written in order).

The arithmetic is the numpy version's: times converted to float64 before subtracting,
ties between the sources broken the same way (the next sample: the Kinect's on a tie;
the previous one: the Leap's).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit

__all__ = ["coverage_sweep", "next_usable"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

_jit = njit(cache=True, nogil=True, error_model="numpy")


@_jit
def next_usable(times_ns: IntArray, use: BoolArray, grid_ns: IntArray, out: IntArray) -> None:
    """``out[g, c]``: the first row at or after grid time g (``times_ns >= grid_ns[g]``)
    whose ``use[row, c]`` is set; -1 where none. ``times_ns`` and ``grid_ns`` increasing."""
    m, n_c = use.shape
    n = grid_ns.size
    for c in range(n_c):
        out[n - 1, c] = -1
    nxt = np.full(n_c, -1, np.int64)
    i = m - 1
    for g in range(n - 1, -1, -1):
        t = grid_ns[g]
        while i >= 0 and times_ns[i] >= t:
            for c in range(n_c):
                if use[i, c]:
                    nxt[c] = i
            i -= 1
        for c in range(n_c):
            out[g, c] = nxt[c]


@_jit
def coverage_sweep(
    grid_ns: IntArray,
    k_t: IntArray,
    k_use: BoolArray,
    k_conf: FloatArray,
    l_t: IntArray,
    l_use: BoolArray,
    l_conf: FloatArray,
    l_joint: IntArray,
    tol_ns: float,
    max_gap_ns: float,
    k_next: IntArray,
    l_next: IntArray,
    measured: BoolArray,
    bridged: BoolArray,
    confidence: FloatArray,
    leap_near: BoolArray,
    near_src: npt.NDArray[np.int8],
    near_idx: IntArray,
) -> int:
    """Coverage of every (node, joint); returns the number of bridged runs.

    Parameters
    ----------
    grid_ns : (n,) int64
    k_t, k_use, k_conf : (mk,) int64, (mk, J) bool, (mk, J) float64
        The Kinect's samples (joint j is column j).
    l_t, l_use, l_conf, l_joint : (ml,) int64, (ml, L) bool, (ml,) float64, (L,) int64
        The Leap's samples (column i measures joint ``l_joint[i]``); ml = 0 for none.
    tol_ns, max_gap_ns : float
    k_next, l_next : (n, J), (n, L) int64
        :func:`next_usable` of each source.
    measured, bridged, confidence, leap_near : (n, J) outputs
        ``leap_near``: a usable Leap sample of the joint within ``tol_ns``.
    near_src, near_idx : (n, J) int8, int64 outputs
        Source (0 Kinect, 1 Leap, -1 none) and row of the nearest usable sample (the
        next one on a tie).

    ``confidence`` and ``leap_near``, or ``near_src`` and ``near_idx``, of shape (0, J)
    are not wanted: not written (their bytes were a fifth of the sweep's writes).
    """
    n = grid_ns.size
    mk, n_j = k_use.shape
    ml, n_l = l_use.shape
    with_conf = confidence.shape[0] > 0  # (0, J) outputs are not wanted: not written
    with_near = near_src.shape[0] > 0
    col_of = np.full(n_j, -1, np.int64)
    for i in range(n_l):
        col_of[l_joint[i]] = i
    k_prev = np.full(n_j, -1, np.int64)
    l_prev = np.full(max(n_l, 1), -1, np.int64)
    ik = 0
    il = 0
    runs = 0
    inf = np.inf
    for g in range(n):
        t = grid_ns[g]
        gf = float(t)
        while ik < mk and k_t[ik] < t:
            for j in range(n_j):
                if k_use[ik, j]:
                    k_prev[j] = ik
            ik += 1
        while il < ml and l_t[il] < t:
            for c in range(n_l):
                if l_use[il, c]:
                    l_prev[c] = il
            il += 1
        for j in range(n_j):
            t_n = inf
            t_p = -inf
            c_n = 0.0
            c_p = 0.0
            s_n = -1
            s_p = -1
            i_n = 0
            i_p = 0
            a = k_next[g, j]
            if a >= 0:
                t_n = float(k_t[a])
                c_n = k_conf[a, j]
                s_n = 0
                i_n = a
            b = k_prev[j]
            if b >= 0:
                t_p = float(k_t[b])
                c_p = k_conf[b, j]
                s_p = 0
                i_p = b
            near_l = False
            c = col_of[j]
            if c >= 0 and ml > 0:
                tn = inf
                tp = -inf
                a = l_next[g, c]
                if a >= 0:
                    tn = float(l_t[a])
                    if tn < t_n:
                        t_n = tn
                        c_n = l_conf[a]
                        s_n = 1
                        i_n = a
                b = l_prev[c]
                if b >= 0:
                    tp = float(l_t[b])
                    if tp >= t_p:
                        t_p = tp
                        c_p = l_conf[b]
                        s_p = 1
                        i_p = b
                near_l = min(tn - gf, gf - tp) <= tol_ns
            d_n = t_n - gf
            d_p = gf - t_p
            meas = min(d_n, d_p) <= tol_ns
            br = (not meas) and np.isfinite(d_n) and np.isfinite(d_p) and (t_n - t_p) <= max_gap_ns
            measured[g, j] = meas
            bridged[g, j] = br
            if with_conf:
                leap_near[g, j] = near_l
                if meas:
                    v_n = c_n if d_n <= tol_ns else 0.0
                    v_p = c_p if d_p <= tol_ns else 0.0
                    confidence[g, j] = max(v_n, v_p)
                elif br:
                    confidence[g, j] = 0.5 * min(c_n, c_p)
                else:
                    confidence[g, j] = 0.0
            if br and (g == 0 or not bridged[g - 1, j]):
                runs += 1
            if with_near:
                if d_n <= d_p:
                    near_src[g, j] = s_n
                    near_idx[g, j] = i_n
                else:
                    near_src[g, j] = s_p
                    near_idx[g, j] = i_p
    return runs
