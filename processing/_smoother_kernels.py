"""Compiled kernels of :func:`~armcap.processing.smooth_banded` (numba, cached on disk).

The smoother's information matrix is block tridiagonal per point (blocks of the state
dimension d: 2 for constant velocity, 3 for constant acceleration) and the points are
independent, so the solve is a block Thomas (block LDLᵀ) recursion along time, run for
all points at once with the point index innermost: independent chains side by side keep
the processor busy where one chain alone would wait on its own divisions and square
roots. The system is never stored: every block is assembled on the fly from the
dynamics (per interval, shared by all points up to the factor 1/q_p), the priors at
segment starts, and accumulated measurement terms (on-node sums, and per interval the
2d × 2d terms of measurements between two nodes).

Why compiled: the assembled band has 25 points × 18 000 nodes × 3 states = 1.35 M rows
per 10 minutes; LAPACK's banded Cholesky (``pbtrf`` + ``pbtrs``, bandwidth 5, 3
right-hand sides) takes 0.15–0.2 s on it, more than the whole pipeline's budget
(5000× real time: 0.12 s), because it runs one BLAS call per column on one chain.

Layouts (all C order): states ``x[node, state, coord, point]``; on-node sums
``nd_prec[node, point]``, ``nd_rz[node, coord, point]``; interval terms
``iv_m[node, 2d, 2d, slot]``, ``iv_rz[node, 2d, coord, slot]`` for the points with a slot
(``slot[point] >= 0``); dynamics per interval ``qi``, ``ftqf``, ``ftqi`` of shape
(n - 1, d, d) for unit process noise, ``wl[interval, point]`` = link / q_point.

The constant-acceleration path (:func:`chain_solve3`, :func:`window_solve3`; the default
model) differs: the one measurement set between nodes is not accumulated into interval
terms but summed inside the solve from the measurements themselves (rows of interval k
``lo[k] .. lo[k + 1] - 1``, ``act`` the ones in use; ``slot[point]`` is its column), which
saves writing and reading (n, 6, 6, slots) + (n, 6, 3, slots) arrays (about 40 MB per 10
minutes); each node's assembly, elimination and solves are loops over all points, whose
independent chains keep the processor busy; never-measured points are not solved (NaN).
Measured on the 10-minute session (25 points, 17 799 nodes, one CPU of a shared machine,
best of 15, the kernel's captured arguments): one :func:`chain_solve3` about 40 ms (45 ms
before multiply-adds were fused, ``fastmath={"contract"}``), of which the Leap terms
between nodes (each interval's rows read once, for both of its nodes) about 6 ms, the
scoring in the back substitution about 5 ms (the off-node set 3–4, the on-node set 1–2),
the rest ~30 ms, i.e. ~65 ns per point and node (56 ns when the whole problem fits in
the cache: compute, not memory, dominates the kernel as a whole); gating (two steps as
index lists of the changes, :func:`gate_changes`, the second judging only the rows near
the first's windows; the windowed re-solves, their bookkeeping and the re-scoring)
about 20 ms, of which :meth:`_System.resolve_windows` ~11 ms.

Where the time goes, and what would cut it: LLVM vectorises almost none of the loops over
the points (its remarks: "cannot identify array bounds", "too many memory checks
needed"): numba's negative-index wrap-around makes the indices non-affine, and rows of
one array at a run-time stride may overlap as far as LLVM knows; raising LLVM's
run-time check thresholds (``-runtime-memory-check-threshold``) vectorised three more
loops and changed nothing. A test loop of the six 3×3 Cholesky solves written on flat
arrays with unsigned indices and a compile-time row stride did vectorise (width 4): 5.0
against 10.6 ns per point and node in the cache, but 22 against 27 ns at the full size,
where its stores of x and G (2 × 32 MB) bound it. A kernel for a fixed point count (25,
the Kinect's) on flat arrays is the way to more speed here; with a run-time stride the
same loop is not vectorised.

Tried and dropped (no measurable change, outputs bitwise the same): every loop over the
points made an innermost loop so that LLVM vectorises them all (33 vector loops instead
of 10: the same 45 ms); adding the windows' corrections and re-scoring their rows in one
pass while the states are in cache; the between-node terms carried from node to node in
:func:`window_solve3`. Also dropped, with numbers: the on-node scoring as a loop over the
points (40.9 vs 42.3 ms, noise); the re-solve windows started at each point's predicted
decay width (the trunk's 340–440 nodes, from its process and measurement noise) instead
of 64 nodes: 47 000 → 36 500 window nodes solved, 11.0 → 11.8 ms (the widened windows
reuse the narrower ones' solutions already); the padded point counts 32 and 40 cost
51.7 and 62.4 ms, in proportion (no remainder-loop penalty at 25); the point loops over
the solved points only (an index list: the synthetic session never sees three foot and
ankle joints), bitwise the same, 45.0 against 40.1 ms: the direct loops are faster even
doing 25 points for 22; the whole kernel for a fixed point count on flat arrays with
unsigned indices (a closure over the count, compiled once per count), bitwise the same
and three more loops vectorised: 40.1 against 41.2 ms, within the noise (its hottest
spot, the back substitution's loads of G and z, stayed where it was).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
from numba import njit

if TYPE_CHECKING:
    from numba.core.decorators import _JITWrapper  # what njit(**options) returns (stubs only)

#: No reference counting: the kernels allocate nothing (scratch comes from the caller), and
#: numba's inlining would otherwise incref/decref every array argument of a helper at
#: every inner iteration (atomic operations: 3x slower).
#: ``fastmath={"contract"}``: multiply-adds fused, nothing else (no reassociation, IEEE
#: NaN and inf kept).
_OPTIONS = {"cache": True, "nogil": True, "error_model": "numpy", "fastmath": {"contract"}}
# ``_nrt`` is numba's private option, missing from its type stubs: hence the ignores
_jit: _JITWrapper = njit(**_OPTIONS, _nrt=False)  # type: ignore[call-overload]
_inline: _JITWrapper = njit(**_OPTIONS, _nrt=False, inline="always")  # type: ignore[call-overload]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]
#: Values the unrolled d = 3 kernels pass as tuples (entries of 3×3 blocks, sums of terms).
Floats = tuple[float, ...]
Floats6 = tuple[float, float, float, float, float, float]
Floats9 = tuple[float, float, float, float, float, float, float, float, float]

__all__ = [
    "accumulate",
    "accumulate_at",
    "add_windows",
    "chain_solve",
    "gate_changes",
    "hermite_into",
    "inverse_process_into",
    "place",
    "chain_solve3",
    "positions_where",
    "predict",
    "prior_rhs",
    "residual_d2",
    "residual_d2_near",
    "residual_d2_windows",
    "window_solve",
    "window_solve3",
]


@_inline
def _assemble(
    k: int,
    p: int,
    j: int,
    n: int,
    d: int,
    qi: FloatArray,
    ftqf: FloatArray,
    ftqi: FloatArray,
    wl: FloatArray,
    p0i: FloatArray,
    start_id: IntArray,
    prior_r: FloatArray,
    nd_prec: FloatArray,
    nd_rz: FloatArray,
    slot: IntArray,
    iv_m: FloatArray,
    iv_rz: FloatArray,
    s_out: FloatArray,
    b_out: FloatArray,
    r_out: FloatArray,
    with_rhs: bool,
) -> None:
    """Write block (k, k) (upper), (k, k + 1) and, if ``with_rhs``, the right-hand side of
    point p into column j of the scratch arrays."""
    for i in range(d):
        for m in range(i, d):
            s_out[i, m, j] = 0.0
    if k > 0:
        w = wl[k - 1, p]
        if w != 0.0:
            for i in range(d):
                for m in range(i, d):
                    s_out[i, m, j] += w * qi[k - 1, i, m]
    if k < n - 1:
        w = wl[k, p]
        for i in range(d):
            for m in range(i, d):
                s_out[i, m, j] += w * ftqf[k, i, m]
            for m in range(d):
                b_out[i, m, j] = -w * ftqi[k, i, m]
    sid = start_id[k, p]
    if sid >= 0:
        for i in range(d):
            for m in range(i, d):
                s_out[i, m, j] += p0i[p, i, m]
    s_out[0, 0, j] += nd_prec[k, p]
    s = slot[p]
    if s >= 0:
        if k < n - 1:
            for i in range(d):
                for m in range(i, d):
                    s_out[i, m, j] += iv_m[k, i, m, s]
                for m in range(d):
                    b_out[i, m, j] += iv_m[k, i, d + m, s]
        if k > 0:
            for i in range(d):
                for m in range(i, d):
                    s_out[i, m, j] += iv_m[k - 1, d + i, d + m, s]
    if with_rhs:
        for i in range(d):
            for c in range(3):
                r_out[i, c, j] = 0.0
        for c in range(3):
            r_out[0, c, j] = nd_rz[k, c, p]
        if sid >= 0:
            for i in range(d):
                for c in range(3):
                    r_out[i, c, j] += prior_r[sid, i, c]
        if s >= 0:
            if k < n - 1:
                for i in range(d):
                    for c in range(3):
                        r_out[i, c, j] += iv_rz[k, i, c, s]
            if k > 0:
                for i in range(d):
                    for c in range(3):
                        r_out[i, c, j] += iv_rz[k - 1, d + i, c, s]


@_inline
def _eliminate(
    nj: int,
    d: int,
    has_prev: bool,
    has_next: bool,
    s: FloatArray,
    b: FloatArray,
    b_prev: FloatArray,
    r: FloatArray,
    g_prev: FloatArray,
    z_prev: FloatArray,
    g_out: FloatArray,
    z_out: FloatArray,
) -> bool:
    """One forward step of the block Thomas recursion for columns 0..nj-1.

    Ŝ = S − B_prevᵀ G_prev, r̂ = r − B_prevᵀ z_prev; then G = Ŝ⁻¹ B, z = Ŝ⁻¹ r̂ (Cholesky of
    Ŝ). Returns False if a pivot is not positive.
    """
    if has_prev:
        for i in range(d):
            for m in range(i, d):
                for q in range(d):
                    for j in range(nj):
                        s[i, m, j] -= b_prev[q, i, j] * g_prev[q, m, j]
            for c in range(3):
                for q in range(d):
                    for j in range(nj):
                        r[i, c, j] -= b_prev[q, i, j] * z_prev[q, c, j]
    # Cholesky Ŝ = Uᵀ U in place (upper; the diagonal holds 1 / U_ii)
    for i in range(d):
        for j in range(nj):
            a = s[i, i, j]
            for q in range(i):
                a -= s[q, i, j] * s[q, i, j]
            if not a > 0.0:
                return False
            inv = 1.0 / np.sqrt(a)
            s[i, i, j] = inv
            for m in range(i + 1, d):
                v = s[i, m, j]
                for q in range(i):
                    v -= s[q, i, j] * s[q, m, j]
                s[i, m, j] = v * inv
    # forward Uᵀ y = rhs, then back U x = y, for the columns of B and r
    for i in range(d):
        for j in range(nj):
            inv = s[i, i, j]
            for c in range(3):
                v = r[i, c, j]
                for q in range(i):
                    v -= s[q, i, j] * z_out[q, c, j]
                z_out[i, c, j] = v * inv
            if has_next:
                for m in range(d):
                    v = b[i, m, j]
                    for q in range(i):
                        v -= s[q, i, j] * g_out[q, m, j]
                    g_out[i, m, j] = v * inv
    for i in range(d - 1, -1, -1):
        for j in range(nj):
            inv = s[i, i, j]
            for c in range(3):
                v = z_out[i, c, j]
                for q in range(i + 1, d):
                    v -= s[i, q, j] * z_out[q, c, j]
                z_out[i, c, j] = v * inv
            if has_next:
                for m in range(d):
                    v = g_out[i, m, j]
                    for q in range(i + 1, d):
                        v -= s[i, q, j] * g_out[q, m, j]
                    g_out[i, m, j] = v * inv
    return True


@_jit
def chain_solve(
    x: FloatArray,
    g: FloatArray,
    scratch: FloatArray,
    qi: FloatArray,
    ftqf: FloatArray,
    ftqi: FloatArray,
    wl: FloatArray,
    p0i: FloatArray,
    start_id: IntArray,
    prior_r: FloatArray,
    nd_prec: FloatArray,
    nd_rz: FloatArray,
    slot: IntArray,
    iv_m: FloatArray,
    iv_rz: FloatArray,
) -> int:
    """Solve the whole system into ``x`` (n, d, 3, P); ``g`` (n, d, d, P) and ``scratch``
    (4, d, max(d, 3), P) are scratch.

    Returns -1 on success, else the first node with a non-positive pivot.
    """
    n, d, _, n_p = x.shape
    s = scratch[0]
    b = scratch[1]
    b_prev = scratch[2]
    r = scratch[3]
    for k in range(n):
        for p in range(n_p):
            _assemble(k, p, p, n, d, qi, ftqf, ftqi, wl, p0i, start_id, prior_r, nd_prec,
                      nd_rz, slot, iv_m, iv_rz, s, b, r, True)  # fmt: skip
        kp = max(k - 1, 0)
        if not _eliminate(n_p, d, k > 0, k < n - 1, s, b, b_prev, r, g[kp], x[kp], g[k], x[k]):
            return k
        b_prev, b = b, b_prev
    for k in range(n - 2, -1, -1):
        for i in range(d):
            for c in range(3):
                for q in range(d):
                    for p in range(n_p):
                        x[k, i, c, p] -= g[k, i, q, p] * x[k + 1, q, c, p]
    return -1


@_jit
def window_solve(
    w_point: IntArray,
    w_lo: IntArray,
    w_hi: IntArray,
    offs: IntArray,
    r: FloatArray,
    z_all: FloatArray,
    g_all: FloatArray,
    scratch: FloatArray,
    qi: FloatArray,
    ftqf: FloatArray,
    ftqi: FloatArray,
    wl: FloatArray,
    p0i: FloatArray,
    start_id: IntArray,
    nd_prec: FloatArray,
    slot: IntArray,
    iv_m: FloatArray,
) -> int:
    """Solve the system restricted to windows of nodes, the states outside held fixed.

    Window i covers nodes ``w_lo[i] .. w_hi[i]`` of point ``w_point[i]``; its right-hand
    side is ``r[offs[i]: offs[i] + w_hi[i] - w_lo[i] + 1]`` (nodes, d, 3) and its solution
    goes to the same rows of ``z_all`` (nodes, d, 3, 1); ``g_all`` (nodes, d, d, 1) and
    ``scratch`` (4, d, max(d, 3), 1) are scratch. Returns -1, or the first failing window.
    """
    n = nd_prec.shape[0]
    d = r.shape[1]
    s = scratch[0]
    b = scratch[1]
    b_prev = scratch[2]
    rr = scratch[3]
    dummy = r[:1]
    nd_rz = scratch[0]
    for w in range(w_point.size):
        p = w_point[w]
        lo, hi, o = w_lo[w], w_hi[w], offs[w]
        for k in range(lo, hi + 1):
            i0 = o + k - lo
            _assemble(k, p, 0, n, d, qi, ftqf, ftqi, wl, p0i, start_id, dummy, nd_prec,
                      nd_rz, slot, iv_m, iv_m, s, b, rr, False)  # fmt: skip
            for i in range(d):
                for c in range(3):
                    rr[i, c, 0] = r[i0, i, c]
            ip = max(i0 - 1, o)
            ok = _eliminate(1, d, k > lo, k < hi, s, b, b_prev, rr, g_all[ip], z_all[ip],
                            g_all[i0], z_all[i0])  # fmt: skip
            if not ok:
                return w
            b_prev, b = b, b_prev
        for k in range(hi - 1, lo - 1, -1):
            i0 = o + k - lo
            for i in range(d):
                for c in range(3):
                    for q in range(d):
                        z_all[i0, i, c, 0] -= g_all[i0, i, q, 0] * z_all[i0 + 1, q, c, 0]
    return -1


# -- constant acceleration (d = 3), unrolled: the default model -------------------------


@_inline
def _dyn3(
    k: int, n: int, qi: FloatArray, ftqf: FloatArray, ftqi: FloatArray
) -> tuple[Floats6, Floats6, Floats9]:
    """The dynamics of unit process noise around node k: Q⁻¹ of the interval before it
    (6, upper), FᵀQ⁻¹F (6, upper) and FᵀQ⁻¹ (9) of the interval after it; zeros where
    there is no such interval. Loaded once per node, shared by all points."""
    q = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    f = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    e = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    if k > 0:
        j = k - 1
        q = (qi[j, 0, 0], qi[j, 0, 1], qi[j, 0, 2], qi[j, 1, 1], qi[j, 1, 2], qi[j, 2, 2])
    if k < n - 1:
        f = (ftqf[k, 0, 0], ftqf[k, 0, 1], ftqf[k, 0, 2], ftqf[k, 1, 1], ftqf[k, 1, 2],
             ftqf[k, 2, 2])  # fmt: skip
        e = (ftqi[k, 0, 0], ftqi[k, 0, 1], ftqi[k, 0, 2], ftqi[k, 1, 0], ftqi[k, 1, 1],
             ftqi[k, 1, 2], ftqi[k, 2, 0], ftqi[k, 2, 1], ftqi[k, 2, 2])  # fmt: skip
    return q, f, e


@_inline
def _between_top3(
    k: int, col: int, lo: IntArray, w: FloatArray, z: FloatArray, var: FloatArray, act: BoolArray
) -> Floats:
    """Sums over the measurements of column ``col`` in interval k (rows ``lo[k] ..
    lo[k + 1] - 1``, ``act`` the ones in use) of their terms on node k: w_a w_b / σ² for
    a, b < 3 (upper, 6), a < 3 <= b (9), and w_a z_c / σ² for a < 3 (9, ``[a][c]``): the
    first 24 values of :func:`_between_both3` (the compiler drops the rest)."""
    return _between_both3(k, col, lo, w, z, var, act)[:24]


@_inline
def _between_bottom3(
    k: int, col: int, lo: IntArray, w: FloatArray, z: FloatArray, var: FloatArray, act: BoolArray
) -> Floats:
    """As :func:`_between_top3` for the terms on node k of interval k - 1: w_a w_b / σ²
    for a, b >= 3 (upper, 6) and w_a z_c / σ² for a >= 3 (9), the last 15 values of
    :func:`_between_both3` of interval k - 1."""
    return _between_both3(k - 1, col, lo, w, z, var, act)[24:]


@_inline
def _between_both3(
    k: int, col: int, lo: IntArray, w: FloatArray, z: FloatArray, var: FloatArray, act: BoolArray
) -> Floats:
    """The terms of the measurements of column ``col`` in interval k (rows ``lo[k] ..
    lo[k + 1] - 1``, ``act`` the ones in use), in one pass over them: on node k, w_a w_b / σ²
    for a, b < 3 (upper, 6), a < 3 <= b (9) and w_a z_c / σ² for a < 3 (9, ``[a][c]``);
    then on node k + 1, w_a w_b / σ² for a, b >= 3 (upper, 6) and w_a z_c / σ² for a >= 3
    (9)."""
    t00 = t01 = t02 = t11 = t12 = t22 = 0.0
    u00 = u01 = u02 = u10 = u11 = u12 = u20 = u21 = u22 = 0.0
    v00 = v01 = v02 = v10 = v11 = v12 = v20 = v21 = v22 = 0.0
    b00 = b01 = b02 = b11 = b12 = b22 = 0.0
    c00 = c01 = c02 = c10 = c11 = c12 = c20 = c21 = c22 = 0.0
    for m in range(lo[k], lo[k + 1]):
        if not act[m, col]:
            continue
        prec = 1.0 / var[m, col]
        w0, w1, w2, w3, w4, w5 = w[m, 0], w[m, 1], w[m, 2], w[m, 3], w[m, 4], w[m, 5]
        z0, z1, z2 = z[m, col, 0], z[m, col, 1], z[m, col, 2]
        a0, a1, a2 = prec * w0, prec * w1, prec * w2
        a3, a4, a5 = prec * w3, prec * w4, prec * w5
        t00 += a0 * w0
        t01 += a0 * w1
        t02 += a0 * w2
        t11 += a1 * w1
        t12 += a1 * w2
        t22 += a2 * w2
        u00 += a0 * w3
        u01 += a0 * w4
        u02 += a0 * w5
        u10 += a1 * w3
        u11 += a1 * w4
        u12 += a1 * w5
        u20 += a2 * w3
        u21 += a2 * w4
        u22 += a2 * w5
        v00 += a0 * z0
        v01 += a0 * z1
        v02 += a0 * z2
        v10 += a1 * z0
        v11 += a1 * z1
        v12 += a1 * z2
        v20 += a2 * z0
        v21 += a2 * z1
        v22 += a2 * z2
        b00 += a3 * w3
        b01 += a3 * w4
        b02 += a3 * w5
        b11 += a4 * w4
        b12 += a4 * w5
        b22 += a5 * w5
        c00 += a3 * z0
        c01 += a3 * z1
        c02 += a3 * z2
        c10 += a4 * z0
        c11 += a4 * z1
        c12 += a4 * z2
        c20 += a5 * z0
        c21 += a5 * z1
        c22 += a5 * z2
    return (t00, t01, t02, t11, t12, t22, u00, u01, u02, u10, u11, u12, u20, u21, u22,
            v00, v01, v02, v10, v11, v12, v20, v21, v22,
            b00, b01, b02, b11, b12, b22, c00, c01, c02, c10, c11, c12, c20, c21, c22)  # fmt: skip


@_inline
def _system3(
    dyn: tuple[Floats6, Floats6, Floats9],
    k: int,
    p: int,
    n: int,
    wl: FloatArray,
    p0i: FloatArray,
    start_id: IntArray,
    prior_r: FloatArray,
    nd_prec: FloatArray,
    nd_rz: FloatArray,
    slot: IntArray,
    lo: IntArray,
    w: FloatArray,
    z: FloatArray,
    var: FloatArray,
    act: BoolArray,
) -> tuple[Floats, Floats9]:
    """Upper diagonal block (6), the block to node k + 1 (9) and the right-hand side (9,
    coordinate-major) of point p at node k.

    The terms of the measurements between nodes are summed here, from the measurements
    themselves: those of column ``slot[p]`` of the off-node set, rows ``lo[k] ..
    lo[k + 1] - 1`` in interval k (``act`` the ones in use), w·wᵀ/σ² and w·z/σ².
    """
    q, f, e = dyn
    wa = wl[k - 1, p] if k > 0 else 0.0
    wb = wl[k, p] if k < n - 1 else 0.0
    s00 = wa * q[0] + wb * f[0] + nd_prec[k, p]
    s01 = wa * q[1] + wb * f[1]
    s02 = wa * q[2] + wb * f[2]
    s11 = wa * q[3] + wb * f[3]
    s12 = wa * q[4] + wb * f[4]
    s22 = wa * q[5] + wb * f[5]
    b00, b01, b02 = -wb * e[0], -wb * e[1], -wb * e[2]
    b10, b11, b12 = -wb * e[3], -wb * e[4], -wb * e[5]
    b20, b21, b22 = -wb * e[6], -wb * e[7], -wb * e[8]
    # right-hand side r[state][coordinate]
    r00, r01, r02 = nd_rz[k, 0, p], nd_rz[k, 1, p], nd_rz[k, 2, p]
    r10 = r11 = r12 = r20 = r21 = r22 = 0.0
    sid = start_id[k, p]
    if sid >= 0:
        s00 += p0i[p, 0, 0]
        s01 += p0i[p, 0, 1]
        s02 += p0i[p, 0, 2]
        s11 += p0i[p, 1, 1]
        s12 += p0i[p, 1, 2]
        s22 += p0i[p, 2, 2]
        r00 += prior_r[sid, 0, 0]
        r01 += prior_r[sid, 0, 1]
        r02 += prior_r[sid, 0, 2]
        r10 += prior_r[sid, 1, 0]
        r11 += prior_r[sid, 1, 1]
        r12 += prior_r[sid, 1, 2]
        r20 += prior_r[sid, 2, 0]
        r21 += prior_r[sid, 2, 1]
        r22 += prior_r[sid, 2, 2]
    col = slot[p]
    if col >= 0:
        if k < n - 1:
            t = _between_top3(k, col, lo, w, z, var, act)
            s00 += t[0]
            s01 += t[1]
            s02 += t[2]
            s11 += t[3]
            s12 += t[4]
            s22 += t[5]
            b00 += t[6]
            b01 += t[7]
            b02 += t[8]
            b10 += t[9]
            b11 += t[10]
            b12 += t[11]
            b20 += t[12]
            b21 += t[13]
            b22 += t[14]
            r00 += t[15]
            r01 += t[16]
            r02 += t[17]
            r10 += t[18]
            r11 += t[19]
            r12 += t[20]
            r20 += t[21]
            r21 += t[22]
            r22 += t[23]
        if k > 0:
            t = _between_bottom3(k, col, lo, w, z, var, act)
            s00 += t[0]
            s01 += t[1]
            s02 += t[2]
            s11 += t[3]
            s12 += t[4]
            s22 += t[5]
            r00 += t[6]
            r01 += t[7]
            r02 += t[8]
            r10 += t[9]
            r11 += t[10]
            r12 += t[11]
            r20 += t[12]
            r21 += t[13]
            r22 += t[14]
    blk = (s00, s01, s02, s11, s12, s22, b00, b01, b02, b10, b11, b12, b20, b21, b22)
    return blk, (r00, r10, r20, r01, r11, r21, r02, r12, r22)


@_inline
def _chol_solve3(u: Floats6, v0: float, v1: float, v2: float) -> tuple[float, float, float]:
    """Ŝ x = v with Ŝ = UᵀU, u = (1/u00, u01, u02, 1/u11, u12, 1/u22)."""
    y0 = v0 * u[0]
    y1 = (v1 - u[1] * y0) * u[3]
    y2 = (v2 - u[2] * y0 - u[4] * y1) * u[5]
    x2 = y2 * u[5]
    x1 = (y1 - u[4] * x2) * u[3]
    x0 = (y0 - u[1] * x1 - u[2] * x2) * u[0]
    return x0, x1, x2


@_inline
def _eliminate3(
    blk: Floats,
    rhs: Floats9,
    has_prev: bool,
    has_next: bool,
    bp: FloatArray,
    gp: FloatArray,
    zp: FloatArray,
    ip: int,
    g: FloatArray,
    z: FloatArray,
    io: int,
    p: int,
) -> bool:
    """One block Thomas step for point column p: Ŝ = S − B_prevᵀ G_prev, r̂ = r −
    B_prevᵀ z_prev; G = Ŝ⁻¹ B into ``g[io, :, :, p]``, z = Ŝ⁻¹ r̂ into ``z[io, :, :, p]``.

    ``bp[:, :, p]`` holds B_prev, ``gp[ip]`` and ``zp[ip]`` G_prev and z_prev; ``rhs``
    is (r0, r1, r2) per coordinate (9 values, coordinate-major). Returns False if a
    pivot is not positive.
    """
    s00, s01, s02, s11, s12, s22 = blk[0], blk[1], blk[2], blk[3], blk[4], blk[5]
    r00, r10, r20 = rhs[0], rhs[1], rhs[2]
    r01, r11, r21 = rhs[3], rhs[4], rhs[5]
    r02, r12, r22 = rhs[6], rhs[7], rhs[8]
    if has_prev:
        a00, a01, a02 = bp[0, 0, p], bp[0, 1, p], bp[0, 2, p]
        a10, a11, a12 = bp[1, 0, p], bp[1, 1, p], bp[1, 2, p]
        a20, a21, a22 = bp[2, 0, p], bp[2, 1, p], bp[2, 2, p]
        g00, g01, g02 = gp[ip, 0, 0, p], gp[ip, 0, 1, p], gp[ip, 0, 2, p]
        g10, g11, g12 = gp[ip, 1, 0, p], gp[ip, 1, 1, p], gp[ip, 1, 2, p]
        g20, g21, g22 = gp[ip, 2, 0, p], gp[ip, 2, 1, p], gp[ip, 2, 2, p]
        s00 -= a00 * g00 + a10 * g10 + a20 * g20
        s01 -= a00 * g01 + a10 * g11 + a20 * g21
        s02 -= a00 * g02 + a10 * g12 + a20 * g22
        s11 -= a01 * g01 + a11 * g11 + a21 * g21
        s12 -= a01 * g02 + a11 * g12 + a21 * g22
        s22 -= a02 * g02 + a12 * g12 + a22 * g22
        z00, z01, z02 = zp[ip, 0, 0, p], zp[ip, 0, 1, p], zp[ip, 0, 2, p]
        z10, z11, z12 = zp[ip, 1, 0, p], zp[ip, 1, 1, p], zp[ip, 1, 2, p]
        z20, z21, z22 = zp[ip, 2, 0, p], zp[ip, 2, 1, p], zp[ip, 2, 2, p]
        r00 -= a00 * z00 + a10 * z10 + a20 * z20
        r10 -= a01 * z00 + a11 * z10 + a21 * z20
        r20 -= a02 * z00 + a12 * z10 + a22 * z20
        r01 -= a00 * z01 + a10 * z11 + a20 * z21
        r11 -= a01 * z01 + a11 * z11 + a21 * z21
        r21 -= a02 * z01 + a12 * z11 + a22 * z21
        r02 -= a00 * z02 + a10 * z12 + a20 * z22
        r12 -= a01 * z02 + a11 * z12 + a21 * z22
        r22 -= a02 * z02 + a12 * z12 + a22 * z22
    if not s00 > 0.0:
        return False
    u00 = np.sqrt(s00)
    i00 = 1.0 / u00
    u01 = s01 * i00
    u02 = s02 * i00
    t = s11 - u01 * u01
    if not t > 0.0:
        return False
    i11 = 1.0 / np.sqrt(t)
    u12 = (s12 - u01 * u02) * i11
    t = s22 - u02 * u02 - u12 * u12
    if not t > 0.0:
        return False
    i22 = 1.0 / np.sqrt(t)
    u = (i00, u01, u02, i11, u12, i22)
    x0, x1, x2 = _chol_solve3(u, r00, r10, r20)
    z[io, 0, 0, p], z[io, 1, 0, p], z[io, 2, 0, p] = x0, x1, x2
    x0, x1, x2 = _chol_solve3(u, r01, r11, r21)
    z[io, 0, 1, p], z[io, 1, 1, p], z[io, 2, 1, p] = x0, x1, x2
    x0, x1, x2 = _chol_solve3(u, r02, r12, r22)
    z[io, 0, 2, p], z[io, 1, 2, p], z[io, 2, 2, p] = x0, x1, x2
    if has_next:
        x0, x1, x2 = _chol_solve3(u, blk[6], blk[9], blk[12])
        g[io, 0, 0, p], g[io, 1, 0, p], g[io, 2, 0, p] = x0, x1, x2
        x0, x1, x2 = _chol_solve3(u, blk[7], blk[10], blk[13])
        g[io, 0, 1, p], g[io, 1, 1, p], g[io, 2, 1, p] = x0, x1, x2
        x0, x1, x2 = _chol_solve3(u, blk[8], blk[11], blk[14])
        g[io, 0, 2, p], g[io, 1, 2, p], g[io, 2, 2, p] = x0, x1, x2
    return True


@_inline
def _back3(x: FloatArray, g: FloatArray, k: int, p: int) -> None:
    """x_k −= G_k x_{k+1} for point column p (all three coordinates)."""
    g00, g01, g02 = g[k, 0, 0, p], g[k, 0, 1, p], g[k, 0, 2, p]
    g10, g11, g12 = g[k, 1, 0, p], g[k, 1, 1, p], g[k, 1, 2, p]
    g20, g21, g22 = g[k, 2, 0, p], g[k, 2, 1, p], g[k, 2, 2, p]
    for c in range(3):
        y0, y1, y2 = x[k + 1, 0, c, p], x[k + 1, 1, c, p], x[k + 1, 2, c, p]
        x[k, 0, c, p] -= g00 * y0 + g01 * y1 + g02 * y2
        x[k, 1, c, p] -= g10 * y0 + g11 * y1 + g12 * y2
        x[k, 2, c, p] -= g20 * y0 + g21 * y1 + g22 * y2


@_jit
def chain_solve3(
    x: FloatArray,
    g: FloatArray,
    sc: FloatArray,
    zz: FloatArray,
    qi: FloatArray,
    ftqf: FloatArray,
    ftqi: FloatArray,
    wl: FloatArray,
    p0i: FloatArray,
    st_lo: IntArray,
    st_p: IntArray,
    prior_r: FloatArray,
    nd_prec: FloatArray,
    nd_rz: FloatArray,
    slot: IntArray,
    lo: IntArray,
    w: FloatArray,
    z: FloatArray,
    var: FloatArray,
    act: BoolArray,
    between: IntArray,
    solved: BoolArray,
    unsolved: IntArray,
    off_pts: IntArray,
    off_d2: FloatArray,
    on_lo: IntArray,
    on_z: FloatArray,
    on_var: FloatArray,
    on_ok: BoolArray,
    on_pts: IntArray,
    on_d2: FloatArray,
) -> int:
    """:func:`chain_solve` for d = 3, unrolled, every node's steps as loops over all P points
    that the compiler vectorises (the points in ``solved`` (P,) bool must have positive
    pivots; the columns ``unsolved`` of ``x`` are set to NaN).

    ``sc`` (4, 24, P) and ``zz`` (3, 3, P, zeros) are scratch. Segment starts in node
    order: those of node k are rows ``st_lo[k] .. st_lo[k + 1] - 1`` of ``prior_r``, of
    the points ``st_p``. The measurements between nodes come as one set (see
    :func:`_between_top3`), of the points ``between``. Scratch rows per point: the block
    S (upper, 0–5; the Cholesky factor after elimination), B to the next node (6–14,
    row-major) and the right-hand side (15–23, coordinate-major) in ``sc[k & 1]``; the
    terms of interval k's measurements on node k + 1 (rows 0–14, as
    :func:`_between_bottom3`) in ``sc[2 + (k & 1)]``.

    The back substitution also scores the measurements (:func:`residual_d2`, the same
    arithmetic) while the states are at hand: those between nodes in use (``act``; their
    points ``off_pts``) into ``off_d2``, and the usable ones (``on_ok``) of one set on
    the nodes (rows ``on_lo[k] .. on_lo[k + 1] - 1`` at node k; ``on_z``, ``on_var``,
    ``on_pts``) into ``on_d2``; empty arrays score nothing.
    """
    n = x.shape[0]
    n_p = x.shape[3]
    for k in range(n):
        q, f, e = _dyn3(k, n, qi, ftqf, ftqi)
        ka = max(k - 1, 0)
        fa = 1.0 if k > 0 else 0.0
        kb = min(k, n - 2)
        fb = 1.0 if k < n - 1 else 0.0
        cur = sc[k & 1]
        prv = sc[1 - (k & 1)]
        bot = sc[2 + (k & 1)]  # interval k's terms on node k + 1
        bot_prv = sc[3 - (k & 1)]  # interval k - 1's on node k
        # the blocks from the dynamics and the measurements on the node
        for p in range(n_p):
            wa = wl[ka, p] * fa
            wb = wl[kb, p] * fb
            cur[0, p] = wa * q[0] + wb * f[0] + nd_prec[k, p]
            cur[1, p] = wa * q[1] + wb * f[1]
            cur[2, p] = wa * q[2] + wb * f[2]
            cur[3, p] = wa * q[3] + wb * f[3]
            cur[4, p] = wa * q[4] + wb * f[4]
            cur[5, p] = wa * q[5] + wb * f[5]
            for i in range(9):
                cur[6 + i, p] = -wb * e[i]
            for c in range(3):
                cur[15 + 3 * c, p] = nd_rz[k, c, p]
                cur[16 + 3 * c, p] = 0.0
                cur[17 + 3 * c, p] = 0.0
        # priors at segment starts
        for i in range(st_lo[k], st_lo[k + 1]):
            p = st_p[i]
            cur[0, p] += p0i[p, 0, 0]
            cur[1, p] += p0i[p, 0, 1]
            cur[2, p] += p0i[p, 0, 2]
            cur[3, p] += p0i[p, 1, 1]
            cur[4, p] += p0i[p, 1, 2]
            cur[5, p] += p0i[p, 2, 2]
            for c in range(3):
                for a in range(3):
                    cur[15 + 3 * c + a, p] += prior_r[i, a, c]
        # the measurements between nodes: interval k's rows are read once, for their terms
        # on node k (added now) and on node k + 1 (kept in ``bot`` for the next node);
        # the same sums, added in the same order as _between_top3 then _between_bottom3
        for j in range(between.size):
            p = between[j]
            col = slot[p]
            if k < n - 1:
                t = _between_both3(k, col, lo, w, z, var, act)
                for i in range(15):
                    cur[i, p] += t[i]
                for a in range(3):
                    for c in range(3):
                        cur[15 + 3 * c + a, p] += t[15 + 3 * a + c]
                for i in range(15):
                    bot[i, p] = t[24 + i]
            if k > 0:
                for i in range(6):
                    cur[i, p] += bot_prv[i, p]
                for a in range(3):
                    for c in range(3):
                        cur[15 + 3 * c + a, p] += bot_prv[6 + 3 * a + c, p]
        # elimination (see _eliminate3), split into loops the compiler can vectorise:
        # S^ = S - B_prev^T G_prev, r^ = r - B_prev^T z_prev (zeros before the first node)
        gp = g[k - 1] if k > 0 else zz
        xp = x[k - 1] if k > 0 else zz
        for p in range(n_p):
            a00, a01, a02 = prv[6, p], prv[7, p], prv[8, p]
            a10, a11, a12 = prv[9, p], prv[10, p], prv[11, p]
            a20, a21, a22 = prv[12, p], prv[13, p], prv[14, p]
            g00, g01, g02 = gp[0, 0, p], gp[0, 1, p], gp[0, 2, p]
            g10, g11, g12 = gp[1, 0, p], gp[1, 1, p], gp[1, 2, p]
            g20, g21, g22 = gp[2, 0, p], gp[2, 1, p], gp[2, 2, p]
            cur[0, p] = cur[0, p] - (a00 * g00 + a10 * g10 + a20 * g20)
            cur[1, p] = cur[1, p] - (a00 * g01 + a10 * g11 + a20 * g21)
            cur[2, p] = cur[2, p] - (a00 * g02 + a10 * g12 + a20 * g22)
            cur[3, p] = cur[3, p] - (a01 * g01 + a11 * g11 + a21 * g21)
            cur[4, p] = cur[4, p] - (a01 * g02 + a11 * g12 + a21 * g22)
            cur[5, p] = cur[5, p] - (a02 * g02 + a12 * g12 + a22 * g22)
            for c in range(3):
                z0, z1, z2 = xp[0, c, p], xp[1, c, p], xp[2, c, p]
                cur[15 + 3 * c, p] = cur[15 + 3 * c, p] - (a00 * z0 + a10 * z1 + a20 * z2)
                cur[16 + 3 * c, p] = cur[16 + 3 * c, p] - (a01 * z0 + a11 * z1 + a21 * z2)
                cur[17 + 3 * c, p] = cur[17 + 3 * c, p] - (a02 * z0 + a12 * z1 + a22 * z2)
        # Cholesky S^ = U^T U in place: 1/u00, u01, u02, 1/u11, u12, 1/u22
        n_bad = 0
        for p in range(n_p):
            s00, s01, s02 = cur[0, p], cur[1, p], cur[2, p]
            s11, s12, s22 = cur[3, p], cur[4, p], cur[5, p]
            i00 = 1.0 / np.sqrt(s00)
            u01 = s01 * i00
            u02 = s02 * i00
            t1 = s11 - u01 * u01
            i11 = 1.0 / np.sqrt(t1)
            u12 = (s12 - u01 * u02) * i11
            t2 = s22 - u02 * u02 - u12 * u12
            i22 = 1.0 / np.sqrt(t2)
            ok = (s00 > 0.0) & (t1 > 0.0) & (t2 > 0.0)
            n_bad += solved[p] & (not ok)
            cur[0, p], cur[1, p], cur[2, p] = i00, u01, u02
            cur[3, p], cur[4, p], cur[5, p] = i11, u12, i22
        if n_bad:
            return k
        # z = S^-1 r^ and G = S^-1 B
        gk = g[k]
        xk = x[k]
        for p in range(n_p):
            u = (cur[0, p], cur[1, p], cur[2, p], cur[3, p], cur[4, p], cur[5, p])
            for c in range(3):
                x0, x1, x2 = _chol_solve3(u, cur[15 + 3 * c, p], cur[16 + 3 * c, p],
                                          cur[17 + 3 * c, p])  # fmt: skip
                xk[0, c, p], xk[1, c, p], xk[2, c, p] = x0, x1, x2
            for m in range(3):
                x0, x1, x2 = _chol_solve3(u, cur[6 + m, p], cur[9 + m, p], cur[12 + m, p])
                gk[0, m, p], gk[1, m, p], gk[2, m, p] = x0, x1, x2
    _nan_columns(x[n - 1], unsolved)
    _score_on(x, n - 1, on_lo, on_z, on_var, on_ok, on_pts, on_d2)
    for k in range(n - 2, -1, -1):
        xk = x[k]
        xn = x[k + 1]
        gk = g[k]
        for i in range(3):
            for c in range(3):
                for p in range(n_p):
                    xk[i, c, p] -= (gk[i, 0, p] * xn[0, c, p] + gk[i, 1, p] * xn[1, c, p]
                                    + gk[i, 2, p] * xn[2, c, p])  # fmt: skip
        _nan_columns(xk, unsolved)
        _score_on(x, k, on_lo, on_z, on_var, on_ok, on_pts, on_d2)
        if off_d2.shape[0] and lo[k + 1] > lo[k]:
            _score_between3(xk, xn, lo[k], lo[k + 1], w, z, var, act, off_pts, off_d2)
    return -1


@_inline
def _score_between3(
    xk: FloatArray,
    xn: FloatArray,
    m_lo: int,
    m_hi: int,
    w: FloatArray,
    z: FloatArray,
    var: FloatArray,
    act: BoolArray,
    off_pts: IntArray,
    off_d2: FloatArray,
) -> None:
    """:func:`residual_d2` of the rows ``m_lo .. m_hi - 1`` in use of the set between
    nodes k (states ``xk``) and k + 1 (``xn``): per column, its point's 18 states are
    loaded once for all the interval's rows; the same arithmetic as :func:`_predict_one`."""
    for col in range(off_pts.size):
        p = off_pts[col]
        x00, x01, x02 = xk[0, 0, p], xk[0, 1, p], xk[0, 2, p]
        x10, x11, x12 = xk[1, 0, p], xk[1, 1, p], xk[1, 2, p]
        x20, x21, x22 = xk[2, 0, p], xk[2, 1, p], xk[2, 2, p]
        y00, y01, y02 = xn[0, 0, p], xn[0, 1, p], xn[0, 2, p]
        y10, y11, y12 = xn[1, 0, p], xn[1, 1, p], xn[1, 2, p]
        y20, y21, y22 = xn[2, 0, p], xn[2, 1, p], xn[2, 2, p]
        for m in range(m_lo, m_hi):
            if not act[m, col]:
                continue
            w0, w1, w2, w3, w4, w5 = w[m, 0], w[m, 1], w[m, 2], w[m, 3], w[m, 4], w[m, 5]
            v = 0.0
            v += w0 * x00 + w3 * y00
            v += w1 * x10 + w4 * y10
            v += w2 * x20 + w5 * y20
            r = z[m, col, 0] - v
            acc = 0.0
            acc += r * r
            v = 0.0
            v += w0 * x01 + w3 * y01
            v += w1 * x11 + w4 * y11
            v += w2 * x21 + w5 * y21
            r = z[m, col, 1] - v
            acc += r * r
            v = 0.0
            v += w0 * x02 + w3 * y02
            v += w1 * x12 + w4 * y12
            v += w2 * x22 + w5 * y22
            r = z[m, col, 2] - v
            acc += r * r
            off_d2[m, col] = acc / var[m, col]


@_inline
def _score_on(
    x: FloatArray,
    k: int,
    on_lo: IntArray,
    on_z: FloatArray,
    on_var: FloatArray,
    on_ok: BoolArray,
    on_pts: IntArray,
    on_d2: FloatArray,
) -> None:
    """:func:`residual_d2` of the on-node rows at node k (none if ``on_lo`` is empty)."""
    if on_lo.size == 0:
        return
    for m in range(on_lo[k], on_lo[k + 1]):
        for col in range(on_pts.size):
            if not on_ok[m, col]:
                continue
            p = on_pts[col]
            acc = 0.0
            for c in range(3):
                r = on_z[m, col, c] - x[k, 0, c, p]  # as _predict_one on a node
                acc += r * r
            on_d2[m, col] = acc / on_var[m, col]


@_inline
def _nan_columns(xk: FloatArray, cols: IntArray) -> None:
    """``xk[:, :, cols] = NaN`` for one node's states (d, 3, P)."""
    for j in range(cols.size):
        for i in range(xk.shape[0]):
            for c in range(3):
                xk[i, c, cols[j]] = np.nan


@_jit
def window_solve3(
    w_point: IntArray,
    w_lo: IntArray,
    w_hi: IntArray,
    offs: IntArray,
    r: FloatArray,
    z_all: FloatArray,
    g_all: FloatArray,
    bb: FloatArray,
    qi: FloatArray,
    ftqf: FloatArray,
    ftqi: FloatArray,
    wl: FloatArray,
    p0i: FloatArray,
    start_id: IntArray,
    prior_r: FloatArray,
    nd_prec: FloatArray,
    nd_rz: FloatArray,
    slot: IntArray,
    lo: IntArray,
    w: FloatArray,
    z: FloatArray,
    var: FloatArray,
    act: BoolArray,
) -> int:
    """:func:`window_solve` for d = 3, unrolled; ``bb`` (2, 3, 3, 1) is scratch; the
    measurements between nodes as in :func:`chain_solve3` (the system's own right-hand
    side is not used: the windows solve for ``r``)."""
    n = nd_prec.shape[0]
    for wi in range(w_point.size):
        p = w_point[wi]
        klo, khi, o = w_lo[wi], w_hi[wi], offs[wi]
        for k in range(klo, khi + 1):
            i0 = o + k - klo
            cur = bb[(k - klo) & 1]
            prev = bb[1 - ((k - klo) & 1)]
            blk, _ = _system3(_dyn3(k, n, qi, ftqf, ftqi), k, p, n, wl, p0i, start_id,
                              prior_r, nd_prec, nd_rz, slot, lo, w, z, var, act)  # fmt: skip
            rhs = (r[i0, 0, 0], r[i0, 1, 0], r[i0, 2, 0], r[i0, 0, 1], r[i0, 1, 1],
                   r[i0, 2, 1], r[i0, 0, 2], r[i0, 1, 2], r[i0, 2, 2])  # fmt: skip
            ip = max(i0 - 1, o)
            if not _eliminate3(blk, rhs, k > klo, k < khi, prev, g_all, z_all, ip, g_all,
                               z_all, i0, 0):  # fmt: skip
                return wi
            cur[0, 0, 0], cur[0, 1, 0], cur[0, 2, 0] = blk[6], blk[7], blk[8]
            cur[1, 0, 0], cur[1, 1, 0], cur[1, 2, 0] = blk[9], blk[10], blk[11]
            cur[2, 0, 0], cur[2, 1, 0], cur[2, 2, 0] = blk[12], blk[13], blk[14]
        for k in range(khi - 1, klo - 1, -1):
            _back3(z_all, g_all, o + k - klo, 0)
    return -1


@_inline
def _accumulate_one(
    k: int,
    m: int,
    col: int,
    w: FloatArray,
    on_node: bool,
    z: FloatArray,
    var: FloatArray,
    pts: IntArray,
    sign: float,
    nd_prec: FloatArray,
    nd_rz: FloatArray,
    slot: IntArray,
    iv_m: FloatArray,
    iv_rz: FloatArray,
) -> None:
    """:func:`accumulate` of the one measurement (row ``m``, column ``col``) at node k."""
    p = pts[col]
    prec = sign / var[m, col]
    if on_node:
        nd_prec[k, p] += prec
        for c in range(3):
            nd_rz[k, c, p] += prec * z[m, col, c]
    else:
        s = slot[p]
        d2 = w.shape[1]
        for a in range(d2):
            wa = prec * w[m, a]
            for bb in range(d2):
                iv_m[k, a, bb, s] += wa * w[m, bb]
            for c in range(3):
                iv_rz[k, a, c, s] += wa * z[m, col, c]


@_jit
def accumulate(
    sel: BoolArray,
    node: IntArray,
    w: FloatArray,
    on_node: bool,
    z: FloatArray,
    var: FloatArray,
    pts: IntArray,
    sign: float,
    nd_prec: FloatArray,
    nd_rz: FloatArray,
    slot: IntArray,
    iv_m: FloatArray,
    iv_rz: FloatArray,
) -> None:
    """Add (sign 1) or remove (−1) the measurements ``sel`` (m, kp) of one set.

    On the nodes they add 1/σ² and z/σ² to ``nd_prec``/``nd_rz``; between two nodes
    w·wᵀ/σ² and w·z/σ² to the interval terms of their point's slot.
    """
    for m in range(sel.shape[0]):
        k = node[m]
        for col in range(sel.shape[1]):
            if sel[m, col]:
                _accumulate_one(k, m, col, w, on_node, z, var, pts, sign, nd_prec, nd_rz, slot,
                                iv_m, iv_rz)  # fmt: skip


@_inline
def _predict_one(
    x: FloatArray, m: int, p: int, k: int, w: FloatArray, on_node: bool, c: int
) -> float:
    if on_node:
        at_node: float = x[k, 0, c, p]
        return at_node
    d = x.shape[1]
    v = 0.0
    for a in range(d):
        v += w[m, a] * x[k, a, c, p] + w[m, d + a] * x[k + 1, a, c, p]
    return v


@_inline
def _d2_one(
    x: FloatArray,
    m: int,
    col: int,
    p: int,
    k: int,
    w: FloatArray,
    on_node: bool,
    z: FloatArray,
    var: FloatArray,
) -> float:
    """Squared residual over variance, summed over the coordinates, of measurement (m,
    col) of point p at node k (:func:`_predict_one`)."""
    acc = 0.0
    for c in range(3):
        r = z[m, col, c] - _predict_one(x, m, p, k, w, on_node, c)
        acc += r * r
    d2: float = acc / var[m, col]
    return d2


@_inline
def _first_row(node: IntArray, lo: int) -> int:
    """The first row whose node is >= ``lo`` (``node`` non-decreasing; its size if none)."""
    a, b = 0, node.size
    while a < b:
        mid = (a + b) >> 1
        if node[mid] < lo:
            a = mid + 1
        else:
            b = mid
    return a


@_jit
def predict(
    x: FloatArray,
    mi: IntArray,
    ci: IntArray,
    node: IntArray,
    w: FloatArray,
    on_node: bool,
    pts: IntArray,
    out: FloatArray,
) -> None:
    """Predicted positions ``out`` (cnt, 3) of the measurements (mi, ci) from states x."""
    for e in range(mi.size):
        m = mi[e]
        for c in range(3):
            out[e, c] = _predict_one(x, m, pts[ci[e]], node[m], w, on_node, c)


@_jit
def residual_d2(
    x: FloatArray,
    sel: BoolArray,
    node: IntArray,
    w: FloatArray,
    on_node: bool,
    z: FloatArray,
    var: FloatArray,
    pts: IntArray,
    out: FloatArray,
) -> None:
    """Squared residual over variance summed over coordinates, ``out[sel]`` (m, kp)."""
    for m in range(sel.shape[0]):
        k = node[m]
        for col in range(sel.shape[1]):
            if not sel[m, col]:
                continue
            p = pts[col]
            out[m, col] = _d2_one(x, m, col, p, k, w, on_node, z, var)


@_jit
def prior_rhs(
    p0i: FloatArray,
    starts_p: IntArray,
    mean_k: IntArray,
    mean_p: IntArray,
    mean: FloatArray,
    out: FloatArray,
) -> None:
    """Prior information times prior mean ``out`` (s, d, 3) at the segment starts: row i
    is a start of point ``starts_p[i]``, its mean ``mean[mean_k[i], mean_p[i]]`` (3, d)."""
    d = out.shape[1]
    for i in range(starts_p.size):
        p, k, q = starts_p[i], mean_k[i], mean_p[i]
        for a in range(d):
            for c in range(3):
                v = 0.0
                for b in range(d):
                    v += p0i[p, a, b] * mean[k, q, c, b]
                out[i, a, c] = v


@_jit
def residual_d2_near(
    x: FloatArray,
    ok: BoolArray,
    touched: BoolArray,
    node: IntArray,
    w: FloatArray,
    on_node: bool,
    z: FloatArray,
    var: FloatArray,
    pts: IntArray,
    out: FloatArray,
) -> None:
    """:func:`residual_d2` of the ``ok`` measurements whose nodes (k, and k + 1 between
    nodes) are ``touched`` (n, P); the others of ``out`` are kept."""
    for m in range(ok.shape[0]):
        k = node[m]
        for col in range(ok.shape[1]):
            if not ok[m, col]:
                continue
            p = pts[col]
            if not (touched[k, p] or (not on_node and touched[k + 1, p])):
                continue
            out[m, col] = _d2_one(x, m, col, p, k, w, on_node, z, var)


@_jit
def positions_where(x: FloatArray, valid: BoolArray, out: FloatArray) -> None:
    """``out[k, p] = x[k, p, :, 0]`` where ``valid[k, p]``, else NaN; ``x`` (n, P, 3, d) any
    layout (the solution's transposed view), ``out`` (n, P, 3) C order."""
    for k in range(x.shape[0]):
        for p in range(x.shape[1]):
            if valid[k, p]:
                for c in range(3):
                    out[k, p, c] = x[k, p, c, 0]
            else:
                for c in range(3):
                    out[k, p, c] = np.nan


@_inline
def _d2_free(d2: FloatArray, gated: BoolArray, m: int, c: int) -> float:
    """d2 of a measurement for the local-maximum test: −inf if gated or not finite."""
    v = d2[m, c]
    return v if np.isfinite(v) and not gated[m, c] else -np.inf


@_inline
def _gate_one(
    d2: FloatArray, ok: BoolArray, gated: BoolArray, threshold: float, m: int, c: int, n_m: int
) -> int:
    """The gating rule for one measurement: 1 new (gate it: usable, ungated, over the
    threshold and a local maximum in time of the ungated d2), -1 back (gated, no longer
    over it), 0 no change; the gated flags as they were before the step."""
    over = d2[m, c] > threshold
    if gated[m, c]:
        return -1 if not over else 0
    if not (ok[m, c] and over):
        return 0
    v = _d2_free(d2, gated, m, c)
    if m > 0 and not v >= _d2_free(d2, gated, m - 1, c):
        return 0
    if m < n_m - 1 and not v >= _d2_free(d2, gated, m + 1, c):
        return 0
    return 1


@_jit
def gate_changes(
    d2: FloatArray,
    ok: BoolArray,
    gated: BoolArray,
    threshold: float,
    node: IntArray,
    on_node: bool,
    pts: IntArray,
    w_point: IntArray,
    w_lo: IntArray,
    w_hi: IntArray,
    whole: bool,
    out_idx: IntArray,
    out_new: BoolArray,
) -> int:
    """One gating step as a list of its changes (:func:`_gate_one`): flat indices
    ``m * kp + c`` into ``out_idx`` and whether each is new (else back) into ``out_new``
    (``gated`` is not changed; every measurement is judged with the flags as they were).
    Returns the number of changes.

    With ``whole`` every measurement is judged, in row-major order. Else only those of
    the windows (point, first and last node, as :func:`residual_d2_windows` rescored
    them; ``node`` non-decreasing) and the rows next to them: after a step and a windowed
    re-solve, nothing else has changed (its d2, its neighbours' d2 and gated flags), so
    nothing else can change; point by point, rows ascending (a row may come twice).
    Returns -1 if ``out_idx`` is too small (then nothing is certain: judge the whole).
    """
    n_m, n_c = d2.shape
    count = 0
    if whole:
        for m in range(n_m):
            for c in range(n_c):
                r = _gate_one(d2, ok, gated, threshold, m, c, n_m)
                if r != 0:
                    out_idx[count] = m * n_c + c
                    out_new[count] = r > 0
                    count += 1
        return count
    for wi in range(w_point.size):
        p = w_point[wi]
        lo = w_lo[wi] if on_node else w_lo[wi] - 1
        hi = w_hi[wi]
        a = _first_row(node, lo)
        m = max(a - 1, 0)
        while m < n_m and (m == 0 or node[m - 1] <= hi):
            for c in range(n_c):
                if pts[c] != p:
                    continue
                r = _gate_one(d2, ok, gated, threshold, m, c, n_m)
                if r != 0:
                    if count == out_idx.size:
                        return -1
                    out_idx[count] = m * n_c + c
                    out_new[count] = r > 0
                    count += 1
            m += 1
    return count


@_jit
def accumulate_at(
    mi: IntArray,
    ci: IntArray,
    node: IntArray,
    w: FloatArray,
    on_node: bool,
    z: FloatArray,
    var: FloatArray,
    pts: IntArray,
    sign: float,
    nd_prec: FloatArray,
    nd_rz: FloatArray,
    slot: IntArray,
    iv_m: FloatArray,
    iv_rz: FloatArray,
) -> None:
    """:func:`accumulate` of the measurements (``mi``, ``ci``) in this order (row-major:
    the same sums as the mask)."""
    for e in range(mi.size):
        m = mi[e]
        _accumulate_one(node[m], m, ci[e], w, on_node, z, var, pts, sign, nd_prec, nd_rz, slot,
                        iv_m, iv_rz)  # fmt: skip


@_jit
def add_windows(
    y: FloatArray,
    delta: FloatArray,
    touched: BoolArray,
    w_point: IntArray,
    w_lo: IntArray,
    w_hi: IntArray,
    offs: IntArray,
) -> None:
    """Add the window solutions ``delta`` (rows offs[i] + node - w_lo[i], d, 3) to the
    states ``y`` (n, d, 3, P) of their points and mark the nodes in ``touched`` (n, P)."""
    d = y.shape[1]
    for w in range(w_point.size):
        p = w_point[w]
        for k in range(w_lo[w], w_hi[w] + 1):
            row = offs[w] + k - w_lo[w]
            touched[k, p] = True
            for i in range(d):
                for c in range(3):
                    y[k, i, c, p] += delta[row, i, c]


@_jit
def place(
    t: FloatArray,
    grid: FloatArray,
    tol: float,
    z: FloatArray,
    var: FloatArray,
    k_out: IntArray,
    s_out: FloatArray,
    ok_out: BoolArray,
    any_out: BoolArray,
) -> bool:
    """Interval ``k_out`` and fraction ``s_out`` of every time ``t`` (m,) on ``grid`` (n >= 2)
    as :func:`~armcap.processing._kalman._place`, and ``ok_out`` (m, kp): variance and all
    three coordinates of ``z`` (m, kp, 3) finite and the time on the grid (within
    ``tol``); ``any_out`` (kp,), False on entry, set where a column has one such row.
    Returns whether every time sits on a node (s 0 or 1)."""
    n = grid.size
    lo_t, hi_t = grid[0] - tol, grid[n - 1] + tol
    all_on = True
    walk = 0  # searchsorted(grid, t_prev, "right")
    t_prev = -np.inf
    for m in range(t.size):
        tm = t[m]
        # a = searchsorted(grid, tm, "right"): walked forward from the previous time when
        # the times increase, else by bisection (NaN: n, as numpy sorts it last);
        # k = a - 1 clipped to 0 .. n - 2
        if tm >= t_prev:
            while walk < n and grid[walk] <= tm:
                walk += 1
            a = walk
            t_prev = tm
        elif tm != tm:
            a = n
        else:
            a, b = 0, n
            while a < b:
                mid = (a + b) >> 1
                if grid[mid] > tm:
                    b = mid
                else:
                    a = mid + 1
            walk = a
            t_prev = tm
        k = min(max(a - 1, 0), n - 2)
        k_out[m] = k
        sm = (tm - grid[k]) / (grid[k + 1] - grid[k])
        sm = min(max(sm, 0.0), 1.0) if sm == sm else sm
        s_out[m] = sm
        if not (sm == 0.0 or sm == 1.0):
            all_on = False
        inside = tm >= lo_t and tm <= hi_t
        for c in range(var.shape[1]):
            ok = (inside and np.isfinite(var[m, c]) and np.isfinite(z[m, c, 0])
                  and np.isfinite(z[m, c, 1]) and np.isfinite(z[m, c, 2]))  # fmt: skip
            ok_out[m, c] = ok
            any_out[c] |= ok
    return all_on


@_jit
def inverse_process_into(
    h: FloatArray, coef: FloatArray, qi: FloatArray, ftqf: FloatArray, ftqi: FloatArray
) -> None:
    """Q⁻¹, FᵀQ⁻¹F, FᵀQ⁻¹ of unit process noise over each step ``h[k]``: entry (i, j) of
    table t is ``coef[t, i, j] / h**(2d - 1 - i - j)`` (closed form)."""
    d = qi.shape[1]
    for k in range(h.shape[0]):
        inv = 1.0 / h[k]
        for i in range(d):
            for j in range(d):
                scale = inv
                for _ in range(2 * d - 2 - i - j):
                    scale *= inv
                qi[k, i, j] = coef[0, i, j] * scale
                ftqf[k, i, j] = coef[1, i, j] * scale
                ftqi[k, i, j] = coef[2, i, j] * scale


@_jit
def hermite_into(s: FloatArray, k: IntArray, grid: FloatArray, out: FloatArray) -> None:
    """:func:`~armcap.processing.hermite_weights` of fractions ``s`` (m,) of the steps
    ``grid[k + 1] - grid[k]`` into ``out`` (m, 2d), the same arithmetic."""
    d2 = out.shape[1]
    for m in range(s.size):
        x = s[m]
        h = grid[k[m] + 1] - grid[k[m]]
        s2 = x * x
        s3 = x * x * x
        if d2 == 4:
            out[m, 0] = 2 * s3 - 3 * s2 + 1
            out[m, 1] = h * (s3 - 2 * s2 + x)
            out[m, 2] = -2 * s3 + 3 * s2
            out[m, 3] = h * (s3 - s2)
        else:
            s4 = s3 * x
            s5 = s3 * s2
            hh = h * h * 0.5
            out[m, 0] = 1 - 10 * s3 + 15 * s4 - 6 * s5
            out[m, 1] = h * (x - 6 * s3 + 8 * s4 - 3 * s5)
            out[m, 2] = hh * (s2 - 3 * s3 + 3 * s4 - s5)
            out[m, 3] = 10 * s3 - 15 * s4 + 6 * s5
            out[m, 4] = h * (-4 * s3 + 7 * s4 - 3 * s5)
            out[m, 5] = hh * (s3 - 2 * s4 + s5)


@_jit
def residual_d2_windows(
    x: FloatArray,
    ok: BoolArray,
    node: IntArray,
    w: FloatArray,
    on_node: bool,
    z: FloatArray,
    var: FloatArray,
    pts: IntArray,
    w_point: IntArray,
    w_lo: IntArray,
    w_hi: IntArray,
    out: FloatArray,
) -> None:
    """:func:`residual_d2_near` for ``touched`` given as windows (point, first and last
    node; disjoint per point), visiting only their rows: ``node`` (m,) non-decreasing."""
    n_m = node.size
    n_c = ok.shape[1]
    for wi in range(w_point.size):
        p = w_point[wi]
        c_lo, c_hi = 0, n_c  # the columns of p: the one column when only one has it
        n_of_p = 0
        for col in range(n_c):
            if pts[col] == p:
                n_of_p += 1
                c_lo = col
        if n_of_p == 0:
            continue
        if n_of_p == 1:
            c_hi = c_lo + 1
        else:
            c_lo = 0
        lo = w_lo[wi] if on_node else w_lo[wi] - 1  # between nodes: k + 1 in the window
        hi = w_hi[wi]
        a = _first_row(node, lo)
        m = a
        while m < n_m and node[m] <= hi:
            k = node[m]
            for col in range(c_lo, c_hi):
                if pts[col] != p or not ok[m, col]:
                    continue
                out[m, col] = _d2_one(x, m, col, p, k, w, on_node, z, var)
            m += 1
