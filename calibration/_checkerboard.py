"""Checkerboard corner detection with sub-pixel refinement and a canonical corner order.

Corners come back in OpenCV's row-by-row order, turned so that the outer square diagonally
before corner 0 is black (the convention of :mod:`armcap.capture`'s synthetic board and of
OpenCV's own sample photos). That is only possible on a board with one odd and one even
inner-corner count: on any other board the two outer corner squares have the same colour,
and a 180° turn of the board cannot be told from the image.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt

from ._errors import CalibrationError

__all__ = ["check_board_pattern", "detect_corners", "parse_board", "read_gray"]

FloatArray = npt.NDArray[np.float64]
UInt8Array = npt.NDArray[np.uint8]


def check_board_pattern(cols: int, rows: int) -> tuple[int, int]:
    """Check that a board's inner-corner counts fix its orientation.

    Raises
    ------
    CalibrationError
        If both counts are odd or both even, or smaller than 3.
    """
    if cols < 3 or rows < 3:
        raise CalibrationError(f"board {cols}x{rows}: need at least 3x3 inner corners")
    if cols % 2 == rows % 2:
        kind = "odd" if cols % 2 else "even"
        raise CalibrationError(
            f"board {cols}x{rows}: both inner-corner counts are {kind}, so the board looks "
            "the same after a 180-degree turn and every pose (and leap2kinect) could be off "
            "by 180 degrees; use a board with one odd and one even count (e.g. 7x6 or 9x6)"
        )
    return cols, rows


def parse_board(text: str) -> tuple[int, int]:
    """Parse ``"COLSxROWS"`` (inner corners), e.g. ``"9x6"``, and check it."""
    try:
        cols_text, rows_text = text.lower().split("x")
        cols, rows = int(cols_text), int(rows_text)
    except ValueError:
        raise CalibrationError(
            f"board '{text}': expected COLSxROWS inner corners, e.g. 9x6"
        ) from None
    return check_board_pattern(cols, rows)


def read_gray(path: str | Path) -> UInt8Array:
    """Read an image file as 8-bit greyscale.

    Raises
    ------
    CalibrationError
        If the file does not exist, is empty, is a JPEG cut short (its last scan has no end marker:
        OpenCV would decode its top and leave the rest grey) or is not an image OpenCV can
        read.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        reason = "no such file" if isinstance(exc, FileNotFoundError) else exc.strerror or exc
        raise CalibrationError(f"{path}: {reason}", files=(str(path),)) from None
    if not data:  # (cv2.imdecode raises on an empty buffer instead of returning None)
        raise CalibrationError(f"{path}: empty file (0 bytes)", files=(str(path),))
    if data[:2] == _JPEG_START and data.rfind(_JPEG_END) < data.rfind(_JPEG_SCAN):
        raise CalibrationError(
            f"{path}: JPEG cut short ({len(data)} bytes, no end of image after its last "
            "scan): copy the photo again",
            files=(str(path),),
        )
    image = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise CalibrationError(f"{path}: cannot read as an image", files=(str(path),))
    return np.asarray(image, dtype=np.uint8)


#: JPEG markers: start of image, start of scan, end of image (an EXIF thumbnail has its own
#: scan and end before the main image's scan).
_JPEG_START, _JPEG_SCAN, _JPEG_END = b"\xff\xd8", b"\xff\xda", b"\xff\xd9"


def _patch_median(image: UInt8Array, xy: FloatArray) -> float:
    h, w = image.shape
    x, y = int(round(float(xy[0]))), int(round(float(xy[1])))
    if not (0 <= x < w and 0 <= y < h):
        return float("nan")
    return float(np.median(image[max(y - 1, 0) : y + 2, max(x - 1, 0) : x + 2]))


def _orient(image: UInt8Array, corners: FloatArray, cols: int) -> FloatArray:
    """Reverse the order if the outer square before corner 0 is the white one."""
    c = corners
    before = c[0] - 0.35 * (c[1] - c[0]) - 0.35 * (c[cols] - c[0])
    after = c[-1] + 0.35 * (c[-1] - c[-2]) + 0.35 * (c[-1] - c[-1 - cols])
    dark_before, dark_after = _patch_median(image, before), _patch_median(image, after)
    if np.isfinite(dark_before) and np.isfinite(dark_after) and dark_before > dark_after:
        return c[::-1].copy()
    return c


def detect_corners(
    image: UInt8Array,
    board: tuple[int, int],
    *,
    subpix_window_px: int = 5,
    subpix_iterations: int = 30,
) -> FloatArray | None:
    """Find the inner corners of a checkerboard to sub-pixel accuracy.

    OpenCV's ``findChessboardCorners`` (adaptive threshold, normalised image), falling back
    on ``findChessboardCornersSB``; then ``cornerSubPix`` with a window no wider than 40 %
    of the corner spacing (a wider window reaches the neighbouring corners and biases the
    estimate on small boards).

    Parameters
    ----------
    image : ndarray of shape (height, width), uint8
        Greyscale image.
    board : tuple of int
        ``(cols, rows)`` inner corners; checked with :func:`check_board_pattern`.
    subpix_window_px : int
        Largest half size of the refinement window, pixels.
    subpix_iterations : int
        Iterations of the refinement.

    Returns
    -------
    ndarray of shape (cols * rows, 2) or None
        Corner pixels in the canonical order (module docstring); None if no board.
    """
    cols, rows = check_board_pattern(*board)
    gray = np.ascontiguousarray(image, dtype=np.uint8)
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    found, corners = cv2.findChessboardCorners(gray, (cols, rows), flags=flags)
    if not found:
        found, corners = cv2.findChessboardCornersSB(gray, (cols, rows))
        if not found:
            return None
    pts = np.asarray(corners, dtype=np.float32).reshape(-1, 2)
    grid = pts.reshape(rows, cols, 2)
    spacing = min(
        float(np.min(np.linalg.norm(np.diff(grid, axis=1), axis=-1))),
        float(np.min(np.linalg.norm(np.diff(grid, axis=0), axis=-1))),
    )
    window = int(max(2, min(subpix_window_px, np.floor(0.4 * spacing))))
    criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, subpix_iterations, 1e-4)
    refined = cv2.cornerSubPix(gray, pts.reshape(-1, 1, 2), (window, window), (-1, -1), criteria)
    return _orient(gray, np.asarray(refined, dtype=np.float64).reshape(-1, 2), cols)
