"""Fusion of the points both sensors see, and the measurement noise of each sensor.

The Kinect sees the whole body; the Leap sees the hand (and estimates wrist and elbow).
Five Kinect joints of the recorded arm have a Leap counterpart (:data:`FUSED_POINTS`).
Two fusion rules are offered:

- ``thesis_blend``: p = (1 − c)·p_K + c·p_L with c the Leap hand confidence (the thesis,
  method.md chapter 3);
- ``inverse_variance`` (default): p = (p_K/σ_K² + p_L/σ_L²) / (1/σ_K² + 1/σ_L²), with σ_K
  per joint and tracking state and σ_L from the Leap confidence, the distance to the
  device and how directly the Leap sees the point. This is the minimum-variance
  combination of two independent unbiased measurements, and it is exactly what the
  Kalman smoother does when both measurements enter it (so the smoother uses the same
  variances, measurement by measurement, at each sensor's own time stamps).

Points only one sensor sees pass through with that sensor's variance.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import numpy.typing as npt

from ..capture import KINECT_N_JOINTS, KinectJoint, TrackingState
from ._inputs import finite_points

__all__ = [
    "FUSED_POINTS",
    "LEAP_POINT_SIGMA_FACTOR",
    "OFFSET_COLUMNS",
    "OFFSET_POINTS",
    "fuse_positions",
    "fused_joint_indices",
    "kinect_confidence",
    "kinect_sigma_m",
    "kinect_variance_m2",
    "leap_kinect_offset_m",
    "leap_points_m",
    "leap_variance_m2",
]

FloatArray = npt.NDArray[np.float64]

#: Kinect joint (right arm; ``Left`` for the left arm) and the Leap point measuring it.
FUSED_POINTS: tuple[tuple[str, str], ...] = (
    ("Elbow", "elbow"),
    ("Wrist", "wrist"),
    ("Hand", "palm"),
    ("Thumb", "thumb_tip"),
    ("HandTip", "index_tip"),
)

#: How much noisier each Leap point is than the palm: fingertips are tracked directly,
#: the wrist less so, and the elbow is a model estimate beyond the field of view.
LEAP_POINT_SIGMA_FACTOR: dict[str, float] = {
    "elbow": 8.0,
    "wrist": 1.5,
    "palm": 1.0,
    "thumb_tip": 1.2,
    "index_tip": 1.2,
}

#: Position along the kinematic chain (0 spine ... 1 hand tip) of every Kinect joint:
#: Kinect v2 joint noise grows from the trunk toward the extremities.
_CHAIN = np.zeros(KINECT_N_JOINTS)
for _name, _f in {
    "Neck": 0.1,
    "Head": 0.15,
    "SpineShoulder": 0.05,
    "Shoulder": 0.2,
    "Elbow": 0.4,
    "Wrist": 0.6,
    "Hand": 0.8,
    "HandTip": 1.0,
    "Thumb": 1.0,
    "Hip": 0.1,
    "Knee": 0.3,
    "Ankle": 0.45,
    "Foot": 0.55,
}.items():
    for _side in ("", "Left", "Right"):
        if _name + _side in KinectJoint.__members__:
            _CHAIN[KinectJoint[_name + _side]] = _f


def fused_joint_indices(arm: Literal["right", "left"] = "right") -> tuple[int, ...]:
    """Kinect joint indices of :data:`FUSED_POINTS` for one arm.

    Examples
    --------
    >>> fused_joint_indices("right")
    (9, 10, 11, 24, 23)
    """
    side = "Right" if arm == "right" else "Left"
    return tuple(int(KinectJoint[name + side]) for name, _ in FUSED_POINTS)


def kinect_sigma_m(*, spine_m: float, hand_m: float) -> FloatArray:
    """Per-joint standard deviation (25,) of a Tracked Kinect joint, metres."""
    return spine_m + (hand_m - spine_m) * _CHAIN


def kinect_variance_m2(
    tracking_state: npt.NDArray[np.uint8],
    *,
    spine_m: float = 0.005,
    hand_m: float = 0.025,
    inferred_factor: float = 3.0,
) -> FloatArray:
    """Measurement variance of Kinect joints from their tracking states.

    Parameters
    ----------
    tracking_state : ndarray of shape (n, 25), uint8
        0 NotTracked, 1 Inferred, 2 Tracked.
    spine_m, hand_m : float
        Standard deviation of a Tracked joint at the spine and at the hand tip; joints
        in between interpolate along the chain.
    inferred_factor : float
        An Inferred joint's standard deviation is this many times larger.

    Returns
    -------
    var_m2 : ndarray of shape (n, 25)
        Per coordinate, m²; ``inf`` where NotTracked.
    """
    state = np.asarray(tracking_state)
    sigma = kinect_sigma_m(spine_m=spine_m, hand_m=hand_m)
    if (
        state.dtype == np.uint8
        and state.ndim == 2
        and state.shape[1] == sigma.size
        and (
            state.shape[0] >= 256  # not for the online processor's single frames
        )
    ):
        # the same expression on every possible state (256, 25), then one gather from
        # it (a third of the CPU of the per-element where / multiply / square / where)
        table = _variance_table(np.arange(256)[:, None], sigma, inferred_factor).ravel()
        idx = state.astype(np.intp)
        idx *= sigma.size
        idx += np.arange(sigma.size)
        return table[idx]
    return _variance_table(state, sigma, inferred_factor)


def _variance_table(state: npt.NDArray[np.integer], sigma: FloatArray, factor: float) -> FloatArray:
    f = np.where(state == TrackingState.Inferred, factor, 1.0)
    var = (sigma[None, :] * f) ** 2
    out: FloatArray = np.where(state == TrackingState.NotTracked, np.inf, var)
    return out


def kinect_confidence(tracking_state: npt.NDArray[np.uint8]) -> FloatArray:
    """Confidence of Kinect joints: Tracked 1, Inferred 0.5, NotTracked 0."""
    state = np.asarray(tracking_state)
    if state.dtype == np.uint8:  # a gather from every possible state (np.select: 4x CPU)
        return _CONFIDENCE_OF_STATE[state]
    return np.select(
        [state == TrackingState.Tracked, state == TrackingState.Inferred], [1.0, 0.5], 0.0
    )


_CONFIDENCE_OF_STATE = np.zeros(256)
_CONFIDENCE_OF_STATE[TrackingState.Tracked] = 1.0
_CONFIDENCE_OF_STATE[TrackingState.Inferred] = 0.5
_CONFIDENCE_OF_STATE.flags.writeable = False


def leap_points_m(
    palm_position_m: FloatArray,
    wrist_m: FloatArray,
    elbow_m: FloatArray,
    finger_tips_m: FloatArray,
) -> FloatArray:
    """The Leap points of :data:`FUSED_POINTS`, stacked in that order.

    Parameters
    ----------
    palm_position_m, wrist_m, elbow_m : ndarray of shape (n, 3)
    finger_tips_m : ndarray of shape (n, 5, 3)
        Thumb ... pinky tips.

    Returns
    -------
    points_m : ndarray of shape (n, 5, 3)
        Elbow, wrist, palm, thumb tip, index tip; same frame as the inputs.
    """
    tips = np.asarray(finger_tips_m, float)
    return np.stack(
        [
            np.asarray(elbow_m, float),
            np.asarray(wrist_m, float),
            np.asarray(palm_position_m, float),
            tips[:, 0],
            tips[:, 1],
        ],
        axis=1,
    )


def leap_variance_m2(
    confidence: FloatArray,
    points_leap_m: FloatArray,
    *,
    sigma_m: float = 0.002,
    best_range_m: float = 0.3,
) -> FloatArray:
    """Measurement variance of the Leap points of :data:`FUSED_POINTS`.

    σ = sigma_m · point factor · (1 + 2(1 − c)) · (1 + max(0, r − best_range_m)/best_range_m),
    with c the hand confidence and r the distance of the point from the device.

    Parameters
    ----------
    confidence : ndarray of shape (n,)
        Hand confidence in [0, 1]; 0 = hand absent.
    points_leap_m : ndarray of shape (n, 5, 3)
        The points in the ``leap`` frame (for the range).
    sigma_m : float
        Standard deviation of the palm of a confident hand in the sweet spot.
    best_range_m : float
        Beyond this distance the noise grows linearly.

    Returns
    -------
    var_m2 : ndarray of shape (n, 5)
        Per coordinate, m²; ``inf`` where absent or NaN.
    """
    c = np.clip(np.asarray(confidence, float), 0.0, 1.0)
    pts = np.asarray(points_leap_m, float)
    factor = np.array([LEAP_POINT_SIGMA_FACTOR[name] for _, name in FUSED_POINTS])
    x, y, z = pts[..., 0], pts[..., 1], pts[..., 2]
    r = np.sqrt(x * x + y * y + z * z)  # np.linalg.norm(axis=-1), without its slow reduce
    range_factor = 1.0 + np.maximum(0.0, r - best_range_m) / best_range_m
    sigma = sigma_m * factor[None, :] * (1.0 + 2.0 * (1.0 - c))[:, None] * range_factor
    ok = (c[:, None] > 0) & finite_points(pts)
    return np.where(ok, sigma**2, np.inf)


def fuse_positions(
    kinect_m: FloatArray,
    kinect_var_m2: FloatArray,
    leap_m: FloatArray,
    leap_var_m2: FloatArray,
    *,
    leap_confidence: FloatArray | None = None,
    method: Literal["inverse_variance", "thesis_blend"] = "inverse_variance",
) -> tuple[FloatArray, FloatArray]:
    """Fuse simultaneous Kinect and Leap measurements of the same points.

    Parameters
    ----------
    kinect_m, leap_m : ndarray of shape (..., 3)
        The same points in one frame (``kinect``), NaN where missing.
    kinect_var_m2, leap_var_m2 : ndarray of shape (...)
        Per-coordinate variances; ``inf`` where missing.
    leap_confidence : ndarray of shape (...), optional
        Blend weight c of ``thesis_blend`` (required for it).
    method : {"inverse_variance", "thesis_blend"}

    Returns
    -------
    fused_m : ndarray of shape (..., 3)
        NaN where neither sensor has the point.
    fused_var_m2 : ndarray of shape (...)
        Variance of the fused value (``inf`` where missing).

    Examples
    --------
    >>> import numpy as np
    >>> p, v = fuse_positions(np.array([0.0, 0, 0]), np.array(4.0),
    ...                       np.array([1.0, 0, 0]), np.array(1.0))
    >>> p.tolist(), float(v)
    ([0.8, 0.0, 0.0], 0.8)
    """
    pk = np.asarray(kinect_m, float)
    pl = np.asarray(leap_m, float)
    vk = np.where(np.all(np.isfinite(pk), axis=-1), np.asarray(kinect_var_m2, float), np.inf)
    vl = np.where(np.all(np.isfinite(pl), axis=-1), np.asarray(leap_var_m2, float), np.inf)
    has_k, has_l = np.isfinite(vk), np.isfinite(vl)
    both = has_k & has_l
    pk0 = np.where(has_k[..., None], pk, 0.0)
    pl0 = np.where(has_l[..., None], pl, 0.0)
    if method == "thesis_blend":
        if leap_confidence is None:
            raise ValueError("fuse_positions: method 'thesis_blend' needs leap_confidence")
        c = np.clip(np.asarray(leap_confidence, float), 0.0, 1.0)
        c = np.where(both, c, np.where(has_l, 1.0, 0.0))
        fused = (1.0 - c)[..., None] * pk0 + c[..., None] * pl0
        with np.errstate(invalid="ignore"):
            var = np.where(has_k, (1 - c) ** 2 * np.where(has_k, vk, 0.0), 0.0) + np.where(
                has_l, c**2 * np.where(has_l, vl, 0.0), 0.0
            )
    elif method == "inverse_variance":
        wk = np.where(has_k, 1.0 / vk, 0.0)
        wl = np.where(has_l, 1.0 / vl, 0.0)
        total = wk + wl
        with np.errstate(invalid="ignore", divide="ignore"):
            fused = (wk[..., None] * pk0 + wl[..., None] * pl0) / total[..., None]
            var = 1.0 / total
    else:
        raise ValueError(
            f"fuse_positions: unknown method {method!r} (expected 'inverse_variance' or "
            "'thesis_blend')"
        )
    none = ~(has_k | has_l)
    fused = np.where(none[..., None], np.nan, fused)
    var = np.where(none, np.inf, var)
    return fused, var


#: The Leap points of :data:`FUSED_POINTS` that :func:`leap_kinect_offset_m` compares (the
#: Leap's elbow is a guess from the forearm's direction, not a measurement).
OFFSET_POINTS: tuple[str, ...] = ("wrist", "palm", "thumb_tip", "index_tip")
#: Their places in :data:`FUSED_POINTS`.
OFFSET_COLUMNS: tuple[int, ...] = tuple(
    [name for _, name in FUSED_POINTS].index(name) for name in OFFSET_POINTS
)


#: Leap samples :func:`leap_kinect_offset_m` uses at most (23 s at 110 Hz; a longer
#: session's evenly spread). All of a 10-minute session's 66k took 28 ms, a quarter of its
#: processing; these 1.3 ms (10000: 4.6 ms). The value stays within 0.6 mm of all samples'
#: (synthetic 10-minute seeds 3 and 4: 0.08 and 0.09 mm with the true calibration, 0.54
#: and 0.26 mm with these; with leap2kinect shifted 5 cm, 49.98 and 49.96 mm, 50.05 and
#: 50.06 mm), against the centimetres that ``max_leap_kinect_offset_m`` tells apart.
_OFFSET_MAX_SAMPLES = 2_500


def leap_kinect_offset_m(
    kinect_time_ns: npt.NDArray[np.int64],
    kinect_m: FloatArray,
    kinect_conf: FloatArray,
    leap_time_ns: npt.NDArray[np.int64],
    leap_m: FloatArray,
    *,
    arm: Literal["right", "left"],
    max_dt_ns: float,
) -> float:
    """How far the Leap's hand lies from the Kinect's: the length of the median (per axis)
    of ``leap − kinect`` over the points of :data:`OFFSET_POINTS` and every Leap sample with
    a Tracked Kinect sample of the point within ``max_dt_ns``. Both in the ``kinect`` frame.

    The median leaves the noise out: with the right ``leap2kinect`` it is what separates
    the two sensors' ideas of the same points (millimetres to a few centimetres); a wrong
    calibration adds its error there. NaN without such pairs. At most
    ``_OFFSET_MAX_SAMPLES`` Leap samples, evenly spread, are used.

    Parameters
    ----------
    kinect_time_ns : ndarray of shape (n,), sorted
    kinect_m : ndarray of shape (n, 25, 3)
    kinect_conf : ndarray of shape (n, 25)
        :func:`kinect_confidence` (1: Tracked).
    leap_time_ns : ndarray of shape (m,), on the Kinect's clock
    leap_m : ndarray of shape (m, 5, 3)
        :data:`FUSED_POINTS` order, NaN where the hand was not seen.
    arm : {"right", "left"}
    max_dt_ns : float
        Largest time between a Leap sample and its Kinect sample.
    """
    k_time = np.asarray(kinect_time_ns, np.int64)
    l_time = np.asarray(leap_time_ns, np.int64)
    if k_time.size == 0 or l_time.size == 0:
        return float("nan")
    leap_m = np.asarray(leap_m, float)
    if l_time.size > _OFFSET_MAX_SAMPLES:  # evenly spread over the session
        pick = np.linspace(0, l_time.size - 1, _OFFSET_MAX_SAMPLES).astype(np.int64)
        l_time, leap_m = l_time[pick], leap_m[pick]
    nxt = np.clip(np.searchsorted(k_time, l_time), 0, k_time.size - 1)
    prv = np.clip(nxt - 1, 0, k_time.size - 1)
    near = np.where(np.abs(k_time[nxt] - l_time) < np.abs(l_time - k_time[prv]), nxt, prv)
    close = np.abs(k_time[near] - l_time) <= max_dt_ns
    cols = list(OFFSET_COLUMNS)
    joints = np.array([fused_joint_indices(arm)[c] for c in cols])[None, :]
    kinect = np.asarray(kinect_m, float)[near[:, None], joints]  # (m, 4, 3)
    tracked = np.asarray(kinect_conf, float)[near[:, None], joints] >= 1.0
    diff = leap_m[:, cols] - kinect
    ok = close[:, None] & tracked & np.isfinite(diff.sum(axis=2))  # both finite
    if not ok.any():
        return float("nan")
    return float(np.linalg.norm(np.median(diff[ok], axis=0)))
