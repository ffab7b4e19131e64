"""Checkerboard detection: symmetric boards refused, canonical corner order, bad files."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from armcap.calibration import (
    CalibrationError,
    check_board_pattern,
    detect_corners,
    parse_board,
    read_gray,
)

DATA = Path(__file__).resolve().parent.parent / "data" / "checkerboard"


@pytest.mark.parametrize("board", [(8, 6), (9, 7), (4, 4)])
def test_symmetric_board_is_refused_with_the_reason(board: tuple[int, int]) -> None:
    with pytest.raises(CalibrationError, match="looks the same after a 180-degree turn"):
        check_board_pattern(*board)
    with pytest.raises(CalibrationError, match=f"board {board[0]}x{board[1]}"):
        detect_corners(np.zeros((50, 50), np.uint8), board)


def test_parse_board() -> None:
    assert parse_board("9x6") == (9, 6)
    assert parse_board("7X6") == (7, 6)
    with pytest.raises(CalibrationError, match="board 'nine': expected COLSxROWS"):
        parse_board("nine")
    with pytest.raises(CalibrationError, match="both inner-corner counts are even"):
        parse_board("8x6")


def test_detects_real_photo_in_opencv_order() -> None:
    image = read_gray(DATA / "left01.jpg")
    corners = detect_corners(image, (9, 6), subpix_window_px=11)
    assert corners is not None and corners.shape == (54, 2)
    # OpenCV's sample order for left01 (the yml's extrinsics rely on it): corner 0 at
    # the top left of the board, rows running left to right.
    assert corners[0, 0] < corners[8, 0] and corners[0, 1] < corners[-1, 1]
    assert np.linalg.norm(corners[0] - (244.0, 94.0)) < 5.0


def test_rotated_photo_gives_the_same_physical_corner_first() -> None:
    image = read_gray(DATA / "left01.jpg")
    corners = detect_corners(image, (9, 6))
    turned = np.ascontiguousarray(image[::-1, ::-1])
    corners_turned = detect_corners(turned, (9, 6))
    assert corners is not None and corners_turned is not None
    h, w = image.shape
    back = np.array([w - 1, h - 1]) - corners_turned
    np.testing.assert_allclose(back, corners, atol=0.3)


def test_no_board_and_bad_file(tmp_path: Path) -> None:
    assert detect_corners(np.full((120, 160), 128, np.uint8), (9, 6)) is None
    bad = tmp_path / "not_an_image.png"
    bad.write_text("hello")
    with pytest.raises(CalibrationError, match="not_an_image.png: cannot read as an image"):
        read_gray(bad)
    with pytest.raises(CalibrationError, match="nope.jpg: no such file"):
        read_gray(tmp_path / "nope.jpg")
    empty = tmp_path / "empty.png"  # before: a cv2.error traceback from imdecode
    empty.write_bytes(b"")
    with pytest.raises(CalibrationError, match=r"empty.png: empty file \(0 bytes\)"):
        read_gray(empty)
    # a photo cut short: OpenCV decoded its top and filled the rest grey, board and all
    whole = (DATA / "left01.jpg").read_bytes()
    cut = tmp_path / "cut.jpg"
    cut.write_bytes(whole[: len(whole) // 2])
    with pytest.raises(CalibrationError, match="cut.jpg: JPEG cut short"):
        read_gray(cut)
    np.testing.assert_array_equal(
        read_gray(DATA / "left01.jpg"), cv2.imread(str(DATA / "left01.jpg"), cv2.IMREAD_GRAYSCALE)
    )
