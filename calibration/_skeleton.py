"""leap2kinect without a checkerboard: the points both sensors see on the hand over a session.

Correspondences (right arm; ``arm="left"`` takes the Kinect's left joints):

============  =====================  ==============================
point         Kinect joint           Leap
============  =====================  ==============================
``wrist``     WristRight             ``wrist_m``
``hand``      HandRight              ``palm_position_m``
``thumb``     ThumbRight             thumb tip (``finger_tips_m[:, 0]``)
``hand_tip``  HandTipRight           index tip (``finger_tips_m[:, 1]``)
============  =====================  ==============================

The Leap is interpolated onto the Kinect frames after the clock offset (see
:mod:`._clock_offset` for its direction), then a robust weighted rigid fit is made:
RANSAC over minimal triples (or the given checkerboard result) as the start, then IRLS
with Tukey biweights and a noise scale per point type, prior weights from the Kinect
tracking state (Inferred low, NotTracked out) times the Leap hand confidence. The
spread is the RMS deviation of the fits of ``skeleton_block_s`` time blocks from the
estimate, the analogue of the checkerboard's spread over views.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from .. import __version__
from ..capture import KinectJoint, TrackingState
from ..configs import CalibrationConfig
from ._clock_offset import ClockOffset, estimate_clock_offset, interpolate_points
from ._errors import CalibrationError
from ._rigid import robust_rigid_fit, weighted_rigid_fit

__all__ = [
    "SKELETON_POINTS",
    "SkeletonCalibration",
    "calibrate_from_skeleton",
    "kinect_skeleton_points",
    "leap_skeleton_points",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

#: The point types paired between the sensors, in the order of every per-point array.
SKELETON_POINTS = ("wrist", "hand", "thumb", "hand_tip")


def _frozen(a: Any) -> FloatArray:
    arr = np.array(a, dtype=np.float64, copy=True)
    arr.flags.writeable = False
    return arr


def _rotation_angle_deg(r: FloatArray) -> float:
    return math.degrees(math.acos(float(np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0))))


@dataclass(frozen=True, slots=True)
class SkeletonCalibration:
    """leap2kinect and the clock offset from skeleton streams, with the evidence.

    Attributes
    ----------
    leap2kinect : ndarray of shape (4, 4)
        Takes points from the ``leap`` to the ``kinect`` frame, metres; det(R) = +1.
    clock : ClockOffset
        Leap device time → Kinect device time.
    spread_mm, spread_deg : float
        RMS deviation of the ``blocks``' own fits from the estimate (Leap origin in mm,
        rotation angle in degrees); the standard error is about
        ``spread / sqrt(len(blocks))``. NaN with fewer than 2 blocks.
    residual_rms_mm, residual_median_mm : tuple of float
        Per point type (``point_names``): RMS distance of the inlier pairs and median
        distance of all pairs under the estimate, mm.
    point_names : tuple of str
    n_correspondences : int
        Pairs (frame × point type) that entered the fit.
    inlier_fraction : float
        Fraction of them that kept a non-zero robust weight.
    n_kinect_frames, n_leap_frames : int
    blocks : tuple of str
        Time blocks of the spread, ``"<start>-<end> s"`` from the first Kinect frame.
    block_deviation_mm, block_deviation_deg : tuple of float
    initial_leap2kinect : ndarray of shape (4, 4) or None
        The start given (e.g. a checkerboard result) when refining.
    change_from_initial_mm, change_from_initial_deg : float
        How far the estimate moved from it (NaN without one).
    converged : bool
    message : str
    method : str
        ``"skeleton"`` or ``"skeleton-refined"`` (started from a given transform).
    software_version : str
    """

    leap2kinect: FloatArray
    clock: ClockOffset
    spread_mm: float
    spread_deg: float
    residual_rms_mm: tuple[float, ...]
    residual_median_mm: tuple[float, ...]
    point_names: tuple[str, ...] = SKELETON_POINTS
    n_correspondences: int = 0
    inlier_fraction: float = math.nan
    n_kinect_frames: int = 0
    n_leap_frames: int = 0
    blocks: tuple[str, ...] = ()
    block_deviation_mm: tuple[float, ...] = ()
    block_deviation_deg: tuple[float, ...] = ()
    initial_leap2kinect: FloatArray | None = None
    change_from_initial_mm: float = math.nan
    change_from_initial_deg: float = math.nan
    converged: bool = True
    message: str = ""
    method: str = "skeleton"
    software_version: str = field(default=__version__)

    def __post_init__(self) -> None:
        for name in ("leap2kinect", "initial_leap2kinect"):
            value = getattr(self, name)
            if value is None:
                continue
            arr = _frozen(value)
            if arr.shape != (4, 4):
                raise ValueError(f"{name}: expected a 4x4 transform, got shape {arr.shape}")
            object.__setattr__(self, name, arr)

    @property
    def clock_offset_ns(self) -> int:
        """``kinect_device_ns − leap_device_ns`` at ``clock.reference_leap_ns``."""
        return self.clock.offset_ns

    def residuals_mm(self) -> Mapping[str, float]:
        """RMS inlier residual per point type, mm."""
        return dict(zip(self.point_names, self.residual_rms_mm, strict=True))

    def to_json(self) -> dict[str, Any]:
        """The JSON summary printed by ``armcap calibrate skeleton --json``."""
        return {
            "leap2kinect": self.leap2kinect.tolist(),
            "spread_mm": float(self.spread_mm),
            "spread_deg": float(self.spread_deg),
            "clock_offset_ns": int(self.clock.offset_ns),
            "clock_drift_ppm": float(self.clock.drift_ppm),
            "clock_reference_leap_ns": int(self.clock.reference_leap_ns),
            "residual_rms_mm": {k: float(v) for k, v in self.residuals_mm().items()},
            "n_correspondences": int(self.n_correspondences),
            "inlier_fraction": float(self.inlier_fraction),
            "converged": bool(self.converged),
            "message": self.message,
        }


# -- the points ------------------------------------------------------------------------------


def kinect_skeleton_points(
    positions_m: npt.ArrayLike,
    tracking_state: npt.ArrayLike,
    *,
    arm: Literal["right", "left"] = "right",
) -> tuple[FloatArray, npt.NDArray[np.uint8]]:
    """The Kinect's wrist, hand, thumb and hand tip (``SKELETON_POINTS`` order).

    Parameters
    ----------
    positions_m : ndarray of shape (n, 25, 3)
        ``kinect`` frame.
    tracking_state : ndarray of shape (n, 25)
    arm : {"right", "left"}

    Returns
    -------
    points_m : ndarray of shape (n, 4, 3)
        NaN where NotTracked.
    states : ndarray of shape (n, 4), uint8
    """
    pos = np.asarray(positions_m, dtype=np.float64)
    state = np.asarray(tracking_state)
    if pos.ndim != 3 or pos.shape[1:] != (25, 3) or state.shape != pos.shape[:2]:
        raise CalibrationError(
            f"kinect: expected positions (n, 25, 3) and tracking states (n, 25), got "
            f"{pos.shape} and {state.shape}"
        )
    side = "Right" if arm == "right" else "Left"
    joints = [KinectJoint[f"{j}{side}"] for j in ("Wrist", "Hand", "Thumb", "HandTip")]
    points = pos[:, joints].copy()
    states = state[:, joints].astype(np.uint8)
    points[states == TrackingState.NotTracked] = np.nan
    return points, states


def leap_skeleton_points(
    wrist_m: npt.ArrayLike, palm_position_m: npt.ArrayLike, finger_tips_m: npt.ArrayLike
) -> FloatArray:
    """The Leap's wrist, palm, thumb tip and index tip (``SKELETON_POINTS`` order).

    Parameters
    ----------
    wrist_m, palm_position_m : ndarray of shape (m, 3)
        ``leap`` frame, metres.
    finger_tips_m : ndarray of shape (m, 5, 3)
        Thumb ... pinky.

    Returns
    -------
    ndarray of shape (m, 4, 3)
    """
    tips = np.asarray(finger_tips_m, dtype=np.float64)
    if tips.ndim != 3 or tips.shape[1:] != (5, 3):
        raise CalibrationError(f"leap: finger_tips_m must be (m, 5, 3), got {tips.shape}")
    return np.stack(
        [
            np.asarray(wrist_m, dtype=np.float64),
            np.asarray(palm_position_m, dtype=np.float64),
            tips[:, 0],
            tips[:, 1],
        ],
        axis=1,
    )


# -- the fit ---------------------------------------------------------------------------------


def _ransac(
    src: FloatArray,
    dst: FloatArray,
    prior: FloatArray,
    *,
    iterations: int,
    threshold_m: float,
    rng: np.random.Generator,
) -> FloatArray:
    """Rigid fit of the minimal triple with the largest weighted inlier support."""
    n = src.shape[0]
    best, best_score = weighted_rigid_fit(src, dst, prior), -1.0
    p = prior / prior.sum()
    for _ in range(iterations):
        idx = rng.choice(n, size=3, replace=False, p=p)
        a, b = src[idx], dst[idx]
        # degenerate (nearly collinear or tiny) triples give no rotation
        area = np.linalg.norm(np.cross(a[1] - a[0], a[2] - a[0]))
        if area < 1e-4:
            continue
        fit = weighted_rigid_fit(a, b)
        r = np.linalg.norm(src @ fit[:3, :3].T + fit[:3, 3] - dst, axis=1)
        score = float(prior[r < threshold_m].sum())
        if score > best_score:
            best, best_score = fit, score
    inl = np.linalg.norm(src @ best[:3, :3].T + best[:3, 3] - dst, axis=1) < threshold_m
    if inl.sum() >= 3:
        best = weighted_rigid_fit(src[inl], dst[inl], prior[inl])
    return best


def _check_times(name: str, times: npt.ArrayLike, n: int) -> IntArray:
    t = np.asarray(times)
    if t.shape != (n,) or not np.issubdtype(t.dtype, np.integer):
        raise CalibrationError(
            f"{name}: expected {n} int nanosecond time stamps, got dtype {t.dtype} shape {t.shape}"
        )
    return t.astype(np.int64)


def calibrate_from_skeleton(
    kinect_time_ns: npt.ArrayLike,
    kinect_positions_m: npt.ArrayLike,
    kinect_tracking_state: npt.ArrayLike,
    leap_time_ns: npt.ArrayLike,
    leap_points_m: npt.ArrayLike,
    leap_confidence: npt.ArrayLike,
    *,
    clock_offset_ns: int | ClockOffset | None = None,
    initial_leap2kinect: npt.ArrayLike | None = None,
    kinect_host_time_ns: npt.ArrayLike | None = None,
    leap_host_time_ns: npt.ArrayLike | None = None,
    arm: Literal["right", "left"] = "right",
    rng: np.random.Generator | None = None,
    config: CalibrationConfig | None = None,
) -> SkeletonCalibration:
    """Estimate (or refine) leap2kinect and the clock offset from the hand seen by both sensors.

    Parameters
    ----------
    kinect_time_ns : ndarray of shape (n,), int
        Kinect device time stamps, strictly increasing.
    kinect_positions_m : ndarray of shape (n, 25, 3)
        ``kinect`` frame, NaN where NotTracked.
    kinect_tracking_state : ndarray of shape (n, 25)
        TrackingState per joint.
    leap_time_ns : ndarray of shape (m,), int
        Leap device time stamps, strictly increasing.
    leap_points_m : ndarray of shape (m, 4, 3)
        Wrist, palm, thumb tip, index tip in the ``leap`` frame
        (:func:`leap_skeleton_points`), NaN where the hand is absent.
    leap_confidence : ndarray of shape (m,)
        Hand confidence in [0, 1] (0: absent).
    clock_offset_ns : int or ClockOffset, optional
        ``kinect − leap`` device time (see :class:`ClockOffset`); default: estimated from
        hand speeds and refined by the positions.
    initial_leap2kinect : ndarray of shape (4, 4), optional
        A start, e.g. a checkerboard result, which is then refined (no RANSAC).
    kinect_host_time_ns, leap_host_time_ns : ndarray of shape (n,) and (m,), optional
        Host arrival times; their difference to the device times gives a prior for the
        clock offset, searched within ``± clock_search_window_s``. Without them every
        lag that leaves enough overlap is searched.
    arm : {"right", "left"}
        Whose Kinect joints pair with the Leap hand.
    rng : numpy.random.Generator, optional
        For RANSAC; default a generator seeded with 0 (deterministic).
    config : CalibrationConfig, optional

    Returns
    -------
    SkeletonCalibration

    Raises
    ------
    CalibrationError
        Bad shapes, the Leap never saw the hand, or fewer than
        ``skeleton_min_correspondences`` pairs after aligning the clocks.
    """
    cfg = config or CalibrationConfig()
    kp, states = kinect_skeleton_points(kinect_positions_m, kinect_tracking_state, arm=arm)
    n = kp.shape[0]
    kt = _check_times("kinect", kinect_time_ns, n)
    lp = np.asarray(leap_points_m, dtype=np.float64)
    if lp.ndim != 3 or lp.shape[1:] != (len(SKELETON_POINTS), 3):
        raise CalibrationError(
            f"leap: points must be (m, {len(SKELETON_POINTS)}, 3) "
            f"({', '.join(SKELETON_POINTS)}), got {lp.shape}"
        )
    m = lp.shape[0]
    lt = _check_times("leap", leap_time_ns, m)
    conf = np.asarray(leap_confidence, dtype=np.float64)
    if conf.shape != (m,):
        raise CalibrationError(f"leap: confidence must be ({m},), got {conf.shape}")
    if n < 2 or m < 2:
        raise CalibrationError(f"need at least 2 frames per sensor, got Kinect {n}, Leap {m}")
    seen = np.all(np.isfinite(lp), axis=(1, 2)) & (conf > 0)
    if not seen.any():
        present = int(np.count_nonzero(conf > 0))
        if present == 0:
            raise CalibrationError(f"leap: the hand is never seen in the {m} Leap frames")
        finite = np.all(np.isfinite(lp[conf > 0]), axis=2)  # (present, points)
        missing = [name for j, name in enumerate(SKELETON_POINTS) if not finite[:, j].any()]
        why = (
            f"{', '.join(missing)} missing in every frame; a recording without arm data?"
            if missing
            else "each frame misses one of them"
        )
        raise CalibrationError(
            f"leap: the hand is seen in {present} of {m} Leap frames, but never with all of "
            f"{', '.join(SKELETON_POINTS)} ({why})"
        )
    lp = np.where(seen[:, None, None], lp, np.nan)
    conf = np.where(seen, conf, 0.0)
    if not np.isfinite(kp).any():
        raise CalibrationError(f"kinect: the {arm} hand is never tracked in the {n} frames")

    kinect_w = np.where(
        states == TrackingState.Tracked,
        1.0,
        np.where(states == TrackingState.Inferred, cfg.skeleton_inferred_weight, 0.0),
    )
    kinect_w[~np.all(np.isfinite(kp), axis=2)] = 0.0

    # -- the clocks
    if isinstance(clock_offset_ns, ClockOffset):
        clock = clock_offset_ns
    elif clock_offset_ns is not None:
        clock = ClockOffset(
            offset_ns=int(clock_offset_ns),
            reference_leap_ns=int(lt[0]),
            method="given",
            message="given",
        )
    else:
        prior = None
        if kinect_host_time_ns is not None and leap_host_time_ns is not None:
            kh = _check_times("kinect host", kinect_host_time_ns, n)
            lh = _check_times("leap host", leap_host_time_ns, m)
            prior = int(np.median(kt - kh) - np.median(lt - lh))
        tracked = np.where((states == TrackingState.Tracked)[..., None], kp, np.nan)
        clock = estimate_clock_offset(
            kt,
            tracked,
            lt,
            lp,
            initial_offset_ns=prior,
            leap_weights=conf,
            config=cfg,
        )

    # -- the pairs
    leap_at_kinect = interpolate_points(
        clock.leap_ns_from_kinect_ns(kt),
        lt,
        np.concatenate([lp, np.broadcast_to(conf[:, None, None], (m, lp.shape[1], 1))], axis=2),
        max_gap_s=cfg.skeleton_max_leap_gap_s,
    )
    valid = (kinect_w > 0) & np.all(np.isfinite(leap_at_kinect), axis=2)
    valid &= leap_at_kinect[..., 3] > 0
    n_pairs = int(valid.sum())
    if n_pairs < max(cfg.skeleton_min_correspondences, 3):
        raise CalibrationError(
            f"only {n_pairs} Kinect/Leap point pairs at aligned times (need "
            f"{cfg.skeleton_min_correspondences}, skeleton_min_correspondences): "
            f"{int(seen.sum())} of {m} Leap frames see the hand, clock offset "
            f"{clock.offset_ns} ns ({clock.method})"
        )
    src = leap_at_kinect[..., :3][valid]
    dst = kp[valid]
    groups = np.broadcast_to(np.arange(len(SKELETON_POINTS)), valid.shape)[valid]
    frame_of_pair = np.broadcast_to(np.arange(n)[:, None], valid.shape)[valid]
    prior_w = kinect_w[valid] * leap_at_kinect[..., 3][valid]

    initial = None
    if initial_leap2kinect is not None:
        initial = np.asarray(initial_leap2kinect, dtype=np.float64)
        if initial.shape != (4, 4):
            raise CalibrationError(
                f"initial_leap2kinect: expected a 4x4 transform, got {initial.shape}"
            )
        start = initial
    else:
        start = _ransac(
            src,
            dst,
            prior_w,
            iterations=cfg.skeleton_ransac_iterations,
            threshold_m=cfg.skeleton_ransac_threshold_m,
            rng=rng if rng is not None else np.random.default_rng(0),
        )
    fit = robust_rigid_fit(
        src, dst, prior_w, groups=groups, tukey_sigmas=cfg.skeleton_tukey_sigmas, initial=start
    )
    leap2kinect = fit.source2target
    inlier = fit.weights > 0
    rms = []
    med = []
    for g in range(len(SKELETON_POINTS)):
        sel = groups == g
        r = fit.residuals_m[sel & inlier]
        rms.append(float(np.sqrt(np.mean(r**2)) * 1e3) if r.size else math.nan)
        med.append(float(np.median(fit.residuals_m[sel]) * 1e3) if sel.any() else math.nan)

    # -- the spread over time blocks
    block_ns = int(cfg.skeleton_block_s * 1e9)
    block_of_pair = (kt[frame_of_pair] - kt[0]) // block_ns
    names: list[str] = []
    dev_mm: list[float] = []
    dev_deg: list[float] = []
    for b in np.unique(block_of_pair):
        sel = (block_of_pair == b) & inlier
        if sel.sum() < 30:
            continue
        f = weighted_rigid_fit(src[sel], dst[sel], fit.weights[sel])
        names.append(f"{b * cfg.skeleton_block_s:g}-{(b + 1) * cfg.skeleton_block_s:g} s")
        dev_mm.append(float(np.linalg.norm(f[:3, 3] - leap2kinect[:3, 3]) * 1e3))
        dev_deg.append(_rotation_angle_deg(f[:3, :3].T @ leap2kinect[:3, :3]))
    spread_mm = float(np.sqrt(np.mean(np.square(dev_mm)))) if len(dev_mm) >= 2 else math.nan
    spread_deg = float(np.sqrt(np.mean(np.square(dev_deg)))) if len(dev_deg) >= 2 else math.nan

    change_mm = change_deg = math.nan
    if initial is not None:
        change_mm = float(np.linalg.norm(initial[:3, 3] - leap2kinect[:3, 3]) * 1e3)
        change_deg = _rotation_angle_deg(initial[:3, :3].T @ leap2kinect[:3, :3])
    inlier_fraction = float(inlier.mean())
    problems = []
    if not clock.converged:
        problems.append(f"clock offset: {clock.message}")
    if inlier_fraction < 0.5:
        problems.append(f"only {inlier_fraction:.0%} of the pairs are inliers")
    summary = (
        f"{n_pairs} pairs, {inlier_fraction:.1%} inliers, residual RMS "
        + ", ".join(f"{p} {v:.1f}" for p, v in zip(SKELETON_POINTS, rms, strict=True))
        + f" mm; clock offset {clock.offset_ns} ns ({clock.method})"
    )
    return SkeletonCalibration(
        leap2kinect=leap2kinect,
        clock=clock,
        spread_mm=spread_mm,
        spread_deg=spread_deg,
        residual_rms_mm=tuple(rms),
        residual_median_mm=tuple(med),
        n_correspondences=n_pairs,
        inlier_fraction=inlier_fraction,
        n_kinect_frames=n,
        n_leap_frames=m,
        blocks=tuple(names),
        block_deviation_mm=tuple(dev_mm),
        block_deviation_deg=tuple(dev_deg),
        initial_leap2kinect=initial,
        change_from_initial_mm=change_mm,
        change_from_initial_deg=change_deg,
        converged=not problems,
        message="; ".join(problems + [summary]),
        method="skeleton-refined" if initial is not None else "skeleton",
    )
