"""Compiled checks of the input arrays (numba, cached on disk).

:func:`~armcap.processing.finite_points` of a 10-minute session's Kinect joints (18 000 ×
25 × 3) took ~2 ms of CPU in numpy (``isfinite`` into a (…, 3) temporary, then three
strided ``&``); one pass here, with no temporary, takes a fraction of that. It is called
three to four times per session. Its callers pass read-only views (one signature to
compile cold, ~0.25 s of CPU).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit

__all__ = ["finite_points_into", "kinect_missing_into"]

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

_jit = njit(cache=True, nogil=True, error_model="numpy")


@_jit
def finite_points_into(points: FloatArray, out: BoolArray) -> None:
    """``out[i]`` (m,) = all three coordinates of ``points[i]`` (m, 3) finite."""
    for i in range(out.size):
        out[i] = np.isfinite(points[i, 0]) & np.isfinite(points[i, 1]) & np.isfinite(points[i, 2])


@_jit
def kinect_missing_into(
    positions: FloatArray, state: npt.NDArray[np.uint8], missing: BoolArray
) -> int:
    """``missing[i, j]`` (n, 25) = joint j of frame i NotTracked (state 0) or not finite in
    one of its coordinates (``positions`` (n, 25, 3)). Returns 1 if a joint is missing
    though its state is not 0, plus 2 if a missing joint has a finite x coordinate (the
    two fixes :func:`~armcap.processing._inputs.kinect_input` makes), in one pass."""
    bad_state = False
    bad_position = False
    for i in range(state.shape[0]):
        for j in range(state.shape[1]):  # no branches: LLVM vectorises the row
            fx = np.isfinite(positions[i, j, 0])
            fin = fx & np.isfinite(positions[i, j, 1]) & np.isfinite(positions[i, j, 2])
            tracked = state[i, j] != 0
            m = (~tracked) | (~fin)
            missing[i, j] = m
            bad_state |= m & tracked
            bad_position |= m & fx
    return int(bad_state) + 2 * int(bad_position)
