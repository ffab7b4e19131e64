"""Do the thesis's qualitative findings hold on armcap's models? (method.md, chapter 5)

Run: ``python tests/benchmarks/bench_thesis_findings.py [--model yumi|human] [--knots 30]``.

1. Optimal motions have asymmetric bell-shaped TCP speed profiles: for a few reaches at the
   thesis's final YuMi weights, the speed profile over t / T is unimodal (one peak, zero at both
   ends), and asymmetric: read as a distribution over t / T, its centroid is off the middle by
   >= 0.01 or its skewness has a magnitude >= 0.05 (the peak itself lies on a knot, since the
   joint speeds are piecewise linear, so its position is only known to the knot spacing).
2. Energy and geodesic weights barely change the duration: sweep each over a 16x range (the
   others fixed) and compare the relative spread of T with that of a 16x sweep of the
   hand-acceleration weight; "barely" = less than a third of it.
3. Time and hand acceleration counteract: T grows with alpha_xdd / alpha_T (monotonically); with
   time and hand acceleration alone, T + a int |xdd|^2 dt scales as T* ~ (a)^(1/4) (the integral
   scales as T^-3); the fitted slope of log T over log(alpha_xdd / alpha_T) is printed.

Each sweep warm-starts from its previous solution. Prints one line per finding with HOLDS or
DOES NOT HOLD.
"""

from __future__ import annotations

import argparse
import time
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
from armcap.configs import IocConfig
from armcap.ioc import (
    TcpTarget,
    arm_model_functions,
    optimal_motion,
    prepare_ocp,
    tcp_speed_profile,
)

if TYPE_CHECKING:
    from armcap.ioc import ArmFunctions, OcpResult, PointToPointOcp

THESIS = {"time": 1.0, "energy": 0.02, "geodesic": 0.97, "hand_acceleration": 0.52}
DOWN = np.diag([1.0, -1.0, -1.0])
#: (start, end) TCP positions in the base frame, m, per model.
REACHES = {
    "yumi": (
        ((0.35, -0.20, 0.25), (0.30, -0.45, 0.35)),
        ((0.45, -0.10, 0.30), (0.30, -0.35, 0.15)),
        ((0.25, -0.40, 0.20), (0.45, -0.15, 0.40)),
    ),
    "human": (
        ((0.25, -0.35, 0.25), (0.35, -0.10, 0.35)),
        ((0.40, -0.20, 0.10), (0.20, -0.40, 0.30)),
        ((0.30, -0.30, 0.35), (0.45, -0.05, 0.10)),
    ),
}
FACTORS = np.array([0.25, 0.5, 1.0, 2.0, 4.0])


def _targets(
    model: str, pair: tuple[tuple[float, float, float], tuple[float, float, float]]
) -> tuple[TcpTarget, TcpTarget]:
    rot = DOWN if model == "yumi" else None
    return TcpTarget(np.array(pair[0]), rot), TcpTarget(np.array(pair[1]), rot)


def speed_shape(fns: ArmFunctions, result: OcpResult, n: int = 401) -> dict[str, float]:
    """Peak position, skewness and number of local maxima of the TCP speed over t / T."""
    s = np.linspace(0.0, 1.0, n)
    _, v = tcp_speed_profile(fns, optimal_motion(result, s * result.duration_s))
    w = v / np.trapezoid(v, s)
    mu = np.trapezoid(s * w, s)
    sd = np.sqrt(np.trapezoid((s - mu) ** 2 * w, s))
    skew = np.trapezoid((s - mu) ** 3 * w, s) / sd**3
    inner = v[1:-1]
    is_peak = (inner > v[:-2]) & (inner >= v[2:]) & (inner > 0.05 * v.max())
    idx = np.flatnonzero(is_peak) + 1
    dip = 0.0  # deepest valley between two peaks, relative to the lower of them
    for a, b in zip(idx[:-1], idx[1:], strict=True):
        dip = max(dip, 1.0 - v[a : b + 1].min() / min(v[a], v[b]))
    return {
        "peak": float(s[np.argmax(v)]),
        "centroid": float(mu),
        "skew": float(skew),
        "peaks": len(idx),
        "dip": float(dip),
        "end_speed": float(max(v[0], v[-1]) / v.max()),
    }


def sweep(
    ocp: PointToPointOcp,
    start: TcpTarget,
    end: TcpTarget,
    name: str,
    values: npt.NDArray[np.float64],
) -> list[OcpResult]:
    out: list[OcpResult] = []
    prev: OcpResult | None = None
    for value in values:
        w = dict(THESIS, **{name: float(value)})
        r = ocp.solve(start, end, w, initial=prev)
        if not r.converged:
            r = ocp.solve(start, end, w)
        out.append(r)
        prev = r if r.converged else prev
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--model", choices=("yumi", "human"), default="yumi")
    parser.add_argument("--knots", type=int, default=30)
    args = parser.parse_args()
    cfg = IocConfig(model=args.model, n_knots=args.knots)
    fns = arm_model_functions(cfg)
    ocp = prepare_ocp(fns, config=cfg)
    tic = time.perf_counter()
    verdict = {True: "HOLDS", False: "DOES NOT HOLD"}

    print(f"model {args.model}, {args.knots} knots, weights {THESIS}")
    print("\n1. speed profiles at the thesis weights")
    shapes, solved = [], []
    for i, pair in enumerate(REACHES[args.model]):
        r = ocp.solve(*_targets(args.model, pair), THESIS)
        if not r.converged:
            print(f"  reach {i}: no solution ({r.message})")
            continue
        solved.append(pair)
        sh = speed_shape(fns, r)
        shapes.append(sh)
        print(
            f"  reach {i}: T {r.duration_s:.3f} s, peak at t/T {sh['peak']:.3f}, centroid "
            f"{sh['centroid']:.3f}, skewness {sh['skew']:+.3f}, {sh['peaks']} peak(s) (dip "
            f"{100 * sh['dip']:.1f} %), end speed {sh['end_speed']:.1e} of peak"
        )
    bell = all(sh["peaks"] == 1 and sh["end_speed"] < 1e-6 for sh in shapes)
    asym = all(abs(sh["centroid"] - 0.5) >= 0.01 or abs(sh["skew"]) >= 0.05 for sh in shapes)
    print(f"  bell-shaped (one peak, rest at both ends): {verdict[bool(shapes) and bell]}")
    print(
        "  asymmetric (centroid off t/T = 0.5 by >= 0.01 or |skew| >= 0.05; the peak itself "
        f"sits on a knot): {verdict[bool(shapes) and asym]}"
    )

    print("\n2. duration under weight sweeps (x0.25 .. x4 of the thesis weight), first reach")
    start, end = _targets(args.model, solved[0])
    spreads = {}
    for name in ("energy", "geodesic", "hand_acceleration"):
        results = sweep(ocp, start, end, name, THESIS[name] * FACTORS)
        t = np.array([r.duration_s if r.converged else np.nan for r in results])
        spreads[name] = float((np.nanmax(t) - np.nanmin(t)) / np.nanmedian(t))
        print(
            f"  {name:>17}: T = "
            + ", ".join(f"{v:.3f}" for v in t)
            + f" s; spread {100 * spreads[name]:.1f} % of T"
        )
    barely = max(spreads["energy"], spreads["geodesic"]) < spreads["hand_acceleration"] / 3
    print(
        "  energy and geodesic barely change T (spread < 1/3 of hand acceleration's): "
        + verdict[barely]
    )

    print("\n3. time against hand acceleration: T over alpha_xdd / alpha_T, first reach")
    ratios = 0.52 * np.array([0.125, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0])
    results = sweep(ocp, start, end, "hand_acceleration", ratios)
    t = np.array([r.duration_s if r.converged else np.nan for r in results])
    ok = np.isfinite(t)
    slope = float(np.polyfit(np.log(ratios[ok]), np.log(t[ok]), 1)[0])
    for a, v in zip(ratios, t, strict=True):
        print(f"  alpha_xdd / alpha_T = {a:.3f}: T = {v:.3f} s")
    only = []
    prev = None
    for a in ratios:
        r = ocp.solve(start, end, {"time": 1.0, "hand_acceleration": float(a)}, initial=prev)
        only.append(r.duration_s if r.converged else np.nan)
        prev = r if r.converged else prev
    only_t = np.array(only)
    good = np.isfinite(only_t)
    slope_only = float(np.polyfit(np.log(ratios[good]), np.log(only_t[good]), 1)[0])
    print(
        f"  slope d log T / d log(alpha_xdd / alpha_T): {slope:.3f} with energy and geodesic, "
        f"{slope_only:.3f} with time and hand acceleration alone (scaling argument: 0.25)"
    )
    monotone = bool(np.all(np.diff(t[ok]) > 0))
    print(f"  T grows with alpha_xdd / alpha_T (they counteract): {verdict[monotone]}")
    print(f"\n{time.perf_counter() - tic:.1f} s")


if __name__ == "__main__":
    main()
