"""Configuration of datasets: point-to-point segmentation and export."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from ._choices import check_choices

__all__ = ["DatasetConfig"]


@dataclass(frozen=True, slots=True)
class DatasetConfig:
    """Dataset curation settings.

    Segmentation (``armcap dataset segment``): the TCP speed (or, where the Leap saw the
    hand and it is larger, the speed its turn gives a point ``segment_turn_lever_m`` away)
    is smoothed with a Gaussian of ``segment_smoothing_s``; a motion starts when the speed
    rises above ``segment_start_speed_m_s`` and ends when it falls below
    ``segment_stop_speed_m_s`` (hysteresis); motions separated by less than
    ``segment_min_pause_s`` are merged, motions shorter than ``segment_min_duration_s`` or
    covering less than ``segment_min_distance_m`` are dropped, and so are motions without
    ``segment_min_pause_s`` of data before or after them; then each motion's start and end
    are refined (within ``segment_refine_window_s``) by fitting a minimum-jerk rest-to-rest
    model to the positions, with a prior on the path's bend (``segment_bend_prior``; or on
    the change of its bend, ``segment_path_prior``) weighed by the noise measured in the
    pauses; then, where the arm's joint angles are known, by fitting the arm model's
    joint-space reach (``segment_joint_refinement``).
    """

    segment_start_speed_m_s: float = 0.025
    segment_stop_speed_m_s: float = 0.015
    segment_min_duration_s: float = 0.3
    segment_min_pause_s: float = 0.15
    segment_min_distance_m: float = 0.01
    #: Where each frame's noise is known (a processed TCP: the Leap's or the Kinect's),
    #: a motion must also move its TCP at least this many times the median noise of its
    #: frames: the Kinect hand's centimetre errors in a pause that the Leap did not see
    #: move the smoothed TCP there and back like a motion (synthetic seeds 0-95: 7 such
    #: false motions at 1.4-4.2 times the Kinect's 25 mm; the true Kinect-only reaches at
    #: 5.7, 15 and 16 times, the Leap-seen ones at 10 times and above). A Kinect-only
    #: motion then needs 12.5 cm. 0: off.
    segment_min_distance_sigmas: float = 5.0
    #: ... unless the elbow (a processed session's fused elbow) moved at least this many
    #: times its own noise: the Kinect hand's swings leave it in place, a reach that only
    #: the Kinect saw moves it. Synthetic seeds 0-95 (30 s) and 0-3 (10 min): the 15
    #: motions the noise test dropped that were no reach moved it 0.95 times or less, the
    #: 3 that were reaches 2.8, 5.3 and 6.7 times. Checked on fresh seeds: 96-191 (30 s),
    #: reaches missed 7 -> 3; 4-7 (10 min), 4 -> 1; no motion added. 0: off.
    segment_min_elbow_sigmas: float = 2.0
    #: Where each frame's noise ``σ`` is known: the TCP speed's noise floor, in ``σ`` per
    #: second (the speed of a resting processed TCP has a median of 1.2-1.7 ``σ``/s on
    #: the synthetic sessions: 0.03 m/s where only the Kinect saw the hand). A detected
    #: motion is cut to the part around its speed peak that stands highest above this
    #: floor (at least 3 times), up to where the speed falls to the floor: a Kinect-only
    #: pause's noise, above the start and stop thresholds, no longer extends a motion
    #: that rests there. Synthetic seeds 96-191: 9 boundaries beyond 50 ms against 16;
    #: 0-95: 3 and 3; the 10-minute seeds 0-7: 21 against 27, with 2 reaches missed
    #: and 1 extra motion against 1 and 2. On a processed file, a frame's ``σ`` here is
    #: lowered where less noisy frames steady the smoother around it (``segment_motions``'
    #: ``smoother``). 0: off.
    segment_noise_floor_sigmas: float = 2.0
    segment_smoothing_s: float = 0.1
    #: Where the TCP's orientation is precise enough (a processed session: where the Leap
    #: saw the hand), a turn of the hand counts as motion, as the motion of a point this
    #: far from the TCP (metres): in the detection speed and the distance tests. A turn
    #: on the spot is a reach (synthetic seed 102's reach 4: 45 degrees of forearm
    #: rotation, the TCP moving 1.1 cm; the 10-minute seed 7's reach 78: 61 degrees, 6
    #: mm). At 5 cm the turn's speed in the Leap-seen pauses (seeds 96-119) is about the
    #: TCP's (median 2.6 against 3.5 mm/s, 99th percentile 15 against 12); at 10 cm its
    #: noise split motions' ends off (seeds 0-95: 5 boundaries beyond 50 ms against 3).
    #: 0: the TCP's position alone.
    segment_turn_lever_m: float = 0.05
    #: Smoothing and thresholds used instead when segmenting a raw session from the
    #: Kinect hand joints (about 2.5 cm of noise, against millimetres for the TCP).
    segment_kinect_smoothing_s: float = 0.15
    segment_kinect_start_speed_m_s: float = 0.08
    segment_kinect_stop_speed_m_s: float = 0.05
    segment_refine_window_s: float = 0.3
    #: A speed peak inside a detected motion is a motion of its own only if the speed
    #: falls below this fraction of the peak on both sides (before rising above it
    #: again); a motion ends at the speed minimum before a peak that is not, so that a
    #: sub-movement that never comes to rest (a correction, or tracking noise in a
    #: pause) neither joins two motions nor counts as one.
    segment_split_ratio: float = 0.25
    #: Prior scale of the path's bend in the refinement: ``∫|g''(m)|² dm`` of the hand
    #: path ``g`` (per unit of motion progress ``m``) is expected to be about
    #: ``(segment_bend_prior · path length)²``. Smaller values trust straight paths more.
    segment_bend_prior: float = 0.3
    #: What the refinement's path prior holds small: ``"bend"``, ``∫|g''|² dm`` against
    #: ``(segment_bend_prior · path length)²`` (a near-straight path), or
    #: ``"bend_change"``, ``∫|g'''|² dm`` against ``(segment_bend_change_prior · path
    #: length)²`` (an evenly bent path is free, and a joint-space reach's nearly is). On
    #: white noise the second is far better (the true synthetic TCP plus 1 mm RMS, seeds
    #: 0-95: 1 boundary beyond 50 ms against 47; plus 2 mm: 19 against 89); on processed
    #: sessions, whose errors are partly slow (millimetres over half a second), it is
    #: worse (90 against 20, and 4 reaches missed), so ``"bend"`` is the default.
    segment_path_prior: Literal["bend", "bend_change"] = "bend"
    #: Its scale with ``"bend_change"`` (the true TCP plus 1 mm, beyond 50 ms: seeds 0-47,
    #: 0.3: 10, 1: 1, 3: 0; seeds 48-95, 2: 1, 3: 1, 5: 2).
    segment_bend_change_prior: float = 3.0
    #: Where the arm's joint angles are known (a processed session: least-squares
    #: inverse kinematics of the arm model to the fused elbow, wrist and hand and the
    #: TCP pose), each motion's start and end are refined once more, from the fit above,
    #: by fitting the arm model's own rest-to-rest reach to the angles: all seven joints
    #: on one minimum-jerk profile, weighed by each frame's information matrix (synthetic
    #: seeds 0-95: 6 boundaries beyond 50 ms against 20, median error 3.1 ms against
    #: 6.4). false: the fit to the points alone.
    segment_joint_refinement: bool = True
    #: The joint-space refinement's result is kept only where the arm model's reach
    #: describes the motion: its reduced chi-square (the fit's cost over the angles' noise
    #: in the pauses and the degrees of freedom) at most this, and both standard errors
    #: finite; elsewhere the fit to the points stands. Synthetic seeds 0-95: median 1.2,
    #: 99th percentile 4.0, largest 8.3; the real Kinect-only waves of the test data: 3.9-59
    #: (joints.csv) and 260-920 (Ges01_wavehand.csv, waving without rests).
    segment_joint_max_chi2: float = 10.0
    #: ... and where both its standard errors are at most this (seconds; synthetic seeds
    #: 0-95: at most 0.057; a 10-minute session's sliver of a reach that the detection
    #: split off got 0.27 and 0.83 and was kept as a motion of its own).
    segment_joint_max_sigma_s: float = 0.1
    #: A joint-space boundary whose standard error is above this (seconds) is refined once
    #: more with its neighbouring motions in the model (their minimum-jerk steps, at their
    #: own boundaries): the rest between two motions is then one posture, measured over
    #: the whole pause and both motions' ends (a 0.42 s pause holds few frames of rest for
    #: one motion's fit alone). Synthetic seeds 0-383: 16 boundaries beyond 50 ms against
    #: 23, the medians unchanged (3.1-3.2 ms per 96 seeds); 0 (every joint-space
    #: boundary): 15, the medians 3.2-3.3 ms. Negative: no such refinement.
    segment_chain_min_sigma_s: float = 0.01
    #: Correlation time of the joint angles' errors, for the joint-space refinement's
    #: standard errors (as ``segment_noise_correlation_s`` for the points' fit). Chosen
    #: on synthetic seeds 0-47 (|error / standard error| median 0.60, 3.8 % above 2, for
    #: a normal 0.67 and 4.6 %); seeds 48-95: 0.69 and 4.5 %, 0.64 % above 3 (0.27).
    segment_joint_noise_correlation_s: float = 0.2
    #: Correlation time of the TCP errors (the pauses' noise counts this many seconds of
    #: frames as one independent sample when weighing the prior).
    segment_noise_correlation_s: float = 0.5
    #: Gaps (NaN positions or missing frames) up to this long are interpolated over;
    #: longer ones end any motion in progress.
    segment_max_gap_s: float = 0.3
    #: Units of TRC exports ("mm" for OpenSim/Mokka habits, "m" for SI).
    export_trc_units: Literal["mm", "m"] = "mm"

    def __post_init__(self) -> None:
        check_choices(self)
        for name in (
            "segment_start_speed_m_s",
            "segment_stop_speed_m_s",
            "segment_kinect_start_speed_m_s",
            "segment_kinect_stop_speed_m_s",
            "segment_min_duration_s",
            "segment_min_pause_s",
            "segment_min_distance_m",
            "segment_min_distance_sigmas",
            "segment_min_elbow_sigmas",
            "segment_noise_floor_sigmas",
            "segment_smoothing_s",
            "segment_turn_lever_m",
            "segment_kinect_smoothing_s",
            "segment_refine_window_s",
            "segment_noise_correlation_s",
            "segment_joint_noise_correlation_s",
            "segment_joint_max_chi2",
            "segment_joint_max_sigma_s",
            "segment_max_gap_s",
        ):
            value = getattr(self, name)
            if not value >= 0:
                raise ValueError(f"{name}: expected >= 0, got {value}")
        if self.segment_stop_speed_m_s > self.segment_start_speed_m_s:
            raise ValueError(
                "segment_stop_speed_m_s must not exceed segment_start_speed_m_s "
                f"({self.segment_stop_speed_m_s} > {self.segment_start_speed_m_s})"
            )
        if self.segment_kinect_stop_speed_m_s > self.segment_kinect_start_speed_m_s:
            raise ValueError(
                "segment_kinect_stop_speed_m_s must not exceed segment_kinect_start_speed_m_s "
                f"({self.segment_kinect_stop_speed_m_s} > {self.segment_kinect_start_speed_m_s})"
            )
        if not 0 <= self.segment_split_ratio < 1:
            raise ValueError(
                f"segment_split_ratio: expected in [0, 1), got {self.segment_split_ratio}"
            )
        for name in ("segment_bend_prior", "segment_bend_change_prior"):
            value = getattr(self, name)
            if not value > 0:
                raise ValueError(f"{name}: expected > 0, got {value}")
        if self.export_trc_units not in ("mm", "m"):
            raise ValueError(
                f"export_trc_units: expected 'mm' or 'm', got {self.export_trc_units!r}"
            )
