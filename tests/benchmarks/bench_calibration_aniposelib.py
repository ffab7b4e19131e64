"""Checkerboard leap2kinect: ours side by side with aniposelib's ``calibrate_rows`` (run directly).

For each noise level, renders several random synthetic setups (random leap2kinect around the
example, random board poses, both sensors' images with known truth), detects the corners
once with :func:`armcap.calibration.detect_corners`, and calibrates leap2kinect

- with :func:`armcap.calibration.calibrate_extrinsics` on the images (it runs the same
  ``detect_corners`` with the same settings on the same images, so it sees the very same
  corners; the script checks that it found the board in the same views);
- with aniposelib's ``CameraGroup.from_names(["kinect", "leap"])`` + ``calibrate_rows`` on
  those detected corners, in a separate virtual environment (aniposelib pins its own
  OpenCV, numba and jax), in two modes:

  ``fixed``  the true intrinsics (full 5-coefficient distortion), held fixed
             (``init_intrinsics=False, only_extrinsics=True``): extrinsics only, as ours;
  ``own``    aniposelib's default: it initialises the camera matrices itself
             (``cv2.initCameraMatrix2D``, distortion zero) and its bundle adjustment refines
             one focal length and k1 per camera with the extrinsics.

aniposelib's camera extrinsics map its world frame into each camera's OpenCV optical frame
(``x_optical = R x_world + t``), so ``leap_optical2kinect_optical = M_kinect @ inv(M_leap)``
and ``leap2kinect = kinect_optical2kinect @ leap_optical2kinect_optical @ inv(leap_optical2leap)``
with the ``optical2sensor`` transforms of :class:`armcap.configs.CalibrationConfig`, as in
:mod:`armcap.calibration._extrinsics`.

The virtual environment lives outside the repository: ``--venv DIR``, else
``$ARMCAP_ANIPOSELIB_VENV``, else ``<user cache dir>/armcap/bench-aniposelib-venv``. It is
created and ``pip install aniposelib`` run there on first use (a few minutes: opencv-contrib,
numba, jax); if that fails, or with ``--no-install`` and no environment, the aniposelib
columns are skipped with a message. Times: ``ours_s`` is one ``calibrate_extrinsics`` call
including its corner detection, ``det_s`` the detection alone (both cameras, all views),
``anip_*_s`` one ``calibrate_rows`` call from the detected corners (after one untimed warm-up
call that compiles aniposelib's numba functions).

Usage::

    python tests/benchmarks/bench_calibration_aniposelib.py [--setups 4] [--views 12]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, cast

import numpy as np
import numpy.typing as npt

CAMERAS = ("kinect", "leap")
#: (Gaussian noise std in grey levels, blur sigma in px), as in bench_calibration.py.
NOISE_LEVELS = ((0.0, 0.0), (2.0, 0.5), (4.0, 0.8), (8.0, 1.2))
MODES = ("fixed", "own")
VENV_ENV = "ARMCAP_ANIPOSELIB_VENV"


# --------------------------------------------------------------------------------------------
# Worker: runs in the aniposelib environment (numpy + aniposelib only, no armcap).
# --------------------------------------------------------------------------------------------


def _worker(in_path: str, out_path: str) -> None:
    """Run ``calibrate_rows`` on every case of ``in_path`` (.npz), write JSON to ``out_path``.

    Input keys: ``n_cases``, ``board`` (cols, rows, square_m), ``{cam}_matrix``,
    ``{cam}_dist``, ``{cam}_size`` and per case ``c{i}_framenum`` (n_views,),
    ``c{i}_{cam}_corners`` (n_views, n, 2) px and ``c{i}_{cam}_ids`` (n_views, n): each
    camera's rows, one per view, in aniposelib's row format once unpacked.
    """
    import contextlib
    import io
    from importlib.metadata import version

    from aniposelib.boards import Checkerboard
    from aniposelib.cameras import CameraGroup

    data = np.load(in_path)
    cols, rows, square_m = data["board"]
    board = Checkerboard(int(cols), int(rows), square_length=float(square_m))

    def run(case: int, mode: str) -> dict[str, Any]:
        np.random.seed(case)  # aniposelib subsamples points and picks cameras at random
        group = CameraGroup.from_names(list(CAMERAS))
        for cam, name in zip(group.cameras, CAMERAS, strict=True):
            cam.set_size(tuple(int(v) for v in data[f"{name}_size"]))
            cam.set_camera_matrix(data[f"{name}_matrix"])
            cam.set_distortions(data[f"{name}_dist"])
        framenums = data[f"c{case}_framenum"]
        all_rows = []
        for name in CAMERAS:
            corners = data[f"c{case}_{name}_corners"]
            ids = data[f"c{case}_{name}_ids"]
            cam_rows = [
                {"framenum": int(f), "corners": c.reshape(-1, 1, 2).copy(), "ids": i.copy()}
                for f, c, i in zip(framenums, corners, ids, strict=True)
            ]
            all_rows.append(board.fill_points_rows(cam_rows))
        t0 = time.perf_counter()
        with contextlib.redirect_stdout(io.StringIO()):  # calibrate_rows prints its cameras
            error = group.calibrate_rows(
                all_rows,
                board,
                init_intrinsics=mode == "own",
                init_extrinsics=True,
                verbose=False,
                only_extrinsics=mode == "fixed",
            )
        seconds = time.perf_counter() - t0
        return {
            "case": case,
            "mode": mode,
            "seconds": seconds,
            "error_px": float(error),
            "rvecs": [c.get_rotation().tolist() for c in group.cameras],
            "tvecs": [c.get_translation().tolist() for c in group.cameras],
            "matrices": [c.get_camera_matrix().tolist() for c in group.cameras],
            "dists": [c.get_distortions().tolist() for c in group.cameras],
        }

    n_cases = int(data["n_cases"])
    modes = [str(m) for m in data["modes"]]
    for mode in modes:  # warm-up: numba compiles the bundle-adjustment error function
        with contextlib.suppress(Exception):
            run(0, mode)
    results = []
    for case in range(n_cases):
        for mode in modes:
            try:
                results.append(run(case, mode))
            except Exception as exc:  # a failed fit is a result of the comparison
                results.append(
                    {"case": case, "mode": mode, "failed": f"{type(exc).__name__}: {exc}"}
                )
    out = {"aniposelib": version("aniposelib"), "results": results}
    Path(out_path).write_text(json.dumps(out))


# --------------------------------------------------------------------------------------------
# The aniposelib environment.
# --------------------------------------------------------------------------------------------


def _default_venv() -> Path:
    env = os.environ.get(VENV_ENV)
    if env:
        return Path(env)
    if os.name == "nt":
        base = Path(os.environ.get("LOCALAPPDATA", tempfile.gettempdir()))
    else:
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "armcap" / "bench-aniposelib-venv"


def _venv_python(venv: Path) -> Path:
    return venv / ("Scripts/python.exe" if os.name == "nt" else "bin/python")


def _aniposelib_version(python: Path) -> str | None:
    if not python.exists():
        return None
    probe = "import aniposelib.cameras, importlib.metadata as m; print(m.version('aniposelib'))"
    r = subprocess.run([str(python), "-c", probe], capture_output=True, text=True)
    return r.stdout.strip() if r.returncode == 0 else None


def _ensure_aniposelib(venv: Path, *, install: bool) -> tuple[Path | None, str]:
    """The environment's python and aniposelib's version, or None and why not."""
    python = _venv_python(venv)
    found = _aniposelib_version(python)
    if found:
        return python, found
    if not install:
        return None, f"no aniposelib environment at {venv} (--no-install given)"
    print(f"installing aniposelib into {venv} (first run only; a few minutes) ...", flush=True)
    steps = (
        [sys.executable, "-m", "venv", str(venv)],
        [str(python), "-m", "pip", "install", "--quiet", "aniposelib"],
    )
    for cmd in steps:
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0:
            tail = "\n".join((r.stderr or r.stdout).strip().splitlines()[-5:])
            return None, f"'{' '.join(cmd)}' failed (exit {r.returncode}):\n{tail}"
    found = _aniposelib_version(python)
    if not found:
        return None, f"aniposelib installed into {venv} but cannot be imported"
    return python, found


# --------------------------------------------------------------------------------------------
# The benchmark.
# --------------------------------------------------------------------------------------------


def _error(est: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    from armcap.calibration import rotation_angle_deg

    return (
        float(np.linalg.norm(est[:3, 3] - truth[:3, 3]) * 1000.0),
        rotation_angle_deg(est[:3, :3] @ truth[:3, :3].T),
    )


def _leap2kinect_from_aniposelib(
    result: dict[str, Any], kinect_optical2kinect: np.ndarray, leap_optical2leap: np.ndarray
) -> np.ndarray:
    import cv2

    world2optical = []
    for rvec, tvec in zip(result["rvecs"], result["tvecs"], strict=True):
        m = np.eye(4)
        m[:3, :3] = cv2.Rodrigues(np.asarray(rvec, dtype=np.float64))[0]
        m[:3, 3] = tvec
        world2optical.append(m)
    leap_optical2kinect_optical = world2optical[0] @ np.linalg.inv(world2optical[1])
    return kinect_optical2kinect @ leap_optical2kinect_optical @ np.linalg.inv(leap_optical2leap)


def _simulate(n_setups: int, n_views: int) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Render, detect and run our calibration on every (noise level, setup)."""
    from armcap.calibration import (
        CameraIntrinsics,
        calibrate_extrinsics,
        detect_corners,
        optical2sensor_from_config,
    )
    from armcap.capture import (
        example_leap2kinect,
        kinect_ir_camera,
        leap_camera,
        render_board_views,
    )
    from armcap.configs import BoardConfig, CalibrationConfig

    config = CalibrationConfig()
    board = BoardConfig()
    ko, lo = optical2sensor_from_config(config)
    cams = {"kinect": kinect_ir_camera(), "leap": leap_camera()}
    intr = {
        k: CameraIntrinsics(c.name, c.camera_matrix, c.dist_coeffs, c.image_size, 0.0)
        for k, c in cams.items()
    }
    detect = {
        "subpix_window_px": config.subpix_window_px,
        "subpix_iterations": config.subpix_iterations,
    }
    cases = []
    for noise, blur in NOISE_LEVELS:
        for seed in range(n_setups):
            rng = np.random.default_rng(seed)
            truth = example_leap2kinect()
            truth[:3, 3] += rng.uniform(-0.05, 0.05, 3)
            views = render_board_views(
                board,
                leap2kinect=truth,
                kinect_camera=cams["kinect"],
                leap_camera=cams["leap"],
                kinect_optical2kinect=ko,
                leap_optical2leap=lo,
                rng=rng,
                n_views=n_views,
                noise_std=noise,
                blur_sigma_px=blur,
            )
            t0 = time.perf_counter()
            dets = [
                (
                    detect_corners(v.kinect_image, (board.cols, board.rows), **detect),
                    detect_corners(v.leap_image, (board.cols, board.rows), **detect),
                )
                for v in views
            ]
            det_s = time.perf_counter() - t0
            both = [i for i, (k, le) in enumerate(dets) if k is not None and le is not None]
            t0 = time.perf_counter()
            res = calibrate_extrinsics(
                [v.kinect_image for v in views],
                [v.leap_image for v in views],
                (board.cols, board.rows),
                board.square_m,
                intr["kinect"],
                intr["leap"],
                config=config,
            )
            ours_s = time.perf_counter() - t0
            # Same detections: calibrate_extrinsics found the board in both images of
            # exactly the views where detect_corners did above.
            no_board = sum(r.startswith("no board") for r in res.rejection_reasons)
            if n_views - no_board != len(both):
                raise RuntimeError(
                    f"noise {noise}, setup {seed}: calibrate_extrinsics saw the board in "
                    f"{n_views - no_board} views, detect_corners in {len(both)}"
                )
            # ``both`` holds the views where both detections are arrays
            px_err = np.concatenate(
                [
                    cast("npt.NDArray[np.float64]", dets[i][0]) - views[i].kinect_corners_px
                    for i in both
                ]
                + [
                    cast("npt.NDArray[np.float64]", dets[i][1]) - views[i].leap_corners_px
                    for i in both
                ]
            )
            cases.append(
                {
                    "noise": noise,
                    "blur": blur,
                    "seed": seed,
                    "truth": truth,
                    "framenum": np.array(both, dtype=np.int64),
                    "kinect_corners": np.array([dets[i][0] for i in both]),
                    "leap_corners": np.array([dets[i][1] for i in both]),
                    "det_px": float(np.sqrt(np.mean(np.sum(px_err**2, axis=1)))),
                    "det_s": det_s,
                    "ours": _error(res.leap2kinect, truth),
                    "ours_s": ours_s,
                    "ours_used": len(res.views_used),
                }
            )
    info = {"cams": cams, "board": board, "ko": ko, "lo": lo}
    return cases, info


def _run_aniposelib(
    python: Path, cases: list[dict[str, Any]], info: dict[str, Any]
) -> tuple[dict[tuple[int, str], dict[str, Any]], str]:
    board = info["board"]
    n_corners = board.cols * board.rows
    arrays: dict[str, np.ndarray] = {
        "n_cases": np.array(len(cases)),
        "modes": np.array(MODES),
        "board": np.array([board.cols, board.rows, board.square_m], dtype=np.float64),
    }
    for name, cam in info["cams"].items():
        arrays[f"{name}_matrix"] = np.asarray(cam.camera_matrix)
        arrays[f"{name}_dist"] = np.asarray(cam.dist_coeffs)
        arrays[f"{name}_size"] = np.array(cam.image_size)
    for i, case in enumerate(cases):
        arrays[f"c{i}_framenum"] = case["framenum"]
        for name in CAMERAS:
            corners = case[f"{name}_corners"]
            arrays[f"c{i}_{name}_corners"] = corners
            arrays[f"c{i}_{name}_ids"] = np.tile(np.arange(n_corners), (len(corners), 1))
    with tempfile.TemporaryDirectory(prefix="armcap-bench-aniposelib-") as tmp:
        in_path, out_path = Path(tmp) / "rows.npz", Path(tmp) / "result.json"
        # numpy's stub types **kwds against allow_pickle (bool) too
        np.savez(in_path, **arrays)  # type: ignore[arg-type]
        env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
        r = subprocess.run(
            [str(python), str(Path(__file__).resolve()), "--worker", str(in_path), str(out_path)],
            capture_output=True,
            text=True,
            env=env,
        )
        if r.returncode != 0 or not out_path.exists():
            tail = "\n".join(r.stderr.strip().splitlines()[-15:])
            raise RuntimeError(f"aniposelib worker failed (exit {r.returncode}):\n{tail}")
        out = json.loads(out_path.read_text())
    return {(res["case"], res["mode"]): res for res in out["results"]}, out["aniposelib"]


def _fmt(errs: list[tuple[float, float]]) -> str:
    e = np.array(errs, dtype=np.float64).reshape(-1, 2)
    ok = np.all(np.isfinite(e), axis=1)
    if not ok.any():
        return f"{'failed':>27}"
    e = e[ok]
    fails = "" if ok.all() else f" ({(~ok).sum()} failed)"
    return (
        f"{e[:, 0].mean():6.2f} {e[:, 0].max():6.2f}  {e[:, 1].mean():6.3f} {e[:, 1].max():6.3f}"
        + fails
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--setups", type=int, default=4, help="random setups per noise level")
    parser.add_argument("--views", type=int, default=12, help="board views per setup")
    parser.add_argument("--venv", type=Path, default=None, help="aniposelib environment")
    parser.add_argument("--no-install", action="store_true", help="never create the venv")
    parser.add_argument("--worker", nargs=2, metavar=("IN_NPZ", "OUT_JSON"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        _worker(*args.worker)
        return 0

    venv = args.venv or _default_venv()
    python, version = _ensure_aniposelib(venv, install=not args.no_install)
    if python is None:
        print(f"aniposelib comparison skipped: {version}")
    cases, info = _simulate(args.setups, args.views)
    board = info["board"]
    anip: dict[tuple[int, str], dict[str, Any]] = {}
    if python is not None:
        try:
            anip, version = _run_aniposelib(python, cases, info)
        except RuntimeError as exc:
            print(f"aniposelib comparison skipped: {exc}")
            python = None
    for i, case in enumerate(cases):
        for mode in MODES:
            res = anip.get((i, mode))
            if res is None or "failed" in res:
                case[mode], case[f"{mode}_s"] = (np.nan, np.nan), np.nan
                if res is not None:
                    print(
                        f"aniposelib {mode}, noise {case['noise']}, setup {case['seed']}: "
                        f"{res['failed']}"
                    )
                continue
            est = _leap2kinect_from_aniposelib(res, info["ko"], info["lo"])
            case[mode], case[f"{mode}_s"] = _error(est, case["truth"]), res["seconds"]

    print(
        f"board {board.cols}x{board.rows} {board.square_m} m, {args.views} views, "
        f"{args.setups} setups per noise level; leap2kinect error vs truth, mean and max "
        "over setups: mm_mean mm_max  deg_mean deg_max"
    )
    if python is not None:
        print(
            f"aniposelib {version}: 'fixed' = true intrinsics held fixed (extrinsics only), "
            "'own' = its own intrinsics (initCameraMatrix2D, f + k1 refined)"
        )
    cols = [("ours", "ours")] + ([("fixed", "anip fixed"), ("own", "anip own")] if python else [])
    head = f"{'noise':>5} {'blur':>4} {'det_px':>6}  " + "  ".join(f"{t:<27}" for _, t in cols)
    head += "  det_s  ours_s" + ("  fixed_s  own_s" if python else "")
    print(head)
    for noise, blur in NOISE_LEVELS:
        sel = [c for c in cases if c["noise"] == noise and c["blur"] == blur]
        line = f"{noise:5.1f} {blur:4.1f} {np.mean([c['det_px'] for c in sel]):6.3f}  "
        line += "  ".join(f"{_fmt([c[key] for c in sel]):<27}" for key, _ in cols)
        line += f"  {np.mean([c['det_s'] for c in sel]):5.2f}"
        line += f"  {np.mean([c['ours_s'] for c in sel]):6.2f}"
        if python:
            line += f"  {np.nanmean([c['fixed_s'] for c in sel]):7.2f}"
            line += f"  {np.nanmean([c['own_s'] for c in sel]):5.2f}"
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
