"""``armcap ioc``: generate optimal motions, fit cost weights, batch fits over datasets."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import numpy.typing as npt

from ._cli import add_common_args, at_least_one, config_from_args, non_negative_int
from .configs import ArmcapError

if TYPE_CHECKING:
    from collections.abc import Mapping

    from .configs import IocConfig
    from .ioc import ArmFunctions, JointTrajectory, OcpResult

#: Upper-level methods (ioc/_bilevel.py); "lm" uses the exact loss Jacobian.
_METHODS = ("bobyqa", "cobyla", "cobyla+bobyqa", "lm")
_FREE = "energy,geodesic,hand_acceleration"


class PoseArgumentError(ArmcapError, ValueError):
    """A --start/--end/--weights value that cannot be parsed."""


def _parse_weights(text: str) -> dict[str, float]:
    from .ioc import COST_TERMS

    out = {}
    for item in text.split(","):
        name, sep, value = item.partition("=")
        if not sep:
            raise PoseArgumentError(f"--weights: expected name=value items, got '{item}'")
        name = name.strip()
        if name not in COST_TERMS:
            raise PoseArgumentError(
                f"--weights: unknown cost term '{name}' (terms: {', '.join(COST_TERMS)})"
            )
        try:
            out[name] = float(value)
        except ValueError:
            raise PoseArgumentError(f"--weights: '{name}': not a number: '{value}'") from None
        if not (np.isfinite(out[name]) and out[name] >= 0):
            raise PoseArgumentError(
                f"--weights: '{name}': expected a finite value >= 0, got {value}"
            )
    return out


def _parse_free(text: str) -> tuple[str, ...]:
    """--free: names of cost terms."""
    from .ioc import COST_TERMS

    free = tuple(n.strip() for n in text.split(","))
    unknown = [n for n in free if n not in COST_TERMS]
    if unknown:
        raise PoseArgumentError(
            f"--free: unknown cost term(s) {unknown} (terms: {', '.join(COST_TERMS)})"
        )
    return free


def _parse_pose(text: str, functions: Any, option: str) -> tuple[Any, np.ndarray | None]:
    """POSE: ``x,y,z[,qw,qx,qy,qz]`` (m, base frame) or ``q=a1,..,a7`` (degrees)."""
    from .capture import matrices_from_quaternions_wxyz
    from .ioc import TcpTarget

    if text.startswith("q="):
        try:
            q_deg = np.array([float(v) for v in text[2:].split(",")])
        except ValueError:
            raise PoseArgumentError(f"{option}: joint angles must be numbers: '{text}'") from None
        if not np.all(np.isfinite(q_deg)):
            raise PoseArgumentError(f"{option}: joint angles must be finite: '{text}'")
        if q_deg.shape != (functions.n_joints,):
            raise PoseArgumentError(
                f"{option}: expected {functions.n_joints} joint angles, got {q_deg.size}"
            )
        q = np.deg2rad(q_deg)
        lower, upper = np.asarray(functions.lower_rad), np.asarray(functions.upper_rad)
        outside = np.flatnonzero((q < lower) | (q > upper))
        if outside.size:
            j = int(outside[0])
            raise PoseArgumentError(
                f"{option}: joint {j + 1} at {q_deg[j]:g} deg is outside its limits "
                f"[{np.rad2deg(lower[j]):.1f}, {np.rad2deg(upper[j]):.1f}] deg"
            )
        return TcpTarget.from_joints(functions, q), q
    try:
        values = np.array([float(v) for v in text.split(",")])
    except ValueError:
        raise PoseArgumentError(f"{option}: expected numbers, got '{text}'") from None
    if not np.all(np.isfinite(values)):
        raise PoseArgumentError(f"{option}: expected finite numbers, got '{text}'")
    if values.size == 3:
        return TcpTarget(values), None
    if values.size == 7:
        norm = float(np.linalg.norm(values[3:]))
        if norm == 0.0:
            raise PoseArgumentError(f"{option}: the quaternion qw,qx,qy,qz is zero: '{text}'")
        quat = values[3:] / norm
        return TcpTarget(values[:3], matrices_from_quaternions_wxyz(quat[None])[0]), None
    raise PoseArgumentError(f"{option}: expected x,y,z or x,y,z,qw,qx,qy,qz, got '{text}'")


def _config(args: argparse.Namespace) -> Any:
    import dataclasses

    cfg = config_from_args(args).ioc
    if args.model is not None:
        cfg = dataclasses.replace(cfg, model=args.model)
    return cfg


def _generate(args: argparse.Namespace) -> int:
    from .ioc import arm_model_functions, prepare_ocp, weights_dict, write_trajectory_csv

    cfg = _config(args)
    weights = weights_dict(_parse_weights(args.weights)) if args.weights else None
    fns = arm_model_functions(cfg)
    start, q_start = _parse_pose(args.start, fns, "--start")
    end, q_end = _parse_pose(args.end, fns, "--end")
    if args.rapid and cfg.model != "yumi":
        raise PoseArgumentError(f"--rapid: RAPID export is for the yumi model, not '{cfg.model}'")
    terms = None if weights is None else tuple(n for n, v in weights.items() if v > 0)
    ocp = prepare_ocp(fns, config=cfg, terms=terms)
    result = ocp.solve(start, end, weights, q_start_guess_rad=q_start, q_end_guess_rad=q_end)
    if not result.converged:
        print(f"armcap ioc generate: no optimal motion: {result.message}", file=sys.stderr)
        return 1
    write_trajectory_csv(result, fns, args.out)
    report: dict[str, Any] = {
        "out": args.out,
        "model": cfg.model,
        "duration_s": result.duration_s,
        "iterations": result.iterations,
        "solve_time_s": result.solve_time_s,
        "contributions": dict(result.contributions),
        "files": [args.out],
    }
    if not args.json:
        print(
            f"wrote {args.out}: T = {result.duration_s:.3f} s, {result.iterations} iterations, "
            f"{result.solve_time_s:.2f} s; contributions "
            + ", ".join(f"{k} {v:.2f}" for k, v in result.contributions.items() if v > 0)
        )
    if args.rapid:
        rapid = Path(args.rapid)
        _write_rapid(rapid, result.t_s, result.q_rad, fns, "optimal motion", report, args.json)
    if args.baselines:
        profile = args.baseline_profile
        baselines = Path(args.baselines)
        _write_baselines(baselines, cfg, fns, result, weights, profile, report, args.json)
    if args.json:
        print(json.dumps(report, indent=2))
    return 0


def _write_rapid(
    path: Path,
    t_s: npt.NDArray[np.float64],
    q_rad: npt.NDArray[np.float64],
    fns: ArmFunctions,
    what: str,
    report: dict[str, Any],
    quiet: bool,
) -> None:
    from .ioc import write_rapid_module

    write_rapid_module(
        path, t_s, q_rad, lower_rad=fns.lower_rad, upper_rad=fns.upper_rad, comment=what
    )
    report["files"].append(str(path))
    _say(quiet, f"wrote {path}: {len(t_s)} MoveAbsJ targets ({what})")


def _say(quiet: bool, line: str) -> None:
    """A line of ``ioc generate``'s text output (none with ``--json``)."""
    if not quiet:
        print(line)


def _write_baselines(
    out_dir: Path,
    cfg: IocConfig,
    fns: ArmFunctions,
    result: OcpResult,
    weights: Mapping[str, float] | None,
    profile: Literal["minimum_jerk", "constant"],
    report: dict[str, Any],
    quiet: bool,
) -> None:
    """movej.csv, movel.csv (and .mod for the YuMi) over the optimal endpoints; a table
    (with ``--json``, ``report["baselines"]``: each motion's metrics)."""
    from .ioc import (
        BaselineError,
        cartesian_linear_motion,
        format_comparison,
        joint_linear_motion,
        motion_metrics,
        optimal_motion,
        write_joint_trajectory_csv,
    )

    out_dir.mkdir(parents=True, exist_ok=True)
    duration, q0, q1 = result.duration_s, result.q_rad[0], result.q_rad[-1]
    makers: dict[str, Callable[[npt.ArrayLike], JointTrajectory]] = {
        "optimal": lambda t: optimal_motion(result, t),
        "movej": lambda t: joint_linear_motion(q0, q1, duration, t, profile=profile),
        "movel": lambda t: cartesian_linear_motion(fns, q0, q1, duration, t, profile=profile),
    }
    dense = np.linspace(0.0, duration, 201)
    metrics = []
    for name, make in makers.items():
        try:
            knots = make(result.t_s)
            alpha = cfg.weights if weights is None else weights
            metrics.append(motion_metrics(fns, knots, make(dense), weights=alpha, config=cfg))
        except BaselineError as exc:
            print(f"armcap ioc generate: no {name} baseline: {exc}", file=sys.stderr)
            continue
        if name == "optimal":
            continue
        csv = write_joint_trajectory_csv(fns, knots, out_dir / f"{name}.csv")
        report["files"].append(str(csv))
        _say(quiet, f"wrote {csv} ({name}, {profile} timing)")
        if cfg.model == "yumi":
            rapid = out_dir / f"{name}.mod"
            _write_rapid(rapid, knots.t_s, knots.q_rad, fns, f"{name} baseline", report, quiet)
    report["baselines"] = [
        {
            "name": m.name,
            "duration_s": m.duration_s,
            "path_length_m": m.path_length_m,
            "peak_speed_m_s": m.peak_speed_m_s,
            "peak_time_fraction": m.peak_time_fraction,
            "terms": dict(m.terms),
            "cost": m.cost,
        }
        for m in metrics
    ]
    _say(quiet, format_comparison(metrics))


def _fit(args: argparse.Namespace) -> int:
    from .datasets import write_text_atomic
    from .ioc import arm_model_functions, fit_weights, prepare_ocp, weights_dict

    cfg = _config(args)
    free = _parse_free(args.free)
    initial = weights_dict(cfg.weights)
    if args.weights:
        initial.update(_parse_weights(args.weights))
    fns = arm_model_functions(cfg)
    given = [*args.reference, *args.reference_opt]
    if not given:
        raise ArmcapError("ioc fit: give at least one reference (FILE or --reference FILE)")
    references = _references(given, args.segment, cfg, fns)
    terms = tuple(n for n, v in initial.items() if v > 0)
    ocp = prepare_ocp(fns, config=cfg, terms=terms)
    fit = fit_weights(
        ocp,
        references,
        free=free,
        initial=initial,
        method=args.method,
        normalisation=args.normalisation,
        starts=args.starts,
        branches=args.branches,
    )
    report: dict[str, Any] = {
        "weights": dict(fit.weights),
        "weights_time_one": dict(fit.weights_time_one),
        "normalisation": fit.normalisation,
        "starts": [
            {
                "initial": dict(s.initial),
                "weights": dict(s.weights),
                "loss": s.loss,
                "evaluations": s.evaluations,
                "converged": s.converged,
                "message": s.message,
                "ends_seeded_from": list(s.end_seeds),
            }
            for s in fit.starts
        ],
        "loss": fit.loss,
        "contributions": [dict(r.contributions) for r in fit.results],
        "rmse": dict(fit.rmse),
        "converged": fit.converged,
        "message": fit.message,
        "evaluations": fit.evaluations,
        "seconds": fit.seconds,
        "method": fit.method,
        "identifiability": None
        if fit.identifiability is None
        else {
            "free": list(fit.identifiability.free),
            "singular_values": fit.identifiability.singular_values.tolist(),
            "directions": fit.identifiability.directions.tolist(),
            "determined": list(fit.identifiability.determined),
            "summary": fit.identifiability.describe(),
        },
    }
    if args.out:
        report = {"format": "armcap.ioc_fit_result", "model": cfg.model, **report}
        report["references"] = _write_fit_npz(Path(args.out), fns, references, fit)
        write_text_atomic(args.out, json.dumps(report, indent=2))
    if args.json:
        print(json.dumps(report))
    else:
        print("weights: " + ", ".join(f"{k}={v:.4g}" for k, v in fit.weights.items() if v > 0))
        if fit.normalisation == "sum_fixed":
            print(
                "weights (time = 1): "
                + ", ".join(f"{k}={v:.4g}" for k, v in fit.weights_time_one.items() if v > 0)
            )
        for i, s in enumerate(fit.starts if len(fit.starts) > 1 else ()):
            print(
                f"start {i}: loss {s.loss:.4g}, {s.evaluations} evaluations, "
                + ", ".join(f"{k}={v:.4g}" for k, v in s.weights.items() if v > 0)
                + (f" (ends seeded by {', '.join(s.end_seeds)})" if s.end_seeds else "")
            )
        print("rmse: " + ", ".join(f"{k} {v:.3g}" for k, v in fit.rmse.items()))
        print(
            f"converged {fit.converged} ({fit.message}), {fit.evaluations} evaluations, "
            f"{fit.seconds:.1f} s"
        )
        for line in report["identifiability"]["summary"] if report["identifiability"] else []:
            print(f"identifiability: {line}")
    if args.plot and fit.results:
        from .ioc import plot_fit

        plot_fit(args.plot, fns, references, fit.results, title=f"{cfg.model} fit ({fit.method})")
        print(f"wrote {args.plot}", file=sys.stderr if args.json else sys.stdout)
    elif args.plot:
        print(f"armcap ioc fit: no plot, the fit has no motions: {fit.message}", file=sys.stderr)
    return 0 if fit.converged else 1


def _write_fit_npz(out: Path, fns: Any, references: list[Any], fit: Any) -> list[Any]:
    """Per motion of ``ioc fit --out FIT.json``: FIT.npz (FIT-N.npz for several) for the viewer
    and ``ioc report --plots``; returns the JSON's ``references`` entries (npz relative)."""
    from .datasets import IocFitTrajectories, write_ioc_fit
    from .ioc import sample_trajectory

    entries = []
    for i, (ref, result) in enumerate(zip(references, fit.results, strict=bool(fit.results))):
        t = np.asarray(result.t_s)
        _, _, psi = sample_trajectory(result, fns, t / result.duration_s)
        npz = out.with_name(f"{out.stem}.npz" if len(references) == 1 else f"{out.stem}-{i}.npz")
        traj = IocFitTrajectories(
            model_t_s=t,
            model_tcp_positions_m=result.tcp_positions_m,
            reference_t_s=ref.s * ref.duration_s,
            reference_tcp_positions_m=ref.tcp_positions_m,
            model_tcp_rotations=result.tcp_rotations,
            model_arm_angle_rad=psi,
            reference_arm_angle_rad=ref.arm_angle_rad,
            model_q_rad=result.q_rad,
            joint_names=tuple(fns.joint_names),
            weights=fit.weights,
            converged=result.converged,
            message=fit.message,
            label=f"fit of {ref.name}",
        )
        write_ioc_fit(npz, traj)
        entries.append(
            {
                "name": ref.name,
                "model_duration_s": result.duration_s,
                "reference_duration_s": ref.duration_s,
                "duration_error_s": result.duration_s - ref.duration_s,
                "contributions": dict(result.contributions),
                "ends_seeded_from": fit.end_seeds[i] if fit.end_seeds else None,
                "npz": npz.name,
            }
        )
    return entries


def _references(paths: list[str], segments: list[int] | None, cfg: Any, fns: Any) -> list[Any]:
    """Reference motions of the ``fit`` arguments: CSVs, and segments of .mcap datasets."""
    from .ioc import ReferenceMotion, reference_from_segment

    out = []
    for path in paths:
        if Path(path).suffix.lower() != ".mcap":
            out.append(ReferenceMotion.from_csv(path))
            continue
        if not segments:
            raise PoseArgumentError(f"{path}: a dataset needs --segment N (its segment index)")
        for n in segments:
            out.append(
                reference_from_segment(
                    path, n, config=cfg, arm_angle_reference=fns.arm_angle_reference
                )
            )
    if segments and not any(Path(p).suffix.lower() == ".mcap" for p in paths):
        raise PoseArgumentError("--segment: only for a .mcap dataset argument")
    return out


def _batch(args: argparse.Namespace) -> int:
    import os

    from .ioc import run_batch

    cfg = _config(args)
    initial = None
    if args.weights:
        from .ioc import weights_dict

        initial = weights_dict(cfg.weights)
        initial.update(_parse_weights(args.weights))
    free = _parse_free(args.free)
    workers = args.workers if args.workers is not None else max(1, os.cpu_count() or 1)
    summary = run_batch(
        args.root,
        config=cfg,
        workers=workers,
        scheduler=args.scheduler,
        shared=args.shared,
        free=free,
        initial=initial,
        method=args.method,
        retry_failed=args.retry_failed,
        progress=None if args.no_progress else sys.stderr,
    )
    counts: dict[str, int] = {}
    for o in summary.outcomes:
        counts[o.status] = counts.get(o.status, 0) + 1
    done = ", ".join(f"{v} {k}" for k, v in sorted(counts.items())) or "nothing new"
    if args.json:
        print(json.dumps(summary.to_json(), indent=2))
    else:
        print(
            f"{summary.model}: {summary.total} fits, {summary.skipped} done before, this run: "
            f"{done} ({summary.seconds:.1f} s)"
        )
        for o in summary.outcomes:
            if o.status in ("failed", "error"):
                print(f"  {o.key} {o.status}: {o.reason}")
        if summary.unreadable:
            n = len(summary.unreadable)
            print(
                f"  not fitted: {n} session{'s' if n > 1 else ''} that the catalog lists as "
                f"corrupt ({', '.join(summary.unreadable)}; 'armcap dataset validate' says why)"
            )
    if summary.interrupted:
        print(
            "interrupted: finished fits are stored; run the same command again to resume",
            file=sys.stderr,
        )
        return 130
    return 1 if summary.failed else 0


def _report(args: argparse.Namespace) -> int:
    from .ioc import batch_report, format_report

    if len(args.paths) == 1 and Path(args.paths[0]).is_dir():
        if args.plots:
            raise PoseArgumentError("--plots: only for fit files, not a dataset root")
        report = batch_report(args.paths[0], model=args.model_name)
        if args.json:
            print(json.dumps(report.to_json()))
        elif not report.fits and not report.failures:
            only = f" of model '{args.model_name}'" if args.model_name else ""
            print(
                f"{args.paths[0]}: no IOC results{only} in its catalog: run "
                f"'armcap ioc batch {args.paths[0]}'"
            )
        else:
            print(format_report(report))
        return 0
    return _report_fits(args)


def _report_fits(args: argparse.Namespace) -> int:
    """``ioc report FIT.json...``: the thesis table of fit files, and their plots."""
    from .ioc import fit_file_report, format_fit_table, plot_fit_files

    report = fit_file_report(args.paths)
    out = sys.stderr if args.json else sys.stdout
    if args.json:
        print(json.dumps(report.to_json()))
    else:
        print(format_fit_table(report))
    if args.plots:
        for line in report.notes:
            print(line, file=out)
        for png in plot_fit_files(report, args.plots):
            print(f"wrote {png}", file=out)
    return 0


def register(sub: Any) -> None:
    """Add the ``ioc`` subcommand with ``generate``, ``fit``, ``batch`` and ``report``."""
    parser: argparse.ArgumentParser = sub.add_parser(
        "ioc", help="optimal arm motions and inverse optimal control"
    )
    add_common_args(parser)
    actions = parser.add_subparsers(dest="ioc_command", required=True)

    gen = actions.add_parser("generate", help="optimal point-to-point motion to a CSV")
    add_common_args(gen)
    gen.add_argument("--model", choices=("yumi", "human"), default=None)
    gen.add_argument(
        "--weights",
        default=None,
        help="e.g. time=1,energy=0.02,geodesic=0.97,hand_acceleration=0.52",
    )
    gen.add_argument(
        "--start",
        required=True,
        help="x,y,z[,qw,qx,qy,qz] in m in the base frame, or q=a1,..,a7 in degrees",
    )
    gen.add_argument("--end", required=True, help="as --start; x,y,z leaves the orientation free")
    gen.add_argument("--out", required=True, help="trajectory CSV to write")
    gen.add_argument(
        "--rapid", default=None, help="also write a RAPID module (FILE.mod) of MoveAbsJ targets"
    )
    gen.add_argument(
        "--baselines",
        default=None,
        help="write MoveJ and MoveL baselines (movej.csv, movel.csv, .mod) to DIR; print a table",
    )
    gen.add_argument(
        "--baseline-profile",
        choices=("minimum_jerk", "constant"),
        default="minimum_jerk",
        help="timing of the baselines (default minimum_jerk: rest to rest)",
    )
    gen.add_argument("--json", action="store_true", help="print the summary as JSON")
    gen.set_defaults(handler=_generate)

    fit = actions.add_parser("fit", help="fit cost weights to reference motion CSVs (jointly)")
    add_common_args(fit)
    fit.add_argument(
        "reference",
        nargs="*",
        help="reference CSV(s) in the generate layout, or processed .mcap dataset(s) (--segment)",
    )
    fit.add_argument(
        "--reference",
        dest="reference_opt",
        action="append",
        default=[],
        metavar="FILE",
        help="a reference, as the positional ones (repeat for a joint fit of several)",
    )
    fit.add_argument(
        "--segment",
        type=non_negative_int,
        action="append",
        default=None,
        help="segment index of the .mcap dataset(s) (repeat for a joint fit of several)",
    )
    fit.add_argument("--plot", default=None, help="PNG of model against reference (matplotlib)")
    fit.add_argument("--model", choices=("yumi", "human"), default=None)
    fit.add_argument("--method", choices=_METHODS, default=None)
    fit.add_argument(
        "--normalisation",
        choices=("first_fixed", "sum_fixed"),
        default=None,
        help="hold the non-free weights (first_fixed) or the sum of all weights (sum_fixed)",
    )
    fit.add_argument(
        "--starts", type=at_least_one, default=None, help="multi-start: number of starts"
    )
    fit.add_argument(
        "--branches",
        type=at_least_one,
        default=None,
        help="fit from each reference's N best end seeds (arm-angle IK branches, pose alone), "
        "ranked at the start weights; N x starts fits (default [ioc] fit_seed_branches)",
    )
    fit.add_argument("--free", default=_FREE, help=f"weights to fit (default {_FREE})")
    fit.add_argument("--weights", default=None, help="starting weights, name=value,...")
    fit.add_argument("--out", default=None, help="write the fit as JSON")
    fit.add_argument("--json", action="store_true", help="print the fit as JSON")
    fit.set_defaults(handler=_fit)

    batch = actions.add_parser(
        "batch", help="fit every catalogued segment of a dataset root (resumable)"
    )
    add_common_args(batch)
    batch.add_argument("root", help="dataset root (its catalog.sqlite is updated first)")
    batch.add_argument("--model", choices=("yumi", "human"), default=None)
    batch.add_argument(
        "--workers",
        type=at_least_one,
        default=None,
        help="local processes (default: one per core)",
    )
    batch.add_argument(
        "--scheduler",
        default=None,
        help="tcp://HOST:PORT of a running Dask scheduler (pip install 'armcap[cluster]')",
    )
    batch.add_argument(
        "--shared",
        choices=("subject", "task"),
        default=None,
        help="one joint fit (shared weights) per subject or per task",
    )
    batch.add_argument("--free", default=_FREE, help=f"weights to fit (default {_FREE})")
    batch.add_argument("--weights", default=None, help="starting weights, name=value,...")
    batch.add_argument("--method", choices=_METHODS, default=None)
    batch.add_argument("--retry-failed", action="store_true", help="redo fits stored as failed")
    batch.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    batch.add_argument("--json", action="store_true", help="print the summary as JSON")
    batch.set_defaults(handler=_batch)

    report = actions.add_parser(
        "report", help="tables of a batch (weights, spread, failures) or of fit files, plots"
    )
    add_common_args(report)
    report.add_argument(
        "paths",
        nargs="+",
        metavar="ROOT|FIT",
        help="one dataset root, or fit JSONs (of ioc fit --out, or ROOT/ioc/<model>/.../*.json)",
    )
    report.add_argument(
        "--plots", default=None, metavar="DIR", help="fit files: one PNG per fit into DIR"
    )
    report.add_argument(
        "--model",
        dest="model_name",
        default=None,
        help="only this catalog model name (yumi, human, yumi:shared-subject, ...)",
    )
    report.add_argument("--json", action="store_true", help="print the report as JSON")
    report.set_defaults(handler=_report)
