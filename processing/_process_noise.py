"""The trunk's process noise by maximum likelihood, where the configured one does not fit.

The smoother's trunk process noise (``process_noise_torso``, white jerk) assumes a still,
seated subject. Where the chi-square gate then rejects more of the trunk's samples than a
fitting model would (``trunk_max_gated_fraction``), :func:`trunk_process_noise` picks, from
the configured value up to the arms', the candidate (half-decades) under which the trunk's
Kinect samples are most likely: the robust innovation log-likelihood of a causal filter
(:mod:`._noise_kernels`), the measurement noise taken from the Kinect model as in the
smoother. Unfollowed motion (a subject who leans or steps) raises it; noise larger than
the model (a noisier sensor) does not, because a filter that follows noise predicts worse.

Measured (half-decades from 1e-4, the six trunk joints): the default synthetic world
1e-4 and its "noisy Kinect" variant (1.2x the model's sigma) 3e-4, a synthetic trunk
swaying 6 deg at 0.6 Hz 0.3, every one on three seeds; the real recordings Ges01_wavehand
0.3 and joints.csv 1 (m²/s⁵). In the pipeline the candidates start at the configured
value (1e-4): the default world does not fire the test and keeps it, the noisy variant
fires it and gets 3e-4. About 3.3 ms of CPU per candidate for a 10-minute session (36 ms
for the 11 from 0.001 to 50; 13 from 1e-4), only where the test fires.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = ["process_noise_candidates", "trunk_process_noise"]

FloatArray = npt.NDArray[np.float64]


def process_noise_candidates(lowest: float, highest: float) -> FloatArray:
    """``lowest``, then the half-decades above it, up to and including ``highest``."""
    if not 0.0 < lowest <= highest:
        raise ValueError(f"process noise range: expected 0 < {lowest} <= {highest}")
    steps = np.floor(2.0 * np.log10(highest / lowest) + 1e-9)
    grid = lowest * 10.0 ** (0.5 * np.arange(int(steps) + 1))
    if grid[-1] < highest * (1 - 1e-9):
        grid = np.append(grid, highest)
    return np.asarray(grid, float)


def trunk_process_noise(
    t_s: FloatArray,
    z_m: FloatArray,
    var_m2: FloatArray,
    candidates: FloatArray,
    *,
    gate: float,
    max_gap_s: float,
) -> tuple[float, FloatArray]:
    """The candidate process noise under which the samples are most likely.

    Parameters
    ----------
    t_s : ndarray of shape (n,)
        Sample times, seconds, increasing.
    z_m : ndarray of shape (n, P, 3)
        The trunk joints' Kinect samples (``kinect`` frame); NaN where not measured.
    var_m2 : ndarray of shape (n, P)
        Their per-coordinate variance (``inf`` where not measured).
    candidates : ndarray of shape (m,)
        Process noises to compare (m²/s⁵), e.g. :func:`process_noise_candidates`.
    gate : float
        Chi-square threshold (3 dof) beyond which an innovation counts as at the gate.
    max_gap_s : float
        A point whose samples are further apart starts again.

    Returns
    -------
    best : float
        The most likely candidate (the first of equals).
    log_likelihood : ndarray of shape (m,)
    """
    from . import _noise_kernels as kern  # numba: imported on first use

    q = np.ascontiguousarray(candidates, dtype=float)
    out = np.empty(q.size)
    kern.robust_log_likelihood(
        np.ascontiguousarray(t_s, dtype=float),
        np.ascontiguousarray(z_m, dtype=float),
        np.ascontiguousarray(var_m2, dtype=float),
        q,
        float(gate),
        float(max_gap_s),
        out,
    )
    return float(q[int(np.argmax(out))]), out
