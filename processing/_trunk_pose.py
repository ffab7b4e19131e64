"""The body frame as the smoothed pose of the rigid trunk (``body_frame = "trunk_pose"``).

``"trunk_fit"`` smooths every trunk joint with one process noise (``process_noise_torso``,
the same for each coordinate in the ``kinect`` frame) and then fits the rigid trunk to the
smoothed joints. One number then trades the trunk's sway against its noise for all six
degrees of freedom of its pose, which differ: a seated subject sways in roll and pitch
but hardly turns or shifts. On the synthetic world (1.5 deg of roll and pitch sway at
0.2 Hz about SpineBase) that frame's rotation error, about its mean, is 0.28 deg RMS,
its roll and pitch parts lagging the sway and its yaw part noise a smaller process noise
would remove; the TCP inherits 2-3 mm from it.

Here the trunk's own samples are fitted first and its pose is smoothed:

1. **Blocks.** The Kinect samples of :data:`~armcap.processing.TRUNK_JOINTS` are averaged
   over blocks of ``block_s`` (the pipeline: three Kinect frames, 0.1 s), each weighted
   by the inverse of its variance (an Inferred joint weighs a ninth); samples the joints'
   smoother gated as outliers are left out. The trunk moves little in a block (the
   average attenuates a 1 Hz sway by 1.6 %), and the fit, the smoothing and the
   interpolation then cost a third.
2. **Fit.** The weighted Kabsch fit of the session's trunk template
   (:func:`~armcap.processing.trunk_template_m` of the smoothed joints) to each block.
3. **Coordinates.** The pose as six numbers: the rotation vector of ``R_ref^T R`` (rad)
   and the translation ``R_ref^T (o - o_ref)`` (m), both along the axes of the session's
   mean pose ``(R_ref, o_ref)`` (chordal mean): roll, pitch, yaw and the shifts of the
   subject. The rotations must stay within a half turn of the mean, which a subject the
   Kinect tracks facing it does.
4. **Smoothing, per coordinate.** Its measurement variance is that of white noise with
   the spread of its second differences (median absolute deviation), scaled per block
   by how much less weight than a whole trunk the block's fit had. Its process noise
   (white jerk, constant acceleration) is the most likely of
   :data:`PROCESS_NOISE_CANDIDATES` (the robust innovation likelihood of a causal
   filter, as :mod:`._process_noise` does for the trunk's joints), found by a search
   that halves its step (12 likelihoods), over at most 80 s of the session (8 windows of
   10 s, evenly spread). Then the Rauch–Tung–Striebel smoother in covariance
   form (:mod:`._noise_kernels`), and the model's quintic Hermite interpolant onto
   the output grid.

Measured (synthetic 20 s sessions, seeds 0-3, against ``"trunk_fit"``): rotation error
about its mean 0.12-0.18 deg against 0.26-0.29 in the default world, 0.25-0.30 against
0.49-0.53 with a 6 deg sway at 0.6 Hz, 0.18-0.23 against 0.36-0.45 with a 1.2x noisier
Kinect; the TCP, where the Leap sees the hand, 1.5-1.9 mm against 1.9-3.1, 2.4-2.6
against 3.7-4.6 and 2.0-2.8 against 2.7-5.0; the arm angle and the TCP's orientation
the same or better (``tests/processing/test_trunk_pose.py``). The process noises chosen
in the default world (seeds 0-3): roll 1e-3 and pitch 3e-4 rad²/s⁵, yaw and the shifts
3e-8 and below (the synthetic trunk sways about SpineBase and never turns); the real recordings
in ``tests/data/kinect-csv``: roll, pitch and yaw 1-100. On joints.csv, whose subject
turns 37 deg (3 deg per frame near the end), the frame stays within a median 0.53 deg
of each frame's own fit over the last 71 frames, where ``"trunk_fit"`` lags 1.52 deg.
Segmentation (``bench_segmentation.py``, seeds 0-95, the CLI's joint fit): median 7.5 ->
6.4 ms, p90 22.1 -> 19.5 ms, 20 boundaries beyond 50 ms before and after (worst 112 ->
114 ms). Cost: 5-6 ms of CPU per 10-minute session (``bench_processing.py``'s split, side
by side: the derived quantities 14 -> 19-20 ms, the whole 0.11-0.12 s).

The offline pipeline's default. The online processor cannot choose process noises over the
session and keeps ``"trunk_fit"``'s frame of its filtered joints for this setting.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.stats import chi2

from ._derived import TRUNK_JOINTS, _median_rows, fit_trunk_template

__all__ = ["PROCESS_NOISE_CANDIDATES", "TrunkPose", "smooth_trunk_pose"]

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
IntArray = npt.NDArray[np.int64]

#: Process noises compared per pose coordinate (white jerk: rad²/s⁵ for the rotation,
#: m²/s⁵ for the translation), half-decades from a pose that barely changes over minutes
#: to a trunk that leans and turns within a second.
PROCESS_NOISE_CANDIDATES: FloatArray = 10.0 ** np.arange(-12.0, 2.01, 0.5)

#: Fewest fitted blocks for the smoothing; fewer: no frame at all (the pipeline then
#: keeps ``"trunk_fit"``'s).
_MIN_BLOCKS = 10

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
    """

    body2kinect: FloatArray
    process_noise: FloatArray


def smooth_trunk_pose(
    grid_s: FloatArray,
    sample_s: FloatArray,
    joints_m: FloatArray,
    var_m2: FloatArray,
    template_m: FloatArray,
    valid: BoolArray,
    *,
    block_s: float,
    gate_probability: float,
    max_gap_s: float,
    gated: BoolArray | None = None,
    trunk: tuple[int, ...] = TRUNK_JOINTS,
) -> TrunkPose:
    """The body frame on a grid from the trunk's samples (module docstring).

    Parameters
    ----------
    grid_s : ndarray of shape (n,)
        Output times, seconds, increasing.
    sample_s : ndarray of shape (m,)
        The Kinect frames' times on the same axis, increasing.
    joints_m : ndarray of shape (m, J, 3)
        Their joints (``kinect`` frame); NaN where not measured.
    var_m2 : ndarray of shape (m, J)
        Per-coordinate variance of each sample; ``inf`` where not measured.
    template_m : ndarray of shape (6, 3)
        The trunk in the body frame (:func:`~armcap.processing.trunk_template_m`).
    valid : ndarray of shape (n,), bool
        The nodes that get a frame (e.g. where the smoothed trunk is known).
    block_s : float
        The samples are averaged over blocks this long before the fit (e.g. three Kinect
        frames; the trunk moves little in them).
    gate_probability : float
        Chi-square quantile (1 dof) at which the process noise's likelihood caps an
        innovation (the smoothing itself uses every block).
    max_gap_s : float
        Blocks further apart start the smoothing again.
    gated : ndarray of shape (m, J), bool, optional
        Samples to leave out (the joints' smoother's outliers).
    trunk : tuple of int
        The joints of the template's rows (default :data:`TRUNK_JOINTS`).
    """
    from . import _noise_kernels as noise_kern  # numba: imported on first use
    from . import _trunk_pose_kernels as kern

    grid = np.ascontiguousarray(grid_s, dtype=float)
    n = grid.size
    out = np.full((n, 4, 4), np.nan)
    out[:, 3] = [0.0, 0.0, 0.0, 1.0]
    nan6 = np.full(6, np.nan)
    t_b, z_b, w_b = _blocks(sample_s, joints_m, var_m2, gated, trunk, block_s)
    fitted = fit_trunk_template(z_b, w_b, template_m)
    ok = np.isfinite(fitted[:, 0, 0])
    if np.count_nonzero(ok) < _MIN_BLOCKS or not np.any(valid):
        return TrunkPose(out, nan6)
    t_s = np.ascontiguousarray(t_b[ok])
    total_w = w_b[ok].sum(axis=1)
    coords, rot_ref, o_ref = _pose_coordinates(fitted[ok])
    # per coordinate: the white-noise variance of a whole-trunk block, then per block
    r = (_MAD_TO_SD * _mad(np.diff(coords, 2, axis=0))) ** 2 / _SECOND_DIFFERENCE_GAIN
    r = np.maximum(r, 1e-18)
    block_var = r[None, :] * (np.median(total_w) / total_w)[:, None]  # (m, 6)

    gate = float(chi2.ppf(gate_probability, 1))
    rows, restart = _likelihood_windows(t_s.size)
    z_c = np.ascontiguousarray(coords.T)  # (6, m)
    v_c = np.ascontiguousarray(block_var.T)
    best = np.empty(6, np.int64)
    noise_kern.most_likely(
        np.ascontiguousarray(t_s[rows]),
        np.ascontiguousarray(z_c[:, rows]),
        np.ascontiguousarray(v_c[:, rows]),
        restart,
        PROCESS_NOISE_CANDIDATES,
        gate,
        float(max_gap_s),
        best,
    )
    if np.any(best < 0):  # no finite likelihood (cannot happen with _MIN_BLOCKS blocks)
        return TrunkPose(out, nan6)
    q = PROCESS_NOISE_CANDIDATES[best]
    states = np.empty((6, t_s.size, 3))
    first = np.empty(t_s.size, np.bool_)
    for c in range(6):
        noise_kern.smooth_series(t_s, z_c[c], v_c[c], q[c], float(max_gap_s), states[c], first)
    smooth = np.empty((6, n))
    # a block's time is its frames' mean: the first and last lie up to a block inside
    kern.interpolate(t_s, states, first, grid, float(max_gap_s + block_s), smooth)
    v = np.asarray(valid, bool) & np.all(np.isfinite(smooth), axis=0)
    kern.poses_from_coordinates(smooth, rot_ref, o_ref, v, out)
    return TrunkPose(out, q)


def _blocks(
    t_s: FloatArray,
    joints_m: FloatArray,
    var_m2: FloatArray,
    gated: BoolArray | None,
    trunk: tuple[int, ...],
    block_s: float,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Inverse-variance means of the trunk's samples over consecutive blocks of
    ``block_s``: times (b,), positions (b, 6, 3) (NaN where a joint has none) and weights
    (b, 6) (the sum of the samples' ``1 / var``); :func:`~._trunk_pose_kernels.block_means`."""
    from . import _trunk_pose_kernels as kern  # numba: imported on first use

    z = np.ascontiguousarray(joints_m, dtype=float)
    var = np.ascontiguousarray(var_m2, dtype=float)
    g = np.zeros(var.shape, np.bool_) if gated is None else np.ascontiguousarray(gated)
    m, k = var.shape[0], len(trunk)
    t_b, z_b, w_b = np.empty(m), np.empty((m, k, 3)), np.empty((m, k))
    t = np.ascontiguousarray(t_s, dtype=float)
    joints = np.asarray(trunk, np.int64)
    nb = kern.block_means(t, z, var, g, joints, float(block_s), t_b, z_b, w_b)
    return t_b[:nb], z_b[:nb], w_b[:nb]


#: The likelihood of a long session is taken over windows of this many blocks, evenly
#: spread, this many at most (80 s of 0.1 s blocks): the process noise is
#: one number per coordinate for the whole session, and more of it hardly changes it.
_WINDOW_BLOCKS = 100
_MAX_WINDOWS = 8


def _likelihood_windows(m: int) -> tuple[IntArray, BoolArray]:
    """The blocks (k,) the likelihood is taken over and where its filter starts (k,): all
    of a short series; for a long one, :data:`_MAX_WINDOWS` evenly spread windows of
    :data:`_WINDOW_BLOCKS`."""
    if m <= _WINDOW_BLOCKS * _MAX_WINDOWS:
        return np.arange(m), np.zeros(m, np.bool_)
    starts = np.linspace(0, m - _WINDOW_BLOCKS, _MAX_WINDOWS).astype(np.int64)
    rows = (starts[:, None] + np.arange(_WINDOW_BLOCKS)[None, :]).ravel()
    restart = np.zeros(rows.size, np.bool_)
    restart[::_WINDOW_BLOCKS] = True
    return rows, restart


def _pose_coordinates(poses: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Rotation vectors and shifts (m, 6) along the chordal mean pose's axes, and that
    pose's rotation (3, 3) and origin (3,)."""
    from . import _trunk_pose_kernels as kern  # numba: imported on first use

    u, _, vt = np.linalg.svd(poses[:, :3, :3].sum(axis=0))
    rot_ref = np.ascontiguousarray(u @ np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))]) @ vt)
    o_ref = np.ascontiguousarray(poses[:, :3, 3].mean(axis=0))
    coords = np.empty((poses.shape[0], 6))
    kern.pose_coordinates(np.ascontiguousarray(poses), rot_ref, o_ref, coords)
    return coords, rot_ref, o_ref


def _mad(x: FloatArray) -> FloatArray:
    """Median absolute deviation per column of a finite (k, c) array."""
    cols = np.ascontiguousarray(x.T)
    dev = np.abs(cols - _median_rows(cols.T)[:, None])
    return _median_rows(np.ascontiguousarray(dev.T))
