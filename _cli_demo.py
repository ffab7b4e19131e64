"""``armcap demo``: a synthetic session through every stage, compared with its ground truth.

The demo generates a synthetic session (deterministic from the seed), writes it in the
real file formats and reads those back through the readers a real recording goes
through, calibrates leap2kinect from rendered checkerboard views, records the raw
session to MCAP, estimates the clock offset from the skeletons, processes the session
into a dataset, segments it into reaches, fits IOC weights to a model motion, and
writes Rerun views. Every step prints one line with its check against the truth; the
summary (``summary.json``) lists every output file.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ._cli import UsageError, add_common_args, config_from_args, non_negative_int, positive_float
from .configs import ArmcapConfig, ArmcapError


class DemoStepError(ArmcapError, RuntimeError):
    """A stage of the demo failed; the message names the stage and the command."""


#: The IOC step fits this weight of a YuMi motion generated with the thesis's final weights.
_IOC_WEIGHTS = "time=1,energy=0.02,geodesic=0.97,hand_acceleration=0.52"
_IOC_START = "0.35,-0.20,0.25,0,1,0,0"  # TCP z pointing down at the start
_IOC_END = "0.30,-0.45,0.35"


def register(sub: Any) -> None:
    """Add the ``demo`` subcommand."""
    parser: argparse.ArgumentParser = sub.add_parser(
        "demo",
        help="run every stage on a synthetic session and print a summary",
        description="Generate a synthetic session with ground truth, write it in the real "
        "recording formats, and run every stage on it, checking each against the truth.",
    )
    add_common_args(parser)
    parser.add_argument(
        "--out", default="demo-out", metavar="DIR", help="output folder (default: %(default)s)"
    )
    parser.add_argument(
        "--duration",
        type=positive_float,
        default=None,
        metavar="S",
        help="session length in seconds (default: the config's, 30 s)",
    )
    parser.add_argument(
        "--seed", type=non_negative_int, default=None, help="random seed (default: the config's)"
    )
    parser.add_argument("--no-ioc", action="store_true", help="skip the IOC fit (the slowest step)")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    parser.set_defaults(handler=run)


def _run_cli(argv: list[str]) -> str:
    """Run an armcap command in-process and return its standard output.

    Raises
    ------
    DemoStepError
        When it exits non-zero; the message carries the command's own error (its last
        line on stderr, or the ``message`` of its JSON output).
    """
    from ._cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    if code != 0:
        reason = err.getvalue().strip().splitlines()[-1:] or [""]
        with contextlib.suppress(ValueError, AttributeError):
            reason = [json.loads(out.getvalue())["message"]]
        raise DemoStepError(f"'armcap {' '.join(argv[:2])}' exited with {code}: {reason[0]}")
    return out.getvalue()


class _Demo:
    """The demo's steps; each returns a dict for the summary with a one-line ``summary``."""

    def __init__(self, config: ArmcapConfig, out: Path) -> None:
        self.config = config
        self.out = out
        self.session: Any = None
        self.files: dict[str, str] = {}

    # -- capture ---------------------------------------------------------------------

    def generate(self) -> dict[str, Any]:
        from .capture import generate_session

        s = self.session = generate_session(self.config.synthetic)
        n_reach = int(s.truth.segments_s.shape[0])
        return {
            "kinect_frames": len(s.kinect),
            "leap_frames": len(s.leap),
            "reaches": n_reach,
            "summary": f"{len(s.kinect)} Kinect frames, {len(s.leap)} Leap frames, "
            f"{n_reach} reaches",
        }

    def save(self) -> dict[str, Any]:
        paths = self.session.save(self.out / "synthetic")
        self.files.update({f"synthetic_{k}": str(v) for k, v in paths.items()})
        return {
            "files": {k: str(v) for k, v in paths.items()},
            "summary": f"KinectReader CSV + leapjs-playback JSON in {self.out / 'synthetic'}",
        }

    def read_back(self) -> dict[str, Any]:
        from .capture import open_source

        s = self.session
        with open_source(self.files["synthetic_kinect"]) as reader:
            kinect = list(reader.frames())
        with open_source(self.files["synthetic_leap"]) as reader:
            leap = list(reader.frames())
        truth = s.truth.kinect_truth()["joints_m"]
        measured = np.stack([f.bodies[0].positions_m for f in kinect])
        rms_mm = float(np.sqrt(np.nanmean(np.sum((measured - truth) ** 2, axis=-1))) * 1000)
        ok = len(kinect) == len(s.kinect) and len(leap) == len(s.leap)
        return {
            "kinect_frames": len(kinect),
            "leap_frames": len(leap),
            "kinect_rms_error_mm": round(rms_mm, 2),
            "matches_stream": ok,
            "summary": f"{len(kinect)} + {len(leap)} frames read back "
            f"({'all' if ok else 'NOT all'}); Kinect joints {rms_mm:.1f} mm RMS from the truth",
        }

    # -- calibration -----------------------------------------------------------------

    def calibrate(self) -> dict[str, Any]:
        from .calibration import (
            CameraIntrinsics,
            calibrate_extrinsics,
            rotation_angle_deg,
            write_calibration,
        )
        from .capture import kinect_ir_camera, leap_camera

        s = self.session
        views = s.board_views(noise_std=2.0, blur_sigma_px=0.7)
        image_dir = self.out / "boards"
        s.save_board_views(image_dir)
        board = s.config.board

        result = calibrate_extrinsics(
            [v.kinect_image for v in views],
            [v.leap_image for v in views],
            (board.cols, board.rows),
            board.square_m,
            # the synthetic cameras' true intrinsics, as a prior intrinsics calibration gives
            CameraIntrinsics.from_camera(kinect_ir_camera()),
            CameraIntrinsics.from_camera(leap_camera()),
            kinect_names=[f"kinect/view_{i:02d}" for i in range(len(views))],
            leap_names=[f"leap/view_{i:02d}" for i in range(len(views))],
            config=self.config.calibration,
        )
        path = self.out / "calibration.toml"
        write_calibration(result, path)
        self.files["calibration"] = str(path)
        self.leap2kinect = result.leap2kinect
        truth = s.truth.leap2kinect
        err_mm = float(np.linalg.norm(result.leap2kinect[:3, 3] - truth[:3, 3]) * 1000)
        err_deg = float(rotation_angle_deg(result.leap2kinect[:3, :3] @ truth[:3, :3].T))
        return {
            "file": str(path),
            "views_used": len(result.views_used),
            "spread_mm": round(result.spread_mm, 3),
            "spread_deg": round(result.spread_deg, 4),
            "error_vs_truth_mm": round(err_mm, 3),
            "error_vs_truth_deg": round(err_deg, 4),
            "summary": f"leap2kinect from {len(result.views_used)} checkerboard views: "
            f"{err_mm:.2f} mm / {err_deg:.3f} deg from the truth",
        }

    def record(self) -> dict[str, Any]:
        from .capture import KINECT_JOINT_NAMES, record_session
        from .configs import write_config
        from .datasets import dataset_info, session_metadata

        s = self.session
        raw = self.out / "raw.mcap"
        metadata = session_metadata(
            subject="synthetic",
            task="point-to-point reaches",
            arm="right",
            joint_names=KINECT_JOINT_NAMES,
            config_toml=write_config(self.config),
            extra={"synthetic_seed": str(self.config.synthetic.seed)},
        )
        record_session(
            [s.kinect_source(), s.leap_source()],
            raw,
            metadata=metadata,
            config=self.config.capture,
            calibration_toml=Path(self.files["calibration"]).read_text(encoding="utf-8"),
        )
        info = dataset_info(raw)
        counts = {name: t.messages for name, t in info.topics.items()}
        self.files["raw"] = str(raw)
        ok = counts.get("/kinect/frames") == len(s.kinect) and counts.get("/leap/frames") == len(
            s.leap
        )
        return {
            "file": str(raw),
            "messages": counts,
            "bytes": raw.stat().st_size,
            "all_frames_recorded": ok,
            "summary": f"{raw} ({raw.stat().st_size / 1e6:.1f} MB), "
            f"{'every' if ok else 'NOT every'} frame recorded",
        }

    def clock(self) -> dict[str, Any]:
        from .calibration import CalibrationError, calibrate_skeleton_file

        s = self.session
        try:
            result = calibrate_skeleton_file(self.files["raw"], config=self.config.calibration)
        except CalibrationError as exc:
            # e.g. a session too short to correlate: processing then estimates the lag itself
            self.clock_offset_ns = None
            reason = str(exc).split(": ", 2)[-1]
            return {"clock_offset_ns": None, "reason": reason,
                    "summary": f"no skeleton clock estimate ({reason}); processing estimates "
                    "the Leap's lag from the hand"}  # fmt: skip
        first_leap = int(s.leap.device_time_ns[0])
        # processing wants the offset at the Leap's first frame
        self.clock_offset_ns = int(result.clock.kinect_ns_from_leap_ns(first_leap)) - first_leap
        t0 = float(s.truth.true_s_from_leap_device_ns(np.array([first_leap]))[0])
        true_offset = int(round(t0 * 1e9)) + s.truth.kinect_clock_offset_ns - first_leap
        err_ms = (self.clock_offset_ns - true_offset) / 1e6
        trans_mm = float(
            np.linalg.norm(result.leap2kinect[:3, 3] - s.truth.leap2kinect[:3, 3]) * 1000
        )
        return {
            "clock_offset_ns": self.clock_offset_ns,
            "clock_error_vs_truth_ms": round(err_ms, 3),
            "skeleton_leap2kinect_error_mm": round(trans_mm, 2),
            "summary": f"clock offset from the skeletons {err_ms:+.2f} ms from the truth; "
            f"skeleton-only leap2kinect {trans_mm:.1f} mm off",
        }

    # -- processing and datasets -----------------------------------------------------

    def process(self) -> dict[str, Any]:
        from .processing import process_file

        s = self.session
        dataset = self.out / "dataset.mcap"
        result = process_file(
            self.files["raw"],
            dataset,
            leap2kinect=self.leap2kinect,
            clock_offset_ns=self.clock_offset_ns,
            config=self.config.processing,
            calibration_toml=Path(self.files["calibration"]).read_text(encoding="utf-8"),
        )
        self.files["dataset"] = str(dataset)
        self.dataset_time_ns = result.time_ns
        truth = s.truth.kinect_truth()
        err = np.linalg.norm(result.tcp2body[:, :3, 3] - truth["tcp2body"][:, :3, 3], axis=1)
        psi = (result.arm_angle_rad - truth["arm_angle_rad"] + np.pi) % (2 * np.pi) - np.pi
        tcp_mm = float(np.sqrt(np.nanmean(err**2)) * 1000)
        psi_deg = float(np.degrees(np.sqrt(np.nanmean(psi**2))))
        return {
            "file": str(dataset),
            "frames": int(result.time_ns.size),
            "tcp_rmse_mm": round(tcp_mm, 2),
            "arm_angle_rmse_deg": round(psi_deg, 2),
            "summary": f"{dataset}: TCP {tcp_mm:.1f} mm RMS, arm angle {psi_deg:.2f} deg RMS "
            "from the truth",
        }

    def segment(self) -> dict[str, Any]:
        s = self.session
        stdout = _run_cli(["dataset", "segment", self.files["dataset"], "--json"])
        found = json.loads(stdout)["segments"]
        # the dataset's time base is the Kinect frames' (device clock mapped to the host):
        # carry the true boundaries onto it through the Kinect frames' true times
        true_ns = np.interp(
            s.truth.segments_s, s.truth.kinect_t_s, self.dataset_time_ns.astype(float)
        )
        starts = np.array([seg["start_ns"] for seg in found], dtype=np.int64)
        ends = np.array([seg["end_ns"] for seg in found], dtype=np.int64)
        errors_ms: list[float] = []
        matched = 0
        for start, end in true_ns:
            if starts.size == 0:
                break
            k = int(np.argmin(np.abs(starts - start)))
            e = max(abs(starts[k] - start), abs(ends[k] - end)) / 1e6
            if e < 500:
                matched += 1
                errors_ms.append(float(e))
        worst = max(errors_ms) if errors_ms else float("nan")
        return {
            "segments": len(found),
            "true_segments": int(true_ns.shape[0]),
            "matched": matched,
            "worst_boundary_error_ms": round(worst, 1),
            "summary": f"{len(found)} reaches found ({matched} of {true_ns.shape[0]} true ones "
            f"matched, worst boundary {worst:.0f} ms)",
        }

    # -- IOC and views ---------------------------------------------------------------

    def ioc(self) -> dict[str, Any]:
        reference = self.out / "ioc_reference.csv"
        _run_cli(
            ["ioc", "generate", "--model", "yumi", "--weights", _IOC_WEIGHTS,
             "--start", _IOC_START, "--end", _IOC_END, "--out", str(reference)]
        )  # fmt: skip
        fit_path = self.out / "ioc_fit.json"
        stdout = _run_cli(
            ["ioc", "fit", str(reference), "--model", "yumi", "--free", "hand_acceleration",
             "--method", "bobyqa",
             "--weights", "time=1,energy=0.02,geodesic=0.97,hand_acceleration=1.0",
             "--out", str(fit_path), "--json"]
        )  # fmt: skip
        fit = json.loads(stdout)
        self.files.update({"ioc_reference": str(reference), "ioc_fit": str(fit_path)})
        weights = fit.get("weights", {})
        alpha = float(weights.get("hand_acceleration", float("nan")))
        # the model's motion with the fitted weights, viewed over the reference
        model = self.out / "ioc_model.csv"
        fitted = ",".join(f"{k}={float(v):.6g}" for k, v in weights.items())
        _run_cli(
            ["ioc", "generate", "--model", "yumi", "--weights", fitted,
             "--start", _IOC_START, "--end", _IOC_END, "--out", str(model)]
        )  # fmt: skip
        from .datasets import save_view

        rrd, _ = save_view([model], self.out / "ioc.rrd", reference=reference)
        self.files.update({"ioc_model": str(model), "ioc_view": str(rrd)})
        return {
            "reference": str(reference),
            "fit": str(fit_path),
            "view": str(rrd),
            "true_hand_acceleration_weight": 0.52,
            "fitted_hand_acceleration_weight": round(alpha, 4),
            "summary": f"YuMi motion made with alpha_xdd = 0.52, fitted back from 1.0: {alpha:.3f}",
        }

    def view(self) -> dict[str, Any]:
        from .datasets import save_view

        rrd, _ = save_view([self.files["dataset"]], self.out / "dataset.rrd")
        self.files["view"] = str(rrd)
        return {"file": str(rrd), "summary": f"Rerun view {rrd} (open with: rerun {rrd})"}


def run(args: argparse.Namespace) -> int:
    """Handler of ``armcap demo``."""
    config: ArmcapConfig = config_from_args(args)
    synthetic = config.synthetic
    try:  # the synthetic world's own limits (e.g. 0.5 s to 6 h)
        if args.duration is not None:
            synthetic = dataclasses.replace(synthetic, duration_s=args.duration)
        if args.seed is not None:
            synthetic = dataclasses.replace(synthetic, seed=args.seed)
    except ValueError as exc:
        raise UsageError(f"--duration/--seed: {exc}") from None
    config = dataclasses.replace(config, synthetic=synthetic)  # recorded with the session
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if not args.json:
        print(
            f"armcap demo: synthetic session, {synthetic.duration_s:g} s, seed {synthetic.seed}",
            file=sys.stderr,
        )
    demo = _Demo(config, out)
    steps: list[tuple[str, Callable[[], dict[str, Any]]]] = [
        ("generate", demo.generate),
        ("save", demo.save),
        ("read back", demo.read_back),
        ("calibrate", demo.calibrate),
        ("record", demo.record),
        ("clock", demo.clock),
        ("process", demo.process),
        ("segment", demo.segment),
        ("view", demo.view),
    ]
    if not args.no_ioc:
        steps.append(("ioc", demo.ioc))
    results: dict[str, Any] = {}
    for name, step in steps:
        t0 = time.perf_counter()
        try:
            result = step()
        except ArmcapError as exc:
            raise DemoStepError(f"step '{name}' failed: {exc}") from exc
        result["seconds"] = round(time.perf_counter() - t0, 3)
        results[name] = result
        if not args.json:
            print(f"  {name:<10} {result['seconds']:6.2f} s  {result['summary']}", file=sys.stderr)
    summary = {"out": str(out), "files": demo.files, "steps": results}
    (out / "summary.json").write_text(json.dumps(summary, indent=1), encoding="utf-8")
    if args.json:
        print(json.dumps(summary, indent=1))
    else:
        print(
            f"armcap demo: done; outputs in {out}/ (summary.json lists every file); "
            f"look at it with: armcap view {demo.files['dataset']}",
            file=sys.stderr,
        )
    return 0
