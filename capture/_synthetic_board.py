"""Synthetic checkerboard images as the Kinect IR camera and the Leap camera see them.

The board hovers above the Leap (which sits on a table in front of the Kinect), tilted so
that its printed face is seen from below by the Leap and from the front by the Kinect.
Images are rendered exactly: every distorted pixel is undistorted to a ray, the ray meets
the board plane, and the printed pattern is sampled there; pixels that straddle an edge are
supersampled (anti-aliasing), pixels that lie inside one square take its colour. Blur and
Gaussian noise are optional.

Board frame (OpenCV's object-point convention): origin at the first inner corner, x along a
row of ``cols`` inner corners, y along the ``rows`` direction, z = x × y pointing away from
the printed face (into the board). Inner corner ``(i, j)`` is at ``(i, j, 0) * square_m`` and
has index ``j * cols + i``. The square diagonally before corner 0 (covering x, y in
``[-square_m, 0]``) is black; with one odd and one even count the opposite outer square is
white, which is what makes the 180° turn of the board visible.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..configs import BoardConfig
from ._camera import PinholeCamera

__all__ = [
    "BoardView",
    "board_corners_m",
    "example_leap2kinect",
    "render_board_views",
    "transform_from_rotation_origin",
]

FloatArray = npt.NDArray[np.float64]
UInt8Array = npt.NDArray[np.uint8]

#: Printed intensities (0..1) and the scene behind the paper.
BLACK = 0.08
WHITE = 0.90
BACKGROUND = 0.40
#: White paper margin around the outer squares, in squares.
MARGIN_SQUARES = 0.8
#: Minimum distance of the paper's outline from the image border, pixels.
BORDER_PX = 6.0


@dataclass(frozen=True, slots=True)
class BoardView:
    """One pose of the board with both cameras' images and the ground truth.

    Attributes
    ----------
    index : int
        View number, from 0.
    board2kinect : ndarray of shape (4, 4)
        True pose of the board in the ``kinect`` tracking frame (board → kinect).
    board2leap : ndarray of shape (4, 4)
        True pose of the board in the ``leap`` tracking frame (board → leap).
    kinect_image : ndarray of shape (height, width), uint8
        The Kinect IR camera's greyscale image (OpenCV optical frame, row 0 at the top).
    leap_image : ndarray of shape (height, width), uint8
        The Leap camera's greyscale image.
    kinect_corners_px : ndarray of shape (cols * rows, 2)
        True distorted pixel positions of the inner corners in the Kinect image, OpenCV
        corner order (row by row, see the module docstring).
    leap_corners_px : ndarray of shape (cols * rows, 2)
        The same in the Leap image.
    """

    index: int
    board2kinect: FloatArray
    board2leap: FloatArray
    kinect_image: UInt8Array
    leap_image: UInt8Array
    kinect_corners_px: FloatArray
    leap_corners_px: FloatArray

    def __post_init__(self) -> None:
        for name in (
            "board2kinect",
            "board2leap",
            "kinect_image",
            "leap_image",
            "kinect_corners_px",
            "leap_corners_px",
        ):
            arr = np.array(getattr(self, name), copy=True)
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)


def transform_from_rotation_origin(
    rotation: FloatArray | tuple[tuple[float, ...], ...],
    origin_m: FloatArray | tuple[float, ...],
) -> FloatArray:
    """A 4×4 homogeneous transform from a 3×3 rotation and a translation (metres).

    Examples
    --------
    >>> T = transform_from_rotation_origin(np.eye(3), (1.0, 2.0, 3.0))
    >>> T[:3, 3].tolist()
    [1.0, 2.0, 3.0]
    """
    t = np.eye(4)
    t[:3, :3] = np.asarray(rotation, dtype=np.float64)
    t[:3, 3] = np.asarray(origin_m, dtype=np.float64)
    return t


def _rotation_about(axis: FloatArray, angle_rad: float) -> FloatArray:
    axis = np.asarray(axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis)
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    rotation: FloatArray = np.eye(3) + np.sin(angle_rad) * k + (1.0 - np.cos(angle_rad)) * (k @ k)
    return rotation


def example_leap2kinect() -> FloatArray:
    """A realistic leap2kinect: the Leap on a table 1.1 m in front of the Kinect.

    The Leap origin sits 1.10 m along kinect +Z, 0.45 m below the sensor and 3 cm to
    the sensor's left; its axes are those of the Kinect (the user stands beyond the
    Leap facing the Kinect, so leap +X, the user's right, is kinect +X, and leap +Z,
    toward the user, is kinect +Z) turned by 4° of yaw and 1.5° of roll.

    Returns
    -------
    ndarray of shape (4, 4)
        Takes points from the ``leap`` frame to the ``kinect`` frame.
    """
    rotation = _rotation_about(np.array([0.0, 1.0, 0.0]), np.deg2rad(4.0)) @ _rotation_about(
        np.array([0.0, 0.0, 1.0]), np.deg2rad(1.5)
    )
    return transform_from_rotation_origin(rotation, (0.03, -0.45, 1.10))


def board_corners_m(cols: int, rows: int, square_m: float) -> FloatArray:
    """Inner corners of a board in its own frame, OpenCV order.

    Returns
    -------
    ndarray of shape (cols * rows, 3)
        Corner ``j * cols + i`` at ``(i * square_m, j * square_m, 0)``, metres.
    """
    j, i = np.mgrid[0:rows, 0:cols]
    return np.stack(
        [i.ravel() * square_m, j.ravel() * square_m, np.zeros(cols * rows)], axis=1
    ).astype(np.float64)


def _outline_m(board: BoardConfig, *, extra_squares: float, n_per_edge: int) -> FloatArray:
    """Points along a rectangle around the inner corners, ``extra_squares`` beyond them."""
    sq = board.square_m
    lo_x, hi_x = -extra_squares * sq, (board.cols - 1 + extra_squares) * sq
    lo_y, hi_y = -extra_squares * sq, (board.rows - 1 + extra_squares) * sq
    s = np.linspace(0.0, 1.0, n_per_edge)
    xs = lo_x + s * (hi_x - lo_x)
    ys = lo_y + s * (hi_y - lo_y)
    pts = np.concatenate(
        [
            np.stack([xs, np.full_like(xs, lo_y)], 1),
            np.stack([xs, np.full_like(xs, hi_y)], 1),
            np.stack([np.full_like(ys, lo_x), ys], 1),
            np.stack([np.full_like(ys, hi_x), ys], 1),
        ]
    )
    return np.concatenate([pts, np.zeros((len(pts), 1))], axis=1)


def _apply(transform: FloatArray, points: FloatArray) -> FloatArray:
    return points @ transform[:3, :3].T + transform[:3, 3]


def _labels(
    board: BoardConfig, board2optical: FloatArray, rays: FloatArray
) -> npt.NDArray[np.int64]:
    """Region of the board each ray hits: square id >= 0, -1 paper margin, -2 elsewhere."""
    r = board2optical[:3, :3]
    t = board2optical[:3, 3]
    # A point on the ray is s * ray; in board coordinates R^T (s ray - t), z = 0 there.
    local_dir = rays @ r  # (..., 3): R^T ray
    local_origin = r.T @ t
    with np.errstate(divide="ignore", invalid="ignore"):
        s = local_origin[2] / local_dir[..., 2]
        u = s * local_dir[..., 0] - local_origin[0]
        v = s * local_dir[..., 1] - local_origin[1]
    sq = board.square_m
    hit = np.isfinite(s) & (s > 0)
    u = np.where(hit, u, np.inf)
    v = np.where(hit, v, np.inf)
    a = np.floor(u / sq) + 1.0  # square column 0..cols
    b = np.floor(v / sq) + 1.0  # square row 0..rows
    in_squares = (a >= 0) & (a <= board.cols) & (b >= 0) & (b <= board.rows)
    m = MARGIN_SQUARES * sq
    in_paper = (
        (u >= -sq - m) & (u <= board.cols * sq + m) & (v >= -sq - m) & (v <= board.rows * sq + m)
    )
    labels = np.full(u.shape, -2, dtype=np.int64)
    labels[in_paper] = -1
    sid = (np.where(in_squares, b, 0) * (board.cols + 1) + np.where(in_squares, a, 0)).astype(
        np.int64
    )
    labels[in_squares] = sid[in_squares]
    return labels


def _intensity(board: BoardConfig, labels: npt.NDArray[np.int64]) -> FloatArray:
    a = labels % (board.cols + 1)
    b = labels // (board.cols + 1)
    square = np.where((a + b) % 2 == 0, BLACK, WHITE)
    return np.where(labels >= 0, square, np.where(labels == -1, WHITE, BACKGROUND))


def _render(
    board: BoardConfig,
    camera: PinholeCamera,
    board2optical: FloatArray,
    *,
    supersample: int,
) -> FloatArray:
    """Noise-free image (float, 0..1) of the board seen by ``camera``."""
    width, height = camera.image_size
    image = np.full((height, width), BACKGROUND)
    outline = _outline_m(board, extra_squares=1.0 + MARGIN_SQUARES, n_per_edge=64)
    outline_px = camera.project(_apply(board2optical, outline))
    x0 = max(int(np.floor(np.min(outline_px[:, 0]))) - 2, 0)
    x1 = min(int(np.ceil(np.max(outline_px[:, 0]))) + 2, width - 1)
    y0 = max(int(np.floor(np.min(outline_px[:, 1]))) - 2, 0)
    y1 = min(int(np.ceil(np.max(outline_px[:, 1]))) + 2, height - 1)
    # Labels at the pixel corners (x - 0.5, y - 0.5) of the box: a pixel whose four
    # corners hit the same square (squares are convex) is uniform.
    gx, gy = np.meshgrid(np.arange(x0, x1 + 2) - 0.5, np.arange(y0, y1 + 2) - 0.5)
    rays, _ = camera.rays(np.stack([gx, gy], axis=-1))
    lab = _labels(board, board2optical, rays)
    same = (lab[:-1, :-1] == lab[1:, :-1]) & (lab[:-1, :-1] == lab[:-1, 1:])
    same &= lab[:-1, :-1] == lab[1:, 1:]
    # Pixels holding a corner of the paper or of the outer squares: the paper margin is
    # not convex there, so four equal labels do not prove a uniform pixel.
    sq = board.square_m
    m = MARGIN_SQUARES * sq
    special = np.array(
        [
            [x, y, 0.0]
            for x in (-sq, board.cols * sq, -sq - m, board.cols * sq + m)
            for y in (-sq, board.rows * sq, -sq - m, board.rows * sq + m)
        ]
    )
    special_px = camera.project(_apply(board2optical, special))
    for px, py in special_px[np.all(np.isfinite(special_px), axis=1)]:
        jx, jy = int(np.floor(px + 0.5)) - x0, int(np.floor(py + 0.5)) - y0
        same[max(jy - 1, 0) : jy + 2, max(jx - 1, 0) : jx + 2] = False
    box = _intensity(board, lab[:-1, :-1])
    iy, ix = np.nonzero(~same)
    offsets = (np.arange(supersample) + 0.5) / supersample - 0.5
    ox, oy = np.meshgrid(offsets, offsets)
    sx = (ix + x0)[:, None] + ox.ravel()[None, :]
    sy = (iy + y0)[:, None] + oy.ravel()[None, :]
    sub_rays, _ = camera.rays(np.stack([sx, sy], axis=-1))
    box[iy, ix] = _intensity(board, _labels(board, board2optical, sub_rays)).mean(axis=1)
    image[y0 : y1 + 1, x0 : x1 + 1] = box
    return image


def _finish(
    image: FloatArray, *, noise_std: float, blur_sigma_px: float, rng: np.random.Generator
) -> UInt8Array:
    if blur_sigma_px > 0:
        from scipy.ndimage import gaussian_filter

        image = gaussian_filter(image, blur_sigma_px, mode="nearest")
    values = image * 255.0
    if noise_std > 0:
        values = values + rng.normal(0.0, noise_std, size=values.shape)
    return np.clip(np.rint(values), 0, 255).astype(np.uint8)


def _inside(camera: PinholeCamera, pixels: FloatArray) -> bool:
    width, height = camera.image_size
    return bool(
        np.all(np.isfinite(pixels))
        and np.all(pixels[:, 0] >= BORDER_PX)
        and np.all(pixels[:, 0] <= width - 1 - BORDER_PX)
        and np.all(pixels[:, 1] >= BORDER_PX)
        and np.all(pixels[:, 1] <= height - 1 - BORDER_PX)
    )


def _faces(board2optical: FloatArray, max_angle_deg: float) -> bool:
    """True if the camera sees the printed face at less than ``max_angle_deg`` off-normal."""
    centre = board2optical[:3, 3]
    z_board = board2optical[:3, 2]  # points away from the printed face
    cos_angle = float(z_board @ centre / np.linalg.norm(centre))
    return cos_angle > float(np.cos(np.deg2rad(max_angle_deg)))


def _sample_board2leap(
    board: BoardConfig, kinect_in_leap_m: FloatArray, rng: np.random.Generator
) -> FloatArray:
    """A random board pose above the Leap, its face between down and toward the Kinect."""
    centre = np.array([rng.uniform(-0.06, 0.06), rng.uniform(0.25, 0.45), rng.uniform(-0.06, 0.06)])
    toward = kinect_in_leap_m - centre
    horizontal = np.array([toward[0], 0.0, toward[2]])
    horizontal /= np.linalg.norm(horizontal)
    horizontal = _rotation_about(np.array([0.0, 1.0, 0.0]), np.deg2rad(rng.uniform(-15, 15))) @ (
        horizontal
    )
    tilt = np.deg2rad(rng.uniform(35.0, 55.0))
    face = -np.cos(tilt) * np.array([0.0, 1.0, 0.0]) + np.sin(tilt) * horizontal
    z_axis = -face
    side = np.cross(np.array([0.0, 1.0, 0.0]), horizontal)  # horizontal, across the view
    x_axis = side - (side @ z_axis) * z_axis
    x_axis /= np.linalg.norm(x_axis)
    x_axis = _rotation_about(z_axis, np.deg2rad(rng.uniform(-25.0, 25.0))) @ x_axis
    y_axis = np.cross(z_axis, x_axis)
    rotation = np.stack([x_axis, y_axis, z_axis], axis=1)
    middle = np.array([(board.cols - 1) / 2, (board.rows - 1) / 2, 0.0]) * board.square_m
    return transform_from_rotation_origin(rotation, centre - rotation @ middle)


def render_board_views(
    board: BoardConfig,
    *,
    leap2kinect: FloatArray,
    kinect_camera: PinholeCamera,
    leap_camera: PinholeCamera,
    kinect_optical2kinect: FloatArray,
    leap_optical2leap: FloatArray,
    rng: np.random.Generator,
    n_views: int,
    noise_std: float = 0.0,
    blur_sigma_px: float = 0.0,
    supersample: int = 4,
    max_view_angle_deg: float = 70.0,
) -> tuple[BoardView, ...]:
    """Render the board at random poses as both cameras see it, with ground truth.

    Poses: the board hovers 0.25–0.45 m above the Leap (±6 cm sideways), its printed face
    tilted 35–55° from facing straight down toward the Kinect (±15° of yaw, ±25° of
    in-plane turn). A pose is kept only if the whole paper is inside both images and
    both cameras see the printed face at less than ``max_view_angle_deg`` off-normal.

    Parameters
    ----------
    board : BoardConfig
        Inner-corner counts and square size.
    leap2kinect : ndarray of shape (4, 4)
        True transform from the ``leap`` to the ``kinect`` tracking frame.
    kinect_camera, leap_camera : PinholeCamera
        The cameras (see :func:`kinect_ir_camera`, :func:`leap_camera`).
    kinect_optical2kinect, leap_optical2leap : ndarray of shape (4, 4)
        Each camera's OpenCV optical frame → its sensor's tracking frame.
    rng : numpy.random.Generator
        Source of the poses and the noise.
    n_views : int
        Number of views.
    noise_std : float
        Standard deviation of additive Gaussian noise, grey levels (0..255).
    blur_sigma_px : float
        Gaussian blur applied before the noise, pixels (0 for none).
    supersample : int
        Samples per pixel side on pixels that straddle an edge.
    max_view_angle_deg : float
        Largest accepted angle between a camera's line of sight and the board normal.

    Returns
    -------
    tuple of BoardView

    Raises
    ------
    ValueError
        If no pose satisfying the constraints is found (cameras that cannot both see a
        board above the Leap).
    """
    if n_views < 1:
        raise ValueError(f"n_views: expected at least 1, got {n_views}")
    leap2kinect = np.asarray(leap2kinect, dtype=np.float64)
    kinect_optical2leap = np.linalg.inv(leap2kinect) @ np.asarray(kinect_optical2kinect)
    kinect_camera_in_leap: FloatArray = np.asarray(kinect_optical2leap[:3, 3], np.float64)
    leap2leap_optical = np.linalg.inv(np.asarray(leap_optical2leap, dtype=np.float64))
    leap2kinect_optical = np.linalg.inv(kinect_optical2leap)
    corners = board_corners_m(board.cols, board.rows, board.square_m)
    paper = _outline_m(board, extra_squares=1.0 + MARGIN_SQUARES, n_per_edge=16)
    views: list[BoardView] = []
    attempts = 0
    while len(views) < n_views:
        attempts += 1
        if attempts > 200 * n_views + 1000:
            raise ValueError(
                f"render_board_views: found only {len(views)} of {n_views} board poses seen "
                f"fully by both '{kinect_camera.name}' and '{leap_camera.name}' after "
                f"{attempts - 1} tries; check leap2kinect and the optical2sensor transforms"
            )
        board2leap = _sample_board2leap(board, kinect_camera_in_leap, rng)
        board2leap_optical = leap2leap_optical @ board2leap
        board2kinect_optical = leap2kinect_optical @ board2leap
        if not (
            _faces(board2leap_optical, max_view_angle_deg)
            and _faces(board2kinect_optical, max_view_angle_deg)
        ):
            continue
        if not (
            _inside(leap_camera, leap_camera.project(_apply(board2leap_optical, paper)))
            and _inside(kinect_camera, kinect_camera.project(_apply(board2kinect_optical, paper)))
        ):
            continue
        images = [
            _finish(
                _render(board, cam, pose, supersample=supersample),
                noise_std=noise_std,
                blur_sigma_px=blur_sigma_px,
                rng=rng,
            )
            for cam, pose in (
                (kinect_camera, board2kinect_optical),
                (leap_camera, board2leap_optical),
            )
        ]
        views.append(
            BoardView(
                index=len(views),
                board2kinect=leap2kinect @ board2leap,
                board2leap=board2leap,
                kinect_image=images[0],
                leap_image=images[1],
                kinect_corners_px=kinect_camera.project(_apply(board2kinect_optical, corners)),
                leap_corners_px=leap_camera.project(_apply(board2leap_optical, corners)),
            )
        )
    return tuple(views)
