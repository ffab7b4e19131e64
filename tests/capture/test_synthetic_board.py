"""Synthetic checkerboard images: geometry, ground truth and rendering accuracy."""

from __future__ import annotations

from typing import TYPE_CHECKING, TypedDict

import cv2
import numpy as np
import pytest
from armcap.capture import (
    BoardView,
    PinholeCamera,
    board_corners_m,
    example_leap2kinect,
    kinect_ir_camera,
    leap_camera,
    render_board_views,
    transform_from_rotation_origin,
)
from armcap.configs import BoardConfig, CalibrationConfig

if TYPE_CHECKING:
    from typing_extensions import Unpack

BOARD = BoardConfig(cols=7, rows=6, square_m=0.04)


def _optical2sensor() -> tuple[np.ndarray, np.ndarray]:
    cfg = CalibrationConfig()
    return (
        transform_from_rotation_origin(
            cfg.kinect_optical2kinect_rotation, cfg.kinect_optical_origin_m
        ),
        transform_from_rotation_origin(cfg.leap_optical2leap_rotation, cfg.leap_optical_origin_m),
    )


class _RenderOptions(TypedDict, total=False):
    """The optional keyword arguments of ``render_board_views``."""

    noise_std: float
    blur_sigma_px: float
    supersample: int
    max_view_angle_deg: float


def _render(seed: int, n_views: int, **kwargs: Unpack[_RenderOptions]) -> tuple[BoardView, ...]:
    kinect_optical2kinect, leap_optical2leap = _optical2sensor()
    return render_board_views(
        BOARD,
        leap2kinect=example_leap2kinect(),
        kinect_camera=kinect_ir_camera(),
        leap_camera=leap_camera(),
        kinect_optical2kinect=kinect_optical2kinect,
        leap_optical2leap=leap_optical2leap,
        rng=np.random.default_rng(seed),
        n_views=n_views,
        **kwargs,
    )


@pytest.fixture(scope="module")
def views() -> tuple[BoardView, ...]:
    return _render(3, 4)


def test_camera_projection_matches_opencv() -> None:
    rng = np.random.default_rng(0)
    points = rng.uniform([-0.4, -0.3, 0.4], [0.4, 0.3, 1.5], size=(50, 3))
    for camera in (kinect_ir_camera(), leap_camera()):
        expected, _ = cv2.projectPoints(
            points, np.zeros(3), np.zeros(3), camera.camera_matrix, camera.dist_coeffs
        )
        np.testing.assert_allclose(camera.project(points), expected[:, 0], atol=1e-9)
        rays, valid = camera.rays(camera.project(points))
        assert valid.all()
        np.testing.assert_allclose(rays[:, :2], points[:, :2] / points[:, 2:], atol=1e-9)


def test_camera_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="camera 'x': camera_matrix must be 3x3"):
        PinholeCamera("x", np.eye(2), np.zeros(5), (10, 10))
    with pytest.raises(ValueError, match="at most 5 distortion"):
        PinholeCamera("x", np.eye(3), np.zeros(8), (10, 10))
    assert np.isnan(kinect_ir_camera().project(np.array([0.0, 0.0, -1.0]))).all()


def test_ground_truth_is_consistent(views: tuple[BoardView, ...]) -> None:
    leap2kinect = example_leap2kinect()
    for view in views:
        for pose in (view.board2kinect, view.board2leap):
            r = pose[:3, :3]
            np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
            assert np.linalg.det(r) == pytest.approx(1.0)
        np.testing.assert_allclose(view.board2kinect, leap2kinect @ view.board2leap, atol=1e-12)
        # The board hovers 0.25-0.45 m above the Leap (board centre, leap +Y up).
        middle = np.array([3 * 0.04, 2.5 * 0.04, 0.0, 1.0])
        assert 0.25 <= (view.board2leap @ middle)[1] <= 0.45
        # Its printed face (-z) looks down toward the Leap and toward the Kinect (-Z).
        assert view.board2leap[1, 2] > 0.3
        assert view.board2kinect[2, 2] > 0.3
        assert view.kinect_image.dtype == np.uint8 and view.kinect_image.shape == (424, 512)
        assert view.leap_image.shape == (480, 640)
        assert not view.kinect_image.flags.writeable


def test_true_corners_are_the_projections(views: tuple[BoardView, ...]) -> None:
    kinect_optical2kinect, leap_optical2leap = _optical2sensor()
    corners = board_corners_m(BOARD.cols, BOARD.rows, BOARD.square_m)
    homogeneous = np.concatenate([corners, np.ones((len(corners), 1))], axis=1)
    for view in views:
        optical = (np.linalg.inv(leap_optical2leap) @ view.board2leap @ homogeneous.T).T
        np.testing.assert_allclose(
            view.leap_corners_px, leap_camera().project(optical[:, :3]), atol=1e-9
        )
        assert np.all(view.kinect_corners_px > 0)
        assert np.all(view.kinect_corners_px[:, 0] < 512)


def test_rendered_corners_match_true_projections(views: tuple[BoardView, ...]) -> None:
    errors = []
    for view in views:
        for image, truth in (
            (view.kinect_image, view.kinect_corners_px),
            (view.leap_image, view.leap_corners_px),
        ):
            found, corners = cv2.findChessboardCorners(image, (BOARD.cols, BOARD.rows))
            assert found
            criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 100, 1e-5)
            corners = cv2.cornerSubPix(image, corners, (4, 4), (-1, -1), criteria)
            errors.append(np.linalg.norm(corners.reshape(-1, 2) - truth, axis=1))
    error_px = np.concatenate(errors)
    assert np.sqrt(np.mean(error_px**2)) < 0.1
    # cornerSubPix itself is biased by a few hundredths of a pixel on steep views.
    assert error_px.max() < 0.4


def test_edge_shortcut_equals_full_supersampling() -> None:
    from armcap.capture import _synthetic_board as sb

    kinect_optical2kinect, _ = _optical2sensor()
    view = _render(11, 1)[0]
    board2optical = np.linalg.inv(kinect_optical2kinect) @ view.board2kinect
    camera = kinect_ir_camera()
    fast = sb._render(BOARD, camera, board2optical, supersample=4)
    ys, xs = np.nonzero(fast != fast[0, 0])
    y0, y1, x0, x1 = ys.min() - 2, ys.max() + 3, xs.min() - 2, xs.max() + 3
    offsets = (np.arange(4) + 0.5) / 4 - 0.5
    gx, gy = np.meshgrid(np.arange(x0, x1), np.arange(y0, y1))
    sx = gx[..., None, None] + offsets[None, None, None, :]
    sy = gy[..., None, None] + offsets[None, None, :, None]
    sx, sy = np.broadcast_arrays(sx, sy)
    rays, _ = camera.rays(np.stack([sx, sy], axis=-1))
    full = sb._intensity(BOARD, sb._labels(BOARD, board2optical, rays)).mean(axis=(-1, -2))
    np.testing.assert_allclose(fast[y0:y1, x0:x1], full, atol=1e-12)


def test_corner_square_before_corner_zero_is_black(views: tuple[BoardView, ...]) -> None:
    for view in views:
        for image, c in (
            (view.kinect_image, view.kinect_corners_px),
            (view.leap_image, view.leap_corners_px),
        ):
            # Centre of the outer square diagonally before corner 0, and after the last.
            before = c[0] - 0.5 * (c[1] - c[0]) - 0.5 * (c[BOARD.cols] - c[0])
            after = c[-1] + 0.5 * (c[-1] - c[-2]) + 0.5 * (c[-1] - c[-1 - BOARD.cols])
            x, y = np.rint(before).astype(int)
            assert image[y, x] < 60
            x, y = np.rint(after).astype(int)
            assert image[y, x] > 180


def test_reproducible_and_noise() -> None:
    a = _render(7, 1)
    b = _render(7, 1)
    np.testing.assert_array_equal(a[0].leap_image, b[0].leap_image)
    noisy = _render(7, 1, noise_std=4.0, blur_sigma_px=0.8)
    np.testing.assert_allclose(noisy[0].board2leap, a[0].board2leap)
    background = noisy[0].kinect_image[:20, :20].astype(float)
    assert 2.0 < background.std() < 6.0
    assert a[0].kinect_image[:20, :20].std() == 0.0


def test_impossible_geometry_is_an_error() -> None:
    kinect_optical2kinect, leap_optical2leap = _optical2sensor()
    behind = example_leap2kinect()
    behind[2, 3] = -1.1  # the Leap behind the Kinect: no board is seen by both
    with pytest.raises(ValueError, match="found only 0 of 2 board poses"):
        render_board_views(
            BOARD,
            leap2kinect=behind,
            kinect_camera=kinect_ir_camera(),
            leap_camera=leap_camera(),
            kinect_optical2kinect=kinect_optical2kinect,
            leap_optical2leap=leap_optical2leap,
            rng=np.random.default_rng(0),
            n_views=2,
        )
