"""Speed targets of the IOC issue, side by side in one run (YuMi, 20 intervals, one core).

Run: ``python tests/benchmarks/bench_ocp.py [--knots 21] [--repeat 5] [--thesis-max-iter 200]
[--quick] [--sections 1234]``. CPU time by ``time.process_time`` with one thread (the machine
may be shared; wall time is printed for reference only). Prints, each with its ratio and whether
the target is met:

1. one cold lower-level solve: casadi's own Hessian of the mapped intervals (the starting point),
   the structured derivatives in casadi's virtual machine (``casadi_compile = false``, as
   without a C compiler), compiled with gcc -O0 (the default) and -O1; IPOPT iterations,
   Hessian nonzeros, share of the time per derivative; a limited-memory (quasi-Newton)
   Hessian and a looser tolerance for comparison; warm starts.
   Target: median <= 0.3 s cold.
2. slack against tanh energy from several starts (duration guesses and IK seeds).
3. the thesis's method re-implemented with SciPy (``bench_thesis_method.py``) against ours on
   the same problem. Target: >= 50x faster to the same or lower cost.
4. one bilevel fit of three free weights (energy, geodesic, hand acceleration) to one motion with
   its identifiability report, for every upper-level method (NLopt's derivative-free ones and
   "lm", Gauss-Newton with the exact loss Jacobian from the NLP sensitivities). Target: <= 30 s.
"""

from __future__ import annotations

import argparse
import dataclasses
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core

import statistics  # noqa: E402
import time  # noqa: E402
from typing import TYPE_CHECKING, Literal, TypedDict  # noqa: E402

import numpy as np  # noqa: E402
from armcap.configs import CostWeights, IocConfig  # noqa: E402
from armcap.ioc import (  # noqa: E402
    COST_TERMS,
    ReferenceMotion,
    TcpTarget,
    arm_model_functions,
    fit_weights,
    prepare_ocp,
)
from bench_thesis_method import compare  # noqa: E402

if TYPE_CHECKING:
    from armcap.ioc import ArmFunctions, OcpResult, PointToPointOcp

DOWN = np.diag([1.0, -1.0, -1.0])
START = TcpTarget(np.array([0.35, -0.20, 0.25]), DOWN)
END = TcpTarget(np.array([0.30, -0.45, 0.35]), DOWN)
THESIS = {"time": 1.0, "energy": 0.02, "geodesic": 0.97, "hand_acceleration": 0.52}


class _ConfigOptions(TypedDict, total=False):
    structured_hessian: bool
    casadi_compile: bool
    casadi_compile_level: int
    ipopt_tol: float


def exact_cost(result: OcpResult) -> float:
    w = CostWeights()
    cost: float = sum(getattr(w, n) * result.terms[n] for n in COST_TERMS)
    return cost


def cold(ocp: PointToPointOcp, repeat: int) -> tuple[float, float, OcpResult, dict[str, float]]:
    """Median CPU and wall s of cold solves (solver built beforehand), last result, stats."""
    cpu, wall = [], []
    for _ in range(repeat):
        tic, tic_wall = time.process_time(), time.perf_counter()
        r = ocp.solve(START, END)
        cpu.append(time.process_time() - tic)
        wall.append(time.perf_counter() - tic_wall)
    stats = ocp._structure(True, True).solver.stats()  # noqa: SLF001
    return statistics.median(cpu), statistics.median(wall), r, stats


def built(cfg: IocConfig, fns: ArmFunctions) -> tuple[PointToPointOcp, float]:
    """Prepared OCP with its solver built; CPU s of the build including the C compiler's
    (a child process: 0 when the compiled library is already cached)."""
    tic, children = time.process_time(), os.times()
    ocp = prepare_ocp(fns, config=cfg)
    ocp._structure(True, True)  # noqa: SLF001 - build the solver (and compile) outside timing
    after = os.times()
    compiler = (after.children_user - children.children_user) + (
        after.children_system - children.children_system
    )
    return ocp, time.process_time() - tic + compiler


def section_solve(args: argparse.Namespace, fns: ArmFunctions) -> tuple[PointToPointOcp, float]:
    print(f"== 1. one cold lower-level solve (YuMi, {args.knots - 1} intervals) ==")
    variants: list[tuple[str, _ConfigOptions]] = [
        ("casadi Hessian (start)", {"structured_hessian": False, "casadi_compile": False}),
        ("structured, casadi VM", {"casadi_compile": False}),
        ("compiled -O0 (default)", {}),
        ("compiled -O1", {"casadi_compile_level": 1}),
    ]
    rows: dict[str, tuple[float, OcpResult, PointToPointOcp]] = {}
    for label, extra in variants:
        cfg = IocConfig(model="yumi", n_knots=args.knots, **extra)
        ocp, build_s = built(cfg, fns)
        cpu, wall, r, st = cold(ocp, args.repeat)
        rows[label] = (cpu, r, ocp)
        nnz = ocp._structure(True, True).solver.get_function("nlp_hess_l").sparsity_out(0).nnz()  # noqa: SLF001, E501
        share = {
            key: st.get(f"t_proc_nlp_{key}", 0.0) / max(cpu, 1e-12)
            for key in ("hess_l", "jac_g", "grad_f")
        }
        print(
            f"{label:24s}: median {cpu:.3f} s CPU ({wall:.3f} s wall), {r.iterations} "
            f"iterations, converged {r.converged}, cost {exact_cost(r):.7f}, T "
            f"{r.duration_s:.5f} s, build {build_s:.2f} s CPU, Hessian nnz {nnz}, CPU share "
            + ", ".join(f"{k} {100 * v:.0f} %" for k, v in share.items())
        )
    base = rows["casadi Hessian (start)"][0]
    for label in list(rows)[1:]:
        print(f"  speed-up {label}: {base / rows[label][0]:.1f}x")
    best_cpu, best_r, best_ocp = rows["compiled -O0 (default)"]
    print(
        f"  target median <= 0.3 s cold: default config (compiled -O0) {best_cpu:.3f} s "
        f"{'MET' if best_cpu <= 0.3 else 'NOT MET'}; -O1 {rows['compiled -O1'][0]:.3f} s; "
        f"without a C compiler (casadi VM) {rows['structured, casadi VM'][0]:.3f} s "
        f"{'MET' if rows['structured, casadi VM'][0] <= 0.3 else 'NOT MET'}"
    )
    others: tuple[tuple[str, _ConfigOptions], ...] = (
        ("tol 1e-4 (constr 1e-6)", {"ipopt_tol": 1e-4}),
        ("limited-memory Hessian", {}),
    )
    for label, extra in others:
        cfg = IocConfig(model="yumi", n_knots=args.knots, **extra)
        ocp, _ = built(cfg, fns)
        structure = ocp._structure(True, True)  # noqa: SLF001
        if label.startswith("limited"):
            import casadi as ca

            opts = {
                k: v
                for k, v in structure._opts.items()
                if k != "hess_lag"  # noqa: SLF001
            }
            opts.update({"ipopt.hessian_approximation": "limited-memory", "ipopt.max_iter": 300})
            structure.solver = ca.nlpsol("lbfgs", "ipopt", structure._nlp, opts)  # noqa: SLF001
        cpu, _, r, _ = cold(ocp, 1)
        print(
            f"{label:24s}: {cpu:.3f} s CPU, {r.iterations} iterations, converged {r.converged}, "
            f"cost {exact_cost(r):.7f} (difference {exact_cost(r) - exact_cost(best_r):+.1e})"
        )
    warm_cpu = []
    for _ in range(args.repeat):
        tic = time.process_time()
        w = best_ocp.solve(START, END, initial=best_r)
        warm_cpu.append(time.process_time() - tic)
    print(
        f"warm (same weights)     : median {statistics.median(warm_cpu):.3f} s CPU, "
        f"{w.iterations} iterations"
    )
    tic = time.process_time()
    w = best_ocp.solve(START, END, dict(THESIS, hand_acceleration=0.6), initial=best_r)
    print(
        f"warm (weights changed)  : {time.process_time() - tic:.3f} s CPU, {w.iterations} "
        "iterations"
    )
    return best_ocp, best_cpu


def section_slack_tanh(args: argparse.Namespace, fns: ArmFunctions, ocp: PointToPointOcp) -> None:
    print("== 2. slack against tanh energy, several starts ==")
    cfg_tanh = IocConfig(
        model="yumi",
        n_knots=args.knots,
        energy_abs="tanh",
        ipopt_max_iter=args.tanh_max_iter,
    )
    ocp_tanh = prepare_ocp(fns, config=cfg_tanh)
    rng = np.random.default_rng(0)
    seeds = [fns.natural_q_rad] + [
        fns.natural_q_rad + rng.normal(scale=0.2, size=7) for _ in range(2)
    ]
    print("start (T guess, seed) | slack: conv iters CPU cost | tanh: conv iters CPU cost")
    for t_guess in (0.6, 1.0, 2.0):
        for i, seed in enumerate(seeds):
            row = []
            for problem in (ocp, ocp_tanh):
                tic = time.process_time()
                r = problem.solve(
                    START,
                    END,
                    q_start_guess_rad=seed,
                    q_end_guess_rad=seed,
                    duration_guess_s=t_guess,
                )
                row.append(
                    f"{r.converged!s:5} {r.iterations:4d} {time.process_time() - tic:6.2f} s "
                    f"{exact_cost(r):.6f}"
                )
            print(f"T0={t_guess:.1f} seed {i} | " + " | ".join(row))
    slack = ocp.solve(START, END)
    tanh_warm = ocp_tanh.solve(START, END, initial=slack)
    print(
        f"tanh warm-started from slack: converged {tanh_warm.converged}, "
        f"{tanh_warm.iterations} iterations, exact cost {exact_cost(tanh_warm):.6f} vs slack "
        f"{exact_cost(slack):.6f} (difference {exact_cost(tanh_warm) - exact_cost(slack):.2e})"
    )


def section_bilevel(args: argparse.Namespace, fns: ArmFunctions, ocp: PointToPointOcp) -> None:
    print("== 4. bilevel fit, three free weights, one motion, with identifiability ==")
    truth = ocp.solve(START, END, THESIS)
    ref = ReferenceMotion.from_result(truth, fns)
    guess = {"time": 1.0, "energy": 0.02 * 1.3, "geodesic": 0.97 * 0.8, "hand_acceleration": 0.65}
    print(f"truth {THESIS}, start {guess}")
    for method in args.methods:
        cpus: dict[str, float] = {}
        # the inner solves' warm start: the default, then IPOPT's primal-dual warm start
        warm_starts: tuple[Literal["primal", "primal-dual"], ...] = ("primal", "primal-dual")
        for warm in warm_starts:
            config = dataclasses.replace(ocp.config, fit_warm_start=warm)
            tic, tic_wall = time.process_time(), time.perf_counter()
            fit = fit_weights(ocp, [ref], initial=guess, method=method, config=config)
            cpus[warm] = cpu = time.process_time() - tic
            err = max(abs(fit.weights[k] / v - 1) for k, v in THESIS.items())
            print(
                f"{method + ', ' + warm:25s}: {cpu:5.1f} s CPU "
                f"({time.perf_counter() - tic_wall:.1f} s wall), {fit.evaluations} evaluations, "
                f"converged {fit.converged} ({fit.message}), weights "
                + ", ".join(f"{k} {fit.weights[k]:.4f}" for k in THESIS)
                + f" (max relative error {err:.1e}), path RMSE {fit.rmse['path_mm']:.3f} mm, "
                f"target <= 30 s {'MET' if cpu <= 30.0 else 'NOT MET'}"
            )
            if fit.identifiability is not None and warm == "primal":
                for line in fit.identifiability.describe():
                    print(f"    {line}")
        print(f"    primal-dual / primal CPU: {cpus['primal-dual'] / cpus['primal']:.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--knots", type=int, default=21)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--tanh-max-iter", type=int, default=400)
    parser.add_argument("--thesis-max-iter", type=int, default=200)
    parser.add_argument("--methods", nargs="+", default=["bobyqa", "cobyla", "cobyla+bobyqa", "lm"])
    parser.add_argument(
        "--sections", default="1234", help="which sections to run (default all: 1234)"
    )
    parser.add_argument("--quick", action="store_true", help="skip the slack/tanh table")
    args = parser.parse_args()

    cfg = IocConfig(model="yumi", n_knots=args.knots)
    fns = arm_model_functions(cfg)
    if "1" in args.sections:
        ocp, _ = section_solve(args, fns)
    else:
        ocp = prepare_ocp(fns, config=cfg)
    if not args.quick and "2" in args.sections:
        section_slack_tanh(args, fns, ocp)
    if "3" in args.sections:
        print(
            "== 3. the thesis's method (SciPy SLSQP, FD gradients, RK45 shooting, 5 pchip nodes) =="
        )
        compare(ocp, max_iter=args.thesis_max_iter)
    if "4" in args.sections:
        section_bilevel(args, fns, ocp)


if __name__ == "__main__":
    main()
