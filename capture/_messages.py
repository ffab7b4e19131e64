"""Frame records ↔ armcap protobuf messages (the raw topics of an MCAP session).

The conversion is lossless: NaN stays NaN, an absent ``host_time_ns`` stays absent, an
absent orientation array stays ``None``. ``datasets`` defines the messages and does not
know these records; this module is the one place that knows both.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..datasets import TOPIC_KINECT_FRAMES, TOPIC_LEAP_FRAMES
from ..datasets import KinectFrame as KinectFrameMessage
from ..datasets import LeapFrame as LeapFrameMessage
from ..datasets._skeleton import KINECT_N_JOINTS, LEAP_HAND_VECTORS
from ._frame import KinectBody, KinectFrame, LeapFrame, LeapHand

__all__ = [
    "frame_from_message",
    "frame_to_message",
    "kinect_frame_from_message",
    "kinect_frame_to_message",
    "leap_frame_from_message",
    "leap_frame_to_message",
    "topic_of_frame",
]


def _flat(arr: np.ndarray) -> list[float]:
    values: list[float] = np.asarray(arr, dtype=np.float64).ravel().tolist()
    return values


def kinect_frame_to_message(frame: KinectFrame) -> Any:
    """An ``armcap.v1.KinectFrame`` message holding every body of ``frame``."""
    msg = KinectFrameMessage(device_time_ns=frame.device_time_ns, frame_index=frame.frame_index)
    if frame.host_time_ns is not None:
        msg.host_time_ns = frame.host_time_ns
    for body in frame.bodies:
        b = msg.bodies.add(
            body_id=body.body_id,
            positions_m=_flat(body.positions_m),
            tracking_state=body.tracking_state.tobytes(),
        )
        if body.orientations_wxyz is not None:
            b.orientations_wxyz.extend(_flat(body.orientations_wxyz))
        if body.extra_joint_names:
            b.extra_joint_names.extend(body.extra_joint_names)
            b.extra_positions_m.extend(_flat(body.extra_positions_m))
    return msg


def kinect_frame_from_message(msg: Any) -> KinectFrame:
    """The :class:`KinectFrame` record of an ``armcap.v1.KinectFrame`` message.

    Raises
    ------
    ValueError
        A body's arrays do not have the Kinect v2 sizes (25 joints).
    """
    n = KINECT_N_JOINTS
    bodies = []
    for i, b in enumerate(msg.bodies):
        if len(b.positions_m) != n * 3 or len(b.tracking_state) != n:
            raise ValueError(
                f"frame {msg.frame_index}: body {i} (id {b.body_id}): expected {n * 3} "
                f"positions and {n} states, got {len(b.positions_m)} and {len(b.tracking_state)}"
            )
        orient = None
        if len(b.orientations_wxyz):
            orient = np.asarray(b.orientations_wxyz, dtype=np.float64).reshape(n, 4)
        names = tuple(b.extra_joint_names)
        bodies.append(
            KinectBody(
                body_id=int(b.body_id),
                positions_m=np.asarray(b.positions_m, dtype=np.float64).reshape(n, 3),
                tracking_state=np.frombuffer(b.tracking_state, dtype=np.uint8),
                orientations_wxyz=orient,
                extra_joint_names=names,
                extra_positions_m=np.asarray(b.extra_positions_m, dtype=np.float64).reshape(
                    len(names), 3
                ),
            )
        )
    host = int(msg.host_time_ns) if msg.HasField("host_time_ns") else None
    return KinectFrame(
        device_time_ns=int(msg.device_time_ns),
        host_time_ns=host,
        frame_index=int(msg.frame_index),
        bodies=tuple(bodies),
    )


def leap_frame_to_message(frame: LeapFrame) -> Any:
    """An ``armcap.v1.LeapFrame`` message holding every hand of ``frame``."""
    msg = LeapFrameMessage(device_time_ns=frame.device_time_ns, frame_id=frame.frame_id)
    if frame.host_time_ns is not None:
        msg.host_time_ns = frame.host_time_ns
    for hand in frame.hands:
        h = msg.hands.add(
            hand_id=hand.hand_id,
            side=hand.side,
            confidence=hand.confidence,
            finger_joints_m=_flat(hand.finger_joints_m),
            finger_tips_m=_flat(hand.finger_tips_m),
            pinch_strength=hand.pinch_strength,
            grab_strength=hand.grab_strength,
        )
        for name in LEAP_HAND_VECTORS:
            getattr(h, name).extend(_flat(getattr(hand, name)))
    return msg


def leap_frame_from_message(msg: Any) -> LeapFrame:
    """The :class:`LeapFrame` record of an ``armcap.v1.LeapFrame`` message."""
    hands = []
    for h in msg.hands:
        vectors = {
            name: np.asarray(getattr(h, name), dtype=np.float64) for name in LEAP_HAND_VECTORS
        }
        hands.append(
            LeapHand(
                hand_id=int(h.hand_id),
                side=h.side,
                confidence=float(h.confidence),
                finger_joints_m=np.asarray(h.finger_joints_m, dtype=np.float64).reshape(5, 5, 3),
                finger_tips_m=np.asarray(h.finger_tips_m, dtype=np.float64).reshape(5, 3),
                pinch_strength=float(h.pinch_strength),
                grab_strength=float(h.grab_strength),
                **vectors,
            )
        )
    host = int(msg.host_time_ns) if msg.HasField("host_time_ns") else None
    return LeapFrame(
        device_time_ns=int(msg.device_time_ns),
        host_time_ns=host,
        frame_id=int(msg.frame_id),
        hands=tuple(hands),
    )


def topic_of_frame(frame: KinectFrame | LeapFrame) -> str:
    """The raw topic a frame record is written to."""
    if isinstance(frame, KinectFrame):
        return TOPIC_KINECT_FRAMES
    if isinstance(frame, LeapFrame):
        return TOPIC_LEAP_FRAMES
    raise TypeError(f"not a KinectFrame or LeapFrame: {type(frame).__name__}")


def frame_to_message(frame: KinectFrame | LeapFrame) -> tuple[str, Any]:
    """``(topic, message)`` for a Kinect or Leap frame record."""
    if isinstance(frame, KinectFrame):
        return TOPIC_KINECT_FRAMES, kinect_frame_to_message(frame)
    if isinstance(frame, LeapFrame):
        return TOPIC_LEAP_FRAMES, leap_frame_to_message(frame)
    raise TypeError(f"not a KinectFrame or LeapFrame: {type(frame).__name__}")


def frame_from_message(topic: str, msg: Any) -> KinectFrame | LeapFrame:
    """The record of a message read from a raw topic.

    Raises
    ------
    ValueError
        ``topic`` is not a raw sensor topic.
    """
    if topic == TOPIC_KINECT_FRAMES:
        return kinect_frame_from_message(msg)
    if topic == TOPIC_LEAP_FRAMES:
        return leap_frame_from_message(msg)
    raise ValueError(f"topic '{topic}' does not hold sensor frames")
