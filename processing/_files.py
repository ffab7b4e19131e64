"""Whole files: a raw session MCAP in, a processed dataset MCAP out.

The output keeps every raw message (a dataset stays re-processable) and adds, one message
per output frame, ``/fused/joints`` (``FusedJoints``), ``/derived/body_frame``
(``BodyFrame``), ``/derived/tcp`` (``Tcp``) and ``/derived/arm_angle`` (``ArmAngle``),
all stamped with the frame's host-time-base ``time_ns`` as log and publish time, the
viewer topics (:func:`armcap.datasets.viewer_topics`) and, where the Leap was processed,
``/calibration`` (the calibration used). A metadata record ``armcap.processing`` holds
the summary and the processing config.

Speed: a file with a summary section (every file the recorder or a writer finished) is
read in bulk (the raw topics decoded straight from the chunk bytes into arrays) and
written in bulk (raw chunks copied byte for byte, derived topics serialised by numpy),
see :func:`armcap.datasets.write_processed_file`; a file without one (a crash that was
not recovered) is read and written message by message, with the same result. Measured on
a 10-minute synthetic session (18k Kinect and 66k Leap frames, 64 MB in, 78 MB out) on one
core, CPU: read 2.3 -> 0.35 s, write 1.6-2.0 -> 0.12 s; processing is the rest. The viewer
topics (2026-12-14) add 7.7 MB and 0.17-0.27 s (the whole file 0.84-0.87 -> 1.03-1.11 s).
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from ..calibration import attached_calibration
from ..configs import ProcessingConfig, dumps_toml
from ..datasets import (
    ATTACHMENT_CALIBRATION,
    METADATA_PROCESSING,
    METADATA_SESSION,
    TOPIC_ARM_ANGLE,
    TOPIC_BODY_FRAME,
    TOPIC_CALIBRATION,
    TOPIC_FUSED_JOINTS,
    TOPIC_KINECT_FRAMES,
    TOPIC_LEAP_FRAMES,
    TOPIC_SESSION,
    TOPIC_TCP,
    ArmAngle,
    BodyFrame,
    Calibration,
    DatasetReader,
    DatasetWriter,
    DerivedTopic,
    FusedJoints,
    LeapArrays,
    Tcp,
    derived_topics,
    kinect_arrays,
    leap_arrays,
    single_message_topic,
    viewer_topics,
    write_processed_file,
)
from ._errors import CalibrationMismatchWarning, ProcessingError
from ._pipeline import ProcessedSession, process_session

__all__ = ["METADATA_PROCESSING", "process_file", "processed_messages"]


def processed_messages(result: ProcessedSession) -> Iterator[tuple[str, Any, int]]:
    """The fused and derived messages of a result, as ``(topic, message, log_time_ns)``."""
    pos = np.ascontiguousarray(result.positions_m).reshape(len(result), -1)
    conf = np.ascontiguousarray(result.confidence)
    flags = np.ascontiguousarray(result.joint_flags, dtype=np.uint8)
    body = np.ascontiguousarray(result.body2kinect).reshape(len(result), 16)
    body_ok = np.all(np.isfinite(body), axis=1)
    tcp_p = np.ascontiguousarray(result.tcp_position_m)
    quat = np.ascontiguousarray(result.tcp_quat_wxyz)
    tcp_ok = result.valid_tcp
    psi = result.arm_angle_rad
    ref = result.arm_angle_reference
    pos_l, conf_l, body_l = pos.tolist(), conf.tolist(), body.tolist()
    tcp_l, quat_l, psi_l = tcp_p.tolist(), quat.tolist(), psi.tolist()
    for i, t in enumerate(result.time_ns.tolist()):
        yield (
            TOPIC_FUSED_JOINTS,
            FusedJoints(
                time_ns=t,
                positions_m=pos_l[i],
                confidence=conf_l[i],
                flags=flags[i].tobytes(),
                frame="kinect",
            ),
            t,
        )
        yield (
            TOPIC_BODY_FRAME,
            BodyFrame(time_ns=t, body2frame=body_l[i], valid=bool(body_ok[i]), frame="kinect"),
            t,
        )
        yield (
            TOPIC_TCP,
            Tcp(time_ns=t, position_m=tcp_l[i], quat_wxyz=quat_l[i], valid=bool(tcp_ok[i])),
            t,
        )
        yield (
            TOPIC_ARM_ANGLE,
            ArmAngle(
                time_ns=t,
                arm_angle_rad=psi_l[i],
                valid=bool(np.isfinite(psi_l[i])),
                reference=ref,
            ),
            t,
        )


def process_file(
    raw_path: str | Path,
    out_path: str | Path,
    *,
    leap2kinect: Any = None,
    clock_offset_ns: int | None = None,
    config: ProcessingConfig | None = None,
    calibration_toml: str | None = None,
    kinect_only: bool = False,
    fsync: bool = True,
) -> ProcessedSession:
    """Process a raw session file into a dataset file.

    Parameters
    ----------
    raw_path, out_path : str or Path
    leap2kinect : ndarray of shape (4, 4), optional
        Default: the file's own ``/calibration`` message, if any.
    clock_offset_ns : int, optional
        Default: the ``/calibration`` message's (when non-zero).
    config : ProcessingConfig, optional
    calibration_toml : str, optional
        Attached to the output as ``calibration.toml``.
    kinect_only : bool
        Ignore the Leap topic.
    fsync : bool
        Passed to the writer.

    Returns
    -------
    ProcessedSession

    Raises
    ------
    ProcessingError
        The file has no Kinect topic.
    MissingCalibrationError
        The Leap saw the hand and no calibration is given or stored in the file.
    """
    cfg = config or ProcessingConfig()
    raw_path, out_path = Path(raw_path), Path(out_path)
    if raw_path.resolve() == out_path.resolve():
        raise ProcessingError(f"{out_path}: the output would overwrite the input")
    with DatasetReader(raw_path) as reader:
        if TOPIC_KINECT_FRAMES not in reader.topics:
            raise ProcessingError(
                f"{raw_path}: no '{TOPIC_KINECT_FRAMES}' topic (topics: "
                f"{', '.join(reader.topics) or 'none'}); processing needs the Kinect",
                stream="kinect",
            )
        if not reader.bulk_readable:
            return _process_by_message(
                reader,
                out_path,
                leap2kinect,
                clock_offset_ns,
                cfg,
                calibration_toml,
                kinect_only,
                fsync,
            )
        kinect, leap = reader.read_raw_arrays(side=cfg.arm, leap=not kinect_only)
        stored = None
        if TOPIC_CALIBRATION in reader.topics and (leap2kinect is None or clock_offset_ns is None):
            stored = next(iter(reader.messages(TOPIC_CALIBRATION)), None)
        result, attachments, viewer = _process(
            reader, kinect, leap, stored, leap2kinect, clock_offset_ns, cfg, calibration_toml
        )
        write_processed_file(
            reader,
            out_path,
            session=_session(reader, cfg),
            topics=viewer
            + derived_topics(
                result.time_ns,
                positions_m=result.positions_m,
                confidence=result.confidence,
                joint_flags=np.asarray(result.joint_flags, dtype=np.uint8),
                body2frame=result.body2kinect,
                body_valid=np.all(np.isfinite(result.body2kinect.reshape(len(result), 16)), 1),
                tcp_position_m=result.tcp_position_m,
                tcp_quat_wxyz=result.tcp_quat_wxyz,
                tcp_valid=np.asarray(result.valid_tcp, dtype=bool),
                arm_angle_rad=result.arm_angle_rad,
                arm_angle_reference=result.arm_angle_reference,
            ),
            metadata={
                **_other_metadata(reader),
                METADATA_PROCESSING: _processing_record(result, cfg),
            },
            attachments=attachments,
            fsync=fsync,
        )
    return result


def _process(
    reader: DatasetReader,
    kinect: Any,
    leap: LeapArrays | None,
    stored: Any,
    leap2kinect: Any,
    clock_offset_ns: int | None,
    cfg: ProcessingConfig,
    calibration_toml: str | None,
) -> tuple[ProcessedSession, dict[str, bytes], list[DerivedTopic]]:
    """Both writers' shared part: the calibration completed from the file, the session
    processed (with its alignment warnings), the output's attachments and its viewer and
    ``/calibration`` topics."""
    attachments = reader.attachments()
    leap2kinect, clock_offset_ns = _file_calibration(
        reader.path, attachments, stored, leap, leap2kinect, clock_offset_ns
    )
    result = process_session(
        kinect, leap, leap2kinect=leap2kinect, clock_offset_ns=clock_offset_ns, config=cfg
    )
    _warn_on_alignment(reader.path, result, cfg)
    if calibration_toml is not None:
        attachments[ATTACHMENT_CALIBRATION] = calibration_toml.encode("utf-8")
    used = leap2kinect if leap is not None else None
    viewer = _viewer_and_calibration(reader, result, used, clock_offset_ns, attachments, stored)
    return result, attachments, viewer


def _viewer_and_calibration(
    reader: DatasetReader,
    result: ProcessedSession,
    leap2kinect: Any,
    clock_offset_ns: int | None,
    attachments: dict[str, bytes],
    stored: Any,
) -> list[DerivedTopic]:
    """The viewer topics (:func:`armcap.datasets.viewer_topics`) and, where the Leap was
    processed, ``/calibration``: the transform and clock offset used (0: estimated or the
    host clocks, see the processing summary) and the calibration's TOML (the attachment,
    else the raw ``/calibration``'s), stamped at the file's start."""
    topics = viewer_topics(
        result.time_ns,
        positions_m=np.asarray(result.positions_m),
        body2kinect=np.asarray(result.body2kinect),
        tcp_position_m=np.asarray(result.tcp_position_m),
        tcp_quat_wxyz=np.asarray(result.tcp_quat_wxyz),
        tcp_valid=np.asarray(result.valid_tcp, dtype=bool),
        leap2kinect=leap2kinect,
    )
    if leap2kinect is None:
        return topics
    blob = attachments.get(ATTACHMENT_CALIBRATION)
    if blob is not None:
        toml = blob.decode("utf-8", errors="replace")
    else:
        toml = "" if stored is None else str(stored.message.toml)
    message = Calibration(
        leap2kinect=np.asarray(leap2kinect, dtype=np.float64).reshape(16).tolist(),
        clock_offset_ns=int(clock_offset_ns or 0),
        toml=toml,
    )
    first_ns = min(int(reader.info.start_ns or result.time_ns[0]), int(result.time_ns[0]))
    return [*topics, single_message_topic(TOPIC_CALIBRATION, message, first_ns)]


def _file_calibration(
    path: Path,
    attachments: dict[str, bytes],
    stored: Any,
    leap: LeapArrays | None,
    leap2kinect: Any,
    clock_offset_ns: int | None,
) -> tuple[Any, int | None]:
    """Fill what is not given from the file: its ``/calibration`` message (``stored``, the
    message record or None), else, where the Leap is processed, its ``calibration.toml``
    attachment (``armcap capture --calibration`` before 2026-12-14 attached it only), and
    a skeleton calibration's clock (at the first Leap frame) from the attachment where
    leap2kinect is the attachment's (``capture`` cannot know the offset at the first frame
    when it logs ``/calibration``, so that message has none)."""
    given = leap2kinect is not None
    if stored is not None:
        msg = stored.message
        if leap2kinect is None and len(msg.leap2kinect) == 16:
            leap2kinect = np.asarray(msg.leap2kinect, float).reshape(4, 4)
        if clock_offset_ns is None and msg.clock_offset_ns != 0:
            clock_offset_ns = int(msg.clock_offset_ns)
    blob = attachments.get(ATTACHMENT_CALIBRATION)  # the file's own (before --calibration's)
    if leap is None or given or blob is None:
        return leap2kinect, clock_offset_ns
    where = f"{path}: attachment {ATTACHMENT_CALIBRATION}"
    attached, clock = attached_calibration(blob.decode("utf-8", errors="replace"), where)
    if leap2kinect is None:
        leap2kinect = attached
    same = np.allclose(leap2kinect, attached, rtol=0.0, atol=1e-12)
    if clock_offset_ns is None and clock is not None and same and leap.device_times_ns.size:
        first_ns = int(leap.device_times_ns[0])
        clock_offset_ns = int(clock.kinect_ns_from_leap_ns(first_ns)) - first_ns
    return leap2kinect, clock_offset_ns


def _session(reader: DatasetReader, cfg: ProcessingConfig) -> dict[str, str]:
    metadata = dict(reader.session)
    metadata["processed"] = "true"
    metadata["arm"] = cfg.arm
    return metadata


def _other_metadata(reader: DatasetReader) -> dict[str, dict[str, str]]:
    """Metadata records of the raw file kept as they are (e.g. ``armcap.source.*``)."""
    return {
        name: dict(record)
        for name, record in reader.metadata.items()
        if name not in (METADATA_SESSION, METADATA_PROCESSING)
    }


def _processing_record(result: ProcessedSession, cfg: ProcessingConfig) -> dict[str, str]:
    return {
        "summary_json": json.dumps(result.summary.to_json()),
        "config_toml": dumps_toml({"processing": _config_dict(cfg)}),
        "arm_angle_reference": cfg.arm_angle_reference,
        "frame": "kinect",
    }


def _process_by_message(
    reader: DatasetReader,
    out_path: Path,
    leap2kinect: Any,
    clock_offset_ns: int | None,
    cfg: ProcessingConfig,
    calibration_toml: str | None,
    kinect_only: bool,
    fsync: bool,
) -> ProcessedSession:
    """:func:`process_file` for a file without a summary section, message by message."""
    raw_path = reader.path
    # one pass over the file, in file order (much faster than the reader's merge by
    # log time), then a stable sort by log time: the reader's log-time order
    # the old /session and derived messages (a dataset processed again) are replaced
    replaced = {TOPIC_SESSION, TOPIC_FUSED_JOINTS, TOPIC_BODY_FRAME, TOPIC_TCP, TOPIC_ARM_ANGLE}
    raw_items = [m for m in reader.messages(log_time_order=False) if m.topic not in replaced]
    raw_items.sort(key=lambda m: m.log_time_ns)
    kinect = kinect_arrays([m for m in raw_items if m.topic == TOPIC_KINECT_FRAMES], path=raw_path)
    leap = None
    if not kinect_only and TOPIC_LEAP_FRAMES in reader.topics:
        leap = leap_arrays([m for m in raw_items if m.topic == TOPIC_LEAP_FRAMES], side=cfg.arm)
    stored = next((m for m in raw_items if m.topic == TOPIC_CALIBRATION), None)
    result, attachments, viewer = _process(
        reader, kinect, leap, stored, leap2kinect, clock_offset_ns, cfg, calibration_toml
    )
    new = {t.topic for t in viewer}
    with DatasetWriter(out_path, metadata=_session(reader, cfg), fsync=fsync) as writer:
        writer.write_batch(
            (item.topic, item.message, item.log_time_ns, item.publish_time_ns)
            for item in raw_items
            if item.topic not in new
        )
        writer.write_batch(
            (topic, message, t, None) for topic, message, t in processed_messages(result)
        )
        for topic in viewer:  # the bulk writer's bytes, as messages
            writer.write_batch((topic.topic, m, t, None) for m, t in topic.messages())
        for name, record in _other_metadata(reader).items():
            writer.add_metadata(name, record)
        writer.add_metadata(METADATA_PROCESSING, _processing_record(result, cfg))
        for name, data in attachments.items():
            writer.add_attachment(name, data)
    return result


def _config_dict(cfg: ProcessingConfig) -> dict[str, Any]:
    from ..configs import config_to_mapping

    return dict(config_to_mapping(cfg))


def _warn_on_alignment(
    raw_path: str | Path, result: ProcessedSession, cfg: ProcessingConfig
) -> None:
    """A :class:`CalibrationMismatchWarning` when the Leap's hand lies further from the
    Kinect's than ``cfg.max_leap_kinect_offset_m``, or when the Leap's lag was to be
    estimated from the data and they did not tell it."""
    summary = result.summary
    offset_m = summary.leap_kinect_offset_m
    if offset_m > cfg.max_leap_kinect_offset_m:
        warnings.warn(
            f"{raw_path}: the Leap's hand lies {100 * offset_m:.1f} cm from the Kinect's "
            f"(median over the session; processing.max_leap_kinect_offset_m = "
            f"{cfg.max_leap_kinect_offset_m:g} m), and {summary.outliers_gated} "
            "samples were gated as outliers: the leap2kinect calibration probably does not fit "
            "this session (calibrate with the sensors where they were, e.g. 'armcap calibrate "
            "skeleton' on this file)",
            CalibrationMismatchWarning,
            stacklevel=3,
        )
    if cfg.estimate_lag and summary.clock_source == "host" and summary.leap_hand_frames > 0:
        warnings.warn(
            f"{raw_path}: the Leap's lag behind the Kinect could not be told from the hand's "
            "motion (too little of it, or too noisy; processing.max_lag_s = "
            f"{cfg.max_lag_s:g} s): the streams are aligned by their host arrival times alone; "
            "give a clock offset (--clock-offset-ns, or 'armcap calibrate skeleton' on a "
            "longer recording of the same setup)",
            CalibrationMismatchWarning,
            stacklevel=3,
        )
