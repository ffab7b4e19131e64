"""Frame records: one immutable record per sensor frame.

Positions are float64 metres in the sensor's own tracking frame (``kinect`` or
``leap``, see the README's conventions); missing values are NaN with a confidence or
tracking state of 0, never zeros. ``device_time_ns`` is the sensor's own clock
converted to nanoseconds; ``host_time_ns`` is arrival on the recording machine, or
``None`` when the recording does not have it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import numpy.typing as npt

from ..datasets._skeleton import KINECT_N_JOINTS, LEAP_HAND_VECTORS

__all__ = ["KinectBody", "KinectFrame", "LeapFrame", "LeapHand", "nan_array"]

FloatArray = npt.NDArray[np.float64]
UInt8Array = npt.NDArray[np.uint8]


def nan_array(*shape: int) -> FloatArray:
    """A new float64 array of NaN, the armcap spelling of "not observed"."""
    return np.full(shape, np.nan, dtype=np.float64)


def _frozen_array(value: object, shape: tuple[int, ...], dtype: type, name: str) -> np.ndarray:
    arr: np.ndarray = np.array(value, dtype=dtype, copy=True)
    if arr.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {arr.shape}")
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True, slots=True)
class KinectBody:
    """One tracked body of a Kinect v2 frame.

    Attributes
    ----------
    body_id : int
        The SDK's tracking id (0 when the recording has none).
    positions_m : ndarray of shape (25, 3)
        Joint positions in the ``kinect`` frame, SDK JointType order, metres; NaN
        where the joint is NotTracked.
    tracking_state : ndarray of shape (25,), uint8
        ``TrackingState`` per joint: 0 NotTracked, 1 Inferred, 2 Tracked.
    orientations_wxyz : ndarray of shape (25, 4) or None
        Per-joint orientation quaternions (w first) if the recording has them; rows of
        NaN where the SDK gave none (its all-zero quaternion).
    extra_joint_names : tuple of str
        Names of joints beyond the 25 Kinect v2 joints (e.g. Azure Kinect's NOSE).
    extra_positions_m : ndarray of shape (n_extra, 3)
        Their positions in the ``kinect`` frame, metres.
    """

    body_id: int
    positions_m: FloatArray
    tracking_state: UInt8Array
    orientations_wxyz: FloatArray | None = None
    extra_joint_names: tuple[str, ...] = ()
    extra_positions_m: FloatArray = field(default_factory=lambda: nan_array(0, 3))

    def __post_init__(self) -> None:
        n = KINECT_N_JOINTS
        state = _frozen_array(self.tracking_state, (n,), np.uint8, "tracking_state")
        if np.any(state > 2):
            raise ValueError(f"tracking_state: values must be 0, 1 or 2, got {np.unique(state)}")
        positions = np.array(self.positions_m, dtype=np.float64, copy=True)
        if positions.shape != (n, 3):
            raise ValueError(f"positions_m: expected shape {(n, 3)}, got {positions.shape}")
        positions[state == 0] = np.nan
        positions.flags.writeable = False
        object.__setattr__(self, "positions_m", positions)
        object.__setattr__(self, "tracking_state", state)
        if self.orientations_wxyz is not None:
            object.__setattr__(
                self,
                "orientations_wxyz",
                _frozen_array(self.orientations_wxyz, (n, 4), np.float64, "orientations_wxyz"),
            )
        names = tuple(self.extra_joint_names)
        object.__setattr__(self, "extra_joint_names", names)
        object.__setattr__(
            self,
            "extra_positions_m",
            _frozen_array(self.extra_positions_m, (len(names), 3), np.float64, "extra_positions_m"),
        )

    @property
    def n_tracked(self) -> int:
        """Number of joints in state Tracked."""
        return int(np.count_nonzero(self.tracking_state == 2))


@dataclass(frozen=True, slots=True)
class KinectFrame:
    """One Kinect v2 body frame: every body the sensor reported at one instant.

    Attributes
    ----------
    device_time_ns : int
        Sensor time stamp (100 ns ticks × 100); only differences are meaningful.
    host_time_ns : int or None
        Arrival time on the recording machine, if known.
    frame_index : int
        Position of the frame in its recording (0-based, counting frames that were read).
    bodies : tuple of KinectBody
        Zero, one or more bodies.
    """

    device_time_ns: int
    host_time_ns: int | None
    frame_index: int
    bodies: tuple[KinectBody, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "device_time_ns", int(self.device_time_ns))
        if self.host_time_ns is not None:
            object.__setattr__(self, "host_time_ns", int(self.host_time_ns))
        object.__setattr__(self, "bodies", tuple(self.bodies))


@dataclass(frozen=True, slots=True)
class LeapHand:
    """One hand of a Leap Motion frame, in the ``leap`` frame, SI units.

    Attributes
    ----------
    hand_id : int
        The service's hand id; a new id means the hand was lost and found again.
    side : {"left", "right"}
    confidence : float
        The service's hand confidence in [0, 1].
    palm_position_m : ndarray of shape (3,)
    palm_normal : ndarray of shape (3,)
        Unit vector out of the palm.
    direction : ndarray of shape (3,)
        Unit vector from the palm toward the fingers.
    palm_velocity_m_s : ndarray of shape (3,)
        NaN when the recording lacks it.
    wrist_m, elbow_m : ndarray of shape (3,)
        Arm joints (Leap SDK 2.1 and later); NaN when the recording lacks them.
    finger_joints_m : ndarray of shape (5, 5, 3)
        Per finger (thumb ... pinky) the joints carp, mcp, pip, dip, btip; NaN where
        the recording lacks them (v2 plain frames have no carp or btip).
    finger_tips_m : ndarray of shape (5, 3)
        ``tipPosition``: the centre of each fingertip sphere, a few mm beyond btip.
    pinch_strength, grab_strength : float
        In [0, 1]; NaN when absent.
    """

    hand_id: int
    side: Literal["left", "right"]
    confidence: float
    palm_position_m: FloatArray
    palm_normal: FloatArray
    direction: FloatArray
    finger_joints_m: FloatArray
    finger_tips_m: FloatArray
    palm_velocity_m_s: FloatArray = field(default_factory=lambda: nan_array(3))
    wrist_m: FloatArray = field(default_factory=lambda: nan_array(3))
    elbow_m: FloatArray = field(default_factory=lambda: nan_array(3))
    pinch_strength: float = float("nan")
    grab_strength: float = float("nan")

    def __post_init__(self) -> None:
        if self.side not in ("left", "right"):
            raise ValueError(f"side: expected 'left' or 'right', got {self.side!r}")
        conf = float(self.confidence)
        if not 0.0 <= conf <= 1.0:
            raise ValueError(f"confidence: expected a value in [0, 1], got {conf}")
        object.__setattr__(self, "confidence", conf)
        object.__setattr__(self, "hand_id", int(self.hand_id))
        for name in LEAP_HAND_VECTORS:
            object.__setattr__(
                self, name, _frozen_array(getattr(self, name), (3,), np.float64, name)
            )
        object.__setattr__(
            self,
            "finger_joints_m",
            _frozen_array(self.finger_joints_m, (5, 5, 3), np.float64, "finger_joints_m"),
        )
        object.__setattr__(
            self,
            "finger_tips_m",
            _frozen_array(self.finger_tips_m, (5, 3), np.float64, "finger_tips_m"),
        )
        object.__setattr__(self, "pinch_strength", float(self.pinch_strength))
        object.__setattr__(self, "grab_strength", float(self.grab_strength))


@dataclass(frozen=True, slots=True)
class LeapFrame:
    """One Leap Motion tracking frame.

    Attributes
    ----------
    device_time_ns : int
        The service's ``timestamp`` (µs since the service started) × 1000.
    host_time_ns : int or None
        Arrival time on the recording machine, if known.
    frame_id : int
        The service's frame id (increasing).
    hands : tuple of LeapHand
        Zero, one or two hands.
    """

    device_time_ns: int
    host_time_ns: int | None
    frame_id: int
    hands: tuple[LeapHand, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "device_time_ns", int(self.device_time_ns))
        if self.host_time_ns is not None:
            object.__setattr__(self, "host_time_ns", int(self.host_time_ns))
        object.__setattr__(self, "frame_id", int(self.frame_id))
        object.__setattr__(self, "hands", tuple(self.hands))
