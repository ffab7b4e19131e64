"""ioc stage of armcap: arm models, casadi dynamics, optimal control and its inverse.

The pure-numpy DH kinematics load eagerly; everything that needs pinocchio, casadi or nlopt is
imported on first use of its name, so ``from armcap.ioc import human_arm_dh`` stays cheap.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from ._dh import dh_forward_kinematics, dh_transform, human_arm_dh

if TYPE_CHECKING:  # the lazy names below, for the type checker ("as" re-exports them)
    from ._arms import arm_model as arm_model
    from ._arms import arm_model_functions as arm_model_functions
    from ._baselines import BaselineError as BaselineError
    from ._baselines import JointTrajectory as JointTrajectory
    from ._baselines import MotionMetrics as MotionMetrics
    from ._baselines import cartesian_linear_motion as cartesian_linear_motion
    from ._baselines import format_comparison as format_comparison
    from ._baselines import joint_linear_motion as joint_linear_motion
    from ._baselines import motion_metrics as motion_metrics
    from ._baselines import optimal_motion as optimal_motion
    from ._baselines import tcp_speed_profile as tcp_speed_profile
    from ._baselines import trajectory_cost_terms as trajectory_cost_terms
    from ._baselines import write_joint_trajectory_csv as write_joint_trajectory_csv
    from ._batch import BatchError as BatchError
    from ._batch import BatchSummary as BatchSummary
    from ._batch import FitOutcome as FitOutcome
    from ._batch import run_batch as run_batch
    from ._bilevel import FitStart as FitStart
    from ._bilevel import Identifiability as Identifiability
    from ._bilevel import IocFit as IocFit
    from ._bilevel import ReferenceFormatError as ReferenceFormatError
    from ._bilevel import ReferenceMotion as ReferenceMotion
    from ._bilevel import fit_weights as fit_weights
    from ._bilevel import sample_trajectory as sample_trajectory
    from ._casadi_model import ArmFunctions as ArmFunctions
    from ._casadi_model import ModelError as ModelError
    from ._casadi_model import arm_functions as arm_functions
    from ._export import TRAJECTORY_COLUMNS as TRAJECTORY_COLUMNS
    from ._export import write_trajectory_csv as write_trajectory_csv
    from ._features import COST_TERMS as COST_TERMS
    from ._features import cost_integrals as cost_integrals
    from ._features import gauss_legendre as gauss_legendre
    from ._features import weights_dict as weights_dict
    from ._human_arm import HUMAN_JOINT_NAMES as HUMAN_JOINT_NAMES
    from ._human_arm import HUMAN_LOWER_LIMITS_DEG as HUMAN_LOWER_LIMITS_DEG
    from ._human_arm import HUMAN_NATURAL_Q_DEG as HUMAN_NATURAL_Q_DEG
    from ._human_arm import HUMAN_UPPER_LIMITS_DEG as HUMAN_UPPER_LIMITS_DEG
    from ._human_arm import TCP_FRAME as TCP_FRAME
    from ._human_arm import human_arm_model as human_arm_model
    from ._motion_dataset import write_motion_dataset as write_motion_dataset
    from ._ocp import OcpResult as OcpResult
    from ._ocp import PointToPointOcp as PointToPointOcp
    from ._ocp import TcpTarget as TcpTarget
    from ._ocp import prepare_ocp as prepare_ocp
    from ._ocp import vex_rotation_error as vex_rotation_error
    from ._plots import PlotDependencyError as PlotDependencyError
    from ._plots import plot_fit as plot_fit
    from ._reference import SegmentReferenceError as SegmentReferenceError
    from ._reference import SegmentSamples as SegmentSamples
    from ._reference import read_segment_samples as read_segment_samples
    from ._reference import reference_body2base as reference_body2base
    from ._reference import reference_from_samples as reference_from_samples
    from ._reference import reference_from_segment as reference_from_segment
    from ._reference import rotation_from_rpy_deg as rotation_from_rpy_deg
    from ._report import BatchReport as BatchReport
    from ._report import FitFileError as FitFileError
    from ._report import FitFileReport as FitFileReport
    from ._report import batch_report as batch_report
    from ._report import fit_file_report as fit_file_report
    from ._report import format_fit_table as format_fit_table
    from ._report import format_report as format_report
    from ._report import plot_fit_files as plot_fit_files
    from ._robot_export import RAPID_AXIS_OF_MODEL_JOINT as RAPID_AXIS_OF_MODEL_JOINT
    from ._robot_export import RapidExportError as RapidExportError
    from ._robot_export import jointtargets_deg as jointtargets_deg
    from ._robot_export import rapid_module as rapid_module
    from ._robot_export import write_rapid_module as write_rapid_module
    from ._yumi import YUMI_HOME_Q_DEG as YUMI_HOME_Q_DEG
    from ._yumi import YUMI_JOINT_NAMES as YUMI_JOINT_NAMES
    from ._yumi import YUMI_LOWER_LIMITS_DEG as YUMI_LOWER_LIMITS_DEG
    from ._yumi import YUMI_NATURAL_Q_DEG as YUMI_NATURAL_Q_DEG
    from ._yumi import YUMI_UPPER_LIMITS_DEG as YUMI_UPPER_LIMITS_DEG
    from ._yumi import yumi_arm_model as yumi_arm_model

_LAZY = {
    "HUMAN_JOINT_NAMES": "._human_arm",
    "HUMAN_LOWER_LIMITS_DEG": "._human_arm",
    "HUMAN_NATURAL_Q_DEG": "._human_arm",
    "HUMAN_UPPER_LIMITS_DEG": "._human_arm",
    "TCP_FRAME": "._human_arm",
    "human_arm_model": "._human_arm",
    "YUMI_HOME_Q_DEG": "._yumi",
    "YUMI_JOINT_NAMES": "._yumi",
    "YUMI_LOWER_LIMITS_DEG": "._yumi",
    "YUMI_UPPER_LIMITS_DEG": "._yumi",
    "yumi_arm_model": "._yumi",
    "ArmFunctions": "._casadi_model",
    "ModelError": "._casadi_model",
    "arm_functions": "._casadi_model",
    "YUMI_NATURAL_Q_DEG": "._yumi",
    "arm_model": "._arms",
    "arm_model_functions": "._arms",
    "COST_TERMS": "._features",
    "cost_integrals": "._features",
    "gauss_legendre": "._features",
    "weights_dict": "._features",
    "OcpResult": "._ocp",
    "PointToPointOcp": "._ocp",
    "TcpTarget": "._ocp",
    "prepare_ocp": "._ocp",
    "vex_rotation_error": "._ocp",
    "FitStart": "._bilevel",
    "Identifiability": "._bilevel",
    "IocFit": "._bilevel",
    "ReferenceFormatError": "._bilevel",
    "ReferenceMotion": "._bilevel",
    "fit_weights": "._bilevel",
    "sample_trajectory": "._bilevel",
    "SegmentReferenceError": "._reference",
    "SegmentSamples": "._reference",
    "read_segment_samples": "._reference",
    "reference_body2base": "._reference",
    "reference_from_samples": "._reference",
    "reference_from_segment": "._reference",
    "rotation_from_rpy_deg": "._reference",
    "write_motion_dataset": "._motion_dataset",
    "BatchError": "._batch",
    "BatchSummary": "._batch",
    "FitOutcome": "._batch",
    "run_batch": "._batch",
    "BatchReport": "._report",
    "batch_report": "._report",
    "format_report": "._report",
    "FitFileError": "._report",
    "FitFileReport": "._report",
    "fit_file_report": "._report",
    "format_fit_table": "._report",
    "plot_fit_files": "._report",
    "TRAJECTORY_COLUMNS": "._export",
    "write_trajectory_csv": "._export",
    "RAPID_AXIS_OF_MODEL_JOINT": "._robot_export",
    "RapidExportError": "._robot_export",
    "jointtargets_deg": "._robot_export",
    "rapid_module": "._robot_export",
    "write_rapid_module": "._robot_export",
    "BaselineError": "._baselines",
    "JointTrajectory": "._baselines",
    "MotionMetrics": "._baselines",
    "cartesian_linear_motion": "._baselines",
    "format_comparison": "._baselines",
    "joint_linear_motion": "._baselines",
    "motion_metrics": "._baselines",
    "optimal_motion": "._baselines",
    "tcp_speed_profile": "._baselines",
    "trajectory_cost_terms": "._baselines",
    "write_joint_trajectory_csv": "._baselines",
    "PlotDependencyError": "._plots",
    "plot_fit": "._plots",
}

__all__: list[str] = [
    "dh_forward_kinematics",
    "dh_transform",
    "human_arm_dh",
    *_LAZY,
]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(module, __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
