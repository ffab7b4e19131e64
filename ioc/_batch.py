"""Batch IOC over a dataset root: every catalogued segment fitted, locally or on a Dask cluster.

:func:`run_batch` lists the segments of ``ROOT/catalog.sqlite`` (updating it first), turns each
into a reference motion in the parent process (:mod:`._reference`), and fits them with
:func:`fit_weights`: in the parent (``workers=1``), on a local process pool (spawn-safe; each
worker builds its casadi problem once and reuses it for every fit it gets), or on an existing
Dask distributed cluster (``scheduler="tcp://HOST:PORT"``; needs the ``cluster`` extra). Workers
receive references and return plain results, so a cluster needs no shared file system.

The parent alone writes: per fit a JSON summary and, per segment, the viewer's ``.npz``
(:func:`armcap.datasets.write_ioc_fit`) under ``ROOT/ioc/<model>/``, each written to a temporary
file and renamed, then the catalog row of each segment (one committed transaction per finished
fit). An interrupted batch (Ctrl-C, a killed process) therefore leaves finished fits complete
and unfinished ones absent; the next run skips every segment with a row (``status`` converged,
not_converged or failed) and redoes the rest. ``failed`` is the fit's own failure (unreadable
segment, unreachable pose, an exception while fitting) with its reason, and is retried only
with ``retry_failed=True``; ``error`` (a worker process lost) is always retried.

Shared weights (``shared="subject"`` or ``"task"``): one joint fit over all segments of a subject
(or task); each segment's row then points at the group's JSON, under the catalog model name
``<model>:shared-<kind>``.
"""

from __future__ import annotations

import contextlib
import json
import re
import signal
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Literal

import numpy as np

from ..configs import ArmcapError, CostWeights, IocConfig, jsonable
from ..datasets import Catalog, IocFitTrajectories, Progress, write_ioc_fit, write_text_atomic
from ._bilevel import ReferenceMotion
from ._features import weights_dict
from ._reference import SegmentReferenceError, reference_from_segment

__all__ = ["BatchError", "BatchSummary", "FitOutcome", "run_batch"]

#: Catalog statuses that a later run skips (``failed`` only without ``retry_failed``).
DONE_STATUSES = ("converged", "not_converged", "failed")
_DEFAULT_FREE = ("energy", "geodesic", "hand_acceleration")


class BatchError(ArmcapError, RuntimeError):
    """A batch that cannot start (no catalogued segments, no cluster at the scheduler)."""


@dataclass(frozen=True, slots=True)
class FitOutcome:
    """One finished fit of a batch.

    Attributes
    ----------
    key : str
        ``"<session>#<index>"`` or ``"shared-<kind>:<group>"``.
    segments : tuple of (str, int)
        (session path relative to the root, segment index) of every reference.
    status : str
        ``converged``, ``not_converged``, ``failed`` or ``error``.
    reason : str
    loss : float
    weights : mapping of str to float
    result_path : str
        The JSON summary, relative to the root ("" when nothing was written).
    seconds : float
        Wall time of the fit in its worker.
    """

    key: str
    segments: tuple[tuple[str, int], ...]
    status: str
    reason: str
    loss: float
    weights: Mapping[str, float]
    result_path: str
    seconds: float


@dataclass(frozen=True, slots=True)
class BatchSummary:
    """What one :func:`run_batch` call did.

    Attributes
    ----------
    model : str
        Catalog model name (``yumi``, ``human``, ``yumi:shared-subject``, ...).
    total : int
        Fits the batch consists of (done before, or to do).
    skipped : int
        Fits found done in the catalog.
    outcomes : tuple of FitOutcome
        Fits finished by this call, in completion order.
    interrupted : bool
        Stopped by Ctrl-C (KeyboardInterrupt) before every fit finished.
    seconds : float
    unreadable : tuple of str
        Sessions (paths under the root) that the catalog lists as corrupt: nothing of
        theirs was fitted (``armcap dataset validate`` says why).
    """

    model: str
    total: int
    skipped: int
    outcomes: tuple[FitOutcome, ...]
    interrupted: bool
    seconds: float
    unreadable: tuple[str, ...] = ()

    @property
    def failed(self) -> int:
        return sum(o.status in ("failed", "error") for o in self.outcomes)

    def to_json(self) -> dict[str, Any]:
        """Plain JSON values (a NaN loss as None), the outcomes in completion order."""
        summary = {
            "model": self.model,
            "total": self.total,
            "skipped": self.skipped,
            "interrupted": self.interrupted,
            "seconds": self.seconds,
            "failed": self.failed,
            "unreadable": list(self.unreadable),
            "outcomes": [
                {
                    "key": o.key,
                    "segments": [list(s) for s in o.segments],
                    "status": o.status,
                    "reason": o.reason,
                    "loss": o.loss,
                    "weights": dict(o.weights),
                    "result_path": o.result_path,
                    "seconds": o.seconds,
                }
                for o in self.outcomes
            ],
        }
        return dict(jsonable(summary))


@dataclass(frozen=True, slots=True)
class _Task:
    key: str
    segments: tuple[tuple[str, int], ...]
    labels: tuple[str, ...]
    references: tuple[ReferenceMotion, ...]
    result_path: str  # relative to the root, no suffix
    meta: Mapping[str, str] = field(default_factory=dict)


# -- the worker side ------------------------------------------------------------------------

_CACHE: dict[Any, Any] = {}


def _problem(config: IocConfig, terms: tuple[str, ...]) -> Any:
    """The (functions, ocp) of this process for a config, built once."""
    key = (config, terms)
    if key not in _CACHE:
        from ._arms import arm_model_functions
        from ._ocp import prepare_ocp

        fns = arm_model_functions(config)
        _CACHE[key] = (fns, prepare_ocp(fns, config=config, terms=terms))
    return _CACHE[key]


def _ignore_sigint() -> None:
    """Pool initialiser: Ctrl-C is the parent's to handle (it then stops the workers)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def fit_task_payload(
    references: Sequence[ReferenceMotion],
    config: IocConfig,
    free: tuple[str, ...],
    initial: Mapping[str, float],
    method: str | None,
) -> dict[str, Any]:
    """Fit references jointly and return the result as plain data (picklable, JSON-able).

    Never raises: an exception while fitting becomes ``status = "failed"`` with its text.
    """
    tic = time.perf_counter()
    try:
        from ._bilevel import fit_weights, sample_trajectory

        terms = tuple(n for n, v in initial.items() if v > 0.0)
        fns, ocp = _problem(config, terms)
        fit = fit_weights(ocp, references, free=free, initial=initial, method=method)  # type: ignore[arg-type]
        refs = []
        seeds = fit.end_seeds or (None,) * len(references)
        for ref, result, seeded in zip(references, fit.results, seeds, strict=bool(fit.results)):
            t = np.asarray(result.t_s)
            _, _, psi = sample_trajectory(result, fns, t / result.duration_s)
            joints = np.array(fns.joint_positions.map(len(t))(result.q_rad.T))
            points = np.concatenate(
                [joints.reshape(3, len(t), -1).transpose(1, 2, 0), result.tcp_positions_m[:, None]],
                axis=1,
            )
            refs.append(
                {
                    "name": ref.name,
                    "converged": result.converged,
                    "iterations": result.iterations,
                    "model_duration_s": result.duration_s,
                    "reference_duration_s": ref.duration_s,
                    "duration_error_s": result.duration_s - ref.duration_s,
                    "contributions": dict(result.contributions),
                    "ends_seeded_from": seeded,
                    "terms": dict(result.terms),
                    "arrays": {
                        "model_t_s": t,
                        "model_tcp_positions_m": np.asarray(result.tcp_positions_m),
                        "model_tcp_rotations": np.asarray(result.tcp_rotations),
                        "model_arm_angle_rad": psi,
                        "model_arm_points_m": points,
                        "model_q_rad": np.asarray(result.q_rad),
                    },
                }
            )
        ident = fit.identifiability
        return {
            "status": "converged" if fit.converged else ("not_converged" if refs else "failed"),
            "reason": fit.message,
            "weights": dict(fit.weights),
            "rmse": dict(fit.rmse),
            "loss": fit.loss,
            "evaluations": fit.evaluations,
            "seconds": time.perf_counter() - tic,
            "method": fit.method,
            "joint_names": list(fns.joint_names),
            "identifiability": None
            if ident is None
            else {
                "free": list(ident.free),
                "singular_values": ident.singular_values.tolist(),
                "directions": ident.directions.tolist(),
                "determined": list(ident.determined),
                "summary": ident.describe(),
            },
            "references": refs,
        }
    except Exception as exc:  # a failed fit is a result, never a crash of the batch
        return {
            "status": "failed",
            "reason": f"{type(exc).__name__}: {exc}",
            "weights": dict(initial),
            "rmse": {},
            "loss": float("nan"),
            "evaluations": 0,
            "seconds": time.perf_counter() - tic,
            "method": method or config.fit_method,
            "joint_names": [],
            "identifiability": None,
            "references": [],
        }


# -- the parent side ------------------------------------------------------------------------


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name) or "_"


def _write_results(root: Path, task: _Task, payload: Mapping[str, Any], model: str) -> str:
    """Write the npz of every segment and the JSON of the fit; returns the JSON's path."""
    json_rel = f"{task.result_path}.json"
    refs_out = []
    shared = len(task.segments) > 1 or task.key.startswith("shared-")
    n = len(task.segments)
    outs = payload["references"] or [None] * n
    references = task.references if len(task.references) == n else [None] * n
    for (session, index), label, ref, out in zip(
        task.segments, task.labels, references, outs, strict=True
    ):
        entry: dict[str, Any] = {"session": session, "segment": index, "label": label}
        if out is not None and ref is not None:
            entry.update({k: v for k, v in out.items() if k != "arrays"})
            stem = Path(session).with_suffix("").as_posix()
            npz_rel = (
                f"{task.result_path}/{stem}/seg{index:03d}.npz"
                if shared
                else f"{task.result_path}.npz"
            )
            fit = IocFitTrajectories(
                reference_t_s=ref.s * ref.duration_s,
                reference_tcp_positions_m=ref.tcp_positions_m,
                reference_arm_angle_rad=ref.arm_angle_rad,
                joint_names=tuple(payload["joint_names"]),
                weights=payload["weights"],
                converged=payload["status"] == "converged",
                message=str(payload["reason"]),
                label=f"{model} fit of {label}",
                **out["arrays"],
            )
            write_ioc_fit(root / npz_rel, fit)  # atomic, its folder made
            entry["npz"] = npz_rel
        refs_out.append(entry)
    summary = {
        "format": "armcap.ioc_batch_fit",
        "version": 1,
        "model": model,
        "key": task.key,
        **dict(task.meta),
        **{k: v for k, v in payload.items() if k != "references"},
        "references": refs_out,
    }
    write_text_atomic(root / json_rel, json.dumps(jsonable(summary), indent=2, sort_keys=False))
    return json_rel


def _tasks(
    cat: Catalog,
    root: Path,
    config: IocConfig,
    model_key: str,
    shared: str | None,
    retry_failed: bool,
) -> tuple[list[tuple[str, list[tuple[str, int, str, str]]]], int]:
    """Groups of (session, index, subject, task) still to fit, and the count of done ones."""
    sessions = {s.path: s for s in cat.sessions(status="ok")}
    done_rows = {(r.session, r.seg_index): r for r in cat.ioc_results(model=model_key)}
    skip = set(DONE_STATUSES) - ({"failed"} if retry_failed else set())
    groups: dict[str, list[tuple[str, int, str, str]]] = {}
    for seg in cat.segments():
        info = sessions.get(seg.session)
        if info is None:
            continue
        item = (seg.session, seg.seg_index, info.subject, info.task)
        if shared is None:
            groups[f"{seg.session}#{seg.seg_index}"] = [item]
        else:
            name = (info.subject if shared == "subject" else info.task) or "unnamed"
            groups.setdefault(f"shared-{shared}:{name}", []).append(item)
    todo, done = [], 0
    for key, items in groups.items():
        path = _result_path(config.model, key, items, shared)
        rows = [done_rows.get((s, i)) for s, i, _, _ in items]
        if all(
            r is not None
            and r.status in skip
            and (shared is None or r.result_path == f"{path}.json")
            for r in rows
        ):
            done += 1
        else:
            todo.append((key, items))
    return todo, done


def _result_path(
    model: str, key: str, items: list[tuple[str, int, str, str]], shared: str | None
) -> str:
    if shared is None:
        session, index = items[0][0], items[0][1]
        return f"ioc/{model}/{Path(session).with_suffix('').as_posix()}/seg{index:03d}"
    return f"ioc/{model}/shared-{shared}/{_safe(key.split(':', 1)[1])}"


def _record(
    cat: Catalog,
    model_key: str,
    task: _Task,
    status: str,
    reason: str,
    loss: float,
    weights: Mapping[str, float],
    result_path: str,
) -> None:
    for session, index in task.segments:
        cat.add_ioc_result(
            session,
            index,
            model_key,
            status=status,
            reason=reason,
            cost=loss,
            weights=weights,
            result_path=result_path,
        )


def run_batch(
    root: str | Path,
    *,
    model: Literal["yumi", "human"] | None = None,
    config: IocConfig | None = None,
    workers: int = 1,
    scheduler: str | None = None,
    shared: Literal["subject", "task"] | None = None,
    free: Sequence[str] = _DEFAULT_FREE,
    initial: CostWeights | Mapping[str, float] | None = None,
    method: Literal["bobyqa", "cobyla", "cobyla+bobyqa", "lm"] | None = None,
    retry_failed: bool = False,
    progress: IO[str] | None = None,
    limit: int | None = None,
) -> BatchSummary:
    """Fit every catalogued segment of a dataset root (module docstring).

    Parameters
    ----------
    root : str or Path
        Dataset root (its ``catalog.sqlite`` is updated first).
    model : {"yumi", "human"}, optional
        Overrides ``config.model``.
    config : IocConfig, optional
        Model, OCP, loss, fit and hand-off settings.
    workers : int
        Local processes; 1 fits in this process.
    scheduler : str, optional
        ``tcp://HOST:PORT`` of a running Dask scheduler; ``workers`` is then ignored.
    shared : {"subject", "task"}, optional
        One joint fit per subject (or task) over all its segments.
    free : sequence of str
        Weights to fit.
    initial : CostWeights or mapping, optional
        Starting (and fixed) weights (default ``config.weights``).
    method : str, optional
        Upper-level method (default ``config.fit_method``).
    retry_failed : bool
        Also redo segments whose stored status is ``failed``.
    progress : text stream, optional
        Where the progress bar goes (e.g. ``sys.stderr``); None draws none.
    limit : int, optional
        Fit at most this many (the rest stay to do).

    Returns
    -------
    BatchSummary
        Also when interrupted by Ctrl-C (``interrupted`` is then True).

    Raises
    ------
    BatchError
        The catalog has no segments, or the scheduler cannot be reached.
    """
    import dataclasses

    tic = time.perf_counter()
    root = Path(root)
    config = IocConfig() if config is None else config
    if model is not None:
        config = dataclasses.replace(config, model=model)
    if workers < 1:
        raise ValueError(f"workers: expected >= 1, got {workers}")
    start = weights_dict(config.weights if initial is None else initial)
    free_t = tuple(free)
    model_key = config.model if shared is None else f"{config.model}:shared-{shared}"
    with Catalog(root) as cat:
        cat.update()
        unreadable = tuple(row.path for row in cat.sessions() if row.status != "ok")
        if not cat.segments():
            raise BatchError(
                f"{root}: no segments in the catalog (run armcap dataset segment on the "
                "processed sessions first)"
            )
        todo, skipped = _tasks(cat, root, config, model_key, shared, retry_failed)
        total = len(todo) + skipped
        if limit is not None:
            todo = todo[:limit]
        bar = Progress(total, "fits", progress, done=skipped)
        outcomes: list[FitOutcome] = []

        def finish(task: _Task, payload: Mapping[str, Any]) -> None:
            status = str(payload["status"])
            result_path = ""
            if status != "error":
                result_path = _write_results(root, task, payload, model_key)
            loss = float(payload.get("loss", float("nan")))
            weights = dict(payload.get("weights", {}))
            if status != "error":
                _record(
                    cat, model_key, task, status, str(payload["reason"]), loss, weights, result_path
                )
            outcome = FitOutcome(
                task.key,
                task.segments,
                status,
                str(payload["reason"]),
                loss,
                weights,
                result_path,
                float(payload.get("seconds", 0.0)),
            )
            outcomes.append(outcome)
            bar.advance(failed=status in ("failed", "error"), note=task.key)

        ready = _ready_tasks(root, config, todo, shared, finish, start)
        interrupted = False
        try:
            if scheduler is not None:
                _run_dask(scheduler, ready, config, free_t, start, method, finish)
            elif workers == 1:
                with _interrupt_flag() as flag:
                    for task in ready:
                        payload = fit_task_payload(task.references, config, free_t, start, method)
                        if flag:  # Ctrl-C inside the solver may surface as a failed solve
                            raise KeyboardInterrupt
                        finish(task, payload)
            else:
                _run_pool(workers, ready, config, free_t, start, method, finish)
        except KeyboardInterrupt:
            interrupted = True
        finally:
            bar.close()
    return BatchSummary(
        model_key,
        total,
        skipped,
        tuple(outcomes),
        interrupted,
        time.perf_counter() - tic,
        unreadable,
    )


@contextlib.contextmanager
def _interrupt_flag() -> Iterator[list[bool]]:
    """A list that becomes truthy on Ctrl-C (which still raises KeyboardInterrupt)."""
    import threading

    flag: list[bool] = []
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return

    def handler(signum: int, frame: Any) -> None:
        flag.append(True)
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield flag
    finally:
        signal.signal(signal.SIGINT, previous)


def _ready_tasks(
    root: Path,
    config: IocConfig,
    todo: list[tuple[str, list[tuple[str, int, str, str]]]],
    shared: str | None,
    finish: Callable[[_Task, Mapping[str, Any]], None],
    start: Mapping[str, float],
) -> Iterator[_Task]:
    """Tasks with their references; segments that cannot become one are finished as failed."""
    for key, items in todo:
        path = _result_path(config.model, key, items, shared)
        good: list[tuple[str, int, str, ReferenceMotion]] = []
        for session, index, subject, task_name in items:
            label = f"{session}#{index}"
            meta = {"subject": subject, "task": task_name}
            try:
                ref = reference_from_segment(root / session, index, config=config, label=session)
            except (SegmentReferenceError, ArmcapError, OSError) as exc:
                failed = _Task(
                    label,
                    ((session, index),),
                    (label,),
                    (),
                    _result_path(config.model, label, [(session, index, subject, task_name)], None)
                    if shared is None
                    else f"{path}-failed/{_safe(label)}",
                    meta,
                )
                finish(failed, _failure(str(exc), start))
                continue
            good.append((session, index, label, ref))
        if not good:
            continue
        subject, task_name = items[0][2], items[0][3]
        meta = {}
        if shared != "task":
            meta["subject"] = subject
        if shared != "subject":
            meta["task"] = task_name
        yield _Task(
            key,
            tuple((s, i) for s, i, _, _ in good),
            tuple(label for _, _, label, _ in good),
            tuple(ref for _, _, _, ref in good),
            path,
            meta,
        )


def _failure(reason: str, weights: Mapping[str, float]) -> dict[str, Any]:
    return {
        "status": "failed",
        "reason": reason,
        "weights": dict(weights),
        "rmse": {},
        "loss": float("nan"),
        "evaluations": 0,
        "seconds": 0.0,
        "method": "",
        "joint_names": [],
        "identifiability": None,
        "references": [],
    }


def _error(exc: BaseException, weights: Mapping[str, float]) -> dict[str, Any]:
    out = _failure(f"worker error: {type(exc).__name__}: {exc}", weights)
    out["status"] = "error"
    return out


def _run_pool(
    workers: int,
    tasks: Iterator[_Task],
    config: IocConfig,
    free: tuple[str, ...],
    start: Mapping[str, float],
    method: str | None,
    finish: Callable[[_Task, Mapping[str, Any]], None],
) -> None:
    import multiprocessing

    executor = ProcessPoolExecutor(
        max_workers=workers,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=_ignore_sigint,
    )
    pending: dict[Future[dict[str, Any]], _Task] = {}
    try:
        for task in tasks:
            fut = executor.submit(fit_task_payload, task.references, config, free, start, method)
            pending[fut] = task
        for fut in as_completed(pending):
            task = pending[fut]
            try:
                payload = fut.result()
            except Exception as exc:  # a lost worker process (BrokenProcessPool), pickling
                payload = _error(exc, start)
            finish(task, payload)
    except BaseException:
        for fut in pending:
            fut.cancel()
        processes = list(getattr(executor, "_processes", {}).values())
        executor.shutdown(wait=False, cancel_futures=True)
        for proc in processes:
            with contextlib.suppress(Exception):
                proc.terminate()
        for proc in processes:
            with contextlib.suppress(Exception):
                proc.join(timeout=5)
        raise
    executor.shutdown(wait=True)


def _import_distributed() -> Any:
    try:
        import distributed
    except ImportError:
        raise BatchError(
            "--scheduler needs Dask distributed: pip install 'armcap[cluster]' "
            "(or pip install 'dask[distributed]')"
        ) from None
    return distributed


def _run_dask(
    scheduler: str,
    tasks: Iterator[_Task],
    config: IocConfig,
    free: tuple[str, ...],
    start: Mapping[str, float],
    method: str | None,
    finish: Callable[[_Task, Mapping[str, Any]], None],
) -> None:
    distributed = _import_distributed()
    try:
        client = distributed.Client(scheduler, timeout="10s")
    except (OSError, TimeoutError) as exc:
        raise BatchError(f"no Dask scheduler at {scheduler}: {exc}") from None
    pending: dict[Any, _Task] = {}
    try:
        for task in tasks:
            fut = client.submit(
                fit_task_payload, task.references, config, free, start, method, pure=False
            )
            pending[fut] = task
        for fut in distributed.as_completed(list(pending)):
            task = pending[fut]
            try:
                payload = fut.result()
            except Exception as exc:  # KilledWorker, lost connection
                payload = _error(exc, start)
            finish(task, payload)
    except BaseException:
        with contextlib.suppress(Exception):
            client.cancel(list(pending))
        raise
    finally:
        with contextlib.suppress(Exception):
            client.close()
