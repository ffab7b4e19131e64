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

from ..capture import KINECT_N_JOINTS, KinectJoint
from ..configs import ProcessingConfig, jsonable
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
    body2kinect_frames,
    tcp_and_arm_angle,
    trunk_body_frames,
    trunk_template_m,
)
from ._errors import MissingCalibrationError, ProcessingError
from ._fusion import (
    FUSED_POINTS,
    LEAP_POINT_SIGMA_FACTOR,
    fuse_positions,
    fused_joint_indices,
    kinect_confidence,
    kinect_sigma_m,
    kinect_variance_m2,
    leap_kinect_offset_m,
)
from ._inputs import kinect_input, leap_input
from ._kalman import Measurements, SmoothResult, gate_threshold, smooth_banded, state_dim
from ._process_noise import process_noise_candidates, trunk_process_noise
from ._trunk_pose import TrunkPose, smooth_trunk_pose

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
    """A read-only view (the array itself, possibly the caller's, stays writeable)."""
    a = np.asarray(arr).view()
    a.flags.writeable = False
    return a


def _kept(arr: Any, keep: BoolArray, all_kept: bool) -> Any:
    """``arr[keep]``, without the copy when every row is kept."""
    return arr if all_kept else arr[keep]


@dataclass(frozen=True)
class AlignedSession:
    """Both streams on the host time base, the Leap points in the ``kinect`` frame.

    Read-only arrays; when no frame was dropped, ``kinect_m`` (and the times' inputs) may
    be views of the input arrays rather than copies.

    Attributes
    ----------
    kinect_time_ns : ndarray of shape (n,), int64
    kinect_m : ndarray of shape (n, 25, 3)
    kinect_var_m2, kinect_conf : ndarray of shape (n, 25)
        The variance is ``inf`` wherever the joint is missing (``kinect_m`` NaN): the
        smoother takes a sample as usable where its variance is finite.
    leap_time_ns : ndarray of shape (m,), int64
        Empty for a Kinect-only session.
    leap_m : ndarray of shape (m, 5, 3)
        The Leap points of ``FUSED_POINTS`` in the ``kinect`` frame.
    leap_var_m2 : ndarray of shape (m, 5)
        ``inf`` wherever the point is missing, as ``kinect_var_m2``.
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
    all_kept = bool(keep.all())
    k_dev = _kept(k.device_time_ns, keep, all_kept)
    k_host = None if k.host_time_ns is None else _kept(k.host_time_ns, keep, all_kept)
    k_fit = fit_clock(k_dev, k_host, stream="kinect")
    k_time = k_fit.host_from_device(k_dev)
    k_pos = _kept(k.positions_m, keep, all_kept)
    k_state = _kept(k.tracking_state, keep, all_kept)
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
                "process the Kinect alone (armcap process --kinect-only)",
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
        l_pts, l_var, l_conf = _leap_measurements(lp, lk, l2k, cfg)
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


def _leap_measurements(
    lp: Any, keep: BoolArray, l2k: FloatArray, cfg: ProcessingConfig
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The kept Leap frames' points of ``FUSED_POINTS`` in the ``kinect`` frame (m, 5, 3),
    their variances (m, 5; :func:`leap_variance_m2`) and the confidence (m,), in one
    compiled pass (:mod:`._leap_kernels`; equal to :func:`leap_points_m`,
    :func:`leap_variance_m2` and a matmul by ``leap2kinect``)."""
    from . import _leap_kernels as kern  # numba: imported on first use

    rows = np.flatnonzero(keep)
    m = rows.size
    pts, var, conf = np.empty((m, 5, 3)), np.empty((m, 5)), np.empty(m)
    factor = np.array([LEAP_POINT_SIGMA_FACTOR[name] for _, name in FUSED_POINTS])

    def c64(a: Any) -> FloatArray:
        return np.ascontiguousarray(a, dtype=np.float64)

    kern.leap_measurements(
        rows, c64(lp.confidence), c64(lp.elbow_m), c64(lp.wrist_m), c64(lp.palm_position_m),
        c64(lp.finger_tips_m), _ro(l2k, np.float64), factor, float(cfg.leap_sigma_m),
        float(cfg.leap_best_range_m), pts, var, conf,
    )  # fmt: skip
    return pts, var, conf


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
    #: The trunk's process noise the smoother ended with (raised from the config's where
    #: the trunk moved faster: ``trunk_max_gated_fraction``); NaN for the baselines.
    process_noise_torso: float = float("nan")
    #: With ``body_frame = "trunk_pose"``: the process noise chosen for the body frame's
    #: roll, pitch, yaw (rad²/s⁵) and its three shifts (m²/s⁵), along the session's mean
    #: pose's axes; empty otherwise.
    body_frame_process_noise: tuple[float, ...] = ()
    #: How far the Leap's hand lies from the Kinect's (m; :func:`~armcap.processing.
    #: leap_kinect_offset_m`): centimetres or more where ``leap2kinect`` does not fit the
    #: session. NaN without a Leap.
    leap_kinect_offset_m: float = float("nan")

    def to_json(self) -> dict[str, Any]:
        """Plain JSON values (NaN as None)."""
        return dict(jsonable({name: getattr(self, name) for name in self.__dataclass_fields__}))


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
class _Sweep:
    """Coverage of the grid, (n, 25) per node and joint (see :mod:`._coverage_kernels`)."""

    measured: BoolArray
    bridged: BoolArray
    confidence: FloatArray
    leap_near: BoolArray  # a usable Leap sample within the tolerance
    near_src: npt.NDArray[np.int8]  # nearest usable sample: 0 Kinect, 1 Leap, -1 none
    near_idx: IntArray  # its row in its source
    runs: int  # bridged runs summed over the joints

    @property
    def valid(self) -> BoolArray:
        return self.measured | self.bridged

    def nearest(
        self,
        kinect_m: FloatArray,
        leap_m: FloatArray | None,
        leap_joints: IntArray,
        nodes: IntArray,
        joints: IntArray,
    ) -> FloatArray:
        """The nearest usable sample (the next one on a tie) at (nodes, joints); 0 if none."""
        src = self.near_src[nodes, joints]
        idx = self.near_idx[nodes, joints]
        out = np.zeros((nodes.size, 3))
        sel = src == 0
        out[sel] = kinect_m[idx[sel], joints[sel]]
        sel = src == 1
        if leap_m is not None and np.any(sel):
            col_of = np.full(KINECT_N_JOINTS, -1)
            col_of[leap_joints] = np.arange(leap_joints.size)
            out[sel] = leap_m[idx[sel], col_of[joints[sel]]]
        return out


def _coverage_sweep(
    grid_ns: IntArray,
    k_time_ns: IntArray,
    k_use: BoolArray,
    k_conf: FloatArray,
    l_time_ns: IntArray | None,
    l_use: BoolArray | None,
    l_conf: FloatArray,
    l_joints: IntArray,
    *,
    tol_ns: float,
    max_gap_ns: float,
    confidence: bool = True,
    nearest: bool = True,
) -> _Sweep:
    """Measured / bridged masks, confidence, Leap nearness and nearest sample of every
    grid node and joint, from the Kinect's usable samples ``k_use`` (m, 25) and, when
    given, the Leap's ``l_use`` (m_l, 5) of the joints ``l_joints``. Without
    ``confidence`` the sweep's ``confidence`` and ``leap_near``, without ``nearest`` its
    ``near_src`` and ``near_idx``, are empty (0, 25) arrays (not computed)."""
    from . import _coverage_kernels as kern  # numba: imported on first use

    n = grid_ns.size
    shape = (n, KINECT_N_JOINTS)
    # read-only views of every input: one compiled signature whoever the caller
    grid = _ro(grid_ns, np.int64)
    k_t = _ro(k_time_ns, np.int64)
    k_use = _ro(k_use, bool)
    if l_time_ns is None or l_use is None:
        l_t = _ro(np.zeros(0, np.int64), np.int64)
        l_use = _ro(np.zeros((0, l_joints.size), bool), bool)
        l_conf = np.zeros(0)
    else:
        l_t = _ro(l_time_ns, np.int64)
        l_use = _ro(l_use, bool)
    k_next = np.empty(shape, np.int64)
    l_next = np.empty((n, l_joints.size), np.int64)
    kern.next_usable(k_t, k_use, grid, k_next)
    if l_t.size:
        kern.next_usable(l_t, l_use, grid, l_next)
    measured, bridged = np.empty(shape, bool), np.empty(shape, bool)
    c_shape = shape if confidence else (0, KINECT_N_JOINTS)
    n_shape = shape if nearest else (0, KINECT_N_JOINTS)
    leap_near, conf = np.empty(c_shape, bool), np.empty(c_shape)
    near_src, near_idx = np.empty(n_shape, np.int8), np.empty(n_shape, np.int64)
    runs = kern.coverage_sweep(
        grid, k_t, k_use, _ro(k_conf, np.float64), l_t, l_use, _ro(l_conf, np.float64),
        _ro(l_joints, np.int64),
        float(tol_ns), float(max_gap_ns), k_next, l_next, measured, bridged, conf,
        leap_near, near_src, near_idx,
    )  # fmt: skip
    return _Sweep(measured, bridged, conf, leap_near, near_src, near_idx, int(runs))


def _ro(a: Any, dtype: Any) -> Any:
    """A C-contiguous read-only view (a copy only if the type or layout differs)."""
    v = np.ascontiguousarray(a, dtype=dtype).view()
    v.flags.writeable = False
    return v


def _near(grid_ns: IntArray, times_ns: IntArray, tol_ns: float) -> BoolArray:
    """Grid times within ``tol_ns`` of any of ``times_ns`` (sorted)."""
    if times_ns.size == 0:
        return np.zeros(grid_ns.size, bool)
    nxt = np.clip(np.searchsorted(times_ns, grid_ns), 0, times_ns.size - 1)
    prv = np.clip(nxt - 1, 0, times_ns.size - 1)
    d = np.minimum(np.abs(times_ns[nxt] - grid_ns), np.abs(grid_ns - times_ns[prv]))
    near: BoolArray = d <= tol_ns
    return near


def _near_pairs(
    grid_ns: IntArray, times_ns: IntArray, labels: IntArray, tol_ns: float
) -> tuple[IntArray, IntArray]:
    """Every grid node within ``tol_ns`` of each time (as :func:`_near`, integer
    arithmetic), with the time's label: (nodes, labels), one pair per node and time."""
    tol = int(np.floor(tol_ns))  # |t - g| <= tol_ns for integers
    lo = np.searchsorted(grid_ns, times_ns - tol, side="left")
    hi = np.searchsorted(grid_ns, times_ns + tol, side="right")
    count = hi - lo
    first = np.repeat(lo - (np.cumsum(count) - count), count)
    nodes = first + np.arange(int(count.sum()))
    return nodes.astype(np.int64), np.repeat(labels, count)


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


def joint_process_noise(cfg: ProcessingConfig, *, online: bool = False) -> FloatArray:
    """Process noise (25,) per Kinect joint: the arms' and the trunk's (``online``: the
    causal processor's ``online_process_noise_torso``)."""
    q = np.full(KINECT_N_JOINTS, cfg.process_noise)
    q[list(TORSO_JOINTS)] = cfg.online_process_noise_torso if online else cfg.process_noise_torso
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
    # a variance is finite only where its point is (AlignedSession): no pass over the points
    k_ok = np.isfinite(k_var)
    l_ok = np.isfinite(aligned.leap_var_m2)
    l_conf = np.ascontiguousarray(aligned.leap_conf, dtype=np.float64)

    def coverage(k_use: BoolArray, l_use: BoolArray | None, first: bool) -> _Sweep:
        # the first sweep gives the segments and the priors' nearest samples, the second
        # (after gating) the flags and confidences: each computes only those
        return _coverage_sweep(
            grid_ns,
            aligned.kinect_time_ns,
            k_use,
            k_conf,
            aligned.leap_time_ns if with_leap else None,
            l_use if with_leap else None,
            l_conf,
            fused,
            tol_ns=tol_ns,
            max_gap_ns=max_gap_ns,
            confidence=not first,
            nearest=first,
        )

    # segments: the dynamics link only nodes inside a covered stretch of each joint
    first = coverage(k_ok, l_ok, True)
    covered = first.valid.T  # (25, n)
    links = covered[:, :-1] & covered[:, 1:]
    d = state_dim(cfg.kalman_model)

    def prior(nodes: IntArray, joints: IntArray) -> FloatArray:
        """The prior where a segment starts (the smoother asks only there): the nearest
        measurement, at rest."""
        mean = np.zeros((nodes.size, 3, d))
        mean[:, :, 0] = np.nan_to_num(
            first.nearest(k_z, aligned.leap_m if with_leap else None, fused, nodes, joints),
            nan=0.0,
        )
        return mean

    sets = [
        Measurements((aligned.kinect_time_ns - t0) / 1e9, k_z, k_var, np.arange(KINECT_N_JOINTS))
    ]
    if with_leap:
        sets.append(
            Measurements(
                (aligned.leap_time_ns - t0) / 1e9, aligned.leap_m, aligned.leap_var_m2, fused
            )
        )

    def smooth(process_noise: FloatArray) -> tuple[SmoothResult, int]:
        """The smoother's result and how many of the trunk's Kinect samples it gated."""
        res = smooth_banded(
            (grid_ns - t0) / 1e9,
            sets,
            n_points=KINECT_N_JOINTS,
            model=cfg.kalman_model,
            process_noise=process_noise,
            prior_mean=prior,
            gate_probability=cfg.outlier_chi2_probability,
            gate_iterations=2,
            edge_tol_s=tol_ns / 1e9,
            links=links,
        )
        return res, int(np.count_nonzero(res.gated[0][:, trunk] & trunk_usable))

    # the consistency test of the trunk's process noise (trunk_max_gated_fraction): where
    # the gate rejects more of the trunk's samples (the joints of the body frame) than a
    # fitting model would, the most likely process noise of those samples, from the
    # configured one up to the arms' (_process_noise), for every joint of the torso
    q = joint_process_noise(cfg)
    torso = list(TORSO_JOINTS)
    trunk = list(TRUNK_JOINTS)
    trunk_usable = k_ok[:, trunk]
    result, gated_trunk = smooth(q)
    limit = cfg.trunk_max_gated_fraction * np.count_nonzero(trunk_usable)
    if gated_trunk > limit and q[torso[0]] < q.max():
        best, _ = trunk_process_noise(
            (aligned.kinect_time_ns - t0) / 1e9,
            k_z[:, trunk],
            k_var[:, trunk],
            process_noise_candidates(float(q[torso[0]]), float(q.max())),
            gate=gate_threshold(cfg.outlier_chi2_probability),
            max_gap_s=cfg.max_gap_s,
        )
        if best > q[torso[0]]:
            q[torso] = best
            result, _ = smooth(q)

    # coverage after gating: confidence and flags per joint
    k_gated = result.gated[0]
    l_use = (l_ok & ~result.gated[1]) if with_leap else None
    cov = coverage(k_ok & ~k_gated, l_use, False)
    valid = cov.valid
    confidence = cov.confidence
    gaps = cov.runs
    n_interp = int(np.count_nonzero(cov.bridged))
    flags = cov.bridged.view(np.uint8) * np.uint8(JointFlag.INTERPOLATED)
    if with_leap:
        flags |= (cov.leap_near & valid).view(np.uint8) * np.uint8(JointFlag.LEAP)
    g_rows, g_joints = np.nonzero(k_gated)
    g_nodes, g_joints = _near_pairs(grid_ns, aligned.kinect_time_ns[g_rows], g_joints, tol_ns)
    replaced = valid[g_nodes, g_joints]
    flags[g_nodes[replaced], g_joints[replaced]] |= np.uint8(JointFlag.OUTLIER_REPLACED)
    positions = result.positions_m(valid)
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
        process_noise_torso=float(q[torso[0]]),
        kinect_gated=k_gated,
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


#: Kinect frames averaged into one sample of the trunk's pose before its fit (at 30 Hz,
#: 0.1 s, in which the trunk hardly moves: its fit and smoothing cost a third).
_TRUNK_POSE_BLOCK_FRAMES = 3


def _trunk_pose(
    aligned: AlignedSession,
    cfg: ProcessingConfig,
    grid_ns: IntArray,
    positions: FloatArray,
    template_m: FloatArray,
    kinect_gated: BoolArray | None,
) -> TrunkPose:
    """The ``"trunk_pose"`` body frame on the grid from the trunk's Kinect samples, where
    the smoothed trunk (``positions``) has at least three joints, as its fit needs."""
    known = np.count_nonzero(np.isfinite(positions[:, list(TRUNK_JOINTS), 0]), axis=1) >= 3
    t0 = int(grid_ns[0])
    return smooth_trunk_pose(
        (grid_ns - t0) / 1e9,
        (aligned.kinect_time_ns - t0) / 1e9,
        aligned.kinect_m,
        aligned.kinect_var_m2,
        template_m,
        known,
        block_s=_TRUNK_POSE_BLOCK_FRAMES * aligned.kinect_period_ns / 1e9,
        gate_probability=cfg.outlier_chi2_probability,
        max_gap_s=cfg.max_gap_s,
        gated=kinect_gated,
    )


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
    body_frame: Literal["trunk_pose", "trunk_fit", "joints"] = "joints",
    process_noise_torso: float = float("nan"),
    kinect_gated: BoolArray | None = None,
) -> ProcessedSession:
    """Body frame, TCP and arm angle of joints on a grid, with flags and the summary.

    ``body_frame`` as in :class:`~armcap.configs.ProcessingConfig` (the smoother passes
    the config's; the unsmoothed baselines keep the definition's ``"joints"``);
    ``process_noise_torso`` the trunk's process noise the smoother used (NaN: none);
    ``kinect_gated`` (m, 25) the Kinect samples the smoother gated (``"trunk_pose"``
    leaves them out).
    """
    arm: Literal["right", "left"] = cfg.arm
    pose_noise: tuple[float, ...] = ()
    if body_frame in ("trunk_pose", "trunk_fit"):
        sigma = kinect_sigma_m(spine_m=cfg.kinect_sigma_spine_m, hand_m=cfg.kinect_sigma_hand_m)
        template = trunk_template_m(positions)
        body2kinect = None
        if body_frame == "trunk_pose" and template is not None:
            pose = _trunk_pose(aligned, cfg, grid_ns, positions, template, kinect_gated)
            if np.all(np.isfinite(pose.process_noise)):  # else too few frames: the fit's
                body2kinect = pose.body2kinect
                pose_noise = tuple(float(v) for v in pose.process_noise)
        if body2kinect is None:
            trunk_sigma = sigma[list(TRUNK_JOINTS)]
            body2kinect = trunk_body_frames(positions, trunk_sigma, template_m=template)
    else:
        body2kinect = body2kinect_frames(positions)
    tcp2body, quat, psi = tcp_and_arm_angle(
        positions, body2kinect, arm=arm, reference=cfg.arm_angle_reference
    )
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
        process_noise_torso=process_noise_torso,
        body_frame_process_noise=pose_noise,
        leap_kinect_offset_m=float("nan")
        if aligned.kinect_only
        else leap_kinect_offset_m(
            aligned.kinect_time_ns,
            aligned.kinect_m,
            aligned.kinect_conf,
            aligned.leap_time_ns,
            aligned.leap_m,
            arm=arm,
            max_dt_ns=aligned.kinect_period_ns / 2,
        ),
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
