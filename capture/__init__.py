"""Capture: frame records, the FrameSource protocol, readers, live clients, the synthetic world."""

from ..datasets._skeleton import (
    KINECT_BONES,
    KINECT_JOINT_NAMES,
    KINECT_N_JOINTS,
    LEAP_BONE_NAMES,
    LEAP_FINGER_JOINT_NAMES,
    LEAP_FINGER_NAMES,
    KinectJoint,
    TrackingState,
    kinect_joint_index,
)
from ._arm import (
    NATURAL_POSE_RAD,
    dh_forward_kinematics,
    hand_points_m,
    human_arm_base2body,
    human_arm_dh,
)
from ._azure import AZURE_TO_KINECT_JOINTS, AzureKinectJsonReader
from ._camera import PinholeCamera, kinect_ir_camera, leap_camera
from ._fake_leap import FakeLeapService
from ._frame import KinectBody, KinectFrame, LeapFrame, LeapHand, nan_array
from ._geometry import (
    arm_angle_rad,
    body_frames,
    continuous_quaternions,
    matrices_from_quaternions_wxyz,
    quaternions_wxyz_from_matrices,
    tcp_frames,
    transform_points,
)
from ._host_clock import host_time_ns
from ._kinect_csv import KinectCsvReader
from ._kinect_live import (
    KinectLiveNotAvailableError,
    KinectLiveSource,
    kinect_relative_time_ns,
    open_kinect_live,
    register_kinect_live,
)
from ._leap_json import is_leap_tracking_frame, leap_frame_to_json, parse_leap_frame
from ._leap_jsonl import LeapJsonlReader
from ._leap_live import DEFAULT_LEAP_URL, LeapLiveStats, LeapWebSocketSource, check_leap_url
from ._leap_playback import LeapPlaybackReader, unpack_frame
from ._lzstring import LZStringError, compress_to_base64, decompress_from_base64
from ._messages import (
    frame_from_message,
    frame_to_message,
    kinect_frame_from_message,
    kinect_frame_to_message,
    leap_frame_from_message,
    leap_frame_to_message,
    topic_of_frame,
)
from ._ntu import NtuSkeletonReader
from ._open import open_source, sniff_format
from ._recorder import (
    RecorderStatus,
    RecordingSummary,
    SensorStatus,
    format_status,
    format_summary,
    record_session,
)
from ._report import ReaderClosedError, ReadReport, RecordingReader, SkippedFramesWarning
from ._source import FrameSource
from ._synthetic import (
    HOST_EPOCH_NS,
    GroundTruth,
    KinectStream,
    LeapStream,
    SyntheticKinectSource,
    SyntheticLeapSource,
    SyntheticSession,
    generate_session,
    kinect_noise_sigma_m,
)
from ._synthetic_board import (
    BoardView,
    board_corners_m,
    example_leap2kinect,
    render_board_views,
    transform_from_rotation_origin,
)
from ._writers import write_kinect_csv, write_leap_jsonl, write_leap_playback

__all__ = [
    "HOST_EPOCH_NS",
    "NATURAL_POSE_RAD",
    "GroundTruth",
    "KinectStream",
    "LeapStream",
    "SyntheticKinectSource",
    "SyntheticLeapSource",
    "SyntheticSession",
    "arm_angle_rad",
    "body_frames",
    "continuous_quaternions",
    "dh_forward_kinematics",
    "generate_session",
    "kinect_noise_sigma_m",
    "hand_points_m",
    "human_arm_base2body",
    "human_arm_dh",
    "matrices_from_quaternions_wxyz",
    "quaternions_wxyz_from_matrices",
    "tcp_frames",
    "transform_points",
    "BoardView",
    "PinholeCamera",
    "board_corners_m",
    "example_leap2kinect",
    "kinect_ir_camera",
    "leap_camera",
    "render_board_views",
    "transform_from_rotation_origin",
    "FakeLeapService",
    "host_time_ns",
    "KinectLiveNotAvailableError",
    "KinectLiveSource",
    "kinect_relative_time_ns",
    "open_kinect_live",
    "register_kinect_live",
    "DEFAULT_LEAP_URL",
    "LeapLiveStats",
    "LeapWebSocketSource",
    "check_leap_url",
    "KINECT_BONES",
    "KINECT_JOINT_NAMES",
    "KINECT_N_JOINTS",
    "LEAP_BONE_NAMES",
    "LEAP_FINGER_JOINT_NAMES",
    "LEAP_FINGER_NAMES",
    "FrameSource",
    "RecorderStatus",
    "RecordingSummary",
    "SensorStatus",
    "format_status",
    "format_summary",
    "frame_from_message",
    "frame_to_message",
    "kinect_frame_from_message",
    "kinect_frame_to_message",
    "leap_frame_from_message",
    "leap_frame_to_message",
    "record_session",
    "topic_of_frame",
    "KinectBody",
    "KinectFrame",
    "KinectJoint",
    "LeapFrame",
    "LeapHand",
    "TrackingState",
    "is_leap_tracking_frame",
    "kinect_joint_index",
    "leap_frame_to_json",
    "nan_array",
    "parse_leap_frame",
    "AZURE_TO_KINECT_JOINTS",
    "AzureKinectJsonReader",
    "KinectCsvReader",
    "LeapJsonlReader",
    "LeapPlaybackReader",
    "LZStringError",
    "compress_to_base64",
    "decompress_from_base64",
    "NtuSkeletonReader",
    "ReadReport",
    "ReaderClosedError",
    "RecordingReader",
    "SkippedFramesWarning",
    "open_source",
    "sniff_format",
    "unpack_frame",
    "write_kinect_csv",
    "write_leap_jsonl",
    "write_leap_playback",
]
