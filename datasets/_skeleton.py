"""Skeleton vocabulary of every layer: Kinect v2 joints and tracking states, Leap fingers, bones.

It lives in ``datasets`` (the vocabulary on disk, the lowest layer that needs it) and is
re-exported by :mod:`armcap.capture`.
"""

from __future__ import annotations

import enum

__all__ = [
    "KINECT_BONES",
    "KINECT_JOINT_NAMES",
    "KINECT_N_JOINTS",
    "LEAP_BONE_NAMES",
    "LEAP_FINGER_JOINT_NAMES",
    "LEAP_FINGER_NAMES",
    "LEAP_HAND_VECTORS",
    "KinectJoint",
    "TrackingState",
    "kinect_joint_index",
]


class KinectJoint(enum.IntEnum):
    """Kinect for Windows SDK 2.0 ``JointType``, in SDK order (dn758663)."""

    SpineBase = 0
    SpineMid = 1
    Neck = 2
    Head = 3
    ShoulderLeft = 4
    ElbowLeft = 5
    WristLeft = 6
    HandLeft = 7
    ShoulderRight = 8
    ElbowRight = 9
    WristRight = 10
    HandRight = 11
    HipLeft = 12
    KneeLeft = 13
    AnkleLeft = 14
    FootLeft = 15
    HipRight = 16
    KneeRight = 17
    AnkleRight = 18
    FootRight = 19
    SpineShoulder = 20
    HandTipLeft = 21
    ThumbLeft = 22
    HandTipRight = 23
    ThumbRight = 24


class TrackingState(enum.IntEnum):
    """Kinect v2 ``TrackingState`` (dn758898)."""

    NotTracked = 0
    Inferred = 1
    Tracked = 2


KINECT_N_JOINTS = 25
KINECT_JOINT_NAMES: tuple[str, ...] = tuple(j.name for j in KinectJoint)

#: Bones of the Kinect v2 skeleton as (parent, child) joint names, drawn by viewers.
KINECT_BONES: tuple[tuple[str, str], ...] = (
    ("SpineBase", "SpineMid"),
    ("SpineMid", "SpineShoulder"),
    ("SpineShoulder", "Neck"),
    ("Neck", "Head"),
    ("SpineShoulder", "ShoulderLeft"),
    ("ShoulderLeft", "ElbowLeft"),
    ("ElbowLeft", "WristLeft"),
    ("WristLeft", "HandLeft"),
    ("HandLeft", "HandTipLeft"),
    ("WristLeft", "ThumbLeft"),
    ("SpineShoulder", "ShoulderRight"),
    ("ShoulderRight", "ElbowRight"),
    ("ElbowRight", "WristRight"),
    ("WristRight", "HandRight"),
    ("HandRight", "HandTipRight"),
    ("WristRight", "ThumbRight"),
    ("SpineBase", "HipLeft"),
    ("HipLeft", "KneeLeft"),
    ("KneeLeft", "AnkleLeft"),
    ("AnkleLeft", "FootLeft"),
    ("SpineBase", "HipRight"),
    ("HipRight", "KneeRight"),
    ("KneeRight", "AnkleRight"),
    ("AnkleRight", "FootRight"),
)

#: Leap fingers in the SDK's ``type`` order (0 thumb ... 4 pinky).
LEAP_FINGER_NAMES: tuple[str, ...] = ("thumb", "index", "middle", "ring", "pinky")
#: Leap bones from the palm outward (lib/finger.js: metacarpal, proximal, medial, distal).
LEAP_BONE_NAMES: tuple[str, ...] = ("metacarpal", "proximal", "intermediate", "distal")
#: The five joints bounding the four bones: carp → mcp → pip → dip → btip.
LEAP_FINGER_JOINT_NAMES: tuple[str, ...] = ("carp", "mcp", "pip", "dip", "btip")
#: The 3-vectors of a Leap hand (LeapHand record fields), in the order of the LeapHand
#: message's fields 4 to 9 (datasets/_schemas.py).
LEAP_HAND_VECTORS: tuple[str, ...] = (
    "palm_position_m",
    "palm_normal",
    "direction",
    "palm_velocity_m_s",
    "wrist_m",
    "elbow_m",
)


def kinect_joint_index(name: str) -> int:
    """Index of a Kinect joint by name, with an error that lists the valid names.

    Examples
    --------
    >>> kinect_joint_index("WristRight")
    10
    """
    try:
        return int(KinectJoint[name])
    except KeyError:
        raise KeyError(
            f"unknown Kinect joint '{name}'; valid names: {', '.join(KINECT_JOINT_NAMES)}"
        ) from None
