"""The trajectory CSV layout that ``ioc generate`` writes and ``ioc fit`` and ``view`` read.

A header row of column names, then one row of numbers per sample: ``t_s`` (strictly
increasing), ``tcp_x_m, tcp_y_m, tcp_z_m`` (finite) are required; ``q1..q7`` (rad),
``tcp_qw, tcp_qx, tcp_qy, tcp_qz`` (wxyz) and ``arm_angle_rad`` are optional. Blank lines
and lines starting with ``#`` are skipped; an empty cell, ``nan`` or ``NaN`` is NaN.

In ``datasets`` (the standard library's ``csv`` and NumPy), below ``ioc`` in the layers: the
viewer reads these files too, without importing casadi.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from ..configs import ArmcapError

__all__ = [
    "REQUIRED_COLUMNS",
    "TRAJECTORY_COLUMNS",
    "TrajectoryCsvError",
    "TrajectoryTable",
    "read_trajectory_csv",
]

FloatArray = npt.NDArray[np.float64]

TRAJECTORY_COLUMNS: tuple[str, ...] = (
    "t_s",
    *(f"q{i}" for i in range(1, 8)),
    "tcp_x_m",
    "tcp_y_m",
    "tcp_z_m",
    "tcp_qw",
    "tcp_qx",
    "tcp_qy",
    "tcp_qz",
    "arm_angle_rad",
)
REQUIRED_COLUMNS: tuple[str, ...] = ("t_s", "tcp_x_m", "tcp_y_m", "tcp_z_m")


class TrajectoryCsvError(ArmcapError, ValueError):
    """A trajectory CSV that cannot be read; the message names the file, line and column."""


@dataclass(frozen=True, slots=True)
class TrajectoryTable:
    """A trajectory CSV's columns.

    Attributes
    ----------
    path : Path
    columns : dict of str to ndarray of shape (n_rows,)
        Every column, in the file's order, as float64.
    lines : ndarray of shape (n_rows,), int
        The file's line number (1-based) of each row, for messages.
    """

    path: Path
    columns: dict[str, FloatArray]
    lines: npt.NDArray[np.int64]

    def __contains__(self, name: str) -> bool:
        return name in self.columns

    def __getitem__(self, name: str) -> FloatArray:
        return self.columns[name]

    def stack(self, names: tuple[str, ...] | list[str]) -> FloatArray:
        """The columns ``names`` side by side, shape (n_rows, len(names))."""
        return np.stack([self.columns[n] for n in names], axis=1)


def _number(cell: str) -> float:
    text = cell.strip()
    return math.nan if text == "" else float(text)


def read_trajectory_csv(path: str | Path, *, what: str = "trajectory CSV") -> TrajectoryTable:
    """Read and check a trajectory CSV (see the module docstring for the layout).

    Parameters
    ----------
    path : str or Path
    what : str
        How messages name the file's role, e.g. ``"reference CSV"``.

    Raises
    ------
    TrajectoryCsvError
        The file cannot be read or is not UTF-8 text; it has no header, a repeated or
        missing required column, a row with another number of values than the header, a
        cell that is not a number, fewer than 2 rows, a ``t_s`` that is not finite and
        strictly increasing, or a TCP coordinate that is not finite.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise TrajectoryCsvError(f"{path}: no such {what}") from None
    except UnicodeDecodeError as exc:
        raise TrajectoryCsvError(
            f"{path}: not a {what} (not UTF-8 text: byte {exc.start})"
        ) from None
    except OSError as exc:
        raise TrajectoryCsvError(f"{path}: cannot read {what}: {exc.strerror or exc}") from None
    rows = [
        (number, row)
        for number, row in enumerate(csv.reader(io.StringIO(text)), start=1)
        if row and any(c.strip() for c in row) and not row[0].lstrip().startswith("#")
    ]
    if not rows:
        raise TrajectoryCsvError(
            f"{path}: empty {what}: expected a header row with the columns "
            f"{', '.join(REQUIRED_COLUMNS)}"
        )
    header_line, header = rows[0]
    names = [c.strip() for c in header]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise TrajectoryCsvError(
            f"{path}: line {header_line}: column {', '.join(map(repr, repeated))} appears twice"
        )
    missing = [c for c in REQUIRED_COLUMNS if c not in names]
    if missing:
        raise TrajectoryCsvError(
            f"{path}: {what} lacks the column(s) {', '.join(map(repr, missing))} "
            f"(has {', '.join(map(repr, names)) or 'none'})"
        )
    body = rows[1:]
    if len(body) < 2:
        raise TrajectoryCsvError(f"{path}: {what} needs at least 2 rows, has {len(body)}")
    values = np.empty((len(body), len(names)))
    for i, (number, row) in enumerate(body):
        if len(row) != len(names):
            raise TrajectoryCsvError(
                f"{path}: line {number}: {len(row)} values, the header has {len(names)} columns"
            )
        for j, cell in enumerate(row):
            try:
                values[i, j] = _number(cell)
            except ValueError:
                raise TrajectoryCsvError(
                    f"{path}: line {number}, column '{names[j]}': {cell.strip()!r} is not a number"
                ) from None
    lines = np.array([number for number, _ in body], dtype=np.int64)
    columns = {name: values[:, j].copy() for j, name in enumerate(names)}
    t = columns["t_s"]
    bad = ~np.isfinite(t)
    if bad.any():
        raise TrajectoryCsvError(f"{path}: line {lines[bad][0]}: 't_s' is not a finite number")
    back = np.flatnonzero(np.diff(t) <= 0.0)
    if back.size:
        k = back[0] + 1
        raise TrajectoryCsvError(
            f"{path}: line {lines[k]}: 't_s' does not increase ({t[k]:g} after {t[k - 1]:g})"
        )
    for name in ("tcp_x_m", "tcp_y_m", "tcp_z_m"):
        bad = ~np.isfinite(columns[name])
        if bad.any():
            raise TrajectoryCsvError(
                f"{path}: line {lines[bad][0]}: '{name}' is not a finite number "
                f"({int(bad.sum())} row(s) of {bad.size})"
            )
    return TrajectoryTable(path, columns, lines)
