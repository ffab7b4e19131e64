"""Checkerboard calibration accuracy over random synthetic setups (run this file directly).

For each noise level, renders several random setups (random leap2kinect around the example,
random board poses) and prints the mean and worst error of leap2kinect in mm and degrees.
"""

from __future__ import annotations

import numpy as np
from armcap.calibration import (
    CameraIntrinsics,
    calibrate_extrinsics,
    optical2sensor_from_config,
    rotation_angle_deg,
)
from armcap.capture import (
    PinholeCamera,
    example_leap2kinect,
    kinect_ir_camera,
    leap_camera,
    render_board_views,
)
from armcap.configs import BoardConfig, CalibrationConfig


def _intr(cam: PinholeCamera) -> CameraIntrinsics:
    return CameraIntrinsics(cam.name, cam.camera_matrix, cam.dist_coeffs, cam.image_size, 0.0)


def main(n_setups: int = 4, n_views: int = 12) -> None:
    board = BoardConfig()
    ko, lo = optical2sensor_from_config(CalibrationConfig())
    print(f"board {board.cols}x{board.rows} {board.square_m} m, {n_views} views, {n_setups} setups")
    print("noise_grey  blur_px  mean_mm  max_mm  mean_deg  max_deg")
    for noise, blur in ((0.0, 0.0), (2.0, 0.5), (4.0, 0.8), (8.0, 1.2)):
        errs = []
        for seed in range(n_setups):
            rng = np.random.default_rng(seed)
            truth = example_leap2kinect()
            truth[:3, 3] += rng.uniform(-0.05, 0.05, 3)
            views = render_board_views(
                board,
                leap2kinect=truth,
                kinect_camera=kinect_ir_camera(),
                leap_camera=leap_camera(),
                kinect_optical2kinect=ko,
                leap_optical2leap=lo,
                rng=rng,
                n_views=n_views,
                noise_std=noise,
                blur_sigma_px=blur,
            )
            res = calibrate_extrinsics(
                [v.kinect_image for v in views],
                [v.leap_image for v in views],
                (board.cols, board.rows),
                board.square_m,
                _intr(kinect_ir_camera()),
                _intr(leap_camera()),
            )
            est = res.leap2kinect
            errs.append(
                (
                    np.linalg.norm(est[:3, 3] - truth[:3, 3]) * 1000,
                    rotation_angle_deg(est[:3, :3] @ truth[:3, :3].T),
                )
            )
        e = np.array(errs)
        print(
            f"{noise:10.1f}  {blur:7.1f}  {e[:, 0].mean():7.3f}  {e[:, 0].max():6.3f}  "
            f"{e[:, 1].mean():8.4f}  {e[:, 1].max():7.4f}"
        )


if __name__ == "__main__":
    main()
