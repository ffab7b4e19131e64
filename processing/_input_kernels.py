"""Compiled checks of the input arrays (numba, cached on disk).

:func:`~armcap.processing.finite_points` of a 10-minute session's Kinect joints (18 000 ×
25 × 3) took ~2 ms of CPU in numpy (``isfinite`` into a (…, 3) temporary, then three
strided ``&``); one pass here, with no temporary, takes a fraction of that. It is called
three to four times per session. Its callers pass read-only views (one signature to
compile cold, ~0.25 s of CPU).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["finite_points_into"]

_jit = njit(cache=True, nogil=True, error_model="numpy")


@_jit
def finite_points_into(points, out):
    """``out[i]`` (m,) = all three coordinates of ``points[i]`` (m, 3) finite."""
    for i in range(out.size):
        out[i] = np.isfinite(points[i, 0]) & np.isfinite(points[i, 1]) & np.isfinite(points[i, 2])
