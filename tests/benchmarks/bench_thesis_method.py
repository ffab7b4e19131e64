"""The thesis's forward method (SciPy re-implementation) against armcap's OCP on one YuMi reach.

Run: ``python tests/benchmarks/bench_thesis_method.py [--max-iter 200] [--compile]``. The thesis
method: SLSQP with finite-difference gradients over direct multiple shooting, RK45 (solve_ivp)
segments, five control nodes with pchip interpolation (ioc/_thesis_method.py). Both start from
the same guess (IK of the end poses from the natural pose, minimum-jerk in between, T = 1 s) and
both costs are evaluated by the same dense quadrature with the exact |x| (``dense_cost``). CPU
time by ``time.process_time`` on one thread. ``bench_ocp.py`` runs this comparison too, beside
the other speed targets.
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core

import time  # noqa: E402
from typing import TYPE_CHECKING  # noqa: E402

import numpy as np  # noqa: E402
from armcap.configs import IocConfig  # noqa: E402
from armcap.ioc import COST_TERMS, TcpTarget, arm_model_functions, prepare_ocp  # noqa: E402
from armcap.ioc._thesis_method import (  # noqa: E402
    dense_cost,
    ocp_trajectory,
    solve_thesis_method,
)

if TYPE_CHECKING:
    from armcap.ioc import PointToPointOcp

DOWN = np.diag([1.0, -1.0, -1.0])
START = TcpTarget(np.array([0.35, -0.20, 0.25]), DOWN)
END = TcpTarget(np.array([0.30, -0.45, 0.35]), DOWN)


def compare(ocp: PointToPointOcp, *, max_iter: int, repeat: int = 3) -> dict[str, float]:
    """Solve START -> END both ways; print and return CPU times, costs and the speed ratio."""
    fns = ocp.functions
    cfg = ocp.config
    alpha = {n: getattr(cfg.weights, n) / getattr(cfg.scales, n) for n in COST_TERMS}
    ours_cpu = []
    for _ in range(repeat):
        tic = time.process_time()
        ours = ocp.solve(START, END)
        ours_cpu.append(time.process_time() - tic)
    ours_s = float(np.median(ours_cpu))
    ours_cost = dense_cost(
        fns, ocp_trajectory(ours), ours.duration_s, alpha, breaks=len(ours.t_s) - 1
    )
    _, q0, _ = ocp.inverse_kinematics(START, fns.natural_q_rad)
    _, q1, _ = ocp.inverse_kinematics(END, fns.natural_q_rad)
    thesis = solve_thesis_method(
        fns,
        START,
        END,
        alpha,
        q_start_rad=q0,
        q_end_rad=q1,
        duration_guess_s=cfg.t_guess_s,
        t_bounds_s=(cfg.t_min_s, cfg.t_max_s),
        tanh_mu=cfg.tanh_mu,
        max_iter=max_iter,
    )
    thesis_cost = dense_cost(fns, thesis.trajectory, thesis.duration_s, alpha)
    ratio = thesis.cpu_s / ours_s
    print(
        f"ours   : {ours_s:8.3f} s CPU (median of {repeat} cold), {ours.iterations} IPOPT "
        f"iterations, T = {ours.duration_s:.4f} s, dense cost {ours_cost:.6f}, end error "
        f"{ours.end_error_m:.1e} m {ours.end_error_rad:.1e} rad, converged {ours.converged}"
    )
    print(
        f"thesis : {thesis.cpu_s:8.1f} s CPU, {thesis.iterations} SLSQP iterations, "
        f"{thesis.simulations} shooting simulations, T = {thesis.duration_s:.4f} s, dense cost "
        f"{thesis_cost:.6f}, end error {thesis.end_error_m:.1e} m {thesis.end_error_rad:.1e} rad "
        f"(end speed {thesis.end_speed_rad_s:.1e} rad/s), converged {thesis.converged} "
        f"({thesis.message})"
    )
    met = ratio >= 50.0 and ours_cost <= thesis_cost * (1 + 1e-6)
    print(
        f"ratio  : ours {ratio:.0f}x faster, cost ours/thesis {ours_cost / thesis_cost:.4f} "
        f"-> target (>= 50x, same or lower cost) {'MET' if met else 'NOT MET'}"
    )
    return {
        "ours_s": ours_s,
        "thesis_s": thesis.cpu_s,
        "ratio": ratio,
        "ours_cost": ours_cost,
        "thesis_cost": thesis_cost,
        "met": float(met),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--knots", type=int, default=21)
    parser.add_argument("--max-iter", type=int, default=200, help="SLSQP iteration limit")
    parser.add_argument("--compile", action="store_true", help="armcap with casadi_compile")
    args = parser.parse_args()
    cfg = IocConfig(model="yumi", n_knots=args.knots, casadi_compile=args.compile)
    ocp = prepare_ocp(arm_model_functions(cfg), config=cfg)
    ocp.solve(START, END)  # build the solver outside the timing
    compare(ocp, max_iter=args.max_iter)


if __name__ == "__main__":
    main()
