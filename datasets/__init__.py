"""Datasets: the armcap MCAP format (topics, schemas), writer, reader, info and recover.

``datasets`` knows messages and arrays, not the capture records; ``armcap.capture``
converts its frames to and from these messages.
"""

from typing import TYPE_CHECKING, Any

from ._atomic import write_text_atomic
from ._catalog import CATALOG_NAME, Catalog, IocResultRow, SegmentRow, SessionRow
from ._curate import (
    METADATA_CURATION,
    METADATA_SEGMENTATION,
    MergeConflictError,
    SegmentRecord,
    merge,
    read_segments,
    split,
    trim,
    write_segments,
)
from ._errors import CorruptDatasetError, DatasetError, DatasetWriteError, SchemaMismatchError
from ._export import EXPORT_FORMATS, export_dataset, topic_tables, write_trc
from ._foxglove import (
    FRAME_BODY,
    FRAME_KINECT,
    FRAME_LEAP,
    frame_transforms_message,
    point_cloud_message,
    pose_in_frame_message,
    viewer_topics,
)
from ._info import DatasetInfo, TopicInfo, dataset_info
from ._processed import DerivedTopic, derived_topics, single_message_topic, write_processed_file
from ._progress import Progress
from ._reader import (
    DatasetMessage,
    DatasetReader,
    DatasetRecord,
    KinectArrays,
    LeapArrays,
    kinect_arrays,
    leap_arrays,
)
from ._recover import METADATA_RECOVERY, RecoverResult, recover
from ._schemas import (
    ArmAngle,
    BodyFrame,
    Calibration,
    FusedJoints,
    KinectBody,
    KinectFrame,
    LeapFrame,
    LeapHand,
    Segment,
    SessionInfo,
    Tcp,
    file_descriptor_set,
)
from ._topics import (
    ALL_TOPICS,
    ATTACHMENT_CALIBRATION,
    MEDIA_TYPE_TOML,
    MESSAGE_ENCODING,
    METADATA_PROCESSING,
    METADATA_SESSION,
    SCHEMA_ENCODING,
    SCHEMA_VERSION,
    TOPIC_ARM_ANGLE,
    TOPIC_BODY_FRAME,
    TOPIC_CALIBRATION,
    TOPIC_FUSED_JOINTS,
    TOPIC_KINECT_FRAMES,
    TOPIC_KINECT_POINTS,
    TOPIC_LEAP_FRAMES,
    TOPIC_SEGMENTS,
    TOPIC_SESSION,
    TOPIC_TCP,
    TOPIC_TCP_POSE,
    TOPIC_TRANSFORMS,
)
from ._trajectory_csv import (
    TRAJECTORY_COLUMNS,
    TrajectoryCsvError,
    TrajectoryTable,
    read_trajectory_csv,
)
from ._validate import Issue, TopicStats, ValidationReport, validate_dataset
from ._view_data import SessionView, read_session_view
from ._view_errors import ViewError
from ._view_ioc import (
    IOC_FIT_FORMAT,
    IocFitTrajectories,
    ioc_fit_from_csv,
    read_ioc_fit,
    write_ioc_fit,
)
from ._writer import DatasetWriter, WriterStats, session_metadata

__all__ = [
    "FRAME_BODY",
    "FRAME_KINECT",
    "FRAME_LEAP",
    "ALL_TOPICS",
    "ATTACHMENT_CALIBRATION",
    "CATALOG_NAME",
    "EXPORT_FORMATS",
    "MEDIA_TYPE_TOML",
    "MESSAGE_ENCODING",
    "METADATA_CURATION",
    "METADATA_RECOVERY",
    "METADATA_SEGMENTATION",
    "METADATA_PROCESSING",
    "METADATA_SESSION",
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
    "TOPIC_TRANSFORMS",
    "ArmAngle",
    "BodyFrame",
    "Calibration",
    "Catalog",
    "CorruptDatasetError",
    "DatasetError",
    "DatasetInfo",
    "DatasetMessage",
    "DatasetRecord",
    "DatasetReader",
    "DatasetWriteError",
    "DatasetWriter",
    "DerivedTopic",
    "FusedJoints",
    "IocResultRow",
    "Issue",
    "KinectArrays",
    "KinectBody",
    "KinectFrame",
    "LeapArrays",
    "LeapFrame",
    "LeapHand",
    "MergeConflictError",
    "RecoverResult",
    "SchemaMismatchError",
    "Segment",
    "SegmentRecord",
    "SegmentRow",
    "SessionInfo",
    "SessionRow",
    "Tcp",
    "TopicInfo",
    "TopicStats",
    "ValidationReport",
    "WriterStats",
    "dataset_info",
    "derived_topics",
    "export_dataset",
    "file_descriptor_set",
    "frame_transforms_message",
    "kinect_arrays",
    "leap_arrays",
    "merge",
    "point_cloud_message",
    "pose_in_frame_message",
    "read_segments",
    "recover",
    "session_metadata",
    "single_message_topic",
    "split",
    "topic_tables",
    "read_trajectory_csv",
    "TRAJECTORY_COLUMNS",
    "TrajectoryCsvError",
    "TrajectoryTable",
    "trim",
    "validate_dataset",
    "viewer_topics",
    "write_processed_file",
    "write_segments",
    "write_trc",
]

# The Rerun view (armcap view): rerun is imported on first use of one of these names
# (type checkers see them imported).
if TYPE_CHECKING:  # "as" re-exports them for the type checker
    from ._view import ViewContents as ViewContents
    from ._view import check_bind as check_bind
    from ._view import log_session as log_session
    from ._view import log_view as log_view
    from ._view import save_view as save_view
    from ._view import serve_rrd as serve_rrd
    from ._view import stop_server as stop_server
    from ._view_blueprint import default_blueprint as default_blueprint
    from ._view_live import LiveViewer as LiveViewer

_LAZY_VIEW = {
    "LiveViewer": "._view_live",
    "ViewContents": "._view",
    "check_bind": "._view",
    "log_session": "._view",
    "log_view": "._view",
    "save_view": "._view",
    "serve_rrd": "._view",
    "stop_server": "._view",
    "default_blueprint": "._view_blueprint",
}
__all__ += [
    "IOC_FIT_FORMAT",
    "Progress",
    "IocFitTrajectories",
    "SessionView",
    "ViewError",
    "ioc_fit_from_csv",
    "read_ioc_fit",
    "read_session_view",
    "write_ioc_fit",
    "write_text_atomic",
    *_LAZY_VIEW,
]


def __getattr__(name: str) -> Any:
    module = _LAZY_VIEW.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(module, __name__), name)
    globals()[name] = value
    return value
