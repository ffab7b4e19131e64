"""How weight recovery degrades with capture noise on the reference (YuMi, thesis weights).

Run: ``python tests/benchmarks/bench_recovery.py [--knots 10] [--seeds 3] [--levels 0,1,2]``.

References: the two reaches of ``tests/ioc/test_recovery.py``, solved with the thesis's final
YuMi weights T + 0.020 energy + 0.97 geodesic + 0.52 hand acceleration and sampled at 30 points
of t / T. Noise at level L (1 = realistic capture noise, measured for armcap's processed TCP):
TCP positions get an error of RMS norm L x 3 mm (isotropic Gaussian, sigma = L x 3 / sqrt(3) mm
per axis) and the arm angle L x 1 deg (Gaussian), either white (independent per sample) or
smooth (white noise low-passed over about 0.1 of the motion and rescaled to the same RMS,
like a smoother's output). The boundary poses of the OCP come from the noisy first and last
samples, as they would from a recording; the duration stays exact, and the end orientations are
the true ones.

Per level and seed, a joint fit of both reaches from the thesis's BOBYQA start
[1, 0.02, 1, 0.7] with the three weights free. Prints the weight ratios fitted / true, the
motion RMSE against the noisy and against the clean reference, evaluations and time, then a
summary per level (median and worst weight error over the seeds).
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
from armcap.configs import IocConfig
from armcap.ioc import (
    ReferenceMotion,
    TcpTarget,
    arm_model_functions,
    fit_weights,
    prepare_ocp,
    sample_trajectory,
)
from scipy.ndimage import gaussian_filter1d

if TYPE_CHECKING:
    from armcap.ioc import ArmFunctions, IocFit

DOWN = np.diag([1.0, -1.0, -1.0])
THESIS = {"time": 1.0, "energy": 0.02, "geodesic": 0.97, "hand_acceleration": 0.52}
START = {"time": 1.0, "energy": 0.02, "geodesic": 1.0, "hand_acceleration": 0.7}
FREE = ("energy", "geodesic", "hand_acceleration")
MOTIONS = (
    ((0.35, -0.20, 0.25), (0.30, -0.45, 0.35)),
    ((0.45, -0.10, 0.30), (0.30, -0.35, 0.15)),
)


def noise(
    rng: np.random.Generator, shape: tuple[int, ...], rms: float, smooth: bool
) -> npt.NDArray[np.float64]:
    """Zero-mean Gaussian noise of the given RMS (over the whole array), white or smooth."""
    e: npt.NDArray[np.float64] = rng.standard_normal(shape)
    if smooth:
        e = gaussian_filter1d(e, sigma=0.1 * shape[0] / 2.0, axis=0, mode="nearest")
    e -= e.mean(axis=0)
    scaled: npt.NDArray[np.float64] = e * rms / np.sqrt(np.mean(e**2))
    return scaled


def noisy(
    ref: ReferenceMotion, level: float, rng: np.random.Generator, smooth: bool
) -> ReferenceMotion:  # noqa: E501
    if level == 0.0:
        return ref
    m = len(ref.s)
    dp = noise(rng, (m, 3), level * 3e-3 / np.sqrt(3.0), smooth)  # per-axis RMS
    dpsi = noise(rng, (m,), np.deg2rad(level * 1.0), smooth)
    return dataclasses.replace(
        ref, tcp_positions_m=ref.tcp_positions_m + dp, arm_angle_rad=ref.arm_angle_rad + dpsi
    )


def clean_rmse_mm(fns: ArmFunctions, fit: IocFit, clean: list[ReferenceMotion]) -> float:
    sq = []
    for result, ref in zip(fit.results, clean, strict=True):
        _, p, _ = sample_trajectory(result, fns, ref.s)
        sq.append(np.sum((1e3 * (p - ref.tcp_positions_m)) ** 2, axis=1))
    return float(np.sqrt(np.mean(np.concatenate(sq))))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--knots", type=int, default=10)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--levels", default="0,1,2", help="noise levels, 1 = 3 mm and 1 deg")
    parser.add_argument("--kind", choices=("white", "smooth", "both"), default="both")
    args = parser.parse_args()
    levels = [float(v) for v in args.levels.split(",")]
    kinds = ("white", "smooth") if args.kind == "both" else (args.kind,)

    cfg = IocConfig(model="yumi", n_knots=args.knots, fit_max_evals=150)
    fns = arm_model_functions(cfg)
    ocp = prepare_ocp(fns, config=cfg)
    clean = []
    for i, (a, b) in enumerate(MOTIONS):
        truth = ocp.solve(TcpTarget(np.array(a), DOWN), TcpTarget(np.array(b), DOWN), THESIS)
        clean.append(ReferenceMotion.from_result(truth, fns, n_samples=30, name=f"motion{i}"))

    print(f"YuMi, {args.knots} knots, 2 reaches fitted jointly, start {START}")
    head = "level  kind    seed  energy  geodesic  hand_acc  rmse_noisy_mm  rmse_clean_mm  evals  s"
    print(head)
    summary: dict[tuple[float, str], list[float]] = {}
    for level in levels:
        for kind in kinds if level > 0 else ("-",):
            for seed in range(args.seeds if level > 0 else 1):
                rng = np.random.default_rng(seed)
                refs = [noisy(r, level, rng, kind == "smooth") for r in clean]
                tic = time.perf_counter()
                fit = fit_weights(ocp, refs, free=FREE, initial=START, method="bobyqa")
                elapsed = time.perf_counter() - tic
                if not fit.results:
                    print(f"{level:5.1f}  {kind:6}  {seed:4d}  failed: {fit.message}")
                    continue
                ratio = {n: fit.weights[n] / THESIS[n] for n in FREE}
                err = max(abs(v - 1.0) for v in ratio.values())
                summary.setdefault((level, kind), []).append(err)
                print(
                    f"{level:5.1f}  {kind:6}  {seed:4d}  {ratio['energy']:6.3f}  "
                    f"{ratio['geodesic']:8.3f}  {ratio['hand_acceleration']:8.3f}  "
                    f"{fit.rmse['path_mm']:13.2f}  {clean_rmse_mm(fns, fit, clean):13.2f}  "
                    f"{fit.evaluations:5d}  {elapsed:.0f}"
                )
    print("\nworst weight ratio error |fitted / true - 1| over the three free weights")
    for (level, kind), errs in summary.items():
        print(
            f"  level {level:.1f} ({level * 3:.0f} mm, {level:.0f} deg) {kind:6}: median "
            f"{100 * np.median(errs):.1f} %, worst {100 * max(errs):.1f} % over {len(errs)} seeds"
        )


if __name__ == "__main__":
    main()
