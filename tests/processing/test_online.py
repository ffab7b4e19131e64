"""The online processor: frame by frame, causal, against the truth and the offline result."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, cast

import numpy as np
import pytest
from armcap.capture import KinectFrame, KinectJoint, LeapFrame, SyntheticSession
from armcap.configs import ProcessingConfig
from armcap.processing import (
    FrameFlag,
    MissingCalibrationError,
    OnlineClock,
    OnlineFrame,
    OnlineProcessor,
    ProcessedSession,
    process_session,
)


def _merged(session: SyntheticSession) -> list[KinectFrame | LeapFrame]:
    frames = list(session.kinect_source().frames()) + list(session.leap_source().frames())
    frames.sort(key=lambda f: cast(int, f.host_time_ns))  # synthetic: host times throughout
    return frames


def _run(session: SyntheticSession, **kw: Any) -> tuple[OnlineProcessor, list[OnlineFrame]]:
    proc = OnlineProcessor(**kw)
    out = [proc.process(f) for f in _merged(session)]
    return proc, [o for o in out if o is not None]


def test_online_tracks_the_truth_with_small_lag(
    session_factory: Callable[..., SyntheticSession],
    offset_of: Callable[[SyntheticSession], int],
    metrics_of: Callable[[ProcessedSession, SyntheticSession], dict[str, float]],
) -> None:
    s = session_factory(20.0, 0)
    proc, out = _run(s, leap2kinect=s.truth.leap2kinect, clock_offset_ns=offset_of(s))
    assert len(out) == len(s.kinect)
    kt = s.truth.kinect_truth()
    tcp = np.array([o.tcp2body[:3, 3] for o in out])
    err = np.linalg.norm(tcp - kt["tcp2body"][:, :3, 3], axis=1)[90:]  # after warm-up
    assert np.sqrt(np.nanmean(err**2)) < 0.012
    psi = np.array([o.arm_angle_rad for o in out])
    dpsi = (psi - kt["arm_angle_rad"] + np.pi) % (2 * np.pi) - np.pi
    assert np.degrees(np.sqrt(np.nanmean(dpsi[90:] ** 2))) < 4.0
    # lag of the causal filter: the TCP x trajectory best matches the truth shifted by
    # less than two Kinect frames
    x, xt = tcp[:, 0], kt["tcp2body"][90:, 0, 3]
    x = x[90:]
    lags = range(0, 6)
    cost = [np.nanmean((x[k:] - xt[: xt.size - k]) ** 2) for k in lags]
    assert int(np.argmin(cost)) <= 2
    # the offline smoother is better than the causal filter
    off = process_session(
        s.kinect, s.leap, leap2kinect=s.truth.leap2kinect, clock_offset_ns=offset_of(s)
    )
    assert metrics_of(off, s)["tcp_mm"] < 1e3 * np.sqrt(np.nanmean(err**2))
    flags = np.array([o.frame_flags for o in out])
    assert np.mean((flags & FrameFlag.LEAP_HAND) != 0) > 0.8
    assert not np.any(flags[90:] & FrameFlag.KINECT_ONLY)  # Kinect only during warm-up
    q = np.array([o.tcp_quat_wxyz for o in out])
    q = q[np.all(np.isfinite(q), axis=1)]
    assert np.all(np.sum(q[1:] * q[:-1], axis=1) > 0)
    assert proc.n_kinect == len(s.kinect) and proc.n_leap == len(s.leap)


def test_online_leap_kinect_offset_shows_a_shifted_calibration(
    session_factory: Callable[..., SyntheticSession],
) -> None:
    """The running median of Leap - Kinect (as the offline summary's): millimetres with
    the true leap2kinect, the shift with one moved 8 cm; NaN before any pair."""
    s = session_factory(10.0, 1)
    assert np.isnan(OnlineProcessor().leap_kinect_offset_m)
    proc, _ = _run(s, leap2kinect=s.truth.leap2kinect)
    assert proc.n_offset_pairs > 1000 and proc.leap_kinect_offset_m < 0.005
    moved = np.array(s.truth.leap2kinect)
    moved[:3, 3] += [0.0, 0.08, 0.0]
    proc, _ = _run(s, leap2kinect=moved)
    assert proc.leap_kinect_offset_m == pytest.approx(0.08, abs=0.005)


def test_online_kinect_only_and_missing_calibration(
    session_factory: Callable[..., SyntheticSession],
) -> None:
    s = session_factory(20.0, 0)
    proc = OnlineProcessor()
    frames = list(s.kinect_source().frames())
    out = [proc.process(f) for f in frames]
    assert all(o is not None and o.frame_flags & FrameFlag.KINECT_ONLY for o in out)
    assert out[-1] is not None
    assert np.isfinite(out[-1].arm_angle_rad)
    leap_frame = next(f for f in s.leap_source().frames() if f.hands)
    with pytest.raises(MissingCalibrationError, match="armcap calibrate"):
        proc.process(leap_frame)
    # a repeated Kinect frame is dropped (no output), counted
    assert proc.process(frames[-1]) is None
    assert proc.n_dropped == 1
    with pytest.raises(TypeError, match="KinectFrame or LeapFrame"):
        proc.process("frame")


def test_online_body_absent_gives_nan_after_the_gap(
    session_factory: Callable[..., SyntheticSession],
) -> None:
    s = session_factory(20.0, 0)
    proc = OnlineProcessor()
    frames = list(s.kinect_source().frames())
    for f in frames[:100]:
        proc.process(f)
    last = None
    for f in frames[100:120]:  # bodies gone for 20 frames (0.67 s > max_gap_s)
        last = proc.process(KinectFrame(f.device_time_ns, f.host_time_ns, f.frame_index, ()))
    assert last is not None and np.all(np.isnan(last.positions_m))
    assert last.frame_flags & FrameFlag.BODY_INVALID
    back = proc.process(frames[120])
    assert back is not None
    assert np.isfinite(back.positions_m[0]).all()


def _tcp_rmse_mm(out: Sequence[OnlineFrame], session: SyntheticSession, skip: int = 90) -> float:
    truth = session.truth.kinect_truth()["tcp2body"][:, :3, 3]
    tcp = np.array([o.tcp2body[:3, 3] for o in out])
    return cast(float, 1e3 * np.sqrt(np.nanmean(np.sum((tcp - truth) ** 2, axis=1)[skip:])))


def test_online_trunk_fit_body_frame_beats_the_definition(
    session_factory: Callable[..., SyntheticSession], offset_of: Callable[[SyntheticSession], int]
) -> None:
    s = session_factory(20.0, 0)
    kw = {"leap2kinect": s.truth.leap2kinect, "clock_offset_ns": offset_of(s)}
    fit, out_fit = _run(s, **kw)  # the default "trunk_pose", online the "trunk_fit" frame
    plain, out_plain = _run(s, config=ProcessingConfig(body_frame="joints"), **kw)
    assert plain.trunk_template_m is None
    template = fit.trunk_template_m
    assert template is not None and template.shape == (6, 3)
    # the template's own body frame is the identity: SpineBase at the origin, the spine
    # on +z, the shoulders symmetric about the body's x-z plane
    assert np.allclose(template[0], 0.0, atol=1e-12)
    assert np.allclose(template[1, :2], 0.0, atol=1e-12) and template[1, 2] > 0.1
    assert template[2, 1] > 0.1 and template[3, 1] < -0.1
    # the same frames until the template is taken (3 s), then a steadier body frame
    b_fit = np.array([o.body2kinect for o in out_fit])
    b_plain = np.array([o.body2kinect for o in out_plain])
    assert np.array_equal(b_fit[:60], b_plain[:60])
    assert not np.allclose(b_fit[120:], b_plain[120:])
    assert _tcp_rmse_mm(out_fit, s) < _tcp_rmse_mm(out_plain, s) - 0.3


def test_online_trunk_template_waits_for_a_whole_trunk(
    session_factory: Callable[..., SyntheticSession],
) -> None:
    s = session_factory(20.0, 0)
    proc = OnlineProcessor()
    frames = list(s.kinect_source().frames())
    for f in frames[:150]:  # 5 s without a body: no template yet
        proc.process(KinectFrame(f.device_time_ns, f.host_time_ns, f.frame_index, ()))
    assert proc.trunk_template_m is None
    for f in frames[150:300]:
        out = proc.process(f)
    assert proc.trunk_template_m is not None
    assert out is not None
    assert np.isfinite(out.body2kinect).all()


def test_online_clock_follows_the_lower_envelope() -> None:
    clock = OnlineClock(window_s=5.0)
    rng = np.random.default_rng(0)
    offset = 10**12
    for k in range(300):
        dev = k * 33_333_333
        host = dev + offset + int(rng.uniform(20e6, 35e6))
        mapped = clock.add(dev, host)
    assert mapped - (dev + offset) == pytest.approx(20e6, abs=0.5e6)
    assert OnlineClock().add(5, None) == 5


def test_online_uses_its_own_trunk_process_noise(
    session_factory: Callable[..., SyntheticSession], offset_of: Callable[[SyntheticSession], int]
) -> None:
    """The causal processor cannot re-estimate the trunk's process noise over the session,
    so it takes ``online_process_noise_torso``, not the offline ``process_noise_torso``."""
    s = session_factory(5.0, 0)
    kw = {"leap2kinect": s.truth.leap2kinect, "clock_offset_ns": offset_of(s)}
    _, base = _run(s, **kw)
    _, offline_changed = _run(s, config=ProcessingConfig(process_noise_torso=0.05), **kw)
    _, online_changed = _run(s, config=ProcessingConfig(online_process_noise_torso=0.05), **kw)
    trunk = [KinectJoint.SpineBase, KinectJoint.SpineShoulder]
    pos = [np.array([o.positions_m[trunk] for o in out]) for out in (base, offline_changed)]
    np.testing.assert_array_equal(pos[0], pos[1])
    changed = np.array([o.positions_m[trunk] for o in online_changed])
    assert np.nanmax(np.abs(changed - pos[0])) > 1e-4
    with pytest.raises(ValueError, match="online_process_noise_torso"):
        ProcessingConfig(online_process_noise_torso=0.0)
