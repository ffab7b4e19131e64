"""Bilevel inverse optimal control: find the cost weights whose optimal motion matches a reference.

Upper level (NLopt, derivative-free, over log-weights): COBYLA, BOBYQA, or the thesis's schedule
COBYLA then BOBYQA from COBYLA's best point, with one of the thesis's two normalisations (the
optimal motion depends only on the ratios of the weights, so one degree of freedom is fixed):

* ``"first_fixed"``: the free weights move, every other weight (``time`` in particular) stays at
  its starting value.
* ``"sum_fixed"``: ``time`` is fitted too (unless already free), the other held weights keep
  their ratios to it (so the same motions are reachable as with "first_fixed"), and the sum S of
  all weights stays at its starting value: S(x) = sum_free exp(x_i) + c exp(x_time) with
  c = 1 + sum_held alpha_j / alpha_time. COBYLA works on the log-weights x of the free weights
  and time with the NLopt equality constraint S(x) / S - 1 = 0; BOBYQA (bound constraints only)
  works on the n - 1 log-ratios y_i = log(alpha_i / alpha_time) and rescales:
  alpha_time = S / (c + sum(exp(y))), alpha_i = alpha_time exp(y_i). Best points (also between
  the two stages of "cobyla+bobyqa") are projected onto the sum by rescaling all weights.
  ``IocFit.weights_time_one`` gives the result rescaled to time = 1, as the thesis's tables.
  Measured (YuMi, 10 knots, two motions, energy/geodesic/hand acceleration free from the thesis's
  start): BOBYQA recovers the ratios to 0.1 % with either normalisation (33 and 34
  evaluations); COBYLA with the constraint is much slower (134 evaluations, energy ratio still
  14 % off, against 31 evaluations and 0.5 % with "first_fixed"), so prefer BOBYQA with it.

Gradient-based (``method="lm"``): SciPy's ``least_squares`` trust region (bounds in the same
log-weights, or log-ratios with "sum_fixed") on the residuals, with their exact Jacobian from the
NLP sensitivities of the lower level (:mod:`._sensitivity`; one sparse KKT solve per reference
and evaluation, no extra solves). Measured (YuMi, 20 intervals, three free weights, one motion,
``tests/benchmarks/bench_ocp.py``): 14 evaluations and 3.9 s with its identifiability report,
against BOBYQA's 45 (+ 6 for the report by differences) and 8.0 s, both to the truth's ratios
within 0.1 %. Its inner solves run at IPOPT tolerance 1e-8 at most: at 1e-6 the derivatives of
the weakly determined directions were up to 80 % off. The loss is piecewise smooth (the
energy's |x| makes joints rest exactly, and the set of resting samples changes with the
weights), which a trust region handles; from far starts it can stop in a local minimum like any
local method, so multi-start still applies.

Multi-start (``starts`` > 1): the given start plus ``starts - 1`` points of a seeded Latin
hypercube within +-``fit_starts_radius_log`` of it in the free log-weights; each is fitted with the
full evaluation budget and the lowest loss is kept, every start's outcome recorded (the message
counts the starts whose weight ratios are within 5 % of the best's). Lower level:
:class:`PointToPointOcp` for each reference, always started from one fixed guess (the solution at
the given starting weights, shared by all starts), never from the previous evaluation, so the
loss is a deterministic function of the weights and the starts' losses are comparable.

Loss (DESIGN.md, "IOC hand-off"): on normalised time s = t / T, the
mean squared TCP path error in mm^2, the mean squared arm-angle error in deg^2 and the squared
duration error in s^2, weighted by the config.

Every fit comes with an identifiability report: the SVD of the Jacobian of the residuals with
respect to the free log-weights, the other weights held at their fitted values, i.e. of the log
ratios to time with either normalisation (central differences at the best start's optimum, steps
of ``fit_identifiability_step_log``; exact, from the sensitivities, with "lm").
Directions whose singular value is small relative to the largest barely change the motion and
are not determined by it.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Literal, NamedTuple

import nlopt
import numpy as np
import numpy.typing as npt

from ..capture import arm_angle_rad, matrices_from_quaternions_wxyz
from ..configs import ArmcapError, CostWeights, IocConfig
from ..datasets import TrajectoryCsvError, read_trajectory_csv
from ._casadi_model import ArmFunctions
from ._features import COST_TERMS, weights_dict
from ._ocp import OcpResult, PointToPointOcp, TcpTarget

__all__ = [
    "FitStart",
    "Identifiability",
    "IocFit",
    "ReferenceFormatError",
    "ReferenceMotion",
    "fit_weights",
    "sample_trajectory",
]

FloatArray = npt.NDArray[np.float64]


class ReferenceFormatError(ArmcapError, ValueError):
    """A reference-motion CSV that cannot be read (missing column, too few rows)."""


def _readonly(a: npt.ArrayLike) -> FloatArray:
    out = np.array(a, dtype=np.float64)
    out.flags.writeable = False
    return out


def sample_trajectory(
    result: OcpResult, functions: ArmFunctions, s: npt.ArrayLike
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Evaluate an OCP solution at normalised times.

    Parameters
    ----------
    result : OcpResult
        A solved (piecewise-quadratic) joint trajectory.
    functions : ArmFunctions
        The arm it was solved for.
    s : array_like of shape (m,)
        Normalised times t / T in [0, 1].

    Returns
    -------
    q_rad : ndarray of shape (m, n_joints)
    tcp_positions_m : ndarray of shape (m, 3)
        Base frame.
    arm_angle_rad : ndarray of shape (m,)
        NaN where the elbow is on the shoulder-wrist line.
    """
    s_arr = np.clip(np.asarray(s, dtype=np.float64), 0.0, 1.0)
    n_int = len(result.t_s) - 1
    h = result.duration_s / n_int
    j = np.minimum((s_arr * n_int).astype(int), n_int - 1)
    tau = s_arr * result.duration_s - j * h
    u = result.qdd_rad_s2[j]
    q = result.q_rad[j] + tau[:, None] * result.qd_rad_s[j] + 0.5 * tau[:, None] ** 2 * u
    m = len(s_arr)
    p_all, _ = functions.tcp_pose.map(m)(q.T)
    joints = np.array(functions.joint_positions.map(m)(q.T)).reshape(3, m, -1)
    i_s, i_e, i_w = functions.arm_angle_joints
    psi = arm_angle_rad(
        joints[:, :, i_s].T,
        joints[:, :, i_e].T,
        joints[:, :, i_w].T,
        functions.arm_angle_reference,
    )
    return q, np.array(p_all).T, psi


@dataclass(frozen=True, slots=True)
class ReferenceMotion:
    """A point-to-point reference in the model's base frame, on normalised time.

    Attributes
    ----------
    s : ndarray of shape (m,)
        Normalised times t / T, from 0 to 1.
    tcp_positions_m : ndarray of shape (m, 3)
    arm_angle_rad : ndarray of shape (m,)
        NaN where unknown (then left out of the loss).
    duration_s : float
    start_rotation, end_rotation : ndarray of shape (3, 3) or None
        TCP orientations at the ends (None leaves them free in the OCP).
    name : str
    q_start_rad, q_end_rad : ndarray of shape (n_joints,) or None
        The model's joint angles at the ends when the reference comes from the model (an
        ``ioc generate`` CSV or an OCP result): they seed the inverse kinematics of the
        inner problem's initial guess, which can fail from the default seed on a full
        (position and orientation) end pose.
    """

    s: FloatArray
    tcp_positions_m: FloatArray
    arm_angle_rad: FloatArray
    duration_s: float
    start_rotation: FloatArray | None = None
    end_rotation: FloatArray | None = None
    name: str = "reference"
    q_start_rad: FloatArray | None = None
    q_end_rad: FloatArray | None = None

    def __post_init__(self) -> None:
        for name in ("s", "tcp_positions_m", "arm_angle_rad"):
            object.__setattr__(self, name, _readonly(getattr(self, name)))
        if self.tcp_positions_m.shape != (len(self.s), 3) or len(self.s) < 2:
            raise ValueError(
                f"{self.name}: tcp_positions_m shape {self.tcp_positions_m.shape} does not "
                f"match {len(self.s)} times (at least 2)"
            )
        if not self.duration_s > 0.0:
            raise ValueError(f"{self.name}: duration_s: expected > 0, got {self.duration_s}")

    @property
    def start(self) -> TcpTarget:
        return TcpTarget(self.tcp_positions_m[0], self.start_rotation)

    @property
    def end(self) -> TcpTarget:
        return TcpTarget(self.tcp_positions_m[-1], self.end_rotation)

    @classmethod
    def from_result(
        cls,
        result: OcpResult,
        functions: ArmFunctions,
        *,
        n_samples: int = 50,
        orientation: bool = True,
        name: str = "reference",
    ) -> ReferenceMotion:
        """Reference made from an OCP solution (synthetic ground truth)."""
        s = np.linspace(0.0, 1.0, n_samples)
        _, p, psi = sample_trajectory(result, functions, s)
        rot = (result.tcp_rotations[0], result.tcp_rotations[-1]) if orientation else (None, None)
        q = np.asarray(result.q_rad)
        return cls(s, p, psi, result.duration_s, rot[0], rot[1], name, q[0], q[-1])

    @classmethod
    def from_csv(cls, path: str | Path, *, orientation: bool = True) -> ReferenceMotion:
        """Read the CSV layout ``ioc generate`` writes.

        Columns ``t_s, tcp_x_m, tcp_y_m, tcp_z_m`` are required; ``tcp_qw, tcp_qx, tcp_qy,
        tcp_qz`` give the end orientations and ``arm_angle_rad`` the arm angle when present.
        """
        path = Path(path)
        try:
            table = read_trajectory_csv(path, what="reference CSV")
        except TrajectoryCsvError as exc:
            raise ReferenceFormatError(str(exc)) from None
        t = table["t_s"] - table["t_s"][0]
        duration = float(t[-1])
        p = table.stack(("tcp_x_m", "tcp_y_m", "tcp_z_m"))
        psi = table["arm_angle_rad"] if "arm_angle_rad" in table else np.full(len(t), np.nan)
        rot: tuple[Any, Any] = (None, None)
        quat_cols = ("tcp_qw", "tcp_qx", "tcp_qy", "tcp_qz")
        if orientation and all(c in table for c in quat_cols):
            ends = table.stack(quat_cols)[[0, -1]]
            unusable = ~np.isfinite(ends).all(axis=1) | (np.linalg.norm(ends, axis=1) == 0.0)
            if unusable.any():
                line = table.lines[[0, -1]][unusable][0]
                raise ReferenceFormatError(
                    f"{path}: line {line}: the TCP quaternion (tcp_qw..tcp_qz) at an end is "
                    "not a rotation (NaN or zero); drop those columns to fit without the "
                    "end orientations"
                )
            mats = matrices_from_quaternions_wxyz(ends)
            rot = (mats[0], mats[1])
        q_cols = [c for c in table.columns if c.startswith("q") and c[1:].isdigit()]
        q_ends: tuple[Any, Any] = (None, None)
        if q_cols:
            q = table.stack(sorted(q_cols, key=lambda c: int(c[1:])))
            if np.all(np.isfinite(q[[0, -1]])):
                q_ends = (q[0], q[-1])
        return cls(t / duration, p, psi, duration, rot[0], rot[1], path.stem, *q_ends)


@dataclass(frozen=True, slots=True)
class Identifiability:
    """How well the fitted log-weights are determined by the motion.

    Attributes
    ----------
    free : tuple of str
        The free weights, in the order of the columns of ``directions``.
    singular_values : ndarray of shape (n_free,)
        Of the residual Jacobian d r / d log(alpha); the loss is |r|^2.
    directions : ndarray of shape (n_free, n_free)
        Rows: right singular vectors, combinations of log-weights, strongest first.
    determined : tuple of bool
        Per direction: singular value >= ``threshold`` times the largest.
    threshold : float
    """

    free: tuple[str, ...]
    singular_values: FloatArray
    directions: FloatArray
    determined: tuple[bool, ...]
    threshold: float

    def describe(self) -> list[str]:
        """One line per direction, e.g. ``"0.34 undetermined: +0.71 log energy -0.70 ..."``."""
        lines = []
        for sv, vec, ok in zip(self.singular_values, self.directions, self.determined, strict=True):
            combo = " ".join(f"{c:+.2f} log {n}" for c, n in zip(vec, self.free, strict=True))
            lines.append(f"{sv:.3g} {'determined' if ok else 'undetermined'}: {combo}")
        return lines


@dataclass(frozen=True, slots=True)
class FitStart:
    """One start of a multi-start fit.

    Attributes
    ----------
    initial : mapping of str to float
        Starting weights alpha.
    weights : mapping of str to float
        Best weights this start reached (as fitted, in the fit's normalisation).
    loss : float
        Loss at ``weights`` (NaN when an inner solve failed before any evaluation).
    evaluations : int
    converged : bool
    message : str
    end_seeds : tuple of str
        Per reference, what seeded the end configurations of this start (its branch).
    """

    initial: Mapping[str, float]
    weights: Mapping[str, float]
    loss: float
    evaluations: int
    converged: bool
    message: str
    end_seeds: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "initial", MappingProxyType(dict(self.initial)))
        object.__setattr__(self, "weights", MappingProxyType(dict(self.weights)))


#: Start branches of the arm-angle seeds tried per reference (:func:`end_seed_candidates`).
_ARM_ANGLE_BRANCHES = 3


class EndSeed(NamedTuple):
    """One seed of the inner problem for a reference (:func:`end_seed_candidates`)."""

    q_start_rad: FloatArray | None
    q_end_rad: FloatArray | None
    seeded: str
    #: (s, q_rad): a whole initial joint path (:meth:`PointToPointOcp.solve`'s ``path_guess``)
    path: tuple[FloatArray, FloatArray] | None = None


def end_seed_candidates(
    ocp: PointToPointOcp, ref: ReferenceMotion, config: IocConfig
) -> list[EndSeed]:
    """Seeds of the inner problem's end configurations for ``ref``, and what they came from.

    The model's joints where the reference has them (``"model joints"``, the only
    candidate). Else the pose alone (``EndSeed(None, None, "pose")``: the OCP's inverse
    kinematics from the natural pose), and with ``config.ik_reference_arm_angle`` and a
    known arm angle two more per branch, for up to :data:`_ARM_ANGLE_BRANCHES` branches:
    the start reached with the reference's arm angle on each of its nearest distinct
    branches (:meth:`PointToPointOcp.reach_all`), the end followed from it along the
    reference's path, each sample's inverse kinematics (with its arm angle where the model
    reaches it) nearest the previous sample's, so that both ends lie on one branch (an end
    found nearest the start's alone came out on another, and the fitted path was 92 mm
    off); ``"arm angle"`` seeds the ends only (the initial path the minimum-jerk one
    between them), ``"arm-angle path"`` starts the solve on that whole followed path. A
    YuMi fit of a processed segment whose ends-only seed ended 82 deg RMS from the
    reference's arm angle came to 3.3 deg from the path (loss 7179 -> 443): the minimum-jerk
    path between the ends had swung the elbow into another local optimum.

    The pose leaves a 7-joint arm's swivel free, and the inner problem only improves it
    locally: from the natural pose a YuMi fit to a human reach kept its elbow 82 deg RMS
    from the reference's arm angle. Which start branch the inner problem keeps near the
    reference's arm angle is only known by solving, so the fit solves from every candidate
    and keeps the one that explains the reference best.
    """
    if ref.q_start_rad is not None or ref.q_end_rad is not None:
        return [EndSeed(ref.q_start_rad, ref.q_end_rad, "model joints")]
    out = [EndSeed(None, None, "pose")]
    psi = np.asarray(ref.arm_angle_rad, dtype=np.float64)
    known = np.flatnonzero(np.isfinite(psi))
    if not config.ik_reference_arm_angle or known.size == 0:
        return out
    fns = ocp.functions
    starts = ocp.reach_all(ref.start, fns.natural_q_rad, arm_angle_rad=psi[known[0]])
    for q_start in starts[:_ARM_ANGLE_BRANCHES]:
        q = q_start
        path = [q_start]
        for k in range(1, len(ref.s) - 1):
            target = TcpTarget(ref.tcp_positions_m[k])
            angle = float(psi[k]) if np.isfinite(psi[k]) else None
            ok, q_k, _ = ocp.inverse_kinematics(target, q, arm_angle_rad=angle)
            if not ok and angle is not None:  # the model cannot hold this arm angle here
                ok, q_k, _ = ocp.inverse_kinematics(target, q)
            q = q_k if ok else q
            path.append(q)
        ok, q_end, _ = ocp.inverse_kinematics(ref.end, q, arm_angle_rad=psi[known[-1]])
        if not ok:
            ok, q_end, _ = ocp.reach(ref.end, q)
        if ok:
            out.append(EndSeed(q_start, q_end, "arm angle"))
            path_q = np.array([*path, q_end])
            out.append(EndSeed(q_start, q_end, "arm-angle path", (np.asarray(ref.s), path_q)))
    return out


def _reference_residuals(
    ref: ReferenceMotion, result: OcpResult, fns: ArmFunctions, cfg: IocConfig
) -> tuple[list[FloatArray], dict[str, list[FloatArray]]]:
    """One reference's weighted residuals (path in mm, arm angle in deg where known,
    duration in s) and their squares per kind, unweighted (for the RMSEs)."""
    _, p, psi = sample_trajectory(result, fns, ref.s)
    dp = (p - ref.tcp_positions_m) * 1e3
    parts = [np.sqrt(cfg.loss_path_weight / len(ref.s)) * dp.ravel()]
    sq: dict[str, list[FloatArray]] = {"path": [np.sum(dp**2, axis=1)], "angle": []}
    dpsi = np.rad2deg(np.angle(np.exp(1j * (psi - ref.arm_angle_rad))))
    ok = np.isfinite(dpsi)
    if np.any(ok):
        parts.append(np.sqrt(cfg.loss_arm_angle_weight / ok.sum()) * dpsi[ok])
        sq["angle"].append(dpsi[ok] ** 2)
    dt = result.duration_s - ref.duration_s
    parts.append(np.array([np.sqrt(cfg.loss_duration_weight) * dt]))
    sq["duration"] = [np.array([dt**2])]
    return parts, sq


def _time_one(weights: Mapping[str, float]) -> dict[str, float]:
    t = weights["time"]
    return {k: v / t for k, v in weights.items()} if t > 0 else dict(weights)


@dataclass(frozen=True, slots=True)
class IocFit:
    """Outcome of a bilevel fit; a failed fit carries its reason in ``message``.

    Attributes
    ----------
    weights : mapping of str to float
        Fitted alpha over :data:`COST_TERMS`.
    converged : bool
        The upper level stopped on a tolerance and every inner solve converged.
    message : str
    evaluations : int
        Loss evaluations (each one inner solve per reference), summed over the starts.
    seconds : float
    loss : float
    rmse : mapping of str to float
        ``path_mm``, ``arm_angle_deg``, ``duration_s`` over all references.
    results : tuple of OcpResult
        Inner solutions at the fitted weights, one per reference.
    identifiability : Identifiability or None
    method : str
    normalisation : {"first_fixed", "sum_fixed"}
    starts : tuple of FitStart
        Every start of the fit, the given one first (one entry for a single start).
    weights_time_one : mapping of str to float
        ``weights`` divided by the time weight (so time = 1), as the thesis's tables report them;
        equal to ``weights`` when the time weight is 1 or 0.
    end_seeds : tuple of str
        Per reference, what seeded the inner problem's end configurations
        (:func:`end_seed_candidates`).
    """

    weights: Mapping[str, float]
    converged: bool
    message: str
    evaluations: int
    seconds: float
    loss: float
    rmse: Mapping[str, float]
    results: tuple[OcpResult, ...]
    identifiability: Identifiability | None
    method: str
    normalisation: str = "first_fixed"
    starts: tuple[FitStart, ...] = ()
    weights_time_one: Mapping[str, float] = field(default_factory=dict)
    end_seeds: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "weights", MappingProxyType(dict(self.weights)))
        object.__setattr__(self, "rmse", MappingProxyType(dict(self.rmse)))
        object.__setattr__(self, "weights_time_one", MappingProxyType(_time_one(self.weights)))


class _InnerFailed(Exception):
    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message


class _Problem:
    """Residuals of all references as a function of the fitted log-weights.

    ``names`` are the fitted weights in the order of x; with ``sum_fixed`` the last one is the
    reference of the log-ratios and ``total`` their fixed sum.
    """

    def __init__(
        self,
        ocp: PointToPointOcp,
        references: Sequence[ReferenceMotion],
        base: dict[str, float],
        names: tuple[str, ...],
        config: IocConfig,
        sum_fixed: bool,
    ) -> None:
        self.ocp, self.references, self.base, self.names = ocp, references, base, names
        self.config = config
        self.sum_fixed = sum_fixed
        #: sum_fixed: the held weights keep their ratios to time (names[-1]), so the fitted
        #: set spans the same motions as first_fixed; the sum of all weights is held.
        self.tied = (
            {k: v / base["time"] for k, v in base.items() if k not in names and v > 0.0}
            if sum_fixed
            else {}
        )
        self.time_group = 1.0 + sum(self.tied.values())
        self.total = float(sum(base.values()))
        self.evaluations = 0
        self.best: tuple[float, FloatArray] = (np.inf, np.zeros(len(names)))
        self._residual_fns: list[Any] = []
        self.warm: list[OcpResult] = []
        #: per reference, what seeded the inner problem's end configurations
        self.end_seeds: list[str] = []
        #: per reference, its converged start-weight solutions by loss (best first), with
        #: what seeded them: the branches :meth:`use_branch` chooses from
        self.ranked: list[list[tuple[float, OcpResult, str]]] = []
        for ref in references:
            ranked: list[tuple[float, OcpResult, str]] = []
            failed = ""
            for q_start, q_end, seeded, path in end_seed_candidates(ocp, ref, config):
                result = ocp.solve(
                    ref.start,
                    ref.end,
                    base,
                    duration_guess_s=ref.duration_s,
                    q_start_guess_rad=q_start,
                    q_end_guess_rad=q_end,
                    path_guess=path,
                )
                if not result.converged:
                    failed = failed or result.message
                    continue
                parts, _ = _reference_residuals(ref, result, ocp.functions, config)
                ranked.append((float(sum(part @ part for part in parts)), result, seeded))
            if not ranked:
                raise _InnerFailed(f"{ref.name}: inner solve at the start weights failed: {failed}")
            self.ranked.append(sorted(ranked, key=lambda item: item[0]))
        self.use_branch(0)

    @property
    def n_branches(self) -> int:
        """The most start-weight solutions any reference has."""
        return max(len(ranked) for ranked in self.ranked)

    def use_branch(self, k: int) -> None:
        """Warm-start every reference from its k-th best start-weight solution (its last
        where it has fewer)."""
        chosen = [ranked[min(k, len(ranked) - 1)] for ranked in self.ranked]
        self.warm = [result for _, result, _ in chosen]
        if self.config.fit_warm_start == "primal":
            # IPOPT's primal-dual warm start (mu_init 1e-4) took 114 iterations (median;
            # up to 335) at weights far from the start's, against 41 (122) from the
            # primal values alone with the default barrier: a YuMi segment fit 286 -> 49 s
            empty = np.zeros(0)
            self.warm = [dataclasses.replace(r, dual_x=empty, dual_g=empty) for r in self.warm]
        self.end_seeds = [seeded for _, _, seeded in chosen]

    def reset(self) -> None:
        self.evaluations = 0
        self.best = (np.inf, np.zeros(len(self.names)))

    def weight_sum(self, x: FloatArray) -> float:
        """Sum of all weights at x (sum_fixed: the held weights scale with time)."""
        return float(np.sum(np.exp(x[:-1])) + self.time_group * np.exp(x[-1]))

    def project(self, x: FloatArray) -> FloatArray:
        """Rescale onto the fixed sum (sum_fixed; the motion depends only on ratios)."""
        if not self.sum_fixed:
            return np.asarray(x, dtype=np.float64)
        shift = float(np.log(self.weight_sum(np.asarray(x)) / self.total))
        return np.asarray(x, np.float64) - shift

    def to_ratios(self, x: FloatArray) -> FloatArray:
        return np.asarray(x[:-1], np.float64) - float(x[-1])

    def from_ratios(self, y: FloatArray) -> FloatArray:
        ref = np.log(self.total) - np.log(self.time_group + np.sum(np.exp(y)))
        return np.append(np.asarray(y) + ref, ref)

    def weights(self, x: FloatArray) -> dict[str, float]:
        w = dict(self.base)
        for name, value in zip(self.names, x, strict=True):
            w[name] = float(np.exp(value))
        for name, ratio in self.tied.items():
            w[name] = w["time"] * ratio
        return w

    def solve(self, x: FloatArray) -> list[OcpResult]:
        return self.solve_weights(self.weights(x))

    def solve_weights(self, w: Mapping[str, float]) -> list[OcpResult]:
        out = []
        for ref, warm in zip(self.references, self.warm, strict=True):
            result = self.ocp.solve(ref.start, ref.end, w, initial=warm)
            if not result.converged:
                raise _InnerFailed(
                    f"{ref.name}: inner solve failed at weights "
                    f"{ {k: round(v, 5) for k, v in w.items() if v > 0} }: {result.message}"
                )
            out.append(result)
        return out

    def residuals(self, results: list[OcpResult]) -> tuple[FloatArray, dict[str, float]]:
        parts: list[FloatArray] = []
        sq: dict[str, list[FloatArray]] = {"path": [], "angle": [], "duration": []}
        for ref, result in zip(self.references, results, strict=True):
            ref_parts, ref_sq = _reference_residuals(ref, result, self.ocp.functions, self.config)
            parts += ref_parts
            for key, values in ref_sq.items():
                sq[key] += values
        rmse = {
            "path_mm": float(np.sqrt(np.mean(np.concatenate(sq["path"])))),
            "arm_angle_deg": float(np.sqrt(np.mean(np.concatenate(sq["angle"]))))
            if sq["angle"]
            else float("nan"),
            "duration_s": float(np.sqrt(np.mean(np.concatenate(sq["duration"])))),
        }
        return np.concatenate(parts), rmse

    def loss(self, x: FloatArray) -> float:
        self.evaluations += 1
        r, _ = self.residuals(self.solve(x))
        value = float(r @ r)
        if value < self.best[0]:
            self.best = (value, self.project(np.array(x)))
        return value

    def residuals_and_jacobian(self, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Residuals at x and their exact Jacobian with respect to the log weights of the
        parameters the "lm" method moves: the free weights, with ``sum_fixed`` all but time
        (the log-ratios to it)."""
        self.evaluations += 1
        results = self.solve(x)
        r_std, _ = self.residuals(results)
        value = float(r_std @ r_std)
        if value < self.best[0]:
            self.best = (value, self.project(np.array(x)))
        return self.exact_jacobian(results, self.names[:-1] if self.sum_fixed else self.names)

    def exact_jacobian(
        self, results: list[OcpResult], names: tuple[str, ...]
    ) -> tuple[FloatArray, FloatArray]:
        """Residuals (fixed layout) and d r / d log(alpha_i) for ``names``, each weight moved
        alone, from the NLP sensitivities of the solutions (:mod:`._sensitivity`)."""
        from ._sensitivity import log_weight_jacobian, residual_function

        if not self._residual_fns:
            self._residual_fns = [
                residual_function(
                    self.ocp,
                    ref.start,
                    ref.end,
                    ref.s,
                    ref.tcp_positions_m,
                    ref.arm_angle_rad,
                    ref.duration_s,
                    self.config,
                )
                for ref in self.references
            ]
        rs, js = [], []
        for ref, result, fn in zip(self.references, results, self._residual_fns, strict=True):
            try:
                r, jac = log_weight_jacobian(self.ocp, result, ref.start, ref.end, fn, names)
            except np.linalg.LinAlgError as exc:
                raise _InnerFailed(f"{ref.name}: no sensitivity at this solution: {exc}") from exc
            rs.append(r)
            js.append(jac)
        return np.concatenate(rs), np.vstack(js)


_BOUND = (np.log(1e-4), np.log(1e3))
_METHODS = ("bobyqa", "cobyla", "cobyla+bobyqa", "lm")
#: Inner IPOPT tolerance of the "lm" method (the config's when tighter).
_LM_INNER_TOL = 1e-8


def _run_nlopt(
    problem: _Problem,
    algorithm: int,
    x0: FloatArray,
    config: IocConfig,
    max_evals: int,
    *,
    ratios: bool = False,
    constrained: bool = False,
) -> str:
    """Minimise from x0 (full log-weights); the best point is left in ``problem.best``.

    ``ratios``: optimise the log-ratios (sum_fixed by reparametrisation); ``constrained``: add
    the equality constraint sum(exp(x)) / S - 1 = 0 (sum_fixed with COBYLA).
    """
    y0 = problem.to_ratios(x0) if ratios else np.asarray(x0)
    lo, hi = (_BOUND[0] - _BOUND[1], _BOUND[1] - _BOUND[0]) if ratios else _BOUND
    opt = nlopt.opt(algorithm, len(y0))
    opt.set_lower_bounds(np.full(len(y0), lo))
    opt.set_upper_bounds(np.full(len(y0), hi))
    opt.set_xtol_abs(config.fit_xtol_log)
    opt.set_maxeval(max_evals)
    opt.set_initial_step(np.full(len(y0), config.fit_initial_step_log))

    def objective(y: FloatArray, grad: FloatArray) -> float:
        y = np.asarray(y)
        return problem.loss(problem.from_ratios(y) if ratios else y)

    opt.set_min_objective(objective)
    if constrained:

        def on_sum(x: FloatArray, grad: FloatArray) -> float:
            return problem.weight_sum(np.asarray(x)) / problem.total - 1.0

        opt.add_equality_constraint(on_sum, _SUM_TOL)
    opt.optimize(np.clip(y0, lo, hi))
    codes = {
        nlopt.SUCCESS: "success",
        nlopt.XTOL_REACHED: "xtol reached",
        nlopt.FTOL_REACHED: "ftol reached",
        nlopt.MAXEVAL_REACHED: "max evaluations",
        nlopt.STOPVAL_REACHED: "stopval reached",
    }
    return codes.get(opt.last_optimize_result(), str(opt.last_optimize_result()))


#: Relative tolerance of COBYLA's sum constraint (the best point is then rescaled exactly).
_SUM_TOL = 1e-8


def _run_lm(problem: _Problem, x0: FloatArray, config: IocConfig, max_evals: int) -> str:
    """Gauss-Newton trust region (SciPy ``least_squares``, "trf", bounds) on the residuals
    with their exact Jacobian; with ``sum_fixed`` over the log-ratios to time."""
    from scipy.optimize import least_squares

    ratios = problem.sum_fixed
    y0 = problem.to_ratios(x0) if ratios else np.asarray(x0, dtype=np.float64)
    lo, hi = (_BOUND[0] - _BOUND[1], _BOUND[1] - _BOUND[0]) if ratios else _BOUND
    cache: dict[bytes, tuple[FloatArray, FloatArray]] = {}

    def evaluate(y: FloatArray) -> tuple[FloatArray, FloatArray]:
        key = np.asarray(y, dtype=np.float64).tobytes()
        if key not in cache:  # least_squares asks for r and J at the same point in turn
            cache.clear()
            x = problem.from_ratios(y) if ratios else np.asarray(y)
            cache[key] = problem.residuals_and_jacobian(x)
        return cache[key]

    margin = 1e-9 * (hi - lo)
    solution = least_squares(
        lambda y: evaluate(y)[0],
        np.clip(y0, lo + margin, hi - margin),
        jac=lambda y: evaluate(y)[1],
        bounds=(lo, hi),
        method="trf",
        # least_squares' xtol is relative to |y|: NLopt's absolute step in log-weights
        xtol=config.fit_xtol_log / max(1.0, float(np.linalg.norm(y0))),
        ftol=1e-10,
        gtol=1e-10,
        max_nfev=max_evals,
    )
    messages = {
        -1: "improper input",
        0: "max evaluations",
        1: "success (gtol)",
        2: "ftol reached",
        3: "xtol reached",
        4: "ftol and xtol reached",
    }
    return messages.get(int(solution.status), str(solution.message))


def _fit_one(
    problem: _Problem, x0: FloatArray, method: str, config: IocConfig
) -> tuple[FloatArray, bool, str]:
    """One upper-level run from x0 (full log-weights): best x, converged, message."""
    problem.reset()
    message = ""
    sum_fixed = problem.sum_fixed
    try:
        x = x0
        if method == "lm":
            message = _run_lm(problem, x, config, config.fit_max_evals)
            x = problem.best[1]
        if method in ("cobyla", "cobyla+bobyqa"):
            budget = config.fit_max_evals if method == "cobyla" else config.fit_max_evals // 2
            message = _run_nlopt(problem, nlopt.LN_COBYLA, x, config, budget, constrained=sum_fixed)
            x = problem.best[1]
        if method in ("bobyqa", "cobyla+bobyqa"):
            budget = config.fit_max_evals - problem.evaluations
            dims = len(x) - 1 if sum_fixed else len(x)
            # BOBYQA needs at least 2 dimensions; in one, COBYLA (no constraint on the ratio)
            algorithm = nlopt.LN_COBYLA if dims == 1 else nlopt.LN_BOBYQA
            msg = _run_nlopt(problem, algorithm, x, config, budget, ratios=sum_fixed)
            message = f"{message}; {msg}" if message else msg
            x = problem.best[1]
        ok = "max evaluations" not in message.split("; ")[-1]
    except _InnerFailed as exc:
        ok, message, x = False, exc.message, problem.best[1]
    except (RuntimeError, ValueError) as exc:  # nlopt's own failures
        ok, message, x = False, f"upper level failed: {exc}", problem.best[1]
    if not np.isfinite(problem.best[0]):  # no evaluation succeeded
        x = problem.project(x0)
    return x, ok, message


def _start_points(x0_free: FloatArray, starts: int, radius: float, seed: int) -> list[FloatArray]:
    """The given start and ``starts - 1`` Latin-hypercube points within +-radius of it."""
    from scipy.stats import qmc

    points = [np.asarray(x0_free, dtype=np.float64)]
    if starts > 1:
        unit = qmc.LatinHypercube(d=len(x0_free), rng=np.random.default_rng(seed)).random(
            starts - 1
        )
        points += [x0_free + radius * (2.0 * u - 1.0) for u in unit]
    return points


def fit_weights(
    ocp: PointToPointOcp,
    references: Sequence[ReferenceMotion],
    *,
    free: Sequence[str] = ("energy", "geodesic", "hand_acceleration"),
    initial: CostWeights | Mapping[str, float] | None = None,
    method: Literal["bobyqa", "cobyla", "cobyla+bobyqa", "lm"] | None = None,
    normalisation: Literal["first_fixed", "sum_fixed"] | None = None,
    starts: int | None = None,
    branches: int | None = None,
    config: IocConfig | None = None,
    identifiability: bool = True,
) -> IocFit:
    """Fit the free weights so the optimal motions match the references (jointly).

    Parameters
    ----------
    ocp : PointToPointOcp
        Prepared with every term that can become nonzero.
    references : sequence of ReferenceMotion
        One or several motions sharing one set of weights.
    free : sequence of str
        Weights to fit (in log space); the others stay at their ``initial`` values (with
        ``"sum_fixed"``, ``time`` is fitted too).
    initial : CostWeights or mapping, optional
        Starting weights (default ``config.weights``).
    method : {"bobyqa", "cobyla", "cobyla+bobyqa", "lm"}, optional
        Upper-level method (default ``config.fit_method``); "lm" is a Gauss-Newton trust
        region with the residuals' exact Jacobian from the lower level's NLP sensitivities.
    normalisation : {"first_fixed", "sum_fixed"}, optional
        Default ``config.fit_normalisation``; see the module docstring.
    starts : int, optional
        Number of starts (default ``config.fit_starts``); each gets ``config.fit_max_evals``.
    branches : int, optional
        Fit from each reference's ``branches`` best end seeds at the start weights
        (:func:`end_seed_candidates`; default ``config.fit_seed_branches``), every start from
        each: ``branches * starts`` fits, the lowest loss kept. Where no reference has more
        than one seed, one.
    config : IocConfig, optional
        Loss weights, tolerances, evaluation budget, starts (default ``ocp.config``).
    identifiability : bool
        Compute the identifiability report at the best start (2 extra solves per free weight
        and reference), over the free log-weights with the other weights held.

    Returns
    -------
    fit : IocFit
        The best start; ``fit.starts`` has them all. Never raises on a failed inner solve: the
        fit then reports it in ``message``.
    """
    config = ocp.config if config is None else config
    method = config.fit_method if method is None else method
    normalisation = config.fit_normalisation if normalisation is None else normalisation
    starts = config.fit_starts if starts is None else starts
    branches = config.fit_seed_branches if branches is None else branches
    if branches < 1:
        raise ValueError(f"branches: expected >= 1, got {branches}")
    if normalisation not in ("first_fixed", "sum_fixed"):
        raise ValueError(
            f"normalisation: expected 'first_fixed' or 'sum_fixed', got {normalisation!r}"
        )
    if starts < 1:
        raise ValueError(f"starts: expected >= 1, got {starts}")
    if method not in _METHODS:
        raise ValueError(f"method: expected one of {_METHODS}, got {method!r}")
    free_t = tuple(free)
    unknown = sorted(set(free_t) - set(COST_TERMS))
    if unknown or not free_t:
        raise ValueError(f"free: expected names among {COST_TERMS}, got {list(free_t)}")
    if not references:
        raise ValueError("references: expected at least one reference motion")
    base = weights_dict(config.weights if initial is None else initial)
    sum_fixed = normalisation == "sum_fixed"
    # sum_fixed: time last (the reference of the log-ratios), fitted even when not free
    names = tuple(n for n in free_t if n != "time") + ("time",) if sum_fixed else free_t
    for name in names:
        if base[name] <= 0.0:
            raise ValueError(f"initial weight '{name}' must be > 0 to fit it in log space")
    if sum_fixed and len(names) < 2:
        raise ValueError("sum_fixed: expected at least 2 fitted weights (with time)")
    tic = time.perf_counter()
    nan_rmse = {"path_mm": float("nan"), "arm_angle_deg": float("nan"), "duration_s": float("nan")}

    def failed(
        weights: Mapping[str, float], message: str, evals: int, runs: tuple[Any, ...]
    ) -> IocFit:
        return IocFit(
            weights,
            False,
            message,
            evals,
            time.perf_counter() - tic,
            float("nan"),
            nan_rmse,
            (),
            None,
            method,
            normalisation,
            runs,
        )

    if method == "lm" and ocp.config.ipopt_tol > _LM_INNER_TOL:
        # the sensitivities linearise the KKT conditions at the solution: at IPOPT's default
        # 1e-6 the weakly determined directions' derivatives were off by up to 80 % (and "lm"
        # stopped 20 % off along them); at 1e-8 they match differences of solves
        ocp = PointToPointOcp(
            ocp.functions, dataclasses.replace(ocp.config, ipopt_tol=_LM_INNER_TOL), ocp.terms
        )
    try:
        problem = _Problem(ocp, references, base, names, config, sum_fixed)
    except _InnerFailed as exc:
        return failed(base, exc.message, 0, ())
    x_base = np.log([base[n] for n in names])
    n_free = len(free_t)
    runs: list[FitStart] = []
    best: tuple[float, FloatArray, bool, str] | None = None
    total_evals = 0
    points = _start_points(
        x_base[:n_free], starts, config.fit_starts_radius_log, config.fit_starts_seed
    )
    best_branch = 0
    for branch in range(min(branches, problem.n_branches)):
        problem.use_branch(branch)
        for x_free in points:
            x0 = problem.project(np.concatenate([x_free, x_base[n_free:]]))
            x, ok, message = _fit_one(problem, x0, method, config)
            total_evals += problem.evaluations
            loss = problem.best[0] if np.isfinite(problem.best[0]) else float("nan")
            runs.append(
                FitStart(
                    problem.weights(x0),
                    problem.weights(x),
                    loss,
                    problem.evaluations,
                    ok,
                    message,
                    tuple(problem.end_seeds),
                )
            )
            if np.isfinite(loss) and (best is None or loss < best[0]):
                best = (loss, x, ok, message)
                best_branch = branch
    if best is None:
        return failed(runs[0].weights, runs[0].message, total_evals, tuple(runs))
    problem.use_branch(best_branch)
    _, x, ok, message = best
    x_best = problem.weights(x)
    if len(runs) > 1:
        agree = sum(1 for r in runs if np.isfinite(r.loss) and _same_ratios(r.weights, x_best))
        message = (
            f"best of {len(runs)} starts ({agree} within {_AGREE_LOG:.0%} of its weight "
            f"ratios): {message}"
        )
    try:
        results = problem.solve(x)
    except _InnerFailed as exc:
        return failed(problem.weights(x), exc.message, total_evals, tuple(runs))
    r, rmse = problem.residuals(results)
    report = None
    if identifiability:
        try:
            report = _identifiability(
                problem,
                problem.weights(x),
                free_t,
                config.fit_identifiability_step_log,
                exact=method == "lm",
            )
        except _InnerFailed as exc:
            message += f"; identifiability report failed: {exc.message}"
    return IocFit(
        weights=problem.weights(x),
        converged=ok,
        message=message,
        evaluations=total_evals,
        seconds=time.perf_counter() - tic,
        loss=float(r @ r),
        rmse=rmse,
        results=tuple(results),
        identifiability=report,
        method=method,
        normalisation=normalisation,
        starts=tuple(runs),
        end_seeds=tuple(problem.end_seeds),
    )


#: Starts agree when every log weight ratio to time is within this of the best start's.
_AGREE_LOG = 0.05


def _same_ratios(a: Mapping[str, float], b: Mapping[str, float]) -> bool:
    ra, rb = _time_one(a), _time_one(b)
    return all(abs(np.log(ra[k] / rb[k])) <= _AGREE_LOG for k in ra if ra[k] > 0.0 and rb[k] > 0.0)


def _identifiability(
    problem: _Problem,
    weights: dict[str, float],
    free: tuple[str, ...],
    step: float,
    *,
    exact: bool = False,
) -> Identifiability:
    """SVD of d residuals / d log(free weights): central differences of solves (2 per weight
    and reference), or ``exact`` from the NLP sensitivities (no extra solve)."""
    if exact:
        _, jac = problem.exact_jacobian(problem.solve_weights(weights), free)
    else:
        cols = []
        for name in free:
            plus, minus = dict(weights), dict(weights)
            plus[name] *= np.exp(step)
            minus[name] *= np.exp(-step)
            r_plus, _ = problem.residuals(problem.solve_weights(plus))
            r_minus, _ = problem.residuals(problem.solve_weights(minus))
            cols.append((r_plus - r_minus) / (2 * step))
        jac = np.stack(cols, axis=1)
    _, sv, vt = np.linalg.svd(jac, full_matrices=False)
    threshold = 0.05
    determined = tuple(bool(s >= threshold * sv[0]) for s in sv)
    return Identifiability(free, _readonly(sv), _readonly(vt), determined, threshold)
