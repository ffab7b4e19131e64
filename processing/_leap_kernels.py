"""Compiled preparation of the Leap measurements for the smoother (numba, cached on disk).

:func:`~armcap.processing.align_session` needs, for every kept Leap frame, the five points
of ``FUSED_POINTS`` moved into the ``kinect`` frame, their variances
(:func:`~armcap.processing.leap_variance_m2`, from the points in the ``leap`` frame) and the
hand confidence. In numpy that is a stack, a batched matmul and a dozen (frames × 5)
temporaries (about 20 ms CPU for a 10-minute session at 110 Hz); here one pass over the
frames writes the three outputs. The arithmetic is the numpy version's, term by term (the
rotation sums its three products left to right, as a scalar ``matmul`` does).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit

__all__ = ["leap_measurements"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

_jit = njit(cache=True, nogil=True, error_model="numpy", fastmath={"contract"})


@_jit
def leap_measurements(
    rows: IntArray,
    confidence: FloatArray,
    elbow: FloatArray,
    wrist: FloatArray,
    palm: FloatArray,
    tips: FloatArray,
    leap2kinect: FloatArray,
    factor: FloatArray,
    sigma_m: float,
    best_range_m: float,
    points_out: FloatArray,
    var_out: FloatArray,
    conf_out: FloatArray,
) -> None:
    """Fill ``points_out`` (m, 5, 3, ``kinect`` frame), ``var_out`` (m, 5, m², inf where
    absent or NaN) and ``conf_out`` (m,) from the Leap frames ``rows`` (m,).

    ``elbow``, ``wrist``, ``palm`` (n, 3) and ``tips`` (n, 5, 3) in the ``leap`` frame;
    ``confidence`` (n,) in [0, 1]; ``factor`` (5,) the points' sigma factors.
    """
    for i in range(rows.size):
        f = rows[i]
        conf_out[i] = confidence[f]
        c = confidence[f]  # clipped to [0, 1] for the variance (NaN stays NaN: absent)
        if c < 0.0:
            c = 0.0
        elif c > 1.0:
            c = 1.0
        cf = 1.0 + 2.0 * (1.0 - c)
        for j in range(5):
            if j == 0:
                x, y, z = elbow[f, 0], elbow[f, 1], elbow[f, 2]
            elif j == 1:
                x, y, z = wrist[f, 0], wrist[f, 1], wrist[f, 2]
            elif j == 2:
                x, y, z = palm[f, 0], palm[f, 1], palm[f, 2]
            else:
                x, y, z = tips[f, j - 3, 0], tips[f, j - 3, 1], tips[f, j - 3, 2]
            for a in range(3):
                points_out[i, j, a] = (
                    leap2kinect[a, 0] * x + leap2kinect[a, 1] * y + leap2kinect[a, 2] * z
                ) + leap2kinect[a, 3]
            r = np.sqrt(x * x + y * y + z * z)
            range_factor = 1.0 + max(0.0, r - best_range_m) / best_range_m
            if c > 0 and np.isfinite(x) and np.isfinite(y) and np.isfinite(z):
                sigma = sigma_m * factor[j] * cf * range_factor
                var_out[i, j] = sigma * sigma
            else:
                var_out[i, j] = np.inf
