"""``validate_dataset``: is an MCAP dataset well formed and usable?

Checks, each reported as an :class:`Issue` (``error`` makes the file invalid,
``warning`` only with ``strict``):

- the file opens (a truncated or damaged file is reported as ``corrupt``, with the
  ``armcap dataset recover`` hint, never raised);
- ``armcap.session`` metadata present, its and every channel's ``schema_version`` known;
- per topic: ``log_time`` never goes backwards, measured rate (median interval), gaps
  (intervals over ``gap_factor`` × the median), duplicates; every message decodes (an
  armcap topic without a protobuf schema is an error; another tool's topic, e.g. JSON
  notes, a warning, its timing still checked);
- NaN fractions of the data topics (Kinect joints of present bodies, Leap palm, fused
  joints, TCP position, arm angle) above ``max_nan_fraction``;
- a calibration (``/calibration`` topic or ``calibration.toml`` attachment) when the
  file holds both sensors or processed topics;
- segments inside the file's time range, start < end, ordered, non-overlapping, indices
  0..n-1; a warning for a boundary whose standard error (``start_sigma_s``,
  ``end_sigma_s``, where the segmentation stored one) is above ``max_boundary_sigma_s``;
- a processed file whose processing found the Leap's hand further from the Kinect's than
  ``max_leap_kinect_offset_m`` (its ``armcap.processing`` summary): a warning that the
  calibration probably does not fit the session.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Literal

import numpy as np

from ._errors import CorruptDatasetError, DatasetError
from ._info import DatasetInfo, recover_hint
from ._reader import DatasetReader
from ._schemas import plus_minus_ms, segment_sigma_s
from ._topics import (
    ALL_TOPICS,
    ATTACHMENT_CALIBRATION,
    METADATA_PROCESSING,
    METADATA_SESSION,
    SCHEMA_VERSION,
    TOPIC_ARM_ANGLE,
    TOPIC_CALIBRATION,
    TOPIC_FUSED_JOINTS,
    TOPIC_KINECT_FRAMES,
    TOPIC_LEAP_FRAMES,
    TOPIC_SEGMENTS,
    TOPIC_SESSION,
    TOPIC_TCP,
)

__all__ = ["Issue", "TopicStats", "ValidationReport", "validate_dataset"]

Level = Literal["error", "warning"]
_STATIC_TOPICS = (TOPIC_SESSION, TOPIC_CALIBRATION, TOPIC_SEGMENTS)


@dataclass(frozen=True, slots=True)
class Issue:
    """One finding.

    Attributes
    ----------
    level : {"error", "warning"}
    check : str
        e.g. ``"corrupt"``, ``"schema_version"``, ``"monotonic"``, ``"gaps"``, ``"nan"``,
        ``"calibration"``, ``"segments"``.
    message : str
        Names the file, topic, index and values.
    topic : str
        ``""`` when not about one topic.
    """

    level: Level
    check: str
    message: str
    topic: str = ""


@dataclass(frozen=True, slots=True)
class TopicStats:
    """Measured timing of one topic (``log_time``).

    Attributes
    ----------
    messages : int
    rate_hz : float
        1 / median interval; NaN below two messages.
    max_gap_s : float
        Longest interval; NaN below two messages.
    gaps : int
        Intervals longer than ``gap_factor`` × the median.
    backwards : int
        Intervals < 0 (time going backwards).
    duplicates : int
        Intervals == 0.
    nan_fraction : float or None
        Fraction of NaN values in the data (None: not measured for this topic).
    """

    messages: int
    rate_hz: float
    max_gap_s: float
    gaps: int
    backwards: int
    duplicates: int
    nan_fraction: float | None = None


@dataclass(frozen=True, slots=True)
class ValidationReport:
    """The outcome for one file.

    Attributes
    ----------
    path : str
    issues : tuple of Issue
    topics : mapping of str to TopicStats
    corrupt : bool
        The file could not be read as MCAP (see the ``corrupt`` issue).
    """

    path: str
    issues: tuple[Issue, ...]
    topics: Mapping[str, TopicStats] = field(default_factory=lambda: MappingProxyType({}))
    corrupt: bool = False

    @property
    def errors(self) -> tuple[Issue, ...]:
        return tuple(i for i in self.issues if i.level == "error")

    @property
    def warnings(self) -> tuple[Issue, ...]:
        return tuple(i for i in self.issues if i.level == "warning")

    def ok(self, *, strict: bool = False) -> bool:
        """No errors (and, with ``strict``, no warnings)."""
        return not self.errors and not (strict and self.warnings)

    def to_json_dict(self) -> dict[str, Any]:
        """JSON-serialisable form (NaN as null)."""

        def num(x: float | None) -> float | None:
            return None if x is None or x != x else round(float(x), 6)

        return {
            "path": self.path,
            "ok": self.ok(),
            "corrupt": self.corrupt,
            "issues": [
                {"level": i.level, "check": i.check, "topic": i.topic, "message": i.message}
                for i in self.issues
            ],
            "topics": {
                name: {
                    "messages": s.messages,
                    "rate_hz": num(s.rate_hz),
                    "max_gap_s": num(s.max_gap_s),
                    "gaps": s.gaps,
                    "backwards": s.backwards,
                    "duplicates": s.duplicates,
                    "nan_fraction": num(s.nan_fraction),
                }
                for name, s in self.topics.items()
            },
        }


def _timing(times: np.ndarray, gap_factor: float) -> tuple[float, float, int, int, int]:
    if times.size < 2:
        return float("nan"), float("nan"), 0, 0, 0
    d = np.diff(times.astype(np.int64))
    positive = d[d > 0]
    median = float(np.median(positive)) if positive.size else 0.0
    rate = 1e9 / median if median > 0 else float("nan")
    gaps = int(np.count_nonzero(d > int(gap_factor * median))) if median > 0 else 0
    return (
        rate,
        float(d.max()) / 1e9,
        gaps,
        int(np.count_nonzero(d < 0)),
        int(np.count_nonzero(d == 0)),
    )


def _nan_values(topic: str, message: Any) -> tuple[int, int] | None:
    """(NaN count, value count) of one message's data, or None if not measured."""
    if topic == TOPIC_KINECT_FRAMES:
        values = [v for b in message.bodies for v in b.positions_m]
    elif topic == TOPIC_LEAP_FRAMES:
        values = [v for h in message.hands for v in h.palm_position_m]
    elif topic == TOPIC_FUSED_JOINTS:
        values = list(message.positions_m)
    elif topic == TOPIC_TCP:
        values = list(message.position_m)
    elif topic == TOPIC_ARM_ANGLE:
        values = [message.arm_angle_rad]
    else:
        return None
    arr = np.asarray(values, dtype=np.float64)
    return int(np.count_nonzero(np.isnan(arr))), int(arr.size)


def _check_metadata(info: DatasetInfo, issues: list[Issue]) -> None:
    path = info.path
    session = info.metadata.get(METADATA_SESSION)
    if session is None:
        issues.append(
            Issue("error", "metadata", f"{path}: no '{METADATA_SESSION}' metadata record")
        )
    else:
        version = session.get("schema_version", "")
        if version != str(SCHEMA_VERSION):
            issues.append(
                Issue(
                    "error",
                    "schema_version",
                    f"{path}: session schema_version {version!r}, this armcap reads "
                    f"{SCHEMA_VERSION}",
                )
            )
    for name, topic in info.topics.items():
        if not topic.schema_name.startswith("armcap."):
            continue
        version = topic.channel_metadata.get("schema_version", "")
        if version != str(SCHEMA_VERSION):
            issues.append(
                Issue(
                    "error",
                    "schema_version",
                    f"{path}: topic '{name}' has schema_version {version!r}, expected "
                    f"{SCHEMA_VERSION}",
                    name,
                )
            )


def _check_leap_kinect_offset(info: DatasetInfo, issues: list[Issue], limit_m: float) -> None:
    """The processing summary's ``leap_kinect_offset_m`` against ``limit_m``."""
    record = info.metadata.get(METADATA_PROCESSING, {})
    try:
        offset_m = float(json.loads(record.get("summary_json", "{}")).get("leap_kinect_offset_m"))
    except (TypeError, ValueError, AttributeError):
        return  # not processed, processed before the offset was measured, or no Leap
    if offset_m > limit_m:
        issues.append(
            Issue(
                "warning",
                "calibration",
                f"{info.path}: processing found the Leap's hand {100 * offset_m:.1f} cm from "
                f"the Kinect's (median; more than {100 * limit_m:g} cm): the leap2kinect "
                "calibration probably does not fit this session",
            )
        )


def _check_segments(
    info: DatasetInfo,
    segments: list[tuple[int, int, int, float, float]],
    issues: list[Issue],
    max_sigma_s: float,
    stats: dict[str, TopicStats],
) -> None:
    """Indices, order, overlaps, standard errors, and that each segment lies in the file:
    within one sampling interval (the slowest data topic's median) of its first and last
    message, since a boundary falls between two frames and a file cut at a segment
    (``split``, ``trim``) ends at the last frame before it."""
    path = info.path
    start, end = info.start_ns, info.end_ns
    periods = [
        1e9 / st.rate_hz
        for topic, st in stats.items()
        if topic not in _STATIC_TOPICS and np.isfinite(st.rate_hz)
    ]
    slack_ns = int(max(periods, default=0.0))
    if start is not None and end is not None:
        start, end = start - slack_ns, end + slack_ns
    indices = sorted(s[0] for s in segments)
    if indices != list(range(len(segments))):
        issues.append(
            Issue(
                "error",
                "segments",
                f"{path}: segment indices are {indices[:10]}, expected 0..{len(segments) - 1}",
                TOPIC_SEGMENTS,
            )
        )
    previous: tuple[int, int, int] | None = None
    for index, s, e, *sigmas in segments:
        where = f"{path}: segment {index}"
        uncertain = [
            f"{name}{plus_minus_ms(sigma)}"
            for name, sigma in zip(("start", "end"), sigmas, strict=True)
            if sigma > max_sigma_s
        ]
        if uncertain:
            issues.append(
                Issue(
                    "warning",
                    "segments",
                    f"{where}: {' and '.join(uncertain)}: standard error above "
                    f"{1e3 * max_sigma_s:.0f} ms, its timing is uncertain",
                    TOPIC_SEGMENTS,
                )
            )
        if e <= s:
            issues.append(
                Issue("error", "segments", f"{where}: end {e} ns <= start {s} ns", TOPIC_SEGMENTS)
            )
        if start is not None and end is not None and (s < start or e > end):
            issues.append(
                Issue(
                    "error",
                    "segments",
                    f"{where}: {s}..{e} ns outside the file's time range {info.start_ns}.."
                    f"{info.end_ns} ns (and one sampling interval, {slack_ns / 1e6:.1f} ms, "
                    "either side)",
                    TOPIC_SEGMENTS,
                )
            )
        if previous is not None:
            if index < previous[0]:
                issues.append(
                    Issue(
                        "error",
                        "segments",
                        f"{where}: stored after segment {previous[0]} (out of order)",
                        TOPIC_SEGMENTS,
                    )
                )
            if s < previous[2]:
                issues.append(
                    Issue(
                        "error",
                        "segments",
                        f"{where} ({s}..{e} ns) overlaps segment {previous[0]} "
                        f"({previous[1]}..{previous[2]} ns)",
                        TOPIC_SEGMENTS,
                    )
                )
        previous = (index, s, e)


def validate_dataset(
    path: str | Path,
    *,
    gap_factor: float = 2.5,
    max_nan_fraction: float = 0.5,
    max_boundary_sigma_s: float = 0.05,
    max_leap_kinect_offset_m: float = 0.05,
) -> ValidationReport:
    """Check one MCAP dataset; never raises for a bad file (the report says what is wrong).

    Parameters
    ----------
    path : str or Path
    gap_factor : float
        An interval longer than this many median intervals is a gap (a warning).
    max_nan_fraction : float
        A data topic with more NaN than this is a warning.
    max_boundary_sigma_s : float
        A segment boundary whose standard error is above this (s) is a warning (the
        synthetic sessions' largest: 56 ms of 2496, median 9.7 ms).
    max_leap_kinect_offset_m : float
        A processed file whose Leap hand lay further than this from the Kinect's (m) is a
        warning (``ProcessingConfig.max_leap_kinect_offset_m``).

    Returns
    -------
    ValidationReport
    """
    path = Path(path)
    issues: list[Issue] = []
    try:
        reader = DatasetReader(path)
    except CorruptDatasetError as exc:
        msg = str(exc)
        if "recover" not in msg and (exc.offset or 0) > 0:
            msg = f"{msg}; {recover_hint(path)}"
        return ValidationReport(str(path), (Issue("error", "corrupt", msg),), corrupt=True)
    except DatasetError as exc:
        return ValidationReport(str(path), (Issue("error", "file", str(exc)),))
    except Exception as exc:  # any unreadable file is a finding, not a traceback
        msg = f"{path}: unreadable ({type(exc).__name__}: {exc}); {recover_hint(path)}"
        return ValidationReport(str(path), (Issue("error", "corrupt", msg),), corrupt=True)

    stats: dict[str, TopicStats] = {}
    with reader:
        info = reader.info
        if info.message_count == 0:
            issues.append(Issue("error", "empty", f"{path}: no messages"))
        _check_metadata(info, issues)
        times: dict[str, list[int]] = {t: [] for t in info.topics}
        nans: dict[str, list[int]] = {}
        segments: list[tuple[int, int, int, float, float]] = []
        undecodable: dict[str, str] = {}  # topic: why (its messages still timed)
        try:
            # in storage order (no log-time merge of the chunks), which is also the order
            # the monotonic check is about; by the message indexes where the file has them
            # (process, segment and export read whole topics by them), which checks them in
            # the same pass
            for record in reader.records(log_time_order=False):
                topic = record.topic
                times[topic].append(record.log_time_ns)
                if topic in undecodable:
                    continue
                try:
                    msg = reader.decode(record)
                except CorruptDatasetError:
                    raise
                except DatasetError as exc:
                    undecodable[topic] = str(exc)
                    continue
                counted = _nan_values(topic, msg)
                if counted is not None:
                    acc = nans.setdefault(topic, [0, 0])
                    acc[0] += counted[0]
                    acc[1] += counted[1]
                if topic == TOPIC_SEGMENTS:
                    segments.append(
                        (
                            int(msg.index),
                            int(msg.start_ns),
                            int(msg.end_ns),
                            segment_sigma_s(msg, "start_sigma_s"),
                            segment_sigma_s(msg, "end_sigma_s"),
                        )
                    )
        except CorruptDatasetError as exc:
            return ValidationReport(
                str(path), (*issues, Issue("error", "corrupt", str(exc))), corrupt=True
            )
        except DatasetError as exc:
            issues.append(Issue("error", "decode", str(exc)))
        for topic, why in undecodable.items():
            if topic in ALL_TOPICS:  # an armcap topic that armcap cannot read
                issues.append(Issue("error", "decode", why, topic))
            else:  # e.g. notes another tool added: the other commands leave it alone
                msg = f"{why}: not an armcap topic, only its timing was checked"
                issues.append(Issue("warning", "foreign", msg, topic))
        for topic in info.topics:
            t = np.asarray(times[topic], dtype=np.int64)
            backwards = int(np.count_nonzero(t[1:] < t[:-1]))  # as stored
            if backwards:
                t = np.sort(t, kind="stable")
            rate, max_gap, gaps, _, dups = _timing(t, gap_factor)
            nan_fraction = None
            if topic in nans and nans[topic][1] > 0:
                nan_fraction = nans[topic][0] / nans[topic][1]
            stats[topic] = TopicStats(t.size, rate, max_gap, gaps, backwards, dups, nan_fraction)
            if topic in _STATIC_TOPICS:
                continue
            if backwards:
                issues.append(
                    Issue(
                        "error",
                        "monotonic",
                        f"{path}: topic '{topic}': log_time goes backwards {backwards} times",
                        topic,
                    )
                )
            if dups:
                issues.append(
                    Issue(
                        "warning",
                        "duplicates",
                        f"{path}: topic '{topic}': {dups} messages share a log_time",
                        topic,
                    )
                )
            if gaps:
                issues.append(
                    Issue(
                        "warning",
                        "gaps",
                        f"{path}: topic '{topic}': {gaps} gaps longer than {gap_factor:g} x "
                        f"the median interval ({1e3 / rate:.1f} ms), longest {max_gap:.3f} s",
                        topic,
                    )
                )
            if nan_fraction is not None and nan_fraction > max_nan_fraction:
                issues.append(
                    Issue(
                        "warning",
                        "nan",
                        f"{path}: topic '{topic}': {100 * nan_fraction:.1f}% of values are NaN "
                        f"(more than {100 * max_nan_fraction:.0f}%)",
                        topic,
                    )
                )
        has_calibration = TOPIC_CALIBRATION in info.topics or ATTACHMENT_CALIBRATION in (
            info.attachments
        )
        # leap2kinect is needed where both sensors were recorded, and by a processed file
        # unless its raw topics show a Kinect-only session (processing keeps them)
        both = TOPIC_KINECT_FRAMES in info.topics and TOPIC_LEAP_FRAMES in info.topics
        kinect_only = TOPIC_KINECT_FRAMES in info.topics and not both
        processed = any(t.startswith(("/fused/", "/derived/")) for t in info.topics)
        if not has_calibration and (both or (processed and not kinect_only)):
            issues.append(
                Issue(
                    "warning",
                    "calibration",
                    f"{path}: no calibration ('{TOPIC_CALIBRATION}' topic or "
                    f"'{ATTACHMENT_CALIBRATION}' attachment); run 'armcap calibrate'",
                )
            )
        _check_leap_kinect_offset(info, issues, max_leap_kinect_offset_m)
        if segments:
            _check_segments(info, segments, issues, max_boundary_sigma_s, stats)
    return ValidationReport(str(path), tuple(issues), MappingProxyType(stats))
