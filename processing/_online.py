"""Online processing: the pipeline frame by frame with the causal Kalman filter.

For the recorder (``armcap capture --process``): every Kinect frame yields an
:class:`OnlineFrame` (fused, filtered joints and the derived quantities at that frame);
every Leap frame updates the five shared points. Clocks are mapped onto the host time
base by a running lower envelope (the smallest ``host − device`` over the last few
seconds); with a calibration clock offset the Leap is pinned to the Kinect clock once,
after a warm-up, and then follows its own clock's drift.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from ..capture import KINECT_N_JOINTS, KinectFrame, LeapFrame, transform_points
from ..configs import ProcessingConfig
from ._derived import (
    TRUNK_JOINTS,
    arm_angles_rad,
    body2kinect_frames,
    tcp_poses_in_body,
    trunk_body_frames,
    trunk_template_m,
)
from ._errors import MissingCalibrationError
from ._fusion import (
    OFFSET_COLUMNS,
    OFFSET_POINTS,
    fused_joint_indices,
    kinect_confidence,
    kinect_sigma_m,
    kinect_variance_m2,
    leap_points_m,
    leap_variance_m2,
)
from ._kalman import CausalKalman
from ._pipeline import FrameFlag, JointFlag, joint_process_noise

__all__ = ["OnlineClock", "OnlineFrame", "OnlineProcessor"]

FloatArray = npt.NDArray[np.float64]

#: The trunk template of the online body frame (``body_frame = "trunk_fit"``, and
#: ``"trunk_pose"``, whose per-coordinate process noises need the whole session) is the
#: median of the filtered trunk over this span of Kinect frames, taken once the causal
#: filter has settled (``_TEMPLATE_AFTER_S`` after the first frame); before it is ready
#: the body frame is the definition's (``"joints"``), which a rigid trunk makes equal.
_TEMPLATE_AFTER_S = 1.0
_TEMPLATE_SPAN_S = 2.0
#: :attr:`OnlineProcessor.leap_kinect_offset_m` is over this many last Leap - Kinect pairs
#: of points (about 10 s of a Leap at 110 Hz and four points).
_OFFSET_PAIRS = 4096


class OnlineClock:
    """Device → host time by a running lower envelope of ``host − device``.

    The minimum is kept per one-second bucket over the last ``window_s`` seconds, so the
    estimate follows a drifting device clock within ``window_s × drift``.
    """

    def __init__(self, *, window_s: float = 10.0) -> None:
        self._buckets: collections.deque[tuple[int, int]] = collections.deque()
        self._window = int(window_s)
        self.first_device_ns: int | None = None
        self.offset_ns: int | None = None

    def add(self, device_ns: int, host_ns: int | None) -> int:
        """Record one frame and return its host-time-base stamp."""
        if self.first_device_ns is None:
            self.first_device_ns = device_ns
        if host_ns is None:
            # no host clock: the device clock is the time base
            self.offset_ns = 0
            return device_ns
        diff = host_ns - device_ns
        second = (device_ns - self.first_device_ns) // 1_000_000_000
        if self._buckets and self._buckets[-1][0] == second:
            if diff < self._buckets[-1][1]:
                self._buckets[-1] = (second, diff)
        else:
            self._buckets.append((second, diff))
            while self._buckets and self._buckets[0][0] <= second - self._window:
                self._buckets.popleft()
        self.offset_ns = min(b[1] for b in self._buckets)
        return device_ns + self.offset_ns

    def map(self, device_ns: int) -> int:
        """Host-time-base stamp of a device time (after at least one ``add``)."""
        return device_ns + (self.offset_ns or 0)


@dataclass(frozen=True, slots=True)
class OnlineFrame:
    """The processed state at one Kinect frame.

    Attributes
    ----------
    time_ns : int
        Host time base.
    positions_m : ndarray of shape (25, 3)
        Filtered joints, ``kinect`` frame; NaN where unknown.
    confidence : ndarray of shape (25,)
    joint_flags : ndarray of shape (25,), uint8
        :class:`JointFlag` bits.
    body2kinect, tcp2body : ndarray of shape (4, 4)
    tcp_quat_wxyz : ndarray of shape (4,)
        Sign continuous with the previous frame.
    arm_angle_rad : float
    frame_flags : int
        :class:`FrameFlag` bits.
    """

    time_ns: int
    positions_m: FloatArray
    confidence: FloatArray
    joint_flags: npt.NDArray[np.uint8]
    body2kinect: FloatArray
    tcp2body: FloatArray
    tcp_quat_wxyz: FloatArray
    arm_angle_rad: float
    frame_flags: int


class OnlineProcessor:
    """Fuse, filter and derive frame by frame (causal: no look-ahead).

    Parameters
    ----------
    config : ProcessingConfig, optional
    leap2kinect : ndarray of shape (4, 4), optional
        Needed as soon as a Leap frame holds a hand.
    clock_offset_ns : int, optional
        Leap device time + offset = Kinect device time.
    warmup_s : float
        With a clock offset, the Leap is pinned to the Kinect after this much data.

    Examples
    --------
    >>> proc = OnlineProcessor(leap2kinect=leap2kinect)  # doctest: +SKIP
    >>> for frame in merged_frames:  # doctest: +SKIP
    ...     out = proc.process(frame)
    ...     if out is not None:
    ...         print(out.arm_angle_rad)
    """

    def __init__(
        self,
        config: ProcessingConfig | None = None,
        *,
        leap2kinect: FloatArray | None = None,
        clock_offset_ns: int | None = None,
        warmup_s: float = 2.0,
    ) -> None:
        self.config = cfg = config or ProcessingConfig()
        self.leap2kinect = None if leap2kinect is None else np.asarray(leap2kinect, float)
        self.clock_offset_ns = clock_offset_ns
        self.filter = CausalKalman(
            KINECT_N_JOINTS,
            model=cfg.kalman_model,
            process_noise=joint_process_noise(cfg, online=True),
            gate_probability=cfg.outlier_chi2_probability,
            max_gap_s=cfg.max_gap_s,
        )
        self.kinect_clock = OnlineClock()
        self.leap_clock = OnlineClock()
        self._warmup_ns = int(warmup_s * 1e9)
        self._leap_shift_ns: int | None = None if clock_offset_ns is not None else 0
        self._t0_ns: int | None = None
        self._fused = np.asarray(fused_joint_indices(cfg.arm))
        self._conf = np.zeros(KINECT_N_JOINTS)
        self._last_meas_ns = np.full(KINECT_N_JOINTS, np.iinfo(np.int64).min // 2)
        self._last_leap_ns = np.iinfo(np.int64).min // 2
        self._last_kinect_device: int | None = None
        self._last_leap_device: int | None = None
        self._quat: FloatArray | None = None
        self._saw_leap = False
        self._period_ns = 1e9 / 30.0
        self.n_kinect = self.n_leap = self.n_dropped = 0
        sigma = kinect_sigma_m(spine_m=cfg.kinect_sigma_spine_m, hand_m=cfg.kinect_sigma_hand_m)
        self._trunk_sigma_m = sigma[list(TRUNK_JOINTS)]
        self._trunk = list(TRUNK_JOINTS)
        self._trunk_frames: list[FloatArray] = []
        self._template_from_s = _TEMPLATE_AFTER_S
        #: The trunk in the body frame once it is known (``trunk_template_m``), else None.
        self.trunk_template_m: FloatArray | None = None
        # the last Kinect measurement (raw, Tracked only) of the points the Leap measures
        self._offset_joints = self._fused[list(OFFSET_COLUMNS)]
        self._kinect_points = np.full((len(OFFSET_POINTS), 3), np.nan)
        self._kinect_points_ns = np.iinfo(np.int64).min // 2
        self._pairs = np.full((_OFFSET_PAIRS, 3), np.nan)  # ring buffer of Leap - Kinect
        self.n_offset_pairs = 0

    def _seconds(self, t_ns: int) -> float:
        if self._t0_ns is None:
            self._t0_ns = t_ns
        return (t_ns - self._t0_ns) / 1e9

    def process(self, frame: Any) -> OnlineFrame | None:
        """Process a :class:`KinectFrame` (returns its result) or a :class:`LeapFrame`."""
        if isinstance(frame, KinectFrame):
            return self.process_kinect(frame)
        if isinstance(frame, LeapFrame):
            self.process_leap(frame)
            return None
        raise TypeError(
            "OnlineProcessor.process: expected a KinectFrame or LeapFrame, got "
            f"{type(frame).__name__}"
        )

    def process_leap(self, frame: LeapFrame) -> None:
        """Update the shared points with one Leap frame."""
        dev = frame.device_time_ns
        if self._last_leap_device is not None and dev <= self._last_leap_device:
            self.n_dropped += 1
            return
        self._last_leap_device = dev
        self.n_leap += 1
        t_leap = self.leap_clock.add(dev, frame.host_time_ns)
        side = self.config.arm
        hand = next((h for h in frame.hands if h.side == side), None)
        if hand is None or hand.confidence <= 0:
            return
        if self.leap2kinect is None:
            raise MissingCalibrationError(
                "the Leap sees the hand but no leap2kinect calibration was given: run "
                "'armcap calibrate' first",
                stream="leap",
            )
        if self._leap_shift_ns is None:
            if self._last_kinect_device is None or (
                self.leap_clock.first_device_ns is not None
                and dev - self.leap_clock.first_device_ns < self._warmup_ns
            ):
                return  # pin the clocks first
            assert self.clock_offset_ns is not None
            pinned = self.kinect_clock.map(dev + int(self.clock_offset_ns))
            self._leap_shift_ns = t_leap - pinned
        t_ns = t_leap - self._leap_shift_ns
        self._saw_leap = True
        pts = leap_points_m(
            hand.palm_position_m[None],
            hand.wrist_m[None],
            hand.elbow_m[None],
            hand.finger_tips_m[None],
        )
        cfg = self.config
        var = leap_variance_m2(
            np.array([hand.confidence]),
            pts,
            sigma_m=cfg.leap_sigma_m,
            best_range_m=cfg.leap_best_range_m,
        )[0]
        z = np.full((KINECT_N_JOINTS, 3), np.nan)
        v = np.full(KINECT_N_JOINTS, np.inf)
        z[self._fused] = transform_points(self.leap2kinect, pts[0])
        v[self._fused] = var
        if abs(t_ns - self._kinect_points_ns) <= self._period_ns / 2:
            self._add_pairs(z[self._offset_joints] - self._kinect_points)
        self.filter.predict(self._seconds(t_ns))
        gated = self.filter.update(z, v)
        ok = np.isfinite(v) & ~gated
        self._conf[ok] = hand.confidence
        self._last_meas_ns[ok] = t_ns
        self._last_leap_ns = t_ns

    def process_kinect(self, frame: KinectFrame) -> OnlineFrame | None:
        """Update with one Kinect frame (its first body) and return the processed frame."""
        dev = frame.device_time_ns
        if self._last_kinect_device is not None and dev <= self._last_kinect_device:
            self.n_dropped += 1
            return None
        if self._last_kinect_device is not None:
            self._period_ns = 0.9 * self._period_ns + 0.1 * min(dev - self._last_kinect_device, 1e8)
        self._last_kinect_device = dev
        self.n_kinect += 1
        t_ns = self.kinect_clock.add(dev, frame.host_time_ns)
        cfg = self.config
        z = np.full((KINECT_N_JOINTS, 3), np.nan)
        v = np.full(KINECT_N_JOINTS, np.inf)
        conf = np.zeros(KINECT_N_JOINTS)
        if frame.bodies:
            body = frame.bodies[0]
            state = np.asarray(body.tracking_state)[None]
            z = np.asarray(body.positions_m, float)
            v = kinect_variance_m2(
                state,
                spine_m=cfg.kinect_sigma_spine_m,
                hand_m=cfg.kinect_sigma_hand_m,
                inferred_factor=cfg.kinect_inferred_factor,
            )[0]
            conf = kinect_confidence(state)[0]
            tracked = conf[self._offset_joints] >= 1.0
            self._kinect_points = np.where(tracked[:, None], z[self._offset_joints], np.nan)
            self._kinect_points_ns = t_ns
        self.filter.predict(self._seconds(t_ns))
        gated = self.filter.update(z, v)
        ok = np.isfinite(v) & np.all(np.isfinite(z), axis=-1) & ~gated
        self._conf[ok] = np.maximum(
            conf[ok],
            np.where(self._last_meas_ns[ok] >= t_ns - self._period_ns / 2, self._conf[ok], 0.0),
        )
        self._last_meas_ns[ok] = t_ns
        return self._output(t_ns, gated)

    def _add_pairs(self, diff: FloatArray) -> None:
        diff = diff[np.all(np.isfinite(diff), axis=1)]
        rows = (self.n_offset_pairs + np.arange(diff.shape[0])) % _OFFSET_PAIRS
        self._pairs[rows] = diff
        self.n_offset_pairs += diff.shape[0]

    @property
    def leap_kinect_offset_m(self) -> float:
        """How far the Leap's hand lies from the Kinect's over the last pairs (m; as
        :func:`~armcap.processing.leap_kinect_offset_m` for a whole session: a Leap sample
        and the Kinect's Tracked sample of the same point within half a Kinect period).
        NaN before any pair."""
        pairs = self._pairs[: min(self.n_offset_pairs, _OFFSET_PAIRS)]
        if pairs.shape[0] == 0:
            return float("nan")
        return float(np.linalg.norm(np.median(pairs, axis=0)))

    def _body_frame(self, t_ns: int, joints: FloatArray) -> FloatArray:
        """body2kinect (1, 4, 4) of the filtered joints (1, 25, 3), per ``body_frame``
        (``"trunk_pose"`` as ``"trunk_fit"``)."""
        if self.config.body_frame == "joints":
            return body2kinect_frames(joints)
        if self.trunk_template_m is None:
            age_s = self._seconds(t_ns)
            if age_s >= self._template_from_s and np.all(np.isfinite(joints[0, self._trunk])):
                self._trunk_frames.append(joints[0].copy())
            if age_s >= self._template_from_s + _TEMPLATE_SPAN_S:
                if self._trunk_frames:
                    self.trunk_template_m = trunk_template_m(np.array(self._trunk_frames))
                # too few whole trunks (None): collect over the next span
                self._trunk_frames = []
                self._template_from_s = age_s
            if self.trunk_template_m is None:
                return body2kinect_frames(joints)
        return trunk_body_frames(joints, self._trunk_sigma_m, template_m=self.trunk_template_m)

    def _output(self, t_ns: int, gated: npt.NDArray[np.bool_]) -> OnlineFrame:
        cfg = self.config
        pos = self.filter.positions()
        alive = np.all(np.isfinite(pos), axis=-1)
        recent = (t_ns - self._last_meas_ns) <= self._period_ns / 2
        flags = np.zeros(KINECT_N_JOINTS, np.uint8)
        flags[alive & ~recent] |= np.uint8(JointFlag.INTERPOLATED)
        flags[gated & alive] |= np.uint8(JointFlag.OUTLIER_REPLACED)
        leap_recent = (t_ns - self._last_leap_ns) <= self._period_ns / 2
        if leap_recent:
            flags[self._fused] |= np.uint8(JointFlag.LEAP)
        conf = np.where(alive, np.where(recent, self._conf, 0.5 * self._conf), 0.0)
        joints = pos[None]
        b2k = self._body_frame(t_ns, joints)
        tcp2body, quat = tcp_poses_in_body(joints, b2k, arm=cfg.arm)
        q = quat[0]
        if self._quat is not None and np.all(np.isfinite(q)) and np.dot(q, self._quat) < 0:
            q = -q
        if np.all(np.isfinite(q)):
            self._quat = q
        psi = float(arm_angles_rad(joints, b2k, arm=cfg.arm, reference=cfg.arm_angle_reference)[0])
        ff = 0
        if not self._saw_leap:
            ff |= FrameFlag.KINECT_ONLY
        if leap_recent:
            ff |= FrameFlag.LEAP_HAND
        if not np.all(np.isfinite(b2k)):
            ff |= FrameFlag.BODY_INVALID
        if not np.all(np.isfinite(tcp2body)):
            ff |= FrameFlag.TCP_INVALID
        if not np.isfinite(psi):
            ff |= FrameFlag.ARM_ANGLE_INVALID
        if np.any(flags & JointFlag.INTERPOLATED):
            ff |= FrameFlag.INTERPOLATED
        if np.any(gated):
            ff |= FrameFlag.OUTLIER
        return OnlineFrame(
            time_ns=int(t_ns),
            positions_m=pos,
            confidence=conf,
            joint_flags=flags,
            body2kinect=b2k[0],
            tcp2body=tcp2body[0],
            tcp_quat_wxyz=q,
            arm_angle_rad=psi,
            frame_flags=int(ff),
        )
