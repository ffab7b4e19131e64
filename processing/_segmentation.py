"""Point-to-point (rest-to-rest) motion segmentation from the TCP speed.

Four steps, all over whole-session arrays, and the boundaries' standard errors:

1. **Speed.** The positions are put on a uniform grid at the median frame period (gaps up
   to ``segment_max_gap_s`` interpolated, longer ones left NaN) and differentiated with a
   Gaussian derivative filter of standard deviation ``segment_smoothing_s``. Given the
   TCP's orientation where it is precise (``turn_quat_wxyz``; the CLI: where the Leap saw
   the hand), the speed that its turn gives a point ``segment_turn_lever_m`` from it
   counts too, where larger: a turn on the spot is a reach.
2. **Detection.** Hysteresis: a motion starts where the speed rises above
   ``segment_start_speed_m_s`` and runs, backwards and forwards, until it falls below
   ``segment_stop_speed_m_s``. Motions with less than ``segment_min_pause_s`` between
   them are merged. A run is then split into rest-to-rest motions at its speed peaks
   that stand alone (the speed falls below ``segment_split_ratio`` of the peak on both
   sides before exceeding it); a motion ends at the speed minimum before a peak that
   does not, and what lies between two motions belongs to neither (centimetre tracking
   errors in a pause look like a small movement that never comes to rest, and used to
   join two reaches into one), while what lies between a motion and rest belongs to
   the motion (a reach whose speed has two peaks). Given each frame's noise ``σ``, each
   motion is then cut to the part around its speed peak that stands highest above the
   noise floor (``segment_noise_floor_sigmas`` ``σ`` per second, at least 3 times), out
   to where the speed falls to the floor: the resting TCP that only the Kinect saw moves
   at 0.03 m/s (median), above the thresholds, and used to carry a motion on through the
   pause. Given the smoother too, a frame between less noisy ones has its ``σ`` lowered
   there by the share of its smoothed velocity's noise that they take away. After the
   refinement, motions whose fit does not overlap their run (it found a neighbour's
   motion), shorter than ``segment_min_duration_s``, whose TCP (or, with
   ``turn_quat_wxyz``, its axes) travels less than ``segment_min_distance_m``, or (given
   each frame's noise ``sigma_m``) less than ``segment_min_distance_sigmas`` times the
   median noise of their frames, are dropped, and so are motions with less than
   ``segment_min_pause_s`` of data before or after their fitted start and end; the others'
   boundaries are then clipped again, a dropped neighbour bounding them by its fitted extent
   instead of its run's (its frames still bound their fit windows), and not at all where its
   own fit found the same motion (the two overlap by more than half of the longer: it is a
   split-off part of it) or where the boundary has a smaller standard error than its fit's
   facing one (seed 362: an Inferred hand's swing in a pause held a reach's start 233 ms
   late). A gap of the TCP (NaN speed) ends a run; a motion that starts or
   ends inside one keeps its fitted boundary there (up to the neighbouring run) and takes
   its rest position from the data on the gap's far side. The noise test is what keeps the
   occluded Kinect hand's centimetre swings in a pause the Leap did not see (the smoothed
   TCP moves there and back at up to 0.3 m/s) from counting as motions. A motion it would
   drop is kept when the elbow (``elbow_index``) moved at least ``segment_min_elbow_sigmas``
   times its own noise: the hand's swings leave the elbow in place, a reach that only the
   Kinect saw moves it.
3. **Refinement.** A threshold crossing lags the true onset (a rest-to-rest motion leaves
   rest with zero velocity and acceleration, so its speed grows like ``(t - t0)²``). The
   first guess of each boundary is where a minimum-jerk motion with the detected peak
   speed and the speeds at the detected start and end would start and end (a 37 mm reach
   in 1.9 s reaches the stop speed 0.38 s after its onset). Each motion's fit window
   reaches up to its neighbours' first guesses (the true TCP of seed 290: a next reach's
   slow onset in the window held a slow reach's end 378 ms late). Each
   motion's start and end are re-estimated together as the ``(t0, t1)`` whose model
   "at rest, then ``p = g(m((t - t0) / (t1 - t0)))``, then at rest" best explains the
   *raw* positions around it; ``m`` is the minimum-jerk profile and ``g`` a quartic
   polynomial path solved for by least squares (a joint-space minimum-jerk reach is
   exactly of this form, its Cartesian path curved).

   Timing and path trade off: a path that barely moves at first (``g'(0) ≈ 0``) with an
   earlier start explains the flat first ~100 ms of a reach (where the hand moves less
   than a millimetre) as well as the true start does, so millimetre-level errors that
   drift slowly (those of a processed TCP) pulled the boundaries by up to 300 ms. The
   fit therefore carries a prior on the path's bend, ``∫|g''(m)|² dm`` against
   ``(segment_bend_prior · path length)²``, weighed by the positions' noise measured in
   the pauses (``segment_noise_correlation_s`` of frames counting as one sample): no
   effect on noise-free data, a near-straight path on noisy data. With
   ``segment_path_prior = "bend_change"`` the prior is on the change of the bend instead,
   ``∫|g'''(m)|² dm`` against ``(segment_bend_change_prior · path length)²``: an evenly
   bent path is free, which is far better on white noise and worse on the slow errors of
   a processed TCP (measured below). The fit is robust:
   three passes of iteratively reweighted least squares with Huber weights (threshold
   2.5 standard deviations of the pauses' noise, at least 1 mm), so that frames with
   centimetre errors weigh little.

   The noise of a processed TCP is not uniform: ~3 mm where the Leap saw the hand,
   ~13 mm RMS (up to 6 cm, often a slow bias of the Inferred Kinect hand) where only the
   Kinect did. Given each frame's noise ``sigma_m`` (:func:`tcp_sigma_m` derives it from
   the ``/fused/joints`` Leap flags and the smoother's measurement noises), a frame
   weighs ``(σ_ref / σ)²`` and its Huber threshold grows by ``σ / σ_ref`` (``σ_ref`` the
   median; the pauses' noise is measured on frames at or below it). Kinect-only frames in
   a pause then no longer drag the boundary of a reach whose frames the Leap saw.

   **Several arm points jointly** (``extra_positions_m``). A rest-to-rest motion of the
   arm starts and ends at the same instant for every point of it, and a joint-space
   reach whose hand moves 2 cm can move the elbow or wrist far more at its ends. The
   refinement then fits one ``(t0, t1)`` to the TCP and the extra points (the fused
   elbow, wrist and hand in the body frame, :func:`arm_points_in_body`, not HandTip and
   Thumb, of which the TCP is made; and the TCP's orientation as the tips of its three
   axes, :func:`tcp_axis_points_m`, which turn with the same timing), each with its own
   path ``g`` and bend prior, its own noise measured in the pauses (its weight the
   TCP's pause variance over its own, its Huber threshold from its own) and its own
   per-frame ``sigma`` (for the elbow, wrist and hand the smoother's own measurement
   noise of that joint, Kinect alone or fused with the Leap: the elbow, which the Leap
   only estimates, stays ~5 mm off where only the Kinect saw the arm while hand and wrist
   go centimetres off, and keeps its weight there). The points' errors are treated as
   independent.

4. **Joint-space refinement** (``arm_joints``, :func:`~armcap.processing.arm_joint_angles`;
   ``segment_joint_refinement``). The paths of step 3 are free per point; the arm they
   belong to is not. The thesis's arm model moves from rest to rest with all seven joints
   on one minimum-jerk profile, ``q(t) = a + b m(s)``: 14 numbers for the whole arm
   against step 3's 5 coefficients per coordinate of every point. Given each frame's
   least-squares joint angles and their information matrix ``Iₖ = JᵀWJ`` (the inverse
   covariance under the points' noise), the start and end are searched again from step 3's,
   with ``a`` and ``b`` solved for by generalised least squares at every ``(t0, t1)``
   (cost ``Σ rₖᵀ Iₖ rₖ``). The result replaces step 3's only where the model describes the
   motion: its reduced chi-square (the cost over the angles' noise measured in the pauses,
   ``Σ rᵀ I r / (7 (n - 1))`` about each pause's mean, and over ``7 n - 14``) at most
   ``segment_joint_max_chi2`` and both standard errors at most ``segment_joint_max_sigma_s``
   (NaN fails). The synthetic subject moves
   exactly so, which makes the synthetic gain an upper bound: a real arm's joints follow
   one profile only approximately (the real Kinect waves of the test data: reduced
   chi-square 17-64 for ``joints.csv``, none of its 5 motions refined (3.9-59 and 3 of
   them with its 17-38 % Inferred samples weighed as Tracked, whose noise then set the
   pauses' too); 260-920 for ``Ges01_wavehand.csv``, none).

   **Chained** (``segment_chain_min_sigma_s``, 10 ms). One motion's fit sees only the
   rest inside its own window, which ends at its neighbours: a 0.42 s pause leaves it a
   quarter of a second of rest to anchor a boundary on, 25 mm Kinect noise and all (seed
   304's reach 7 start, 55 ms off). The arm's whole motion is one posture in each pause,
   ``q(t) = a + Σⱼ bⱼ m((t - t0ⱼ) / (t1ⱼ - t0ⱼ))``, so a joint-space boundary whose
   standard error is above the limit is fitted again with its neighbouring joint-space
   motions' reaches in the model (at their own boundaries, their ``bⱼ`` solved for), over
   a window that takes in the whole pauses and the neighbours (up to 2.5 s beyond the
   motion); twice, the second pass from the first's boundaries. A neighbour fitted to the
   points is not put in the model (its joint-space reach did not describe it: seed 130's
   first reach, 116 and 218 ms off, pulled its neighbour's start from 32 to 58 ms off) but
   bounds the window. The refit stands where its chi-square and standard errors pass
   step 4's limits and it stays between its neighbours; a boundary's standard error stays
   the single fit's where that is larger (the refit's own does not hold the neighbours'
   uncertainty).

5. **Standard errors.** Each refined start and end gets one
   (``MotionSegment.start_sigma_s``, ``end_sigma_s``): the covariance of ``(t0, t1)`` is
   ``2σ²H⁻¹``, with ``H`` the Hessian of the fit's final cost (central differences; the path
   solved for at every ``(t0, t1)``, so this is the profile likelihood's curvature, the bend
   prior included) and ``σ²`` the TCP's pause noise per coordinate times the frames that
   count as one sample (``segment_noise_correlation_s``); after the joint-space refinement,
   the same of its cost with the angles' pause noise and
   ``segment_joint_noise_correlation_s``, both scaled by the root of the fit's reduced
   chi-square where it is above 1 (the fit is worse than the pauses' noise explains: the
   in-motion errors are larger, or the model is off; Birge's ratio). Measured on seeds 0-95
   (2496 boundaries, the CLI's fit) before that scaling: median 5.1 ms; the errors over
   their standard errors have median |z| 0.64 (0.67 a normal's), |z| > 2 for 3.9 % (4.6) and
   |z| > 3 for 0.68 % (0.27): right in the bulk, heavier tails, most of all where only the
   Kinect saw the hand (133 boundaries: median |z| 0.75, |z| > 3 for 2.3 %, against 0.63 and
   0.59 % where the Leap did; the Kinect hand's errors are slow biases). With it: median 5.8
   ms; |z| median 0.56, > 2 1.8 %, > 3 0.12 % (Kinect-only 0.61 and 0 %): conservative in
   the bulk, the tails within a normal's. The model's own error is not in it (noise-free
   data: 0). A boundary that a neighbour moved off its fit has that move added in quadrature
   (8 of 7510 on seeds 0-287 when it came: seed 241's reach 5 end, 73 ms early, ±29 ms
   before, ±100 with it; with the two rules above, 2 of the 10028 of seeds 0-383 move by
   more than 10 ms, seeds 48's and 102's, by 80 and 85 ms, both 40 ms off after the move).

Assumptions: the arm comes to rest (speed below ``segment_stop_speed_m_s``) between
motions; each motion's speed is a single bell, or a bell with shoulders, whose flanks
fall to near zero; its timing is close to minimum jerk (the refinement's model; a real
reach that is not, e.g. with a long deceleration tail, gets boundaries where the model
fits best, which can be a few tens of milliseconds inside the last millimetre of
motion); for step 4, that the joints of the arm model move together (checked per motion
by its chi-square). Nothing here knows the synthetic world's reach durations or
distances; step 4 shares its arm model (the thesis's, which the IOC fits too) with it.

Measured (``tests/benchmarks/bench_segmentation.py``, synthetic 30 s sessions, seeds 0-95:
1248 reaches, 2496 boundaries; that file's docstring keeps how the method was chosen and
everything that was tried). Now, with step 4b: seeds 0-95 / 96-191 / 192-287 / 288-383,
2 / 4 / 6 / 4 boundaries beyond 50 ms (3 / 7 / 8 / 5 before it), none missed or extra,
medians 3.1-3.2 ms, worst 107 / 218 / 160 / 142 ms, 13 of the 16 among the 570 boundaries
that only the Kinect saw; 10-minute seeds 0-7 / 8-15: 16 / 5 (19 / 10). The 50 ms target
is not met. Before step 4b: on the true TCP every reach and nothing else, worst boundary
6.3 ms; on the processed session, fitted as ``armcap dataset segment`` does (steps 1-4),
every reach and nothing else, median 3.1 ms, p90 10.6 ms, but 3 boundaries beyond 50 ms
(worst 138 ms: the end of a session's first reach, whose start, 68 ms off, only the
Kinect saw; one fit holds both ends, through ``a`` and ``b``): the 50 ms
target is not met on processed data. Without step 4: median 6.4 ms, p90 19.5 ms, 17
beyond 50 ms. Of the 3, 2 are among the 133 boundaries that only the Kinect saw (1-5 cm
hand errors, often slow biases), 1 among the 2363 the Leap saw. Those seeds chose the
method; seeds 96-191 give none missed or extra and 7 boundaries beyond 50 ms (33 without
step 4), median 3.2 ms, all 7 among their 185 Kinect-only boundaries, 52-203 ms off with
standard errors of 18-96 ms; seeds 192-287, 9 (none missed or extra). Six changes of
2026-12-13 got there, the last two after 192-287 had been run once (10 beyond 50 ms
then; 9 with the method before the turns): the turns (seed 102's reach, a 45-degree
turn that moves the TCP 1.1 cm, was missed), the overlap of a fit with its run, the
dropped run that found the same motion (seed 242), and before those the Kinect samples that were not
Tracked weigh as the smoother weighs them (:func:`tcp_sigma_m`; before, seeds 0-95: 6
beyond 50 ms; 96-191: 24 and 3 missed), boundaries next to a gap of the TCP may lie in it
(96-191: 22 and 2 before), a dropped run bounds its neighbours' boundaries by its fitted
extent (96-191: 18 before; 0-95: 5), and the speed's noise floor cuts a motion that the
Kinect-only pause's noise carried on (96-191: 16 before; 9 and 1 missed after it).
Then (2026-12-13, all five sets seen before) the floor's ``σ`` lowered where less noisy
frames steady the smoother (``smoother``): seed 237's reach end, 0.73 s early in a Leap
dropout, is 14 ms off; 0-95 / 96-191 / 192-287 stay at 3 / 7 / 9 beyond 50 ms, the
10-minute seeds 0-7 20 (18) and 8-15 9 (11).
What the data allow (``tests/benchmarks/bench_segmentation_bound.py``, the Cramér-Rao
bound from both sensors' raw samples under the generator's noise): a median standard
deviation of about 1.2 ms per boundary, 2.5 ms where only the Kinect saw the hand, and
3.7 boundaries beyond 50 ms expected on seeds 96-191 at the bound (0.1 on seeds 0-95), all
Kinect-only, against 7 (3) measured: the fit's median error is 2.6 times the bound's
median.
``segment_path_prior = "bend_change"`` removes step 3's floor on white noise (the true
TCP plus 1 mm RMS: 1 beyond 50 ms against 47) but is worse on processed sessions (90
against 20), whose errors are partly slow.

References
----------
Flash, T. and Hogan, N. (1985). The coordination of arm movements: an experimentally
confirmed mathematical model. J. Neurosci. 5(7), 1688-1703 (rest-to-rest motions start
and end with zero velocity and acceleration).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.ndimage import gaussian_filter1d

from ..capture import KINECT_N_JOINTS, KinectJoint, matrices_from_quaternions_wxyz
from ..configs import DatasetConfig, ProcessingConfig
from ._arm_joints import ArmJointAngles, checked_joints_and_frames
from ._errors import ProcessingError
from ._fusion import FUSED_POINTS, LEAP_POINT_SIGMA_FACTOR, kinect_sigma_m
from ._kalman import smoothed_covariances
from ._pipeline import JointFlag

__all__ = [
    "ARM_POINT_JOINTS",
    "MotionSegment",
    "arm_points_in_body",
    "boundary_leap_fractions",
    "segment_motions",
    "tcp_axis_points_m",
    "tcp_leap_seen",
    "tcp_sigma_m",
    "tcp_speed_m_s",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


@dataclass(frozen=True, slots=True)
class MotionSegment:
    """One rest-to-rest motion.

    Attributes
    ----------
    index : int
        0, 1, ... in time order.
    start_ns, end_ns : int
        Refined start and end, on the time base of the input ``times_ns``.
    peak_speed_m_s : float
        Largest smoothed speed inside the motion that the detection saw: the TCP's, or
        where larger its turn's (``segment_motions``' ``turn_quat_wxyz``).
    distance_m : float
        Straight-line TCP displacement from start to end.
    start_sigma_s, end_sigma_s : float
        Standard errors of ``start_ns`` and ``end_ns`` (seconds) from the refinement's
        fit (the noise's part, the joint-space fit's scaled by the root of its reduced
        chi-square where above 1; step 5 of the module docstring), with the move in
        quadrature where a neighbour moved the boundary off its fit; NaN where it was not
        refined.
    joint_space : bool
        Whether the boundaries (and standard errors) are the joint-space refinement's
        (step 4); False: the fit to the points'.
    """

    index: int
    start_ns: int
    end_ns: int
    peak_speed_m_s: float
    distance_m: float
    start_sigma_s: float = float("nan")
    end_sigma_s: float = float("nan")
    joint_space: bool = False

    @property
    def duration_s(self) -> float:
        """``(end_ns - start_ns) / 1e9``."""
        return (self.end_ns - self.start_ns) / 1e9


def _check_inputs(times_ns: IntArray, positions_m: FloatArray) -> tuple[IntArray, FloatArray]:
    times = np.asarray(times_ns)
    positions = np.asarray(positions_m, dtype=np.float64)
    if times.ndim != 1 or not np.issubdtype(times.dtype, np.integer):
        raise ProcessingError(
            f"times_ns: expected a 1-D int array, got {times.dtype} {times.shape}"
        )
    if positions.shape != (times.size, 3):
        raise ProcessingError(
            f"tcp_position_m: expected shape ({times.size}, 3), got {positions.shape}"
        )
    if times.size > 1 and np.any(np.diff(times) <= 0):
        i = int(np.flatnonzero(np.diff(times) <= 0)[0]) + 1
        raise ProcessingError(f"times_ns: not strictly increasing at frame {i}")
    return times.astype(np.int64), positions


def _uniform_grid(
    times_ns: IntArray, positions_m: FloatArray, max_gap_s: float
) -> tuple[IntArray, FloatArray, float]:
    """Positions on a uniform grid at the median period; NaN across long gaps."""
    valid = np.all(np.isfinite(positions_m), axis=1)
    t_valid = times_ns[valid]
    p_valid = positions_m[valid]
    dt_ns = float(np.median(np.diff(times_ns)))
    n_grid = int(np.floor((times_ns[-1] - times_ns[0]) / dt_ns)) + 1
    grid = times_ns[0] + np.round(np.arange(n_grid) * dt_ns).astype(np.int64)
    out = np.full((n_grid, 3), np.nan)
    if t_valid.size < 2:
        return grid, out, dt_ns / 1e9
    rel_grid = (grid - times_ns[0]).astype(np.float64)
    rel_valid = (t_valid - times_ns[0]).astype(np.float64)
    for axis in range(3):
        out[:, axis] = np.interp(rel_grid, rel_valid, p_valid[:, axis], left=np.nan, right=np.nan)
    # Blank grid points inside gaps longer than max_gap_s between valid samples.
    k = np.searchsorted(t_valid, grid, side="right")
    inside = (k > 0) & (k < t_valid.size)
    before = t_valid[np.clip(k - 1, 0, t_valid.size - 1)]
    after = t_valid[np.clip(k, 0, t_valid.size - 1)]
    long_gap = inside & ((after - before) > max_gap_s * 1e9)
    out[long_gap] = np.nan
    return grid, out, dt_ns / 1e9


def tcp_speed_m_s(
    times_ns: IntArray, tcp_position_m: FloatArray, *, smoothing_s: float, max_gap_s: float
) -> tuple[IntArray, FloatArray]:
    """Smoothed TCP speed on a uniform grid.

    Parameters
    ----------
    times_ns : ndarray of shape (n,), int
        Strictly increasing frame times.
    tcp_position_m : ndarray of shape (n, 3)
        TCP positions (any fixed frame, metres); NaN rows are missing frames.
    smoothing_s : float
        Standard deviation of the Gaussian derivative filter (0: central differences).
    max_gap_s : float
        Longer gaps give NaN speeds.

    Returns
    -------
    grid_ns : ndarray of shape (m,), int64
        Uniform grid from ``times_ns[0]`` at the median frame period.
    speed_m_s : ndarray of shape (m,)
        NaN inside long gaps and near them.
    """
    times, positions = _check_inputs(times_ns, tcp_position_m)
    if times.size < 3:
        return times, np.full(times.size, np.nan)
    grid, pos, dt_s = _uniform_grid(times, positions, max_gap_s)
    missing = ~np.all(np.isfinite(pos), axis=1)
    filled = pos.copy()
    if missing.all():
        return grid, np.full(grid.size, np.nan)
    # Hold edges across NaN runs only to keep the filter finite; those speeds are blanked.
    idx = np.where(~missing, np.arange(grid.size), 0)
    np.maximum.accumulate(idx, out=idx)
    first = int(np.flatnonzero(~missing)[0])
    idx[:first] = first
    filled = pos[idx]
    sigma = smoothing_s / dt_s
    if sigma > 0.3:
        vel = gaussian_filter1d(filled, sigma, axis=0, order=1, mode="nearest") / dt_s
        reach = int(np.ceil(2 * sigma))
    else:
        vel = np.gradient(filled, dt_s, axis=0)
        reach = 1
    speed = np.linalg.norm(vel, axis=1)
    if missing.any():
        near = np.convolve(missing.astype(float), np.ones(2 * reach + 1), mode="same") > 0
        speed[near] = np.nan
    return grid, speed


def tcp_sigma_m(
    joint_flags: npt.NDArray[np.uint8],
    *,
    arm: str,
    config: ProcessingConfig,
    confidence: FloatArray | None = None,
) -> FloatArray:
    """Per-frame noise of a processed TCP, from which sensor measured the hand and how.

    Parameters
    ----------
    joint_flags : ndarray of shape (n, 25), uint8
        ``/fused/joints`` flags (:class:`~armcap.processing.JointFlag`; bit ``LEAP``: the
        Leap contributed to that joint in that frame).
    arm : {"right", "left"}
        The arm whose HandTip and Thumb define the TCP.
    config : ProcessingConfig
        ``leap_sigma_m`` where the Leap contributed to both HandTip and Thumb, else
        ``kinect_sigma_hand_m`` (the measurement noise the smoother assumes), times
        ``kinect_inferred_factor`` where ``confidence`` says that either joint was not
        Tracked (as the smoother weighs an Inferred sample).
    confidence : ndarray of shape (n, 25), optional
        ``/fused/joints`` confidence: below 1 on a frame that only the Kinect saw, the
        joint was Inferred there (0.5) or bridged over a gap. Where an occluded Kinect
        hand is Inferred it is also biased, and the smoothed TCP with it (synthetic
        seeds 96-191, the CLI's fit: 24 boundaries beyond 50 ms without this, 22 with
        it; seeds 0-95: 6 and 5). None: every Kinect sample Tracked.

    Returns
    -------
    sigma_m : ndarray of shape (n,)
        For :func:`segment_motions`' ``sigma_m``.

    Raises
    ------
    ProcessingError
        ``joint_flags`` or ``confidence`` not of shape (n, 25), or ``arm`` not
        "right"/"left".
    """
    leap = tcp_leap_seen(joint_flags, arm=arm)
    kinect = np.full(leap.shape, config.kinect_sigma_hand_m)
    if confidence is not None:
        side = "Right" if arm == "right" else "Left"
        tcp_joints = [int(KinectJoint["HandTip" + side]), int(KinectJoint["Thumb" + side])]
        unsure = ~np.all(_checked_confidence(confidence, leap.size)[:, tcp_joints] >= 1.0, axis=1)
        kinect = np.where(unsure, kinect * config.kinect_inferred_factor, kinect)
    return np.where(leap, config.leap_sigma_m, kinect).astype(np.float64)


def _checked_confidence(confidence: FloatArray, n: int) -> FloatArray:
    """``confidence`` as a float array of shape (n, 25), or a ProcessingError."""
    out = np.asarray(confidence, dtype=np.float64)
    if out.shape != (n, KINECT_N_JOINTS):
        raise ProcessingError(
            f"confidence: expected shape ({n}, {KINECT_N_JOINTS}), got {out.shape}"
        )
    return out


def tcp_leap_seen(joint_flags: npt.NDArray[np.uint8], *, arm: str) -> npt.NDArray[np.bool_]:
    """Per frame, whether the Leap contributed to both HandTip and Thumb of ``arm`` (the
    joints the TCP is made of): ``/fused/joints`` flags (n, 25) -> (n,). Raises
    ``ProcessingError`` as :func:`tcp_sigma_m`."""
    flags = np.asarray(joint_flags)
    if flags.ndim != 2 or flags.shape[1] != KINECT_N_JOINTS:
        raise ProcessingError(
            f"joint_flags: expected shape (n, {KINECT_N_JOINTS}), got {flags.shape}"
        )
    if arm not in ("right", "left"):
        raise ProcessingError(f"arm: expected 'right' or 'left', got {arm!r}")
    side = "Right" if arm == "right" else "Left"
    tcp_joints = [int(KinectJoint["HandTip" + side]), int(KinectJoint["Thumb" + side])]
    seen: npt.NDArray[np.bool_] = np.all(
        (flags[:, tcp_joints] & np.uint8(JointFlag.LEAP)) != 0, axis=1
    )
    return seen


def leap_turn_quat_wxyz(tcp_quat_wxyz: FloatArray, leap_seen: npt.NDArray[np.bool_]) -> FloatArray:
    """The TCP's orientation (n, 4) where the Leap saw the hand (``leap_seen``, from
    :func:`tcp_leap_seen`), NaN elsewhere: the ``turn_quat_wxyz`` that
    :func:`segment_motions` takes (the Kinect's hand orientation is too noisy to tell a
    turn of the hand from its noise)."""
    quat = np.asarray(tcp_quat_wxyz, dtype=np.float64)
    seen = np.asarray(leap_seen, dtype=bool)
    if quat.ndim != 2 or quat.shape[1] != 4 or seen.shape != quat.shape[:1]:
        raise ProcessingError(
            f"tcp_quat_wxyz {quat.shape} and leap_seen {seen.shape}: expected (n, 4) and (n,)"
        )
    out: FloatArray = np.where(seen[:, None], quat, np.nan)
    return out


#: Half-width of the window around a boundary that :func:`boundary_leap_fractions` looks at.
BOUNDARY_WINDOW_S = 0.15


def boundary_leap_fractions(
    times_ns: IntArray,
    leap_seen: npt.NDArray[np.bool_],
    segments: tuple[MotionSegment, ...] | list[MotionSegment],
    *,
    window_s: float = BOUNDARY_WINDOW_S,
) -> FloatArray:
    """Which sensor tracked the hand around each segment's start and end.

    A boundary where only the Kinect saw the hand rests on centimetre hand errors, and
    its timing is less certain. Measured (``bench_segmentation.py`` seeds 0-95, the CLI's
    fit, 2496 boundaries): the 5.3 % with less than half of their frames within 0.15 s
    seen by the Leap have a median error of 11.3 ms, p90 43 ms and 8.3 % beyond 50 ms
    (11 of the 20 beyond it); the others 6.2 ms, 18 ms and 0.38 %.

    Parameters
    ----------
    times_ns : ndarray of shape (n,)
        The frames' times.
    leap_seen : ndarray of shape (n,), bool
        Whether the Leap measured the hand (the TCP) in that frame.
    segments : sequence of MotionSegment
    window_s : float
        Frames within this of a boundary count.

    Returns
    -------
    fractions : ndarray of shape (k, 2)
        Per segment, the fraction of the frames near its start and near its end that the
        Leap saw; NaN without frames there.
    """
    t = np.asarray(times_ns, np.int64)
    seen = np.asarray(leap_seen, bool)
    if t.shape != seen.shape:
        raise ProcessingError(f"leap_seen: expected shape {t.shape}, got {seen.shape}")
    # cumulative counts: frames and Leap-seen frames in [b - w, b + w] for every boundary
    cum = np.concatenate([[0], np.cumsum(seen)])
    w = int(round(window_s * 1e9))
    bounds = np.array([[m.start_ns, m.end_ns] for m in segments], np.int64).reshape(-1, 2)
    lo = np.searchsorted(t, bounds - w, side="left")
    hi = np.searchsorted(t, bounds + w, side="right")
    count = hi - lo
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, (cum[hi] - cum[lo]) / count, np.nan)


#: The joints of the moving arm that :func:`arm_points_in_body` gives for the joint fit:
#: those the TCP is not made of (HandTip and Thumb are, so their errors are largely the
#: TCP's own). ``{side}`` is "Right" or "Left".
ARM_POINT_JOINTS = ("Elbow{side}", "Wrist{side}", "Hand{side}")


def arm_points_in_body(
    positions_m: FloatArray,
    body2kinect: FloatArray,
    joint_flags: npt.NDArray[np.uint8],
    *,
    arm: str,
    config: ProcessingConfig,
    confidence: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray]:
    """The arm's elbow, wrist and hand in the body frame, for ``segment_motions``' joint fit.

    Parameters
    ----------
    positions_m : ndarray of shape (n, 25, 3)
        Fused joints in the ``kinect`` frame (``/fused/joints``), NaN where unknown.
    body2kinect : ndarray of shape (n, 4, 4)
        Body frame per frame (NaN where invalid).
    joint_flags : ndarray of shape (n, 25), uint8
        :class:`~armcap.processing.JointFlag` bits.
    arm : {"right", "left"}
    config : ProcessingConfig
        The smoother's measurement noises, of which each joint's is made: the Kinect's
        (``kinect_sigma_spine_m`` to ``kinect_sigma_hand_m`` along the arm,
        :func:`~armcap.processing.kinect_sigma_m`) alone, or fused with the Leap's
        (``leap_sigma_m`` times the point's
        :data:`~armcap.processing.LEAP_POINT_SIGMA_FACTOR`) where the Leap contributed,
        ``(1/σ_K² + 1/σ_L²)^(-1/2)`` (only the ratio within a joint matters: the elbow,
        which the Leap only estimates, is about as noisy with it as without it, the hand
        12 times less). A joint that only the Kinect measured and whose ``confidence``
        is below 1 (Inferred, or bridged over a gap) has the Kinect's noise times
        ``kinect_inferred_factor``, as in :func:`tcp_sigma_m`.
    confidence : ndarray of shape (n, 25), optional
        ``/fused/joints`` confidence. None: every Kinect sample Tracked.

    Returns
    -------
    points_m : ndarray of shape (n, 3, 3)
        :data:`ARM_POINT_JOINTS` in the body frame (metres), NaN where unknown.
    sigma_m : ndarray of shape (n, 3)
        Their per-frame noise, for ``extra_sigma_m``.

    Raises
    ------
    ProcessingError
        Arrays of the wrong shapes or ``arm`` not "right"/"left".
    """
    joints, frames = checked_joints_and_frames(positions_m, body2kinect, arm)
    flags = np.asarray(joint_flags)
    n = joints.shape[0]
    if flags.shape != (n, KINECT_N_JOINTS):
        raise ProcessingError(
            f"joint_flags: expected shape ({n}, {KINECT_N_JOINTS}), got {flags.shape}"
        )
    side = "Right" if arm == "right" else "Left"
    idx = [int(KinectJoint[name.format(side=side)]) for name in ARM_POINT_JOINTS]
    rot = frames[:, :3, :3]
    # kinect -> body: R^T (p - o)
    points = np.einsum("nji,nkj->nki", rot, joints[:, idx] - frames[:, None, :3, 3])
    leap = (flags[:, idx] & np.uint8(JointFlag.LEAP)) != 0
    kinect = kinect_sigma_m(spine_m=config.kinect_sigma_spine_m, hand_m=config.kinect_sigma_hand_m)
    kinect = kinect[idx]
    leap_points = [dict(FUSED_POINTS)[name.format(side="")] for name in ARM_POINT_JOINTS]
    leap_sigma = config.leap_sigma_m * np.array([LEAP_POINT_SIGMA_FACTOR[p] for p in leap_points])
    fused = 1.0 / np.sqrt(1.0 / kinect**2 + 1.0 / leap_sigma**2)
    kinect_only = np.broadcast_to(kinect, leap.shape)
    if confidence is not None:
        unsure = ~(_checked_confidence(confidence, n)[:, idx] >= 1.0)
        kinect_only = np.where(unsure, kinect_only * config.kinect_inferred_factor, kinect_only)
    sigma = np.where(leap, fused[None, :], kinect_only).astype(np.float64)
    return points, sigma


def tcp_axis_points_m(tcp_quat_wxyz: FloatArray, *, lever_m: float = 0.1) -> FloatArray:
    """The TCP's orientation as three points, for ``segment_motions``' joint fit.

    The TCP frame's x, y and z axes in the body frame, each ``lever_m`` long: the
    positions a rotation of the TCP moves, without its translation. Like every point of
    the arm, a rest-to-rest reach turns them on paths of the model's form with the same
    start and end. Their scale does not matter to the fit (each point is weighed by its
    own pause noise, which scales with ``lever_m`` as its motion does) beyond the Huber
    floor of 1 mm, which the default keeps below their noise.

    Parameters
    ----------
    tcp_quat_wxyz : ndarray of shape (n, 4)
        TCP orientation in the body frame (``/derived/tcp``), NaN where invalid.
    lever_m : float
        Length given to each axis (m).

    Returns
    -------
    points_m : ndarray of shape (n, 3, 3)
        ``points_m[:, a]`` is axis ``a`` times ``lever_m``; NaN where the quaternion is.

    Raises
    ------
    ProcessingError
        ``tcp_quat_wxyz`` not of shape (n, 4), or ``lever_m`` not positive.
    """
    quat = np.asarray(tcp_quat_wxyz, dtype=np.float64)
    if quat.ndim != 2 or quat.shape[1] != 4:
        raise ProcessingError(f"tcp_quat_wxyz: expected shape (n, 4), got {quat.shape}")
    if not lever_m > 0:
        raise ProcessingError(f"lever_m: expected > 0, got {lever_m}")
    ok = np.all(np.isfinite(quat), axis=1) & (np.linalg.norm(quat, axis=1) > 0)
    out = np.full((quat.shape[0], 3, 3), np.nan)
    if ok.any():
        rotations = matrices_from_quaternions_wxyz(quat[ok])
        out[ok] = lever_m * np.swapaxes(rotations, 1, 2)  # rows: the axes (columns of R)
    return out


def _runs(mask: npt.NDArray[np.bool_]) -> list[tuple[int, int]]:
    """(first, last) index pairs of the True runs of ``mask``."""
    padded = np.concatenate(([False], mask, [False]))
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def _hysteresis(speed: FloatArray, start: float, stop: float) -> list[tuple[int, int]]:
    """Runs above ``stop`` that contain at least one sample above ``start``."""
    above_stop = np.nan_to_num(speed, nan=0.0) > stop
    above_start = np.nan_to_num(speed, nan=0.0) > start
    return [(a, b) for a, b in _runs(above_stop) if above_start[a : b + 1].any()]


def _split_run(speed: FloatArray, a: int, b: int, ratio: float) -> list[tuple[int, int]]:
    """Split the hysteresis run ``speed[a..b]`` into its rest-to-rest motions.

    A local maximum ``v`` of the speed is a motion's peak when, on each side, the speed
    falls below ``ratio · v`` before rising above ``v`` (the run's ends count as rest);
    the run's highest peak always is one. A motion spans its peak's region above
    ``ratio · v``, extended outward while the speed keeps falling (down to the speed
    minimum next to it, or the run's end). Peaks that are not motions' (sub-movements
    that never come to rest) belong to no motion.
    """
    v = np.nan_to_num(speed[a : b + 1], nan=0.0)
    n = v.size
    interior = [i for i in range(1, n - 1) if v[i] >= v[i - 1] and v[i] > v[i + 1]]
    top = int(np.argmax(v))
    peaks = sorted(set(interior) | {top})
    if len(peaks) == 1 or ratio <= 0:
        return [(a, b)]

    def drops(i: int, step: int) -> bool:
        j, low = i + step, np.inf
        while 0 <= j < n and v[j] <= v[i]:
            low = min(low, v[j])
            j += step
        if not 0 <= j < n:
            return True  # reached the run's end: rest
        return bool(low < ratio * v[i])

    spans: list[tuple[int, int]] = []
    for i in peaks:
        if i != top and not (drops(i, -1) and drops(i, +1)):
            continue
        level = ratio * v[i]
        lo = i
        while lo > 0 and v[lo - 1] > level:
            lo -= 1
        while lo > 0 and v[lo - 1] <= v[lo]:
            lo -= 1
        hi = i
        while hi < n - 1 and v[hi + 1] > level:
            hi += 1
        while hi < n - 1 and v[hi + 1] <= v[hi]:
            hi += 1
        if spans and lo <= spans[-1][1]:  # touching at a shared minimum
            lo = spans[-1][1] + 1
        if hi > lo:
            spans.append((lo, hi))
    # What lies between the run's ends (rest) and its first or last motion belongs to
    # that motion (a reach whose speed has two peaks); what lies between two motions
    # belongs to neither.
    spans[0] = (0, spans[0][1])
    spans[-1] = (spans[-1][0], n - 1)
    return [(a + lo, a + hi) for lo, hi in spans]


#: One run's fit in :func:`segment_motions`: start, end (s), peak speed, fit window (lo,
#: hi), the bounds of its boundaries (lo, hi), their standard errors, and whether they are
#: the joint-space fit's.
_RunFit = tuple[float, float, float, float, float, float, float, float, float, bool]

#: A motion is cut to its speed peak's part above the noise floor only where that peak
#: stands at least this many times above the floor (a slow Kinect-only reach whose speed
#: stays near the floor is left whole).
_NOISE_PEAK_RATIO = 3.0


def _cut_to_noise_floor(speed: FloatArray, a: int, b: int, floor: FloatArray) -> tuple[int, int]:
    """The part of the detected motion ``speed[a..b]`` around the grid point where its
    speed stands highest above the noise ``floor`` (the ratio, at least
    :data:`_NOISE_PEAK_RATIO`), out to where the speed falls to the floor on each side
    (NaN counts as falling); ``(a, b)`` where no point stands that high.

    Where only the Kinect saw the hand, the speed of the resting TCP is often above the
    stop threshold, and the hysteresis runs on through the pause: into the next reach
    (seed 119's reaches 4 and 5), or to the end of the session (seed 187's last reach).
    """
    peak = a + int(np.nanargmax(speed[a : b + 1] / floor[a : b + 1]))
    if not speed[peak] > _NOISE_PEAK_RATIO * floor[peak]:
        return a, b
    low = np.flatnonzero(~(speed[a:peak] > floor[a:peak]))
    start = a + int(low[-1]) if low.size else a
    low = np.flatnonzero(~(speed[peak + 1 : b + 1] > floor[peak + 1 : b + 1]))
    end = peak + 1 + int(low[0]) if low.size else b
    return start, end


#: At most this many noise levels for :func:`_floor_sigma_m`'s reference posteriors (one
#: smoothed chain each); more distinct ``σ`` are interpolated between this many.
_FLOOR_LEVELS = 8


def _floor_sigma_m(
    times_ns: IntArray,
    sigma_m: FloatArray,
    valid: npt.NDArray[np.bool_],
    smoother: ProcessingConfig,
) -> FloatArray:
    """Each frame's ``σ`` for the speed's noise floor: its own, times how much of its
    smoothed velocity's noise its neighbours take away.

    The smoother (``smoother.kalman_model``, ``process_noise``) gives the TCP's velocity
    a posterior standard deviation from the frames' ``σ`` around it
    (:func:`~armcap.processing._kalman.smoothed_covariances`, one coordinate). That of a
    noisy frame between less noisy ones is below what it would be were every frame as
    noisy as it: the ratio of the two (at most 1) scales its ``σ``. A long stretch of one
    noise keeps its ``σ`` (the ratio 1, the session's ends and gaps alike in both
    chains); a 0.23 s Leap dropout of Inferred Kinect frames (``σ`` 75 mm) inside a
    Leap-seen reach gets about a third of it (synthetic seed 237's reach 10: the floor at
    2 ``σ``/s, 0.15 m/s, stood above the reach's 0.11 m/s there and cut its end 0.73 s
    early).
    """
    ok = valid & np.isfinite(sigma_m)
    if not ok.any():
        return sigma_m
    levels = np.unique(sigma_m[ok])
    if levels.size > _FLOOR_LEVELS:
        levels = np.geomspace(levels[0], levels[-1], _FLOOR_LEVELS)
    n = times_ns.size
    var_m2 = np.where(ok[:, None], np.column_stack([sigma_m, np.tile(levels, (n, 1))]) ** 2, np.inf)
    t_s = (times_ns - times_ns[0]) / 1e9
    covariances = smoothed_covariances(
        t_s, var_m2, model=smoother.kalman_model, process_noise=smoother.process_noise
    )
    velocity_sd = np.sqrt(covariances[:, :, 1, 1])
    # the velocity noise were every frame as noisy as this one: the levels' chains,
    # interpolated in log-log between the two levels around its σ (exact at a level)
    if levels.size == 1:
        alike = velocity_sd[:, 1]
    else:
        log_level, log_sd = np.log(levels), np.log(velocity_sd[:, 1:])
        log_sigma = np.log(np.where(ok, sigma_m, levels[0]))
        hi = np.clip(np.searchsorted(log_level, log_sigma), 1, levels.size - 1)
        w = (log_sigma - log_level[hi - 1]) / (log_level[hi] - log_level[hi - 1])
        rows = np.arange(n)
        alike = np.exp((1.0 - w) * log_sd[rows, hi - 1] + w * log_sd[rows, hi])
    return np.where(ok, sigma_m * np.minimum(1.0, velocity_sd[:, 0] / alike), sigma_m)


def _min_jerk(s: FloatArray) -> FloatArray:
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10.0 - 15.0 * s + 6.0 * s**2)


#: Huber threshold of the refinement: this many standard deviations of the pauses'
#: noise (3-D), and at least _HUBER_FLOOR_M.
_HUBER_SIGMAS = 2.5
_HUBER_FLOOR_M = 1e-3

#: Reweighting passes of the robust (Huber) refinement.
_HUBER_ITERATIONS = 3
#: Noise below this (m, per coordinate) counts as this in the joint-space fit's
#: reduced chi-square, so that noise-free data still have one.
_NOISE_FLOOR_M = 1e-6

#: Degree of the polynomial in the minimum-jerk profile that models the hand path.
_PATH_DEGREE = 4


def _bend_matrix(degree: int, order: int = 2) -> FloatArray:
    """Q with ``cᵀQc = ∫₀¹ |g⁽ᵒʳᵈᵉʳ⁾(m)|² dm`` for ``g(m) = Σ_k c_k m^k`` (per axis): the
    path's bend (``order`` 2) or the change of its bend (3)."""

    def falling(j: int) -> int:  # d^order/dm^order of m^j is falling(j) m^(j - order)
        return int(np.prod(np.arange(j, j - order, -1))) if j >= order else 0

    q = np.zeros((degree + 1, degree + 1))
    for j in range(order, degree + 1):
        for k in range(order, degree + 1):
            q[j, k] = falling(j) * falling(k) / (j + k - 2 * order + 1)
    return q


def _fit(
    t_s: FloatArray,
    p_m: FloatArray,
    t0: FloatArray,
    t1: FloatArray,
    penalty: FloatArray,
    weights: FloatArray,
    *,
    residuals: bool = False,
) -> tuple[FloatArray, FloatArray | None]:
    """Penalised weighted least-squares fit of the rest-to-rest model per (t0, t1) pair.

    Model, for each of the ``k`` points: ``p(t) = g(m(s))``, ``g(m) = Σ_j c_j m^j``
    (j = 0.._PATH_DEGREE) with ``s = (t - t0) / (t1 - t0)`` clipped to [0, 1] and ``m``
    the minimum-jerk profile; the 3-vectors ``c_j`` are solved for, per point. ``g`` is
    the point's path parametrised by the motion's progress (a joint-space minimum-jerk
    reach moves every point of the arm exactly so, on its own curved ``g``, with the same
    ``t0`` and ``t1``). Cost: weighted residual sum of squares plus, per point, the path
    prior ``Σ_a c_aᵀ P c_a`` over the axes ``a`` (``P = penalty[k]``, e.g. a weight times
    :func:`_bend_matrix`), summed over the points: ``pᵀWp - cᵀXᵀWp`` at the solution, so
    that no residual is formed (the positions centred per point first, which the prior,
    on the bend alone, does not see). The normal equations of all candidates and points
    are two matrix products: the 15 distinct products of the design's columns against
    the weights, and the design against the weighted positions.

    Parameters
    ----------
    t_s : ndarray of shape (n,)
    p_m : ndarray of shape (n, k, 3)
        Positions; entries of weight 0 must be finite (any value).
    t0, t1 : ndarray of shape (c,)
    penalty : ndarray of shape (k, d + 1, d + 1)
        Per point, the quadratic form of its path prior in the coefficients (zero on the
        constant term's row and column).
    weights : ndarray of shape (n, k)
    residuals : bool
        Also return the residuals.

    Returns
    -------
    cost : ndarray of shape (c,)
    resid : ndarray of shape (c, n, k, 3), or None without ``residuals``
    """
    n, k = weights.shape
    c = t0.size
    d1 = _PATH_DEGREE + 1
    total = weights.sum(axis=0)  # (k,)
    mean = np.einsum("nk,nka->ka", weights, p_m) / np.where(total > 0, total, 1.0)[:, None]
    p_c = p_m - mean[None]
    wp = weights[..., None] * p_c  # (n, k, 3)
    s = (t_s[None, :] - t0[:, None]) / (t1 - t0)[:, None]
    m = _min_jerk(s)
    design_t = np.stack([m**j for j in range(d1)], axis=1)  # (c, d + 1, n)
    iu, ju = np.triu_indices(d1)
    gram = (design_t[:, iu] * design_t[:, ju]).reshape(c * iu.size, n) @ weights
    xtx = np.empty((c, k, d1, d1))
    gram = np.moveaxis(gram.reshape(c, iu.size, k), 1, 2)  # (c, k, pairs)
    xtx[:, :, iu, ju] = gram
    xtx[:, :, ju, iu] = gram
    xtx += 1e-12 * np.eye(d1) + penalty
    xty = (design_t.reshape(c * d1, n) @ wp.reshape(n, 3 * k)).reshape(c, d1, k, 3)
    xty = np.moveaxis(xty, 2, 1)  # (c, k, d + 1, 3)
    coef = np.linalg.solve(xtx, xty)
    cost = float(np.sum(wp * p_c)) - np.sum(coef * xty, axis=(1, 2, 3))
    if not residuals:
        return cost, None
    fitted = np.einsum("cin,ckia->cnka", design_t, coef)
    return cost, p_c[None] - fitted


def _search(
    cost: Callable[[FloatArray, FloatArray], FloatArray],
    b0: float,
    b1: float,
    *,
    window_s: float,
    dt_s: float,
) -> tuple[float, float]:
    """Alternating 1-D grid searches for start and end, then a joint local refinement, of
    ``cost(t0, t1)`` (arrays of candidates)."""
    step = dt_s / 4.0
    offsets = np.arange(-window_s, window_s + step / 2, step)
    for _ in range(2):  # alternate 1-D searches: start, then end
        t0 = b0 + offsets
        t0 = t0[b1 - t0 > 4 * dt_s]
        if t0.size:
            b0 = float(t0[np.argmin(cost(t0, np.full(t0.size, b1)))])
        t1 = b1 + offsets
        t1 = t1[t1 - b0 > 4 * dt_s]
        if t1.size:
            b1 = float(t1[np.argmin(cost(np.full(t1.size, b0), t1))])
    while step > dt_s / 20.0:  # joint local refinement
        local = np.arange(-2, 3) * step
        t0, t1 = (a.ravel() for a in np.meshgrid(b0 + local, b1 + local, indexing="ij"))
        ok = t1 - t0 > 4 * dt_s
        k = int(np.argmin(cost(t0[ok], t1[ok])))
        b0, b1 = float(t0[ok][k]), float(t1[ok][k])
        step /= 2.5
    return b0, b1


def _inside_data(
    speed: FloatArray,
    a: int,
    b: int,
    grid_s: FloatArray,
    first_s: float,
    last_s: float,
    ratio: float,
) -> tuple[int, int] | None:
    """The part of the detected motion ``(a, b)`` that rises and falls inside the data.

    A run that touches the first (last) valid frame is a motion already in progress
    there, unless its speed falls below ``ratio`` of its peak between that frame and the
    peak (``segment_split_ratio``, the split's criterion): then what precedes (follows)
    the last (first) such grid point is start-up tracking noise that the hysteresis
    joined to it, and is cut off. None: in progress.
    """
    peak = a + int(np.nanargmax(speed[a : b + 1]))
    low_speed = ratio * speed[peak]
    if grid_s[a] <= first_s:
        low = np.flatnonzero(speed[a:peak] < low_speed)
        if low.size == 0:
            return None
        a += int(low[-1])
    if grid_s[b] >= last_s:
        low = np.flatnonzero(speed[peak + 1 : b + 1] < low_speed)
        if low.size == 0:
            return None
        b = peak + 1 + int(low[0])
    return a, b


def _min_jerk_extent(
    a_s: float, b_s: float, speed_a: float, speed_b: float, peak: float
) -> tuple[float, float]:
    """Start and end of the minimum-jerk motion whose speed is ``speed_a`` at ``a_s``,
    ``speed_b`` at ``b_s`` (on its rising and falling flanks) and ``peak`` at most.

    Its speed is ``peak · 16 τ² (1 - τ)²`` at progress ``τ``, so a flank speed ``v`` is
    reached at ``τ(1 - τ) = √(v / peak) / 4``; the duration follows from ``b_s - a_s``.
    Where the speeds are not finite or not below the peak, ``(a_s, b_s)``.
    """

    def progress(v: float) -> float:
        if not (np.isfinite(v) and 0.0 <= v < peak):
            return 0.0
        x = np.sqrt(v / peak) / 4.0
        return float((1.0 - np.sqrt(max(1.0 - 4.0 * x, 0.0))) / 2.0)

    tau_a, tau_b = progress(speed_a), progress(speed_b)
    if not tau_a + tau_b < 0.9:
        return a_s, b_s
    duration_s = (b_s - a_s) / (1.0 - tau_a - tau_b)
    return a_s - tau_a * duration_s, b_s + tau_b * duration_s


def _refine(
    t_s: FloatArray,
    p_m: FloatArray,
    start_s: float,
    end_s: float,
    *,
    window_s: float,
    dt_s: float,
    penalty: FloatArray,
    huber_m: FloatArray,
    weight: FloatArray,
    scale: FloatArray,
    variance_m2: float,
) -> tuple[float, float, float, float]:
    """Start and end of the best-fitting rest-to-rest model near ``(start_s, end_s)``,
    and their standard errors.

    ``p_m`` (n, k, 3) holds ``k`` points of the arm (NaN-free; entries of weight 0 are
    ignored), fitted jointly: one ``(t0, t1)``, a path per point. Robust: iteratively
    reweighted least squares with Huber weights ``min(1, huber_m / |r|)`` on each frame's
    residual ``r`` (metres) of each point, so that a centimetre of tracking error in a
    pause does not drag a boundary. ``weight`` (n, k) is each entry's weight before the
    Huber factor (0 for a missing one), ``scale`` (n, k) its noise relative to its
    point's reference noise (1: typical; its Huber threshold is ``scale · huber_m``),
    ``huber_m`` (k,) and ``penalty`` (k, d + 1, d + 1, the path prior) per point.
    """
    weights = weight.copy()
    b0, b1 = start_s, end_s

    def cost(t0: FloatArray, t1: FloatArray) -> FloatArray:
        return _fit(t_s, p_m, t0, t1, penalty, weights)[0]

    for _ in range(_HUBER_ITERATIONS):
        b0, b1 = _search(cost, b0, b1, window_s=window_s, dt_s=dt_s)
        _, resids = _fit(t_s, p_m, np.array([b0]), np.array([b1]), penalty, weights, residuals=True)
        assert resids is not None
        resid = resids[0]
        norm = np.linalg.norm(resid, axis=-1)
        limit = huber_m[None, :] * scale
        weights = weight * np.minimum(1.0, limit / np.maximum(norm, 1e-12))
        window_s = min(window_s, 4 * dt_s)  # later passes stay near the first answer
    sd0, sd1 = _boundary_errors(cost, b0, b1, dt_s, variance_m2)
    return b0, b1, sd0, sd1


def _boundary_errors(
    cost: Callable[[FloatArray, FloatArray], FloatArray],
    b0: float,
    b1: float,
    dt_s: float,
    variance_m2: float,
) -> tuple[float, float]:
    """Standard errors (s) of the fitted start and end from the curvature of the fit's
    ``cost`` there (the path solved for at every ``(t0, t1)``: the profile likelihood).

    The cost is the weighted residual sum of squares in units of a per-coordinate noise
    variance ``variance_m2`` (weight 1), so the covariance of ``(t0, t1)`` is
    ``2 variance_m2 H⁻¹`` with ``H`` the cost's Hessian (central differences, step a
    quarter frame). NaN where the cost is not convex there.
    """
    h = dt_s / 4.0
    d0 = np.array([-1, 0, 1, -1, 1, -1, 0, 1, 0], float) * h
    d1 = np.array([-1, -1, -1, 1, 1, 0, 0, 0, 1], float) * h
    # (-,-) (0,-) (+,-) (-,+) (+,+) (-,0) (0,0) (+,0) (0,+)
    c = cost(b0 + d0, b1 + d1)
    mm, zm, pm, mp, pp, m0, z0, p0, zp = c
    h00 = (p0 - 2 * z0 + m0) / h**2
    h11 = (zp - 2 * z0 + zm) / h**2
    h01 = (pp - pm - mp + mm) / (4 * h**2)
    det = h00 * h11 - h01**2
    if not (h00 > 0 and h11 > 0 and det > 0):
        return float("nan"), float("nan")
    var0 = 2.0 * variance_m2 * h11 / det
    var1 = 2.0 * variance_m2 * h00 / det
    return float(np.sqrt(var0)), float(np.sqrt(var1))


def _joint_fit(
    t_s: FloatArray,
    q_rad: FloatArray,
    information: FloatArray,
    t0: FloatArray,
    t1: FloatArray,
    steps: Sequence[tuple[float, float]] = (),
) -> FloatArray:
    """Cost per ``(t0, t1)`` of the joint-space rest-to-rest model, fitted by generalised
    least squares.

    Model: ``q(t) = a + b m(s)``, ``s = (t - t0) / (t1 - t0)`` clipped to [0, 1], ``m``
    the minimum-jerk profile: every joint moves from ``a`` to ``a + b`` on one minimum-jerk
    profile (the arm model's reach). ``a`` and ``b`` (7 each) are solved for, each frame
    weighed by its angles' information matrix (``information``, n × 7 × 7); the cost is
    the weighted residual sum of squares ``Σ_k rₖᵀ Iₖ rₖ``, shape (c,). With ``steps``
    (each a neighbouring motion's start and end, s), each adds its own reach
    ``b_j m((t - start_j) / (end_j - start_j))`` with its 7 ``b_j`` solved for as well:
    the arm's whole motion over the window, one posture in each pause.
    """
    m = _min_jerk((t_s[None, :] - t0[:, None]) / (t1 - t0)[:, None])  # (c, n)
    profiles = [m] + [np.broadcast_to(_min_jerk((t_s - a) / (b - a)), m.shape) for a, b in steps]
    info_q = np.einsum("nij,nj->ni", information, q_rad)
    # normal equations in blocks of 7: the rest (constant 1) and each profile, pairwise
    ones = np.broadcast_to(information.sum(axis=0), (m.shape[0], 7, 7))
    cross = [np.einsum("cn,nij->cij", x, information) for x in profiles]
    blocks = [[ones, *cross]] + [
        [cross[i]] + [np.einsum("cn,nij->cij", x * y, information) for y in profiles]
        for i, x in enumerate(profiles)
    ]
    normal = np.block(blocks)
    sums = [np.broadcast_to(info_q.sum(axis=0), (m.shape[0], 7))] + [x @ info_q for x in profiles]
    rhs = np.concatenate(sums, 1)
    size = 7 * (1 + len(profiles))
    coef = np.linalg.solve(normal + 1e-12 * np.eye(size), rhs[..., None])[..., 0]
    cost: FloatArray = np.einsum("ni,ni->", q_rad, info_q) - np.einsum("ci,ci->c", coef, rhs)
    return cost


def _refine_joints(
    t_s: FloatArray,
    q_rad: FloatArray,
    information: FloatArray,
    start_s: float,
    end_s: float,
    *,
    window_s: float,
    dt_s: float,
    variance_m2: float,
    correlated: float,
    steps: Sequence[tuple[float, float]] = (),
) -> tuple[float, float, float, float, float]:
    """Start and end of the best-fitting joint-space model (:func:`_joint_fit`, with the
    neighbouring motions' ``steps``) near ``(start_s, end_s)``, their standard errors, and
    the fit's reduced chi-square (its cost over ``variance_m2`` times the degrees of
    freedom, ``7 n`` less 7 per profile and 7 for the rest).

    ``variance_m2``: the angles' noise per frame in the units of their information
    (:func:`_rest_joint_noise_m2`); ``correlated`` frames count as one sample in the
    standard errors. Not robustly reweighted: Huber weights on each frame's ``√(rᵀ I r)``
    (as :func:`_refine` does) gave 7 boundaries beyond 50 ms and one reach lost, against
    6 and none without (synthetic seeds 0-95).
    """

    def cost(t0: FloatArray, t1: FloatArray) -> FloatArray:
        return _joint_fit(t_s, q_rad, information, t0, t1, steps)

    b0, b1 = _search(cost, start_s, end_s, window_s=window_s, dt_s=dt_s)
    sd0, sd1 = _boundary_errors(cost, b0, b1, dt_s, variance_m2 * correlated)
    dof = max(7 * t_s.size - 14 - 7 * len(steps), 1)
    noise_m2 = max(variance_m2, _NOISE_FLOOR_M**2)  # noise-free data: a micrometre
    chi2 = float(cost(np.array([b0]), np.array([b1]))[0]) / (noise_m2 * dof)
    return b0, b1, sd0, sd1, chi2


def segment_motions(
    times_ns: IntArray,
    tcp_position_m: FloatArray,
    *,
    config: DatasetConfig,
    sigma_m: FloatArray | None = None,
    extra_positions_m: FloatArray | None = None,
    extra_sigma_m: FloatArray | None = None,
    arm_joints: ArmJointAngles | None = None,
    elbow_index: int | None = None,
    turn_quat_wxyz: FloatArray | None = None,
    smoother: ProcessingConfig | None = None,
    rejected: list[MotionSegment] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[MotionSegment, ...]:
    """Find the rest-to-rest motions of a TCP trajectory.

    Parameters
    ----------
    times_ns : ndarray of shape (n,), int
        Strictly increasing frame times (any time base; the segments use the same).
    tcp_position_m : ndarray of shape (n, 3)
        TCP positions in one fixed frame (e.g. ``body``), metres; NaN for missing frames.
    config : DatasetConfig
        Thresholds (``segment_*``).
    sigma_m : ndarray of shape (n,), optional
        Each frame's position noise (metres), e.g. small where the Leap saw the hand and
        large where only the Kinect did. The refinement weighs a frame by ``(σ_ref / σ)²``
        and scales its Huber threshold by ``σ / σ_ref`` (``σ_ref`` the median over valid
        frames, whose pauses set the reference noise: only ratios matter there); a motion
        must move the TCP ``segment_min_distance_sigmas`` times the median ``σ`` of its
        frames; and a motion is cut to its speed peak's part above the noise floor,
        ``segment_noise_floor_sigmas`` ``σ`` per second (:func:`_cut_to_noise_floor`).
        None (default): every frame alike, and neither test.
    extra_positions_m : ndarray of shape (n, k, 3), optional
        Other points of the moving arm in the same frame as the TCP (e.g. elbow, wrist,
        hand, hand tip, thumb of ``/fused/joints`` in the body frame), NaN where missing.
        A rest-to-rest motion of the arm starts and ends at the same instant for every
        point of it, so the refinement fits one ``(start, end)`` to the TCP and these
        points together, each with its own path and weighed by its own noise measured in
        the pauses. Detection still uses the TCP speed alone. None (default): the TCP.
    extra_sigma_m : ndarray of shape (n, k), optional
        Each extra point's per-frame noise, as ``sigma_m`` (only ratios within a point
        matter). None: every frame of a point alike.
    arm_joints : ArmJointAngles, optional
        The arm's joint angles at the same frames
        (:func:`~armcap.processing.arm_joint_angles`). With
        ``config.segment_joint_refinement``, each boundary is refined once more, from
        the fit to the points, by fitting the arm model's joint-space rest-to-rest reach
        to them (all joints on one minimum-jerk profile), where at least 8 frames of
        the fit window have angles; the standard errors are then that fit's.
    elbow_index : int, optional
        Which of ``extra_positions_m`` is the elbow. A motion that the noise test
        (``segment_min_distance_sigmas``) would drop is kept if the elbow moved at least
        ``segment_min_elbow_sigmas`` times its own median noise (``extra_sigma_m``) of
        the motion's frames: the Kinect hand's swings in a pause leave the elbow where it
        is, while a reach that only the Kinect saw moves it.
    turn_quat_wxyz : ndarray of shape (n, 4), optional
        The TCP's orientation in the same frame, NaN where it is too noisy to tell a turn
        from noise (the CLI: where the Leap did not see the hand). With
        ``config.segment_turn_lever_m`` > 0, its turns count as motion, as the motion of
        the point that far from the TCP (:func:`_turn_speed_m_s`): the detection speed
        is the larger of the TCP's and that point's, and a motion's distance for the
        distance and noise tests the larger of the TCP's and its axes' (a turn on the
        spot is a reach: synthetic seed 102's 45 degrees, the TCP moving 1.1 cm, which the
        TCP speed missed). Its boundaries are fitted to the points: give the TCP's axes
        (:func:`tcp_axis_points_m`) in ``extra_positions_m``, as the CLI does. None
        (default): the TCP's position alone.
    smoother : ProcessingConfig, optional
        How the TCP was smoothed (``kalman_model``, ``process_noise``; the CLI: its
        processing config). With it and ``sigma_m``, the noise floor of a frame whose
        neighbours are less noisy is lower: its ``σ`` times the ratio of its smoothed
        velocity's posterior standard deviation to that where every frame is as noisy
        (:func:`_floor_sigma_m`; a Leap dropout inside a Leap-seen reach no longer cuts
        it, synthetic seed 237). None (default): each frame's own ``σ``.
    rejected : list, optional
        Gets the motions that the noise test (``segment_min_distance_sigmas``) dropped
        appended, as MotionSegment with index -1, so that a caller can say what was not
        kept.
    progress : callable, optional
        Called as ``progress(done, total)`` after each detected run's boundaries are fitted
        (the long part: about 18 ms a run), for a progress bar.

    Returns
    -------
    tuple of MotionSegment
        In time order, non-overlapping, each inside ``[times_ns[0], times_ns[-1]]``.

    Raises
    ------
    ProcessingError
        Times not strictly increasing, positions of the wrong shape, or ``sigma_m`` not
        of shape (n,) with positive values (NaN allowed only on NaN positions); the same
        for ``extra_positions_m`` (n, k, 3) and ``extra_sigma_m`` (n, k); ``arm_joints``
        not of n frames; ``turn_quat_wxyz`` not of shape (n, 4).

    Examples
    --------
    >>> import numpy as np
    >>> from armcap.configs import DatasetConfig
    >>> t = np.arange(0, 3_000_000_000, 10_000_000)  # 3 s at 100 Hz
    >>> s = np.clip((t / 1e9 - 1.0) / 1.0, 0, 1)  # one reach from 1 s to 2 s
    >>> x = 0.3 * s**3 * (10 - 15 * s + 6 * s**2)
    >>> p = np.column_stack([x, np.zeros_like(x), np.zeros_like(x)])
    >>> [(round(m.start_ns / 1e9, 2), round(m.end_ns / 1e9, 2))
    ...  for m in segment_motions(t, p, config=DatasetConfig())]
    [(1.0, 2.0)]
    """
    times, positions = _check_inputs(times_ns, tcp_position_m)
    valid = np.all(np.isfinite(positions), axis=1)
    scale = _noise_scale(sigma_m, valid)
    sigma_abs = None if scale is None else np.asarray(sigma_m, dtype=np.float64)
    points, points_valid, points_scale = _points(
        positions, valid, scale, extra_positions_m, extra_sigma_m
    )
    elbow = _elbow_inputs(extra_positions_m, extra_sigma_m, elbow_index)
    joints = joint_fit = None
    if arm_joints is not None and config.segment_joint_refinement:
        joints = _joint_inputs(arm_joints, positions.shape[0])
    grid, tcp_speed = tcp_speed_m_s(
        times,
        positions,
        smoothing_s=config.segment_smoothing_s,
        max_gap_s=config.segment_max_gap_s,
    )
    if grid.size < 3:
        return ()
    turn = None  # the TCP's axes at the turn's lever, and where they are known
    speed = tcp_speed  # what the detection sees: the TCP's speed, or its turn's
    quat = None if turn_quat_wxyz is None else _turn_quat(turn_quat_wxyz, positions.shape[0])
    if quat is not None and config.segment_turn_lever_m > 0:
        axes_m = tcp_axis_points_m(quat, lever_m=config.segment_turn_lever_m)
        turn = axes_m, np.all(np.isfinite(axes_m[:, 0]), axis=1)
        speed = np.fmax(tcp_speed, _turn_speed_m_s(times, axes_m, config))
    runs = _hysteresis(speed, config.segment_start_speed_m_s, config.segment_stop_speed_m_s)
    # Merge motions separated by short pauses (unless a long gap lies between them).
    merged: list[tuple[int, int]] = []
    for a, b in runs:
        if merged:
            pa, pb = merged[-1]
            pause_s = (grid[a] - grid[pb]) / 1e9
            if pause_s < config.segment_min_pause_s and np.isfinite(speed[pb : a + 1]).all():
                merged[-1] = (pa, b)
                continue
        merged.append((a, b))
    merged = [m for a, b in merged for m in _split_run(speed, a, b, config.segment_split_ratio)]

    t_all_s = (times - times[0]) / 1e9
    grid_s = (grid - times[0]) / 1e9
    dt_s = float(np.median(np.diff(t_all_s)))
    grid_dt_s = float(grid_s[1] - grid_s[0])
    window_s = config.segment_refine_window_s
    # A rest-to-rest motion needs rest before and after it: one already moving at the
    # first valid frame (or still moving at the last) is not one. Here the speed must have
    # risen and fallen inside the data; after the refinement, its fitted start and end
    # must leave segment_min_pause_s of rest to the first and last frames.
    first_s = last_s = 0.0
    ratio = config.segment_split_ratio
    if valid.any():
        first_s, last_s = t_all_s[valid][0], t_all_s[valid][-1]
        merged = [
            m
            for a, b in merged
            if (m := _inside_data(speed, a, b, grid_s, first_s, last_s, ratio)) is not None
        ]
    if sigma_abs is not None and config.segment_noise_floor_sigmas > 0:
        # each grid point's speed noise floor, from its frame's noise
        frame = np.clip(np.searchsorted(times, grid), 0, times.size - 1)
        floor_sigma_m = (
            sigma_abs if smoother is None else _floor_sigma_m(times, sigma_abs, valid, smoother)
        )
        noise_speed = config.segment_noise_floor_sigmas * np.nan_to_num(floor_sigma_m[frame])
        floor = np.maximum(config.segment_stop_speed_m_s, noise_speed)
        merged = [_cut_to_noise_floor(speed, a, b, floor) for a, b in merged]
    noise_m2 = np.array(
        [
            _rest_noise_m2(
                t_all_s,
                points[:, j],
                points_valid[:, j] & (points_scale[:, j] <= 1.0),
                grid_s,
                merged,
                config,
            )
            for j in range(points.shape[1])
        ]
    )
    # A point without a measured pause noise (no pause with 6 frames) is left out of the
    # joint fit, unless it is the TCP (whose fit then has no prior, as before).
    if joints is not None:
        # the angles' pause noise, on the frames whose TCP noise is at most the median
        q_rad, information, known = joints
        quiet = known & (points_scale[:, 0] <= 1.0)
        joint_m2 = _rest_joint_noise_m2(t_all_s, q_rad, information, quiet, grid_s, merged, config)
        joint_fit = (q_rad, information, known, joint_m2 if joint_m2 > 0 else noise_m2[0])
    use = np.flatnonzero((noise_m2 > 0) | (np.arange(noise_m2.size) == 0))
    points, points_valid, points_scale = points[:, use], points_valid[:, use], points_scale[:, use]
    noise_m2 = noise_m2[use]
    ref_m2 = noise_m2[0]
    # Weights in units of the TCP's pause noise: each point by its own (a noise-free TCP,
    # whose pauses show no noise, leaves the other points without weight).
    noise_ratio = np.where(noise_m2 > 0, ref_m2 / np.where(noise_m2 > 0, noise_m2, 1.0), 1.0)
    weight = np.where(points_valid, noise_ratio[None, :] / points_scale**2, 0.0)
    filled = np.where(points_valid[..., None], points, 0.0)
    correlated = max(config.segment_noise_correlation_s / dt_s, 1.0)
    joint_correlated = max(config.segment_joint_noise_correlation_s / dt_s, 1.0)
    huber_m = np.maximum(_HUBER_SIGMAS * np.sqrt(3.0 * noise_m2), _HUBER_FLOOR_M)
    paths = _point_speeds(times, points, tcp_speed, config)
    if config.segment_path_prior == "bend":
        path_prior, path_prior_scale = _bend_matrix(_PATH_DEGREE), config.segment_bend_prior
    else:
        path_prior = _bend_matrix(_PATH_DEGREE, order=3)
        path_prior_scale = config.segment_bend_change_prior

    # Each run's first guess: where a minimum-jerk motion with its peak speed, at its
    # speed at the detected start and end, would start and end (a slow motion's speed
    # crosses the thresholds long after it started: a 37 mm reach in 1.9 s, 0.38 s).
    peaks = [float(np.nanmax(speed[a : b + 1])) for a, b in merged]
    extents = [
        _min_jerk_extent(float(grid_s[a]), float(grid_s[b]), float(speed[a]), float(speed[b]), pk)
        for (a, b), pk in zip(merged, peaks, strict=True)
    ]

    def _fit_run(i: int) -> _RunFit:
        """Run ``i``'s refined start and end, peak speed, fit window, the bounds of its
        boundaries, their standard errors and whether they are the joint-space fit's."""
        a, b = merged[i]
        peak = peaks[i]
        start_s, end_s = extents[i]
        # Fit window: the rest around the motion, up to the neighbouring motions: up to
        # their first guesses where those leave this one's free (the true TCP of seed
        # 290: the next reach's first 0.15 s, 0.4 mm of it before its speed crossed the
        # threshold, held a slow reach's end 378 ms late).
        lo = start_s - window_s - _REST_MARGIN_S
        hi = end_s + window_s + _REST_MARGIN_S
        if i > 0:
            lo = max(lo, grid_s[merged[i - 1][1]])
            if extents[i - 1][1] < start_s:
                lo = max(lo, extents[i - 1][1])
        if i + 1 < len(merged):
            hi = min(hi, grid_s[merged[i + 1][0]])
            if extents[i + 1][0] > end_s:
                hi = min(hi, extents[i + 1][0])
        # A run that a gap of the TCP cut off (its speed NaN next to it) may start or end
        # inside the gap: the fitted boundary may then lie beyond the window, over the gap
        # up to the neighbouring run (the window's data stay: beyond the gap they may be
        # the next motion's).
        lo_fit, hi_fit = lo, hi
        if a > 0 and not np.isfinite(speed[a - 1]):
            lo_fit = min(lo, float(grid_s[merged[i - 1][1]]) if i > 0 else 0.0)
        if b + 1 < speed.size and not np.isfinite(speed[b + 1]):
            data_end_s = float(t_all_s[-1])
            hi_fit = max(hi, float(grid_s[merged[i + 1][0]]) if i + 1 < len(merged) else data_end_s)
        start_s, end_s = max(start_s, lo), min(end_s, hi)
        sel = valid & (t_all_s >= lo) & (t_all_s <= hi)
        joint_space = False
        sd0 = sd1 = float("nan")
        if np.count_nonzero(sel) >= 8:
            sel = points_valid.any(axis=1) & (t_all_s >= lo) & (t_all_s <= hi)
            path_m = np.maximum(np.nansum(paths[a : b + 1], axis=0) * grid_dt_s, 1e-3)
            prior_scale = path_prior_scale * path_m
            penalty = (ref_m2 * correlated / prior_scale**2)[:, None, None] * path_prior
            start_s, end_s, sd0, sd1 = _refine(
                t_all_s[sel],
                filled[sel],
                start_s,
                end_s,
                window_s=window_s,
                dt_s=dt_s,
                penalty=penalty,
                huber_m=huber_m,
                weight=weight[sel],
                scale=points_scale[sel],
                variance_m2=ref_m2 * correlated,
            )
            if joint_fit is not None:
                q_rad, information, known, joint_m2 = joint_fit
                near = known & (t_all_s >= lo) & (t_all_s <= hi)
                if np.count_nonzero(near) >= 8:
                    j0, j1, jsd0, jsd1, chi2 = _refine_joints(
                        t_all_s[near],
                        q_rad[near],
                        information[near],
                        start_s,
                        end_s,
                        window_s=window_s,
                        dt_s=dt_s,
                        variance_m2=joint_m2,
                        correlated=joint_correlated,
                    )
                    # only where the arm model's reach describes the motion, and its
                    # boundaries are well determined
                    fits = chi2 <= config.segment_joint_max_chi2
                    if fits and max(jsd0, jsd1) <= config.segment_joint_max_sigma_s:
                        # a fit worse than the pauses' noise explains: its standard
                        # errors scaled by the square root of its reduced chi-square
                        scale = float(np.sqrt(max(chi2, 1.0)))
                        start_s, end_s, joint_space = j0, j1, True
                        sd0, sd1 = jsd0 * scale, jsd1 * scale
        return start_s, end_s, peak, lo, hi, lo_fit, hi_fit, sd0, sd1, joint_space

    # Two passes over the fits: a run whose motion the first drops (too short, too small,
    # below the noise) still bounds its neighbours' fit windows in the second (its frames
    # are not at rest), but their boundaries only by its own fitted extent instead of its
    # run's (a 0.17 s noise blip before a Kinect-only reach, its run 0.1 s longer than
    # its fit, held the reach's start 122 ms late), and not a boundary better determined
    # than its fit's facing one (seed 362: an Inferred hand's 6 cm excursion in the pause,
    # fitted to end at ±36 ms, held the next reach's start, ±15 ms, 233 ms late).
    fits = []
    for i in range(len(merged)):
        fits.append(_fit_run(i))
        if progress is not None:
            progress(i + 1, len(merged))
    gone: set[int] = set()  # the runs whose motions the first pass dropped
    out: list[MotionSegment] = []
    for second_pass in (False, True):
        dropped_noise: list[MotionSegment] = []
        # start_s, end_s, peak, lo, hi, the boundaries' standard errors, joint space, run
        kept: list[tuple[float, float, float, float, float, float, float, bool, int]] = []
        for i, fit in enumerate(fits):
            if i in gone:
                continue
            start_s, end_s, peak, lo, hi, lo_fit, hi_fit, sd0, sd1, joint_space = fit
            a, b = merged[i]
            if not (start_s < grid_s[b] and end_s > grid_s[a]):
                continue  # the fit left its run: it found a neighbour's motion, not the run's
            # A dropped run whose own fit found this same motion is a split-off part of
            # it, and bounds nothing (seed 242: a Kinect-only reach's Leap-seen tail, its
            # run dropped, held the reach's end 0.30 s early); nor does one whose facing
            # boundary is less certain than this one's (seed 362, above).
            if i - 1 in gone:
                free = _same_motion(fits[i - 1], start_s, end_s) or _better_determined(
                    sd0, fits[i - 1][8]
                )
                lo_fit = -np.inf if free else min(lo_fit, fits[i - 1][1])
            if i + 1 in gone:
                free = _same_motion(fits[i + 1], start_s, end_s) or _better_determined(
                    sd1, fits[i + 1][7]
                )
                hi_fit = np.inf if free else max(hi_fit, fits[i + 1][0])
            prev_end = kept[-1][1] if kept else 0.0
            fitted_s = start_s, end_s
            start_s = max(start_s, prev_end, lo_fit, 0.0)
            end_s = min(end_s, hi_fit, float(t_all_s[-1]))
            # a boundary moved off its fit: the fit and its neighbour disagree by that much
            sd0 = float(np.hypot(sd0, start_s - fitted_s[0]))
            sd1 = float(np.hypot(sd1, end_s - fitted_s[1]))
            pause_s = config.segment_min_pause_s
            if end_s <= start_s or start_s - first_s < pause_s or last_s - end_s < pause_s:
                continue
            kept.append((start_s, end_s, peak, lo, hi, sd0, sd1, joint_space, i))

        out = []
        dropped = set(range(len(merged)))
        for k, (start_s, end_s, peak, lo, hi, sd0, sd1, joint_space, run) in enumerate(kept):
            if end_s - start_s < config.segment_min_duration_s:
                continue
            start_ns = int(times[0] + round(start_s * 1e9))
            end_ns = int(times[0] + round(end_s * 1e9))
            # A boundary inside a gap of the TCP: the rest on its far side, up to the
            # neighbouring motion, holds the position (a reach whose last 0.2 s the
            # tracking lost; one whose start and the end of the pause before it fell into
            # a gap).
            rest_lo = kept[k - 1][1] if k > 0 else min(lo, 0.0)
            rest_hi = kept[k + 1][0] if k + 1 < len(kept) else max(hi, float(t_all_s[-1]))
            lo_ns = int(times[0] + round(min(lo, rest_lo) * 1e9))
            hi_ns = int(times[0] + round(max(hi, rest_hi) * 1e9))
            distance = _displacement(times, positions, valid, start_ns, end_ns, lo_ns, hi_ns)
            moved = distance  # the TCP's distance, or its axes' where they moved more
            if turn is not None:
                axes_m, known = turn
                axes_moved_m = [
                    _displacement(times, axis_m, known, start_ns, end_ns, lo_ns, hi_ns)
                    for axis_m in np.moveaxis(axes_m, 1, 0)
                ]
                moved = float(np.fmax.reduce([distance, *axes_moved_m]))  # NaN: not known
            if not moved >= config.segment_min_distance_m:
                continue
            if sigma_abs is not None and config.segment_min_distance_sigmas > 0:
                inside = valid & (times >= start_ns) & (times <= end_ns)
                if inside.any():
                    noise_m = float(np.median(sigma_abs[inside]))
                    too_small = not moved >= config.segment_min_distance_sigmas * noise_m
                    if too_small and elbow is not None:
                        too_small = not _moved(elbow, times, start_ns, end_ns, lo_ns, hi_ns, config)
                    if too_small:
                        dropped_noise.append(MotionSegment(-1, start_ns, end_ns, peak, distance))
                        continue
            dropped.discard(run)
            out.append(
                MotionSegment(len(out), start_ns, end_ns, peak, distance, sd0, sd1, joint_space)
            )
        if rejected is not None:
            rejected.extend(dropped_noise)
        if second_pass or not dropped - gone:
            break
        gone = dropped
    if joint_fit is not None and config.segment_chain_min_sigma_s >= 0:
        out = _chain_joint_fits(
            out, int(times[0]), t_all_s, joint_fit, dt_s=dt_s, correlated=joint_correlated,
            config=config,
        )  # fmt: skip
    return tuple(out)


#: Rest around a motion in its fit window beyond the search range (s), where no
#: neighbour bounds it.
_REST_MARGIN_S = 0.2
#: Passes of the chained joint-space refinement, each from the last one's neighbours.
_CHAIN_PASSES = 2
#: Its window reaches this far (s) beyond a motion's start and end, within its neighbours'
#: own extents; its search, this far from the current boundaries.
_CHAIN_REACH_S = 2.5
_CHAIN_SEARCH_S = 0.1


def _chain_joint_fits(
    motions: list[MotionSegment],
    t0_ns: int,
    t_s: FloatArray,
    joint_fit: tuple[FloatArray, FloatArray, npt.NDArray[np.bool_], float],
    *,
    dt_s: float,
    correlated: float,
    config: DatasetConfig,
) -> list[MotionSegment]:
    """Step 4b (``segment_chain_min_sigma_s``): each joint-space boundary whose standard
    error is above the limit refitted with the neighbouring motions' reaches in the model
    (:func:`_joint_fit`'s ``steps``, at their current boundaries), over a window that takes
    in the whole pauses and the neighbours; twice, the second pass from the first's
    boundaries. A refit is kept where it fits (``segment_joint_max_chi2``,
    ``segment_joint_max_sigma_s``) and stays between its neighbours; its standard errors
    are then the larger of its own (scaled by the root of its reduced chi-square where
    above 1) and the single fit's.
    """
    q_rad, information, known, joint_m2 = joint_fit
    limit = config.segment_chain_min_sigma_s
    rest_s = config.segment_refine_window_s + _REST_MARGIN_S  # the single fit's, alone
    refit = [
        (m.joint_space and m.start_sigma_s > limit, m.joint_space and m.end_sigma_s > limit)
        for m in motions
    ]
    out = list(motions)
    for _ in range(_CHAIN_PASSES):
        spans = [((m.start_ns - t0_ns) / 1e9, (m.end_ns - t0_ns) / 1e9) for m in out]
        for k, (fit_start, fit_end) in enumerate(refit):
            if not (fit_start or fit_end):
                continue
            start_s, end_s = spans[k]
            lo, hi = start_s - rest_s, end_s + rest_s
            steps = []
            prev_end_s, next_start_s = -np.inf, np.inf
            # a neighbour that the arm model's reach describes enters the model; one it
            # does not (seed 130: a reach 116 and 218 ms off, fitted to the points) bounds
            # the window, as for the single fit
            if k > 0:
                prev_end_s = (out[k - 1].end_ns - t0_ns) / 1e9  # as this pass left it
                if out[k - 1].joint_space:
                    steps.append(spans[k - 1])
                    lo = max(spans[k - 1][0], start_s - _CHAIN_REACH_S)
                else:
                    lo = max(lo, prev_end_s)
            if k + 1 < len(out):
                next_start_s = spans[k + 1][0]
                if out[k + 1].joint_space:
                    steps.append(spans[k + 1])
                    hi = min(spans[k + 1][1], end_s + _CHAIN_REACH_S)
                else:
                    hi = min(hi, next_start_s)
            near = known & (t_s >= lo) & (t_s <= hi)
            if np.count_nonzero(near) < 8:
                continue
            b0, b1, sd0, sd1, chi2 = _refine_joints(
                t_s[near], q_rad[near], information[near], start_s, end_s,
                window_s=_CHAIN_SEARCH_S, dt_s=dt_s, variance_m2=joint_m2,
                correlated=correlated, steps=steps,
            )  # fmt: skip
            fits = chi2 <= config.segment_joint_max_chi2
            if not (fits and max(sd0, sd1) <= config.segment_joint_max_sigma_s):
                continue
            new_start = b0 if fit_start else start_s
            new_end = b1 if fit_end else end_s
            if not prev_end_s <= new_start < new_end <= next_start_s:
                continue
            # its standard errors are its own (scaled as step 4's) where larger than the
            # single fit's, else the single fit's: they do not carry the neighbours'
            # uncertainty (seeds 0-95, its own alone: |z| > 3 for 2.3 % of the
            # Kinect-only boundaries, against 0 % before)
            scale = float(np.sqrt(max(chi2, 1.0)))
            first = motions[k]
            out[k] = dataclasses.replace(
                out[k],
                start_ns=t0_ns + round(new_start * 1e9),
                end_ns=t0_ns + round(new_end * 1e9),
                start_sigma_s=max(sd0 * scale, first.start_sigma_s)
                if fit_start
                else first.start_sigma_s,
                end_sigma_s=max(sd1 * scale, first.end_sigma_s) if fit_end else first.end_sigma_s,
            )
    return out


def _better_determined(sigma_s: float, dropped_sigma_s: float) -> bool:
    """Whether a boundary (standard error ``sigma_s``) is better determined than the
    facing boundary of a dropped neighbour's fit (NaN: not known, so not)."""
    return bool(sigma_s < dropped_sigma_s)


def _same_motion(fit: _RunFit, start_s: float, end_s: float) -> bool:
    """Whether a run's fitted motion is the one fitted from ``start_s`` to ``end_s``: the
    two overlap by more than half of the longer (an 8 mm swing in a pause, its fit inside
    a neighbour's that it dragged 0.97 s on, is not)."""
    overlap = min(fit[1], end_s) - max(fit[0], start_s)
    return overlap > 0.5 * max(fit[1] - fit[0], end_s - start_s)


def _elbow_inputs(
    extra_positions_m: FloatArray | None, extra_sigma_m: FloatArray | None, index: int | None
) -> tuple[FloatArray, npt.NDArray[np.bool_], FloatArray] | None:
    """The elbow's positions, validity and noise for the noise test's rescue, or None
    (no ``elbow_index``, or no noise given for it)."""
    if index is None:
        return None
    if extra_positions_m is None or not 0 <= index < np.shape(extra_positions_m)[1]:
        raise ProcessingError(
            f"elbow_index: {index} is not a point of extra_positions_m "
            f"({0 if extra_positions_m is None else np.shape(extra_positions_m)[1]} points)"
        )
    if extra_sigma_m is None:
        return None
    positions = np.asarray(extra_positions_m, dtype=np.float64)[:, index]
    sigma = np.asarray(extra_sigma_m, dtype=np.float64)[:, index]
    valid = np.all(np.isfinite(positions), axis=1) & (sigma > 0)
    return positions, valid, sigma


def _moved(
    elbow: tuple[FloatArray, npt.NDArray[np.bool_], FloatArray],
    times: IntArray,
    start_ns: int,
    end_ns: int,
    lo_ns: int,
    hi_ns: int,
    config: DatasetConfig,
) -> bool:
    """Whether the elbow moved from start to end by ``segment_min_elbow_sigmas`` times its
    median noise over the motion's frames."""
    positions, valid, sigma = elbow
    inside = valid & (times >= start_ns) & (times <= end_ns)
    if config.segment_min_elbow_sigmas <= 0 or not inside.any():
        return False
    distance = _displacement(times, positions, valid, start_ns, end_ns, lo_ns, hi_ns)
    return distance >= config.segment_min_elbow_sigmas * float(np.median(sigma[inside]))


def _joint_inputs(
    arm_joints: ArmJointAngles, n: int
) -> tuple[FloatArray, FloatArray, npt.NDArray[np.bool_]]:
    """``arm_joints``' angles (NaN-free), information and which frames have them."""
    q_rad = np.asarray(arm_joints.q_rad, dtype=np.float64)
    information = np.asarray(arm_joints.information, dtype=np.float64)
    if q_rad.shape != (n, 7) or information.shape != (n, 7, 7):
        raise ProcessingError(
            f"arm_joints: expected angles ({n}, 7) and information ({n}, 7, 7) for the "
            f"{n} frames, got {q_rad.shape} and {information.shape}"
        )
    known = np.all(np.isfinite(q_rad), axis=1) & np.all(np.isfinite(information), axis=(1, 2))
    known &= np.einsum("nii->n", np.where(known[:, None, None], information, 0.0)) > 0
    return (
        np.where(known[:, None], q_rad, 0.0),
        np.where(known[:, None, None], information, 0.0),
        known,
    )


def _points(
    positions: FloatArray,
    valid: npt.NDArray[np.bool_],
    scale: FloatArray | None,
    extra_positions_m: FloatArray | None,
    extra_sigma_m: FloatArray | None,
) -> tuple[FloatArray, npt.NDArray[np.bool_], FloatArray]:
    """The TCP and the extra points as (n, k, 3) positions, (n, k) validity and noise scale.

    Column 0 is the TCP; each column's scale is its ``sigma`` over the median of its
    valid frames (1 everywhere without one).
    """
    n = positions.shape[0]
    tcp_scale = np.ones(n) if scale is None else scale
    if extra_positions_m is None:
        if extra_sigma_m is not None:
            raise ProcessingError("extra_sigma_m: given without extra_positions_m")
        return positions[:, None, :], valid[:, None], tcp_scale[:, None]
    extra = np.asarray(extra_positions_m, dtype=np.float64)
    if extra.ndim != 3 or extra.shape[0] != n or extra.shape[2] != 3:
        raise ProcessingError(f"extra_positions_m: expected shape ({n}, k, 3), got {extra.shape}")
    extra_valid = np.all(np.isfinite(extra), axis=2)
    scales = [tcp_scale]
    if extra_sigma_m is None:
        scales += [np.ones(n)] * extra.shape[1]
    else:
        sigma = np.asarray(extra_sigma_m, dtype=np.float64)
        if sigma.shape != extra.shape[:2]:
            raise ProcessingError(
                f"extra_sigma_m: expected shape {extra.shape[:2]}, got {sigma.shape}"
            )
        for j in range(extra.shape[1]):
            col = _noise_scale(sigma[:, j], extra_valid[:, j], f"extra_sigma_m[:, {j}]")
            scales.append(np.ones(n) if col is None else col)
    points = np.concatenate([positions[:, None, :], extra], axis=1)
    points_valid = np.concatenate([valid[:, None], extra_valid], axis=1)
    return points, points_valid, np.stack(scales, axis=1)


def _turn_quat(quat_wxyz: FloatArray, n: int) -> FloatArray:
    """``turn_quat_wxyz`` as a float array of shape (n, 4), or a ProcessingError."""
    quat = np.asarray(quat_wxyz, dtype=np.float64)
    if quat.shape != (n, 4):
        raise ProcessingError(f"turn_quat_wxyz: expected shape {(n, 4)}, got {quat.shape}")
    return quat


def _turn_speed_m_s(times: IntArray, axes_m: FloatArray, config: DatasetConfig) -> FloatArray:
    """Speed (m/s) that the TCP's turn gives a point ``segment_turn_lever_m`` from it, on
    the grid of :func:`tcp_speed_m_s`: the lever times the angular speed ``|ω|``, from the
    smoothed speeds of the three axis points ``axes_m`` (each moves at ``|ω × e|``, and
    their squares sum to ``2 |ω|²``). NaN where an axis point's speed is."""
    speeds = _smoothed_speeds(times, axes_m, config)
    return np.asarray(np.sqrt(np.sum(np.square(speeds), axis=0) / 2.0))


def _point_speeds(
    times: IntArray, points: FloatArray, tcp_speed: FloatArray, config: DatasetConfig
) -> FloatArray:
    """Smoothed speed (m, k) of each point on the grid of :func:`tcp_speed_m_s`; column 0,
    the TCP, is ``tcp_speed`` (already computed for the detection)."""
    return np.stack([tcp_speed, *_smoothed_speeds(times, points[:, 1:], config)], axis=1)


def _smoothed_speeds(
    times: IntArray, points: FloatArray, config: DatasetConfig
) -> list[FloatArray]:
    """:func:`tcp_speed_m_s` of each of ``points`` (n, k, 3) with the config's smoothing,
    on its grid."""
    return [
        tcp_speed_m_s(
            times,
            points[:, j],
            smoothing_s=config.segment_smoothing_s,
            max_gap_s=config.segment_max_gap_s,
        )[1]
        for j in range(points.shape[1])
    ]


def _noise_scale(
    sigma_m: FloatArray | None, valid: npt.NDArray[np.bool_], name: str = "sigma_m"
) -> FloatArray | None:
    """``sigma_m`` relative to its median over the valid frames; None without it."""
    if sigma_m is None:
        return None
    sigma = np.asarray(sigma_m, dtype=np.float64)
    if sigma.shape != valid.shape:
        raise ProcessingError(f"{name}: expected shape {valid.shape}, got {sigma.shape}")
    bad = valid & ~(sigma > 0)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ProcessingError(
            f"{name}: frame {i} has a position but sigma {float(sigma[i])} (expected > 0)"
        )
    if not valid.any():
        return None
    return np.where(valid, sigma / float(np.median(sigma[valid])), 1.0)


def _displacement(
    times: IntArray,
    positions: FloatArray,
    valid: npt.NDArray[np.bool_],
    start_ns: int,
    end_ns: int,
    lo_ns: int,
    hi_ns: int,
) -> float:
    """Distance (m) between a point's rest positions at ``start_ns`` and ``end_ns``
    (:func:`_position_at`, the rest before the start within ``lo_ns`` and after the end
    within ``hi_ns``); NaN without one of them."""
    p0 = _position_at(times, positions, valid, start_ns, (lo_ns, start_ns))
    p1 = _position_at(times, positions, valid, end_ns, (end_ns, hi_ns))
    return float(np.linalg.norm(p1 - p0))


def _position_at(
    times: IntArray,
    positions: FloatArray,
    valid: npt.NDArray[np.bool_],
    t_ns: int,
    rest_ns: tuple[int, int],
) -> FloatArray:
    """Mean of the valid positions within 100 ms of ``t_ns`` (robust to noise); without
    any, of those within 100 ms of the valid frame in ``rest_ns`` (a time span) nearest to
    ``t_ns`` (NaN without one)."""
    near = valid & (np.abs(times - t_ns) <= 100_000_000)
    if not near.any():
        rest = valid & (times >= rest_ns[0]) & (times <= rest_ns[1])
        if not rest.any():
            return np.full(3, np.nan)
        rest_idx = np.flatnonzero(rest)
        nearest = int(rest_idx[np.argmin(np.abs(times[rest_idx] - t_ns))])
        near = rest & (np.abs(times - times[nearest]) <= 100_000_000)
    return np.asarray(positions[near].mean(axis=0))


def _pauses(
    t_s: FloatArray,
    valid: npt.NDArray[np.bool_],
    grid_s: FloatArray,
    motions: list[tuple[int, int]],
    config: DatasetConfig,
) -> list[npt.NDArray[np.bool_]]:
    """The valid frames of each pause between (and around) the detected motions, each
    trimmed by ``segment_smoothing_s`` at both ends; only pauses with 6 such frames."""
    pad = config.segment_smoothing_s
    bounds = [-np.inf] + [x for a, b in motions for x in (grid_s[a], grid_s[b])] + [np.inf]
    rests = [
        valid & (t_s > lo + pad) & (t_s < hi - pad)
        for lo, hi in zip(bounds[::2], bounds[1::2], strict=True)
    ]
    return [rest for rest in rests if np.count_nonzero(rest) >= 6]


def _rest_noise_m2(
    t_s: FloatArray,
    positions: FloatArray,
    valid: npt.NDArray[np.bool_],
    grid_s: FloatArray,
    motions: list[tuple[int, int]],
    config: DatasetConfig,
) -> float:
    """Variance (m², per axis) of the positions about their mean in the pauses.

    Median over the pauses of :func:`_pauses`; 0 when no pause has 6 valid frames.
    """
    variances = [
        float(np.mean(np.var(positions[rest], axis=0)))
        for rest in _pauses(t_s, valid, grid_s, motions, config)
    ]
    return float(np.median(variances)) if variances else 0.0


def _rest_joint_noise_m2(
    t_s: FloatArray,
    q_rad: FloatArray,
    information: FloatArray,
    known: npt.NDArray[np.bool_],
    grid_s: FloatArray,
    motions: list[tuple[int, int]],
    config: DatasetConfig,
) -> float:
    """The joint angles' noise in the pauses, in the units of their information: the
    median over the pauses of ``Σ rₖᵀ Iₖ rₖ / (7 (n - 1))``, ``r`` the angles about their
    information-weighted mean (so m² per coordinate of a point of weight 1, as
    :func:`_rest_noise_m2`); 0 without a pause of 6 frames."""
    variances = []
    for rest in _pauses(t_s, known, grid_s, motions, config):
        info, q = information[rest], q_rad[rest]
        try:
            mean = np.linalg.solve(info.sum(axis=0), np.einsum("nij,nj->i", info, q))
        except np.linalg.LinAlgError:  # angles that this pause does not determine
            continue
        r = q - mean
        chi2 = float(np.einsum("ni,nij,nj->", r, info, r))
        variances.append(chi2 / (7 * (q.shape[0] - 1)))
    return float(np.median(variances)) if variances else 0.0
