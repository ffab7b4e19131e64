"""Camera intrinsics from checkerboard images (Zhang's method through ``cv2.calibrateCamera``)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt

from ..capture import PinholeCamera, board_corners_m
from ..configs import CalibrationConfig
from ._checkerboard import check_board_pattern, detect_corners, read_gray
from ._errors import CalibrationError

__all__ = ["CameraIntrinsics", "calibrate_intrinsics", "load_images"]

FloatArray = npt.NDArray[np.float64]
UInt8Array = npt.NDArray[np.uint8]


@dataclass(frozen=True, slots=True)
class CameraIntrinsics:
    """A calibrated camera with its diagnostics.

    Attributes
    ----------
    name : str
        Camera name, e.g. ``"kinect_ir"``.
    camera_matrix : ndarray of shape (3, 3)
        Pixels.
    dist_coeffs : ndarray of shape (5,)
        OpenCV ``(k1, k2, p1, p2, k3)``.
    image_size : tuple of int
        ``(width, height)``, pixels.
    rms_px : float
        Overall RMS reprojection error, pixels.
    views : tuple of str
        Names (file names) of the views used.
    per_view_rms_px : tuple of float
        RMS reprojection error of each used view, pixels.
    failed_views : tuple of str
        Views where no board was found.
    std_px : tuple of float
        Standard deviations of ``(fx, fy, cx, cy)`` from OpenCV's covariance, pixels
        (0 for a parameter held fixed).
    board : tuple of int
        ``(cols, rows)`` inner corners.
    square_m : float
        Square size, metres.
    """

    name: str
    camera_matrix: FloatArray
    dist_coeffs: FloatArray
    image_size: tuple[int, int]
    rms_px: float
    views: tuple[str, ...] = ()
    per_view_rms_px: tuple[float, ...] = ()
    failed_views: tuple[str, ...] = ()
    std_px: tuple[float, float, float, float] = (np.nan, np.nan, np.nan, np.nan)
    board: tuple[int, int] = (0, 0)
    square_m: float = np.nan

    def __post_init__(self) -> None:
        camera = self.to_camera()  # validates
        object.__setattr__(self, "camera_matrix", camera.camera_matrix)
        object.__setattr__(self, "dist_coeffs", camera.dist_coeffs)
        object.__setattr__(self, "image_size", camera.image_size)

    @property
    def fx(self) -> float:
        return float(self.camera_matrix[0, 0])

    @property
    def fy(self) -> float:
        return float(self.camera_matrix[1, 1])

    @property
    def cx(self) -> float:
        return float(self.camera_matrix[0, 2])

    @property
    def cy(self) -> float:
        return float(self.camera_matrix[1, 2])

    @classmethod
    def from_camera(cls, camera: PinholeCamera, *, rms_px: float = 0.0) -> CameraIntrinsics:
        """Intrinsics known in advance (e.g. a synthetic camera's), without diagnostics."""
        return cls(camera.name, camera.camera_matrix, camera.dist_coeffs, camera.image_size, rms_px)

    def to_camera(self) -> PinholeCamera:
        """The :class:`~armcap.capture.PinholeCamera` of these intrinsics."""
        return PinholeCamera(self.name, self.camera_matrix, self.dist_coeffs, self.image_size)

    def to_json(self) -> dict[str, object]:
        """The JSON summary printed by ``armcap calibrate intrinsics --json``."""
        return {
            "fx": self.fx,
            "fy": self.fy,
            "cx": self.cx,
            "cy": self.cy,
            "dist": [float(v) for v in self.dist_coeffs],
            "rms_px": self.rms_px,
            "image_size": list(self.image_size),
            "views": list(self.views),
            "failed_views": list(self.failed_views),
        }


def load_images(
    images: Sequence[str | Path | UInt8Array], names: Sequence[str] | None = None
) -> tuple[list[UInt8Array], list[str]]:
    """Images (arrays or paths) as greyscale arrays with their names, one size for all.

    Raises
    ------
    CalibrationError
        If a file cannot be read or the images do not all have the same size.
    """
    if names is not None and len(names) != len(images):
        raise CalibrationError(f"got {len(images)} images but {len(names)} names")
    arrays: list[UInt8Array] = []
    out_names: list[str] = []
    for i, item in enumerate(images):
        if isinstance(item, (str, Path)):
            arrays.append(read_gray(item))
            out_names.append(names[i] if names is not None else Path(item).name)
        else:
            arr = np.asarray(item)
            gray = cv2.cvtColor(arr, cv2.COLOR_BGR2GRAY) if arr.ndim == 3 else arr
            arrays.append(np.asarray(gray, dtype=np.uint8))
            out_names.append(names[i] if names is not None else f"image {i}")
    if not arrays:
        raise CalibrationError("no images given")
    sizes = {a.shape for a in arrays}
    if len(sizes) > 1:
        first = arrays[0].shape
        odd = [n for n, a in zip(out_names, arrays, strict=True) if a.shape != first]
        raise CalibrationError(
            f"inconsistent image sizes: {out_names[0]} is {first[1]}x{first[0]} but "
            + ", ".join(odd)
            + " differ ("
            + ", ".join(sorted(f"{s[1]}x{s[0]}" for s in sizes))
            + ")",
            files=tuple(odd),
        )
    return arrays, out_names


def calibrate_intrinsics(
    images: Sequence[str | Path | UInt8Array],
    board: tuple[int, int],
    square_m: float,
    *,
    names: Sequence[str] | None = None,
    name: str = "camera",
    fix_aspect_ratio: bool = False,
    config: CalibrationConfig | None = None,
) -> CameraIntrinsics:
    """Calibrate one camera from checkerboard images.

    Parameters
    ----------
    images : sequence of path or ndarray of shape (height, width)
        The views; arrays are greyscale (or BGR) uint8.
    board : tuple of int
        ``(cols, rows)`` inner corners, one odd and one even.
    square_m : float
        Square size, metres.
    names : sequence of str, optional
        View names for messages (default: file names, or ``"image i"``).
    name : str
        Camera name stored in the result.
    fix_aspect_ratio : bool
        Hold fx/fy at 1 (OpenCV ``CALIB_FIX_ASPECT_RATIO``).
    config : CalibrationConfig, optional
        Sub-pixel window and iterations.

    Returns
    -------
    CameraIntrinsics

    Raises
    ------
    CalibrationError
        If fewer than 3 views show the board (the message lists the failed files), or the
        image sizes differ.

    References
    ----------
    Z. Zhang, "A flexible new technique for camera calibration", IEEE TPAMI 22(11), 2000.
    """
    config = config or CalibrationConfig()
    cols, rows = check_board_pattern(*board)
    arrays, view_names = load_images(images, names)
    obj = board_corners_m(cols, rows, square_m).astype(np.float32)
    object_points, image_points, used, failed = [], [], [], []
    for arr, view in zip(arrays, view_names, strict=True):
        corners = detect_corners(
            arr,
            (cols, rows),
            subpix_window_px=config.subpix_window_px,
            subpix_iterations=config.subpix_iterations,
        )
        if corners is None:
            failed.append(view)
            continue
        object_points.append(obj)
        image_points.append(corners.astype(np.float32).reshape(-1, 1, 2))
        used.append(view)
    if len(used) < 3:
        raise CalibrationError(
            f"board {cols}x{rows} found in only {len(used)} of {len(view_names)} images "
            f"(need 3); no board in: {', '.join(failed) or '-'}",
            files=tuple(failed),
        )
    height, width = arrays[0].shape
    flags = cv2.CALIB_FIX_ASPECT_RATIO if fix_aspect_ratio else 0
    out = cv2.calibrateCameraExtended(
        object_points, image_points, (width, height), np.eye(3), np.zeros(5), flags=flags
    )
    rms, k, dist, std_intrinsics, per_view = out[0], out[1], out[2], out[5], out[7]
    std = tuple(float(v) for v in np.asarray(std_intrinsics).ravel()[:4])
    return CameraIntrinsics(
        name=name,
        camera_matrix=np.asarray(k, dtype=np.float64),
        dist_coeffs=np.asarray(dist, dtype=np.float64).ravel()[:5],
        image_size=(width, height),
        rms_px=float(rms),
        views=tuple(used),
        per_view_rms_px=tuple(float(v) for v in np.asarray(per_view).ravel()),
        failed_views=tuple(failed),
        std_px=(std[0], std[1], std[2], std[3]),
        board=(cols, rows),
        square_m=float(square_m),
    )
