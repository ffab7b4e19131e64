"""``armcap capture``: record Kinect and/or Leap sources into a raw session MCAP file."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import signal
import sys
import time
import warnings
from pathlib import Path
from typing import Any

from ._cli import add_common_args, config_from_args, positive_float
from .configs import ArmcapConfig, ArmcapError, write_config

__all__ = ["register"]

_HELP_SRC = (
    "a recording file (format detected from its content), 'synthetic' (the synthetic "
    "world of the [synthetic] config)"
)


def register(sub: Any) -> None:
    """Add the ``capture`` subcommand."""
    parser: argparse.ArgumentParser = sub.add_parser(
        "capture",
        help="record sensor sources into a raw session .mcap",
        description="Record a Kinect and/or a Leap source into a raw session MCAP file "
        "(every frame as received, zstd chunks flushed about once a second). Ctrl-C "
        "finishes the file cleanly; a killed recorder's file is fixed by "
        "'armcap dataset recover'.",
    )
    parser.add_argument("--kinect", metavar="SRC", help=f"Kinect source: {_HELP_SRC}")
    parser.add_argument(
        "--leap", metavar="SRC", help=f"Leap source: {_HELP_SRC}, or a ws:// service address"
    )
    parser.add_argument(
        "--leap-allow-remote",
        action="store_true",
        help="allow a ws:// address that is not loopback (a bridge you set up; the Leap "
        "service itself only listens on 127.0.0.1)",
    )
    parser.add_argument("--out", required=True, metavar="FILE", help="output .mcap file")
    parser.add_argument("--duration", type=positive_float, metavar="S", help="stop after S seconds")
    parser.add_argument(
        "--realtime",
        action="store_true",
        help="replay file sources at their recorded pace (default: as fast as possible)",
    )
    parser.add_argument("--subject", default="", metavar="ID", help="subject id (metadata)")
    parser.add_argument("--task", default="", metavar="NAME", help="task name (metadata)")
    parser.add_argument("--arm", choices=("right", "left"), default="right")
    parser.add_argument(
        "--calibration",
        metavar="TOML",
        help="calibration TOML to store with the session (attached, and its leap2kinect on "
        "/calibration): process then finds it there",
    )
    parser.add_argument(
        "--process",
        action="store_true",
        help="also write the fused and derived topics while recording (causal filter; "
        "a Leap source needs --calibration)",
    )
    parser.add_argument(
        "--clock-offset-ns",
        type=int,
        default=None,
        metavar="N",
        help="with --process: Leap device time + N = Kinect device time",
    )
    parser.add_argument(
        "--view",
        choices=("spawn", "serve", "save"),
        nargs="?",
        const="spawn",
        default=None,
        help="show the recording live in Rerun (default spawn; 'save' writes OUT.rrd; "
        "'serve' is the web viewer on [view] bind, 127.0.0.1)",
    )
    parser.add_argument("--quiet", action="store_true", help="no status line")
    parser.add_argument(
        "--json", action="store_true", help="print the summary as JSON (implies --quiet)"
    )
    add_common_args(parser)
    parser.set_defaults(handler=run)


class _SyntheticCache:
    """One synthetic session shared by --kinect synthetic and --leap synthetic."""

    def __init__(self, config: ArmcapConfig) -> None:
        self._config = config
        self._session: Any = None

    def get(self) -> Any:
        if self._session is None:
            from .capture import generate_session

            self._session = generate_session(self._config.synthetic)
        return self._session


def _open(
    spec: str,
    device: str,
    config: ArmcapConfig,
    synthetic: _SyntheticCache,
    *,
    allow_remote: bool = False,
) -> Any:
    if spec == "synthetic":
        session = synthetic.get()
        return session.kinect_source() if device == "kinect" else session.leap_source()
    if spec.startswith(("ws://", "wss://")):
        if device != "leap":
            raise ArmcapError(f"--{device} {spec}: only the Leap has a live WebSocket source")
        from .capture import LeapWebSocketSource

        c = config.capture
        return LeapWebSocketSource(
            spec,
            reconnect_initial_s=c.reconnect_initial_s,
            reconnect_max_s=c.reconnect_max_s,
            queue_size=c.leap_queue_size,
            allow_remote=allow_remote,
        )
    path = Path(spec)
    if not path.is_file():
        raise ArmcapError(f"--{device} {spec}: no such file (and not 'synthetic' or ws://)")
    from .capture import open_source

    return open_source(path, device=device, config=config.capture)


def _metadata(args: argparse.Namespace, config: ArmcapConfig) -> dict[str, str]:
    from .capture import KINECT_JOINT_NAMES
    from .datasets import session_metadata

    return session_metadata(
        subject=args.subject,
        task=args.task,
        arm=args.arm,
        joint_names=KINECT_JOINT_NAMES,
        config_toml=write_config(config),
    )


def _frame_hook(
    args: argparse.Namespace, config: ArmcapConfig, *, online: bool
) -> tuple[Any, Any, Any]:
    """The per-frame hook of ``--process`` (when ``online``) and ``--view``, its closer,
    and the online processor (None without one).

    Online processing needs frames in time order; a fast replay of files runs each source
    on its own thread at full speed, so there ``--process`` runs the offline pipeline on
    the finished file instead (see :func:`_process_after`).
    """
    processor = viewer = None
    reference = config.processing.arm_angle_reference
    leap2kinect = None
    if args.calibration and (args.process or args.view):
        from .calibration import read_leap2kinect

        leap2kinect = read_leap2kinect(args.calibration)
    if args.process and leap2kinect is None and args.leap:
        raise ArmcapError(
            "--process with a Leap source needs --calibration (run 'armcap calibrate' "
            "first), or record without --process and run 'armcap process' later"
        )
    if online:
        from .processing import OnlineProcessor

        processor = OnlineProcessor(
            dataclasses.replace(config.processing, arm=args.arm),
            leap2kinect=leap2kinect,
            clock_offset_ns=args.clock_offset_ns,
        )
    if args.view:
        from .datasets import LiveViewer

        save_path = Path(args.out).with_suffix(".rrd") if args.view == "save" else None
        viewer = LiveViewer(
            mode=args.view,
            config=config.view,
            save_path=save_path,
            arm=args.arm,
            leap2kinect=leap2kinect,
        )
    if processor is None and viewer is None:
        return None, lambda: None, None

    def hook(frame: Any, log_ns: int) -> list[tuple[str, Any, int]] | None:
        if viewer is not None:
            viewer.log_frame(frame)
        if processor is None:
            return None
        out = processor.process(frame)
        if out is None:
            return None
        from .processing._online_messages import online_messages

        fused = leap2kinect if args.leap else None  # the leap frame where the Leap is fused
        return online_messages(out, arm_angle_reference=reference, leap2kinect=fused)

    def close() -> None:
        if viewer is not None:
            viewer.close()

    return hook, close, processor


#: Leap - Kinect pairs of points before the status line shows their offset, and before a
#: warning about it (a few seconds of the hand in both sensors).
_OFFSET_SHOWN_PAIRS = 100
_OFFSET_WARNED_PAIRS = 1000


class _OffsetCheck:
    """The online processor's Leap - Kinect offset for the status line, and one warning
    when it is above ``processing.max_leap_kinect_offset_m``."""

    def __init__(self, processor: Any, limit_m: float, out: str) -> None:
        self.processor, self.limit_m, self.out, self.warned = processor, limit_m, out, False

    def text(self) -> str:
        """``  Leap-Kinect X cm`` (`` (!)`` above the limit) once there are enough pairs, else
        empty; the warning, once."""
        proc = self.processor
        if proc is None or proc.n_offset_pairs < _OFFSET_SHOWN_PAIRS:
            return ""
        offset_m = proc.leap_kinect_offset_m
        over = offset_m > self.limit_m
        if over and not self.warned and proc.n_offset_pairs >= _OFFSET_WARNED_PAIRS:
            from .processing import CalibrationMismatchWarning

            self.warned = True
            if sys.stderr.isatty():
                print(file=sys.stderr)  # off the status line
            warnings.warn(
                f"{self.out}: the Leap's hand lies {100 * offset_m:.1f} cm from the Kinect's "
                f"(median of the last samples; processing.max_leap_kinect_offset_m = "
                f"{self.limit_m:g} m): the calibration probably does not fit this setup "
                "(were the sensors moved? stop and calibrate again)",
                CalibrationMismatchWarning,
                stacklevel=2,
            )
        return f"  Leap-Kinect {100 * offset_m:.1f} cm{' (!)' if over else ''}"


def run(args: argparse.Namespace) -> int:
    """Record; print a status line while recording and a summary at the end."""
    from .capture import format_status, format_summary, record_session

    if not args.kinect and not args.leap:
        raise ArmcapError("give at least one source: --kinect SRC and/or --leap SRC")
    if args.json:
        args.quiet = True  # stdout is the JSON document alone
    config = config_from_args(args)
    calibration = leap2kinect = None
    if args.calibration:
        from .calibration import read_leap2kinect

        try:
            calibration = Path(args.calibration).read_text(encoding="utf-8")
        except OSError as exc:
            raise ArmcapError(f"--calibration {args.calibration}: {exc}") from None
        leap2kinect = read_leap2kinect(args.calibration)  # a bad file fails before recording
    synthetic = _SyntheticCache(config)
    sources = []
    try:
        if args.kinect:
            sources.append(_open(args.kinect, "kinect", config, synthetic))
        if args.leap:
            sources.append(
                _open(args.leap, "leap", config, synthetic, allow_remote=args.leap_allow_remote)
            )

        tty = sys.stderr.isatty()
        last_print = [0.0]

        def show(status: Any) -> None:
            extra = offset.text()  # and the warning, also when quiet
            if args.quiet:
                return
            now = time.monotonic()
            if tty:
                print("\r" + format_status(status) + extra, end="", file=sys.stderr, flush=True)
            elif now - last_print[0] >= 5.0:
                print(format_status(status) + extra, file=sys.stderr, flush=True)
                last_print[0] = now

        # SIGTERM finishes the file like Ctrl-C.
        def on_term(signum: int, frame: Any) -> None:
            raise KeyboardInterrupt

        live = all(str(getattr(src, "name", "")).startswith(("ws://", "wss://")) for src in sources)
        online = args.process and (args.realtime or live)
        hook, close_hook, processor = _frame_hook(args, config, online=online)
        offset = _OffsetCheck(processor, config.processing.max_leap_kinect_offset_m, args.out)
        old = signal.signal(signal.SIGTERM, on_term)
        try:
            summary = record_session(
                sources,
                args.out,
                duration_s=args.duration,
                realtime=args.realtime,
                metadata=_metadata(args, config),
                config=config.capture,
                calibration_toml=calibration,
                status_callback=show,
                on_frame=hook,
                leap2kinect=leap2kinect,
            )
        finally:
            signal.signal(signal.SIGTERM, old)
            close_hook()
        if tty and not args.quiet:
            print(file=sys.stderr)
    finally:
        for src in sources:
            close = getattr(src, "close", None)
            if close is not None:
                with contextlib.suppress(Exception):
                    close()
    if not args.json:
        print(format_summary(summary))
    # A sensor that gave nothing (a Leap service that never answered, an empty file) is a
    # failed recording of it, even though the file of the others is complete and valid.
    silent = [s for s in summary.sensors if s.frames == 0 and not s.error]
    for s in silent:
        why = s.link or "the source delivered none"
        print(f"armcap capture: error: {s.device} ({s.name}): no frames recorded ({why})",
              file=sys.stderr)  # fmt: skip
    fused_frames = None
    if args.process and not online and not summary.errors and not silent:
        fused_frames = _process_after(args, config)
    if args.json:
        print(json.dumps({**summary.to_json(), "offline_fused_frames": fused_frames}, indent=2))
    return 2 if summary.errors or silent else 0


def _process_after(args: argparse.Namespace, config: ArmcapConfig) -> int:
    """``--process`` of a fast replay: the offline pipeline on the finished file, in place;
    returns the number of fused frames written."""
    import os

    from .processing import process_file

    leap2kinect = None
    if args.calibration:
        from .calibration import read_leap2kinect

        leap2kinect = read_leap2kinect(args.calibration)
    out = Path(args.out)
    tmp = out.with_name(f".{out.name}.processing")
    try:
        result = process_file(
            out,
            tmp,
            leap2kinect=leap2kinect,
            clock_offset_ns=args.clock_offset_ns,
            config=dataclasses.replace(config.processing, arm=args.arm),
            kinect_only=not args.leap,
        )
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)
    if not args.json:
        print(
            f"processed {out} offline (a fast replay is not in time order across sensors): "
            f"{result.time_ns.size} fused frames added"
        )
    return int(result.time_ns.size)
