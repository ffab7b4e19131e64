"""leap2kinect and the clock offset from skeleton streams, against the synthetic ground truth."""

from __future__ import annotations

import math
from functools import cache
from pathlib import Path
from typing import Any, cast

import numpy as np
import numpy.typing as npt
import pytest
from armcap.calibration import (
    CalibrationError,
    SkeletonCalibration,
    calibrate_from_skeleton,
    calibrate_skeleton_file,
    calibrate_skeleton_streams,
    leap_skeleton_points,
    read_leap2kinect,
    read_skeleton_calibration,
    write_skeleton_calibration,
)
from armcap.capture import KinectJoint, SyntheticSession, generate_session, record_session
from armcap.configs import LeapSimConfig, SyntheticConfig


@cache
def _session(seed: int, duration_s: float = 40.0, **leap: Any) -> SyntheticSession:
    return generate_session(
        SyntheticConfig(duration_s=duration_s, seed=seed, leap=LeapSimConfig(**leap))
    )


def _errors(result: SkeletonCalibration, session: SyntheticSession) -> tuple[float, float, float]:
    """Translation error (mm), rotation error (deg), clock error (ms) against the truth."""
    est, true = result.leap2kinect, session.truth.leap2kinect
    mm = float(np.linalg.norm(est[:3, 3] - true[:3, 3]) * 1e3)
    cos = (np.trace(est[:3, :3].T @ true[:3, :3]) - 1) / 2
    deg = math.degrees(math.acos(float(np.clip(cos, -1, 1))))
    ref = result.clock.reference_leap_ns
    t_s = session.truth.true_s_from_leap_device_ns(np.array([ref]))[0]
    true_offset = session.truth.kinect_clock_offset_ns + t_s * 1e9 - ref
    return mm, deg, (result.clock.offset_ns - true_offset) / 1e6


def assert_rotation(t: npt.NDArray[np.float64]) -> None:
    r = t[:3, :3]
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-9)
    assert np.linalg.det(r) == pytest.approx(1.0, abs=1e-9)
    np.testing.assert_array_equal(t[3], [0, 0, 0, 1])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_recovers_transform_and_clock_without_a_board(seed: int) -> None:
    session = _session(seed)
    result = calibrate_skeleton_streams(session.kinect, session.leap)
    mm, deg, clock_ms = _errors(result, session)
    assert mm < 10.0 and deg < 2.0
    assert abs(clock_ms) < 5.0
    assert_rotation(result.leap2kinect)
    assert result.converged, result.message
    assert result.n_correspondences > 3000 and result.inlier_fraction > 0.9
    # residuals are the Kinect's hand noise (25 mm per axis at the tips, less at the wrist)
    res = result.residuals_mm()
    assert 15.0 < res["wrist"] < res["hand_tip"] < 60.0
    assert len(result.blocks) == 4 and result.spread_mm < 10.0 and result.spread_deg < 2.0


def test_known_clock_offset_and_no_host_times() -> None:
    session = _session(0)
    k, lp = session.kinect, session.leap
    points = leap_skeleton_points(lp.wrist_m, lp.palm_position_m, lp.finger_tips_m)
    auto = calibrate_from_skeleton(
        k.device_time_ns,
        k.positions_m,
        k.tracking_state,
        lp.device_time_ns,
        points,
        lp.confidence,
    )
    mm, deg, clock_ms = _errors(auto, session)
    assert mm < 10.0 and deg < 2.0 and abs(clock_ms) < 5.0
    given = calibrate_from_skeleton(
        k.device_time_ns,
        k.positions_m,
        k.tracking_state,
        lp.device_time_ns,
        points,
        lp.confidence,
        clock_offset_ns=auto.clock,
    )
    np.testing.assert_allclose(given.leap2kinect, auto.leap2kinect, atol=1e-9)
    # a wrong clock (by 150 ms) makes the residuals grow: the pairing is what the fit sees
    wrong = calibrate_from_skeleton(
        k.device_time_ns,
        k.positions_m,
        k.tracking_state,
        lp.device_time_ns,
        points,
        lp.confidence,
        clock_offset_ns=auto.clock.offset_ns + 150_000_000,
    )
    assert wrong.clock.method == "given"
    assert wrong.residual_median_mm[1] > auto.residual_median_mm[1] + 5.0


def test_robust_to_kinect_glitches() -> None:
    """5 % of frames with the hand joints thrown 30-60 cm away, still marked Tracked."""
    session = _session(1)
    rng = np.random.default_rng(7)
    pos = np.array(session.kinect.positions_m)
    rows = cast(npt.NDArray[np.bool_], rng.random(pos.shape[0]) < 0.05)
    hand = [
        KinectJoint.WristRight,
        KinectJoint.HandRight,
        KinectJoint.ThumbRight,
        KinectJoint.HandTipRight,
    ]
    direction = rng.normal(size=(int(rows.sum()), 1, 3))
    direction /= np.linalg.norm(direction, axis=2, keepdims=True)
    jump = direction * rng.uniform(0.3, 0.6, (int(rows.sum()), 1, 1))
    # numpy's stubs take one dtype for all of ix_'s arguments (here a mask and indices)
    pos[np.ix_(rows, hand)] += jump  # type: ignore[arg-type]
    k, lp = session.kinect, session.leap
    result = calibrate_from_skeleton(
        k.device_time_ns,
        pos,
        k.tracking_state,
        lp.device_time_ns,
        leap_skeleton_points(lp.wrist_m, lp.palm_position_m, lp.finger_tips_m),
        lp.confidence,
        kinect_host_time_ns=k.host_time_ns,
        leap_host_time_ns=lp.host_time_ns,
    )
    mm, deg, clock_ms = _errors(result, session)
    assert mm < 10.0 and deg < 2.0 and abs(clock_ms) < 5.0
    assert 0.85 < result.inlier_fraction < 0.97  # the glitches are rejected
    assert result.residual_rms_mm[1] < 60.0


def test_robust_to_long_leap_gaps() -> None:
    session = _session(2, dropout_rate_hz=0.08, dropout_duration_s=(1.0, 3.0))
    assert (~session.leap.present).mean() > 0.1
    result = calibrate_skeleton_streams(session.kinect, session.leap)
    mm, deg, clock_ms = _errors(result, session)
    assert mm < 10.0 and deg < 2.0 and abs(clock_ms) < 5.0


def test_refines_a_checkerboard_result() -> None:
    session = _session(0)
    start = np.array(session.truth.leap2kinect)
    turn = np.radians(3.0)
    start[:3, :3] = start[:3, :3] @ np.array(
        [[np.cos(turn), -np.sin(turn), 0], [np.sin(turn), np.cos(turn), 0], [0, 0, 1]]
    )
    start[:3, 3] += [0.02, -0.015, 0.01]
    result = calibrate_skeleton_streams(session.kinect, session.leap, initial=start)
    mm, deg, _ = _errors(result, session)
    assert mm < 10.0 and deg < 2.0
    assert result.method == "skeleton-refined"
    assert result.change_from_initial_mm > 15.0 and result.change_from_initial_deg > 2.0


def test_bad_input_is_a_clear_error() -> None:
    session = _session(0)
    k, lp = session.kinect, session.leap
    points = leap_skeleton_points(lp.wrist_m, lp.palm_position_m, lp.finger_tips_m)
    args = (k.device_time_ns, k.positions_m, k.tracking_state, lp.device_time_ns)
    with pytest.raises(CalibrationError, match="the hand is never seen in the"):
        calibrate_from_skeleton(*args, np.full_like(points, np.nan), np.zeros(len(lp)))
    no_wrist = points.copy()
    no_wrist[:, 0] = np.nan  # a recording without arm data (the real wave.json.lz)
    seen = int(np.count_nonzero(lp.confidence > 0))
    with pytest.raises(
        CalibrationError,
        match=rf"seen in {seen} of {len(lp)} Leap frames, but never with all of wrist, hand, "
        r"thumb, hand_tip \(wrist missing in every frame",
    ):
        calibrate_from_skeleton(*args, no_wrist, lp.confidence)
    alternating = points.copy()
    alternating[::2, 0] = np.nan
    alternating[1::2, 1] = np.nan
    with pytest.raises(CalibrationError, match=r"\(each frame misses one of them\)"):
        calibrate_from_skeleton(*args, alternating, lp.confidence)
    with pytest.raises(CalibrationError, match=r"leap: points must be \(m, 4, 3\)"):
        calibrate_from_skeleton(*args, points[:, :3], lp.confidence)
    with pytest.raises(CalibrationError, match=r"kinect: expected positions \(n, 25, 3\)"):
        calibrate_from_skeleton(
            k.device_time_ns,
            k.positions_m[:, :20],
            k.tracking_state,
            lp.device_time_ns,
            points,
            lp.confidence,
        )
    # the two streams do not overlap in time once the (given) clocks are applied
    with pytest.raises(CalibrationError, match="only 0 Kinect/Leap point pairs"):
        calibrate_from_skeleton(*args, points, lp.confidence, clock_offset_ns=0)
    with pytest.raises(CalibrationError, match="initial_leap2kinect: expected a 4x4"):
        calibrate_from_skeleton(
            *args,
            points,
            lp.confidence,
            clock_offset_ns=session.truth.kinect_clock_offset_ns
            - session.truth.leap_clock_offset_ns,
            initial_leap2kinect=np.eye(3),
        )


def test_toml_round_trip(tmp_path: Path) -> None:
    session = _session(1)
    result = calibrate_skeleton_streams(session.kinect, session.leap)
    path = tmp_path / "calibration.toml"
    write_skeleton_calibration(result, path)
    back = read_skeleton_calibration(path)
    np.testing.assert_allclose(back.leap2kinect, result.leap2kinect, rtol=0, atol=1e-15)
    assert back.clock.offset_ns == result.clock.offset_ns
    assert back.clock.reference_leap_ns == result.clock.reference_leap_ns
    assert back.residual_rms_mm == pytest.approx(result.residual_rms_mm)
    assert back.blocks == result.blocks and back.method == "skeleton"
    np.testing.assert_allclose(read_leap2kinect(path), result.leap2kinect, atol=1e-15)
    text = path.read_text()
    assert "[calibration.clock]" in text and "[calibration.skeleton]" in text
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("[calibration.skeleton]", "[calibration.other]"))
    with pytest.raises(CalibrationError, match="not a skeleton calibration file"):
        read_skeleton_calibration(bad)
    m = result.leap2kinect.copy()
    m[:3, :3] *= -1
    flipped = tmp_path / "flipped.toml"
    write_skeleton_calibration(
        SkeletonCalibration(m, result.clock, 1.0, 1.0, (1.0,) * 4, (1.0,) * 4), flipped
    )
    with pytest.raises(CalibrationError, match="not a rigid transform with det"):
        read_leap2kinect(flipped)
    for body, message in (
        ("[other]\nx = 1\n", r"no \[calibration\] table; expected \[calibration\] leap2kinect"),
        ("[calibration]\nmethod = 'x'\n", "no leap2kinect key; expected"),
        (
            "[calibration]\nleap2kinect = 'x'\n",
            r"\[calibration\] leap2kinect: expected 4x4 numbers \(could not",
        ),
        (
            "[calibration]\nleap2kinect = [[1, 0], [0, 1]]\n",
            r"\[calibration\] leap2kinect: expected shape \(4, 4\), got \(2, 2\)",
        ),
    ):
        bad.write_text(body)
        with pytest.raises(CalibrationError, match=f"bad.toml: {message}"):
            read_leap2kinect(bad)


def test_raw_mcap_file(tmp_path: Path) -> None:
    session = _session(2, duration_s=25.0)
    raw = tmp_path / "raw.mcap"
    record_session([session.kinect_source(), session.leap_source()], raw)
    result = calibrate_skeleton_file(raw)
    mm, deg, clock_ms = _errors(result, session)
    assert mm < 10.0 and deg < 2.0 and abs(clock_ms) < 8.0
    kinect_only = tmp_path / "kinect_only.mcap"
    record_session([session.kinect_source()], kinect_only)
    with pytest.raises(CalibrationError, match="no topic '/leap/frames'"):
        calibrate_skeleton_file(kinect_only)


def test_cli_calibrate_skeleton_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import json

    from armcap._cli import main

    session = _session(2, duration_s=25.0)
    raw = tmp_path / "raw.mcap"
    record_session([session.kinect_source(), session.leap_source()], raw)
    out = tmp_path / "calibration.toml"
    assert main(["calibrate", "skeleton", str(raw), "--out", str(out), "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert {"leap2kinect", "spread_mm", "spread_deg", "clock_offset_ns"} <= set(printed)
    np.testing.assert_allclose(printed["leap2kinect"], read_leap2kinect(out), atol=1e-12)
    est = np.asarray(printed["leap2kinect"])
    assert np.linalg.norm(est[:3, 3] - session.truth.leap2kinect[:3, 3]) < 0.01
    kinect_only = tmp_path / "kinect_only.mcap"
    record_session([session.kinect_source()], kinect_only)
    assert main(["calibrate", "skeleton", str(kinect_only), "--out", str(out)]) != 0
    assert "no topic '/leap/frames'" in capsys.readouterr().err
