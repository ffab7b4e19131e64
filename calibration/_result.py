"""The calibration result record and its human-readable TOML form.

TOML layout (one table per camera plus metadata, like aniposelib's ``CameraGroup.dump``)::

    [calibration]        method, software_version, leap2kinect (4 rows), spread, errors
    [calibration.views]  used, rejected, reasons, per-view deviations
    [board]              cols, rows, square_m
    [cameras.kinect]     intrinsics of the Kinect IR camera, optical2sensor
    [cameras.leap]       intrinsics of the Leap camera, optical2sensor

An intrinsics file written by ``armcap calibrate intrinsics`` holds ``[camera]`` and
``[board]`` only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from .. import __version__
from ..configs import dumps_toml, read_toml
from ..datasets import write_text_atomic
from ._errors import CalibrationError
from ._intrinsics import CameraIntrinsics

__all__ = [
    "CalibrationResult",
    "read_calibration",
    "read_intrinsics",
    "write_calibration",
    "write_intrinsics",
]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class CalibrationResult:
    """leap2kinect with the evidence of how good it is.

    Attributes
    ----------
    leap2kinect : ndarray of shape (4, 4)
        Takes points from the ``leap`` to the ``kinect`` tracking frame, metres.
    spread_mm, spread_deg : float
        RMS deviation of the used views' own leap2kinect from the estimate (translation of
        the Leap origin in mm, rotation angle in degrees). The standard error of the
        estimate is about ``spread / sqrt(len(views_used))``.
    kinect_reprojection_px, leap_reprojection_px : float
        RMS reprojection error of the board corners under the final estimate, pixels.
    kinect_reprojection_mm, leap_reprojection_mm : float
        The same as a lateral distance at the board (px × median depth / focal length).
    views_used : tuple of str
        Views (``"<kinect file>+<leap file>"``) that entered the estimate.
    views_rejected : tuple of str
        Views left out; ``rejection_reasons`` says why, one string per view.
    rejection_reasons : tuple of str
    deviation_mm, deviation_deg : tuple of float
        Per used view, its deviation from the estimate.
    board : tuple of int
        ``(cols, rows)`` inner corners.
    square_m : float
    kinect_intrinsics, leap_intrinsics : CameraIntrinsics
    kinect_optical2kinect, leap_optical2leap : ndarray of shape (4, 4)
        The optical-to-tracking transforms that were applied.
    method : str
        ``"checkerboard"`` (or ``"skeleton"`` for a skeleton-based estimate).
    refined : bool
        True if the joint reprojection refinement ran and converged.
    message : str
        A one-line summary or the reason the refinement was skipped.
    software_version : str
        ``armcap.__version__`` that produced the result.
    """

    leap2kinect: FloatArray
    spread_mm: float
    spread_deg: float
    kinect_reprojection_px: float
    leap_reprojection_px: float
    kinect_reprojection_mm: float
    leap_reprojection_mm: float
    views_used: tuple[str, ...]
    views_rejected: tuple[str, ...]
    rejection_reasons: tuple[str, ...]
    deviation_mm: tuple[float, ...]
    deviation_deg: tuple[float, ...]
    board: tuple[int, int]
    square_m: float
    kinect_intrinsics: CameraIntrinsics
    leap_intrinsics: CameraIntrinsics
    kinect_optical2kinect: FloatArray = field(default_factory=lambda: np.eye(4))
    leap_optical2leap: FloatArray = field(default_factory=lambda: np.eye(4))
    method: str = "checkerboard"
    refined: bool = False
    message: str = ""
    software_version: str = __version__

    def __post_init__(self) -> None:
        for name in ("leap2kinect", "kinect_optical2kinect", "leap_optical2leap"):
            arr = np.array(getattr(self, name), dtype=np.float64, copy=True)
            if arr.shape != (4, 4):
                raise ValueError(f"{name}: expected a 4x4 transform, got shape {arr.shape}")
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)

    def to_json(self) -> dict[str, Any]:
        """The JSON summary printed by ``armcap calibrate extrinsics --json``."""
        return {
            "leap2kinect": self.leap2kinect.tolist(),
            "spread_mm": self.spread_mm,
            "spread_deg": self.spread_deg,
            "reprojection_px": {
                "kinect": self.kinect_reprojection_px,
                "leap": self.leap_reprojection_px,
            },
            "reprojection_mm": {
                "kinect": self.kinect_reprojection_mm,
                "leap": self.leap_reprojection_mm,
            },
            "views_used": list(self.views_used),
            "views_rejected": list(self.views_rejected),
        }


def _intrinsics_table(intr: CameraIntrinsics) -> dict[str, Any]:
    return {
        "name": intr.name,
        "image_size": list(intr.image_size),
        "fx": intr.fx,
        "fy": intr.fy,
        "cx": intr.cx,
        "cy": intr.cy,
        "dist": [float(v) for v in intr.dist_coeffs],
        "rms_px": intr.rms_px,
        "std_fx_fy_cx_cy_px": [float(v) for v in intr.std_px],
        "views": list(intr.views),
        "per_view_rms_px": list(intr.per_view_rms_px),
        "failed_views": list(intr.failed_views),
    }


def _intrinsics_from(table: dict[str, Any], board: dict[str, Any], path: str) -> CameraIntrinsics:
    try:
        k = np.array(
            [[table["fx"], 0.0, table["cx"]], [0.0, table["fy"], table["cy"]], [0.0, 0.0, 1.0]]
        )
        return CameraIntrinsics(
            name=str(table.get("name", "camera")),
            camera_matrix=k,
            dist_coeffs=np.asarray(table["dist"], dtype=np.float64),
            image_size=(int(table["image_size"][0]), int(table["image_size"][1])),
            rms_px=float(table.get("rms_px", math.nan)),
            views=tuple(table.get("views", ())),
            per_view_rms_px=tuple(float(v) for v in table.get("per_view_rms_px", ())),
            failed_views=tuple(table.get("failed_views", ())),
            std_px=tuple(table.get("std_fx_fy_cx_cy_px", (math.nan,) * 4)),
            board=(int(board.get("cols", 0)), int(board.get("rows", 0))),
            square_m=float(board.get("square_m", math.nan)),
        )
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise CalibrationError(f"{path}: bad camera table: {exc!r}", files=(path,)) from None


def _board_table(board: tuple[int, int], square_m: float) -> dict[str, Any]:
    return {"cols": board[0], "rows": board[1], "square_m": square_m}


def write_intrinsics(intr: CameraIntrinsics, path: str | Path) -> None:
    """Write intrinsics as TOML (``[camera]``, ``[board]``, software version)."""
    data = {
        "software_version": __version__,
        "camera": _intrinsics_table(intr),
        "board": _board_table(intr.board, intr.square_m),
    }
    write_text_atomic(path, dumps_toml(data))


def read_intrinsics(path: str | Path) -> CameraIntrinsics:
    """Read intrinsics written by :func:`write_intrinsics`.

    Raises
    ------
    CalibrationError
        If the file has no ``[camera]`` table or a field is missing.
    """
    data = read_toml(path)
    if "camera" not in data:
        raise CalibrationError(
            f"{path}: no [camera] table (not an intrinsics file)", files=(str(path),)
        )
    return _intrinsics_from(data["camera"], data.get("board", {}), str(path))


def write_calibration(result: CalibrationResult, path: str | Path) -> None:
    """Write a :class:`CalibrationResult` as TOML."""
    data = {
        "calibration": {
            "method": result.method,
            "software_version": result.software_version,
            "leap2kinect": result.leap2kinect.tolist(),
            "spread_mm": result.spread_mm,
            "spread_deg": result.spread_deg,
            "kinect_reprojection_px": result.kinect_reprojection_px,
            "leap_reprojection_px": result.leap_reprojection_px,
            "kinect_reprojection_mm": result.kinect_reprojection_mm,
            "leap_reprojection_mm": result.leap_reprojection_mm,
            "refined": result.refined,
            "message": result.message,
            "views": {
                "used": list(result.views_used),
                "deviation_mm": list(result.deviation_mm),
                "deviation_deg": list(result.deviation_deg),
                "rejected": list(result.views_rejected),
                "rejection_reasons": list(result.rejection_reasons),
            },
        },
        "board": _board_table(result.board, result.square_m),
        "cameras": {
            "kinect": {
                **_intrinsics_table(result.kinect_intrinsics),
                "optical2sensor": result.kinect_optical2kinect.tolist(),
            },
            "leap": {
                **_intrinsics_table(result.leap_intrinsics),
                "optical2sensor": result.leap_optical2leap.tolist(),
            },
        },
    }
    write_text_atomic(path, dumps_toml(data))


def read_calibration(path: str | Path) -> CalibrationResult:
    """Read a result written by :func:`write_calibration`.

    Raises
    ------
    CalibrationError
        If a table or field is missing, or leap2kinect is not a rigid transform.
    """
    where = str(path)
    data = read_toml(path)
    try:
        cal = data["calibration"]
        views = cal.get("views", {})
        board = data["board"]
        cams = data["cameras"]
        result = CalibrationResult(
            leap2kinect=np.asarray(cal["leap2kinect"], dtype=np.float64),
            spread_mm=float(cal["spread_mm"]),
            spread_deg=float(cal["spread_deg"]),
            kinect_reprojection_px=float(cal["kinect_reprojection_px"]),
            leap_reprojection_px=float(cal["leap_reprojection_px"]),
            kinect_reprojection_mm=float(cal["kinect_reprojection_mm"]),
            leap_reprojection_mm=float(cal["leap_reprojection_mm"]),
            views_used=tuple(views.get("used", ())),
            views_rejected=tuple(views.get("rejected", ())),
            rejection_reasons=tuple(views.get("rejection_reasons", ())),
            deviation_mm=tuple(float(v) for v in views.get("deviation_mm", ())),
            deviation_deg=tuple(float(v) for v in views.get("deviation_deg", ())),
            board=(int(board["cols"]), int(board["rows"])),
            square_m=float(board["square_m"]),
            kinect_intrinsics=_intrinsics_from(cams["kinect"], board, where),
            leap_intrinsics=_intrinsics_from(cams["leap"], board, where),
            kinect_optical2kinect=np.asarray(cams["kinect"]["optical2sensor"], dtype=np.float64),
            leap_optical2leap=np.asarray(cams["leap"]["optical2sensor"], dtype=np.float64),
            method=str(cal.get("method", "checkerboard")),
            refined=bool(cal.get("refined", False)),
            message=str(cal.get("message", "")),
            software_version=str(cal.get("software_version", "")),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise CalibrationError(
            f"{where}: not a calibration file: {exc!r}", files=(where,)
        ) from None
    r = result.leap2kinect[:3, :3]
    if not (np.allclose(r.T @ r, np.eye(3), atol=1e-6) and np.linalg.det(r) > 0):
        raise CalibrationError(
            f"{where}: leap2kinect is not a rotation with det +1", files=(where,)
        )
    return result
