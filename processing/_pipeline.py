"""The offline processing pipeline: raw Kinect (+ Leap) arrays in, fused and derived arrays out.

Stages (all vectorised over frames and joints; the only Python loops run over the 25
joints or over a handful of iterations):

1. :func:`align_session`: drop duplicated and out-of-order stamps, fit each device clock
   to the host clock, pin the Leap clock to the Kinect's with the calibration clock
   offset (or estimate the Leap's lag from the data), move the Leap points into the
   ``kinect`` frame with ``leap2kinect``, attach each measurement's variance.
2. Fusion and smoothing in one banded solve (:func:`~armcap.processing.smooth_banded`) on
   the output grid (Kinect times or a fixed rate): every Kinect joint sample and every
   Leap sample of the five shared points enters with its inverse variance at its own
   time (``fusion = "inverse_variance"``), or the Leap is first blended into the Kinect
   frames by the thesis rule (``"thesis_blend"``). Outliers are gated by chi-square.
3. Coverage: a joint sample is *measured* when a measurement lies within half a Kinect
   period, *interpolated* (flagged) when it lies in a gap of at most ``max_gap_s``, and
   NaN otherwise.
4. Derived quantities: body frame, TCP pose in the body frame, arm angle.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from ..capture import KINECT_N_JOINTS, KinectJoint, transform_points
from ..configs import ProcessingConfig
from ._alignment import (
    ClockFit,
    TimeStampReport,
    check_time_stamps,
    estimate_lag_ns,
    fit_clock,
    leap_clock_from_offset,
    measure_rate_hz,
    output_times_ns,
    resample_linear,
)
from ._derived import (
    TRUNK_JOINTS,
    arm_angles_rad,
    body2kinect_frames,
    tcp_poses_in_body,
    trunk_body_frames,
)
from ._errors import MissingCalibrationError, ProcessingError
from ._fusion import (
    fuse_positions,
    fused_joint_indices,
    kinect_confidence,
    kinect_sigma_m,
    kinect_variance_m2,
    leap_points_m,
    leap_variance_m2,
)
from ._inputs import kinect_input, leap_input
from ._kalman import Measurements, smooth_banded, state_dim

__all__ = [
    "TORSO_JOINTS",
    "AlignedSession",
    "FrameFlag",
    "JointFlag",
    "ProcessedSession",
    "ProcessingSummary",
    "align_session",
    "derive_session",
    "joint_process_noise",
    "process_session",
    "smooth_session",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]


class JointFlag(enum.IntFlag):
    """Per joint and frame (``/fused/joints`` ``flags``: bits 0 and 1 as in the schema)."""

    INTERPOLATED = 1
    OUTLIER_REPLACED = 2
    LEAP = 4


class FrameFlag(enum.IntFlag):
    """Per output frame."""

    KINECT_ONLY = 1
    LEAP_HAND = 2
    BODY_INVALID = 4
    TCP_INVALID = 8
    ARM_ANGLE_INVALID = 16
    INTERPOLATED = 32
    OUTLIER = 64


def _frozen(arr: Any) -> Any:
    a = np.asarray(arr)
    a.flags.writeable = False
    return a


@dataclass(frozen=True)
class AlignedSession:
    """Both streams on the host time base, the Leap points in the ``kinect`` frame.

    Attributes
    ----------
    kinect_time_ns : ndarray of shape (n,), int64
    kinect_m : ndarray of shape (n, 25, 3)
    kinect_var_m2, kinect_conf : ndarray of shape (n, 25)
    leap_time_ns : ndarray of shape (m,), int64
        Empty for a Kinect-only session.
    leap_m : ndarray of shape (m, 5, 3)
        The Leap points of ``FUSED_POINTS`` in the ``kinect`` frame.
    leap_var_m2 : ndarray of shape (m, 5)
    leap_conf : ndarray of shape (m,)
    fused_joints : tuple of int
        Kinect joints the Leap points measure.
    kinect_fit, leap_fit : ClockFit or None
    leap_lag_ns : int
        Estimated lag removed from the Leap times (0 unless estimated).
    clock_source : str
        ``"calibration"``, ``"estimated"``, ``"host"`` or ``"none"`` (Kinect only).
    reports : tuple of TimeStampReport
    kinect_only : bool
    n_leap_frames, n_leap_hand_frames : int
    """

    kinect_time_ns: IntArray
    kinect_m: FloatArray
    kinect_var_m2: FloatArray
    kinect_conf: FloatArray
    leap_time_ns: IntArray
    leap_m: FloatArray
    leap_var_m2: FloatArray
    leap_conf: FloatArray
    fused_joints: tuple[int, ...]
    kinect_fit: ClockFit
    leap_fit: ClockFit | None
    leap_lag_ns: int
    clock_source: str
    reports: tuple[TimeStampReport, ...]
    kinect_only: bool
    n_leap_frames: int
    n_leap_hand_frames: int

    @property
    def kinect_period_ns(self) -> float:
        """Median Kinect frame interval (33.3 ms when unknown)."""
        rate = measure_rate_hz(self.kinect_time_ns)
        return 1e9 / rate if np.isfinite(rate) else 1e9 / 30.0


def align_session(
    kinect: Any,
    leap: Any = None,
    *,
    leap2kinect: FloatArray | None = None,
    clock_offset_ns: int | None = None,
    config: ProcessingConfig | None = None,
) -> AlignedSession:
    """Stage 1 of :func:`process_session` (see the module docstring).

    Raises
    ------
    MissingCalibrationError
        The Leap saw the hand but no ``leap2kinect`` was given.
    ProcessingError
        The Kinect stream is empty, or ``leap2kinect`` is not a rigid 4×4 transform.
    """
    cfg = config or ProcessingConfig()
    k = kinect_input(kinect)
    if len(k) == 0:
        raise ProcessingError("kinect stream: no frames", stream="kinect")
    k_report = check_time_stamps(k.device_time_ns, stream="kinect")
    keep = k_report.keep
    k_dev = k.device_time_ns[keep]
    k_host = None if k.host_time_ns is None else k.host_time_ns[keep]
    k_fit = fit_clock(k_dev, k_host, stream="kinect")
    k_time = k_fit.host_from_device(k_dev)
    k_pos = k.positions_m[keep]
    k_state = k.tracking_state[keep]
    k_var = kinect_variance_m2(
        k_state,
        spine_m=cfg.kinect_sigma_spine_m,
        hand_m=cfg.kinect_sigma_hand_m,
        inferred_factor=cfg.kinect_inferred_factor,
    )
    reports: list[TimeStampReport] = [k_report]
    fused = fused_joint_indices(cfg.arm)

    empty = (np.zeros(0, np.int64), np.zeros((0, 5, 3)), np.zeros((0, 5)), np.zeros(0))
    l_time, l_pts, l_var, l_conf = empty
    l_fit: ClockFit | None = None
    lag_ns = 0
    n_leap = n_hand = 0
    source = "none"
    if leap is not None:
        lp = leap_input(leap)
        n_leap, n_hand = len(lp), lp.n_hand_frames
    if leap is not None and n_hand > 0:
        if leap2kinect is None:
            raise MissingCalibrationError(
                f"both sensors were recorded (the Leap saw the hand in {n_hand} of {n_leap} "
                "frames) but no leap2kinect calibration was given: run 'armcap calibrate' "
                "and pass its result (armcap process --calibration calibration.toml), or "
                "process the Kinect alone",
                stream="leap",
            )
        l2k = _check_transform(leap2kinect)
        l_report = check_time_stamps(lp.device_time_ns, stream="leap")
        reports.append(l_report)
        lk = l_report.keep
        l_dev = lp.device_time_ns[lk]
        l_fit = fit_clock(
            l_dev, None if lp.host_time_ns is None else lp.host_time_ns[lk], stream="leap"
        )
        if clock_offset_ns is not None:
            l_fit = leap_clock_from_offset(l_fit, k_fit, int(clock_offset_ns))
            source = "calibration"
        else:
            source = "host"
        l_time = l_fit.host_from_device(l_dev)
        pts_leap = leap_points_m(
            lp.palm_position_m[lk], lp.wrist_m[lk], lp.elbow_m[lk], lp.finger_tips_m[lk]
        )
        l_conf = lp.confidence[lk]
        l_var = leap_variance_m2(
            l_conf, pts_leap, sigma_m=cfg.leap_sigma_m, best_range_m=cfg.leap_best_range_m
        )
        l_pts = transform_points(l2k, pts_leap)
        if clock_offset_ns is None and cfg.estimate_lag:
            lag_ns = _estimate_leap_lag(k_time, k_pos, k_state, l_time, l_pts, cfg)
            if lag_ns != 0:
                l_time = l_time - lag_ns
                source = "estimated"
    return AlignedSession(
        kinect_time_ns=_frozen(k_time),
        kinect_m=_frozen(k_pos),
        kinect_var_m2=_frozen(k_var),
        kinect_conf=_frozen(kinect_confidence(k_state)),
        leap_time_ns=_frozen(l_time),
        leap_m=_frozen(l_pts),
        leap_var_m2=_frozen(l_var),
        leap_conf=_frozen(l_conf),
        fused_joints=fused,
        kinect_fit=k_fit,
        leap_fit=l_fit,
        leap_lag_ns=int(lag_ns),
        clock_source=source,
        reports=tuple(reports),
        kinect_only=l_time.size == 0,
        n_leap_frames=n_leap,
        n_leap_hand_frames=n_hand,
    )


def _estimate_leap_lag(
    k_time: IntArray,
    k_pos: FloatArray,
    k_state: npt.NDArray[np.uint8],
    l_time: IntArray,
    l_pts: FloatArray,
    cfg: ProcessingConfig,
) -> int:
    """Lag of the Leap stamps behind the Kinect's, from the wrist, hand, tips (ns)."""
    fused = fused_joint_indices(cfg.arm)
    cols = [1, 2, 3, 4]  # wrist, palm, thumb tip, index tip (the elbow is a Leap guess)
    joints = [fused[c] for c in cols]
    # Tracked samples only, one variance: only the shape of the trajectory matters here
    var = np.where(k_state[:, joints] == 2, cfg.kinect_sigma_hand_m**2, np.inf)
    t_s = (k_time - k_time[0]) / 1e9
    smooth = smooth_banded(
        t_s,
        [Measurements(t_s, k_pos[:, joints], var, np.arange(len(joints)))],
        n_points=len(joints),
        model=cfg.kalman_model,
        process_noise=cfg.process_noise,
    ).x[..., 0]
    lag, _ = estimate_lag_ns(
        k_time, smooth, l_time, l_pts[:, cols], max_lag_s=cfg.max_lag_s, max_gap_s=0.1
    )
    return lag


def _check_transform(a2b: FloatArray) -> FloatArray:
    t = np.asarray(a2b, dtype=np.float64)
    if t.shape != (4, 4) or not np.all(np.isfinite(t)):
        raise ProcessingError(f"leap2kinect: expected a finite 4x4 transform, got shape {t.shape}")
    r = t[:3, :3]
    if not (np.allclose(r.T @ r, np.eye(3), atol=1e-6) and np.linalg.det(r) > 0):
        raise ProcessingError("leap2kinect: the rotation part is not a rotation with det +1")
    if not np.allclose(t[3], [0, 0, 0, 1]):
        raise ProcessingError(f"leap2kinect: last row must be [0, 0, 0, 1], got {t[3].tolist()}")
    return t


@dataclass(frozen=True)
class ProcessingSummary:
    """Counts of one processing run (``armcap process --json`` prints these)."""

    kinect_frames_in: int
    leap_frames_in: int
    leap_hand_frames: int
    frames_out: int
    kinect_only: bool
    kinect_rate_hz: float
    leap_rate_hz: float
    kinect_drift_ppm: float
    leap_drift_ppm: float
    clock_source: str
    leap_lag_ms: float
    duplicates_dropped: dict[str, int]
    out_of_order_dropped: dict[str, int]
    samples_interpolated: int
    gaps_bridged: int
    outliers_gated: int
    valid_tcp_fraction: float
    valid_arm_angle_fraction: float
    valid_body_fraction: float
    leap_hand_fraction: float

    def to_json(self) -> dict[str, Any]:
        """Plain JSON values."""
        out: dict[str, Any] = {}
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if isinstance(value, float) and not np.isfinite(value):
                value = None
            out[name] = value
        return out


@dataclass(frozen=True)
class ProcessedSession:
    """Fused, smoothed joints and the quantities derived from them, one row per output frame.

    Attributes
    ----------
    time_ns : ndarray of shape (n,), int64
        Host time base (the Kinect clock mapped onto the host clock).
    positions_m : ndarray of shape (n, 25, 3)
        Kinect joints (SDK order) in the ``kinect`` frame; NaN where unknown.
    confidence : ndarray of shape (n, 25)
        0 where NaN; a measured sample has its best source's confidence (Kinect Tracked
        1, Inferred 0.5; Leap hand confidence), an interpolated one half the lower of
        the two measurements around its gap.
    joint_flags : ndarray of shape (n, 25), uint8
        :class:`JointFlag` bits.
    body2kinect : ndarray of shape (n, 4, 4)
    tcp2body : ndarray of shape (n, 4, 4)
    tcp_quat_wxyz : ndarray of shape (n, 4)
        Sign continuous.
    arm_angle_rad : ndarray of shape (n,)
    frame_flags : ndarray of shape (n,), uint16
        :class:`FrameFlag` bits.
    arm : {"right", "left"}
    arm_angle_reference : {"human", "yumi"}
    summary : ProcessingSummary
    method : str
        ``"smoothed"``, ``"raw"`` … (what produced it; baselines set their own).
    """

    time_ns: IntArray
    positions_m: FloatArray
    confidence: FloatArray
    joint_flags: npt.NDArray[np.uint8]
    body2kinect: FloatArray
    tcp2body: FloatArray
    tcp_quat_wxyz: FloatArray
    arm_angle_rad: FloatArray
    frame_flags: npt.NDArray[np.uint16]
    arm: str
    arm_angle_reference: str
    summary: ProcessingSummary
    method: str = "smoothed"
    extras: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    def __len__(self) -> int:
        return int(self.time_ns.size)

    @property
    def tcp_position_m(self) -> FloatArray:
        """TCP position (n, 3) in the body frame."""
        return self.tcp2body[:, :3, 3]

    @property
    def valid_tcp(self) -> BoolArray:
        """Frames with a TCP pose."""
        ok: BoolArray = (self.frame_flags & FrameFlag.TCP_INVALID) == 0
        return ok

    @property
    def leap_sees_hand(self) -> BoolArray:
        """Frames with a Leap measurement of the hand within half a Kinect period."""
        seen: BoolArray = (self.frame_flags & FrameFlag.LEAP_HAND) != 0
        return seen


# -- coverage -----------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class _Coverage:
    measured: BoolArray
    bridged: BoolArray
    confidence: FloatArray
    nearest_m: FloatArray
    runs: int

    @property
    def valid(self) -> BoolArray:
        return self.measured | self.bridged


def _coverage(
    grid_ns: IntArray,
    times_ns: list[IntArray],
    conf: list[FloatArray],
    points_m: list[FloatArray],
    *,
    tol_ns: float,
    max_gap_ns: float,
) -> _Coverage:
    """Measured / interpolated masks, confidence, nearest measurement, bridged-gap count."""
    n = grid_ns.size
    t = np.concatenate(times_ns)
    if t.size == 0:
        z = np.zeros(n, bool)
        return _Coverage(z, z, np.zeros(n), np.full((n, 3), np.nan), 0)
    c = np.concatenate(conf)
    p = np.concatenate(points_m)
    order = np.argsort(t, kind="stable")
    t, c, p = t[order], c[order], p[order]
    nxt = np.searchsorted(t, grid_ns, side="left")
    prv = nxt - 1
    has_n, has_p = nxt < t.size, prv >= 0
    i_n = np.clip(nxt, 0, t.size - 1)
    i_p = np.clip(prv, 0, t.size - 1)
    d_n = np.where(has_n, t[i_n] - grid_ns, np.inf)
    d_p = np.where(has_p, grid_ns - t[i_p], np.inf)
    measured = np.minimum(d_n, d_p) <= tol_ns
    bridged = ~measured & has_n & has_p & ((t[i_n] - t[i_p]) <= max_gap_ns)
    # the best confidence among the (at most two) neighbours inside the tolerance
    near = np.maximum(np.where(d_n <= tol_ns, c[i_n], 0.0), np.where(d_p <= tol_ns, c[i_p], 0.0))
    confidence = np.where(measured, near, np.where(bridged, 0.5 * np.minimum(c[i_n], c[i_p]), 0.0))
    nearest = np.where((d_n <= d_p)[:, None], p[i_n], p[i_p])
    runs = int(np.count_nonzero(bridged[1:] & ~bridged[:-1]) + int(bridged[0]))
    return _Coverage(measured, bridged, confidence, nearest, runs)


def _near(grid_ns: IntArray, times_ns: IntArray, tol_ns: float) -> BoolArray:
    """Grid times within ``tol_ns`` of any of ``times_ns`` (sorted)."""
    if times_ns.size == 0:
        return np.zeros(grid_ns.size, bool)
    nxt = np.clip(np.searchsorted(times_ns, grid_ns), 0, times_ns.size - 1)
    prv = np.clip(nxt - 1, 0, times_ns.size - 1)
    d = np.minimum(np.abs(times_ns[nxt] - grid_ns), np.abs(grid_ns - times_ns[prv]))
    near: BoolArray = d <= tol_ns
    return near


def _neighbours(times_ns: IntArray, use: BoolArray, grid_ns: IntArray) -> tuple[IntArray, IntArray]:
    """Per grid time and column: the first usable sample at or after it, and the last
    usable sample before it (indices into ``times_ns``; -1 where none).

    times_ns : (m,) increasing; use : (m, c) usable samples; returns two (n, c) arrays.
    """
    m = times_ns.size
    idx = np.arange(m)[:, None]
    nxt = np.empty((m + 1, use.shape[1]), np.int64)
    nxt[-1] = m
    nxt[:-1] = np.where(use, idx, m)
    nxt = np.minimum.accumulate(nxt[::-1], axis=0)[::-1]
    prv = np.empty((m + 1, use.shape[1]), np.int64)
    prv[0] = -1
    prv[1:] = np.maximum.accumulate(np.where(use, idx, -1), axis=0)
    pos = np.searchsorted(times_ns, grid_ns, side="left")
    n_idx, p_idx = nxt[pos], prv[pos]  # prv is shifted by one: prv[pos] = last index < pos
    n_idx[n_idx == m] = -1
    return n_idx, p_idx


@dataclass(frozen=True, slots=True)
class _Source:
    """One sensor's samples of some joints, for :func:`_coverage_all`."""

    times_ns: IntArray  # (m,)
    use: BoolArray  # (m, c)
    conf: FloatArray  # (m, c)
    points_m: FloatArray  # (m, c, 3)
    joints: IntArray  # (c,) Kinect joint of each column


@dataclass(frozen=True, slots=True)
class _Union:
    """Per grid node and joint, which source and sample is the next (at or after) and
    the previous (before) usable one of the sources' union; source -1 where none."""

    src_n: npt.NDArray[np.int8]
    idx_n: IntArray
    src_p: npt.NDArray[np.int8]
    idx_p: IntArray
    d_n: FloatArray
    d_p: FloatArray

    def nearest(self, sources: list[_Source], nodes: IntArray, joints: IntArray) -> FloatArray:
        """The nearest usable sample (next one on a tie) at (nodes, joints); 0 if none."""
        use_next = self.d_n[nodes, joints] <= self.d_p[nodes, joints]
        src = np.where(use_next, self.src_n[nodes, joints], self.src_p[nodes, joints])
        idx = np.where(use_next, self.idx_n[nodes, joints], self.idx_p[nodes, joints])
        out = np.zeros((nodes.size, 3))
        for s_id, source in enumerate(sources):
            sel = src == s_id
            if np.any(sel):
                col_of = np.full(KINECT_N_JOINTS, -1)
                col_of[source.joints] = np.arange(source.joints.size)
                out[sel] = source.points_m[idx[sel], col_of[joints[sel]]]
        return out


def _coverage_all(
    grid_ns: IntArray, sources: list[_Source], *, tol_ns: float, max_gap_ns: float
) -> tuple[_Coverage, BoolArray, _Union]:
    """:func:`_coverage` of all 25 joints at once, from one or two sources.

    Returns the coverage with (n, 25) masks and confidences and ``runs`` summed over the
    joints (``nearest_m`` empty: see :meth:`_Union.nearest`), (n, 25) "a sample of the
    last source lies within ``tol_ns``" (the Leap flag when the last source is the
    Leap), and the union's neighbours.
    """
    n = grid_ns.size
    shape = (n, KINECT_N_JOINTS)
    g = grid_ns.astype(np.float64)[:, None]
    t_n = np.full(shape, np.inf)
    t_p = np.full(shape, -np.inf)
    c_n = np.zeros(shape)
    c_p = np.zeros(shape)
    src_n = np.full(shape, -1, np.int8)
    src_p = np.full(shape, -1, np.int8)
    idx_n = np.zeros(shape, np.int64)
    idx_p = np.zeros(shape, np.int64)
    last_near = np.zeros(shape, bool)
    for s_id, src in enumerate(sources):
        if src.times_ns.size == 0:
            continue
        n_idx, p_idx = _neighbours(src.times_ns, src.use, grid_ns)
        t = src.times_ns.astype(np.float64)
        n_cols = src.use.shape[1]
        conf = np.ascontiguousarray(src.conf).ravel()
        cols = np.arange(n_cols)[None, :]
        full = n_cols == KINECT_N_JOINTS and np.array_equal(src.joints, np.arange(n_cols))
        j = slice(None) if full else src.joints
        has_n, has_p = n_idx >= 0, p_idx >= 0
        tn = np.where(has_n, t[n_idx], np.inf)  # n_idx = -1 reads t[-1]: masked
        tp = np.where(has_p, t[p_idx], -np.inf)
        cn = np.where(has_n, conf[n_idx * n_cols + cols], 0.0)
        cp = np.where(has_p, conf[p_idx * n_cols + cols], 0.0)
        # ties: the union of the sources sorted stably, the earlier source first
        bn = tn < t_n[:, j]
        bp = has_p & (tp >= t_p[:, j])
        t_n[:, j] = np.where(bn, tn, t_n[:, j])
        c_n[:, j] = np.where(bn, cn, c_n[:, j])
        src_n[:, j] = np.where(bn, s_id, src_n[:, j])
        idx_n[:, j] = np.where(bn, n_idx, idx_n[:, j])
        t_p[:, j] = np.where(bp, tp, t_p[:, j])
        c_p[:, j] = np.where(bp, cp, c_p[:, j])
        src_p[:, j] = np.where(bp, s_id, src_p[:, j])
        idx_p[:, j] = np.where(bp, p_idx, idx_p[:, j])
        last_near = np.zeros(shape, bool)
        last_near[:, j] = np.minimum(tn - g, g - tp) <= tol_ns
    d_n = t_n - g
    d_p = g - t_p
    measured = np.minimum(d_n, d_p) <= tol_ns
    with np.errstate(invalid="ignore"):
        bridged = ~measured & np.isfinite(d_n) & np.isfinite(d_p) & ((t_n - t_p) <= max_gap_ns)
    near = np.maximum(np.where(d_n <= tol_ns, c_n, 0.0), np.where(d_p <= tol_ns, c_p, 0.0))
    confidence = np.where(measured, near, np.where(bridged, 0.5 * np.minimum(c_n, c_p), 0.0))
    runs = int(np.count_nonzero(bridged[1:] & ~bridged[:-1]) + np.count_nonzero(bridged[0]))
    cov = _Coverage(measured, bridged, confidence, np.zeros((0, 3)), runs)
    return cov, last_near, _Union(src_n, idx_n, src_p, idx_p, d_n, d_p)


# -- the pipeline --------------------------------------------------------------------------


def process_session(
    kinect: Any,
    leap: Any = None,
    *,
    leap2kinect: FloatArray | None = None,
    clock_offset_ns: int | None = None,
    config: ProcessingConfig | None = None,
) -> ProcessedSession:
    """Fuse, smooth and derive a whole session (see the module docstring).

    Parameters
    ----------
    kinect : KinectStream, KinectArrays or KinectInput
    leap : LeapStream, LeapArrays or LeapInput, optional
        None (or a Leap that never saw the hand) gives a Kinect-only session, flagged.
    leap2kinect : ndarray of shape (4, 4), optional
        Calibration; required when the Leap saw the hand.
    clock_offset_ns : int, optional
        Leap device time + offset = Kinect device time (at the Leap's first frame).
        Without it the clocks are aligned through the host clock and, if
        ``config.estimate_lag``, the Leap's remaining lag is estimated from the data.
    config : ProcessingConfig, optional

    Returns
    -------
    ProcessedSession

    Raises
    ------
    MissingCalibrationError
        Both sensors saw the hand but ``leap2kinect`` is None (run ``armcap calibrate``).
    ProcessingError
        Empty Kinect stream, invalid calibration.
    """
    cfg = config or ProcessingConfig()
    aligned = align_session(
        kinect, leap, leap2kinect=leap2kinect, clock_offset_ns=clock_offset_ns, config=cfg
    )
    return smooth_session(aligned, cfg)


#: Joints that follow the trunk (process noise ``process_noise_torso``): everything but
#: the two arms' elbow, wrist, hand, hand tip and thumb.
TORSO_JOINTS: tuple[int, ...] = tuple(
    int(j)
    for j in KinectJoint
    if not any(j.name.startswith(p) for p in ("Elbow", "Wrist", "Hand", "Thumb"))
)


def joint_process_noise(cfg: ProcessingConfig) -> FloatArray:
    """Process noise (25,) per Kinect joint: the arms' and the trunk's."""
    q = np.full(KINECT_N_JOINTS, cfg.process_noise)
    q[list(TORSO_JOINTS)] = cfg.process_noise_torso
    return q


def smooth_session(aligned: AlignedSession, cfg: ProcessingConfig) -> ProcessedSession:
    """Stages 2–4 of :func:`process_session` on an :class:`AlignedSession`."""
    grid_ns = output_times_ns(
        aligned.kinect_time_ns, resample=cfg.resample, output_rate_hz=cfg.output_rate_hz
    )
    n = grid_ns.size
    t0 = int(grid_ns[0])
    tol_ns = 0.5 * aligned.kinect_period_ns
    max_gap_ns = cfg.max_gap_s * 1e9
    fused = np.asarray(aligned.fused_joints, dtype=np.int64)
    use_leap = not aligned.kinect_only

    k_z = np.asarray(aligned.kinect_m, float)
    k_var = np.asarray(aligned.kinect_var_m2, float)
    k_conf = np.asarray(aligned.kinect_conf, float)
    if use_leap and cfg.fusion == "thesis_blend":
        k_z, k_var, k_conf = _thesis_blend(aligned, cfg.max_gap_s)
    with_leap = use_leap and cfg.fusion == "inverse_variance"
    k_ok = np.isfinite(k_var) & np.all(np.isfinite(k_z), axis=-1)
    l_ok = np.isfinite(aligned.leap_var_m2) & np.all(np.isfinite(aligned.leap_m), axis=-1)
    joints = np.arange(KINECT_N_JOINTS)

    def sources(k_use: BoolArray, l_use: BoolArray | None) -> list[_Source]:
        out = [_Source(aligned.kinect_time_ns, k_use, k_conf, k_z, joints)]
        if with_leap and l_use is not None:
            out.append(
                _Source(
                    aligned.leap_time_ns,
                    l_use,
                    aligned.leap_conf[:, None] * np.ones((1, fused.size)),
                    aligned.leap_m,
                    fused,
                )
            )
        return out

    def coverage(k_use: BoolArray, l_use: BoolArray | None) -> tuple[_Coverage, BoolArray, _Union]:
        return _coverage_all(grid_ns, sources(k_use, l_use), tol_ns=tol_ns, max_gap_ns=max_gap_ns)

    # segments: the dynamics link only nodes inside a covered stretch of each joint
    first, _, union = coverage(k_ok, l_ok)
    covered = first.valid.T  # (25, n)
    links = covered[:, :-1] & covered[:, 1:]
    d = state_dim(cfg.kalman_model)
    # the prior (the nearest measurement) matters only where a segment starts
    prior = np.zeros((n, KINECT_N_JOINTS, 3, d))
    seg_start = np.concatenate([np.ones((KINECT_N_JOINTS, 1), bool), ~links], axis=1)
    sp, sk = np.nonzero(seg_start)
    prior[sk, sp, :, 0] = np.nan_to_num(union.nearest(sources(k_ok, l_ok), sk, sp), nan=0.0)

    sets = [
        Measurements((aligned.kinect_time_ns - t0) / 1e9, k_z, k_var, np.arange(KINECT_N_JOINTS))
    ]
    if with_leap:
        sets.append(
            Measurements(
                (aligned.leap_time_ns - t0) / 1e9, aligned.leap_m, aligned.leap_var_m2, fused
            )
        )
    result = smooth_banded(
        (grid_ns - t0) / 1e9,
        sets,
        n_points=KINECT_N_JOINTS,
        model=cfg.kalman_model,
        process_noise=joint_process_noise(cfg),
        prior_mean=prior,
        gate_probability=cfg.outlier_chi2_probability,
        gate_iterations=2,
        edge_tol_s=tol_ns / 1e9,
        links=links,
    )
    positions = np.array(result.x[..., 0])

    # coverage after gating: confidence and flags per joint
    k_gated = result.gated[0]
    l_use = (l_ok & ~result.gated[1]) if with_leap else None
    cov, leap_near, _ = coverage(k_ok & ~k_gated, l_use)
    valid = cov.valid
    confidence = cov.confidence
    gaps = cov.runs
    n_interp = int(np.count_nonzero(cov.bridged))
    flags = np.where(cov.bridged, np.uint8(JointFlag.INTERPOLATED), np.uint8(0)).astype(np.uint8)
    if with_leap:
        flags[leap_near & valid] |= np.uint8(JointFlag.LEAP)
    for j in np.flatnonzero(np.any(k_gated, axis=0)):
        gated_t = aligned.kinect_time_ns[k_gated[:, j]]
        flags[_near(grid_ns, gated_t, tol_ns) & valid[:, j], j] |= np.uint8(
            JointFlag.OUTLIER_REPLACED
        )
    positions[~valid] = np.nan
    n_gated = int(sum(int(np.count_nonzero(g)) for g in result.gated))
    leap_hand = np.zeros(n, bool)
    if use_leap:
        leap_hand = _near(grid_ns, aligned.leap_time_ns[aligned.leap_conf > 0], tol_ns)
    return derive_session(
        aligned,
        cfg,
        grid_ns,
        positions,
        confidence,
        flags,
        leap_hand=leap_hand,
        n_interpolated=n_interp,
        n_gaps=gaps,
        n_gated=n_gated,
        method="smoothed",
        body_frame=cfg.body_frame,
    )


def _thesis_blend(
    aligned: AlignedSession, max_gap_s: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Kinect measurements with the Leap blended in by p = (1 − c) p_K + c p_L.

    The Leap points, confidence and standard deviations are resampled onto the Kinect
    times (linear, across gaps up to ``max_gap_s``) first. Returns positions (n, 25, 3),
    variances (n, 25) and confidences (n, 25).
    """
    fused = np.asarray(aligned.fused_joints)
    k_z = np.array(aligned.kinect_m, dtype=float, copy=True)
    k_var = np.array(aligned.kinect_var_m2, dtype=float, copy=True)
    k_conf = np.array(aligned.kinect_conf, dtype=float, copy=True)
    if aligned.leap_time_ns.size == 0:
        return k_z, k_var, k_conf
    l_at_k, _ = resample_linear(
        aligned.leap_time_ns, aligned.leap_m, aligned.kinect_time_ns, max_gap_s=max_gap_s
    )
    # confidence and per-point sigma, resampled like points (NaN where absent)
    with np.errstate(invalid="ignore"):
        scalars = np.column_stack([aligned.leap_conf, np.sqrt(aligned.leap_var_m2)])
    scalars[~np.isfinite(scalars)] = np.nan
    scalars[aligned.leap_conf <= 0] = np.nan
    res, _ = resample_linear(
        aligned.leap_time_ns,
        np.repeat(scalars[:, :, None], 3, axis=2),
        aligned.kinect_time_ns,
        max_gap_s=max_gap_s,
    )
    c = np.nan_to_num(res[:, 0, 0], nan=0.0)
    l_var = np.where(np.isfinite(res[:, 1:, 0]), res[:, 1:, 0] ** 2, np.inf)
    l_var = np.where(np.all(np.isfinite(l_at_k), axis=-1), l_var, np.inf)
    blended, var = fuse_positions(
        k_z[:, fused],
        k_var[:, fused],
        l_at_k,
        l_var,
        leap_confidence=np.broadcast_to(c[:, None], l_var.shape),
        method="thesis_blend",
    )
    k_z[:, fused] = blended
    k_var[:, fused] = var
    has_l = np.isfinite(l_var)
    k_conf[:, fused] = np.where(has_l, np.maximum(k_conf[:, fused], c[:, None]), k_conf[:, fused])
    return k_z, k_var, k_conf


def derive_session(
    aligned: AlignedSession,
    cfg: ProcessingConfig,
    grid_ns: IntArray,
    positions: FloatArray,
    confidence: FloatArray,
    joint_flags: npt.NDArray[np.uint8],
    *,
    leap_hand: BoolArray,
    n_interpolated: int,
    n_gaps: int,
    n_gated: int,
    method: str,
    body_frame: Literal["trunk_fit", "joints"] = "joints",
) -> ProcessedSession:
    """Body frame, TCP and arm angle of joints on a grid, with flags and the summary.

    ``body_frame`` as in :class:`~armcap.configs.ProcessingConfig` (the smoother passes
    the config's; the unsmoothed baselines keep the definition's ``"joints"``).
    """
    arm: Literal["right", "left"] = cfg.arm
    if body_frame == "trunk_fit":
        sigma = kinect_sigma_m(spine_m=cfg.kinect_sigma_spine_m, hand_m=cfg.kinect_sigma_hand_m)
        body2kinect = trunk_body_frames(positions, sigma[list(TRUNK_JOINTS)])
    else:
        body2kinect = body2kinect_frames(positions)
    tcp2body, quat = tcp_poses_in_body(positions, body2kinect, arm=arm)
    psi = arm_angles_rad(positions, body2kinect, arm=arm, reference=cfg.arm_angle_reference)
    body_ok = np.all(np.isfinite(body2kinect), axis=(1, 2))
    tcp_ok = np.all(np.isfinite(tcp2body), axis=(1, 2))
    psi_ok = np.isfinite(psi)
    n = grid_ns.size
    frame = np.zeros(n, np.uint16)
    if aligned.kinect_only:
        frame |= np.uint16(FrameFlag.KINECT_ONLY)
    frame[leap_hand] |= np.uint16(FrameFlag.LEAP_HAND)
    frame[~body_ok] |= np.uint16(FrameFlag.BODY_INVALID)
    frame[~tcp_ok] |= np.uint16(FrameFlag.TCP_INVALID)
    frame[~psi_ok] |= np.uint16(FrameFlag.ARM_ANGLE_INVALID)
    side = "Right" if arm == "right" else "Left"
    arm_joints = [
        int(KinectJoint[name + side])
        for name in ("Shoulder", "Elbow", "Wrist", "Hand", "HandTip", "Thumb")
    ]
    jf = np.asarray(joint_flags)
    frame[np.any((jf[:, arm_joints] & JointFlag.INTERPOLATED) != 0, axis=1)] |= np.uint16(
        FrameFlag.INTERPOLATED
    )
    frame[np.any((jf & JointFlag.OUTLIER_REPLACED) != 0, axis=1)] |= np.uint16(FrameFlag.OUTLIER)
    reports = {r.stream: r for r in aligned.reports}

    def _frac(mask: BoolArray) -> float:
        return float(np.mean(mask)) if mask.size else float("nan")

    summary = ProcessingSummary(
        kinect_frames_in=int(reports["kinect"].keep.size),
        leap_frames_in=aligned.n_leap_frames,
        leap_hand_frames=aligned.n_leap_hand_frames,
        frames_out=int(n),
        kinect_only=aligned.kinect_only,
        kinect_rate_hz=measure_rate_hz(aligned.kinect_time_ns),
        leap_rate_hz=measure_rate_hz(aligned.leap_time_ns),
        kinect_drift_ppm=aligned.kinect_fit.drift_ppm,
        leap_drift_ppm=float("nan") if aligned.leap_fit is None else aligned.leap_fit.drift_ppm,
        clock_source=aligned.clock_source,
        leap_lag_ms=aligned.leap_lag_ns / 1e6,
        duplicates_dropped={s: r.n_duplicates for s, r in reports.items()},
        out_of_order_dropped={s: r.n_out_of_order for s, r in reports.items()},
        samples_interpolated=n_interpolated,
        gaps_bridged=n_gaps,
        outliers_gated=n_gated,
        valid_tcp_fraction=_frac(tcp_ok),
        valid_arm_angle_fraction=_frac(psi_ok),
        valid_body_fraction=_frac(body_ok),
        leap_hand_fraction=_frac(leap_hand),
    )
    return ProcessedSession(
        time_ns=_frozen(np.asarray(grid_ns, np.int64)),
        positions_m=_frozen(positions),
        confidence=_frozen(confidence),
        joint_flags=_frozen(jf.astype(np.uint8)),
        body2kinect=_frozen(body2kinect),
        tcp2body=_frozen(tcp2body),
        tcp_quat_wxyz=_frozen(quat),
        arm_angle_rad=_frozen(psi),
        frame_flags=_frozen(frame),
        arm=arm,
        arm_angle_reference=cfg.arm_angle_reference,
        summary=summary,
        method=method,
    )
