"""Batch IOC throughput: fits per minute on 1 and 2 local workers and on a Dask LocalCluster.

Run: ``python tests/benchmarks/bench_batch.py [--fits N] [--knots K]``. One synthetic dataset
root (human-model reaches with the thesis's weights, exact truth) is copied per run, and the
same fits are timed side by side: in-process (1 worker), a spawn pool of 2 workers, and a
``LocalCluster(processes=True, n_workers=2, threads_per_worker=1)`` on 127.0.0.1. Wall times
include starting the workers (spawn and the first casadi build per worker), as a user sees it.
The Dask overhead per task is the cluster's wall time minus the pool's, per fit, and separately
the round trip of a trivial task.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING, Literal, TypedDict

import numpy as np

if TYPE_CHECKING:
    from armcap.ioc import OcpResult

THESIS = {"time": 1.0, "energy": 0.02, "geodesic": 0.97, "hand_acceleration": 0.52}


class _FitOptions(TypedDict):
    free: tuple[str, ...]
    initial: dict[str, float]
    method: Literal["bobyqa", "cobyla", "cobyla+bobyqa", "lm"]


def _noop(x: int) -> int:
    return x


def _make_root(root: Path, n_fits: int, knots: int) -> None:
    from armcap.configs import IocConfig
    from armcap.ioc import TcpTarget, arm_model_functions, prepare_ocp, write_motion_dataset

    cfg = IocConfig(model="human", n_knots=knots, human_reference_orientation=True)
    fns = arm_model_functions(cfg)
    ocp = prepare_ocp(fns, config=cfg)
    rng = np.random.default_rng(7)
    q0 = fns.natural_q_rad
    results: list[OcpResult] = []
    while len(results) < n_fits:
        dq = np.deg2rad(rng.uniform([-25, -5, -15, 15, -10, 0, 0], [5, 25, 15, 45, 10, 0, 0]))
        r = ocp.solve(TcpTarget.from_joints(fns, q0), TcpTarget.from_joints(fns, q0 + dq), THESIS)
        if r.converged:
            results.append(r)
    for i in range(0, n_fits, 2):
        folder = root / f"s{i // 2:02d}"
        folder.mkdir(parents=True)
        write_motion_dataset(
            folder / "reach.mcap", results[i : i + 2], fns, cfg, subject=folder.name, task="reach"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--fits", type=int, default=8)
    parser.add_argument("--knots", type=int, default=12)
    args = parser.parse_args()

    from armcap.configs import IocConfig
    from armcap.ioc import run_batch

    cfg = IocConfig(
        model="human",
        n_knots=args.knots,
        human_reference_orientation=True,
        reference_samples=30,
        fit_max_evals=30,
        fit_xtol_log=1e-2,
    )
    fit: _FitOptions = {
        "free": ("hand_acceleration",),
        "initial": dict(THESIS, hand_acceleration=0.52 * 1.3),
        "method": "cobyla",
    }
    with tempfile.TemporaryDirectory() as tmp:
        source = Path(tmp) / "source"
        _make_root(source, args.fits, args.knots)

        def timed(
            name: str, *, workers: int = 1, scheduler: str | None = None
        ) -> tuple[float, dict[str, float]]:
            root = Path(tmp) / name
            shutil.copytree(source, root)
            tic = time.perf_counter()
            summary = run_batch(root, config=cfg, workers=workers, scheduler=scheduler, **fit)
            wall = time.perf_counter() - tic
            weights = {o.key: o.weights["hand_acceleration"] for o in summary.outcomes}
            assert len(summary.outcomes) == args.fits and summary.failed == 0
            per_fit = np.mean([o.seconds for o in summary.outcomes])
            print(
                f"{name:<22} {wall:7.1f} s  {60 * args.fits / wall:6.1f} fits/min  "
                f"(mean fit {per_fit:.2f} s in its worker)"
            )
            return wall, weights

        print(f"{args.fits} fits of one free weight, {args.knots} knots, human model")
        one, w1 = timed("1 worker (in-process)", workers=1)
        two, w2 = timed("2 local workers", workers=2)
        from distributed import Client, LocalCluster

        tic = time.perf_counter()
        with LocalCluster(  # type: ignore[no-untyped-call]  # distributed: untyped __init__
            processes=True,
            n_workers=2,
            threads_per_worker=1,
            host="127.0.0.1",
            dashboard_address=None,
        ) as cluster:
            start_s = time.perf_counter() - tic
            dask, wd = timed("Dask LocalCluster (2)", scheduler=cluster.scheduler_address)
            with Client(cluster.scheduler_address) as client:  # type: ignore[no-untyped-call]
                client.submit(_noop, 0, pure=False).result()
                tic = time.perf_counter()
                n = 200
                client.gather([client.submit(_noop, i, pure=False) for i in range(n)])
                trivial = (time.perf_counter() - tic) / n
        same = all(abs(w1[k] - w2[k]) < 1e-9 and abs(w1[k] - wd[k]) < 1e-9 for k in w1)
        print(f"speed-up 2 workers / 1: {one / two:.2f}x (target >= 1.8x)")
        print(f"speed-up Dask (2) / 1: {one / dask:.2f}x; cluster start {start_s:.1f} s")
        print(
            f"Dask overhead per fit vs the pool: {(dask - two) / args.fits * 1e3:+.0f} ms; "
            f"trivial-task round trip {trivial * 1e3:.1f} ms"
        )
        print(f"same weights on every path: {same}")


if __name__ == "__main__":
    main()
