"""Frame geometry shared by the synthetic ground truth and processing (DESIGN.md "Frames").

All functions are vectorised over leading dimensions and return new arrays; NaN inputs
give NaN outputs. Rotations are 3×3 with orthonormal columns (the axes of the child
frame expressed in the parent frame).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = [
    "arm_angle_rad",
    "body_frames",
    "continuous_quaternions",
    "matrices_from_quaternions_wxyz",
    "quaternions_wxyz_from_matrices",
    "tcp_frames",
    "transform_points",
]

FloatArray = npt.NDArray[np.float64]


def _normalise(v: FloatArray, *, eps: float = 1e-9) -> FloatArray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        out: FloatArray = v / n
    out[(n < eps)[..., 0]] = np.nan
    return out


def _frames(origin: FloatArray, x: FloatArray, y: FloatArray, z: FloatArray) -> FloatArray:
    shape = origin.shape[:-1]
    out = np.zeros(shape + (4, 4))
    out[..., :3, 0] = x
    out[..., :3, 1] = y
    out[..., :3, 2] = z
    out[..., :3, 3] = origin
    out[..., 3, 3] = 1.0
    return out


def body_frames(
    spine_base_m: FloatArray,
    spine_mid_m: FloatArray,
    shoulder_left_m: FloatArray,
    shoulder_right_m: FloatArray,
) -> FloatArray:
    """The ``body`` frame from four skeleton joints.

    Origin SpineBase; z = SpineMid − SpineBase (up); x = z × (ShoulderRight −
    ShoulderLeft) (forward); y = z × x (left); all normalised.

    Parameters
    ----------
    spine_base_m, spine_mid_m, shoulder_left_m, shoulder_right_m : ndarray of shape (..., 3)
        Joint positions in any common frame F, metres.

    Returns
    -------
    body2f : ndarray of shape (..., 4, 4)
        Homogeneous transforms from the body frame to F; NaN where undefined.

    Examples
    --------
    >>> import numpy as np
    >>> T = body_frames(np.zeros(3), np.array([0, 0, 0.3]),
    ...                 np.array([0, 0.2, 0.5]), np.array([0, -0.2, 0.5]))
    >>> np.allclose(T[:3, :3], np.eye(3))
    True
    """
    z = _normalise(np.asarray(spine_mid_m, float) - spine_base_m)
    across = np.asarray(shoulder_right_m, float) - shoulder_left_m
    x = _normalise(np.cross(z, across))
    y = np.cross(z, x)
    return _frames(np.asarray(spine_base_m, float), x, y, z)


def tcp_frames(
    index_tip_m: FloatArray, thumb_tip_m: FloatArray, hand_m: FloatArray, wrist_m: FloatArray
) -> FloatArray:
    """The hand's tool centre point (TCP) frame.

    Position = midpoint of index tip and thumb tip; z = TCP − hand centre,
    y = z × (hand − wrist), x = y × z, all normalised (DESIGN.md; the thesis's
    "½(p_index − p_thumb) − p_hand" is a typo for the midpoint).

    Parameters
    ----------
    index_tip_m, thumb_tip_m, hand_m, wrist_m : ndarray of shape (..., 3)
        Points in a common frame F, metres.

    Returns
    -------
    tcp2f : ndarray of shape (..., 4, 4)
        NaN where the frame is undefined (coincident points, collinear hand).
    """
    tcp = 0.5 * (np.asarray(index_tip_m, float) + thumb_tip_m)
    z = _normalise(tcp - hand_m)
    y = _normalise(np.cross(z, np.asarray(hand_m, float) - wrist_m))
    x = np.cross(y, z)
    return _frames(tcp, x, y, z)


def arm_angle_rad(
    shoulder_m: FloatArray,
    elbow_m: FloatArray,
    wrist_m: FloatArray,
    reference: FloatArray,
    *,
    min_sine: float = 1e-3,
) -> FloatArray:
    """Arm (swivel) angle ψ = atan2(ŵᵀ(r̂ × p), r̂ᵀp), p = (I − ŵŵᵀ)e.

    Parameters
    ----------
    shoulder_m, elbow_m, wrist_m : ndarray of shape (..., 3)
        Joint positions in a common frame F, metres.
    reference : ndarray of shape (..., 3) or (3,)
        Reference axis r̂ in F: body z for the human convention, body y for YuMi.
    min_sine : float
        Below this sine of the elbow-to-wrist-axis angle the elbow lies on the
        shoulder–wrist line and ψ is undefined: NaN.

    Returns
    -------
    psi_rad : ndarray of shape (...)

    Examples
    --------
    Reaching forward along x with the elbow up (on the reference z) gives 0, with the
    elbow to the left (+y) −π/2:

    >>> import numpy as np
    >>> shoulder, wrist, up = np.zeros(3), np.array([0.5, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])
    >>> round(float(arm_angle_rad(shoulder, np.array([0.25, 0.0, 0.1]), wrist, up)), 6)
    0.0
    >>> round(float(arm_angle_rad(shoulder, np.array([0.25, 0.1, 0.0]), wrist, up)), 6)
    -1.570796
    """
    w = np.asarray(wrist_m, float) - shoulder_m
    w_hat = _normalise(w)
    e = np.asarray(elbow_m, float) - shoulder_m
    p = e - np.sum(e * w_hat, axis=-1, keepdims=True) * w_hat
    r = _normalise(np.broadcast_to(np.asarray(reference, float), p.shape).copy())
    psi = np.arctan2(np.sum(w_hat * np.cross(r, p), axis=-1), np.sum(r * p, axis=-1))
    e_norm = np.linalg.norm(e, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        sine = np.linalg.norm(p, axis=-1) / e_norm
    return np.where(sine > min_sine, psi, np.nan)


def transform_points(a2b: npt.ArrayLike, points_a: npt.ArrayLike) -> FloatArray:
    """Apply homogeneous transforms ``a2b`` (..., 4, 4) to points (..., 3)."""
    a2b = np.asarray(a2b, float)
    points_b: FloatArray = np.einsum("...ij,...j->...i", a2b[..., :3, :3], np.asarray(points_a))
    points_b += a2b[..., :3, 3]
    return points_b


def quaternions_wxyz_from_matrices(rotations: FloatArray) -> FloatArray:
    """Unit quaternions (w, x, y, z) of rotation matrices (..., 3, 3), w >= 0.

    Uses the numerically stable branch per element (Shepperd's method).
    """
    r = np.asarray(rotations, float)
    shape = r.shape[:-2]
    r = r.reshape(-1, 3, 3)
    q = np.empty((r.shape[0], 4))
    trace = r[:, 0, 0] + r[:, 1, 1] + r[:, 2, 2]
    diag = np.stack([trace, r[:, 0, 0], r[:, 1, 1], r[:, 2, 2]], axis=1)
    branch = np.argmax(np.nan_to_num(diag, nan=-np.inf), axis=1)
    for k in range(4):
        m = branch == k
        if not np.any(m):
            continue
        rk = r[m]
        if k == 0:
            s = 2.0 * np.sqrt(1.0 + trace[m])
            q[m] = np.stack(
                [
                    0.25 * s,
                    (rk[:, 2, 1] - rk[:, 1, 2]) / s,
                    (rk[:, 0, 2] - rk[:, 2, 0]) / s,
                    (rk[:, 1, 0] - rk[:, 0, 1]) / s,
                ],
                1,
            )
        else:
            i = k - 1
            j, m2 = (i + 1) % 3, (i + 2) % 3
            s = 2.0 * np.sqrt(1.0 + rk[:, i, i] - rk[:, j, j] - rk[:, m2, m2])
            qq = np.empty((rk.shape[0], 4))
            qq[:, 0] = (rk[:, m2, j] - rk[:, j, m2]) / s
            qq[:, 1 + i] = 0.25 * s
            qq[:, 1 + j] = (rk[:, j, i] + rk[:, i, j]) / s
            qq[:, 1 + m2] = (rk[:, m2, i] + rk[:, i, m2]) / s
            q[m] = qq
    q *= np.where(q[:, :1] < 0, -1.0, 1.0)
    return q.reshape(shape + (4,))


def matrices_from_quaternions_wxyz(quat_wxyz: FloatArray) -> FloatArray:
    """Rotation matrices (..., 3, 3) of quaternions (w, x, y, z) (normalised first)."""
    q = np.asarray(quat_wxyz, float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def continuous_quaternions(quat_wxyz: FloatArray) -> FloatArray:
    """Flip signs along axis 0 so consecutive quaternions have a non-negative dot product.

    NaN rows are skipped: the sign is kept continuous across gaps.
    """
    q = np.array(quat_wxyz, dtype=float, copy=True)
    valid = np.flatnonzero(np.all(np.isfinite(q), axis=-1))
    if valid.size < 2:
        return q
    qv = q[valid]
    dots = np.sum(qv[1:] * qv[:-1], axis=-1)
    flips = np.concatenate([[1.0], np.cumprod(np.where(dots < 0, -1.0, 1.0))])
    q[valid] = qv * flips[:, None]
    return q
