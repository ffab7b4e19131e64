"""Configuration of inverse optimal control."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Literal

from ._choices import check_choices

__all__ = ["CostWeights", "IocConfig"]


@dataclass(frozen=True, slots=True)
class CostWeights:
    """One number per cost term of method.md (table 5.1).

    Used for the weights alpha (defaults: the thesis's final YuMi cost
    T + 0.020 U_energy + 0.97 U_geodesic + 0.52 U_hand_acceleration) and for the normalisation
    scales (each term is divided by its scale before weighting).
    """

    time: float = 1.0
    angle_acceleration: float = 0.0
    angle_jerk: float = 0.0
    hand_acceleration: float = 0.52
    geodesic: float = 0.97
    energy: float = 0.02

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not math.isfinite(value) or value < 0.0:
                raise ValueError(f"{f.name}: expected a finite value >= 0, got {value}")


def _unit_scales() -> CostWeights:
    return CostWeights(1.0, 1.0, 1.0, 1.0, 1.0, 1.0)


@dataclass(frozen=True, slots=True)
class IocConfig:
    """IOC settings: arm models, the forward optimal control problem and the bilevel fit."""

    model: Literal["human", "yumi"] = "yumi"
    #: Knots of the time grid (intervals = n_knots - 1).
    n_knots: int = 40
    #: |x| in the energy term: exact slack reformulation, or the thesis's x tanh(x / mu).
    energy_abs: Literal["slack", "tanh"] = "slack"
    #: Gauss-Legendre samples per interval of the hand-acceleration, geodesic, energy integrals.
    quadrature_points: int = 2
    tanh_mu: float = 0.01
    ipopt_tol: float = 1e-6
    ipopt_max_iter: int = 1000
    #: IPOPT barrier update; "adaptive" took 45 iterations where "monotone" took 78 (YuMi, 20
    #: intervals) to the same optimum.
    ipopt_mu_strategy: Literal["adaptive", "monotone"] = "adaptive"
    #: Expand the NLP to one SX graph: about 1.8x cheaper Hessians, but building takes seconds
    #: (5 s at 21 knots against 0.7 s); worth it for long bilevel fits.
    casadi_expand: bool = False
    #: Hand IPOPT the Lagrangian's Hessian assembled from per-sample second derivatives
    #: (ioc/_hessian.py) instead of casadi's Hessian of the mapped intervals: the same matrix.
    structured_hessian: bool = True
    #: Compile the per-sample derivatives of the dynamics terms to C once per model, cost terms
    #: and energy formulation (cached in casadi_cache_dir, default $ARMCAP_CACHE_DIR or
    #: ~/.cache/armcap/casadi): 4x faster derivatives than casadi's virtual machine at
    #: casadi_compile_level 0 (gcc -O0, about 2 s to build), 12x at level 1 (gcc -O1, about
    #: 20 s to build; for long batch fits). Without a C compiler it logs a warning and runs in
    #: the virtual machine.
    casadi_compile: bool = True
    casadi_compile_level: int = 0
    casadi_cache_dir: str = ""
    #: Bounds and initial guess of the free final time T.
    t_min_s: float = 0.05
    t_max_s: float = 20.0
    t_guess_s: float = 1.0
    #: Bound joint speeds by the model's velocity limits.
    velocity_limits: bool = True
    weights: CostWeights = field(default_factory=CostWeights)
    #: Divisors of the terms U_i (normalisation), e.g. their values on a reference motion.
    scales: CostWeights = field(default_factory=_unit_scales)
    #: Human model (method.md): segment lengths, body mass, De Leva column.
    human_upper_arm_m: float = 0.28
    human_forearm_m: float = 0.27
    human_hand_m: float = 0.19
    human_body_mass_kg: float = 70.0
    human_de_leva: Literal["male", "female", "mean"] = "male"
    #: YuMi model (ioc-yumi.md): assumed total arm mass, gripper mass, TCP offset.
    yumi_arm_mass_kg: float = 7.0
    yumi_gripper_mass_kg: float = 0.25
    yumi_tcp_z_m: float = 0.136
    #: Bilevel loss on normalised time: weights per mm^2 of TCP path error, per deg^2 of arm
    #: angle error and per s^2 of duration error (1e4: 10 ms weighs like 1 mm).
    loss_path_weight: float = 1.0
    loss_arm_angle_weight: float = 1.0
    loss_duration_weight: float = 1e4
    #: Upper level: NLopt method, evaluation budget, tolerance and first step in log-weights.
    fit_method: Literal["bobyqa", "cobyla", "cobyla+bobyqa", "lm"] = "cobyla+bobyqa"
    fit_max_evals: int = 200
    fit_xtol_log: float = 1e-3
    fit_initial_step_log: float = 0.3
    #: Upper-level normalisation (the motion depends only on weight ratios): "first_fixed" holds
    #: every non-free weight (time) at its start; "sum_fixed" fits time too with the sum of the
    #: fitted weights held at its start (ioc/_bilevel.py).
    fit_normalisation: Literal["first_fixed", "sum_fixed"] = "first_fixed"
    #: Multi-start: the given start plus fit_starts - 1 seeded Latin-hypercube points within
    #: +-fit_starts_radius_log of it in the free log-weights; the lowest loss is kept.
    fit_starts: int = 1
    fit_starts_radius_log: float = 1.0
    fit_starts_seed: int = 0
    #: Fit from each reference's this many best end seeds at the start weights (the
    #: ik_reference_arm_angle branches and the pose-alone seed, ranked by their loss there),
    #: every start from each; the lowest loss is kept. The start weights' ranking is a
    #: heuristic, and the inner problem's local optima are sensitive to the seeds: on one
    #: processed segment all three seeds' YuMi fits stayed 82 deg off in arm angle, while
    #: seeds 1-2 deg from the second one's (a prototype) reached 3.5 deg.
    fit_seed_branches: int = 1
    #: What every inner solve of a fit starts from: the start weights' solution's primal
    #: values ("primal", IPOPT's default barrier) or its primal and dual values
    #: ("primal-dual", IPOPT's warm-start mode, mu_init 1e-4). Far from the start weights the
    #: latter took 3x the iterations: YuMi fits of three processed segments took 32, 82, 49 s
    #: against 81, 81, 286 s, to losses 7179, 131, 7139 against 7181, 121, 8843.
    fit_warm_start: Literal["primal", "primal-dual"] = "primal"
    #: Central-difference step in log-weights of the identifiability report.
    fit_identifiability_step_log: float = 0.05
    #: Reference hand-off (DESIGN.md, "IOC hand-off"): a dataset segment becomes a reference on
    #: this many samples of normalised time t / T.
    reference_samples: int = 50
    #: Arm angle of the reference: "model" recomputes it from /fused/joints (ShoulderRight,
    #: ElbowRight, WristRight) in the model's base frame with the model's reference axis (the
    #: convention the model's own arm angle uses); "dataset" takes /derived/arm_angle as stored;
    #: "none" leaves it out of the loss.
    reference_arm_angle: Literal["model", "dataset", "none"] = "model"
    #: Seed the inner problem's end configurations with the reference's arm angle too: the
    #: start reached with the reference's arm angle on up to 3 branches of the inverse
    #: kinematics, the end followed along the reference's path, each branch's ends alone and
    #: its whole followed path as initial guesses; of these and the pose-alone seed, the one
    #: whose solution at the start weights fits best is kept (ioc/_bilevel.py,
    #: end_seed_candidates). Seeded by the pose alone, YuMi fits to human reaches kept the
    #: elbow 82-118 deg RMS from the reference's arm angle. References with the model's
    #: joints (ioc generate CSVs) are seeded with those.
    ik_reference_arm_angle: bool = True
    #: Constrain the OCP's end TCP orientations to the reference's. Off by default: the
    #: dataset's TCP axes come from the hand's geometry and differ from the model's tool frame
    #: by a subject- and model-specific rotation.
    human_reference_orientation: bool = False
    yumi_reference_orientation: bool = False
    #: Human model: body2base is the inverse of armcap.capture.human_arm_base2body(upper arm,
    #: forearm) (the synthetic subject's arm base; the base origin is the shoulder); positions
    #: relative to the shoulder are multiplied by this scale (e.g. model reach / subject reach).
    human_reference_scale: float = 1.0
    #: YuMi model: shoulder-centred body axes (x forward, y left, z up) rotated by roll, pitch,
    #: yaw (degrees, R = Rz(yaw) Ry(pitch) Rx(roll)) onto yumi_body axes, the human shoulder
    #: placed at xyz (default: the right arm's joint-2 origin at the natural pose), positions
    #: scaled by 0.8 (38 of 40 random human reaches then lie in the right arm's workspace).
    yumi_body2base_xyz_m: tuple[float, float, float] = (0.125, -0.095, 0.488)
    yumi_body2base_rpy_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yumi_reference_scale: float = 0.8

    def __post_init__(self) -> None:
        check_choices(self)
        if self.n_knots < 4:
            raise ValueError(f"n_knots: expected >= 4, got {self.n_knots}")
        if not 1 <= self.quadrature_points <= 5:
            raise ValueError(f"quadrature_points: expected 1..5, got {self.quadrature_points}")
        if not self.tanh_mu > 0.0:
            raise ValueError(f"tanh_mu: expected > 0, got {self.tanh_mu}")
        if not self.ipopt_tol > 0.0:
            raise ValueError(f"ipopt_tol: expected > 0, got {self.ipopt_tol}")
        if self.casadi_compile_level not in (0, 1, 2, 3):
            raise ValueError(
                f"casadi_compile_level: expected 0, 1, 2 or 3 (gcc -O level), got "
                f"{self.casadi_compile_level}"
            )
        if self.ipopt_max_iter < 1:
            raise ValueError(f"ipopt_max_iter: expected >= 1, got {self.ipopt_max_iter}")
        if not 0.0 < self.t_min_s <= self.t_guess_s <= self.t_max_s:
            raise ValueError(
                "t_min_s, t_guess_s, t_max_s: expected 0 < t_min_s <= t_guess_s <= t_max_s, got "
                f"{self.t_min_s}, {self.t_guess_s}, {self.t_max_s}"
            )
        for name in ("human_upper_arm_m", "human_forearm_m", "human_hand_m"):
            value = getattr(self, name)
            if not 0.02 <= value <= 1.5:
                raise ValueError(f"{name}: expected a length in [0.02, 1.5] m, got {value}")
        for name in ("human_body_mass_kg", "yumi_arm_mass_kg"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name}: expected a mass > 0 kg, got {getattr(self, name)}")
        if not self.yumi_gripper_mass_kg >= 0.0:
            raise ValueError(
                f"yumi_gripper_mass_kg: expected a mass >= 0 kg, got {self.yumi_gripper_mass_kg}"
            )
        for name in ("loss_path_weight", "loss_arm_angle_weight", "loss_duration_weight"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"{name}: expected >= 0, got {getattr(self, name)}")
        if self.fit_max_evals < 2:
            raise ValueError(f"fit_max_evals: expected >= 2, got {self.fit_max_evals}")
        if self.fit_starts < 1:
            raise ValueError(f"fit_starts: expected >= 1, got {self.fit_starts}")
        if self.fit_seed_branches < 1:
            raise ValueError(f"fit_seed_branches: expected >= 1, got {self.fit_seed_branches}")
        if self.fit_warm_start not in ("primal", "primal-dual"):
            raise ValueError(
                f"fit_warm_start: expected 'primal' or 'primal-dual', got {self.fit_warm_start!r}"
            )
        for name in (
            "fit_xtol_log",
            "fit_initial_step_log",
            "fit_identifiability_step_log",
            "fit_starts_radius_log",
        ):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name}: expected > 0, got {getattr(self, name)}")
        if self.reference_samples < 2:
            raise ValueError(f"reference_samples: expected >= 2, got {self.reference_samples}")
        for name in ("human_reference_scale", "yumi_reference_scale"):
            if not 0.0 < getattr(self, name) < 10.0:
                raise ValueError(f"{name}: expected a scale in (0, 10), got {getattr(self, name)}")
        for name in ("yumi_body2base_xyz_m", "yumi_body2base_rpy_deg"):
            if not all(math.isfinite(v) for v in getattr(self, name)):
                raise ValueError(f"{name}: expected 3 finite values, got {getattr(self, name)}")
        for f in fields(self.scales):
            if not getattr(self.scales, f.name) > 0.0:
                raise ValueError(
                    f"scales.{f.name}: expected > 0, got {getattr(self.scales, f.name)}"
                )
