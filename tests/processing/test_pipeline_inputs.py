"""Bad input, invariants and flags of process_session."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np
import numpy.typing as npt
import pytest
from armcap.capture import KinectJoint, KinectStream, LeapStream, SyntheticSession
from armcap.configs import ProcessingConfig
from armcap.processing import (
    FrameFlag,
    JointFlag,
    MissingCalibrationError,
    ProcessedSession,
    ProcessingError,
    align_session,
    arm_angles_rad,
    body2kinect_frames,
    process_session,
)

_Stream = TypeVar("_Stream", KinectStream, LeapStream)


def _replace(stream: _Stream, keep: npt.NDArray[np.int64] | None = None, **fields: Any) -> _Stream:
    """A copy of a stream (frozen dataclass) with fields replaced or rows selected."""
    values = {f.name: getattr(stream, f.name) for f in dataclasses.fields(stream)}
    if keep is not None:
        for name, value in values.items():
            if isinstance(value, np.ndarray) and value.shape[:1] == (len(stream),):
                values[name] = value[keep]
    values.update(fields)
    return type(stream)(**values)


def _process(s: SyntheticSession, offset: int, **kw: Any) -> ProcessedSession:
    return process_session(
        kw.pop("kinect", s.kinect),
        kw.pop("leap", s.leap),
        leap2kinect=kw.pop("leap2kinect", s.truth.leap2kinect),
        clock_offset_ns=offset,
        **kw,
    )


def test_both_sensors_without_calibration_names_armcap_calibrate(
    session_factory: Callable[..., SyntheticSession],
) -> None:
    s = session_factory(20.0, 0)
    with pytest.raises(MissingCalibrationError, match="armcap calibrate"):
        process_session(s.kinect, s.leap)
    with pytest.raises(ProcessingError, match="leap2kinect"):
        process_session(s.kinect, s.leap, leap2kinect=np.eye(3))
    bad = np.eye(4)
    bad[:3, :3] = np.diag([1.0, 1.0, -1.0])
    with pytest.raises(ProcessingError, match="det"):
        process_session(s.kinect, s.leap, leap2kinect=bad)


def test_leap_that_never_sees_the_hand_gives_a_flagged_kinect_only_result(
    session_factory: Callable[..., SyntheticSession],
) -> None:
    s = session_factory(20.0, 0)
    n = len(s.leap)
    nan3 = np.full((n, 3), np.nan)
    blind = _replace(
        s.leap,
        present=np.zeros(n, bool),
        confidence=np.zeros(n),
        palm_position_m=nan3,
        wrist_m=nan3,
        elbow_m=nan3,
        finger_tips_m=np.full((n, 5, 3), np.nan),
    )
    r = process_session(s.kinect, blind)  # no calibration needed: nothing to fuse
    ref = process_session(s.kinect)
    assert r.summary.kinect_only and r.summary.leap_hand_frames == 0
    assert np.all(r.frame_flags & FrameFlag.KINECT_ONLY)
    np.testing.assert_array_equal(r.positions_m, ref.positions_m)


def test_nan_joints_and_all_nan_stretches(
    session_factory: Callable[..., SyntheticSession], offset_of: Callable[[SyntheticSession], int]
) -> None:
    s = session_factory(20.0, 0)
    pos = np.array(s.kinect.positions_m)
    state = np.array(s.kinect.tracking_state)
    t = (s.kinect.device_time_ns - s.kinect.device_time_ns[0]) / 1e9
    short = (t > 5.0) & (t < 5.15)  # bridged (max_gap_s 0.25)
    long = (t > 10.0) & (t < 11.0)  # not bridged
    head = KinectJoint.Head
    for rows in (short, long):
        pos[rows, head] = np.nan
        state[rows, head] = 0
    # the whole body gone for a second: the body frame and everything in it is unknown
    gone = (t > 14.0) & (t < 15.0)
    pos[gone] = np.nan
    state[gone] = 0
    # a NaN coordinate on a "Tracked" joint is treated as missing, never as a number
    pos[100, KinectJoint.SpineMid, 1] = np.nan
    kinect = _replace(s.kinect, positions_m=pos, tracking_state=state)
    cfg = ProcessingConfig()
    r = _process(s, offset_of(s), kinect=kinect, leap=None, leap2kinect=None, config=cfg)
    head_ok = np.all(np.isfinite(r.positions_m[:, head]), axis=1)
    assert np.all(head_ok[short])
    assert np.all(r.joint_flags[short, head] & JointFlag.INTERPOLATED)
    assert r.confidence[short, head].max() <= 0.5
    inner = long & (t > 10.15) & (t < 10.85)
    assert not np.any(head_ok[inner])
    assert np.all(r.confidence[inner, head] == 0)
    # outside a gap, nothing is flagged interpolated
    assert not np.any(r.joint_flags[~(short | long | gone), head] & JointFlag.INTERPOLATED)
    g = gone & (t > 14.15) & (t < 14.85)
    assert np.all(r.frame_flags[g] & FrameFlag.BODY_INVALID)
    assert np.all(np.isnan(r.arm_angle_rad[g]))
    assert np.all(np.isnan(r.tcp_quat_wxyz[g]))
    assert np.all(np.isfinite(r.arm_angle_rad[(t > 1) & (t < 4)]))
    assert r.summary.gaps_bridged >= 1
    assert np.isfinite(r.positions_m[100, KinectJoint.SpineMid]).all()


def test_aligned_variances_are_finite_exactly_where_the_points_are(
    session_factory: Callable[..., SyntheticSession], offset_of: Callable[[SyntheticSession], int]
) -> None:
    """The smoother takes a sample as usable where its variance is finite, so alignment
    must give every missing point (NaN on a Tracked Kinect joint, a NaN Leap point of a
    confident hand, an absent hand) an infinite variance."""
    s = session_factory(20.0, 0)
    pos = np.array(s.kinect.positions_m)
    pos[100, KinectJoint.SpineMid, 1] = np.nan  # Tracked, yet NaN
    pos[200:260, KinectJoint.HandRight] = np.nan
    tips = np.array(s.leap.finger_tips_m)
    tips[300:320, 1] = np.nan  # the index tip of a confident hand
    wrist = np.array(s.leap.wrist_m)
    wrist[400, 2] = np.inf
    kinect = _replace(s.kinect, positions_m=pos)
    leap = _replace(s.leap, finger_tips_m=tips, wrist_m=wrist)
    a = align_session(kinect, leap, leap2kinect=s.truth.leap2kinect, clock_offset_ns=offset_of(s))
    k_points = np.all(np.isfinite(a.kinect_m), axis=-1)
    l_points = np.all(np.isfinite(a.leap_m), axis=-1)
    np.testing.assert_array_equal(np.isfinite(a.kinect_var_m2), k_points)
    np.testing.assert_array_equal(np.isfinite(a.leap_var_m2), l_points)
    assert not k_points[100, KinectJoint.SpineMid] and (~l_points).sum() >= 21
    assert l_points.sum() > 0.5 * l_points.size
    # and so does the thesis blend the smoother then takes instead of the Kinect's samples
    from armcap.processing._pipeline import _thesis_blend

    z, var, _ = _thesis_blend(a, ProcessingConfig().max_gap_s)
    np.testing.assert_array_equal(np.isfinite(var), np.all(np.isfinite(z), axis=-1))


def test_duplicated_and_out_of_order_stamps_are_dropped_and_reported(
    session_factory: Callable[..., SyntheticSession], offset_of: Callable[[SyntheticSession], int]
) -> None:
    s = session_factory(20.0, 0)
    n = len(s.kinect)
    order = np.arange(n)
    order = np.insert(order, 200, 199)  # a duplicate of frame 199
    order = np.insert(order, 400, 350)  # a late frame from the past
    kinect = _replace(s.kinect, keep=order)
    m = len(s.leap)
    lorder = np.insert(np.arange(m), 1000, [999, 999, 500])
    leap = _replace(s.leap, keep=lorder)
    r = _process(s, offset_of(s), kinect=kinect, leap=leap)
    ref = _process(s, offset_of(s))
    assert r.summary.duplicates_dropped == {"kinect": 1, "leap": 2}
    assert r.summary.out_of_order_dropped == {"kinect": 1, "leap": 1}
    assert len(r) == n
    np.testing.assert_allclose(r.positions_m, ref.positions_m, atol=1e-9, equal_nan=True)


def test_inputs_stay_writeable_and_unchanged_and_outputs_do_not_share_their_memory(
    session_factory: Callable[..., SyntheticSession], offset_of: Callable[[SyntheticSession], int]
) -> None:
    # every frame kept: the aligned session uses the input arrays without a copy
    s = session_factory(5.0, 0)
    kin = _replace(s.kinect, positions_m=np.array(s.kinect.positions_m))
    before = kin.positions_m.copy()
    # the Leap points too (NaN already where the hand is absent: used without a copy)
    names = ("palm_position_m", "wrist_m", "elbow_m", "finger_tips_m")
    leap = _replace(s.leap, **{k: np.array(getattr(s.leap, k)) for k in names})
    leap_before = {k: getattr(leap, k).copy() for k in names}
    r = _process(s, offset_of(s), kinect=kin, leap=leap)
    assert kin.positions_m.flags.writeable
    np.testing.assert_array_equal(kin.positions_m, before)
    assert not np.shares_memory(r.positions_m, kin.positions_m)
    assert not r.positions_m.flags.writeable
    for k in names:
        assert getattr(leap, k).flags.writeable
        np.testing.assert_array_equal(getattr(leap, k), leap_before[k])
        assert not np.shares_memory(r.positions_m, getattr(leap, k))


def test_clock_offsets_of_seconds(
    session_factory: Callable[..., SyntheticSession],
    offset_of: Callable[[SyntheticSession], int],
    metrics_of: Callable[[ProcessedSession, SyntheticSession], dict[str, float]],
) -> None:
    """Device clocks seconds apart (and a Leap clock starting elsewhere) change nothing."""
    s = session_factory(20.0, 0)
    ref = _process(s, offset_of(s))
    shift = 7_300_000_000  # the Leap clock 7.3 s later
    leap = _replace(s.leap, device_time_ns=s.leap.device_time_ns + shift)
    r = _process(s, offset_of(s) - shift, leap=leap)
    np.testing.assert_allclose(r.positions_m, ref.positions_m, atol=1e-6, equal_nan=True)
    # the Kinect clock 3 s off the host clock: only the output time base... stays host
    kinect = _replace(s.kinect, device_time_ns=s.kinect.device_time_ns - 3_000_000_000)
    r2 = _process(s, offset_of(s) - 3_000_000_000, kinect=kinect)
    np.testing.assert_array_equal(r2.time_ns, ref.time_ns)
    assert metrics_of(r2, s)["tcp_mm"] == pytest.approx(metrics_of(ref, s)["tcp_mm"], rel=1e-3)
    # a wrong offset of seconds: the Leap and the Kinect never overlap, the result
    # degrades to the Kinect's but stays finite and flagged
    r3 = _process(s, offset_of(s) + 60_000_000_000)
    assert not np.any(r3.leap_sees_hand)
    alone = process_session(s.kinect)
    assert r3.summary.valid_tcp_fraction == alone.summary.valid_tcp_fraction
    np.testing.assert_allclose(r3.positions_m, alone.positions_m, atol=1e-9, equal_nan=True)


def test_empty_kinect_stream_is_an_error(session_factory: Callable[..., SyntheticSession]) -> None:
    s = session_factory(20.0, 0)
    empty = _replace(s.kinect, keep=np.zeros(0, np.int64))
    with pytest.raises(ProcessingError, match="kinect stream: no frames"):
        process_session(empty)


def test_every_derived_frame_is_a_rotation(
    session_factory: Callable[..., SyntheticSession], offset_of: Callable[[SyntheticSession], int]
) -> None:
    s = session_factory(20.0, 1)
    r = _process(s, offset_of(s))
    for name in ("body2kinect", "tcp2body"):
        rot = getattr(r, name)[:, :3, :3]
        ok = np.all(np.isfinite(rot), axis=(1, 2))
        assert ok.mean() > 0.97
        rr = rot[ok]
        err = np.abs(np.einsum("nji,njk->nik", rr, rr) - np.eye(3)).max()
        assert err < 1e-9, name
        np.testing.assert_allclose(np.linalg.det(rr), 1.0, atol=1e-9)
    q = r.tcp_quat_wxyz[np.all(np.isfinite(r.tcp_quat_wxyz), axis=1)]
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-9)
    assert np.all(np.sum(q[1:] * q[:-1], axis=1) > 0)  # sign continuous


def test_bone_lengths_roughly_constant_after_smoothing(
    session_factory: Callable[..., SyntheticSession], offset_of: Callable[[SyntheticSession], int]
) -> None:
    s = session_factory(20.0, 0)
    r = _process(s, offset_of(s))
    bones = [
        ("ShoulderRight", "ElbowRight"),
        ("ElbowRight", "WristRight"),
        ("SpineBase", "SpineMid"),
    ]
    for a, b in bones:
        raw = np.linalg.norm(
            s.kinect.positions_m[:, KinectJoint[a]] - s.kinect.positions_m[:, KinectJoint[b]],
            axis=1,
        )
        sm = np.linalg.norm(
            r.positions_m[:, KinectJoint[a]] - r.positions_m[:, KinectJoint[b]], axis=1
        )
        assert np.nanstd(sm) < 0.5 * np.nanstd(raw), (a, b)
        assert np.nanstd(sm) < 0.006, (a, b)
    upper = s.config.arm.upper_arm_m
    sm = np.linalg.norm(r.positions_m[:, 8] - r.positions_m[:, 9], axis=1)
    assert np.nanmedian(sm) == pytest.approx(upper, abs=0.005)


def test_arm_angle_unchanged_by_a_global_rotation(
    session_factory: Callable[..., SyntheticSession], offset_of: Callable[[SyntheticSession], int]
) -> None:
    s = session_factory(20.0, 0)
    r = _process(s, offset_of(s))
    c, sn = np.cos(0.7), np.sin(0.7)
    rot = np.eye(4)
    rot[:3, :3] = [[c, 0, sn], [0, 1, 0], [-sn, 0, c]]
    rot[:3, 3] = [0.3, -0.1, 0.5]
    moved = _replace(s.kinect, positions_m=s.kinect.positions_m @ rot[:3, :3].T + rot[:3, 3])
    r2 = _process(s, offset_of(s), kinect=moved, leap2kinect=rot @ s.truth.leap2kinect)
    # equal up to rounding, which the stiff trunk chains amplify (trunk process noise 1e-4:
    # up to 2.6e-6 m and rad here, 2.4e-7 at 1e-3; the sensors' noise is millimetres)
    np.testing.assert_allclose(r2.arm_angle_rad, r.arm_angle_rad, atol=1e-5, equal_nan=True)
    np.testing.assert_allclose(r2.tcp2body, r.tcp2body, atol=1e-5, equal_nan=True)
    # and the function itself, on a rotated skeleton
    j = r.positions_m
    jr = j @ rot[:3, :3].T + rot[:3, 3]
    a = arm_angles_rad(j, body2kinect_frames(j))
    b = arm_angles_rad(jr, body2kinect_frames(jr))
    np.testing.assert_allclose(a, b, atol=1e-9, equal_nan=True)


def test_left_arm_is_the_mirror_of_the_right(
    session_factory: Callable[..., SyntheticSession],
) -> None:
    """Mirroring a right-arm Kinect session (x -> -x, Left <-> Right) and processing it as a
    left arm gives the same TCP pose and arm angle (human and YuMi reference)."""
    s = session_factory(20.0, 0)
    swap = np.arange(25)
    for j in KinectJoint:
        if j.name.endswith("Right"):
            other = KinectJoint[j.name[:-5] + "Left"]
            swap[j], swap[other] = other, j
    mirrored = _replace(
        s.kinect,
        positions_m=s.kinect.positions_m[:, swap] * [-1.0, 1.0, 1.0],
        tracking_state=s.kinect.tracking_state[:, swap],
    )
    for ref in ("human", "yumi"):
        right = process_session(s.kinect, config=ProcessingConfig(arm_angle_reference=ref))
        left = process_session(
            mirrored, config=ProcessingConfig(arm="left", arm_angle_reference=ref)
        )
        np.testing.assert_allclose(left.arm_angle_rad, right.arm_angle_rad, atol=1e-6)
        np.testing.assert_allclose(left.tcp2body, right.tcp2body, atol=1e-6)
    assert isinstance(s.kinect, KinectStream) and isinstance(s.leap, LeapStream)


@pytest.mark.parametrize("shape", [(5000, 3), (400, 25, 3), (50, 5, 3)])
def test_finite_points_compiled_and_numpy_paths_agree_with_the_definition(
    shape: tuple[int, ...],
) -> None:
    """finite_points: large C-contiguous arrays by the compiled pass, the others by numpy;
    both equal np.all(np.isfinite(p), axis=-1) with NaN / ±inf in any one coordinate."""
    from armcap.processing._inputs import finite_points

    rng = np.random.default_rng(4)
    p = rng.normal(size=shape)
    for bad in (np.nan, np.inf, -np.inf):
        p[rng.random(shape) < 0.03] = bad
    expected = np.all(np.isfinite(p), axis=-1)
    assert 0 < np.count_nonzero(expected) < expected.size
    np.testing.assert_array_equal(finite_points(p), expected)
    assert p.flags.writeable  # the compiled pass reads a read-only view, not the caller's
    # a strided view takes the numpy path, with the same answer
    twice = np.repeat(p, 2, axis=0)[::2]
    assert not twice.flags.c_contiguous or twice.size < 3 * 4096
    np.testing.assert_array_equal(finite_points(twice), expected)


@pytest.mark.parametrize("frames", [600, 20])  # the compiled pass, and numpy's
@pytest.mark.parametrize("fix", ["none", "state", "position", "both"])
def test_kinect_missing_joints_and_their_fixes_by_definition(frames: int, fix: str) -> None:
    """kinect_input's missing joints (NotTracked, or NaN/inf in any coordinate) and which
    of its two fixes they need (a state set to 0, a position set to NaN)."""
    from armcap.processing._inputs import _kinect_missing

    rng = np.random.default_rng(7)
    pos = rng.normal(size=(frames, 25, 3))
    state = rng.integers(0, 3, (frames, 25)).astype(np.uint8)
    pos[state == 0] = np.nan
    state[3:6, 4:7] = 2  # a Tracked block at finite positions, then one change in it
    pos[3:6, 4:7] = 0.5
    if fix == "state":
        pos[3, 4] = np.nan  # Tracked, at NaN: its state becomes 0
    if fix == "position":
        state[5, 6] = 0  # NotTracked, at a finite position: it becomes NaN
    if fix == "both":
        pos[3, 4, 2] = np.inf  # Tracked, one coordinate not finite: both
    missing, fixes = _kinect_missing(pos, state)
    np.testing.assert_array_equal(missing, (state == 0) | ~np.all(np.isfinite(pos), axis=-1))
    assert fixes == {"none": 0, "state": 1, "position": 2, "both": 3}[fix]
