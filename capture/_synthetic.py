"""The synthetic recording world: a subject, a Kinect v2 and a Leap Motion, with ground truth.

``generate_session(config)`` draws everything from ``config.seed`` (deterministic) and
returns a :class:`SyntheticSession` holding the two sensor streams as arrays, exactly
what the sensors would report (own clocks, noise, drop-outs, tracking states), and the
:class:`GroundTruth` they were made from. Its ``kinect_source()`` and ``leap_source()``
are ``FrameSource``s, so the synthetic world travels through the same pipeline as a
real recording; ``save(folder)`` writes it in the real file formats.

Clocks: true time ``t_s`` starts at 0 with the session. The Kinect stamps frames with
``t + kinect_clock_offset`` in 100 ns ticks; the Leap with ``t·(1 + drift) +
leap_clock_offset`` in µs; the host stamps arrival at ``host_epoch + t + latency``.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from ..configs import CalibrationConfig, KinectSimConfig, SyntheticConfig
from ..datasets._skeleton import KINECT_N_JOINTS, KinectJoint, TrackingState
from ._arm import NATURAL_POSE_RAD
from ._frame import KinectBody, KinectFrame, LeapFrame, LeapHand
from ._geometry import transform_points
from ._synthetic_motion import SubjectMotion, plan_reaches

if TYPE_CHECKING:
    from ._synthetic_board import BoardView

__all__ = [
    "HOST_EPOCH_NS",
    "GroundTruth",
    "KinectStream",
    "LeapStream",
    "SyntheticKinectSource",
    "SyntheticLeapSource",
    "SyntheticSession",
    "generate_session",
    "kinect_noise_sigma_m",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

#: Host clock at true time 0 (2026-01-01T00:00:00Z): outputs never depend on when they ran.
HOST_EPOCH_NS = 1_767_225_600_000_000_000

#: How far along the kinematic chain each Kinect joint is (0 spine ... 1 hand tip); the
#: noise standard deviation interpolates between ``noise_spine_m`` and ``noise_hand_m``.
_NOISE_FACTOR = np.zeros(KINECT_N_JOINTS)
for _j, _f in {
    "Neck": 0.1,
    "Head": 0.15,
    "SpineShoulder": 0.05,
    "ShoulderLeft": 0.2,
    "ShoulderRight": 0.2,
    "ElbowLeft": 0.4,
    "ElbowRight": 0.4,
    "WristLeft": 0.6,
    "WristRight": 0.6,
    "HandLeft": 0.8,
    "HandRight": 0.8,
    "HandTipLeft": 1.0,
    "HandTipRight": 1.0,
    "ThumbLeft": 1.0,
    "ThumbRight": 1.0,
    "HipLeft": 0.1,
    "HipRight": 0.1,
    "KneeLeft": 0.3,
    "KneeRight": 0.3,
    "AnkleLeft": 0.45,
    "AnkleRight": 0.45,
    "FootLeft": 0.55,
    "FootRight": 0.55,
}.items():
    _NOISE_FACTOR[KinectJoint[_j]] = _f


def kinect_noise_sigma_m(kinect: KinectSimConfig) -> FloatArray:
    """Each Kinect joint's noise standard deviation (25,) in the synthetic world while
    Tracked, metres (per coordinate): from ``noise_spine_m`` at the spine to
    ``noise_hand_m`` at the hand tip along the kinematic chain."""
    return kinect.noise_spine_m + (kinect.noise_hand_m - kinect.noise_spine_m) * _NOISE_FACTOR


_OCCLUDABLE = np.array(
    [
        KinectJoint.WristRight,
        KinectJoint.HandRight,
        KinectJoint.HandTipRight,
        KinectJoint.ThumbRight,
    ]
)
_KINECT_FOV_HALF_RAD = np.radians([70.6 / 2, 60.0 / 2])
_KINECT_RANGE_M = (0.5, 4.5)


def _frozen(a: Any) -> Any:
    arr = np.asarray(a)
    arr.flags.writeable = False
    return arr


def _transform(rotation: FloatArray, origin: FloatArray) -> FloatArray:
    out = np.eye(4)
    out[:3, :3] = rotation
    out[:3, 3] = origin
    return out


def _rot_about(axis: FloatArray, angle: float) -> FloatArray:
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    rotation: FloatArray = np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k
    return rotation


#: Axes of a sensor that faces the subject (kinect) or lies before it facing up with +Z
#: toward the subject (leap), as columns in the world (= body at rest) frame. Both have
#: X = −y (the subject's right), Y = z (up), Z = −x.
_FACING_SUBJECT = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


@dataclass(frozen=True)
class GroundTruth:
    """Everything the synthetic sensors were generated from.

    Attributes
    ----------
    motion : SubjectMotion
        The subject's true motion: ``motion.evaluate(t_s)`` at any true times.
    kinect2world, leap2world, leap2kinect : ndarray of shape (4, 4)
        Sensor poses; ``leap2kinect`` maps points from the ``leap`` to the ``kinect``
        frame.
    kinect_clock_offset_ns : int
        Kinect device time minus true time.
    leap_clock_offset_ns : int
        Leap device time at true time 0.
    leap_drift_ppm : float
        Leap clock rate error: device time = t·(1 + drift·1e-6) + offset.
    host_epoch_ns : int
        Host clock at true time 0.
    segments_s : ndarray of shape (n_segments, 2)
        True start and end of every reach (rest to rest), seconds.
    kinect_t_s, leap_t_s : ndarray
        True time of every emitted Kinect and Leap frame.
    """

    motion: SubjectMotion
    kinect2world: FloatArray
    leap2world: FloatArray
    leap2kinect: FloatArray
    kinect_clock_offset_ns: int
    leap_clock_offset_ns: int
    leap_drift_ppm: float
    host_epoch_ns: int
    segments_s: FloatArray
    kinect_t_s: FloatArray
    leap_t_s: FloatArray

    def host_ns_from_true_s(self, t_s: FloatArray) -> IntArray:
        """Host clock reading (ns) at true times (no arrival latency)."""
        return self.host_epoch_ns + np.round(np.asarray(t_s, float) * 1e9).astype(np.int64)

    def true_s_from_kinect_device_ns(self, device_ns: IntArray) -> FloatArray:
        """True time of Kinect device time stamps."""
        return (np.asarray(device_ns, np.int64) - self.kinect_clock_offset_ns) / 1e9

    def true_s_from_leap_device_ns(self, device_ns: IntArray) -> FloatArray:
        """True time of Leap device time stamps (undoing offset and drift)."""
        d = (np.asarray(device_ns, np.int64) - self.leap_clock_offset_ns) / 1e9
        return d / (1.0 + self.leap_drift_ppm * 1e-6)

    def kinect_truth(self) -> dict[str, FloatArray]:
        """True state at every Kinect frame, with ``joints_m`` in the ``kinect`` frame."""
        truth = self.motion.evaluate(self.kinect_t_s)
        world2kinect = np.linalg.inv(self.kinect2world)
        truth["joints_m"] = transform_points(world2kinect, truth["joints_m"])
        return truth

    def to_json(self) -> dict[str, Any]:
        """The scalar ground truth and segments as plain JSON values."""
        return {
            "leap2kinect": self.leap2kinect.tolist(),
            "kinect2world": self.kinect2world.tolist(),
            "leap2world": self.leap2world.tolist(),
            "kinect_clock_offset_ns": self.kinect_clock_offset_ns,
            "leap_clock_offset_ns": self.leap_clock_offset_ns,
            "leap_drift_ppm": self.leap_drift_ppm,
            "host_epoch_ns": self.host_epoch_ns,
            "segments_s": self.segments_s.tolist(),
            "arm_dh": self.motion.dh.tolist(),
            "arm_base2body": self.motion.base2body.tolist(),
        }


@dataclass(frozen=True)
class KinectStream:
    """What the synthetic Kinect reported, one row per emitted frame.

    Attributes
    ----------
    device_time_ns, host_time_ns : ndarray of shape (n,), int64
    positions_m : ndarray of shape (n, 25, 3)
        ``kinect`` frame, NaN where NotTracked.
    tracking_state : ndarray of shape (n, 25), uint8
    body_id : int
    """

    device_time_ns: IntArray
    host_time_ns: IntArray
    positions_m: FloatArray
    tracking_state: npt.NDArray[np.uint8]
    body_id: int = 72057594037944738

    def __len__(self) -> int:
        return int(self.device_time_ns.size)


@dataclass(frozen=True)
class LeapStream:
    """What the synthetic Leap reported, one row per frame (hand fields NaN when absent).

    Attributes
    ----------
    device_time_ns, host_time_ns, frame_id : ndarray of shape (n,), int64
    present : ndarray of shape (n,), bool
        Whether the frame holds the (right) hand.
    hand_id : ndarray of shape (n,), int64
        New id each time the hand is found again; −1 when absent.
    confidence : ndarray of shape (n,)
    palm_position_m, palm_normal, direction, palm_velocity_m_s, wrist_m, elbow_m : (n, 3)
        ``leap`` frame.
    finger_joints_m : ndarray of shape (n, 5, 5, 3)
    finger_tips_m : ndarray of shape (n, 5, 3)
    pinch_strength, grab_strength : ndarray of shape (n,)
    """

    device_time_ns: IntArray
    host_time_ns: IntArray
    frame_id: IntArray
    present: npt.NDArray[np.bool_]
    hand_id: IntArray
    confidence: FloatArray
    palm_position_m: FloatArray
    palm_normal: FloatArray
    direction: FloatArray
    palm_velocity_m_s: FloatArray
    wrist_m: FloatArray
    elbow_m: FloatArray
    finger_joints_m: FloatArray
    finger_tips_m: FloatArray
    pinch_strength: FloatArray
    grab_strength: FloatArray

    def __len__(self) -> int:
        return int(self.device_time_ns.size)


class _SourceBase:
    device: str
    name: str

    def __enter__(self) -> _SourceBase:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def close(self) -> None:
        """Nothing to release; present for symmetry with file and live sources."""

    @staticmethod
    def _window(times: IntArray, start_ns: int | None, end_ns: int | None) -> range:
        lo = 0 if start_ns is None else int(np.searchsorted(times, start_ns, side="left"))
        hi = times.size if end_ns is None else int(np.searchsorted(times, end_ns, side="left"))
        return range(lo, hi)


class SyntheticKinectSource(_SourceBase):
    """``FrameSource`` replaying a synthetic Kinect stream."""

    device = "kinect"

    def __init__(self, stream: KinectStream, *, name: str = "synthetic:kinect") -> None:
        self.stream = stream
        self.name = name

    def frames(
        self, *, start_ns: int | None = None, end_ns: int | None = None
    ) -> Iterator[KinectFrame]:
        """Yield the Kinect frames with ``start_ns <= device_time_ns < end_ns``."""
        s = self.stream
        for i in self._window(s.device_time_ns, start_ns, end_ns):
            body = KinectBody(s.body_id, s.positions_m[i], s.tracking_state[i])
            yield KinectFrame(int(s.device_time_ns[i]), int(s.host_time_ns[i]), i, (body,))


class SyntheticLeapSource(_SourceBase):
    """``FrameSource`` replaying a synthetic Leap stream."""

    device = "leap"

    def __init__(self, stream: LeapStream, *, name: str = "synthetic:leap") -> None:
        self.stream = stream
        self.name = name

    def frames(
        self, *, start_ns: int | None = None, end_ns: int | None = None
    ) -> Iterator[LeapFrame]:
        """Yield the Leap frames with ``start_ns <= device_time_ns < end_ns``."""
        s = self.stream
        for i in self._window(s.device_time_ns, start_ns, end_ns):
            hands: tuple[LeapHand, ...] = ()
            if s.present[i]:
                hands = (
                    LeapHand(
                        hand_id=int(s.hand_id[i]),
                        side="right",
                        confidence=float(s.confidence[i]),
                        palm_position_m=s.palm_position_m[i],
                        palm_normal=s.palm_normal[i],
                        direction=s.direction[i],
                        finger_joints_m=s.finger_joints_m[i],
                        finger_tips_m=s.finger_tips_m[i],
                        palm_velocity_m_s=s.palm_velocity_m_s[i],
                        wrist_m=s.wrist_m[i],
                        elbow_m=s.elbow_m[i],
                        pinch_strength=float(s.pinch_strength[i]),
                        grab_strength=float(s.grab_strength[i]),
                    ),
                )
            yield LeapFrame(
                int(s.device_time_ns[i]), int(s.host_time_ns[i]), int(s.frame_id[i]), hands
            )


@dataclass(frozen=True)
class SyntheticSession:
    """A generated session: both sensor streams and the ground truth behind them."""

    config: SyntheticConfig
    truth: GroundTruth
    kinect: KinectStream
    leap: LeapStream
    _cache: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    def kinect_source(self) -> SyntheticKinectSource:
        """The Kinect stream as a ``FrameSource``."""
        return SyntheticKinectSource(self.kinect, name=f"synthetic:kinect(seed={self.config.seed})")

    def leap_source(self) -> SyntheticLeapSource:
        """The Leap stream as a ``FrameSource``."""
        return SyntheticLeapSource(self.leap, name=f"synthetic:leap(seed={self.config.seed})")

    def board_views(
        self,
        *,
        noise_std: float = 0.0,
        blur_sigma_px: float = 0.0,
        n_views: int | None = None,
        calibration: CalibrationConfig | None = None,
    ) -> tuple[BoardView, ...]:
        """Checkerboard images as both sensors' cameras see the board at several poses.

        The board is ``config.board`` (one odd and one even inner-corner count); the
        cameras are the default synthetic Kinect IR and Leap cameras; images are in
        OpenCV optical frames related to the tracking frames by ``calibration``'s
        ``optical2<sensor>`` transforms; every view carries its true poses. Deterministic
        from the seed.
        """
        from ._camera import kinect_ir_camera, leap_camera
        from ._synthetic_board import render_board_views, transform_from_rotation_origin

        cal = calibration or CalibrationConfig()
        rng = np.random.default_rng(np.random.SeedSequence(self.config.seed).spawn(6)[5])
        return render_board_views(
            self.config.board,
            leap2kinect=self.truth.leap2kinect,
            kinect_camera=kinect_ir_camera(),
            leap_camera=leap_camera(),
            kinect_optical2kinect=transform_from_rotation_origin(
                cal.kinect_optical2kinect_rotation, cal.kinect_optical_origin_m
            ),
            leap_optical2leap=transform_from_rotation_origin(
                cal.leap_optical2leap_rotation, cal.leap_optical_origin_m
            ),
            rng=rng,
            n_views=n_views or self.config.board.n_views,
            noise_std=noise_std,
            blur_sigma_px=blur_sigma_px,
        )

    def save_board_views(
        self, folder: str | Path, *, noise_std: float = 2.0, blur_sigma_px: float = 0.7
    ) -> dict[str, list[Path]]:
        """Write the board views as PNG files, ``kinect/view_NN.png`` and ``leap/view_NN.png``."""
        import cv2

        folder = Path(folder)
        out: dict[str, list[Path]] = {"kinect": [], "leap": []}
        for sensor in out:
            (folder / sensor).mkdir(parents=True, exist_ok=True)
        views = self.board_views(noise_std=noise_std, blur_sigma_px=blur_sigma_px)
        for i, view in enumerate(views):
            for sensor, image in (("kinect", view.kinect_image), ("leap", view.leap_image)):
                path = folder / sensor / f"view_{i:02d}.png"
                if not cv2.imwrite(str(path), image):
                    raise OSError(f"{path}: could not write the image")
                out[sensor].append(path)
        return out

    def save(self, folder: str | Path, *, compress_leap: bool = True) -> dict[str, Path]:
        """Write the session in the real file formats plus its ground truth.

        Files: ``kinect.csv`` (Microsoft KinectReader CSV), ``leap.json.lz`` (or
        ``leap.json`` when ``compress_leap`` is false: leapjs-playback, plain frames),
        ``truth.json`` (transforms, clocks, segments) and ``truth.npz`` (per-frame
        true joint angles, joints, TCP and arm angle at the Kinect frames).
        """
        from ._writers import write_kinect_csv, write_leap_playback

        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        paths = {
            "kinect": folder / "kinect.csv",
            "leap": folder / ("leap.json.lz" if compress_leap else "leap.json"),
            "truth_json": folder / "truth.json",
            "truth_npz": folder / "truth.npz",
        }
        write_kinect_csv(paths["kinect"], self.kinect_source().frames())
        write_leap_playback(
            paths["leap"],
            self.leap_source().frames(),
            compress=compress_leap,
            metadata={"title": f"armcap synthetic session, seed {self.config.seed}"},
        )
        paths["truth_json"].write_text(json.dumps(self.truth.to_json(), indent=1), encoding="utf-8")
        kt = self.truth.kinect_truth()
        np.savez_compressed(
            paths["truth_npz"],
            kinect_t_s=self.truth.kinect_t_s,
            kinect_device_time_ns=self.kinect.device_time_ns,
            q_rad=kt["q_rad"],
            joints_kinect_m=kt["joints_m"],
            tcp2body=kt["tcp2body"],
            tcp_quat_wxyz=kt["tcp_quat_wxyz"],
            arm_angle_rad=kt["arm_angle_rad"],
            segments_s=self.truth.segments_s,
        )
        return paths


# -- generation ------------------------------------------------------------------------------


def _sensor_poses(config: SyntheticConfig, motion: SubjectMotion) -> tuple[FloatArray, FloatArray]:
    k = config.kinect
    tilt = _rot_about(np.array([1.0, 0.0, 0.0]), np.radians(k.tilt_deg))
    kinect2world = _transform(
        _FACING_SUBJECT @ tilt, np.array([k.distance_m, k.lateral_m, k.height_m])
    )
    # the Leap lies on the table below the hand of the natural pose
    tcp_rest = motion.tcp_at_rest_m(NATURAL_POSE_RAD)
    leap = config.leap
    origin = tcp_rest - np.array([0.0, 0.0, leap.below_hand_m]) + np.asarray(leap.offset_in_body_m)
    yaw = _rot_about(np.array([0.0, 1.0, 0.0]), np.radians(leap.yaw_deg))
    leap2world = _transform(_FACING_SUBJECT @ yaw, origin)
    return kinect2world, leap2world


def _kinect_stream(
    config: SyntheticConfig,
    motion: SubjectMotion,
    kinect2world: FloatArray,
    clock_offset_ns: int,
    rng: np.random.Generator,
) -> tuple[KinectStream, FloatArray]:
    k = config.kinect
    period = 1.0 / k.rate_hz
    n_slots = int(np.floor(config.duration_s / period))
    t = (np.arange(n_slots) + 0.5) * period + rng.normal(0.0, k.jitter_ms * 1e-3, n_slots)
    t = np.clip(t, 0.0, config.duration_s)
    keep = rng.random(n_slots) >= k.drop_probability
    t = np.sort(t[keep])
    n = t.size

    truth = motion.evaluate(t)
    world2kinect = np.linalg.inv(kinect2world)
    positions = transform_points(world2kinect, truth["joints_m"])
    state = np.full((n, KINECT_N_JOINTS), TrackingState.Tracked, dtype=np.uint8)

    sigma = kinect_noise_sigma_m(k)
    noise = rng.normal(0.0, 1.0, (n, KINECT_N_JOINTS, 3)) * sigma[None, :, None]

    # occlusion bursts of the right hand: Inferred, noisier and biased; sometimes lost
    n_bursts = rng.poisson(k.occlusion_rate_hz * config.duration_s)
    for _ in range(n_bursts):
        start = rng.uniform(0.0, config.duration_s)
        stop = start + rng.uniform(*k.occlusion_duration_s)
        rows = (t >= start) & (t < stop)
        bias = rng.normal(0.0, 2.0 * k.noise_hand_m, 3)
        for j in _OCCLUDABLE:
            state[rows, j] = TrackingState.Inferred
            noise[rows, j] = noise[rows, j] * 2.0 + bias
        if rng.random() < 0.25:
            state[rows, KinectJoint.ThumbRight] = TrackingState.NotTracked
            state[rows, KinectJoint.HandTipRight] = TrackingState.NotTracked
    # rare single-frame Inferred glitches anywhere
    glitch = rng.random((n, KINECT_N_JOINTS)) < 0.002
    state[glitch & (state == TrackingState.Tracked)] = TrackingState.Inferred

    positions = positions + noise
    # outside the depth camera's field of view or range: NotTracked
    x, y, z = positions[..., 0], positions[..., 1], positions[..., 2]
    outside = (
        (np.abs(np.arctan2(x, z)) > _KINECT_FOV_HALF_RAD[0])
        | (np.abs(np.arctan2(y, z)) > _KINECT_FOV_HALF_RAD[1])
        | (z < _KINECT_RANGE_M[0])
        | (z > _KINECT_RANGE_M[1])
    )
    state[outside] = TrackingState.NotTracked
    positions[state == TrackingState.NotTracked] = np.nan

    t_ns = np.round(t * 1e9).astype(np.int64)
    ticks = (t_ns + clock_offset_ns) // 100
    device_ns = ticks * 100
    latency_ns = np.round(rng.uniform(*k.latency_ms, n) * 1e6).astype(np.int64)
    host_ns = np.maximum.accumulate(HOST_EPOCH_NS + t_ns + latency_ns)
    stream = KinectStream(_frozen(device_ns), _frozen(host_ns), _frozen(positions), _frozen(state))
    return stream, t


def _leap_times(config: SyntheticConfig, rng: np.random.Generator) -> FloatArray:
    leap = config.leap
    n_max = int(config.duration_s * leap.rate_hz * (1 + leap.rate_variation) * 1.2) + 10
    phase = rng.uniform(0, 2 * np.pi)
    nominal = np.arange(n_max) / leap.rate_hz
    rate = leap.rate_hz * (1.0 + leap.rate_variation * np.sin(2 * np.pi * nominal / 6.3 + phase))
    dt = 1.0 / rate + rng.normal(0.0, leap.jitter_ms * 1e-3, n_max)
    dt = np.maximum(dt, 0.25 / leap.rate_hz)
    t = rng.uniform(0, 1.0 / leap.rate_hz) + np.concatenate([[0.0], np.cumsum(dt[:-1])])
    return t[t < config.duration_s]


def _leap_visibility(
    palm_leap_m: FloatArray, config: SyntheticConfig
) -> tuple[FloatArray, FloatArray]:
    """Confidence in [0, 1] and the margin to the edge of the tracking volume (< 0: lost)."""
    leap = config.leap
    x, y, z = palm_leap_m[:, 0], palm_leap_m[:, 1], palm_leap_m[:, 2]
    r = np.linalg.norm(palm_leap_m, axis=1)
    half_x, half_z = np.radians(leap.fov_deg[0] / 2), np.radians(leap.fov_deg[1] / 2)
    ang_x = np.abs(np.arctan2(x, y))
    ang_z = np.abs(np.arctan2(z, y))
    margin = np.minimum.reduce(
        [
            1.0 - ang_x / half_x,
            1.0 - ang_z / half_z,
            (r - leap.range_m[0]) / 0.05,
            (leap.range_m[1] - r) / 0.25,
            np.where(y > 0, 1.0, -1.0),
        ]
    )
    smooth = np.clip(margin / 0.45, 0.0, 1.0)
    confidence = np.where(margin > 0, 0.2 + 0.8 * smooth**2 * (3 - 2 * smooth), 0.0)
    return confidence, margin


def _leap_stream(
    config: SyntheticConfig,
    motion: SubjectMotion,
    leap2world: FloatArray,
    clock_offset_ns: int,
    drift_ppm: float,
    rng: np.random.Generator,
) -> tuple[LeapStream, FloatArray]:
    leap = config.leap
    t = _leap_times(config, rng)
    n = t.size
    truth = motion.evaluate(t)
    world2leap = np.linalg.inv(leap2world)
    palm = transform_points(world2leap, truth["palm_m"])
    confidence, margin = _leap_visibility(palm, config)
    present = margin > 0
    n_drop = rng.poisson(leap.dropout_rate_hz * config.duration_s)
    for _ in range(n_drop):
        start = rng.uniform(0.0, config.duration_s)
        present &= ~((t >= start) & (t < start + rng.uniform(*leap.dropout_duration_s)))

    rotation = world2leap[:3, :3]
    fingers = transform_points(world2leap, truth["fingers_m"])  # (n, 5, 6, 3)
    wrist = transform_points(world2leap, truth["joints_m"][:, KinectJoint.WristRight])
    elbow = transform_points(world2leap, truth["joints_m"][:, KinectJoint.ElbowRight])
    normal = truth["palm_normal"] @ rotation.T
    direction = truth["hand_direction"] @ rotation.T
    velocity = np.gradient(palm, t, axis=0) if n > 1 else np.zeros_like(palm)

    sigma = leap.noise_m * (1.0 + 2.0 * (1.0 - confidence))
    common = rng.normal(0.0, 1.0, (n, 3)) * sigma[:, None]
    palm = palm + common + rng.normal(0.0, 0.5, (n, 3)) * sigma[:, None]
    fingers = (
        fingers
        + common[:, None, None]
        + rng.normal(0.0, 0.5, fingers.shape) * sigma[:, None, None, None]
    )
    wrist = wrist + common + rng.normal(0.0, 1.5, (n, 3)) * sigma[:, None]
    elbow = elbow + rng.normal(0.0, 5.0, (n, 3)) * sigma[:, None]
    normal = normal + rng.normal(0.0, 0.01, (n, 3))
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    direction = direction + rng.normal(0.0, 0.01, (n, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    observed_conf = np.clip(confidence + rng.normal(0.0, 0.02, n), 0.05, 1.0)
    pinch_gap = np.linalg.norm(fingers[:, 0, 5] - fingers[:, 1, 5], axis=1)
    pinch = np.clip(1.0 - (pinch_gap - 0.02) / 0.06, 0.0, 1.0)

    # a new hand id every time the hand is found again
    found = present & ~np.concatenate([[False], present[:-1]])
    hand_id = np.where(present, 40 + np.cumsum(found), -1).astype(np.int64)

    absent = ~present

    def mask(a: FloatArray) -> FloatArray:
        a = np.array(a, copy=True)
        a[absent] = np.nan
        return a

    t_ns = np.round(t * 1e9).astype(np.int64)
    device_us = np.round((t_ns * (1.0 + drift_ppm * 1e-6) + clock_offset_ns) / 1000.0).astype(
        np.int64
    )
    latency_ns = np.round(rng.uniform(*leap.latency_ms, n) * 1e6).astype(np.int64)
    host_ns = np.maximum.accumulate(HOST_EPOCH_NS + t_ns + latency_ns)
    host_ns = host_ns + np.arange(n)  # strictly increasing: frames arrive in order
    frame_id = 10_000 + np.arange(n, dtype=np.int64)
    stream = LeapStream(
        device_time_ns=_frozen(device_us * 1000),
        host_time_ns=_frozen(host_ns),
        frame_id=_frozen(frame_id),
        present=_frozen(present),
        hand_id=_frozen(hand_id),
        confidence=_frozen(np.where(present, observed_conf, 0.0)),
        palm_position_m=_frozen(mask(palm)),
        palm_normal=_frozen(mask(normal)),
        direction=_frozen(mask(direction)),
        palm_velocity_m_s=_frozen(mask(velocity)),
        wrist_m=_frozen(mask(wrist)),
        elbow_m=_frozen(mask(elbow)),
        finger_joints_m=_frozen(mask(fingers[:, :, :5])),
        finger_tips_m=_frozen(mask(fingers[:, :, 5])),
        pinch_strength=_frozen(np.where(present, pinch, np.nan)),
        grab_strength=_frozen(np.where(present, 0.1, np.nan)),
    )
    return stream, t


def generate_session(config: SyntheticConfig | None = None) -> SyntheticSession:
    """Generate a synthetic session, deterministically from ``config.seed``.

    Parameters
    ----------
    config : SyntheticConfig, optional
        Defaults to ``SyntheticConfig()`` (30 s, seed 0).

    Returns
    -------
    SyntheticSession

    Examples
    --------
    >>> from armcap.configs import SyntheticConfig
    >>> session = generate_session(SyntheticConfig(duration_s=5.0, seed=1))
    >>> 140 <= len(session.kinect) <= 150 and 450 <= len(session.leap) <= 650
    True
    """
    config = config or SyntheticConfig()
    seeds = np.random.SeedSequence(config.seed).spawn(5)
    rng_plan, rng_sway, rng_kinect, rng_leap, rng_clock = (np.random.default_rng(s) for s in seeds)
    plan = plan_reaches(config, rng_plan)
    motion = SubjectMotion(config, plan, rng_sway.uniform(0, 2 * np.pi, 2))
    kinect2world, leap2world = _sensor_poses(config, motion)
    leap2kinect = np.linalg.inv(kinect2world) @ leap2world

    kinect_offset_ns = int(round(config.kinect.clock_offset_s * 1e9)) + int(
        rng_clock.integers(0, 10**6)
    )
    leap_offset_ns = (
        int(round(config.leap.clock_offset_s * 1e9)) + int(rng_clock.integers(0, 10**6)) * 1000
    )
    kinect, kinect_t = _kinect_stream(config, motion, kinect2world, kinect_offset_ns, rng_kinect)
    leap, leap_t = _leap_stream(
        config, motion, leap2world, leap_offset_ns, config.leap.drift_ppm, rng_leap
    )
    truth = GroundTruth(
        motion=motion,
        kinect2world=_frozen(kinect2world),
        leap2world=_frozen(leap2world),
        leap2kinect=_frozen(leap2kinect),
        kinect_clock_offset_ns=kinect_offset_ns,
        leap_clock_offset_ns=leap_offset_ns,
        leap_drift_ppm=config.leap.drift_ppm,
        host_epoch_ns=HOST_EPOCH_NS,
        segments_s=_frozen(np.column_stack([plan.start_s, plan.end_s]).reshape(-1, 2)),
        kinect_t_s=_frozen(kinect_t),
        leap_t_s=_frozen(leap_t),
    )
    return SyntheticSession(config, truth, kinect, leap)
