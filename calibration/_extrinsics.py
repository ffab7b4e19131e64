"""leap2kinect from checkerboard views seen by both sensors (the thesis method, made robust).

Per view and camera, planar PnP (``SOLVEPNP_IPPE``) gives the board pose in the camera's
optical frame, ``board2optical``; each sensor's ``optical2<sensor>`` turns it into the
board pose in the tracking frame, ``board2kinect`` and ``board2leap``. A board point ``p``
is then ``board2kinect @ p`` in the kinect frame and ``board2leap @ p`` in the leap frame,
so

    leap2kinect = board2kinect @ inv(board2leap)        (= board2kinect @ leap2board)

The thesis writes ``T_LtoK = T_LtoBoard · T_KtoBoard⁻¹``. Read with T_XtoBoard as the
board pose that PnP returns (board2X), that product is board2leap @ kinect2board =
**kinect2leap**, the inverse of what the thesis names it; no reading of "X to board" as a
point map X → board makes the product chain. ``tests/calibration`` checks the formula above
against the synthetic ground truth and that the thesis product gives its inverse.

Robustness beyond the thesis:

- planar PnP has two solutions (the board tilted toward or away from the camera); both are
  kept and refined, and a view takes the one consistent with the other views whenever
  its reprojection error is not clearly worse;
- a robust centre (medoid), outlier rejection at ``outlier_mm`` / ``outlier_deg``, then the
  chordal L2 mean of the rotations (SVD projection, det +1 enforced) and the mean of the
  translations;
- a joint refinement of leap2kinect and all board poses that minimises the reprojection
  error in both cameras (scipy ``least_squares``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt

from ..capture import board_corners_m, transform_from_rotation_origin
from ..configs import CalibrationConfig
from ._checkerboard import check_board_pattern, detect_corners
from ._errors import CalibrationError
from ._intrinsics import CameraIntrinsics, load_images
from ._result import CalibrationResult

__all__ = [
    "board_pose_candidates",
    "calibrate_extrinsics",
    "mean_rotation",
    "optical2sensor_from_config",
    "rotation_angle_deg",
]

FloatArray = npt.NDArray[np.float64]
UInt8Array = npt.NDArray[np.uint8]

#: An alternative PnP solution is acceptable if its RMS error is at most this factor
#: (plus the slack below) of the best one's.
AMBIGUITY_FACTOR = 1.5
AMBIGUITY_SLACK_PX = 0.1


def optical2sensor_from_config(config: CalibrationConfig) -> tuple[FloatArray, FloatArray]:
    """``(kinect_optical2kinect, leap_optical2leap)`` as 4×4 transforms, checked.

    Raises
    ------
    CalibrationError
        If a configured rotation is not orthonormal with det +1.
    """
    out = []
    for name, rot, origin in (
        (
            "kinect_optical2kinect_rotation",
            config.kinect_optical2kinect_rotation,
            config.kinect_optical_origin_m,
        ),
        (
            "leap_optical2leap_rotation",
            config.leap_optical2leap_rotation,
            config.leap_optical_origin_m,
        ),
    ):
        r = np.asarray(rot, dtype=np.float64)
        if not (np.allclose(r.T @ r, np.eye(3), atol=1e-6) and np.linalg.det(r) > 0):
            raise CalibrationError(
                f"calibration.{name}: {r.tolist()} is not a rotation (need R^T R = I, det +1)"
            )
        out.append(transform_from_rotation_origin(r, origin))
    return out[0], out[1]


def rotation_angle_deg(rotation: FloatArray) -> float:
    """Angle of a rotation matrix, degrees (robust near 0 and 180°)."""
    r = np.asarray(rotation)
    cos = (np.trace(r) - 1.0) / 2.0
    sin = np.linalg.norm([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]]) / 2.0
    return float(np.degrees(np.arctan2(sin, cos)))


def mean_rotation(rotations: FloatArray, weights: FloatArray | None = None) -> FloatArray:
    """Chordal L2 mean of rotations: the SVD projection of their (weighted) sum onto SO(3).

    Parameters
    ----------
    rotations : ndarray of shape (n, 3, 3)
    weights : ndarray of shape (n,), optional

    Returns
    -------
    ndarray of shape (3, 3)
        A rotation with det +1.

    References
    ----------
    R. Hartley, J. Trumpf, Y. Dai, H. Li, "Rotation averaging", IJCV 103, 2013.
    """
    rs = np.asarray(rotations, dtype=np.float64)
    w = np.ones(len(rs)) if weights is None else np.asarray(weights, dtype=np.float64)
    u, _, vt = np.linalg.svd(np.einsum("i,ijk->jk", w, rs))
    d = np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))])
    rotation: FloatArray = u @ d @ vt
    return rotation


def _rms(a: FloatArray) -> float:
    return float(np.sqrt(np.mean(np.sum(np.square(a), axis=-1))))


def _pose(rvec: npt.ArrayLike, tvec: npt.ArrayLike) -> FloatArray:
    r, _ = cv2.Rodrigues(np.asarray(rvec, dtype=np.float64))
    return transform_from_rotation_origin(
        np.asarray(r, np.float64), np.asarray(tvec, dtype=np.float64).ravel()
    )


def _project(intr: CameraIntrinsics, board2optical: FloatArray, obj: FloatArray) -> FloatArray:
    pts = obj @ board2optical[:3, :3].T + board2optical[:3, 3]
    return intr.to_camera().project(pts)


def board_pose_candidates(
    corners_px: FloatArray, obj_m: FloatArray, intr: CameraIntrinsics
) -> list[tuple[FloatArray, float]]:
    """Both planar-PnP solutions of one view, each refined, best first.

    Parameters
    ----------
    corners_px : ndarray of shape (n, 2)
        Detected corners, pixels.
    obj_m : ndarray of shape (n, 3)
        Corners in the board frame, metres.
    intr : CameraIntrinsics

    Returns
    -------
    list of (ndarray of shape (4, 4), float)
        ``(board2optical, rms_px)`` pairs sorted by RMS reprojection error.
    """
    img = np.ascontiguousarray(corners_px, dtype=np.float64).reshape(-1, 1, 2)
    obj = np.ascontiguousarray(obj_m, dtype=np.float64)
    n, rvecs, tvecs, _ = cv2.solvePnPGeneric(
        obj, img, intr.camera_matrix, intr.dist_coeffs, flags=cv2.SOLVEPNP_IPPE
    )
    out = []
    for rvec, tvec in zip(rvecs[:n], tvecs[:n], strict=True):
        rvec, tvec = cv2.solvePnPRefineLM(
            obj, img, intr.camera_matrix, intr.dist_coeffs, rvec.copy(), tvec.copy()
        )
        pose = _pose(rvec, tvec)
        if pose[2, 3] <= 0:
            continue  # board behind the camera
        out.append((pose, _rms(_project(intr, pose, obj) - corners_px)))
    out.sort(key=lambda item: item[1])
    return out


def _acceptable(cands: list[tuple[FloatArray, float]]) -> list[tuple[FloatArray, float]]:
    best = cands[0][1]
    return [c for c in cands if c[1] <= AMBIGUITY_FACTOR * best + AMBIGUITY_SLACK_PX]


def _deviation(a: FloatArray, b: FloatArray) -> tuple[float, float]:
    """(mm, deg) between two transforms: translation distance and relative rotation angle."""
    return (
        float(np.linalg.norm(a[:3, 3] - b[:3, 3]) * 1000.0),
        rotation_angle_deg(a[:3, :3] @ b[:3, :3].T),
    )


def _mean_transform(ts: list[FloatArray]) -> FloatArray:
    arr = np.asarray(ts)
    return transform_from_rotation_origin(mean_rotation(arr[:, :3, :3]), arr[:, :3, 3].mean(axis=0))


@dataclass(frozen=True, slots=True)
class _View:
    name: str
    kinect_px: FloatArray
    leap_px: FloatArray
    # candidate (leap2kinect, board2leap_optical, board2kinect_optical, score)
    candidates: tuple[tuple[FloatArray, FloatArray, FloatArray, float], ...]


def _refine(
    leap2kinect: FloatArray,
    views: list[_View],
    chosen: list[int],
    obj: FloatArray,
    kinect_intr: CameraIntrinsics,
    leap_intr: CameraIntrinsics,
    kinect_optical2kinect: FloatArray,
    leap_optical2leap: FloatArray,
) -> tuple[FloatArray, bool, str]:
    """Jointly refine leap2kinect and the board poses by reprojection in both cameras."""
    from scipy.optimize import least_squares

    kinect_cam, leap_cam = kinect_intr.to_camera(), leap_intr.to_camera()
    kinect2kinect_optical = np.linalg.inv(kinect_optical2kinect)
    leap2leap_optical = np.linalg.inv(leap_optical2leap)

    def unpack(x: FloatArray, i: int) -> FloatArray:
        return _pose(x[6 * i : 6 * i + 3], x[6 * i + 3 : 6 * i + 6])

    x0 = [cv2.Rodrigues(leap2kinect[:3, :3])[0].ravel(), leap2kinect[:3, 3]]
    for view, c in zip(views, chosen, strict=True):
        board2leap = leap_optical2leap @ view.candidates[c][1]
        x0 += [cv2.Rodrigues(board2leap[:3, :3])[0].ravel(), board2leap[:3, 3]]

    def residuals(x: FloatArray) -> FloatArray:
        l2k = unpack(x, 0)
        res = []
        for i, view in enumerate(views):
            board2leap = unpack(x, i + 1)
            lo = leap2leap_optical @ board2leap
            ko = kinect2kinect_optical @ l2k @ board2leap
            res.append((leap_cam.project(obj @ lo[:3, :3].T + lo[:3, 3]) - view.leap_px).ravel())
            res.append(
                (kinect_cam.project(obj @ ko[:3, :3].T + ko[:3, 3]) - view.kinect_px).ravel()
            )
        return np.concatenate(res)

    # Leap residuals of view i depend on its board pose only; Kinect residuals also on
    # leap2kinect: a block-sparse Jacobian keeps the finite differences cheap.
    n_obj = 2 * len(obj)
    sparsity = np.zeros((2 * n_obj * len(views), 6 * (len(views) + 1)), dtype=bool)
    for i in range(len(views)):
        rows = slice(2 * n_obj * i, 2 * n_obj * (i + 1))
        sparsity[rows, 6 * (i + 1) : 6 * (i + 2)] = True
        sparsity[2 * n_obj * i + n_obj : 2 * n_obj * (i + 1), 0:6] = True
    sol = least_squares(
        residuals, np.concatenate(x0), method="trf", x_scale="jac", jac_sparsity=sparsity
    )
    if not sol.success or not np.all(np.isfinite(sol.x)):
        return leap2kinect, False, f"joint refinement failed ({sol.message}); view mean kept"
    return unpack(sol.x, 0), True, "joint reprojection refinement converged"


def calibrate_extrinsics(
    kinect_images: Sequence[str | Path | UInt8Array],
    leap_images: Sequence[str | Path | UInt8Array],
    board: tuple[int, int],
    square_m: float,
    kinect_intrinsics: CameraIntrinsics,
    leap_intrinsics: CameraIntrinsics,
    *,
    kinect_names: Sequence[str] | None = None,
    leap_names: Sequence[str] | None = None,
    config: CalibrationConfig | None = None,
    refine: bool = True,
) -> CalibrationResult:
    """Estimate leap2kinect from pairs of checkerboard images taken at the same instants.

    Parameters
    ----------
    kinect_images, leap_images : sequence of path or ndarray
        The i-th Kinect image and the i-th Leap image show the same board pose.
    board : tuple of int
        ``(cols, rows)`` inner corners, one odd and one even.
    square_m : float
        Square size, metres.
    kinect_intrinsics, leap_intrinsics : CameraIntrinsics
    kinect_names, leap_names : sequence of str, optional
        View names for messages and the result (default: file names).
    config : CalibrationConfig, optional
        optical2sensor transforms, sub-pixel settings, outlier thresholds, minimum views.
    refine : bool
        Run the joint reprojection refinement after the robust mean.

    Returns
    -------
    CalibrationResult

    Raises
    ------
    CalibrationError
        Different numbers of Kinect and Leap images, image sizes that differ from each
        other or from the intrinsics, or fewer than ``min_common_views`` views where both
        cameras see the board (or left after outlier rejection).
    """
    config = config or CalibrationConfig()
    cols, rows = check_board_pattern(*board)
    if len(kinect_images) != len(leap_images):
        raise CalibrationError(
            f"got {len(kinect_images)} Kinect images but {len(leap_images)} Leap images; "
            "pass one Leap image per Kinect image, in the same order"
        )
    kinect_arrays, knames = load_images(kinect_images, kinect_names)
    leap_arrays, lnames = load_images(leap_images, leap_names)
    for arrays, names, intr in (
        (kinect_arrays, knames, kinect_intrinsics),
        (leap_arrays, lnames, leap_intrinsics),
    ):
        h, w = arrays[0].shape
        if (w, h) != intr.image_size:
            raise CalibrationError(
                f"{names[0]}: image is {w}x{h} but the intrinsics of camera '{intr.name}' are "
                f"for {intr.image_size[0]}x{intr.image_size[1]}",
                files=(names[0],),
            )
    kinect_optical2kinect, leap_optical2leap = optical2sensor_from_config(config)
    obj = board_corners_m(cols, rows, square_m)
    detect = {
        "subpix_window_px": config.subpix_window_px,
        "subpix_iterations": config.subpix_iterations,
    }
    views: list[_View] = []
    rejected: list[str] = []
    reasons: list[str] = []
    for k_img, l_img, kname, lname in zip(kinect_arrays, leap_arrays, knames, lnames, strict=True):
        name = f"{kname}+{lname}"
        k_px = detect_corners(k_img, (cols, rows), **detect)
        l_px = detect_corners(l_img, (cols, rows), **detect)
        if k_px is None or l_px is None:
            rejected.append(name)
            missing = [n for n, px in ((kname, k_px), (lname, l_px)) if px is None]
            reasons.append("no board found in " + " and ".join(missing))
            continue
        k_cands = _acceptable(board_pose_candidates(k_px, obj, kinect_intrinsics))
        l_cands = _acceptable(board_pose_candidates(l_px, obj, leap_intrinsics))
        if not k_cands or not l_cands:
            rejected.append(name)
            reasons.append("no PnP solution in front of both cameras")
            continue
        cands = []
        for k_pose, k_err in k_cands:
            for l_pose, l_err in l_cands:
                board2kinect = kinect_optical2kinect @ k_pose
                board2leap = leap_optical2leap @ l_pose
                cands.append(
                    (board2kinect @ np.linalg.inv(board2leap), l_pose, k_pose, k_err + l_err)
                )
        cands.sort(key=lambda c: c[3])
        views.append(_View(name, k_px, l_px, tuple(cands)))
    if len(views) < config.min_common_views:
        raise CalibrationError(
            f"only {len(views)} views where both cameras see the board "
            f"(need {config.min_common_views}); "
            + "; ".join(f"{n}: {r}" for n, r in zip(rejected, reasons, strict=True)),
            files=tuple(rejected),
        )

    def metric(a: FloatArray, b: FloatArray) -> float:
        mm, deg = _deviation(a, b)
        return mm / config.outlier_mm + deg / config.outlier_deg

    # Robust centre: the medoid of the views' best candidates.
    best = [v.candidates[0][0] for v in views]
    centre = best[int(np.argmin([sum(metric(a, b) for b in best) for a in best]))]
    chosen = [0] * len(views)
    inliers = list(range(len(views)))
    for _ in range(3):
        chosen = [int(np.argmin([metric(c[0], centre) for c in v.candidates])) for v in views]
        devs = [_deviation(v.candidates[c][0], centre) for v, c in zip(views, chosen, strict=True)]
        inliers = [
            i
            for i, (mm, deg) in enumerate(devs)
            if mm <= config.outlier_mm and deg <= config.outlier_deg
        ]
        if len(inliers) < config.min_common_views:
            raise CalibrationError(
                f"only {len(inliers)} of {len(views)} views agree within {config.outlier_mm} mm "
                f"and {config.outlier_deg} deg (need {config.min_common_views}); per-view "
                "deviations: "
                + ", ".join(
                    f"{v.name}: {mm:.1f} mm {deg:.2f} deg"
                    for v, (mm, deg) in zip(views, devs, strict=True)
                ),
                files=tuple(v.name for v in views),
            )
        centre = _mean_transform([views[i].candidates[chosen[i]][0] for i in inliers])
    for i, (view, (mm, deg)) in enumerate(zip(views, devs, strict=True)):
        if i not in inliers:
            rejected.append(view.name)
            reasons.append(f"outlier: {mm:.1f} mm, {deg:.2f} deg from the robust mean")
    used = [views[i] for i in inliers]
    used_chosen = [chosen[i] for i in inliers]
    leap2kinect = centre
    refined, message = False, "robust mean of the views (no refinement)"
    if refine:
        leap2kinect, refined, message = _refine(
            centre,
            used,
            used_chosen,
            obj,
            kinect_intrinsics,
            leap_intrinsics,
            kinect_optical2kinect,
            leap_optical2leap,
        )
    r = leap2kinect[:3, :3]
    if not (np.allclose(r.T @ r, np.eye(3), atol=1e-9) and np.linalg.det(r) > 0):
        raise CalibrationError(f"leap2kinect rotation is not proper (det {np.linalg.det(r):+.6f})")
    deviations = [
        _deviation(v.candidates[c][0], leap2kinect) for v, c in zip(used, used_chosen, strict=True)
    ]
    # Reprojection of the corners under the final leap2kinect: board poses from the Leap.
    k_errors_px: list[FloatArray] = []
    l_errors_px: list[FloatArray] = []
    k_depth: list[float] = []
    l_depth: list[float] = []
    kinect2kinect_optical = np.linalg.inv(kinect_optical2kinect)
    for v, c in zip(used, used_chosen, strict=True):
        lo = v.candidates[c][1]
        ko = kinect2kinect_optical @ leap2kinect @ leap_optical2leap @ lo
        l_errors_px.append(_project(leap_intrinsics, lo, obj) - v.leap_px)
        k_errors_px.append(_project(kinect_intrinsics, ko, obj) - v.kinect_px)
        l_depth.append(float(lo[2, 3]))
        k_depth.append(float(ko[2, 3]))
    k_rms, l_rms = _rms(np.concatenate(k_errors_px)), _rms(np.concatenate(l_errors_px))
    deviation_mm = np.array([d[0] for d in deviations])
    deviation_deg = np.array([d[1] for d in deviations])
    return CalibrationResult(
        leap2kinect=leap2kinect,
        spread_mm=float(np.sqrt(np.mean(deviation_mm**2))),
        spread_deg=float(np.sqrt(np.mean(deviation_deg**2))),
        kinect_reprojection_px=k_rms,
        leap_reprojection_px=l_rms,
        kinect_reprojection_mm=k_rms * float(np.median(k_depth)) / kinect_intrinsics.fx * 1000.0,
        leap_reprojection_mm=l_rms * float(np.median(l_depth)) / leap_intrinsics.fx * 1000.0,
        views_used=tuple(v.name for v in used),
        views_rejected=tuple(rejected),
        rejection_reasons=tuple(reasons),
        deviation_mm=tuple(float(v) for v in deviation_mm),
        deviation_deg=tuple(float(v) for v in deviation_deg),
        board=(cols, rows),
        square_m=float(square_m),
        kinect_intrinsics=kinect_intrinsics,
        leap_intrinsics=leap_intrinsics,
        kinect_optical2kinect=kinect_optical2kinect,
        leap_optical2leap=leap_optical2leap,
        refined=refined,
        message=message,
    )
