"""Write an OCP solution as the trajectory CSV that ``ioc generate`` writes and ``fit`` reads."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from ..capture import quaternions_wxyz_from_matrices
from ..datasets import TRAJECTORY_COLUMNS, write_text_atomic
from ._bilevel import sample_trajectory
from ._casadi_model import ArmFunctions
from ._ocp import OcpResult

__all__ = ["TRAJECTORY_COLUMNS", "write_trajectory_csv"]


def write_trajectory_csv(
    result: OcpResult, functions: ArmFunctions, path: str | Path, *, n_samples: int | None = None
) -> Path:
    """Write ``t_s, q1..q7 (rad), tcp_x_m.., tcp_qw..qz (wxyz, base frame), arm_angle_rad``.

    Parameters
    ----------
    result : OcpResult
        A converged solution of a 7-joint arm.
    functions : ArmFunctions
    path : str or Path
    n_samples : int, optional
        Rows, uniformly in time (default: the knots).

    Returns
    -------
    path : Path
    """
    if not result.converged or len(result.t_s) < 2:
        raise ValueError(f"{path}: refusing to write a failed solve ({result.message})")
    if result.q_rad.shape[1] != 7:
        raise ValueError(f"{path}: expected 7 joints, got {result.q_rad.shape[1]}")
    k = len(result.t_s) if n_samples is None else n_samples
    s = np.linspace(0.0, 1.0, k)
    q, p, psi = sample_trajectory(result, functions, s)
    _, r_all = functions.tcp_pose.map(k)(q.T)
    rotations = np.array(r_all).reshape(3, k, 3).transpose(1, 0, 2)
    quat = quaternions_wxyz_from_matrices(rotations)
    # keep the quaternion sign continuous
    for i in range(1, k):
        if quat[i] @ quat[i - 1] < 0:
            quat[i] = -quat[i]
    table = np.column_stack([s * result.duration_s, q, p, quat, psi])
    path = Path(path)
    text = io.StringIO()
    np.savetxt(
        text, table, delimiter=",", header=",".join(TRAJECTORY_COLUMNS), comments="", fmt="%.9g"
    )
    write_text_atomic(path, text.getvalue())
    return path
