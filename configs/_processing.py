"""Configuration of processing: alignment, fusion, Kalman filtering, derived frames."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from ._choices import check_choices

__all__ = ["ProcessingConfig"]


@dataclass(frozen=True, slots=True)
class ProcessingConfig:
    """Processing settings (``armcap process`` and the online processor)."""

    arm: Literal["right", "left"] = "right"
    #: "kinect" resamples onto the Kinect frame times; "fixed" onto ``output_rate_hz``.
    resample: Literal["kinect", "fixed"] = "kinect"
    output_rate_hz: float = 30.0
    #: Gaps in a joint's measurements up to this long are bridged (flagged interpolated);
    #: longer gaps are NaN. The online filter predicts this long, then gives NaN.
    max_gap_s: float = 0.25
    #: "inverse_variance": every Kinect and Leap sample enters the smoother with the
    #: inverse of its variance, at its own time stamp; "thesis_blend": the Leap is
    #: resampled onto the Kinect times and blended p = (1 - c) p_K + c p_L first.
    fusion: Literal["inverse_variance", "thesis_blend"] = "inverse_variance"
    kalman_model: Literal["constant_velocity", "constant_acceleration"] = "constant_acceleration"
    #: Spectral density of the white jerk (CA, m^2/s^5) or acceleration (CV, m^2/s^3).
    process_noise: float = 50.0
    #: The same for the trunk, shoulders, head and legs, whose motion (sway, leaning) is
    #: far slower than the arm's; the body frame comes from these joints, so smoothing
    #: them well steadies every quantity expressed in it. The default is a still, seated
    #: subject's (the most likely value for the synthetic world's 1.5 deg sway); the test
    #: below raises it for a session whose trunk moves more.
    process_noise_torso: float = 0.0001
    #: A consistency test of that choice: the chi-square gate rejects about
    #: 1 - ``outlier_chi2_probability`` of the measurements when the model fits (0.1 %;
    #: the synthetic world gates under 0.01 % of the trunk's). Where it rejects more than
    #: this fraction of the Kinect samples of the trunk joints the body frame is fitted to
    #: (the real recordings: 5-6 % at 0.001, the smoothed trunk lagging 1.5-2 cm), the
    #: trunk's process noise is the most likely one from ``process_noise_torso`` up to
    #: ``process_noise`` (half-decades; maximum likelihood of the trunk's samples,
    #: ``armcap.processing._process_noise``) and the session is smoothed again with it.
    #: Noise larger than the Kinect model does not raise it. 1.0 turns the test off.
    trunk_max_gated_fraction: float = 0.005
    #: The online (causal) processor's trunk process noise. It cannot test and re-estimate
    #: it over the session, so it takes one that tolerates a moving trunk (the real
    #: recordings' online SpineBase: 8.8 and 12.3 mm RMS from its measurements at 0.001,
    #: 9.9 and 15.9 mm at 0.0001).
    online_process_noise_torso: float = 0.001
    #: Chi-square quantile (3 dof) above which a measurement is an outlier.
    outlier_chi2_probability: float = 0.999
    arm_angle_reference: Literal["human", "yumi"] = "human"
    #: "trunk_pose": the rigid fit of the session's upper-trunk template to each Kinect
    #: frame's own trunk samples, its six pose coordinates (roll, pitch, yaw, shifts)
    #: then smoothed each with its own most likely process noise (the online processor,
    #: which cannot choose them, uses "trunk_fit"); "trunk_fit": the weighted
    #: least-squares rigid fit of that template (SpineBase, SpineMid, SpineShoulder,
    #: Neck, shoulders) to each frame's smoothed joints, which keeps the definition's
    #: meaning with six joints and a longer lever arm; "joints": straight from
    #: SpineBase, SpineMid and the shoulders (DESIGN.md). The baselines always use
    #: "joints".
    body_frame: Literal["trunk_pose", "trunk_fit", "joints"] = "trunk_pose"
    #: Standard deviation of a Tracked Kinect joint at the spine and at the hand tip (m);
    #: an Inferred joint's is ``kinect_inferred_factor`` times larger.
    kinect_sigma_spine_m: float = 0.005
    kinect_sigma_hand_m: float = 0.025
    kinect_inferred_factor: float = 3.0
    #: Standard deviation of the Leap palm of a confident hand near the device (m); it
    #: grows as the confidence falls and beyond ``leap_best_range_m``.
    leap_sigma_m: float = 0.002
    leap_best_range_m: float = 0.3
    #: Without a calibration clock offset, estimate the Leap's lag behind the Kinect
    #: from the data (cross-correlation of the hand), searching +-``max_lag_s``.
    estimate_lag: bool = True
    max_lag_s: float = 0.15
    #: Processing a file warns when the Leap's hand lies further than this from the
    #: Kinect's (the median of their difference, m: :func:`~armcap.processing.
    #: leap_kinect_offset_m`): ``leap2kinect`` probably does not fit the session.
    max_leap_kinect_offset_m: float = 0.05

    def __post_init__(self) -> None:
        check_choices(self)
        if self.output_rate_hz <= 0:
            raise ValueError(f"output_rate_hz: expected > 0, got {self.output_rate_hz}")
        if self.max_gap_s < 0:
            raise ValueError(f"max_gap_s: expected >= 0, got {self.max_gap_s}")
        for name in ("process_noise", "process_noise_torso", "online_process_noise_torso"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name}: expected > 0, got {getattr(self, name)}")
        if not 0.5 < self.outlier_chi2_probability < 1.0:
            raise ValueError(
                "outlier_chi2_probability: expected a probability in (0.5, 1), got "
                f"{self.outlier_chi2_probability}"
            )
        for name in (
            "kinect_sigma_spine_m",
            "kinect_sigma_hand_m",
            "leap_sigma_m",
            "leap_best_range_m",
            "max_leap_kinect_offset_m",
        ):
            value = getattr(self, name)
            if not 0.0 < value < 1.0:
                raise ValueError(f"{name}: expected a length in (0, 1) m, got {value}")
        if self.kinect_inferred_factor < 1.0:
            raise ValueError(
                f"kinect_inferred_factor: expected >= 1, got {self.kinect_inferred_factor}"
            )
        if not 0.0 < self.trunk_max_gated_fraction <= 1.0:
            raise ValueError(
                "trunk_max_gated_fraction: expected a fraction in (0, 1], got "
                f"{self.trunk_max_gated_fraction}"
            )
        if not 0.0 <= self.max_lag_s <= 2.0:
            raise ValueError(f"max_lag_s: expected 0-2 s, got {self.max_lag_s}")
