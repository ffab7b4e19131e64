"""The trajectories of one IOC fit as the viewer draws them, and their ``.npz`` file.

An IOC fit compares the optimal motion of an arm model with a reference motion (one
point-to-point segment). The IOC stage writes it with :func:`write_ioc_fit`;
``armcap view FIT.npz`` reads it with :func:`read_ioc_fit`. The file is a plain NumPy
``.npz`` (read with ``allow_pickle=False``) with these arrays, all in the arm model's
base frame, SI units:

======================================  ============  ======================================
name                                    shape         meaning
======================================  ============  ======================================
``format``                              ()            ``"armcap.ioc_fit"`` (str)
``version``                             ()            1
``model_t_s``                           (K,)          time from the start, s
``model_tcp_positions_m``               (K, 3)        optimal TCP path
``reference_t_s``                       (M,)          time from the segment start, s
``reference_tcp_positions_m``           (M, 3)        reference TCP path
``model_tcp_rotations`` (optional)      (K, 3, 3)     tcp2base rotations
``reference_tcp_rotations`` (opt.)      (M, 3, 3)
``model_arm_angle_rad`` (optional)      (K,)          arm angle of the model
``reference_arm_angle_rad`` (optional)  (M,)
``model_arm_points_m`` (optional)       (K, P, 3)     arm chain, base to TCP (drawn as a line)
``model_q_rad`` (optional)              (K, n_joints) joint angles
``joint_names`` (optional)              (n_joints,)   str
``weight_names``, ``weights`` (opt.)    (W,)          cost terms and their alpha_i
``converged``                           ()            bool
``message``, ``label``                  ()            str
======================================  ============  ======================================

:func:`ioc_fit_from_csv` builds the same record from two trajectory CSVs in the layout
``armcap ioc generate`` writes (``t_s, q1..q7, tcp_x_m, tcp_y_m, tcp_z_m, tcp_qw..tcp_qz,
arm_angle_rad``; only ``t_s`` and the TCP position are required).
"""

from __future__ import annotations

import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType

import numpy as np
import numpy.typing as npt

from ._atomic import atomic_output
from ._view_errors import ViewError

__all__ = [
    "IOC_FIT_FORMAT",
    "IocFitTrajectories",
    "ioc_fit_from_csv",
    "read_ioc_fit",
    "write_ioc_fit",
]

#: Value of the ``format`` entry of an IOC fit file.
IOC_FIT_FORMAT = "armcap.ioc_fit"
_VERSION = 1

FloatArray = npt.NDArray[np.float64]


def _readonly(arr: npt.ArrayLike | None) -> FloatArray | None:
    if arr is None:
        return None
    out = np.array(arr, dtype=np.float64)
    out.flags.writeable = False
    return out


@dataclass(frozen=True, slots=True)
class IocFitTrajectories:
    """Model and reference motion of one IOC fit (arm model base frame, SI).

    Attributes
    ----------
    model_t_s : ndarray of shape (K,)
    model_tcp_positions_m : ndarray of shape (K, 3)
    reference_t_s : ndarray of shape (M,)
    reference_tcp_positions_m : ndarray of shape (M, 3)
    model_tcp_rotations, reference_tcp_rotations : ndarray of shape (K|M, 3, 3) or None
    model_arm_angle_rad, reference_arm_angle_rad : ndarray of shape (K|M,) or None
    model_arm_points_m : ndarray of shape (K, P, 3) or None
        Points along the arm (e.g. shoulder, elbow, wrist, TCP), drawn as a chain.
    model_q_rad : ndarray of shape (K, n_joints) or None
    joint_names : tuple of str
    weights : mapping of str to float
        Cost-term weights alpha_i of the fit.
    converged : bool
    message : str
    label : str
        e.g. the session and segment the reference came from.
    """

    model_t_s: FloatArray
    model_tcp_positions_m: FloatArray
    reference_t_s: FloatArray
    reference_tcp_positions_m: FloatArray
    model_tcp_rotations: FloatArray | None = None
    reference_tcp_rotations: FloatArray | None = None
    model_arm_angle_rad: FloatArray | None = None
    reference_arm_angle_rad: FloatArray | None = None
    model_arm_points_m: FloatArray | None = None
    model_q_rad: FloatArray | None = None
    joint_names: tuple[str, ...] = ()
    weights: Mapping[str, float] = field(default_factory=lambda: MappingProxyType({}))
    converged: bool = True
    message: str = ""
    label: str = ""

    def __post_init__(self) -> None:
        for side in ("model", "reference"):
            t = np.array(getattr(self, f"{side}_t_s"), dtype=np.float64)
            t.flags.writeable = False
            if t.ndim != 1 or t.shape[0] < 2 or np.any(np.diff(t) <= 0):
                raise ValueError(f"{side}_t_s: expected >= 2 increasing times in s, got {t}")
            k = t.shape[0]
            object.__setattr__(self, f"{side}_t_s", t)
            shapes = {
                f"{side}_tcp_positions_m": (k, 3),
                f"{side}_tcp_rotations": (k, 3, 3),
                f"{side}_arm_angle_rad": (k,),
            }
            for name, shape in shapes.items():
                arr = _readonly(getattr(self, name))
                if arr is None and name.endswith("_tcp_positions_m"):
                    raise ValueError(f"{name}: required")
                if arr is not None and arr.shape != shape:
                    raise ValueError(f"{name}: expected shape {shape}, got {arr.shape}")
                object.__setattr__(self, name, arr)
        k = self.model_t_s.shape[0]
        points = _readonly(self.model_arm_points_m)
        if points is not None and (
            points.ndim != 3 or points.shape[0] != k or points.shape[2] != 3
        ):
            raise ValueError(f"model_arm_points_m: expected shape ({k}, P, 3), got {points.shape}")
        object.__setattr__(self, "model_arm_points_m", points)
        q = _readonly(self.model_q_rad)
        if q is not None and (q.ndim != 2 or q.shape[0] != k):
            raise ValueError(f"model_q_rad: expected shape ({k}, n_joints), got {q.shape}")
        object.__setattr__(self, "model_q_rad", q)
        object.__setattr__(self, "joint_names", tuple(str(n) for n in self.joint_names))
        object.__setattr__(
            self, "weights", MappingProxyType({str(k): float(v) for k, v in self.weights.items()})
        )

    @property
    def model_duration_s(self) -> float:
        """Duration T of the model's motion, s."""
        return float(self.model_t_s[-1] - self.model_t_s[0])

    @property
    def reference_duration_s(self) -> float:
        """Duration of the reference motion, s."""
        return float(self.reference_t_s[-1] - self.reference_t_s[0])


_OPTIONAL = (
    "model_tcp_rotations",
    "reference_tcp_rotations",
    "model_arm_angle_rad",
    "reference_arm_angle_rad",
    "model_arm_points_m",
    "model_q_rad",
)
_REQUIRED = ("model_t_s", "model_tcp_positions_m", "reference_t_s", "reference_tcp_positions_m")


def write_ioc_fit(path: str | Path, fit: IocFitTrajectories) -> Path:
    """Write an IOC fit for the viewer (layout in the module docstring).

    Returns
    -------
    Path
        The file written (``.npz`` is appended by NumPy when missing).
    """
    path = Path(path)
    if path.suffix != ".npz":
        path = path.with_name(path.name + ".npz")
    arrays: dict[str, np.ndarray] = {
        "format": np.array(IOC_FIT_FORMAT),
        "version": np.array(_VERSION),
        "converged": np.array(bool(fit.converged)),
        "message": np.array(fit.message),
        "label": np.array(fit.label),
        "joint_names": np.array(fit.joint_names, dtype=str),
        "weight_names": np.array(tuple(fit.weights), dtype=str),
        "weights": np.array(tuple(fit.weights.values()), dtype=np.float64),
    }
    for name in (*_REQUIRED, *_OPTIONAL):
        value = getattr(fit, name)
        if value is not None:
            arrays[name] = np.asarray(value)
    with atomic_output(path, fsync=False) as stream:
        np.savez_compressed(stream, **arrays)  # type: ignore[arg-type]
    return path


def read_ioc_fit(path: str | Path) -> IocFitTrajectories:
    """Read a file written by :func:`write_ioc_fit`.

    Raises
    ------
    ViewError
        Not an IOC fit file (no ``format`` entry or another one), a missing required
        array, or arrays of inconsistent shapes; the message names the file and entry.
    """
    path = Path(path)
    if not zipfile.is_zipfile(path):  # np.load would call a text file pickled data
        what = "no such file" if not path.is_file() else "not a zip archive"
        raise ViewError(f"{path}: not a NumPy .npz file ({what})", path=str(path))
    try:
        npz = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise ViewError(f"{path}: not a NumPy .npz file ({exc})", path=str(path)) from exc
    with npz:
        names = set(npz.files)
        fmt = str(npz["format"]) if "format" in names else ""
        if fmt != IOC_FIT_FORMAT:
            raise ViewError(
                f"{path}: not an armcap IOC fit: entry 'format' is {fmt or 'absent'!r}, "
                f"expected {IOC_FIT_FORMAT!r}",
                path=str(path),
            )
        version = int(npz["version"]) if "version" in names else 0
        if version > _VERSION:
            raise ViewError(
                f"{path}: IOC fit version {version} is newer than this armcap reads ({_VERSION})",
                path=str(path),
            )
        missing = [n for n in _REQUIRED if n not in names]
        if missing:
            raise ViewError(
                f"{path}: IOC fit lacks the entries {', '.join(missing)}", path=str(path)
            )
        kwargs = {n: npz[n] for n in (*_REQUIRED, *_OPTIONAL) if n in names}
        weights: dict[str, float] = {}
        if "weight_names" in names and "weights" in names:
            weights = dict(zip(npz["weight_names"].tolist(), npz["weights"].tolist(), strict=True))
        try:
            return IocFitTrajectories(
                **kwargs,
                joint_names=tuple(npz["joint_names"].tolist()) if "joint_names" in names else (),
                weights=weights,
                converged=bool(npz["converged"]) if "converged" in names else True,
                message=str(npz["message"]) if "message" in names else "",
                label=str(npz["label"]) if "label" in names else "",
            )
        except ValueError as exc:
            raise ViewError(f"{path}: {exc}", path=str(path)) from exc


def _read_trajectory_csv(
    path: Path,
) -> tuple[FloatArray, FloatArray, FloatArray | None, FloatArray | None, FloatArray | None]:
    from ._trajectory_csv import TrajectoryCsvError, read_trajectory_csv

    try:
        table = read_trajectory_csv(path)
    except TrajectoryCsvError as exc:
        raise ViewError(str(exc), path=str(path)) from exc
    pos = table.stack(("tcp_x_m", "tcp_y_m", "tcp_z_m"))
    quat_cols = ("tcp_qw", "tcp_qx", "tcp_qy", "tcp_qz")
    rotations = None
    if all(c in table for c in quat_cols):
        rotations = _matrices_from_quaternions_wxyz(table.stack(quat_cols))
    arm = table.columns.get("arm_angle_rad")
    q_names = [n for n in table.columns if n.startswith("q") and n[1:].isdigit()]
    q = table.stack(q_names) if q_names else None
    return table["t_s"], pos, rotations, arm, q


def _matrices_from_quaternions_wxyz(quat: FloatArray) -> FloatArray:
    q = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=1),
        ],
        axis=1,
    )


def ioc_fit_from_csv(
    model_csv: str | Path, reference_csv: str | Path, *, label: str = ""
) -> IocFitTrajectories:
    """An IOC fit view from a model trajectory CSV and a reference trajectory CSV.

    Parameters
    ----------
    model_csv, reference_csv : str or Path
        Both in the ``armcap ioc generate`` layout (model base frame, SI).
    label : str, optional
        Default ``"<model stem> vs <reference stem>"``.

    Raises
    ------
    ViewError
        A file is unreadable, lacks ``t_s``/``tcp_*_m`` columns, or has fewer than 2 rows.
    """
    model_csv, reference_csv = Path(model_csv), Path(reference_csv)
    t_m, p_m, r_m, a_m, q_m = _read_trajectory_csv(model_csv)
    t_r, p_r, r_r, a_r, _ = _read_trajectory_csv(reference_csv)
    try:
        return IocFitTrajectories(
            model_t_s=t_m,
            model_tcp_positions_m=p_m,
            reference_t_s=t_r,
            reference_tcp_positions_m=p_r,
            model_tcp_rotations=r_m,
            reference_tcp_rotations=r_r,
            model_arm_angle_rad=a_m,
            reference_arm_angle_rad=a_r,
            model_q_rad=q_m,
            label=label or f"{model_csv.stem} vs {reference_csv.stem}",
        )
    except ValueError as exc:
        raise ViewError(f"{model_csv} / {reference_csv}: {exc}") from exc
