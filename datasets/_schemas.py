"""Protobuf messages of armcap MCAP files, built in code from ``descriptor_pb2``.

Why in code and not from a committed ``.proto`` plus generated ``_pb2.py``: generated
modules pin the protobuf runtime they were generated for (``ValidateProtobufRuntimeVersion``)
and need ``protoc``/grpcio-tools to regenerate, whereas a descriptor built here works
with every protobuf from 4.25 on, needs no build step, and keeps each field's unit and
frame documented next to its definition. The file descriptor set stored in each MCAP
schema record is exactly this one, so any protobuf reader (Foxglove, ``mcap`` with
``mcap-protobuf-support``, ``rerun mcap convert``) can decode the files without armcap.

Conventions: every array is a packed ``repeated double`` in row-major (C) order whose
shape is given below; NaN marks a missing value, exactly as in memory. Times are int64
nanoseconds. Optional scalars use proto3 ``optional`` so that "absent" survives.

Messages (package ``armcap.v1``):

- ``KinectFrame``: ``device_time_ns``, optional ``host_time_ns``, ``frame_index`` and
  repeated ``KinectBody`` (``body_id``, ``positions_m`` (25, 3) in the ``kinect`` frame,
  ``tracking_state`` (25,) as bytes 0/1/2, ``orientations_wxyz`` (25, 4) or empty,
  ``extra_joint_names`` and ``extra_positions_m`` (n_extra, 3)).
- ``LeapFrame``: ``device_time_ns``, optional ``host_time_ns``, ``frame_id`` and repeated
  ``LeapHand`` with every field of :class:`armcap.capture.LeapHand` (``leap`` frame, SI).
- ``FusedJoints``: ``time_ns``, ``positions_m`` (n_joints, 3), ``confidence`` (n_joints,),
  ``flags`` (n_joints,) bytes (bit 0 interpolated, bit 1 outlier replaced), ``frame``.
- ``BodyFrame``: ``time_ns``, ``body2frame`` (4, 4), ``valid``.
- ``Tcp``: ``time_ns``, ``position_m`` (3,) and ``quat_wxyz`` (4,) in the body frame,
  ``valid``.
- ``ArmAngle``: ``time_ns``, ``arm_angle_rad``, ``valid``, ``reference`` ("human"/"yumi").
- ``Segment``: ``index``, ``start_ns``, ``end_ns``, ``label``, ``peak_speed_m_s`` and
  optional ``start_sigma_s``, ``end_sigma_s`` (the boundaries' standard errors, seconds;
  absent where not known, e.g. in files written before 2026-12-13).
- ``Calibration``: ``leap2kinect`` (4, 4), ``clock_offset_ns`` (leap device clock +
  offset = kinect device clock), ``rms_error_m``, ``toml``.
- ``SessionInfo``: ``entries`` (key/value strings), a copy of the session metadata.
"""

from __future__ import annotations

import math
from typing import Any

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

__all__ = [
    "ARMCAP_PACKAGE",
    "ArmAngle",
    "BodyFrame",
    "Calibration",
    "FusedJoints",
    "KinectBody",
    "KinectFrame",
    "LeapFrame",
    "LeapHand",
    "Segment",
    "SessionInfo",
    "Tcp",
    "file_descriptor_set",
    "plus_minus_ms",
    "segment_sigma_s",
]

ARMCAP_PACKAGE = "armcap.v1"
_FILE_NAME = "armcap/v1/armcap.proto"

_F = descriptor_pb2.FieldDescriptorProto
_SCALARS = {
    "double": _F.TYPE_DOUBLE,
    "int64": _F.TYPE_INT64,
    "uint64": _F.TYPE_UINT64,
    "uint32": _F.TYPE_UINT32,
    "bool": _F.TYPE_BOOL,
    "string": _F.TYPE_STRING,
    "bytes": _F.TYPE_BYTES,
}

# (message name, [(field name, type, label)]) with label "" (singular), "repeated" or
# "optional" (proto3 optional: explicit presence). Types not in _SCALARS are messages of
# this package. Field numbers follow list order and must never be reused or reordered.
_MESSAGES: tuple[tuple[str, tuple[tuple[str, str, str], ...]], ...] = (
    (
        "KinectBody",
        (
            ("body_id", "uint64", ""),
            ("positions_m", "double", "repeated"),
            ("tracking_state", "bytes", ""),
            ("orientations_wxyz", "double", "repeated"),
            ("extra_joint_names", "string", "repeated"),
            ("extra_positions_m", "double", "repeated"),
        ),
    ),
    (
        "KinectFrame",
        (
            ("device_time_ns", "int64", ""),
            ("host_time_ns", "int64", "optional"),
            ("frame_index", "int64", ""),
            ("bodies", "KinectBody", "repeated"),
        ),
    ),
    (
        "LeapHand",
        (
            ("hand_id", "int64", ""),
            ("side", "string", ""),
            ("confidence", "double", ""),
            ("palm_position_m", "double", "repeated"),
            ("palm_normal", "double", "repeated"),
            ("direction", "double", "repeated"),
            ("palm_velocity_m_s", "double", "repeated"),
            ("wrist_m", "double", "repeated"),
            ("elbow_m", "double", "repeated"),
            ("finger_joints_m", "double", "repeated"),
            ("finger_tips_m", "double", "repeated"),
            ("pinch_strength", "double", ""),
            ("grab_strength", "double", ""),
        ),
    ),
    (
        "LeapFrame",
        (
            ("device_time_ns", "int64", ""),
            ("host_time_ns", "int64", "optional"),
            ("frame_id", "int64", ""),
            ("hands", "LeapHand", "repeated"),
        ),
    ),
    (
        "FusedJoints",
        (
            ("time_ns", "int64", ""),
            ("positions_m", "double", "repeated"),
            ("confidence", "double", "repeated"),
            ("flags", "bytes", ""),
            ("frame", "string", ""),
        ),
    ),
    (
        "BodyFrame",
        (
            ("time_ns", "int64", ""),
            ("body2frame", "double", "repeated"),
            ("valid", "bool", ""),
            ("frame", "string", ""),
        ),
    ),
    (
        "Tcp",
        (
            ("time_ns", "int64", ""),
            ("position_m", "double", "repeated"),
            ("quat_wxyz", "double", "repeated"),
            ("valid", "bool", ""),
        ),
    ),
    (
        "ArmAngle",
        (
            ("time_ns", "int64", ""),
            ("arm_angle_rad", "double", ""),
            ("valid", "bool", ""),
            ("reference", "string", ""),
        ),
    ),
    (
        "Segment",
        (
            ("index", "uint32", ""),
            ("start_ns", "int64", ""),
            ("end_ns", "int64", ""),
            ("label", "string", ""),
            ("peak_speed_m_s", "double", ""),
            ("start_sigma_s", "double", "optional"),
            ("end_sigma_s", "double", "optional"),
        ),
    ),
    (
        "Calibration",
        (
            ("leap2kinect", "double", "repeated"),
            ("clock_offset_ns", "int64", ""),
            ("rms_error_m", "double", ""),
            ("toml", "string", ""),
        ),
    ),
    ("KeyValue", (("key", "string", ""), ("value", "string", ""))),
    ("SessionInfo", (("entries", "KeyValue", "repeated"),)),
)


def _build_file() -> descriptor_pb2.FileDescriptorProto:
    fdp = descriptor_pb2.FileDescriptorProto(
        name=_FILE_NAME, package=ARMCAP_PACKAGE, syntax="proto3"
    )
    for name, fields in _MESSAGES:
        msg = fdp.message_type.add(name=name)
        for number, (field_name, type_name, label) in enumerate(fields, start=1):
            field = msg.field.add(name=field_name, number=number, json_name=field_name)
            if type_name in _SCALARS:
                field.type = _SCALARS[type_name]
            else:
                field.type = _F.TYPE_MESSAGE
                field.type_name = f".{ARMCAP_PACKAGE}.{type_name}"
            if label == "repeated":
                field.label = _F.LABEL_REPEATED
            else:
                field.label = _F.LABEL_OPTIONAL
            if label == "optional":
                # proto3 optional = a synthetic one-field oneof named "_<field>".
                field.proto3_optional = True
                field.oneof_index = len(msg.oneof_decl)
                msg.oneof_decl.add(name=f"_{field_name}")
    return fdp


_FILE = _build_file()
_POOL = descriptor_pool.DescriptorPool()
_POOL.Add(_FILE)


def _message_class(name: str) -> Any:
    return message_factory.GetMessageClass(_POOL.FindMessageTypeByName(f"{ARMCAP_PACKAGE}.{name}"))


KinectBody = _message_class("KinectBody")
KinectFrame = _message_class("KinectFrame")
LeapHand = _message_class("LeapHand")
LeapFrame = _message_class("LeapFrame")
FusedJoints = _message_class("FusedJoints")
BodyFrame = _message_class("BodyFrame")
Tcp = _message_class("Tcp")
ArmAngle = _message_class("ArmAngle")
Segment = _message_class("Segment")
Calibration = _message_class("Calibration")
SessionInfo = _message_class("SessionInfo")


def file_descriptor_set(message_class: Any) -> descriptor_pb2.FileDescriptorSet:
    """The ``FileDescriptorSet`` of a message class and every file it depends on.

    This is what an MCAP schema record with encoding ``protobuf`` holds.

    Parameters
    ----------
    message_class : type
        A protobuf message class (armcap or Foxglove).
    """
    fds = descriptor_pb2.FileDescriptorSet()
    seen: set[str] = set()

    def add(file: Any) -> None:
        for dep in file.dependencies:
            if dep.name not in seen:
                seen.add(dep.name)
                add(dep)
        file.CopyToProto(fds.file.add())

    add(message_class.DESCRIPTOR.file)
    return fds


def segment_sigma_s(msg: Any, field: str) -> float:
    """A ``Segment`` message's optional standard error ``field`` (s); NaN if absent."""
    return float(getattr(msg, field)) if msg.HasField(field) else float("nan")


def plus_minus_ms(sigma_s: float) -> str:
    """A boundary's standard error as text, `` ±12 ms``; "" where it is not known (NaN)."""
    return f" ±{1e3 * sigma_s:.0f} ms" if math.isfinite(sigma_s) else ""
