"""RAPID export of a joint trajectory for the ABB YuMi (IRB 14000): ``MoveAbsJ`` with a time each.

The thesis ran its optimal motions on the robot as a list of ``MoveAbsJ`` instructions, one
joint target per trajectory sample, each with the time the move to it should take
(method.md, chapter 6). RAPID (ABB, *Technical reference manual, RAPID Instructions*)::

    MoveAbsJ ToJointPos, Speed [\\T:=time], Zone, Tool;

``\\T`` (s) sets the duration of the move and overrides the speed data, which must still be
given (``v1000`` here). Intermediate targets are fly-by points (zone ``z1`` by default, so the
arm does not stop at every sample); the last one is ``fine``. The module first moves to the start
target at a slow speed (``v100``) and stops there, so the timed motion starts from rest.

Joint order. A ``jointtarget`` is ``[[rax_1, .., rax_6], [eax_a, .., eax_f]]`` in degrees; on
the 7-axis YuMi arm, ``robax`` holds ABB axes 1-6 and ``extax.eax_a`` axis 7 (the arm-angle
joint between axes 2 and 3); unused external axes are ``9E9``. armcap's YuMi model orders its
joint vector physically from the body, ABB axes 1, 2, 7, 3, 4, 5, 6 (``YUMI_JOINT_NAMES``), so

====================  ======  ======  ======  ======  ======  ======  =======
model q (rad)         q1      q2      q3      q4      q5      q6      q7
ABB axis              1       2       7       3       4       5       6
jointtarget field     rax_1   rax_2   eax_a   rax_3   rax_4   rax_5   rax_6
====================  ======  ======  ======  ======  ======  ======  =======

Load the module into the right arm's task (``T_ROB_R``) and call its procedure from ``main``.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import numpy.typing as npt

from ..configs import ArmcapError
from ..datasets import write_text_atomic

__all__ = [
    "RAPID_AXIS_OF_MODEL_JOINT",
    "RapidExportError",
    "jointtargets_deg",
    "rapid_module",
    "write_rapid_module",
]

FloatArray = npt.NDArray[np.float64]

RAPID_AXIS_OF_MODEL_JOINT: tuple[int, ...] = (1, 2, 7, 3, 4, 5, 6)
"""ABB axis number of each joint of the YuMi model's joint vector (q1..q7)."""

_EXTAX_UNUSED = 9e9
_IDENT = re.compile(r"^[A-Za-z][A-Za-z0-9_]{0,31}$")
_ZONE = re.compile(r"^(fine|z\d+)$")
_SPEED = re.compile(r"^v\d+$")


class RapidExportError(ArmcapError, ValueError):
    """A trajectory or option that cannot become a RAPID module (shape, limits, names)."""


def jointtargets_deg(q_rad: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Split YuMi model joint angles into RAPID ``robax`` and ``extax.eax_a``, in degrees.

    Parameters
    ----------
    q_rad : array_like of shape (m, 7)
        Joint angles in the model's order (ABB axes 1, 2, 7, 3, 4, 5, 6), rad.

    Returns
    -------
    robax_deg : ndarray of shape (m, 6)
        ABB axes 1-6.
    eax_a_deg : ndarray of shape (m,)
        ABB axis 7.

    Examples
    --------
    >>> robax, eax_a = jointtargets_deg(np.deg2rad([[0, -130, -135, 30, 0, 40, 0]]))
    >>> robax.round(6).tolist(), eax_a.round(6).tolist()
    ([[0.0, -130.0, 30.0, 0.0, 40.0, 0.0]], [-135.0])
    """
    q = np.asarray(q_rad, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != 7:
        raise RapidExportError(f"q_rad: expected shape (m, 7) of a YuMi arm, got {q.shape}")
    q_deg = np.rad2deg(q)
    order = np.argsort(RAPID_AXIS_OF_MODEL_JOINT)  # model column of ABB axis 1, 2, .., 7
    by_axis = q_deg[:, order]
    return by_axis[:, :6], by_axis[:, 6]


def _check_name(value: str, option: str) -> None:
    if not _IDENT.match(value):
        raise RapidExportError(
            f"{option}: '{value}' is not a RAPID identifier (a letter, then up to 31 letters, "
            "digits or underscores)"
        )


#: How far beyond a joint limit a target may lie and still be written, on the limit (rad).
#: IPOPT relaxes the bounds it is given by 1e-8 (relative, ``bound_relax_factor``), so an
#: optimal motion resting on a limit sat up to about 2e-8 rad beyond it (fitted YuMi
#: motions of a processed session: 1.7e-8 and 2.4e-8 rad), and the export refused it: "q2 =
#: -143.500 deg is beyond its lower limit -143.500 deg". The OCP and the inverse kinematics
#: now have IPOPT move its answer back inside (``honor_original_bounds``); motions fitted
#: before that, or by other tools, still come so.
_LIMIT_SLACK_RAD = 1e-6


def rapid_module(
    t_s: npt.ArrayLike,
    q_rad: npt.ArrayLike,
    *,
    module_name: str = "ArmcapMotion",
    proc_name: str = "armcap_motion",
    tool: str = "tool0",
    zone: str = "z1",
    approach_speed: str = "v100",
    lower_rad: npt.ArrayLike | None = None,
    upper_rad: npt.ArrayLike | None = None,
    comment: str = "",
) -> str:
    """Text of a RAPID module replaying a YuMi joint trajectory with ``MoveAbsJ`` (module doc).

    Parameters
    ----------
    t_s : array_like of shape (m,)
        Sample times, strictly increasing, s (the first is the start of the motion).
    q_rad : array_like of shape (m, 7)
        Joint angles in the YuMi model's order, rad.
    module_name, proc_name : str
        RAPID identifiers of the module and of its procedure.
    tool : str
        Tool data of the moves (``tool0``: the flange).
    zone : str
        Zone of the intermediate targets (``fine`` stops at every one).
    approach_speed : str
        Speed data of the untimed first move to the start target.
    lower_rad, upper_rad : array_like of shape (7,), optional
        Joint limits (model order) the targets must respect, e.g. ``functions.lower_rad``.
    comment : str
        Extra header lines (without ``!``).

    Returns
    -------
    text : str

    Raises
    ------
    RapidExportError
        Bad shapes, non-increasing times, a target outside the limits, bad RAPID names.
    """
    t = np.asarray(t_s, dtype=np.float64)
    q = np.asarray(q_rad, dtype=np.float64)
    jointtargets_deg(q)  # the shape check
    if t.shape != (q.shape[0],) or len(t) < 2:
        raise RapidExportError(f"t_s: expected {q.shape[0]} (>= 2) times, got shape {t.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(q))):
        raise RapidExportError("t_s, q_rad: NaN or infinite values")
    dt = np.diff(t)
    if np.any(dt <= 0.0):
        i = int(np.argmax(dt <= 0.0))
        raise RapidExportError(f"t_s: not increasing at sample {i + 1} ({t[i]} -> {t[i + 1]} s)")
    for name, bound, sign in (("lower", lower_rad, 1.0), ("upper", upper_rad, -1.0)):
        if bound is None:
            continue
        b = np.asarray(bound, dtype=np.float64)
        over = sign * (q - b[None, :]) < -_LIMIT_SLACK_RAD
        if np.any(over):
            i, j = np.argwhere(over)[0]
            raise RapidExportError(
                f"sample {i}: joint q{j + 1} (ABB axis {RAPID_AXIS_OF_MODEL_JOINT[j]}) = "
                f"{np.rad2deg(q[i, j]):.4f} deg is beyond its {name} limit "
                f"{np.rad2deg(b[j]):.4f} deg"
            )
        # within the slack: on the limit, as the controller will check it
        q = np.maximum(q, b[None, :]) if sign > 0 else np.minimum(q, b[None, :])
    robax, eax_a = jointtargets_deg(q)
    _check_name(module_name, "module_name")
    _check_name(proc_name, "proc_name")
    _check_name(tool, "tool")
    if not _ZONE.match(zone):
        raise RapidExportError(f"zone: expected 'fine' or 'z<N>', got '{zone}'")
    if not _SPEED.match(approach_speed):
        raise RapidExportError(f"approach_speed: expected 'v<N>', got '{approach_speed}'")

    m = len(t)
    width = len(str(m - 1))
    names = [f"jt_{i:0{width}d}" for i in range(m)]
    lines = [f"MODULE {module_name}"]
    header = [
        "Written by armcap: a joint trajectory of the ABB YuMi right arm (IRB 14000, T_ROB_R).",
        "jointtarget [[robax = ABB axes 1..6], [extax.eax_a = ABB axis 7, unused 9E9]], degrees.",
        "armcap model joint order q1..q7 = ABB axes 1, 2, 7, 3, 4, 5, 6.",
        f"{m} targets, duration {t[-1] - t[0]:.4f} s; \\T is the time of each move in s.",
        *[line for line in comment.splitlines() if line.strip()],
    ]
    lines += [f"    ! {line}" for line in header]
    for name, rob, ext in zip(names, robax, eax_a, strict=True):
        rob_txt = ",".join(f"{v:.4f}" for v in rob)
        ext_txt = ",".join([f"{ext:.4f}"] + ["9E9"] * 5)
        lines.append(f"    CONST jointtarget {name} := [[{rob_txt}],[{ext_txt}]];")
    lines.append("")
    lines.append(f"    PROC {proc_name}()")
    lines.append(f"        MoveAbsJ {names[0]}, {approach_speed}, fine, {tool};")
    for i in range(1, m):
        z = "fine" if i == m - 1 else zone
        lines.append(f"        MoveAbsJ {names[i]}, v1000 \\T:={dt[i - 1]:.4f}, {z}, {tool};")
    lines.append("    ENDPROC")
    lines.append("ENDMODULE")
    return "\n".join(lines) + "\n"


def write_rapid_module(
    path: str | Path,
    t_s: npt.ArrayLike,
    q_rad: npt.ArrayLike,
    *,
    module_name: str | None = None,
    proc_name: str = "armcap_motion",
    tool: str = "tool0",
    zone: str = "z1",
    approach_speed: str = "v100",
    lower_rad: npt.ArrayLike | None = None,
    upper_rad: npt.ArrayLike | None = None,
    comment: str = "",
) -> Path:
    """Write :func:`rapid_module` to ``path`` (conventionally ``*.mod``); options as there.

    ``module_name`` defaults to the file's stem when that is a RAPID identifier, else
    ``ArmcapMotion``.
    """
    path = Path(path)
    if module_name is None:
        module_name = path.stem if _IDENT.match(path.stem) else "ArmcapMotion"
    text = rapid_module(
        t_s,
        q_rad,
        module_name=module_name,
        proc_name=proc_name,
        tool=tool,
        zone=zone,
        approach_speed=approach_speed,
        lower_rad=lower_rad,
        upper_rad=upper_rad,
        comment=comment,
    )
    write_text_atomic(path, text, encoding="ascii")
    return path
