"""Topic names, encodings and metadata record names of armcap MCAP files.

Every armcap file uses these constants, never string literals (as mcap's ``well_known``
does for encodings). A raw session holds the sensor topics; a processed dataset adds the
fused and derived ones. ``SCHEMA_VERSION`` is bumped whenever a message changes in a way
old readers cannot read.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

__all__ = [
    "ALL_TOPICS",
    "ATTACHMENT_CALIBRATION",
    "MEDIA_TYPE_TOML",
    "MESSAGE_ENCODING",
    "METADATA_PROCESSING",
    "METADATA_SESSION",
    "PROFILE",
    "SCHEMA_ENCODING",
    "SCHEMA_VERSION",
    "TOPIC_ARM_ANGLE",
    "TOPIC_BODY_FRAME",
    "TOPIC_CALIBRATION",
    "TOPIC_FUSED_JOINTS",
    "TOPIC_KINECT_FRAMES",
    "TOPIC_KINECT_POINTS",
    "TOPIC_LEAP_FRAMES",
    "TOPIC_SEGMENTS",
    "TOPIC_SESSION",
    "TOPIC_TCP",
    "TOPIC_TCP_POSE",
    "TOPIC_SCHEMAS",
    "TOPIC_TRANSFORMS",
]

#: Version of the armcap message schemas and topic layout (an integer, stored as text
#: in the session metadata and in every channel's metadata).
SCHEMA_VERSION = 1

#: MCAP header profile; empty means "no ROS profile" (the files are plain protobuf).
PROFILE = ""
#: Schema encoding of every channel: a serialised ``google.protobuf.FileDescriptorSet``.
SCHEMA_ENCODING = "protobuf"
#: Message encoding of every channel.
MESSAGE_ENCODING = "protobuf"

# Raw sensor topics: one message per sensor frame, every body or hand of it inside.
TOPIC_KINECT_FRAMES = "/kinect/frames"
TOPIC_LEAP_FRAMES = "/leap/frames"

# Processed topics.
TOPIC_FUSED_JOINTS = "/fused/joints"
TOPIC_BODY_FRAME = "/derived/body_frame"
TOPIC_TCP = "/derived/tcp"
TOPIC_ARM_ANGLE = "/derived/arm_angle"
TOPIC_SEGMENTS = "/segments"
TOPIC_CALIBRATION = "/calibration"
TOPIC_SESSION = "/session"

# Foxglove well-known schemas, for what viewers draw.
TOPIC_TRANSFORMS = "/tf"
TOPIC_KINECT_POINTS = "/viz/kinect/joints"
TOPIC_TCP_POSE = "/viz/tcp"

ALL_TOPICS: tuple[str, ...] = (
    TOPIC_SESSION,
    TOPIC_CALIBRATION,
    TOPIC_KINECT_FRAMES,
    TOPIC_LEAP_FRAMES,
    TOPIC_FUSED_JOINTS,
    TOPIC_BODY_FRAME,
    TOPIC_TCP,
    TOPIC_ARM_ANGLE,
    TOPIC_SEGMENTS,
    TOPIC_TRANSFORMS,
    TOPIC_KINECT_POINTS,
    TOPIC_TCP_POSE,
)

#: The message type (full protobuf name) of each topic; a reader refuses a channel whose
#: schema is another (a damaged summary can point a topic at another topic's schema).
TOPIC_SCHEMAS: Mapping[str, str] = MappingProxyType(
    {
        TOPIC_SESSION: "armcap.v1.SessionInfo",
        TOPIC_CALIBRATION: "armcap.v1.Calibration",
        TOPIC_KINECT_FRAMES: "armcap.v1.KinectFrame",
        TOPIC_LEAP_FRAMES: "armcap.v1.LeapFrame",
        TOPIC_FUSED_JOINTS: "armcap.v1.FusedJoints",
        TOPIC_BODY_FRAME: "armcap.v1.BodyFrame",
        TOPIC_TCP: "armcap.v1.Tcp",
        TOPIC_ARM_ANGLE: "armcap.v1.ArmAngle",
        TOPIC_SEGMENTS: "armcap.v1.Segment",
        TOPIC_TRANSFORMS: "foxglove.FrameTransforms",
        TOPIC_KINECT_POINTS: "foxglove.PointCloud",
        TOPIC_TCP_POSE: "foxglove.PoseInFrame",
    }
)

#: Name of the MCAP metadata record holding the session facts (written first).
METADATA_SESSION = "armcap.session"
#: Name of the metadata record that ``armcap process`` writes (summary, config).
METADATA_PROCESSING = "armcap.processing"
#: Name of the calibration attachment.
ATTACHMENT_CALIBRATION = "calibration.toml"
MEDIA_TYPE_TOML = "application/toml"
