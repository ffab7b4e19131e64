"""Summary of a batch IOC run: the thesis-style table per subject and task, spreads, failures.

Read from a dataset root's catalog (``ioc_results`` joined with ``sessions``) and the per-fit
JSON files :func:`run_batch` writes. Per segment: the weights alpha, the cost contributions c
of its motion, the RMSE of the TCP path (mm) and arm angle (deg), the duration error (model
minus reference, s) and how many weight directions the identifiability report determines.
Per subject, task and model: mean, standard deviation, minimum and maximum of every weight and
contribution over the converged fits (the spread across repetitions). Failures with reasons.

:func:`fit_file_report` builds the same thesis-style rows from fit files instead of a root: the
JSON ``armcap ioc fit --out`` writes and the per-fit JSON ``armcap ioc batch`` writes under
``ROOT/ioc/<model>/...``; :func:`plot_fit_files` draws each file's model against reference
(TCP path, arm angle, TCP speed) from the trajectory ``.npz`` files the JSON points to.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..configs import ArmcapError
from ..datasets import Catalog, IocFitTrajectories, ViewError, read_ioc_fit

__all__ = [
    "BatchReport",
    "FitFileError",
    "FitFileReport",
    "batch_report",
    "fit_file_report",
    "format_fit_table",
    "format_report",
    "plot_fit_files",
]


@dataclass(frozen=True, slots=True)
class BatchReport:
    """Rows of a batch report (plain data: ``to_json`` gives the ``--json`` output).

    Attributes
    ----------
    fits : tuple of dict
        One per (segment, model): ``session, segment, subject, task, model, status, reason,
        weights, contributions, rmse, duration_error_s, identifiability, result_path``.
    spread : tuple of dict
        One per (subject, task, model) over converged fits: ``n`` and, per weight and
        contribution name, ``{"mean", "sd", "min", "max"}``.
    failures : tuple of dict
        ``session, segment, model, status, reason``.
    unreadable : tuple of dict
        ``result_path, reason`` of each result file named by the catalog that could not be
        read (its rows then lack contributions, RMSE and identifiability).
    """

    fits: tuple[dict[str, Any], ...]
    spread: tuple[dict[str, Any], ...]
    failures: tuple[dict[str, Any], ...]
    unreadable: tuple[dict[str, Any], ...] = ()

    def to_json(self) -> dict[str, Any]:
        return {
            "fits": list(self.fits),
            "spread": list(self.spread),
            "failures": list(self.failures),
            "unreadable": list(self.unreadable),
        }


def _stats(values: list[float]) -> dict[str, float]:
    a = np.asarray(values, dtype=np.float64)
    return {
        "mean": float(a.mean()),
        "sd": float(a.std(ddof=1)) if len(a) > 1 else 0.0,
        "min": float(a.min()),
        "max": float(a.max()),
    }


def _load(
    root: Path, rel: str, cache: dict[str, Any], unreadable: dict[str, str]
) -> Mapping[str, Any]:
    """The result file ``rel`` (cached); {} and its reason in ``unreadable`` if unreadable."""
    if not rel:
        return {}
    if rel not in cache:
        try:
            data = json.loads((root / rel).read_text(encoding="utf-8"))
            if not isinstance(data, dict):
                raise ValueError(f"a JSON {type(data).__name__}, not an object")
            cache[rel] = data
        except (OSError, ValueError) as exc:
            cache[rel] = {}
            unreadable[rel] = f"{type(exc).__name__}: {exc}"
    return cache[rel]  # type: ignore[no-any-return]


def batch_report(root: str | Path, *, model: str | None = None) -> BatchReport:
    """Collect the report of every IOC result in a dataset root (module docstring).

    Parameters
    ----------
    root : str or Path
    model : str, optional
        Only this catalog model name (``yumi``, ``human:shared-subject``, ...).
    """
    root = Path(root)
    cache: dict[str, Any] = {}
    unreadable: dict[str, str] = {}
    with Catalog(root, readonly=True) as cat:  # a report writes nothing
        sessions = {s.path: s for s in cat.sessions()}
        rows = cat.ioc_results(model=model)
    fits: list[dict[str, Any]] = []
    failures: list[dict[str, Any]] = []
    for row in rows:
        info = sessions.get(row.session)
        data = _load(root, row.result_path, cache, unreadable)
        ref: Mapping[str, Any] = next(
            (
                r
                for r in data.get("references", [])
                if r.get("session") == row.session and r.get("segment") == row.seg_index
            ),
            {},
        )
        ident = data.get("identifiability")
        fit: dict[str, Any] = {
            "session": row.session,
            "segment": row.seg_index,
            "subject": info.subject if info else "",
            "task": info.task if info else "",
            "model": row.model,
            "status": row.status,
            "reason": row.reason,
            "weights": dict(row.weights),
            "contributions": dict(ref.get("contributions", {})),
            "rmse": dict(data.get("rmse", {})),
            "duration_error_s": ref.get("duration_error_s"),
            "shared_with": len(data.get("references", [])),
            "identifiability": None
            if not ident
            else {
                "determined": sum(bool(d) for d in ident["determined"]),
                "free": len(ident["free"]),
                "summary": list(ident["summary"]),
            },
            "result_path": row.result_path,
        }
        fits.append(fit)
        if row.status not in ("converged",):
            failures.append(
                {k: fit[k] for k in ("session", "segment", "model", "status", "reason")}
            )
    groups: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for fit in fits:
        if fit["status"] == "converged":
            groups.setdefault((fit["subject"], fit["task"], fit["model"]), []).append(fit)
    spread = []
    for (subject, task, model_name), items in sorted(groups.items()):
        entry: dict[str, Any] = {
            "subject": subject,
            "task": task,
            "model": model_name,
            "n": len(items),
            "weights": {},
            "contributions": {},
        }
        for kind in ("weights", "contributions"):
            names = sorted({n for f in items for n, v in f[kind].items() if v})
            for name in names:
                values = [f[kind].get(name, 0.0) for f in items]
                values = [v for v in values if v is not None and math.isfinite(v)]
                if values:
                    entry[kind][name] = _stats(values)
        spread.append(entry)
    return BatchReport(
        tuple(fits),
        tuple(spread),
        tuple(failures),
        tuple({"result_path": k, "reason": v} for k, v in unreadable.items()),
    )


def _num(value: Any, fmt: str) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return format(value, fmt)


def format_report(report: BatchReport) -> str:
    """The report as text tables (per subject and task, spreads, failures)."""
    lines: list[str] = []
    by_group: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for fit in report.fits:
        by_group.setdefault((fit["subject"], fit["task"]), []).append(fit)
    names = sorted({n for f in report.fits for n, v in f["weights"].items() if v})
    head = (
        f"{'session#seg':<28} {'model':<20} {'status':<13} "
        + " ".join(f"a_{n[:8]:<8}" for n in names)
        + " "
        + " ".join(f"c_{n[:8]:<8}" for n in names)
        + f" {'path mm':>8} {'angle deg':>9} {'dT s':>7} {'ident':>5}"
    )
    for (subject, task), fits in sorted(by_group.items()):
        lines.append(f"subject {subject or '-'}, task {task or '-'}")
        lines.append(head)
        for f in fits:
            ident = f["identifiability"]
            ident_s = f"{ident['determined']}/{ident['free']}" if ident else "-"
            lines.append(
                f"{f['session'] + '#' + str(f['segment']):<28} {f['model']:<20} "
                f"{f['status']:<13} "
                + " ".join(f"{_num(f['weights'].get(n), '<10.4g')}" for n in names)
                + " "
                + " ".join(f"{_num(f['contributions'].get(n), '<10.3f')}" for n in names)
                + f" {_num(f['rmse'].get('path_mm'), '8.3f')}"
                f" {_num(f['rmse'].get('arm_angle_deg'), '9.3f')}"
                f" {_num(f['duration_error_s'], '+7.3f')} {ident_s:>5}"
            )
        lines.append("")
    if report.spread:
        lines.append("spread across repetitions (converged fits): mean ± sd [min, max]")
        for s in report.spread:
            lines.append(
                f"subject {s['subject'] or '-'}, task {s['task'] or '-'}, {s['model']}, n={s['n']}"
            )
            for kind, prefix in (("weights", "alpha"), ("contributions", "c")):
                for name, st in s[kind].items():
                    lines.append(
                        f"  {prefix} {name:<20} {st['mean']:.4g} ± {st['sd']:.2g} "
                        f"[{st['min']:.4g}, {st['max']:.4g}]"
                    )
        lines.append("")
    undetermined = [
        f for f in report.fits if f["identifiability"] and f["identifiability"]["summary"]
    ]
    if undetermined:
        lines.append(
            "identifiability (singular value, determined or not: direction in log-weights)"
        )
        for f in undetermined:
            for line in f["identifiability"]["summary"]:
                lines.append(f"  {f['session']}#{f['segment']} {f['model']}: {line}")
        lines.append("")
    lines.append(f"failures: {len(report.failures)}")
    for fail in report.failures:
        lines.append(
            f"  {fail['session']}#{fail['segment']} {fail['model']} {fail['status']}: "
            f"{fail['reason']}"
        )
    if report.unreadable:
        lines.append(
            f"unreadable result files: {len(report.unreadable)} (their rows show the "
            "catalog's weights only)"
        )
        lines += [f"  {u['result_path']}: {u['reason']}" for u in report.unreadable]
    return "\n".join(lines)


# -- reports of fit files (``armcap ioc report FIT...``) ----------------------------------------

#: ``format`` of the per-fit JSON of :func:`run_batch`, and of ``armcap ioc fit --out``.
BATCH_FIT_FORMAT = "armcap.ioc_batch_fit"
FIT_RESULT_FORMAT = "armcap.ioc_fit_result"


class FitFileError(ArmcapError, ValueError):
    """A fit file that is missing, unreadable, or not an IOC fit JSON."""


@dataclass(frozen=True, slots=True)
class FitFileReport:
    """Thesis-style rows of fit files, one per motion (plain data: ``to_json``).

    Attributes
    ----------
    rows : tuple of dict
        ``file, name, model, status, weights, contributions, rmse, duration_error_s,
        model_duration_s, reference_duration_s, npz``; ``rmse`` is the fit's (over all its
        motions, ``path_mm``, ``arm_angle_deg``, ``duration_s``), ``npz`` the absolute path of
        the motion's trajectory file or None.
    notes : tuple of str
        One line per motion without trajectories (nothing to plot).
    """

    rows: tuple[dict[str, Any], ...]
    notes: tuple[str, ...]

    def to_json(self) -> dict[str, Any]:
        return {"fits": list(self.rows), "notes": list(self.notes)}


def _resolve_npz(json_path: Path, rel: str | None) -> Path | None:
    """The npz a fit JSON names: relative to its folder or to an ancestor (a batch root)."""
    if not rel:
        return None
    for base in (json_path.parent, *json_path.parent.parents):
        candidate = base / rel
        if candidate.is_file():
            return candidate.resolve()
    return None


def _read_fit_json(path: Path) -> Mapping[str, Any]:
    if not path.exists():
        raise FitFileError(f"{path}: no such file or folder")
    if path.is_dir():
        raise FitFileError(f"{path}: a folder; give one dataset root alone, or fit JSON files")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise FitFileError(f"{path}: not an IOC fit JSON ({type(exc).__name__}: {exc})") from None
    fmt = data.get("format") if isinstance(data, dict) else None
    known = fmt in (BATCH_FIT_FORMAT, FIT_RESULT_FORMAT)
    legacy = (
        isinstance(data, dict) and fmt is None and {"weights", "rmse", "contributions"} <= set(data)
    )
    if not (known or legacy):
        raise FitFileError(
            f"{path}: not an IOC fit JSON (expected the output of 'armcap ioc fit --out' or a "
            f"fit of 'armcap ioc batch'; format is {fmt or 'absent'!r})"
        )
    return data  # type: ignore[no-any-return]


def fit_file_report(paths: list[str | Path] | tuple[str | Path, ...]) -> FitFileReport:
    """Rows of the thesis table (weights, contributions, RMSE, duration error) of fit files.

    Parameters
    ----------
    paths : sequence of str or Path
        JSON files written by ``armcap ioc fit --out`` or by :func:`run_batch`
        (``ROOT/ioc/<model>/<session>/segNNN.json``, shared fits included).

    Raises
    ------
    FitFileError
        A path is missing, a folder, or not an IOC fit JSON (the message names it).
    """
    rows: list[dict[str, Any]] = []
    notes: list[str] = []
    for raw in paths:
        path = Path(raw)
        data = _read_fit_json(path)
        weights = dict(data.get("weights") or {})
        rmse = dict(data.get("rmse") or {})
        model = str(data.get("model", "-"))
        if data.get("format") == BATCH_FIT_FORMAT:
            status = str(data.get("status", "-"))
        else:
            status = "converged" if data.get("converged") else "not_converged"
        refs = list(data.get("references") or [])
        if not refs and data.get("format") != BATCH_FIT_FORMAT:
            # ``ioc fit --out`` before it wrote references: contributions only
            refs = [{"contributions": c} for c in data.get("contributions") or []]
        if not refs:
            refs = [{}]
        for i, ref in enumerate(refs):
            name = str(ref.get("label") or ref.get("name") or f"{path.stem}#{i}")
            npz = _resolve_npz(path, ref.get("npz"))
            rows.append(
                {
                    "file": str(path),
                    "name": name,
                    "model": model,
                    "status": status,
                    "weights": weights,
                    "contributions": dict(ref.get("contributions") or {}),
                    "rmse": rmse,
                    "duration_error_s": ref.get("duration_error_s"),
                    "model_duration_s": ref.get("model_duration_s"),
                    "reference_duration_s": ref.get("reference_duration_s"),
                    "npz": None if npz is None else str(npz),
                }
            )
            if npz is None:
                notes.append(f"{path}: {name}: no trajectories (no .npz), not plotted")
    return FitFileReport(tuple(rows), tuple(notes))


def format_fit_table(report: FitFileReport) -> str:
    """One line per motion: alpha and c per term, path/arm-angle RMSE, duration error."""
    names = sorted({n for r in report.rows for n, v in r["weights"].items() if v})
    width = max([len("fit"), *(len(r["name"]) for r in report.rows)])
    head = (
        f"{'fit':<{width}} {'model':<20} {'status':<13} "
        + " ".join(f"a_{n[:8]:<8}" for n in names)
        + " "
        + " ".join(f"c_{n[:8]:<8}" for n in names)
        + f" {'path mm':>8} {'angle deg':>9} {'dT s':>7}"
    )
    lines = [head]
    for r in report.rows:
        lines.append(
            f"{r['name']:<{width}} {r['model']:<20} {r['status']:<13} "
            + " ".join(f"{_num(r['weights'].get(n), '<10.4g')}" for n in names)
            + " "
            + " ".join(f"{_num(r['contributions'].get(n), '<10.3f')}" for n in names)
            + f" {_num(r['rmse'].get('path_mm'), '8.3f')}"
            f" {_num(r['rmse'].get('arm_angle_deg'), '9.3f')}"
            f" {_num(r['duration_error_s'], '+7.3f')}"
        )
    return "\n".join(lines)


def _speed(t_s: np.ndarray, positions_m: np.ndarray) -> np.ndarray:
    return np.linalg.norm(np.gradient(positions_m, t_s, axis=0), axis=1)  # type: ignore[no-any-return]


def _draw_row(fig: Any, rows: int, row: int, name: str, fit: IocFitTrajectories) -> None:
    """TCP path (mm), arm angle (deg), TCP speed (m/s) over t / T; model solid, reference dashed."""
    s_m = (fit.model_t_s - fit.model_t_s[0]) / fit.model_duration_s
    s_r = (fit.reference_t_s - fit.reference_t_s[0]) / fit.reference_duration_s
    p_m, p_r = fit.model_tcp_positions_m, fit.reference_tcp_positions_m
    ax = fig.add_subplot(rows, 3, 3 * row + 1, projection="3d")
    ax.plot(*(1e3 * p_m.T), "-", color="C0", label=f"model (T = {fit.model_duration_s:.3f} s)")
    ax.plot(
        *(1e3 * p_r.T), "--", color="C1", label=f"reference (T = {fit.reference_duration_s:.3f} s)"
    )
    ax.scatter(*(1e3 * p_r[[0, -1]].T), color="k", s=12)
    ax.set_xlabel("x mm")
    ax.set_ylabel("y mm")
    ax.set_zlabel("z mm")
    ax.set_title(f"{name}: TCP path")
    ax.legend(loc="upper left", fontsize="small")
    ax = fig.add_subplot(rows, 3, 3 * row + 2)
    if fit.model_arm_angle_rad is not None:
        ax.plot(s_m, np.rad2deg(np.unwrap(fit.model_arm_angle_rad)), "-", color="C0", label="model")
    arm_r = fit.reference_arm_angle_rad
    if arm_r is not None and np.any(np.isfinite(arm_r)):
        ax.plot(s_r, np.rad2deg(arm_r), "--", color="C1", label="reference")
    ax.set_xlabel("t / T")
    ax.set_ylabel("arm angle deg")
    ax.set_title("arm angle")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize="small")
    ax = fig.add_subplot(rows, 3, 3 * row + 3)
    ax.plot(s_m, _speed(fit.model_t_s, p_m), "-", color="C0", label="model")
    ax.plot(s_r, _speed(fit.reference_t_s, p_r), "--", color="C1", label="reference")
    ax.set_xlabel("t / T")
    ax.set_ylabel("TCP speed m/s")
    ax.set_title("speed profile")
    ax.legend(fontsize="small")


def _png_name(path: Path, used: set[str]) -> str:
    """``segNNN.png``, prefixed by parent folder names until unique among ``used``."""
    parts = [path.stem]
    parents = list(path.resolve().parent.parts[::-1])
    while "_".join(parts[::-1]) in used and parents:
        parts.append(parents.pop(0))
    name = "_".join(parts[::-1])
    used.add(name)
    return f"{name}.png"


def plot_fit_files(report: FitFileReport, out_dir: str | Path) -> list[Path]:
    """One PNG per fit file with trajectories: a row per motion, model against reference.

    The rows are drawn from the ``.npz`` files of :func:`armcap.datasets.write_ioc_fit` (the
    stored model samples, so no arm model is rebuilt); files without any are skipped (their
    motions are in ``report.notes``).

    Returns
    -------
    list of Path
        The PNGs written, in file order.

    Raises
    ------
    PlotDependencyError
        matplotlib is missing.
    FitFileError
        An ``.npz`` is not a readable IOC fit.
    """
    from ._plots import _figure_class

    out = Path(out_dir)
    by_file: dict[str, list[dict[str, Any]]] = {}
    for r in report.rows:
        if r["npz"] is not None:
            by_file.setdefault(r["file"], []).append(r)
    if not by_file:
        return []
    figure_cls = _figure_class()
    out.mkdir(parents=True, exist_ok=True)
    used: set[str] = set()
    written = []
    for file, rows in by_file.items():
        fig = figure_cls(figsize=(13.0, 3.8 * len(rows)), layout="constrained")
        fig.suptitle(f"{rows[0]['model']} fit: {Path(file).name}")
        for i, r in enumerate(rows):
            try:
                fit = read_ioc_fit(r["npz"])
            except ViewError as exc:
                raise FitFileError(str(exc)) from None
            _draw_row(fig, len(rows), i, r["name"], fit)
        png = out / _png_name(Path(file), used)
        fig.savefig(png, dpi=80)
        written.append(png)
    return written
