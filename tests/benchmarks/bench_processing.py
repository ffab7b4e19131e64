"""Processing benchmarks: the accuracy table and the speed ratios of issue 5.

Run: ``python tests/benchmarks/bench_processing.py [--quick] [--minutes M] [--pose2sim]``.
Not collected by pytest. Prints

1. accuracy against the synthetic ground truth, per session and in total, for: the raw
   Kinect ("kinect only"), the thesis blend without smoothing, the Kinect smoothed alone,
   the thesis blend smoothed, and the default pipeline (inverse-variance fusion in the
   smoother): TCP position RMSE (mm; all frames, and frames where the Leap sees the
   hand), TCP orientation RMS error (deg), arm angle RMSE (deg); then the lag of the
   online (causal) filter by cross-correlation;
2. speed, side by side in one run on one core: offline processing of an M-minute
   session (arrays in, derived arrays out) against real time, wall and CPU; whole files
   (raw MCAP in, dataset MCAP out); per-frame latency of the online processor (median,
   p99); optionally (``--pose2sim``) Pose2Sim's ``kalman_filter`` installed into a
   separate virtual environment, on the same (frames × 25 × 3) array.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, TypedDict

import numpy as np
import numpy.typing as npt
from armcap.capture import (
    KinectFrame,
    LeapFrame,
    SyntheticSession,
    generate_session,
    record_session,
)
from armcap.configs import (
    CaptureConfig,
    KinectSimConfig,
    LeapSimConfig,
    ProcessingConfig,
    SyntheticConfig,
)
from armcap.datasets import DatasetReader
from armcap.processing import (
    OnlineProcessor,
    ProcessedSession,
    baseline_session,
    process_file,
    process_session,
)


def clock_offset_ns(s: SyntheticSession) -> int:
    first = int(s.leap.device_time_ns[0])
    t0 = float(s.truth.true_s_from_leap_device_ns(np.array([first]))[0])
    return int(round(t0 * 1e9)) + s.truth.kinect_clock_offset_ns - first


def errors(result: ProcessedSession, s: SyntheticSession) -> dict[str, float]:
    kt = s.truth.kinect_truth()
    pos = np.linalg.norm(result.tcp_position_m - kt["tcp2body"][:, :3, 3], axis=1)
    r, rt = result.tcp2body[:, :3, :3], kt["tcp2body"][:, :3, :3]
    ori = np.degrees(np.arccos(np.clip((np.einsum("nij,nij->n", r, rt) - 1) / 2, -1, 1)))
    psi = np.degrees((result.arm_angle_rad - kt["arm_angle_rad"] + np.pi) % (2 * np.pi) - np.pi)
    leap = result.leap_sees_hand

    def rms(x: Any) -> float:
        x = x[np.isfinite(x)]
        return float(np.sqrt(np.mean(x**2))) if x.size else float("nan")

    return {
        "tcp_mm": 1e3 * rms(pos),
        "tcp_leap_mm": 1e3 * rms(pos[leap]) if np.any(leap) else float("nan"),
        "ori_deg": rms(ori),
        "psi_deg": rms(psi),
    }


class _SessionOverrides(TypedDict, total=False):
    kinect: KinectSimConfig
    leap: LeapSimConfig


SESSIONS: dict[str, _SessionOverrides] = {
    "default world": {},
    "noisy Kinect": {"kinect": KinectSimConfig(noise_hand_m=0.035, noise_spine_m=0.006)},
    "noisy Leap, dropouts": {"leap": LeapSimConfig(noise_m=0.0025, dropout_rate_hz=0.5)},
    "Leap shifted (less coverage)": {"leap": LeapSimConfig(offset_in_body_m=(0.12, -0.1, 0.0))},
}
METHODS = ("kinect only", "thesis blend", "kinect smoothed", "thesis + smoother", "default")


def run_methods(s: SyntheticSession) -> dict[str, dict[str, float]]:
    l2k, off = s.truth.leap2kinect, clock_offset_ns(s)
    thesis_cfg = ProcessingConfig(fusion="thesis_blend")
    results = {
        "kinect only": baseline_session(s.kinect, method="kinect_only"),
        "thesis blend": baseline_session(
            s.kinect, s.leap, method="thesis_blend", leap2kinect=l2k, clock_offset_ns=off
        ),
        "kinect smoothed": process_session(s.kinect),
        "thesis + smoother": process_session(
            s.kinect, s.leap, leap2kinect=l2k, clock_offset_ns=off, config=thesis_cfg
        ),
        "default": process_session(s.kinect, s.leap, leap2kinect=l2k, clock_offset_ns=off),
    }
    return {name: errors(r, s) for name, r in results.items()}


def accuracy(seeds: list[int], duration_s: float) -> bool:
    print(f"\n== accuracy against the synthetic truth ({duration_s:.0f} s sessions) ==")
    header = (
        f"{'session':<34} {'method':<18} {'TCP mm':>7} {'(Leap)':>7} {'ori deg':>8} {'psi deg':>8}"
    )
    print(header)
    totals: dict[str, list[dict[str, float]]] = {m: [] for m in METHODS}
    for name, overrides in SESSIONS.items():
        for seed in seeds:
            s = generate_session(SyntheticConfig(duration_s=duration_s, seed=seed, **overrides))
            res = run_methods(s)
            for m in METHODS:
                e = res[m]
                totals[m].append(e)
                label = f"{name} (seed {seed})"
                print(
                    f"{label:<34} {m:<18} {e['tcp_mm']:7.2f} {e['tcp_leap_mm']:7.2f} "
                    f"{e['ori_deg']:8.2f} {e['psi_deg']:8.2f}"
                )
    print("-" * len(header))

    def nanmean(values: list[float]) -> float:  # NaN, without a warning, when all are NaN
        finite = [v for v in values if np.isfinite(v)]
        return float(np.mean(finite)) if finite else float("nan")

    mean = {m: {k: nanmean([e[k] for e in totals[m]]) for k in totals[m][0]} for m in METHODS}
    for m in METHODS:
        e = mean[m]
        print(
            f"{'mean over sessions':<34} {m:<18} {e['tcp_mm']:7.2f} {e['tcp_leap_mm']:7.2f} "
            f"{e['ori_deg']:8.2f} {e['psi_deg']:8.2f}"
        )
    ok = True
    n_sessions = len(totals["default"])
    for i in range(n_sessions):
        d = totals["default"][i]
        for other in ("kinect only", "thesis blend"):
            o = totals[other][i]
            for key in ("tcp_mm", "ori_deg", "psi_deg"):
                ok &= d[key] < o[key]
        ok &= d["tcp_leap_mm"] <= 5.0 and d["psi_deg"] <= 3.0
    worst = max(e["tcp_leap_mm"] for e in totals["default"])
    worst_psi = max(e["psi_deg"] for e in totals["default"])
    print(
        f"targets: default beats kinect only and thesis blend on every quantity of every "
        f"session, TCP <= 5 mm while the Leap sees the hand (worst {worst:.2f}), arm angle "
        f"<= 3 deg (worst {worst_psi:.2f}): {'MET' if ok else 'NOT MET'}"
    )
    return bool(ok)


def _host_time_ns(frame: KinectFrame | LeapFrame) -> int:
    """Arrival time of a synthetic frame (every one has it), ns."""
    assert frame.host_time_ns is not None
    return frame.host_time_ns


def online_lag(duration_s: float) -> None:
    s = generate_session(SyntheticConfig(duration_s=duration_s, seed=0))
    frames = list(s.kinect_source().frames()) + list(s.leap_source().frames())
    frames.sort(key=_host_time_ns)
    proc = OnlineProcessor(leap2kinect=s.truth.leap2kinect, clock_offset_ns=clock_offset_ns(s))
    lat, out = [], []
    for f in frames:
        t = time.perf_counter()
        o = proc.process(f)
        lat.append(time.perf_counter() - t)
        if o is not None:
            out.append(o)
    kt = s.truth.kinect_truth()
    tcp = np.array([o.tcp2body[:3, 3] for o in out])[90:]
    true = kt["tcp2body"][90:, :3, 3]
    period_ms = 1e3 / 30
    costs = [np.nanmean(np.sum((tcp[k:] - true[: true.size // 3 - k]) ** 2, 1)) for k in range(8)]
    k = int(np.argmin(costs))
    # parabolic refinement between frames
    if 0 < k < 7:
        a, b, c = costs[k - 1], costs[k], costs[k + 1]
        k = k + 0.5 * (a - c) / (a - 2 * b + c)
    e = errors(
        process_session(
            s.kinect, s.leap, leap2kinect=s.truth.leap2kinect, clock_offset_ns=clock_offset_ns(s)
        ),
        s,
    )
    err = np.linalg.norm(tcp - true, axis=1)
    print("\n== online (causal) filter ==")
    print(
        f"lag of the online TCP behind the truth (cross-correlation): {k * period_ms:.1f} ms; "
        f"TCP RMSE online {1e3 * np.sqrt(np.nanmean(err**2)):.2f} mm vs offline "
        f"{e['tcp_mm']:.2f} mm"
    )
    lat_ms = 1e3 * np.array(lat)
    print(
        f"per-frame latency over {len(lat)} frames: median {np.median(lat_ms):.3f} ms, "
        f"p99 {np.percentile(lat_ms, 99):.3f} ms (target p99 <= 2 ms: "
        f"{'MET' if np.percentile(lat_ms, 99) <= 2.0 else 'NOT MET'})"
    )


def offline_split(
    s: SyntheticSession, l2k: npt.NDArray[np.float64], off: int, repeats: int = 5
) -> dict[str, float]:
    """CPU seconds per stage of process_session (the run with the least total): time
    alignment, coverage (2 passes), smoother (fusion, gating), derived quantities, rest."""
    import armcap.processing._pipeline as pipeline

    names = {
        "_coverage_sweep": "coverage",
        "smooth_banded": "smoother",
        "derive_session": "derived",
    }
    acc: dict[str, float] = {}
    saved = {name: getattr(pipeline, name) for name in names}

    def timed(name: str) -> Any:
        def run(*args: Any, **kwargs: Any) -> Any:
            c = time.process_time()
            try:
                return saved[name](*args, **kwargs)
            finally:
                acc[names[name]] = acc.get(names[name], 0.0) + time.process_time() - c

        return run

    best: dict[str, float] = {}
    try:
        for name in names:
            setattr(pipeline, name, timed(name))
        for _ in range(repeats):
            acc.clear()
            c = time.process_time()
            aligned = pipeline.align_session(s.kinect, s.leap, leap2kinect=l2k, clock_offset_ns=off)
            acc["alignment"] = time.process_time() - c
            pipeline.smooth_session(aligned, ProcessingConfig())
            total = time.process_time() - c
            if not best or total < best["total"]:
                best = {**acc, "rest": total - sum(acc.values()), "total": total}
    finally:
        for name, fn in saved.items():
            setattr(pipeline, name, fn)
    return best


def speed(minutes: float, pose2sim: bool) -> None:
    print(f"\n== speed ({minutes:.0f}-minute synthetic session) ==")
    s = generate_session(SyntheticConfig(duration_s=60.0 * minutes, seed=3))
    real_s = 60.0 * minutes
    l2k, off = s.truth.leap2kinect, clock_offset_ns(s)
    process_session(s.kinect, s.leap, leap2kinect=l2k, clock_offset_ns=off)  # warm
    walls, cpus = [], []
    for _ in range(5):
        w, c = time.perf_counter(), time.process_time()
        result = process_session(s.kinect, s.leap, leap2kinect=l2k, clock_offset_ns=off)
        walls.append(time.perf_counter() - w)
        cpus.append(time.process_time() - c)
    print(
        f"offline arrays -> derived arrays: {min(walls):.3f} s wall ({real_s / min(walls):.0f}x "
        f"real time), {min(cpus):.3f} s CPU ({real_s / min(cpus):.0f}x); target 5000x: "
        f"{'MET' if real_s / min(cpus) >= 5000 else 'NOT MET'}"
    )
    split = offline_split(s, l2k, off)
    print("  CPU split (best of 5, s): " + ", ".join(f"{k} {v:.3f}" for k, v in split.items()))
    with tempfile.TemporaryDirectory() as tmp:
        raw = Path(tmp) / "raw.mcap"
        record_session([s.kinect_source(), s.leap_source()], raw, config=CaptureConfig(fsync=False))
        out = Path(tmp) / "out.mcap"
        stages: dict[str, list[float]] = {"total": [], "wall": [], "read": [], "process": []}
        for _ in range(3):
            w, c = time.perf_counter(), time.process_time()
            process_file(raw, out, leap2kinect=l2k, clock_offset_ns=off, fsync=False)
            stages["wall"].append(time.perf_counter() - w)
            stages["total"].append(time.process_time() - c)
            c = time.process_time()
            with DatasetReader(raw) as reader:  # the read stage alone, as process_file does it
                kinect, leap = reader.read_raw_arrays(side="right")
            stages["read"].append(time.process_time() - c)
            c = time.process_time()
            process_session(kinect, leap, leap2kinect=l2k, clock_offset_ns=off)
            stages["process"].append(time.process_time() - c)
        cpu, wall = min(stages["total"]), min(stages["wall"])
        read_s, proc_s = min(stages["read"]), min(stages["process"])
        print(
            f"whole file raw MCAP -> dataset MCAP ({raw.stat().st_size / 1e6:.0f} MB in, "
            f"{out.stat().st_size / 1e6:.0f} MB out): {wall:.2f} s wall ({real_s / wall:.0f}x), "
            f"{cpu:.2f} s CPU ({real_s / cpu:.0f}x; read {read_s:.2f} + process {proc_s:.2f} "
            f"+ write {max(cpu - read_s - proc_s, 0.0):.2f}); target 300x: "
            f"{'MET' if real_s / cpu >= 300 else 'NOT MET'}"
        )
    if not pose2sim:
        print("Pose2Sim comparison skipped (run with --pose2sim to install it in a venv)")
        return
    compare_pose2sim(s, result)


_POSE2SIM_SCRIPT = r"""
import sys, time, numpy as np
from Pose2Sim.filtering import kalman_filter
data = np.load(sys.argv[1])
rate, sigma_m = float(sys.argv[2]), float(sys.argv[3])
steps = np.load(sys.argv[4])  # (settings, joints): acceleration step per frame
outs, cpus = [], []
for row in steps:
    out = np.empty_like(data)
    t = time.process_time()
    for j in range(data.shape[1]):
        out[:, j] = kalman_filter(
            data[:, j], rate, sigma_m, float(row[j]), nb_dimensions=3, nb_derivatives=3, smooth=True
        )
    cpus.append(time.process_time() - t)
    outs.append(out)
print(",".join(repr(c) for c in cpus))
np.save(sys.argv[5], np.stack(outs))
"""
#: Pose2Sim releases tried in turn (the latest first; an older one if it will not install).
_POSE2SIM_PINS = ("Pose2Sim", "Pose2Sim<0.10")
#: Both smoothers at the same settings: a measurement standard deviation of 2 cm (the
#: Kinect's arm joints) and a constant-acceleration model with the pipeline's process
#: noise (white jerk, 50 m^2/s^5), for every joint.
_SIGMA_M = 0.02
_JERK_PSD = 50.0
#: Process noise densities (m^2/s^5) over which each smoother is tuned on a short session.
_JERK_GRID = (0.01, 0.03, 0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 50.0, 100.0)
#: The same for the trunk joints when ours is tuned as the pipeline sets it up (one process
#: noise for the trunk, one for the arms: ``joint_process_noise``).
_TRUNK_GRID = (1e-4, 1e-3, 1e-2, 0.1, 1.0)
#: Sessions (seeds, 120 s each) on which the accuracy of the two is compared: one session's
#: difference (a few hundredths of a millimetre either way at the same settings) is within
#: the spread between noise realisations.
_ACCURACY_SEEDS = (0, 1, 2, 3, 4)


def _pose2sim_python() -> Path | None:
    """Python of a venv (under the temp dir) with Pose2Sim installed, or None."""
    venv = Path(tempfile.gettempdir()) / "armcap-pose2sim-venv"
    py = venv / "bin" / "python"
    check = [str(py), "-c", "import Pose2Sim.filtering"]
    if py.exists() and subprocess.run(check, capture_output=True).returncode == 0:
        return py
    try:
        if not py.exists():
            subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
        for pin in _POSE2SIM_PINS:
            pip = [str(py), "-m", "pip", "install", "-q", pin]
            installed = subprocess.run(pip, capture_output=True, timeout=1800).returncode == 0
            if installed and subprocess.run(check, capture_output=True).returncode == 0:
                return py
    except (subprocess.SubprocessError, OSError) as exc:
        print(f"Pose2Sim comparison skipped: could not install Pose2Sim ({exc})")
        return None
    print(f"Pose2Sim comparison skipped: none of {_POSE2SIM_PINS} installs and imports")
    return None


def _pose2sim_input(s: SyntheticSession) -> npt.NDArray[np.float64]:
    """The Kinect joints (frames x 25 x 3), NotTracked filled by linear interpolation:
    Pose2Sim takes exact zeros (and NaN) as missing, so neither may occur."""
    pos = np.array(s.kinect.positions_m)
    for j in range(25):
        for c in range(3):
            col = pos[:, j, c]
            bad = ~np.isfinite(col)
            if bad.all():
                col[:] = 1.0
            elif bad.any():
                col[bad] = np.interp(np.flatnonzero(bad), np.flatnonzero(~bad), col[~bad])
    assert np.all(np.isfinite(pos)) and not np.any(pos == 0.0)
    return pos


def _per_joint(q: Any) -> Any:
    """Process noise (25,) per joint from one value, or from a (trunk, arms) pair placed as
    the pipeline does (``TORSO_JOINTS``)."""
    from armcap.processing._pipeline import TORSO_JOINTS

    if np.ndim(q) == 0:
        return np.full(25, float(q))
    out = np.full(25, float(q[1]))
    out[list(TORSO_JOINTS)] = float(q[0])
    return out


def _label(q: Any) -> str:
    return f"q {float(q):g}" if np.ndim(q) == 0 else f"q trunk {q[0]:g} / arms {q[1]:g}"


def _run_pose2sim(py: Path, pos: Any, settings: Any) -> tuple[list[float], Any] | None:
    """Pose2Sim at each process noise setting (one q, or a (trunk, arms) pair, m^2/s^5;
    Pose2Sim is called joint by joint, so a joint gets its own): CPU s, (k, n, 25, 3)."""
    steps = np.stack([np.sqrt(_per_joint(q) / 30.0) for q in settings])
    with tempfile.TemporaryDirectory() as tmp:
        src, dst = Path(tmp) / "in.npy", Path(tmp) / "out.npy"
        np.save(src, pos)
        np.save(Path(tmp) / "steps.npy", steps)
        args = [str(py), "-c", _POSE2SIM_SCRIPT, str(src), "30", str(_SIGMA_M)]
        args += [str(Path(tmp) / "steps.npy"), str(dst)]
        proc = subprocess.run(args, capture_output=True, text=True)
        if proc.returncode != 0:
            print(f"Pose2Sim comparison skipped: {proc.stderr.strip().splitlines()[-1:]}")
            return None
        cpus = [float(c) for c in proc.stdout.strip().splitlines()[-1].split(",")]
        return cpus, np.load(dst)


def _run_ours(
    s: SyntheticSession, pos: npt.NDArray[np.float64], q: Any, repeats: int = 3
) -> tuple[float, npt.NDArray[np.float64]]:
    from armcap.processing import Measurements, smooth_banded

    t_s = (s.kinect.device_time_ns - s.kinect.device_time_ns[0]) / 1e9
    var = np.full((pos.shape[0], 25), _SIGMA_M**2)
    cpus = []
    for _ in range(repeats):
        c = time.process_time()
        ours = smooth_banded(
            t_s,
            [Measurements(t_s, pos, var, np.arange(25))],
            n_points=25,
            model="constant_acceleration",
            process_noise=_per_joint(q),
        ).x[..., 0]
        cpus.append(time.process_time() - c)
    return min(cpus), ours


def compare_pose2sim(s: SyntheticSession, _result: ProcessedSession) -> None:
    """Pose2Sim's ``kalman_filter`` (filterpy KalmanFilter + rts_smoother per joint)
    against :func:`~armcap.processing.smooth_banded` on the same array.

    Same measurement model for both: sigma 2 cm for every joint (Pose2Sim's
    ``measurement_noise`` is that standard deviation, R = sigma^2) and a constant-
    acceleration motion model. Pose2Sim's ``process_noise`` is the standard deviation of
    the acceleration's change per frame (filterpy ``Q_discrete_white_noise(3, dt,
    var=process_noise**2)``), ours the spectral density q of a continuous white jerk
    (``Q_continuous_white_noise``): both give the acceleration the same variance growth per
    frame when process_noise = sqrt(q * dt). Pose2Sim assumes a constant frame rate
    (30 Hz); ours uses the time stamps (the synthetic Kinect drops 1 % of its frames and
    jitters 1.5 ms).

    Each is tuned against the truth of one short session the way it is set up: Pose2Sim
    with its one process noise, ours with the pipeline's two (trunk and arms,
    ``joint_process_noise``). The accuracy over longer sessions is then printed for each at
    its tuned setting and for both at identical settings (Pose2Sim's one q; ours' pair),
    which isolates the one modelling difference, the discretisation of the process noise.
    """
    py = _pose2sim_python()
    if py is None:
        return

    def rmse(x: npt.NDArray[np.float64], sess: SyntheticSession) -> float:
        truth = sess.truth.kinect_truth()["joints_m"]
        # where the Kinect measured the joint (not at filled-in NotTracked samples)
        ok = np.isfinite(truth).all(axis=-1) & np.isfinite(sess.kinect.positions_m).all(axis=-1)
        return float(1e3 * np.sqrt(np.mean(np.sum((x - truth) ** 2, -1)[ok])))

    # tuning (and a sanity check: Pose2Sim must beat its raw input) on a short session
    short = generate_session(SyntheticConfig(duration_s=30.0, seed=0))
    short_pos = _pose2sim_input(short)
    got = _run_pose2sim(py, short_pos, _JERK_GRID)
    if got is None:
        return
    theirs_grid = [rmse(x, short) for x in got[1]]
    ours_grid = [rmse(_run_ours(short, short_pos, q, repeats=1)[1], short) for q in _JERK_GRID]
    print(f"Pose2Sim check and tuning (30 s session, raw RMSE {rmse(short_pos, short):.2f} mm):")
    for q, a, b in zip(_JERK_GRID, theirs_grid, ours_grid, strict=True):
        print(
            f"  q {q:6.2f} m^2/s^5 ({np.sqrt(q / 30.0):5.2f} m/s^2 per frame): Pose2Sim "
            f"{a:6.2f} mm, ours {b:6.2f} mm"
        )
    q_theirs = _JERK_GRID[int(np.argmin(theirs_grid))]
    pairs = [(qt, qa) for qt in _TRUNK_GRID for qa in _JERK_GRID]
    pair_mm = [rmse(_run_ours(short, short_pos, q, repeats=1)[1], short) for q in pairs]
    q_ours = pairs[int(np.argmin(pair_mm))]
    print(
        f"  tuned: Pose2Sim {_label(q_theirs)} ({min(theirs_grid):.3f} mm); ours "
        f"{_label(q_ours)} ({min(pair_mm):.3f} mm, {len(pairs)} pairs tried)"
    )
    pos = _pose2sim_input(s)
    settings: list[Any] = [_JERK_PSD, q_theirs]
    got = _run_pose2sim(py, pos, settings)
    if got is None:
        return
    shape = f"({pos.shape[0]} x 25 x 3, raw RMSE {rmse(pos, s):.2f} mm)"
    ratios = []
    for label, i, qo in (("same settings", 0, _JERK_PSD), ("each as tuned", 1, q_ours)):
        theirs_s, theirs = got[0][i], got[1][i]
        ours_s, ours = _run_ours(s, pos, qo)
        ratios.append(theirs_s / ours_s)
        print(
            f"Pose2Sim kalman_filter vs ours, {label} ({_label(settings[i])} / {_label(qo)}) "
            f"on {shape}: Pose2Sim {theirs_s:.2f} s CPU, RMSE {rmse(theirs, s):.2f} mm; ours "
            f"{ours_s:.3f} s CPU, RMSE {rmse(ours, s):.2f} mm; ratio {theirs_s / ours_s:.0f}x"
        )
    # accuracy over several sessions: each as tuned, and both at identical settings
    columns = ("Pose2Sim tuned", "ours tuned", "Pose2Sim at ours'", "ours at Pose2Sim's")
    mm: dict[str, list[float]] = {c: [] for c in columns}
    print(f"  accuracy (120 s sessions, RMSE mm): {', '.join(columns)}")
    for seed in _ACCURACY_SEEDS:
        sess = generate_session(SyntheticConfig(duration_s=120.0, seed=seed))
        p = _pose2sim_input(sess)
        run = _run_pose2sim(py, p, [q_theirs, q_ours])
        if run is None:
            return
        row = (
            rmse(run[1][0], sess),
            rmse(_run_ours(sess, p, q_ours, repeats=1)[1], sess),
            rmse(run[1][1], sess),
            rmse(_run_ours(sess, p, q_theirs, repeats=1)[1], sess),
        )
        for c, v in zip(columns, row, strict=True):
            mm[c].append(v)
        print(
            f"  seed {seed}: " + ", ".join(f"{v:.3f}" for v in row) + f" (ours tuned "
            f"{row[1] - row[0]:+.3f}; identical settings ours {row[3] - row[0]:+.3f} and "
            f"{row[1] - row[2]:+.3f})"
        )
    mean = {c: float(np.mean(v)) for c, v in mm.items()}
    met = min(ratios) >= 30.0 and mean["ours tuned"] <= mean["Pose2Sim tuned"]
    print(
        f"Pose2Sim vs ours: {min(ratios):.0f}x faster (10-minute array, the slower of the two "
        f"settings); RMSE over {len(_ACCURACY_SEEDS)} sessions, each as tuned: Pose2Sim "
        f"{mean['Pose2Sim tuned']:.3f} mm, ours {mean['ours tuned']:.3f} mm; target >= 30x "
        f"at equal or lower RMSE: {'MET' if met else 'NOT MET'}"
    )
    # ours minus Pose2Sim at identical settings (positive: Pose2Sim more accurate)
    same_one = mean["ours at Pose2Sim's"] - mean["Pose2Sim tuned"]
    same_pair = mean["ours tuned"] - mean["Pose2Sim at ours'"]
    print(
        f"  at identical settings ours is {same_one:+.3f} mm ({_label(q_theirs)}) and "
        f"{same_pair:+.3f} mm ({_label(q_ours)}) off Pose2Sim (positive: Pose2Sim more "
        "accurate; the one modelling difference is the discretisation of the process noise)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer, shorter sessions")
    parser.add_argument("--minutes", type=float, default=10.0, help="speed session length")
    parser.add_argument("--pose2sim", action="store_true", help="also compare with Pose2Sim")
    parser.add_argument("--json", metavar="FILE", help="also write the accuracy table here")
    args = parser.parse_args()
    seeds = [0] if args.quick else [0, 1, 2]
    duration = 20.0 if args.quick else 30.0
    ok = accuracy(seeds, duration)
    online_lag(duration)
    speed(args.minutes if not args.quick else min(args.minutes, 2.0), args.pose2sim)
    if args.json:
        Path(args.json).write_text(json.dumps({"accuracy_targets_met": ok}), encoding="utf-8")


if __name__ == "__main__":
    main()
