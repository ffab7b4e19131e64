"""``armcap calibrate``: camera intrinsics, the checkerboard leap2kinect, synthetic boards."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from ._cli import (
    add_common_args,
    at_least_one,
    config_from_args,
    non_negative_float,
    non_negative_int,
    positive_float,
)

__all__ = ["register"]


def _board_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--board",
        required=True,
        metavar="COLSxROWS",
        help="inner corners, one count odd and one even (e.g. 9x6)",
    )
    parser.add_argument(
        "--square", required=True, type=positive_float, metavar="METRES", help="square size"
    )
    parser.add_argument("--json", action="store_true", help="print the result as JSON")


def register(sub: Any) -> None:
    """Add the ``calibrate`` subcommand and its subcommands."""
    parser: argparse.ArgumentParser = sub.add_parser(
        "calibrate",
        help="camera intrinsics and leap2kinect from checkerboard images",
        description="Calibrate the cameras and the Leap-to-Kinect transform from "
        "checkerboard images (results in TOML, stated between the tracking frames).",
    )
    add_common_args(parser)
    calib = parser.add_subparsers(dest="calibrate_command", metavar="SUBCOMMAND")
    calib.required = True

    intr = calib.add_parser(
        "intrinsics",
        help="intrinsics of one camera from checkerboard images",
        description="Detect the board (sub-pixel corners), run cv2.calibrateCamera, write "
        "fx, fy, cx, cy, distortion, the overall and per-view reprojection errors and the "
        "views where no board was found.",
    )
    intr.add_argument("images", nargs="+", metavar="IMAGE")
    _board_args(intr)
    intr.add_argument("--out", required=True, metavar="TOML", help="output intrinsics file")
    intr.add_argument("--name", default="camera", help="camera name stored in the file")
    intr.add_argument(
        "--fix-aspect-ratio", action="store_true", help="hold fx/fy fixed (CALIB_FIX_ASPECT_RATIO)"
    )
    intr.add_argument(
        "--subpix-window",
        type=at_least_one,
        metavar="PX",
        help="sub-pixel window half size (default: calibration.subpix_window_px)",
    )
    add_common_args(intr)
    intr.set_defaults(handler=_run_intrinsics)

    ext = calib.add_parser(
        "extrinsics",
        help="leap2kinect from board images seen by both sensors",
        description="The i-th --kinect image and the i-th --leap image must show the same "
        "board pose. Planar PnP per view and camera (both solutions), outlier rejection, "
        "rotation averaging and a joint reprojection refinement.",
    )
    ext.add_argument("--kinect", nargs="+", required=True, metavar="IMAGE")
    ext.add_argument("--leap", nargs="+", required=True, metavar="IMAGE")
    ext.add_argument("--kinect-intrinsics", required=True, metavar="TOML")
    ext.add_argument("--leap-intrinsics", required=True, metavar="TOML")
    _board_args(ext)
    ext.add_argument("--out", required=True, metavar="TOML", help="output calibration file")
    ext.add_argument("--no-refine", action="store_true", help="skip the joint refinement")
    add_common_args(ext)
    ext.set_defaults(handler=_run_extrinsics)

    synth = calib.add_parser(
        "render-synthetic",
        help="write synthetic board images of both sensors plus ground truth",
        description="Render the [synthetic.board] checkerboard as the Kinect IR camera and "
        "the Leap camera see it, with the true intrinsics and the leap2kinect of the synthetic "
        "session of the same config and seed (what 'armcap capture --kinect synthetic --leap "
        "synthetic' records), so that the extrinsics command can be tried and checked and its "
        "result used to process that session.",
    )
    synth.add_argument("--out", required=True, metavar="DIR")
    synth.add_argument(
        "--seed", type=non_negative_int, help="random seed (default: synthetic.seed)"
    )
    synth.add_argument(
        "--views", type=at_least_one, help="number of views (default: synthetic.board.n_views)"
    )
    synth.add_argument(
        "--noise", type=non_negative_float, default=2.0, metavar="GREY", help="noise std (0..255)"
    )
    synth.add_argument(
        "--blur", type=non_negative_float, default=0.6, metavar="PX", help="blur sigma"
    )
    add_common_args(synth)
    synth.set_defaults(handler=_run_render)

    skel = calib.add_parser(
        "skeleton",
        help="leap2kinect and clock offset from the skeleton streams of a raw session",
        description="Pair the Kinect wrist, hand, thumb and hand tip with the Leap wrist, "
        "palm, thumb and index tips over a raw session (no board), align the device clocks "
        "by the cross-correlation of hand speeds, and fit leap2kinect robustly.",
    )
    skel.add_argument("session", metavar="RAW_MCAP")
    skel.add_argument("--out", required=True, metavar="TOML", help="output calibration file")
    skel.add_argument(
        "--initial", metavar="TOML", help="a calibration (e.g. checkerboard) to refine"
    )
    skel.add_argument("--arm", choices=("right", "left"), default="right")
    skel.add_argument("--json", action="store_true", help="print the result as JSON")
    add_common_args(skel)
    skel.set_defaults(handler=_run_skeleton)


def _run_intrinsics(args: argparse.Namespace) -> int:
    import dataclasses

    from .calibration import calibrate_intrinsics, parse_board, write_intrinsics

    config = config_from_args(args).calibration
    if args.subpix_window is not None:
        config = dataclasses.replace(config, subpix_window_px=args.subpix_window)
    board = parse_board(args.board)
    intr = calibrate_intrinsics(
        args.images,
        board,
        args.square,
        name=args.name,
        fix_aspect_ratio=args.fix_aspect_ratio,
        config=config,
    )
    write_intrinsics(intr, args.out)
    if args.json:
        print(json.dumps(intr.to_json()))
    else:
        print(
            f"{intr.name}: fx {intr.fx:.2f} fy {intr.fy:.2f} cx {intr.cx:.2f} cy {intr.cy:.2f} px, "
            f"RMS {intr.rms_px:.3f} px over {len(intr.views)} views"
        )
        if intr.failed_views:
            print("no board found in: " + ", ".join(intr.failed_views))
        print(f"wrote {args.out}")
    return 0


def _run_extrinsics(args: argparse.Namespace) -> int:
    from .calibration import calibrate_extrinsics, parse_board, read_intrinsics, write_calibration

    config = config_from_args(args).calibration
    board = parse_board(args.board)
    result = calibrate_extrinsics(
        args.kinect,
        args.leap,
        board,
        args.square,
        read_intrinsics(args.kinect_intrinsics),
        read_intrinsics(args.leap_intrinsics),
        config=config,
        refine=not args.no_refine,
    )
    write_calibration(result, args.out)
    if args.json:
        print(json.dumps(result.to_json()))
    else:
        t = result.leap2kinect[:3, 3]
        print(
            f"leap2kinect: Leap origin at ({t[0]:+.4f}, {t[1]:+.4f}, {t[2]:+.4f}) m in the "
            f"kinect frame; spread over {len(result.views_used)} views {result.spread_mm:.2f} mm, "
            f"{result.spread_deg:.3f} deg; reprojection kinect {result.kinect_reprojection_px:.3f}"
            f" px, leap {result.leap_reprojection_px:.3f} px"
        )
        for name, reason in zip(result.views_rejected, result.rejection_reasons, strict=True):
            print(f"rejected {name}: {reason}")
        print(f"wrote {args.out}")
    return 0


def _run_skeleton(args: argparse.Namespace) -> int:
    from .calibration import calibrate_skeleton_file, write_skeleton_calibration

    config = config_from_args(args).calibration
    result = calibrate_skeleton_file(
        args.session, config=config, initial=args.initial, arm=args.arm
    )
    write_skeleton_calibration(result, args.out)
    if args.json:
        print(json.dumps(result.to_json()))
    else:
        t = result.leap2kinect[:3, 3]
        print(
            f"leap2kinect: Leap origin at ({t[0]:+.4f}, {t[1]:+.4f}, {t[2]:+.4f}) m in the "
            f"kinect frame; spread over {len(result.blocks)} blocks {result.spread_mm:.2f} mm, "
            f"{result.spread_deg:.3f} deg; clock offset {result.clock_offset_ns} ns"
        )
        print(result.message)
        print(f"wrote {args.out}")
    return 0


def _run_render(args: argparse.Namespace) -> int:
    import dataclasses

    import cv2

    from .calibration import CameraIntrinsics, write_intrinsics
    from .capture import generate_session, kinect_ir_camera, leap_camera
    from .configs import dumps_toml

    config = config_from_args(args)
    board = config.synthetic.board
    seed = config.synthetic.seed if args.seed is None else args.seed
    n_views = board.n_views if args.views is None else args.views
    # the sensors where the synthetic session of this config and seed has them, so that
    # the calibration fits what `armcap capture --kinect synthetic --leap synthetic` records
    session = generate_session(dataclasses.replace(config.synthetic, seed=seed))
    leap2kinect = session.truth.leap2kinect
    views = session.board_views(
        noise_std=args.noise,
        blur_sigma_px=args.blur,
        n_views=n_views,
        calibration=config.calibration,
    )
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for view in views:
        for sensor, image in (("kinect", view.kinect_image), ("leap", view.leap_image)):
            path = out / f"{sensor}_{view.index:02d}.png"
            if not cv2.imwrite(str(path), image):
                raise OSError(f"{path}: cannot write the image")
    for cam in (kinect_ir_camera(), leap_camera()):
        write_intrinsics(
            CameraIntrinsics(
                cam.name,
                cam.camera_matrix,
                cam.dist_coeffs,
                cam.image_size,
                rms_px=0.0,
                board=(board.cols, board.rows),
                square_m=board.square_m,
            ),
            out / f"{cam.name.split('_')[0]}_intrinsics.toml",
        )
    truth = {
        "ground_truth": {
            "seed": seed,
            "noise_std": args.noise,
            "blur_sigma_px": args.blur,
            "leap2kinect": leap2kinect.tolist(),
            "board": {"cols": board.cols, "rows": board.rows, "square_m": board.square_m},
            "views": {
                f"view_{v.index:02d}": {
                    "board2kinect": v.board2kinect.tolist(),
                    "board2leap": v.board2leap.tolist(),
                }
                for v in views
            },
        }
    }
    (out / "ground_truth.toml").write_text(dumps_toml(truth), encoding="utf-8")
    print(
        f"wrote {len(views)} Kinect and Leap board images, true intrinsics and ground truth "
        f"to {out}"
    )
    print(
        f"try: armcap calibrate extrinsics --kinect {out}/kinect_*.png --leap {out}/leap_*.png "
        f"--kinect-intrinsics {out}/kinect_intrinsics.toml --leap-intrinsics "
        f"{out}/leap_intrinsics.toml --board {board.cols}x{board.rows} --square {board.square_m} "
        f"--out {out}/calibration.toml"
    )
    return 0
