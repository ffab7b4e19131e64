"""Compiled per-frame kernels of :mod:`._derived` (numba, cached on disk).

:func:`trunk_fit` is the weighted Kabsch fit of :func:`~armcap.processing.trunk_body_frames`
without a batched SVD: the Kabsch rotation V·diag(1, 1, sign det(VUᵀ))·Uᵀ of the
cross-covariance H = U S Vᵀ is, when det H > 0, the orthogonal polar factor of Hᵀ, which
the scaled Newton iteration X ← (γX + X⁻ᵀ/γ)/2 reaches to rounding in a handful of
steps (Higham, *Functions of Matrices*, ch. 8). Frames where that does not clearly apply
(det H ≤ 0, a cross-covariance that might be flat by the SVD's test, no convergence) are
returned to the caller, which solves them by the SVD as before.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit

__all__ = ["tcp_and_arm_angle", "trunk_fit"]

_jit = njit(cache=True, nogil=True, error_model="numpy", fastmath={"contract"})
#: Per-frame helpers inlined into their loop (no call, no reference counting per frame).
_inline = njit(cache=True, nogil=True, error_model="numpy", inline="always", fastmath={"contract"})

#: Frames whose lower bound on σ₁/σ₀ is below this go to the SVD (its flat test is 1e-6).
_CLEAR_RATIO = 1e-4

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]
Vector3 = tuple[float, float, float]


@_inline
def _polar3(a: FloatArray, x: FloatArray) -> bool:
    """Orthogonal polar factor of the 3×3 ``a`` (det > 0) into ``x``; False if no
    convergence."""
    for i in range(3):
        for j in range(3):
            x[i, j] = a[i, j]
    scale = True
    for _ in range(60):
        c00 = x[1, 1] * x[2, 2] - x[1, 2] * x[2, 1]
        c01 = x[1, 2] * x[2, 0] - x[1, 0] * x[2, 2]
        c02 = x[1, 0] * x[2, 1] - x[1, 1] * x[2, 0]
        c10 = x[0, 2] * x[2, 1] - x[0, 1] * x[2, 2]
        c11 = x[0, 0] * x[2, 2] - x[0, 2] * x[2, 0]
        c12 = x[0, 1] * x[2, 0] - x[0, 0] * x[2, 1]
        c20 = x[0, 1] * x[1, 2] - x[0, 2] * x[1, 1]
        c21 = x[0, 2] * x[1, 0] - x[0, 0] * x[1, 2]
        c22 = x[0, 0] * x[1, 1] - x[0, 1] * x[1, 0]
        det = x[0, 0] * c00 + x[0, 1] * c01 + x[0, 2] * c02
        if not det > 0.0:
            return False
        # X⁻ᵀ = cofactor matrix / det
        inv = 1.0 / det
        g = 1.0
        if scale:
            nx = 0.0
            ni = 0.0
            for i in range(3):
                for j in range(3):
                    nx += x[i, j] * x[i, j]
            ni = (
                c00 * c00 + c01 * c01 + c02 * c02 + c10 * c10 + c11 * c11 + c12 * c12
                + c20 * c20 + c21 * c21 + c22 * c22
            ) * inv * inv  # fmt: skip
            g = np.sqrt(np.sqrt(ni / nx))
        h = 0.5 * g
        k = 0.5 * inv / g
        n00 = h * x[0, 0] + k * c00
        n01 = h * x[0, 1] + k * c01
        n02 = h * x[0, 2] + k * c02
        n10 = h * x[1, 0] + k * c10
        n11 = h * x[1, 1] + k * c11
        n12 = h * x[1, 2] + k * c12
        n20 = h * x[2, 0] + k * c20
        n21 = h * x[2, 1] + k * c21
        n22 = h * x[2, 2] + k * c22
        diff = (
            (n00 - x[0, 0]) ** 2 + (n01 - x[0, 1]) ** 2 + (n02 - x[0, 2]) ** 2
            + (n10 - x[1, 0]) ** 2 + (n11 - x[1, 1]) ** 2 + (n12 - x[1, 2]) ** 2
            + (n20 - x[2, 0]) ** 2 + (n21 - x[2, 1]) ** 2 + (n22 - x[2, 2]) ** 2
        )  # fmt: skip
        x[0, 0], x[0, 1], x[0, 2] = n00, n01, n02
        x[1, 0], x[1, 1], x[1, 2] = n10, n11, n12
        x[2, 0], x[2, 1], x[2, 2] = n20, n21, n22
        if diff < 1e-4:
            scale = False  # near the answer: plain Newton, quadratic convergence
        if diff < 1e-26:
            return True
    return False


@_jit
def trunk_fit(
    joints_m: FloatArray,
    trunk: IntArray,
    w_joint: FloatArray,
    template: FloatArray,
    out: FloatArray,
    slow: BoolArray,
) -> int:
    """Weighted Kabsch fit of ``template`` (T, 3) onto the ``trunk`` joints (T,) of every
    frame of ``joints_m`` (n, J, 3), weights ``w_joint`` (n, T) where the joint is finite.

    Writes ``out`` (n, 4, 4) (top rows NaN with fewer than three known joints) and sets
    ``slow[f]`` for the frames left to the SVD (their ``out`` untouched); returns their
    count.
    """
    n = joints_m.shape[0]
    n_t = trunk.size
    h = np.empty((3, 3))
    a = np.empty((3, 3))
    r = np.empty((3, 3))
    w = np.empty(n_t)
    cp = np.empty(3)  # the centroids, allocated once (not per frame)
    ct = np.empty(3)
    n_slow = 0
    for f in range(n):
        slow[f] = False
        total = 0.0
        known = 0
        for k in range(n_t):
            j = trunk[k]  # (indexed, not a view per joint and frame)
            if (np.isfinite(joints_m[f, j, 0]) and np.isfinite(joints_m[f, j, 1])
                    and np.isfinite(joints_m[f, j, 2])):  # fmt: skip
                w[k] = w_joint[f, k]
                total += w[k]
                known += 1
            else:
                w[k] = 0.0
        for i in range(4):
            for j in range(4):
                out[f, i, j] = 0.0
        out[f, 3, 3] = 1.0
        if known < 3:
            for i in range(3):
                for j in range(4):
                    out[f, i, j] = np.nan
            continue
        for i in range(3):
            cp[i] = 0.0
            ct[i] = 0.0
        for k in range(n_t):
            if w[k] != 0.0:
                for i in range(3):
                    cp[i] += w[k] * joints_m[f, trunk[k], i]
                    ct[i] += w[k] * template[k, i]
        for i in range(3):
            cp[i] /= total
            ct[i] /= total
        for i in range(3):
            for j in range(3):
                h[i, j] = 0.0
        for k in range(n_t):
            if w[k] != 0.0:
                for i in range(3):
                    ti = w[k] * (template[k, i] - ct[i])
                    for j in range(3):
                        h[i, j] += ti * (joints_m[f, trunk[k], j] - cp[j])
        # Hᵀ, and bounds: σ₀² ≤ ‖H‖²_F ≤ 3σ₀², σ₀σ₁ ≤ ‖cof H‖_F ≤ √3 σ₀σ₁
        nf = 0.0
        for i in range(3):
            for j in range(3):
                a[i, j] = h[j, i]
                nf += h[i, j] * h[i, j]
        c00 = h[1, 1] * h[2, 2] - h[1, 2] * h[2, 1]
        c01 = h[1, 2] * h[2, 0] - h[1, 0] * h[2, 2]
        c02 = h[1, 0] * h[2, 1] - h[1, 1] * h[2, 0]
        c10 = h[0, 2] * h[2, 1] - h[0, 1] * h[2, 2]
        c11 = h[0, 0] * h[2, 2] - h[0, 2] * h[2, 0]
        c12 = h[0, 1] * h[2, 0] - h[0, 0] * h[2, 1]
        c20 = h[0, 1] * h[1, 2] - h[0, 2] * h[1, 1]
        c21 = h[0, 2] * h[1, 0] - h[0, 0] * h[1, 2]
        c22 = h[0, 0] * h[1, 1] - h[0, 1] * h[1, 0]
        det = h[0, 0] * c00 + h[0, 1] * c01 + h[0, 2] * c02
        nc = np.sqrt(
            c00 * c00 + c01 * c01 + c02 * c02 + c10 * c10 + c11 * c11 + c12 * c12
            + c20 * c20 + c21 * c21 + c22 * c22
        )  # fmt: skip
        clear = det > 0.0 and nc > _CLEAR_RATIO * np.sqrt(3.0) * nf
        if not (clear and _polar3(a, r)):
            slow[f] = True
            n_slow += 1
            continue
        for i in range(3):
            v = cp[i]
            for j in range(3):
                out[f, i, j] = r[i, j]
                v -= r[i, j] * ct[j]
            out[f, i, 3] = v
    return n_slow


@_inline
def _unit(v0: float, v1: float, v2: float) -> Vector3:
    """v / |v|, NaN below 1e-9 (as the capture geometry's ``_normalise``)."""
    nrm = np.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    if nrm < 1e-9 or not np.isfinite(nrm):
        return np.nan, np.nan, np.nan
    return v0 / nrm, v1 / nrm, v2 / nrm


@_jit
def trunk_in_body(joints_m: FloatArray, trunk: IntArray, out: FloatArray) -> int:
    """The ``trunk`` joints (T,) of every frame that sees them all and has a body frame
    (SpineBase, SpineMid, ShoulderLeft, ShoulderRight = ``trunk[:4]``), expressed in that
    frame: rows ``out[:count]`` (count, T, 3) in frame order; returns the count."""
    n = joints_m.shape[0]
    n_t = trunk.size
    count = 0
    for f in range(n):
        ok = True
        for k in range(n_t):
            for i in range(3):
                if not np.isfinite(joints_m[f, trunk[k], i]):
                    ok = False
        if not ok:
            continue
        b = joints_m[f, trunk[0]]
        m = joints_m[f, trunk[1]]
        sl = joints_m[f, trunk[2]]
        sr = joints_m[f, trunk[3]]
        z0, z1, z2 = _unit(m[0] - b[0], m[1] - b[1], m[2] - b[2])
        a0, a1, a2 = sr[0] - sl[0], sr[1] - sl[1], sr[2] - sl[2]
        x0, x1, x2 = _unit(z1 * a2 - z2 * a1, z2 * a0 - z0 * a2, z0 * a1 - z1 * a0)
        y0, y1, y2 = z1 * x2 - z2 * x1, z2 * x0 - z0 * x2, z0 * x1 - z1 * x0
        if not (np.isfinite(x0 + x1 + x2) and np.isfinite(z0 + z1 + z2)):
            continue
        for k in range(n_t):
            p = joints_m[f, trunk[k]]
            d0, d1, d2 = p[0] - b[0], p[1] - b[1], p[2] - b[2]
            out[count, k, 0] = x0 * d0 + x1 * d1 + x2 * d2
            out[count, k, 1] = y0 * d0 + y1 * d1 + y2 * d2
            out[count, k, 2] = z0 * d0 + z1 * d1 + z2 * d2
        count += 1
    return count


@_inline
def _unit_eps(v0: float, v1: float, v2: float, eps: float) -> Vector3:
    """v / |v| (NaN if |v| < eps), as capture's ``_normalise``."""
    nrm = np.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    if nrm < eps:
        return np.nan, np.nan, np.nan
    return v0 / nrm, v1 / nrm, v2 / nrm


@_inline
def _cross3(a0: float, a1: float, a2: float, b0: float, b1: float, b2: float) -> Vector3:
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@_jit
def tcp_and_arm_angle(
    joints: FloatArray,
    b2k: FloatArray,
    idx: IntArray,
    mirror: bool,
    ref: FloatArray,
    min_sine: float,
    tcp_out: FloatArray,
    quat_out: FloatArray,
    psi_out: FloatArray,
) -> None:
    """Per frame: the arm joints ``idx`` (Shoulder, Elbow, Wrist, Hand, HandTip, Thumb) moved
    into the body frame ((p − t) R; y negated if ``mirror``), the TCP frame of capture's
    ``tcp_frames`` (all NaN if any entry is not finite) into ``tcp_out`` (n, 4, 4), its
    quaternion (Shepperd, w >= 0, then sign continuous over the finite rows) into
    ``quat_out`` (n, 4) and the arm angle of ``arm_angle_rad`` about the unit ``ref`` into
    ``psi_out`` (n,). The same arithmetic as the numpy functions, term by term."""
    eps = 1e-9
    n = joints.shape[0]
    pts = np.empty((6, 3))
    have_prev = False
    p0 = p1 = p2 = p3 = 0.0  # the previous finite quaternion as computed (before flips)
    sign = 1.0
    for f in range(n):
        for j in range(6):
            jj = idx[j]
            d0 = joints[f, jj, 0] - b2k[f, 0, 3]
            d1 = joints[f, jj, 1] - b2k[f, 1, 3]
            d2 = joints[f, jj, 2] - b2k[f, 2, 3]
            for c in range(3):
                pts[j, c] = d0 * b2k[f, 0, c] + d1 * b2k[f, 1, c] + d2 * b2k[f, 2, c]
            if mirror:
                pts[j, 1] = -pts[j, 1]
        # TCP: midpoint of index and thumb tips; z = TCP - hand, y = z x (hand - wrist)
        t0 = 0.5 * (pts[4, 0] + pts[5, 0])
        t1 = 0.5 * (pts[4, 1] + pts[5, 1])
        t2 = 0.5 * (pts[4, 2] + pts[5, 2])
        z0, z1, z2 = _unit_eps(t0 - pts[3, 0], t1 - pts[3, 1], t2 - pts[3, 2], eps)
        c0, c1, c2 = _cross3(z0, z1, z2, pts[3, 0] - pts[2, 0], pts[3, 1] - pts[2, 1],
                            pts[3, 2] - pts[2, 2])  # fmt: skip
        y0, y1, y2 = _unit_eps(c0, c1, c2, eps)
        x0, x1, x2 = _cross3(y0, y1, y2, z0, z1, z2)
        m = tcp_out[f]
        m[0, 0], m[1, 0], m[2, 0] = x0, x1, x2
        m[0, 1], m[1, 1], m[2, 1] = y0, y1, y2
        m[0, 2], m[1, 2], m[2, 2] = z0, z1, z2
        m[0, 3], m[1, 3], m[2, 3] = t0, t1, t2
        m[3, 0] = m[3, 1] = m[3, 2] = 0.0
        m[3, 3] = 1.0
        finite = True
        for a in range(3):
            for b in range(4):
                if not np.isfinite(m[a, b]):
                    finite = False
        if not finite:
            for a in range(4):
                for b in range(4):
                    m[a, b] = np.nan
            for a in range(4):
                quat_out[f, a] = np.nan
        else:
            q0, q1, q2, q3 = _quaternion(m)
            if have_prev and q0 * p0 + q1 * p1 + q2 * p2 + q3 * p3 < 0:
                sign = -sign
            p0, p1, p2, p3 = q0, q1, q2, q3
            have_prev = True
            quat_out[f, 0] = q0 * sign
            quat_out[f, 1] = q1 * sign
            quat_out[f, 2] = q2 * sign
            quat_out[f, 3] = q3 * sign
        psi_out[f] = _arm_angle(pts, ref, min_sine, eps)


@_inline
def _quaternion(m: FloatArray) -> tuple[float, float, float, float]:
    """capture's ``quaternions_wxyz_from_matrices`` of the rotation in ``m`` (w >= 0)."""
    r00, r01, r02 = m[0, 0], m[0, 1], m[0, 2]
    r10, r11, r12 = m[1, 0], m[1, 1], m[1, 2]
    r20, r21, r22 = m[2, 0], m[2, 1], m[2, 2]
    trace = r00 + r11 + r22
    # the first largest of (trace, r00, r11, r22)
    branch, best = 0, trace
    if r00 > best:
        branch, best = 1, r00
    if r11 > best:
        branch, best = 2, r11
    if r22 > best:
        branch = 3
    if branch == 0:
        s = 2.0 * np.sqrt(1.0 + trace)
        q = (0.25 * s, (r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s)
    elif branch == 1:
        s = 2.0 * np.sqrt(1.0 + r00 - r11 - r22)
        q = ((r21 - r12) / s, 0.25 * s, (r10 + r01) / s, (r20 + r02) / s)
    elif branch == 2:
        s = 2.0 * np.sqrt(1.0 + r11 - r22 - r00)
        q = ((r02 - r20) / s, (r01 + r10) / s, 0.25 * s, (r21 + r12) / s)
    else:
        s = 2.0 * np.sqrt(1.0 + r22 - r00 - r11)
        q = ((r10 - r01) / s, (r02 + r20) / s, (r12 + r21) / s, 0.25 * s)
    if q[0] < 0:
        return -q[0], -q[1], -q[2], -q[3]
    return q


@_inline
def _arm_angle(pts: FloatArray, ref: FloatArray, min_sine: float, eps: float) -> float:
    """capture's ``arm_angle_rad`` of shoulder, elbow, wrist (rows 0–2 of ``pts``)."""
    w0, w1, w2 = _unit_eps(pts[2, 0] - pts[0, 0], pts[2, 1] - pts[0, 1], pts[2, 2] - pts[0, 2], eps)
    e0, e1, e2 = pts[1, 0] - pts[0, 0], pts[1, 1] - pts[0, 1], pts[1, 2] - pts[0, 2]
    dot = e0 * w0 + e1 * w1 + e2 * w2
    q0, q1, q2 = e0 - dot * w0, e1 - dot * w1, e2 - dot * w2
    r0, r1, r2 = _unit_eps(ref[0], ref[1], ref[2], eps)
    c0, c1, c2 = _cross3(r0, r1, r2, q0, q1, q2)
    psi = np.arctan2(w0 * c0 + w1 * c1 + w2 * c2, r0 * q0 + r1 * q1 + r2 * q2)
    sine = np.sqrt(q0 * q0 + q1 * q1 + q2 * q2) / np.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
    return psi if sine > min_sine else np.nan
