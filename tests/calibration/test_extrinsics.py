"""leap2kinect from synthetic board images against the ground truth."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest
from armcap.calibration import (
    CalibrationError,
    CalibrationResult,
    CameraIntrinsics,
    calibrate_extrinsics,
    mean_rotation,
    optical2sensor_from_config,
    rotation_angle_deg,
)
from armcap.capture import (
    BoardView,
    PinholeCamera,
    example_leap2kinect,
    kinect_ir_camera,
    leap_camera,
    render_board_views,
)
from armcap.configs import BoardConfig, CalibrationConfig

BOARD = BoardConfig(cols=7, rows=6, square_m=0.04)
TRUTH = example_leap2kinect()


def _intrinsics(camera: PinholeCamera) -> CameraIntrinsics:
    return CameraIntrinsics(
        camera.name, camera.camera_matrix, camera.dist_coeffs, camera.image_size, rms_px=0.0
    )


def _views(
    seed: int, n_views: int, noise_std: float, blur_sigma_px: float
) -> tuple[BoardView, ...]:
    kinect_optical2kinect, leap_optical2leap = optical2sensor_from_config(CalibrationConfig())
    return render_board_views(
        BOARD,
        leap2kinect=TRUTH,
        kinect_camera=kinect_ir_camera(),
        leap_camera=leap_camera(),
        kinect_optical2kinect=kinect_optical2kinect,
        leap_optical2leap=leap_optical2leap,
        rng=np.random.default_rng(seed),
        n_views=n_views,
        noise_std=noise_std,
        blur_sigma_px=blur_sigma_px,
    )


def _calibrate(views: tuple[BoardView, ...], **kwargs: Any) -> CalibrationResult:
    return calibrate_extrinsics(
        [v.kinect_image for v in views],
        [v.leap_image for v in views],
        (BOARD.cols, BOARD.rows),
        BOARD.square_m,
        _intrinsics(kinect_ir_camera()),
        _intrinsics(leap_camera()),
        kinect_names=[f"kinect_{v.index}" for v in views],
        leap_names=[f"leap_{v.index}" for v in views],
        **kwargs,
    )


def _error(estimate: npt.NDArray[np.float64]) -> tuple[float, float]:
    mm = float(np.linalg.norm(estimate[:3, 3] - TRUTH[:3, 3]) * 1000.0)
    return mm, rotation_angle_deg(estimate[:3, :3] @ TRUTH[:3, :3].T)


@pytest.fixture(scope="module")
def clean_views() -> tuple[BoardView, ...]:
    return _views(1, 10, 0.0, 0.0)


@pytest.fixture(scope="module")
def noisy_views() -> tuple[BoardView, ...]:
    # Realistic: IR sensor noise of 4 grey levels and a 0.8 px defocus blur.
    return _views(2, 10, 4.0, 0.8)


def test_recovers_leap2kinect_without_noise(clean_views: tuple[BoardView, ...]) -> None:
    result = _calibrate(clean_views)
    mm, deg = _error(result.leap2kinect)
    assert mm < 1.0 and deg < 0.1
    assert result.refined and len(result.views_used) == 10 and result.views_rejected == ()
    assert result.kinect_reprojection_px < 0.3 and result.leap_reprojection_px < 0.3
    r = result.leap2kinect[:3, :3]
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)
    np.testing.assert_array_equal(result.leap2kinect[3], (0, 0, 0, 1))


def test_recovers_leap2kinect_with_noise_and_blur(noisy_views: tuple[BoardView, ...]) -> None:
    result = _calibrate(noisy_views)
    mm, deg = _error(result.leap2kinect)
    assert mm < 3.0 and deg < 0.3
    assert 0.0 < result.spread_mm < 10.0 and 0.0 < result.spread_deg < 1.0
    unrefined = _calibrate(noisy_views, refine=False)
    mm_mean, deg_mean = _error(unrefined.leap2kinect)
    assert mm_mean < 3.0 and deg_mean < 0.3
    assert not unrefined.refined


def test_transform_directions_against_ground_truth(clean_views: tuple[BoardView, ...]) -> None:
    view = clean_views[0]
    # DESIGN.md's composition: leap2kinect = board2kinect @ inv(board2leap).
    np.testing.assert_allclose(
        view.board2kinect @ np.linalg.inv(view.board2leap), TRUTH, atol=1e-12
    )
    # The thesis's T_LtoK = T_LtoBoard . T_KtoBoard^-1, with the PnP poses, is the inverse.
    thesis = view.board2leap @ np.linalg.inv(view.board2kinect)
    np.testing.assert_allclose(thesis, np.linalg.inv(TRUTH), atol=1e-12)


def test_mismatched_view_is_rejected_as_outlier(clean_views: tuple[BoardView, ...]) -> None:
    views = list(clean_views[:6])
    swapped = dataclasses.replace(views[2], leap_image=clean_views[7].leap_image)
    views[2] = swapped
    result = _calibrate(tuple(views))
    assert result.views_rejected == ("kinect_2+leap_2",)
    assert "outlier" in result.rejection_reasons[0]
    mm, deg = _error(result.leap2kinect)
    assert mm < 1.0 and deg < 0.1


def test_too_few_common_views(clean_views: tuple[BoardView, ...]) -> None:
    blank = np.full_like(clean_views[0].leap_image, 100)
    with pytest.raises(
        CalibrationError, match=r"only 2 views where both cameras see the board.*leap_2"
    ):
        calibrate_extrinsics(
            [v.kinect_image for v in clean_views[:3]],
            [clean_views[0].leap_image, clean_views[1].leap_image, blank],
            (7, 6),
            0.04,
            _intrinsics(kinect_ir_camera()),
            _intrinsics(leap_camera()),
            leap_names=["leap_0", "leap_1", "leap_2"],
        )


def test_bad_inputs(clean_views: tuple[BoardView, ...]) -> None:
    k = [v.kinect_image for v in clean_views[:3]]
    leap = [v.leap_image for v in clean_views[:3]]
    kin, lp = _intrinsics(kinect_ir_camera()), _intrinsics(leap_camera())
    with pytest.raises(CalibrationError, match="3 Kinect images but 2 Leap images"):
        calibrate_extrinsics(k, leap[:2], (7, 6), 0.04, kin, lp)
    with pytest.raises(CalibrationError, match="intrinsics of camera 'leap' are for 640x480"):
        calibrate_extrinsics(k, k, (7, 6), 0.04, kin, lp)
    with pytest.raises(CalibrationError, match="180-degree turn"):
        calibrate_extrinsics(k, leap, (8, 6), 0.04, kin, lp)
    bad = CalibrationConfig(leap_optical2leap_rotation=((1.0, 0, 0), (0, 1.0, 0), (0, 0, -1.0)))
    with pytest.raises(CalibrationError, match="leap_optical2leap_rotation.*not a rotation"):
        calibrate_extrinsics(k, leap, (7, 6), 0.04, kin, lp, config=bad)


def test_mean_rotation_is_a_proper_rotation() -> None:
    rng = np.random.default_rng(0)
    base = TRUTH[:3, :3]
    small = []
    for _ in range(20):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = np.deg2rad(rng.normal(0, 0.5))
        kx = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        small.append((np.eye(3) + np.sin(angle) * kx + (1 - np.cos(angle)) * kx @ kx) @ base)
    mean = mean_rotation(np.asarray(small))
    np.testing.assert_allclose(mean.T @ mean, np.eye(3), atol=1e-12)
    assert np.linalg.det(mean) == pytest.approx(1.0)
    assert rotation_angle_deg(mean @ base.T) < 0.3
    assert rotation_angle_deg(np.diag([1.0, -1.0, -1.0])) == pytest.approx(180.0)
