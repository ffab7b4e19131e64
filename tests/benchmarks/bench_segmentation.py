"""Segmentation accuracy on processed and true TCP of synthetic sessions.

Run: ``python tests/benchmarks/bench_segmentation.py [--jobs N] [SEED ...]`` (default
0-15, 30 s, default world; ``--jobs 2`` runs the seeds in two processes). Each session is
processed as ``armcap demo`` does (true calibration and clock offset); per seed it prints
the reaches found, missed and extra and the boundary errors (ms), then per TCP the median,
p90 and worst boundary error, the count of boundaries beyond 50 ms, and whether the
issue's target ("every true segment is found, with start and end within 50 ms, and
nothing else") is MET. The TCPs: the processed one segmented with per-frame noise from the
``/fused/joints`` Leap flags (``tcp_sigma_m``) and fitted jointly with the fused elbow,
wrist and hand in the body frame (``arm_points_in_body``) and the TCP's orientation
(``tcp_axis_points_m``), as ``armcap dataset segment`` does (``processed``); the same
without the orientation (``processed-arm``); the TCP alone with its Leap-flag noise
(``processed-tcp``); the same without it (``processed-uniform``); the true one; and the
true one plus white Gaussian noise of 1 mm RMS (3-D) per frame (``true+1mm``, uniform
weights), the floor that noise alone sets for the default fit (not for every fit: see
``true+1mm-change``): a slow reach leaves rest with its position growing like
``(t - t0)³``, so a millimetre of error hides tens of milliseconds of its start or end; and the
floor of the CLI's joint fit (``true-arm+white``): the true TCP, elbow, wrist, hand and TCP
axes, each with white Gaussian noise of the RMS error (3-D) that its processed counterpart
has in that seed, fitted jointly with uniform weights; and two rows with the path prior on
the change of the path's bend instead of its bend (``segment_path_prior = "bend_change"``):
the CLI's fit (``processed-change``) and the true TCP plus 1 mm (``true+1mm-change``).
Last, how the ``processed`` row's boundary errors compare with their standard errors
(``MotionSegment.start_sigma_s``, ``end_sigma_s``).
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from collections.abc import Iterable, Sequence
from typing import TypedDict

import numpy as np
import numpy.typing as npt
from armcap.capture import KinectJoint, generate_session
from armcap.configs import DatasetConfig, ProcessingConfig, SyntheticConfig
from armcap.processing import (
    ARM_POINT_JOINTS,
    MotionSegment,
    arm_points_in_body,
    process_session,
    segment_motions,
    tcp_axis_points_m,
    tcp_sigma_m,
)

FloatArray = npt.NDArray[np.float64]


class _Extra(TypedDict, total=False):
    extra_positions_m: FloatArray
    extra_sigma_m: FloatArray


def processed(
    seed: int, duration_s: float = 30.0
) -> tuple[
    npt.NDArray[np.int64],
    FloatArray,
    FloatArray,
    FloatArray,
    FloatArray,
    tuple[FloatArray, FloatArray],
    FloatArray,
    FloatArray,
]:
    session = generate_session(SyntheticConfig(duration_s=duration_s, seed=seed))
    truth = session.truth
    first = int(session.leap.device_time_ns[0])
    t0_s = float(truth.true_s_from_leap_device_ns(np.array([first]))[0])
    offset_ns = int(round(t0_s * 1e9)) + truth.kinect_clock_offset_ns - first
    result = process_session(
        session.kinect, session.leap, leap2kinect=truth.leap2kinect, clock_offset_ns=offset_ns
    )
    times = result.time_ns
    truth_ns = np.interp(truth.segments_s, truth.kinect_t_s, times.astype(float))
    true_tcp = truth.motion.evaluate(truth.kinect_t_s)["tcp2body"][:, :3, 3]
    sigma_m = tcp_sigma_m(result.joint_flags, arm=result.arm, config=ProcessingConfig())
    extra = arm_points_in_body(
        result.positions_m,
        result.body2kinect,
        result.joint_flags,
        arm=result.arm,
        config=ProcessingConfig(),
    )
    axes = tcp_axis_points_m(result.tcp_quat_wxyz)
    true_state = truth.motion.evaluate(truth.kinect_t_s)
    world2body = np.linalg.inv(true_state["body2world"])
    side = result.arm.capitalize()
    idx = [int(KinectJoint[name.format(side=side)]) for name in ARM_POINT_JOINTS]
    true_points = (
        np.einsum("nij,nkj->nki", world2body[:, :3, :3], true_state["joints_m"][:, idx])
        + world2body[:, None, :3, 3]
    )
    true_axes = tcp_axis_points_m(true_state["tcp_quat_wxyz"])
    true_arm = np.concatenate([true_points, true_axes], axis=1)
    return times, result.tcp2body[:, :3, 3], truth_ns, true_tcp, sigma_m, extra, axes, true_arm


def errors_ms(
    found: Sequence[MotionSegment], truth_ns: FloatArray
) -> tuple[FloatArray, int, FloatArray]:
    """Per true reach (start, end) error of the first overlapping segment and its standard
    errors (ms; NaN if missed), and the count of segments that overlap no reach."""
    spans = [(s.start_ns, s.end_ns) for s in found]
    out: list[tuple[float, float]] = []
    sigma: list[tuple[float, float]] = []
    used: set[int] = set()
    for a, b in truth_ns:
        hits = [i for i, (x, y) in enumerate(spans) if x < b and y > a]
        if not hits:
            out.append((np.nan, np.nan))
            sigma.append((np.nan, np.nan))
            continue
        used.add(hits[0])
        out.append(((spans[hits[0]][0] - a) / 1e6, (spans[hits[0]][1] - b) / 1e6))
        seg = found[hits[0]]
        sigma.append((1e3 * seg.start_sigma_s, 1e3 * seg.end_sigma_s))
    return np.array(out), len(spans) - len(used), np.array(sigma)


NAMES = (
    "processed",
    "processed-arm",
    "processed-tcp",
    "processed-uniform",
    "processed-change",
    "true",
    "true+1mm",
    "true+1mm-change",
    "true-arm+white",
)

#: RMS (3-D) of the white noise added to the true TCP for the ``true+1mm`` row.
WHITE_NOISE_M = 1e-3


def run_seed(
    seed: int,
) -> tuple[list[str], dict[str, tuple[FloatArray, int, int]], FloatArray]:
    """Per TCP of one seed: its lines of output and (|boundary errors| ms, missed, extra);
    and the ``processed`` row's errors over their standard errors."""
    config = DatasetConfig()
    change = dataclasses.replace(config, segment_path_prior="bend_change")
    times, tcp, truth_ns, true_tcp, sigma_m, (points, points_sigma), axes, true_arm = processed(
        seed
    )
    rmse_mm = 1e3 * np.sqrt(np.nanmean(np.sum((tcp - true_tcp) ** 2, axis=1)))  # valid frames
    arm: _Extra = {"extra_positions_m": points, "extra_sigma_m": points_sigma}
    joint: _Extra = {
        "extra_positions_m": np.concatenate([points, axes], axis=1),
        "extra_sigma_m": np.concatenate([points_sigma, np.repeat(sigma_m[:, None], 3, 1)], 1),
    }
    rng = np.random.default_rng(seed)
    noisy_tcp = true_tcp + rng.normal(0.0, WHITE_NOISE_M / np.sqrt(3.0), true_tcp.shape)
    # the true TCP and arm points with white noise of the processed ones' RMS error (3-D)
    arm_m = np.concatenate([points, axes], axis=1)
    arm_rms_m = np.sqrt(np.nanmean(np.sum((arm_m - true_arm) ** 2, axis=-1), axis=0))
    white_tcp = true_tcp + rng.normal(0.0, rmse_mm * 1e-3 / np.sqrt(3.0), true_tcp.shape)
    white_arm = (
        true_arm + rng.normal(0.0, 1.0, true_arm.shape) * (arm_rms_m / np.sqrt(3.0))[None, :, None]
    )
    runs: tuple[tuple[str, FloatArray, FloatArray | None, _Extra, DatasetConfig], ...] = (
        ("processed", tcp, sigma_m, joint, config),
        ("processed-arm", tcp, sigma_m, arm, config),
        ("processed-tcp", tcp, sigma_m, {}, config),
        ("processed-uniform", tcp, None, {}, config),
        ("processed-change", tcp, sigma_m, joint, change),
        ("true", true_tcp, None, {}, config),
        ("true+1mm", noisy_tcp, None, {}, config),
        ("true+1mm-change", noisy_tcp, None, {}, change),
        ("true-arm+white", white_tcp, None, {"extra_positions_m": white_arm}, config),
    )
    rmse_of = {
        name: 1e3 * WHITE_NOISE_M if name.startswith("true+1mm") else rmse_mm for name in NAMES
    }
    rmse_of["true"] = 0.0
    lines: list[str] = []
    z: FloatArray = np.zeros(0)
    out: dict[str, tuple[FloatArray, int, int]] = {}
    for name, positions, sigma, kwargs, run_config in runs:
        t0 = time.process_time()
        found = segment_motions(times, positions, config=run_config, sigma_m=sigma, **kwargs)
        elapsed = time.process_time() - t0
        err, extra, sigma_ms = errors_ms(found, truth_ns)
        missed = int(np.isnan(err[:, 0]).sum())
        out[name] = (np.abs(err).ravel(), missed, extra)
        if name == "processed":
            z = (err / sigma_ms).ravel()
        worst = np.nanmax(np.abs(err), axis=1)
        lines.append(
            f"seed {seed} {name:17s} TCP RMSE {rmse_of[name]:.1f} mm: "
            f"{len(truth_ns)} reaches, missed {missed}, extra {extra}, "
            f"{elapsed * 1e3:.0f} ms CPU; worst boundary per reach (ms) "
            f"{np.round(worst).astype(int).tolist()}"
        )
    return lines, out, z


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("seeds", nargs="*", type=int, metavar="SEED", help="default 0-15")
    parser.add_argument("--jobs", type=int, default=1, help="processes (default 1)")
    args = parser.parse_args()
    jobs = args.jobs
    seeds = args.seeds or list(range(16))
    pooled: dict[str, list[np.ndarray]] = {name: [] for name in NAMES}
    counts = {name: [0, 0] for name in NAMES}  # missed, extra
    results: Iterable[tuple[list[str], dict[str, tuple[FloatArray, int, int]], FloatArray]]
    if jobs > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(jobs) as pool:
            results = list(pool.map(run_seed, seeds))
    else:
        results = map(run_seed, seeds)
    zs: list[FloatArray] = []
    for lines, out, z in results:
        zs.append(z)
        print("\n".join(lines), flush=True)
        for name, (err, missed, extra) in out.items():
            pooled[name].append(err)
            counts[name][0] += missed
            counts[name][1] += extra
    print(
        f"seeds {seeds[0]}-{seeds[-1]}" if seeds == list(range(seeds[0], seeds[-1] + 1)) else seeds
    )
    for name, parts in pooled.items():
        a = np.concatenate(parts)
        missed, extra = counts[name]
        over = int(np.sum(~(a < 50.0)))  # NaN (missed) counts as over
        met = missed == 0 and extra == 0 and over == 0
        print(
            f"{name:17s} TCP: {a.size} boundaries, missed {missed}, extra {extra}, "
            f"median {np.nanmedian(a):.1f} ms, p90 {np.nanpercentile(a, 90):.1f}, "
            f"worst {np.nanmax(a):.1f}, over 50 ms {over}: target {'MET' if met else 'NOT MET'}"
        )
    abs_z = np.abs(np.concatenate(zs))
    abs_z = abs_z[np.isfinite(abs_z)]
    print(
        f"processed standard errors: |error / standard error| median {np.median(abs_z):.2f} "
        f"(normal 0.67), > 2 {100 * np.mean(abs_z > 2):.1f} % (4.6), "
        f"> 3 {100 * np.mean(abs_z > 3):.2f} % (0.27)"
    )


if __name__ == "__main__":
    main()
