"""The body frame as the smoothed pose of the rigid trunk (``body_frame = "trunk_pose"``).

``"trunk_fit"`` smooths every trunk joint with one process noise (``process_noise_torso``,
the same for each coordinate in the ``kinect`` frame) and then fits the rigid trunk to the
smoothed joints. One number then trades the trunk's sway against its noise for all six
degrees of freedom of its pose, which differ: a seated subject sways in roll and pitch
but hardly turns or shifts. On the synthetic world (1.5 deg of roll and pitch sway at
0.2 Hz about SpineBase) that frame's rotation error, about its mean, is 0.28 deg RMS,
its roll and pitch parts lagging the sway and its yaw part noise a smaller process noise
would remove; the TCP inherits 2-3 mm from it.

Here each Kinect frame's own trunk samples are fitted first and the pose is smoothed:

1. **Fit.** The weighted Kabsch fit of the session's trunk template
   (:func:`~armcap.processing.trunk_template_m` of the smoothed joints) to each frame's
   samples of :data:`~armcap.processing.TRUNK_JOINTS`, each weighted by the inverse of its
   variance (an Inferred joint weighs a ninth); samples the joints' smoother gated as
   outliers are left out.
2. **Coordinates.** The pose as six numbers: the rotation vector of ``R_ref^T R`` (rad)
   and the translation ``R_ref^T (o - o_ref)`` (m), both along the axes of the session's
   mean pose ``(R_ref, o_ref)`` (chordal mean): roll, pitch, yaw and the shifts of the
   subject. The rotations must stay within a half turn of the mean, which a subject the
   Kinect tracks facing it does.
3. **Smoothing, per coordinate.** Its measurement variance is that of white noise with
   the spread of its second differences (median absolute deviation), scaled per frame by
   how much less weight than a whole trunk the frame's fit had; its process noise (white
   jerk, constant acceleration) is the most likely of half-decade candidates
   (:data:`PROCESS_NOISE_CANDIDATES`; the robust innovation likelihood of
   :mod:`._noise_kernels`); then the banded smoother puts it on the output grid, gating
   outliers at ``gate_probability``.

The offline pipeline's default. The online processor cannot choose process noises over the
session and keeps ``"trunk_fit"``'s frame of its filtered joints for this setting.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

from ._derived import fit_trunk_template
from ._kalman import Measurements, smooth_banded

__all__ = ["PROCESS_NOISE_CANDIDATES", "TrunkPose", "smooth_trunk_pose"]

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

#: Process noises compared per pose coordinate (white jerk: rad²/s⁵ for the rotation,
#: m²/s⁵ for the translation), half-decades from a pose that barely changes over minutes
#: to a trunk that leans and turns within a second.
PROCESS_NOISE_CANDIDATES: FloatArray = 10.0 ** np.arange(-12.0, 2.01, 0.5)

#: Largest ratio of the dynamics' information over one grid step, ``20 / (q dt⁵)`` (the
#: position term of the constant-acceleration model's inverse process covariance), to a
#: whole-trunk frame's measurement information ``1 / r`` that a process-noise candidate
#: may have: the banded Cholesky failed at 5e15 and 5e17 (the synthetic world's shifts
#: and yaw at 1e-12) and solved at 5e13.
_MAX_STIFFNESS = 1e14

#: Fewest fitted frames for the smoothing; fewer: no frame at all.
_MIN_FRAMES = 10

#: 1.4826 * MAD estimates a Gaussian's standard deviation; the second difference of white
#: noise of variance r has variance 6 r.
_MAD_TO_SD = 1.4826
_SECOND_DIFFERENCE_GAIN = 6.0


@dataclass(frozen=True, slots=True)
class TrunkPose:
    """Output of :func:`smooth_trunk_pose`.

    Attributes
    ----------
    body2kinect : ndarray of shape (n, 4, 4)
        The smoothed body frame on the grid; NaN in the top three rows at the nodes that
        were not ``valid``.
    process_noise : ndarray of shape (6,)
        The chosen process noise of roll, pitch, yaw (rad²/s⁵) and the three shifts
        (m²/s⁵), along the mean pose's axes; NaN without a fit.
    sigma : ndarray of shape (6,)
        The measurement noise of each coordinate for a frame that sees the whole trunk
        (rad, m).
    """

    body2kinect: FloatArray
    process_noise: FloatArray
    sigma: FloatArray


def smooth_trunk_pose(
    grid_s: FloatArray,
    sample_s: FloatArray,
    trunk_m: FloatArray,
    var_m2: FloatArray,
    template_m: FloatArray,
    valid: BoolArray,
    *,
    gate_probability: float,
    max_gap_s: float,
    edge_tol_s: float = 0.0,
) -> TrunkPose:
    """The body frame on a grid from the trunk's samples (module docstring).

    Parameters
    ----------
    grid_s : ndarray of shape (n,)
        Output times, seconds, strictly increasing.
    sample_s : ndarray of shape (m,)
        The Kinect frames' times on the same axis, increasing.
    trunk_m : ndarray of shape (m, 6, 3)
        Their samples of :data:`~armcap.processing.TRUNK_JOINTS` (``kinect`` frame); NaN
        where not measured or gated.
    var_m2 : ndarray of shape (m, 6)
        Per-coordinate variance of each sample; ``inf`` where not measured.
    template_m : ndarray of shape (6, 3)
        The trunk in the body frame (:func:`~armcap.processing.trunk_template_m`).
    valid : ndarray of shape (n,), bool
        The nodes that get a frame (e.g. where the smoothed trunk is known); the smoothing
        does not link across the others.
    gate_probability : float
        Chi-square quantile (1 dof) beyond which a coordinate's sample is an outlier.
    max_gap_s : float
        Samples further apart restart the likelihood's filter.
    edge_tol_s : float
        Samples this far outside the grid still count (placed on its end nodes).
    """
    grid = np.asarray(grid_s, float)
    n = grid.size
    out = np.full((n, 4, 4), np.nan)
    out[:, 3] = [0.0, 0.0, 0.0, 1.0]
    nan6 = np.full(6, np.nan)
    z = np.asarray(trunk_m, float)
    var = np.where(np.all(np.isfinite(z), axis=-1), np.asarray(var_m2, float), np.inf)
    w = np.where(np.isfinite(var) & (var > 0), 1.0 / np.where(var > 0, var, 1.0), 0.0)
    z = np.where((w > 0)[..., None], z, np.nan)
    fitted = fit_trunk_template(z, w, np.asarray(template_m, float))
    ok = np.all(np.isfinite(fitted[:, :3]), axis=(1, 2))
    if np.count_nonzero(ok) < _MIN_FRAMES or not np.any(valid):
        return TrunkPose(out, nan6, nan6)
    t_s = np.asarray(sample_s, float)[ok]
    poses = fitted[ok]
    total_w = w[ok].sum(axis=1)

    coords, rot_ref, o_ref = _pose_coordinates(poses)
    # per coordinate: the white-noise variance of a whole-trunk frame, then per frame
    r = (_MAD_TO_SD * _mad(np.diff(coords, 2, axis=0))) ** 2 / _SECOND_DIFFERENCE_GAIN
    r = np.maximum(r, 1e-18)
    frame_var = r[None, :] * (np.median(total_w) / total_w)[:, None]  # (m, 6)

    # the (c, c, c) trick: the 3-D kernels score and smooth one coordinate repeated thrice
    # (identical recursions), a squared innovation then three times the scalar one
    gate_1 = float(chi2.ppf(gate_probability, 1))
    z3 = np.repeat(coords[:, :, None], 3, axis=2)
    # the banded solve's information matrix grows ill-conditioned as the process noise
    # falls: per coordinate, only candidates whose dynamics' stiffness over a grid step
    # stays within _MAX_STIFFNESS of the measurements' information
    dt = float(np.median(np.diff(grid))) if n > 1 else 1.0
    q_min = 20.0 * r / (_MAX_STIFFNESS * dt**5)
    q = _most_likely_process_noise(
        t_s, z3, frame_var, q_min, gate=3.0 * gate_1, max_gap_s=max_gap_s
    )
    links = np.repeat((valid[:-1] & valid[1:])[None], 6, axis=0)
    res = smooth_banded(
        grid,
        [Measurements(t_s, z3, frame_var, np.arange(6))],
        n_points=6,
        model="constant_acceleration",
        process_noise=q,
        gate_probability=float(chi2.cdf(3.0 * gate_1, 3)),
        edge_tol_s=edge_tol_s,
        links=links,
    )
    smooth = res.x[:, :, 0, 0]  # (n, 6)
    v = np.asarray(valid, bool) & np.all(np.isfinite(smooth), axis=1)
    out[v, :3, :3] = rot_ref @ Rotation.from_rotvec(smooth[v, :3]).as_matrix()
    out[v, :3, 3] = o_ref + smooth[v, 3:] @ rot_ref.T
    return TrunkPose(out, q, np.sqrt(r))


def _pose_coordinates(poses: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Rotation vectors and shifts (m, 6) along the chordal mean pose's axes, and that
    pose's rotation (3, 3) and origin (3,)."""
    u, _, vt = np.linalg.svd(poses[:, :3, :3].sum(axis=0))
    rot_ref = u @ np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))]) @ vt
    o_ref = poses[:, :3, 3].mean(axis=0)
    rel = np.einsum("ji,njk->nik", rot_ref, poses[:, :3, :3])
    coords = np.empty((poses.shape[0], 6))
    coords[:, :3] = Rotation.from_matrix(rel).as_rotvec()
    coords[:, 3:] = (poses[:, :3, 3] - o_ref) @ rot_ref
    return coords, rot_ref, o_ref


def _mad(x: FloatArray) -> FloatArray:
    """Median absolute deviation per column."""
    return np.asarray(np.median(np.abs(x - np.median(x, axis=0)), axis=0), float)


def _most_likely_process_noise(
    t_s: FloatArray,
    z3: FloatArray,
    var: FloatArray,
    q_min: FloatArray,
    *,
    gate: float,
    max_gap_s: float,
) -> FloatArray:
    """Per coordinate (column of ``z3``), the most likely of the candidates from its
    ``q_min`` up (``q_min`` itself where every candidate is below it)."""
    from . import _noise_kernels as kern  # numba: imported on first use

    best = np.empty(z3.shape[1])
    t = np.ascontiguousarray(t_s, dtype=float)
    for c in range(z3.shape[1]):
        cand = PROCESS_NOISE_CANDIDATES[q_min[c] <= PROCESS_NOISE_CANDIDATES]
        if cand.size == 0:
            best[c] = q_min[c]
            continue
        cand = np.ascontiguousarray(cand)
        ll = np.empty(cand.size)
        kern.robust_log_likelihood(
            t,
            np.ascontiguousarray(z3[:, c : c + 1]),
            np.ascontiguousarray(var[:, c : c + 1]),
            cand,
            gate,
            max_gap_s,
            ll,
        )
        best[c] = cand[int(np.argmax(ll))]
    return best
