"""``armcap dataset ...``: inspect and repair MCAP datasets (curation commands: issue 6)."""

from __future__ import annotations

import argparse
import json
import sys
from typing import TYPE_CHECKING, Any

from ._cli import UsageError, add_common_args, config_from_args, non_negative_float, run_files

if TYPE_CHECKING:
    from .configs import ProcessingConfig

COMMANDS = (
    "info",
    "validate",
    "recover",
    "segment",
    "trim",
    "split",
    "merge",
    "export",
    "index",
    "ls",
    "catalog",
)


def _date_prefix(text: str) -> str:
    """argparse type: an ISO date or its year or year-month (a catalog's UTC dates)."""
    import datetime

    formats = {4: "%Y", 7: "%Y-%m", 10: "%Y-%m-%d"}
    try:
        datetime.datetime.strptime(text, formats[len(text)])
    except (KeyError, ValueError):
        raise argparse.ArgumentTypeError(
            f"expected a date as YYYY, YYYY-MM or YYYY-MM-DD, got {text!r}"
        ) from None
    return text


def _add(group: Any, name: str, help_: str, description: str, handler: Any) -> Any:
    p = group.add_parser(name, help=help_, description=description)
    add_common_args(p)
    p.set_defaults(handler=handler)
    return p


def register(sub: Any) -> None:
    """Add the ``dataset`` subcommand group."""
    parser: argparse.ArgumentParser = sub.add_parser("dataset", help="inspect and curate datasets")
    group = parser.add_subparsers(dest="dataset_command", metavar="DATASET_COMMAND")
    group.required = True

    info = _add(
        group,
        "info",
        "topics, message counts, time range, metadata, calibration, segments of an .mcap",
        "Summarise an MCAP file from its summary section (a scan when it has "
        "none). A truncated or damaged file is reported as such.",
        run_info,
    )
    info.add_argument("file", metavar="FILE")
    info.add_argument("--json", action="store_true", help="print the summary as JSON")

    validate = _add(
        group,
        "validate",
        "check files: schema version, monotonic time, rates, gaps, NaN, calibration, segments",
        "Check each file and print a report; exit status 1 when any file has an error "
        "(with --strict, also a warning). Corrupt or truncated files are reported as such.",
        run_validate,
    )
    validate.add_argument("files", metavar="FILE", nargs="+")
    validate.add_argument("--json", action="store_true", help="print the reports as JSON")
    validate.add_argument("--strict", action="store_true", help="warnings also fail")

    recover = _add(
        group,
        "recover",
        "rewrite a truncated or damaged .mcap into a valid file",
        "Keep every intact record up to the first damage (e.g. a recorder "
        "killed mid-chunk) and write them, with a new summary, to a valid file.",
        run_recover,
    )
    recover.add_argument("file", metavar="FILE")
    recover.add_argument(
        "--out", metavar="F", help="output file (default: FILE's name + .recovered.mcap)"
    )
    recover.add_argument("--json", action="store_true", help="print the result as JSON")

    segment = _add(
        group,
        "segment",
        "find the rest-to-rest motions from the TCP speed and write /segments",
        "Segment from /derived/tcp; a raw session without it falls back to the midpoint of "
        "the Kinect HandTipRight and ThumbRight joints (HandTipLeft/ThumbLeft for a left-arm "
        "session), smoothed more. Thresholds: [datasets] segment_* in the config. Each file "
        "is rewritten in place (temporary file + rename) unless --out is given (one file); "
        "of several files, one that fails is reported and the others are still segmented.",
        run_segment,
    )
    segment.add_argument("files", metavar="FILE", nargs="+")
    segment.add_argument(
        "--out", metavar="F", help="write a new file instead of in place (one FILE only)"
    )
    segment.add_argument("--json", action="store_true", help="print the segments as JSON")

    trim = _add(
        group,
        "trim",
        "keep a time window (seconds from the file's first message)",
        "Keep messages with start <= t - t_first < end (t_first: the file's first "
        "log_time); segments wholly inside are kept, metadata and attachments copied.",
        run_trim,
    )
    trim.add_argument("file", metavar="FILE")
    trim.add_argument("--start", type=float, required=True, metavar="S", help="seconds")
    trim.add_argument("--end", type=float, required=True, metavar="S", help="seconds")
    trim.add_argument("--out", metavar="F", help="default: FILE's name + .trim.mcap")
    trim.add_argument("--json", action="store_true", help="print the output summary as JSON")

    split = _add(
        group,
        "split",
        "one file per segment",
        "Write <stem>.segNNN.mcap per /segments record, each holding that segment's window.",
        run_split,
    )
    split.add_argument("file", metavar="FILE")
    split.add_argument(
        "--segments", action="store_true", required=True, help="split at the /segments records"
    )
    split.add_argument("--out-dir", metavar="D", help="default: beside FILE")
    split.add_argument("--json", action="store_true", help="print the outputs as JSON")

    merge = _add(
        group,
        "merge",
        "merge files of one session",
        "Merge messages in time order; every file must be an armcap session and subject, "
        "task, arm and calibration must agree unless --force (then the first file's values "
        "are kept and the conflicts recorded).",
        run_merge,
    )
    merge.add_argument("files", metavar="FILE", nargs="+")
    merge.add_argument("--out", metavar="F", required=True)
    merge.add_argument("--force", action="store_true", help="merge despite conflicting keys")
    merge.add_argument("--json", action="store_true", help="print the output summary as JSON")

    export = _add(
        group,
        "export",
        "export as csv, parquet, npz (per topic), mat (Matlab), trc (OpenSim/Mokka) or txt "
        "(thesis layout)",
        "csv/npz/parquet: one table per topic (<stem>.<topic>.<ext>); mat: one <stem>.mat with "
        "a struct of column vectors per topic and the metadata; trc: the fused (else "
        "Kinect) joints as markers, units from [datasets] export_trc_units; txt: time, TCP "
        "position, TCP quaternion, arm angle per frame. Of several files, one that fails is "
        "reported and the others are still exported.",
        run_export,
    )
    export.add_argument("files", metavar="FILE", nargs="+")
    export.add_argument(
        "--format", required=True, choices=("csv", "parquet", "npz", "mat", "trc", "txt")
    )
    export.add_argument("--out-dir", metavar="D", help="default: beside FILE")
    export.add_argument("--json", action="store_true", help="print the written files as JSON")

    index = _add(
        group,
        "index",
        "build or update the catalog (ROOT/catalog.sqlite) of every session and segment",
        "Read and validate the .mcap files under ROOT that are new or changed since the last "
        "index (--rebuild: all of them) into ROOT/catalog.sqlite: subject, task, date, "
        "duration, segments, calibration, quality flags; IOC results are kept.",
        run_index,
    )
    index.add_argument("root", metavar="ROOT")
    index.add_argument("--rebuild", action="store_true", help="re-read every file")
    index.add_argument("--json", action="store_true", help="print the counts as JSON")
    index.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")

    ls = _add(
        group,
        "ls",
        "list the catalogued sessions (or segments) of a dataset root, filtered",
        "Query ROOT/catalog.sqlite (read-only; build it with 'armcap dataset index ROOT'). "
        "Files changed since the last index are named on stderr.",
        run_ls,
    )
    ls.add_argument("root", metavar="ROOT")
    _add_filters(ls)
    ls.add_argument("--segments", action="store_true", help="list the segments instead")
    ls.add_argument("--json", action="store_true", help="print the rows as JSON")

    catalog = _add(
        group,
        "catalog",
        "index and list in one step (armcap dataset index, then ls)",
        "Update ROOT/catalog.sqlite from the .mcap files under ROOT (only changed files are "
        "re-read; --rebuild re-reads all; IOC results are kept) and print the sessions.",
        run_catalog,
    )
    catalog.add_argument("root", metavar="ROOT")
    catalog.add_argument("--rebuild", action="store_true", help="re-read every file")
    _add_filters(catalog)
    catalog.add_argument("--json", action="store_true", help="print the sessions as JSON")
    catalog.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")


def _add_filters(p: argparse.ArgumentParser) -> None:
    p.add_argument("--subject", help="only this subject")
    p.add_argument("--task", help="only this task")
    p.add_argument(
        "--date",
        type=_date_prefix,
        metavar="PREFIX",
        help="recorded on (UTC, ISO prefix: 2026, 2026-12 or 2026-12-14)",
    )
    p.add_argument(
        "--min-duration", type=non_negative_float, metavar="S", help="at least S seconds long"
    )
    p.add_argument(
        "--max-duration", type=non_negative_float, metavar="S", help="at most S seconds long"
    )
    p.add_argument(
        "--quality",
        choices=("ok", "issues"),
        help="only sessions that validate cleanly (ok) or with findings (issues)",
    )
    kind = p.add_mutually_exclusive_group()
    kind.add_argument("--processed", action="store_true", help="only processed datasets")
    kind.add_argument("--raw", action="store_true", help="only raw sessions")
    p.add_argument("--segmented", action="store_true", help="only sessions with segments")


def _time(ns: int | None) -> str:
    return "-" if ns is None else f"{ns} ns"


def run_info(args: argparse.Namespace) -> int:
    """Print what a file holds."""
    from .datasets import dataset_info
    from .datasets._info import dataset_details

    info = dataset_info(args.file)
    details = dataset_details(info)
    if args.json:
        print(json.dumps({**info.to_json_dict(), **details}, indent=2))
        return 0
    source = "summary section" if info.from_summary else "full scan (no summary section)"
    print(f"{info.path}: {info.file_size_bytes / 1e6:.2f} MB, {info.chunk_count} chunks ({source})")
    print(
        f"  time: {_time(info.start_ns)} .. {_time(info.end_ns)} "
        f"({info.duration_s:.3f} s), {info.message_count} messages"
    )
    print("  topics:")
    width = max((len(t) for t in info.topics), default=0)
    for name, t in info.topics.items():
        rate = "" if t.rate_hz != t.rate_hz else f", {t.rate_hz:.1f} Hz"
        print(f"    {name:<{width}}  {t.messages:8d} messages  {t.schema_name}{rate}")
    for record, entries in info.metadata.items():
        print(f"  metadata {record}:")
        for key, value in entries.items():
            shown = value if len(value) <= 70 else value[:67] + "..."
            shown = shown.replace("\n", "\\n")
            print(f"    {key}: {shown}")
    if info.attachments:
        print(f"  attachments: {', '.join(info.attachments)}")
    calibration = details["calibration"]
    if calibration is not None:
        if calibration["source"] == "topic":
            # proto3 zeros: not stated (a calibration without a clock or an error estimate)
            stated = [
                f"rms {calibration['rms_error_m'] * 1e3:.2f} mm"
                if calibration["rms_error_m"]
                else "",
                f"clock offset {calibration['clock_offset_ns']} ns"
                if calibration["clock_offset_ns"]
                else "",
            ]
            print("  calibration: " + ", ".join([s for s in stated if s] + ["leap2kinect:"]))
            for row in calibration["leap2kinect"] or []:
                print("    " + " ".join(f"{v:9.5f}" for v in row))
        else:
            print(f"  calibration: attachment {calibration['attachment']}")
    segments = details["segments"]
    if segments:
        print(f"  segments: {len(segments)}")
        start = info.start_ns or 0
        for seg in segments:
            print(
                f"    {seg['index']:3d}  {(seg['start_ns'] - start) / 1e9:9.3f} s .. "
                f"{(seg['end_ns'] - start) / 1e9:9.3f} s  ({seg['duration_s']:.3f} s)"
                + (f"  {seg['label']}" if seg["label"] else "")
            )
    return 0


def run_recover(args: argparse.Namespace) -> int:
    """Rebuild a valid file; say how much was kept and where the source stopped."""
    from .datasets import recover

    result = recover(args.file, args.out)
    if args.json:
        print(
            json.dumps(
                {
                    "source": result.source,
                    "output": result.output,
                    "complete": result.complete,
                    "stopped_at": result.stopped_at,
                    "reason": result.reason,
                    "messages": dict(result.messages),
                    "messages_total": result.messages_total,
                    "last_log_time_ns": result.last_log_time_ns,
                    "orphaned_messages": result.orphaned_messages,
                    "skipped_chunks": [
                        {"offset": offset, "reason": reason} for offset, reason in result.skipped
                    ],
                },
                indent=2,
            )
        )
        return 0
    if result.complete:
        state = "was intact"
    elif result.stopped_at is None:
        state = f"read to its end ({result.source_size_bytes} bytes)"
    else:
        state = (
            f"stopped at byte {result.stopped_at} of {result.source_size_bytes}: {result.reason}"
        )
    print(f"{result.source}: {state}")
    for offset, reason in result.skipped:
        print(f"  skipped a damaged chunk at byte {offset}, its messages lost: {reason}")
    if result.orphaned_messages:
        print(
            f"  dropped {result.orphaned_messages} messages on channels defined nowhere in "
            "what could be read (in a skipped chunk, and no intact summary section)"
        )
    print(f"wrote {result.output}: kept {result.messages_total} messages")
    for topic, n in result.messages.items():
        print(f"  {topic}: {n}")
    return 0


def run_validate(args: argparse.Namespace) -> int:
    """Validate every file; exit 1 if any is invalid."""
    import sys

    from .datasets import Progress, validate_dataset

    limit_m = config_from_args(args).processing.max_leap_kinect_offset_m
    many = len(args.files) > 1 and sys.stderr.isatty() and not args.json
    bar = Progress(len(args.files), "files", sys.stderr if many else None)
    reports = []
    try:
        for f in args.files:
            reports.append(validate_dataset(f, max_leap_kinect_offset_m=limit_m))
            bar.advance(failed=not reports[-1].ok(strict=args.strict), note=str(f))
    finally:
        bar.close()
    failed = [r for r in reports if not r.ok(strict=args.strict)]
    if args.json:
        print(json.dumps([r.to_json_dict() for r in reports], indent=2))
        return 1 if failed else 0
    for report in reports:
        state = "CORRUPT" if report.corrupt else ("ok" if report.ok() else "INVALID")
        print(
            f"{report.path}: {state} ({len(report.errors)} errors, {len(report.warnings)} warnings)"
        )
        width = max((len(t) for t in report.topics), default=0)
        for name, st in report.topics.items():
            rate = "" if st.rate_hz != st.rate_hz else f"{st.rate_hz:7.1f} Hz"
            gap = "" if st.max_gap_s != st.max_gap_s else f"  max gap {st.max_gap_s:.3f} s"
            nan = "" if st.nan_fraction is None else f"  NaN {100 * st.nan_fraction:.1f}%"
            print(f"    {name:<{width}}  {st.messages:8d}  {rate}{gap}{nan}")
        for issue in report.issues:
            print(f"  {issue.level}: {issue.message}")
    if len(reports) > 1:
        print(f"{len(reports) - len(failed)} of {len(reports)} files valid")
    return 1 if failed else 0


def _kinect_fallback(reader: Any, arm: str) -> tuple[Any, Any, str]:
    """Times (log-time base) and hand midpoint (kinect frame) of a raw session."""
    import numpy as np

    from .capture import KinectJoint

    kinect = reader.read_kinect_arrays()
    tip, thumb = (
        (KinectJoint.HandTipLeft, KinectJoint.ThumbLeft)
        if arm == "left"
        else (KinectJoint.HandTipRight, KinectJoint.ThumbRight)
    )
    positions = 0.5 * (kinect.positions_m[:, tip] + kinect.positions_m[:, thumb])
    positions[~kinect.present] = np.nan
    # Device clock onto the log-time base: lower envelope of (log - device), which
    # removes the varying arrival latency (the smallest latency remains).
    device = kinect.device_times_ns.astype(np.int64)
    lag = kinect.times_ns.astype(np.int64) - device
    order = np.argsort(device, kind="stable")
    times = device + int(lag.min())
    keep = np.concatenate(([True], np.diff(times[order]) > 0))
    idx = order[keep]
    what = f"Kinect {tip.name}/{thumb.name} midpoint (no /derived/tcp)"
    return times[idx], positions[idx], what


def _fused_at_tcp_times(reader: Any, times_ns: Any, arm: str, processing: Any) -> Any:
    """TCP noise, whether the Leap saw the TCP, the arm points in the body frame with
    their noise and the shoulder in the body frame, at the TCP times.

    From ``/fused/joints`` (flags, positions, confidence) and ``/derived/body_frame`` at
    the same log times: ``(tcp_sigma_m, leap_seen, points_m, points_sigma_m,
    shoulder_m)``; points and shoulder are None without the body frame topic, NaN on
    frames without both messages.
    """
    import numpy as np

    from .capture import KINECT_N_JOINTS
    from .datasets import TOPIC_BODY_FRAME, TOPIC_FUSED_JOINTS, DatasetError
    from .datasets._derived_arrays import read_body_frame_arrays, read_fused_arrays
    from .processing import arm_points_in_body, shoulder_in_body, tcp_leap_seen, tcp_sigma_m

    n = times_ns.size
    flags = np.zeros((n, KINECT_N_JOINTS), dtype=np.uint8)
    joints = np.full((n, KINECT_N_JOINTS, 3), np.nan)
    confidence = np.ones((n, KINECT_N_JOINTS))  # a file without it: every sample Tracked

    def rows(times: Any) -> tuple[Any, Any]:
        """Of messages at ``times``, which are at a TCP time, and that frame."""
        at = np.clip(np.searchsorted(times_ns, times), 0, max(n - 1, 0))
        hit = (times_ns[at] == times) if n else np.zeros(times.size, dtype=bool)
        return hit, at[hit]

    fused = read_fused_arrays(reader)
    if fused is not None:
        if fused.positions_m.shape[1] != KINECT_N_JOINTS:
            raise DatasetError(
                f"{reader.path}: topic '{TOPIC_FUSED_JOINTS}' has "
                f"{fused.positions_m.shape[1]} joints, expected {KINECT_N_JOINTS}",
                path=str(reader.path),
            )
        hit, at = rows(fused.times_ns)
        flags[at], joints[at], confidence[at] = (
            fused.flags[hit],
            fused.positions_m[hit],
            fused.confidence[hit],
        )
    sigma = tcp_sigma_m(flags, arm=arm, config=processing, confidence=confidence)
    leap = tcp_leap_seen(flags, arm=arm)
    frames = read_body_frame_arrays(reader) if TOPIC_BODY_FRAME in reader.info.topics else None
    if frames is None:
        return sigma, leap, None, None, None
    body = np.full((n, 4, 4), np.nan)
    hit, at = rows(frames.times_ns)
    body[at] = frames.body2frame[hit]  # NaN where not valid
    points, points_sigma = arm_points_in_body(
        joints, body, flags, arm=arm, config=processing, confidence=confidence
    )
    shoulder = shoulder_in_body(joints, body, arm=arm)
    return sigma, leap, points, points_sigma, shoulder


def run_segment(args: argparse.Namespace) -> int:
    """Segment every file and write its /segments records (exit 2 if any failed)."""
    files = list(args.files)
    if args.out is not None and len(files) > 1:
        raise UsageError(f"--out names one file, but {len(files)} files were given")
    return run_files(
        "dataset segment",
        files,
        lambda f: _segment_one(f, args.out, args),
        as_json=args.json,
        done="files segmented",
        single=len(files) == 1,
    )


def _processing_config_of(reader: Any, fallback: ProcessingConfig) -> tuple[ProcessingConfig, str]:
    """The processing config a processed file was made with (its ``armcap.processing``
    record's ``config_toml``), whose noises and smoother the segmentation's weights and
    noise floor take, and what the ``source`` line says of it; ``fallback`` (the
    ``[processing]`` config) where the file has no record or one this version cannot
    read, and the line says why."""
    import tomllib

    from .configs import ConfigError, ProcessingConfig, config_from_mapping
    from .processing import METADATA_PROCESSING

    text = reader.metadata.get(METADATA_PROCESSING, {}).get("config_toml", "")
    if not text:
        return fallback, "the noise model of the [processing] config: the file has no record"
    try:
        data = tomllib.loads(text).get("processing", {})
        return config_from_mapping(ProcessingConfig, data, prefix="processing"), (
            "the noise model the file was processed with"
        )
    except (tomllib.TOMLDecodeError, ConfigError) as exc:
        return fallback, (
            "the noise model of the [processing] config: the file's "
            f"'{METADATA_PROCESSING}' config is unreadable ({exc})"
        )


def _segment_one(path: str, out_path: str | None, args: argparse.Namespace) -> dict[str, Any]:
    """Segment one file, print its segments (unless ``--json``) and return them as the
    JSON row of the command."""
    import dataclasses

    import numpy as np

    from . import __version__
    from .configs import config_to_mapping, dumps_toml, jsonable
    from .datasets import (
        TOPIC_FUSED_JOINTS,
        TOPIC_KINECT_FRAMES,
        TOPIC_TCP,
        DatasetError,
        DatasetReader,
        SegmentRecord,
        write_segments,
    )
    from .datasets._derived_arrays import read_tcp_arrays
    from .datasets._schemas import plus_minus_ms
    from .processing import (
        ProcessingError,
        arm_joint_angles,
        boundary_leap_fractions,
        leap_turn_quat_wxyz,
        segment_motions,
        tcp_axis_points_m,
    )

    full_config = config_from_args(args)
    config = full_config.datasets
    sigma_m = leap = smoother = None
    joint_fit: dict[str, Any] = {}
    with DatasetReader(path) as reader:
        if TOPIC_TCP in reader.info.topics:
            tcp = read_tcp_arrays(reader)  # NaN where not valid
            times = np.empty(0, np.int64) if tcp is None else tcp.times_ns
            positions = np.empty((0, 3)) if tcp is None else tcp.position_m
            quat_wxyz = np.empty((0, 4)) if tcp is None else tcp.quat_wxyz
            source = f"{TOPIC_TCP} (TCP in the body frame)"
            if TOPIC_FUSED_JOINTS in reader.info.topics:
                arm = reader.session.get("arm", "right")
                smoother, noise_model = _processing_config_of(reader, full_config.processing)
                sigma_m, leap, points, points_sigma, shoulder = _fused_at_tcp_times(
                    reader, times, arm, smoother
                )
                source += f", weighted by the Leap flags of /fused/joints ({noise_model})"
                if points is not None:
                    joint_fit = {
                        "extra_positions_m": np.concatenate(
                            [points, tcp_axis_points_m(quat_wxyz)], axis=1
                        ),
                        "extra_sigma_m": np.concatenate(
                            [points_sigma, np.repeat(sigma_m[:, None], 3, axis=1)], axis=1
                        ),
                        "elbow_index": 0,  # ARM_POINT_JOINTS: elbow, wrist, hand
                        "turn_quat_wxyz": leap_turn_quat_wxyz(quat_wxyz, leap),
                    }
                    source += (
                        ", boundaries fitted with its elbow, wrist and hand and the TCP's"
                        " orientation (its turns detected where the Leap saw the hand)"
                    )
                    if config.segment_joint_refinement:
                        try:
                            angles = arm_joint_angles(
                                shoulder,
                                points,
                                points_sigma,
                                positions,
                                quat_wxyz,
                                sigma_m,
                                arm=arm,
                            )
                        except ProcessingError as exc:
                            source += f"; not refined in joint space ({exc})"
                        else:
                            joint_fit["arm_joints"] = angles
                            source += (
                                ", then refined in joint space (the arm model by inverse "
                                f"kinematics: upper arm {100 * angles.upper_arm_m:.1f} cm, "
                                f"forearm {100 * angles.forearm_m:.1f} cm, hand "
                                f"{100 * angles.hand_m:.1f} cm)"
                            )
        elif TOPIC_KINECT_FRAMES in reader.info.topics:
            arm = reader.session.get("arm", "right")
            times, positions, source = _kinect_fallback(reader, arm)
            config = dataclasses.replace(
                config,
                segment_smoothing_s=config.segment_kinect_smoothing_s,
                segment_start_speed_m_s=config.segment_kinect_start_speed_m_s,
                segment_stop_speed_m_s=config.segment_kinect_stop_speed_m_s,
            )
        else:
            raise DatasetError(
                f"{path}: neither '{TOPIC_TCP}' nor '{TOPIC_KINECT_FRAMES}' to segment",
                path=str(path),
            )
        start = reader.info.start_ns or 0
    rejected: list[Any] = []
    bar: list[Any] = []  # one file on a terminal: a bar over its fits (8 s for 10 minutes)

    def fitted(done: int, total: int) -> None:
        from .datasets import Progress

        if not bar:
            bar.append(Progress(total, "candidate motions fitted", sys.stderr, count_failed=False))
        bar[0].advance()

    try:
        found = segment_motions(
            times,
            positions,
            config=config,
            sigma_m=sigma_m,
            smoother=smoother,
            rejected=rejected,
            progress=fitted if len(args.files) == 1 and sys.stderr.isatty() else None,
            **joint_fit,
        )
    finally:
        if bar:
            bar[0].close()
    records = [
        SegmentRecord(
            m.index, m.start_ns, m.end_ns, "", m.peak_speed_m_s, m.start_sigma_s, m.end_sigma_s
        )
        for m in found
    ]
    # what found them (a raw file's Kinect thresholds are in the segment_* values used)
    settings = {k: v for k, v in config_to_mapping(config).items() if k.startswith("segment_")}
    method = {
        "source": source,
        "config_toml": dumps_toml({"datasets": settings}),
        "software_version": f"armcap {__version__}",
    }
    out = write_segments(path, records, out_path, method=method)

    # which sensor saw the hand at each boundary (a processed file's Leap flags)
    fractions = None if leap is None else boundary_leap_fractions(times, leap, found)

    def as_json(m: Any, k: int | None = None) -> dict[str, Any]:
        entry = {**dataclasses.asdict(m), "duration_s": m.duration_s}
        if fractions is not None and k is not None:
            start_f, end_f = fractions[k].tolist()
            entry["start_leap_fraction"], entry["end_leap_fraction"] = start_f, end_f
        return dict(jsonable(entry))

    row = {
        "file": out.path,
        "source": source,
        "segments": [as_json(m, k) for k, m in enumerate(found)],
        "not_kept_below_noise": [as_json(m) for m in rejected],
    }
    if args.json:
        return row
    prior = (
        "" if config.segment_path_prior == "bend" else f"; path prior {config.segment_path_prior}"
    )
    print(f"{path}: segmented from {source}{prior}")
    kinect_only = 0
    for k, m in enumerate(found):
        note = ""
        if fractions is not None:
            ends = [n for n, f in zip(("start", "end"), fractions[k], strict=True) if not f >= 0.5]
            kinect_only += len(ends)
            note = f"; {' and '.join(ends)}: Kinect only" if ends else ""
        at0, at1 = (m.start_ns - start) / 1e9, (m.end_ns - start) / 1e9
        print(
            f"  {m.index:3d}  {at0:9.3f} s{plus_minus_ms(m.start_sigma_s)} .. "
            f"{at1:9.3f} s{plus_minus_ms(m.end_sigma_s)}  ({m.duration_s:.3f} s, "
            f"peak {m.peak_speed_m_s:.3f} m/s, {100 * m.distance_m:.1f} cm{note})"
        )
    if kinect_only:
        print(
            f"  {kinect_only} of {2 * len(found)} boundaries lie where only the Kinect saw the "
            "hand: their timing is less certain (synthetic sessions, seeds 0-383: 2.3 % of "
            "such boundaries beyond 50 ms, 0.03 % of those the Leap saw)"
        )
    refined = sum(m.joint_space for m in found)
    if "arm_joints" in joint_fit and refined < len(found):
        others = len(found) - refined
        print(
            f"  {others} of {len(found)} motions kept the fit to the points: the arm model's "
            f"joint-space reach did not describe {'it' if others == 1 else 'them'} (reduced "
            f"chi-square above [datasets] segment_joint_max_chi2 = "
            f"{config.segment_joint_max_chi2:g}, or a standard error above "
            f"segment_joint_max_sigma_s = {config.segment_joint_max_sigma_s:g} s)"
        )
    if rejected:
        first = rejected[0]
        print(
            f"  not kept: {len(rejected)} motion(s) that moved the TCP less than "
            f"{config.segment_min_distance_sigmas:g} times the noise of their frames, taken "
            "for tracking error ([datasets] segment_min_distance_sigmas), e.g. "
            f"{(first.start_ns - start) / 1e9:.3f} s .. {(first.end_ns - start) / 1e9:.3f} s "
            f"({100 * first.distance_m:.1f} cm)"
        )
    print(f"wrote {len(found)} segments to {out.path}")
    return row


def _summary(info: Any) -> dict[str, Any]:
    return {
        "path": info.path,
        "start_ns": info.start_ns,
        "end_ns": info.end_ns,
        "duration_s": info.duration_s,
        "messages": {name: t.messages for name, t in info.topics.items()},
    }


def _print_written(info: Any, as_json: bool) -> None:
    if as_json:
        print(json.dumps(_summary(info), indent=2))
        return
    print(f"wrote {info.path}: {info.message_count} messages, {info.duration_s:.3f} s")


def run_trim(args: argparse.Namespace) -> int:
    """Trim a file to a window of seconds from its start."""
    from pathlib import Path

    from .datasets import trim

    src = Path(args.file)
    out = args.out or src.with_name(f"{src.stem}.trim{src.suffix or '.mcap'}")
    _print_written(trim(src, out, start_s=args.start, end_s=args.end), args.json)
    return 0


def run_split(args: argparse.Namespace) -> int:
    """One file per segment."""
    from .datasets import dataset_info, split

    outputs = split(args.file, args.out_dir)
    if args.json:
        print(json.dumps([_summary(dataset_info(p)) for p in outputs], indent=2))
        return 0
    for path in outputs:
        info = dataset_info(path)
        print(f"wrote {path}: {info.message_count} messages, {info.duration_s:.3f} s")
    return 0


def run_merge(args: argparse.Namespace) -> int:
    """Merge files of one session."""
    from .datasets import merge

    info = merge(args.files, args.out, force=args.force)
    _print_written(info, args.json)
    conflicts = info.metadata.get("armcap.curation", {}).get("conflicts", "")
    if conflicts and not args.json:
        print(f"  kept the first file's value for: {conflicts}")
    return 0


def run_export(args: argparse.Namespace) -> int:
    """Export every file (exit 2 if any failed)."""
    from .datasets import ALL_TOPICS, dataset_info, export_dataset

    config = config_from_args(args).datasets
    files = list(args.files)

    def one(path: str) -> dict[str, Any]:
        paths = export_dataset(path, args.format, args.out_dir, trc_units=config.export_trc_units)
        # another tool's topics (e.g. JSON notes) have no table: say so rather than drop them
        foreign = [t for t in dataset_info(path).topics if t not in ALL_TOPICS]
        if not args.json:
            for written in paths:
                print(f"wrote {written}")
            if foreign:
                print(f"  not exported: {', '.join(foreign)} (not armcap topics)")
        return {
            "file": path,
            "format": args.format,
            "written": [str(p) for p in paths],
            "not_exported": foreign,
        }

    return run_files(
        "dataset export",
        files,
        one,
        as_json=args.json,
        done="files exported",
        single=len(files) == 1,
    )


def _sessions(catalog: Any, args: argparse.Namespace) -> list[Any]:
    rows: list[Any] = catalog.sessions(
        subject=args.subject,
        task=args.task,
        date=args.date,
        min_duration_s=args.min_duration,
        max_duration_s=args.max_duration,
        quality=args.quality,
        processed=True if args.processed else False if args.raw else None,
        segmented=True if args.segmented else None,
    )
    return rows


def _print_table(header: tuple[str, ...], table: list[tuple[str, ...]]) -> None:
    widths = [max(len(x) for x in col) for col in zip(header, *table, strict=False)]
    for line in (header, *table):
        print("  ".join(c.ljust(w) for c, w in zip(line, widths, strict=True)).rstrip())


def _print_sessions(rows: list[Any], ioc: dict[str, int]) -> None:
    header = ("session", "subject", "task", "date", "duration", "segments", "calib", "quality",
              "ioc", "status")  # fmt: skip
    _print_table(
        header,
        [
            (
                r.path,
                r.subject or "-",
                r.task or "-",
                r.date[:10] or "-",
                f"{r.duration_s:.1f} s",
                str(r.segments),
                "yes" if r.has_calibration else "no",
                r.quality,
                str(ioc.get(r.path, 0)),
                r.status,
            )
            for r in rows
        ],
    )


def _update(catalog: Any, args: argparse.Namespace) -> dict[str, int]:
    import sys

    tty = sys.stderr.isatty()
    progress = sys.stderr if tty and not (args.no_progress or args.json) else None
    counts: dict[str, int] = catalog.update(rebuild=args.rebuild, progress=progress)
    return counts


def _counts_line(path: Any, counts: dict[str, int]) -> str:
    return (
        f"{path}: {counts['added']} added, {counts['updated']} updated, "
        f"{counts['removed']} removed, {counts['unchanged']} unchanged"
    )


def run_index(args: argparse.Namespace) -> int:
    """Build or update the catalog of a dataset root."""
    from .datasets import Catalog

    with Catalog(args.root) as catalog:
        counts = _update(catalog, args)
        rows = catalog.sessions()
        n_segments = len(catalog.segments())
    flagged = [r for r in rows if r.quality != "ok"]
    if args.json:
        summary = {
            "catalog": str(catalog.path),
            "update": counts,
            "sessions": len(rows),
            "segments": n_segments,
            "with_findings": [
                {"path": r.path, "quality": r.quality, "errors": r.errors, "warnings": r.warnings}
                for r in flagged
            ],
        }
        print(json.dumps(summary, indent=2))
        return 0
    print(_counts_line(catalog.path, counts))
    print(f"  {len(rows)} sessions, {n_segments} segments, {len(flagged)} with findings")
    for r in flagged:
        print(f"  {r.path}: {r.quality} ({r.errors} errors, {r.warnings} warnings)")
    return 0


def run_ls(args: argparse.Namespace) -> int:
    """List the catalogued sessions or segments (read-only)."""
    import sys

    from .datasets import Catalog

    with Catalog(args.root, readonly=True) as catalog:
        stale = catalog.stale()
        del stale["unchanged"]
        rows = _sessions(catalog, args)
        ioc = catalog.ioc_counts()
        paths = {r.path for r in rows}
        segments = [g for g in catalog.segments() if g.session in paths] if args.segments else []
        fits: dict[tuple[str, int], list[str]] = {}
        for res in catalog.ioc_results() if args.segments else []:
            fits.setdefault((res.session, res.seg_index), []).append(f"{res.model}:{res.status}")
    n_stale = sum(len(v) for v in stale.values())
    if n_stale:
        what = ", ".join(f"{len(v)} {k}" for k, v in stale.items() if v)
        print(
            f"note: {n_stale} files changed since the last index ({what}); run "
            f"'armcap dataset index {args.root}' to include them",
            file=sys.stderr,
        )
    if args.json:
        if args.segments:
            out: Any = [
                {**g.to_json_dict(), "ioc": fits.get((g.session, g.seg_index), [])}
                for g in segments
            ]
        else:
            out = [{**r.to_json_dict(), "ioc_results": ioc.get(r.path, 0)} for r in rows]
        print(json.dumps({"catalog": str(catalog.path), "stale": stale, "rows": out}, indent=2))
        return 0
    if not args.segments:
        _print_sessions(rows, ioc)
        return 0
    start = {r.path: r.start_ns for r in rows}

    def ms(sigma_s: float | None) -> str:
        return "-" if sigma_s is None else f"{1e3 * sigma_s:.0f}"

    _print_table(
        ("session", "segment", "start", "duration", "± start/end", "peak speed", "label", "ioc"),
        [
            (
                g.session,
                str(g.seg_index),
                f"{(g.start_ns - (start[g.session] or 0)) / 1e9:.3f} s",
                f"{g.duration_s:.3f} s",
                "-"
                if g.start_sigma_s is None and g.end_sigma_s is None
                else f"{ms(g.start_sigma_s)}/{ms(g.end_sigma_s)} ms",
                "-" if g.peak_speed_m_s is None else f"{g.peak_speed_m_s:.2f} m/s",
                g.label or "-",
                ",".join(fits.get((g.session, g.seg_index), [])) or "-",
            )
            for g in segments
        ],
    )
    return 0


def run_catalog(args: argparse.Namespace) -> int:
    """Update and list the catalog of a dataset root (``index``, then ``ls``)."""
    from .datasets import Catalog

    with Catalog(args.root) as catalog:
        counts = _update(catalog, args)
        rows = _sessions(catalog, args)
        ioc = catalog.ioc_counts()
    if args.json:
        sessions = [{**r.to_json_dict(), "ioc_results": ioc.get(r.path, 0)} for r in rows]
        print(
            json.dumps(
                {"catalog": str(catalog.path), "update": counts, "sessions": sessions}, indent=2
            )
        )
        return 0
    print(_counts_line(catalog.path, counts))
    _print_sessions(rows, ioc)
    return 0
