"""PNG plots of fitted model motions against their references: TCP path, arm angle, TCP speed.

matplotlib is optional (``pip install 'armcap[plots]'``) and imported on first use; figures are
drawn with matplotlib's object API on the Agg canvas, so no GUI backend or global pyplot state
is involved.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from ..configs import ArmcapError
from ._baselines import optimal_motion, tcp_speed_profile
from ._bilevel import ReferenceMotion, sample_trajectory
from ._casadi_model import ArmFunctions
from ._ocp import OcpResult

__all__ = ["PlotDependencyError", "plot_fit"]

FloatArray = npt.NDArray[np.float64]


class PlotDependencyError(ArmcapError, ImportError):
    """matplotlib is not installed."""


def _figure_class() -> Any:
    try:
        from matplotlib.figure import Figure
    except ImportError:
        raise PlotDependencyError(
            "plots need matplotlib: pip install 'armcap[plots]' (or pip install matplotlib)"
        ) from None
    return Figure


def _reference_speed(ref: ReferenceMotion) -> FloatArray:
    """TCP speed of a sampled reference (m/s), by central differences in time."""
    t = ref.s * ref.duration_s
    v = np.gradient(ref.tcp_positions_m, t, axis=0)
    speed_m_s: FloatArray = np.linalg.norm(v, axis=1)
    return speed_m_s


def plot_fit(
    path: str | Path,
    functions: ArmFunctions,
    references: Sequence[ReferenceMotion],
    results: Sequence[OcpResult],
    *,
    title: str = "",
    n_samples: int = 200,
) -> Path:
    """Draw each model motion over its reference and write a PNG.

    One row per reference: the TCP path in 3-D (base frame, mm), the arm angle (deg) and the TCP
    speed (m/s) over normalised time t / T. Model solid, reference dashed; each row's legend
    gives both durations.

    Parameters
    ----------
    path : str or Path
        PNG to write.
    functions : ArmFunctions
        The model the results were solved for.
    references : sequence of ReferenceMotion
    results : sequence of OcpResult
        Converged model motions, one per reference (e.g. ``IocFit.results``).
    title : str
    n_samples : int
        Samples of each model motion.

    Returns
    -------
    path : Path

    Raises
    ------
    PlotDependencyError
        matplotlib is missing.
    ValueError
        The numbers of references and results differ, or a result did not converge.
    """
    if len(references) != len(results) or not references:
        raise ValueError(
            f"{path}: expected one result per reference, got {len(results)} results for "
            f"{len(references)} references"
        )
    figure_cls = _figure_class()
    rows = len(references)
    fig = figure_cls(figsize=(13.0, 3.8 * rows), layout="constrained")
    if title:
        fig.suptitle(title)
    s = np.linspace(0.0, 1.0, n_samples)
    for row, (ref, result) in enumerate(zip(references, results, strict=True)):
        if not result.converged:
            raise ValueError(f"{path}: {ref.name}: the model motion did not converge")
        _, p_model, psi_model = sample_trajectory(result, functions, s)
        _, speed_model = tcp_speed_profile(functions, optimal_motion(result, s * result.duration_s))
        label_m = f"model (T = {result.duration_s:.3f} s)"
        label_r = f"reference (T = {ref.duration_s:.3f} s)"

        ax = fig.add_subplot(rows, 3, 3 * row + 1, projection="3d")
        ax.plot(*(1e3 * p_model.T), "-", color="C0", label=label_m)
        ax.plot(*(1e3 * ref.tcp_positions_m.T), "--", color="C1", label=label_r)
        ax.scatter(*(1e3 * ref.tcp_positions_m[[0, -1]].T), color="k", s=12)
        ax.set_xlabel("x mm")
        ax.set_ylabel("y mm")
        ax.set_zlabel("z mm")
        ax.set_title(f"{ref.name}: TCP path")
        ax.legend(loc="upper left", fontsize="small")

        ax = fig.add_subplot(rows, 3, 3 * row + 2)
        ax.plot(s, np.rad2deg(np.unwrap(psi_model)), "-", color="C0", label="model")
        if np.any(np.isfinite(ref.arm_angle_rad)):
            ax.plot(ref.s, np.rad2deg(ref.arm_angle_rad), "--", color="C1", label="reference")
        ax.set_xlabel("t / T")
        ax.set_ylabel("arm angle deg")
        ax.set_title("arm angle")
        ax.legend(fontsize="small")

        ax = fig.add_subplot(rows, 3, 3 * row + 3)
        ax.plot(s, speed_model, "-", color="C0", label="model")
        ax.plot(ref.s, _reference_speed(ref), "--", color="C1", label="reference")
        ax.set_xlabel("t / T")
        ax.set_ylabel("TCP speed m/s")
        ax.set_title("speed profile")
        ax.legend(fontsize="small")
    path = Path(path)
    fig.savefig(path, dpi=90)
    return path
