"""``armcap view``: a session, dataset or IOC fit in Rerun (saved, spawned or served)."""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from ._cli import add_common_args, config_from_args
from .configs import ConfigError


def register(sub: Any) -> None:
    """Add the ``view`` subcommand."""
    parser: argparse.ArgumentParser = sub.add_parser(
        "view",
        help="show sessions, datasets and IOC fits in Rerun",
        description="Show armcap files in Rerun: .mcap sessions or datasets (skeletons, "
        "sensors, frames, time series, segments) and .npz IOC fits (model against "
        "reference). Without --spawn or --serve the view is saved as an .rrd file next "
        "to the first input.",
    )
    add_common_args(parser)
    parser.add_argument(
        "files",
        nargs="+",
        metavar="FILE",
        help="one .mcap session/dataset, any .npz IOC fits, and model trajectory .csv files "
        "(armcap ioc generate) shown against --reference",
    )
    sink = parser.add_mutually_exclusive_group()
    sink.add_argument("--save", metavar="OUT.rrd", help="write the view to this .rrd file")
    sink.add_argument(
        "--spawn", action="store_true", help="open the native Rerun viewer (needs a display)"
    )
    sink.add_argument(
        "--serve",
        action="store_true",
        help="serve the web viewer (on 127.0.0.1 unless --bind says otherwise); Ctrl-C stops",
    )
    parser.add_argument(
        "--bind",
        default=None,
        metavar="ADDR",
        help="address --serve listens on (default: [view] bind, 127.0.0.1); a non-loopback "
        "address is only used when given here",
    )
    parser.add_argument(
        "--calibration",
        default=None,
        metavar="FILE",
        help="leap2kinect for files without /calibration: a calibration .toml (armcap "
        "calibrate) or a .json with a 'leap2kinect' entry (e.g. a synthetic truth.json)",
    )
    parser.add_argument(
        "--reference",
        default=None,
        metavar="REF.csv",
        help="reference trajectory CSV the model .csv files are shown against",
    )
    parser.set_defaults(handler=run)


def _leap2kinect(path: str | None) -> npt.NDArray[np.float64] | None:
    if path is None:
        return None
    p = Path(path)
    if p.suffix.lower() == ".json":
        try:
            data = json.loads(p.read_text(encoding="utf-8"))
            value = np.asarray(data["leap2kinect"], dtype=np.float64)
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise ConfigError(f"{p}: no usable 'leap2kinect' entry ({exc})") from exc
        if value.shape != (4, 4):
            raise ConfigError(f"{p}: 'leap2kinect' must be 4x4, got shape {value.shape}")
        return value
    from .calibration import read_calibration

    return np.asarray(read_calibration(p).leap2kinect, dtype=np.float64)


def _has_display() -> bool:
    if sys.platform != "linux":
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def run(args: argparse.Namespace) -> int:
    """Handler of ``armcap view``."""
    from .datasets._view import (
        check_bind,
        log_view,
        new_recording,
        recording_id_of,
        save_view,
        serve_rrd,
        stop_server,
    )
    from .datasets._view_errors import ViewError

    config = config_from_args(args).view
    files = [Path(f) for f in args.files]
    for f in files:
        if not f.is_file():
            raise ViewError(f"{f}: no such file", path=str(f))
    leap2kinect = _leap2kinect(args.calibration)
    if args.reference is not None and not Path(args.reference).is_file():
        raise ViewError(f"{args.reference}: no such file", path=str(args.reference))
    extra = {"leap2kinect": leap2kinect, "reference": args.reference}

    if args.spawn:
        if not _has_display():
            raise ViewError(
                "--spawn needs a display (none here: DISPLAY and WAYLAND_DISPLAY are unset); "
                "use --save FILE.rrd and open it elsewhere, or --serve"
            )
        rec = new_recording(files[0].stem, recording_id=recording_id_of(files))
        contents = log_view(rec, files, config=config, **extra)
        rec.spawn(default_blueprint=contents.blueprint())
        rec.flush()
        rec.disconnect()
        print(f"armcap view: sent {', '.join(map(str, files))} to the Rerun viewer")
        return 0

    if args.serve:
        bind = check_bind(config.bind, args.bind)
        with tempfile.TemporaryDirectory(prefix="armcap-view-") as tmp:
            rrd, _ = save_view(files, Path(tmp) / f"{files[0].stem}.rrd", config=config, **extra)
            server = serve_rrd(rrd, bind=bind, grpc_port=config.grpc_port, web_port=config.web_port)
            print(
                f"armcap view: serving on http://{bind}:{config.web_port} "
                f"(native viewer: rerun --connect rerun+http://{bind}:{config.grpc_port}/proxy); "
                "Ctrl-C stops",
                flush=True,
            )

            # SIGTERM stops the server like Ctrl-C: it runs in a session of its own, so
            # ending only this process left it serving (at 100 % of a core) for good
            def on_term(signum: int, frame: Any) -> None:
                raise KeyboardInterrupt

            old = signal.signal(signal.SIGTERM, on_term)
            try:
                code = server.wait()
            except KeyboardInterrupt:
                return 0
            finally:
                signal.signal(signal.SIGTERM, old)
                stop_server(server)
        if code != 0:
            raise ViewError(
                f"the rerun viewer server exited with code {code} (ports "
                f"{config.grpc_port}/{config.web_port} in use? set [view] grpc_port/web_port)"
            )
        return 0

    out = Path(args.save) if args.save else files[0].with_suffix(".rrd")
    out, contents = save_view(files, out, config=config, **extra)
    shown = []
    if contents.has_world:
        shown.append("session")
    if contents.ioc_roots:
        shown.append(f"{len(contents.ioc_roots)} IOC fit(s)")
    print(f"armcap view: wrote {out} ({', '.join(shown)}, {len(contents.series)} series)")
    print(f"  open it with: rerun {out}   (the viewer of rerun-sdk, same version)")
    return 0
