"""Invariants of the synthetic world against its own ground truth."""

from __future__ import annotations

import dataclasses

import numpy as np
import numpy.typing as npt
import pytest
from armcap.capture import (
    FrameSource,
    KinectFrame,
    KinectJoint,
    LeapFrame,
    SyntheticSession,
    TrackingState,
    dh_forward_kinematics,
    generate_session,
    human_arm_dh,
    kinect_noise_sigma_m,
)
from armcap.capture._arm import HAND_POINTS
from armcap.configs import SyntheticConfig

J = KinectJoint
FloatArray = npt.NDArray[np.float64]


@pytest.fixture(scope="module")
def session() -> SyntheticSession:
    return generate_session(SyntheticConfig(duration_s=40.0, seed=3))


@pytest.fixture(scope="module")
def truth(session: SyntheticSession) -> dict[str, FloatArray]:
    return session.truth.kinect_truth()


def test_bone_lengths_are_constant_in_the_ground_truth(
    session: SyntheticSession, truth: dict[str, FloatArray]
) -> None:
    arm = session.config.arm
    joints = truth["joints_m"]
    for a, b, length in [
        (J.ShoulderRight, J.ElbowRight, arm.upper_arm_m),
        (J.ElbowRight, J.WristRight, arm.forearm_m),
    ]:
        d = np.linalg.norm(joints[:, a] - joints[:, b], axis=1)
        np.testing.assert_allclose(d, length, atol=1e-12)
    for a, b in [
        (J.SpineBase, J.SpineMid),
        (J.ShoulderLeft, J.ShoulderRight),
        (J.WristRight, J.HandRight),
        (J.WristRight, J.ThumbRight),
        (J.HandRight, J.HandTipRight),
        (J.Neck, J.Head),
    ]:
        d = np.linalg.norm(joints[:, a] - joints[:, b], axis=1)
        assert np.ptp(d) < 1e-12, (a.name, b.name)


def test_ground_truth_joints_follow_forward_kinematics_of_q(
    session: SyntheticSession, truth: dict[str, FloatArray]
) -> None:
    """Elbow, wrist, hand tip and thumb are the DH chain at q, on the swaying torso."""
    motion = session.truth.motion
    arm = session.config.arm
    dh = human_arm_dh(arm.upper_arm_m, arm.forearm_m, arm.hand_m)
    frames = dh_forward_kinematics(dh, truth["q_rad"])  # in the arm base
    # shoulder → elbow → wrist distances and the elbow angle from q alone
    elbow_b, wrist_b = frames[:, 3, :3, 3], frames[:, 5, :3, 3]
    joints = truth["joints_m"]
    cos_elbow_truth = np.sum(
        (joints[:, J.ShoulderRight] - joints[:, J.ElbowRight])
        * (joints[:, J.WristRight] - joints[:, J.ElbowRight]),
        axis=1,
    )
    cos_elbow_fk = np.sum((0 - elbow_b) * (wrist_b - elbow_b), axis=1)
    np.testing.assert_allclose(cos_elbow_truth, cos_elbow_fk, atol=1e-12)
    # full positions through base2body and the torso pose
    t = session.truth.kinect_t_s
    base2world = motion.torso2world(t).copy()
    shoulder2torso = motion.base2body.copy()
    shoulder2torso[:3, 3] = motion.torso_points[J.ShoulderRight]
    base2world = base2world @ shoulder2torso
    world2kinect = np.linalg.inv(session.truth.kinect2world)
    chain = world2kinect @ base2world[:, None] @ frames
    np.testing.assert_allclose(chain[:, 3, :3, 3], joints[:, J.ElbowRight], atol=1e-12)
    np.testing.assert_allclose(chain[:, 5, :3, 3], joints[:, J.WristRight], atol=1e-12)
    # the index tip is the hand model placed on frame 7's axes at the wrist
    u, w = chain[:, 7, :3, 0], -chain[:, 7, :3, 2]
    v = np.cross(u, w)
    local = HAND_POINTS["fingers"][1, 5] * arm.hand_m / 0.19
    tip = chain[:, 5, :3, 3] + local[0] * u + local[1] * v + local[2] * w
    np.testing.assert_allclose(tip, joints[:, J.HandTipRight], atol=1e-12)


def _swivel_angle_reference(
    shoulder: FloatArray, elbow: FloatArray, wrist: FloatArray, up: FloatArray
) -> FloatArray:
    """Arm angle by another construction: the signed angle, about the shoulder→wrist axis,
    from the projection of ``up`` to the projection of the elbow."""
    axis = wrist - shoulder
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)

    def project(v: FloatArray) -> FloatArray:
        p = v - np.sum(v * axis, axis=1, keepdims=True) * axis
        unit: FloatArray = p / np.linalg.norm(p, axis=1, keepdims=True)
        return unit

    a, b = project(up), project(elbow - shoulder)
    angle = np.arccos(np.clip(np.sum(a * b, axis=1), -1, 1))
    sign = np.sign(np.sum(np.cross(a, b) * axis, axis=1))
    signed: FloatArray = angle * sign
    return signed


def test_ground_truth_arm_angle_matches_an_independent_construction(
    truth: dict[str, FloatArray],
) -> None:
    j = truth["joints_m"]  # kinect frame; the body z axis expressed there:
    world_z = truth["body2world"][:, :3, 2]
    # rotate the world-frame body z into the kinect frame through the joints themselves
    up = j[:, J.SpineMid] - j[:, J.SpineBase]
    up /= np.linalg.norm(up, axis=1, keepdims=True)
    assert world_z.shape == up.shape
    reference = _swivel_angle_reference(
        j[:, J.ShoulderRight], j[:, J.ElbowRight], j[:, J.WristRight], up
    )
    diff = np.angle(np.exp(1j * (reference - truth["arm_angle_rad"])))
    assert np.max(np.abs(diff)) < 1e-9


def test_ground_truth_tcp_is_the_fingertip_midpoint_in_body_axes(
    truth: dict[str, FloatArray],
) -> None:
    j = truth["joints_m"]
    tcp_kinect = 0.5 * (j[:, J.HandTipRight] + j[:, J.ThumbRight])
    # body frame from the (kinect-frame) skeleton: same construction as DESIGN.md
    z = j[:, J.SpineMid] - j[:, J.SpineBase]
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    x = np.cross(z, j[:, J.ShoulderRight] - j[:, J.ShoulderLeft])
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    y = np.cross(z, x)
    rel = tcp_kinect - j[:, J.SpineBase]
    in_body = np.stack([np.sum(rel * x, 1), np.sum(rel * y, 1), np.sum(rel * z, 1)], axis=1)
    np.testing.assert_allclose(in_body, truth["tcp2body"][:, :3, 3], atol=1e-12)
    R = truth["tcp2body"][:, :3, :3]
    np.testing.assert_allclose(
        R.transpose(0, 2, 1) @ R, np.broadcast_to(np.eye(3), R.shape), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    q = truth["tcp_quat_wxyz"]
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    assert np.all(np.sum(q[1:] * q[:-1], axis=1) > 0)  # sign continuous


def test_kinect_axes_and_joint_order(session: SyntheticSession) -> None:
    p = session.kinect.positions_m
    # the subject faces the sensor: its right side at +X, head up (+Y), in front (+Z)
    assert np.nanmean(p[:, J.ShoulderRight, 0] - p[:, J.ShoulderLeft, 0]) > 0.3
    assert np.nanmean(p[:, J.Head, 1] - p[:, J.SpineBase, 1]) > 0.5
    assert 1.0 < np.nanmedian(p[:, J.SpineBase, 2]) < 2.5
    # reaching forward brings the right hand toward the sensor (smaller Z)
    assert np.nanmean(p[:, J.HandRight, 2]) < np.nanmean(p[:, J.ShoulderRight, 2]) - 0.2
    assert p.shape[1:] == (25, 3)


def test_units_and_clocks(session: SyntheticSession) -> None:
    k, leap, gt = session.kinect, session.leap, session.truth
    assert np.all(k.device_time_ns % 100 == 0)  # 100 ns ticks
    assert np.all(leap.device_time_ns % 1000 == 0)  # µs
    # device clocks are the true time through the stated offsets (and drift)
    np.testing.assert_allclose(
        gt.true_s_from_kinect_device_ns(k.device_time_ns), gt.kinect_t_s, atol=2e-7
    )
    np.testing.assert_allclose(
        gt.true_s_from_leap_device_ns(leap.device_time_ns), gt.leap_t_s, atol=2e-6
    )
    # the clocks really differ: offsets of seconds, a drift
    assert abs(gt.kinect_clock_offset_ns - gt.leap_clock_offset_ns) > 1e9
    assert gt.leap_drift_ppm != 0
    # host arrival is after the event, by the configured latency
    lat_k = (k.host_time_ns - gt.host_ns_from_true_s(gt.kinect_t_s)) / 1e6
    lo, hi = session.config.kinect.latency_ms
    assert lo - 0.01 <= lat_k.min() and lat_k.max() <= hi + 40
    assert np.all(np.diff(k.host_time_ns) > 0) and np.all(np.diff(leap.host_time_ns) > 0)


def test_rates_jitter_and_dropped_frames(session: SyntheticSession) -> None:
    dk = np.diff(session.kinect.device_time_ns) / 1e6
    assert 32.5 < np.median(dk) < 34.2
    assert np.std(dk[dk < 50]) > 0.5  # jitter
    assert np.any(dk > 55)  # dropped frames leave double gaps
    dl = np.diff(session.leap.device_time_ns) / 1e6
    rate = 1000 / np.median(dl)
    assert 95 < rate < 125
    # the rate wanders: the local rate over 1 s windows varies by several percent
    t = session.truth.leap_t_s
    counts = np.histogram(t, bins=np.arange(0, 40, 1.0))[0]
    assert counts.max() - counts.min() > 10


def test_kinect_noise_grows_toward_the_hand(
    session: SyntheticSession, truth: dict[str, FloatArray]
) -> None:
    err = session.kinect.positions_m - truth["joints_m"]
    tracked = session.kinect.tracking_state == TrackingState.Tracked

    def rms(j: KinectJoint) -> float:
        e = err[tracked[:, j], j]
        return float(np.sqrt(np.mean(np.sum(e**2, axis=1))))

    spine, elbow, hand, tip = (
        rms(J.SpineMid),
        rms(J.ElbowRight),
        rms(J.HandRight),
        rms(J.HandTipRight),
    )
    assert spine < elbow < hand < tip
    assert 0.02 < tip < 0.08  # a few cm at the hand tip
    assert spine < 0.012


def test_tracking_states(session: SyntheticSession) -> None:
    state = session.kinect.tracking_state
    p = session.kinect.positions_m
    assert np.any(state == TrackingState.Inferred)
    not_tracked = state == TrackingState.NotTracked
    assert np.any(not_tracked)
    assert np.all(np.isnan(p[not_tracked])) and not np.any(np.isnan(p[~not_tracked]))
    # occlusions hit the right hand joints more than the spine
    inferred = state == TrackingState.Inferred
    assert inferred[:, J.HandRight].mean() > 5 * inferred[:, J.SpineMid].mean()


def test_leap_confidence_falls_toward_the_edge_and_the_hand_is_lost_outside() -> None:
    near = generate_session(SyntheticConfig(duration_s=20.0, seed=5))
    # a Leap far below the hand: the hand is mostly beyond its range
    far_cfg = SyntheticConfig(duration_s=20.0, seed=5)
    far_cfg = dataclasses.replace(
        far_cfg, leap=dataclasses.replace(far_cfg.leap, below_hand_m=0.58)
    )
    far = generate_session(far_cfg)
    assert near.leap.present.mean() > 0.8
    assert far.leap.present.mean() < near.leap.present.mean()
    c_near = near.leap.confidence[near.leap.present]
    c_far = far.leap.confidence[far.leap.present]
    assert np.all((c_near > 0) & (c_near <= 1))
    assert np.median(c_far) < np.median(c_near) - 0.2
    # absent hands are NaN with confidence 0, and every reappearance gets a new id
    assert np.all(np.isnan(far.leap.palm_position_m[~far.leap.present]))
    assert np.all(far.leap.confidence[~far.leap.present] == 0)
    ids = near.leap.hand_id[near.leap.present]
    reappear = np.count_nonzero(np.diff(near.leap.present.astype(int)) == 1)
    assert np.unique(ids).size == reappear + int(near.leap.present[0])


def test_leap_points_are_in_the_leap_frame_in_metres(session: SyntheticSession) -> None:
    leap = session.leap
    palm = leap.palm_position_m[leap.present]
    assert np.all(palm[:, 1] > 0.02) and np.all(np.linalg.norm(palm, axis=1) < 0.6)
    # the palm faces down (−Y in the leap frame) while reaching over the table
    assert np.median(leap.palm_normal[leap.present, 1]) < -0.5
    # the palm to fingertip distance is a hand's size
    d = np.linalg.norm(leap.finger_tips_m[leap.present, 2] - palm, axis=1)
    assert 0.06 < np.median(d) < 0.15
    # leap points map onto the kinect truth through leap2kinect (within the noise)
    truth = session.truth.motion.evaluate(session.truth.leap_t_s)
    from armcap.capture import transform_points

    wrist_k = transform_points(session.truth.leap2kinect, leap.wrist_m[leap.present])
    wrist_true_k = transform_points(
        np.linalg.inv(session.truth.kinect2world), truth["joints_m"][leap.present, J.WristRight]
    )
    assert np.sqrt(np.mean(np.sum((wrist_k - wrist_true_k) ** 2, axis=1))) < 0.01


def test_reaches_are_rest_to_rest_with_bell_shaped_speed(session: SyntheticSession) -> None:
    seg = session.truth.segments_s
    assert seg.shape[0] >= 10
    durations = seg[:, 1] - seg[:, 0]
    assert np.all((durations >= 0.8) & (durations <= 2.0))
    assert np.all(seg[1:, 0] - seg[:-1, 1] >= session.config.pause_s[0] - 1e-12)
    motion = session.truth.motion
    for start, end in seg[:4]:
        t = np.linspace(start, end, 201)
        _, qd, _ = motion.joint_angles(t)
        speed = np.linalg.norm(qd, axis=1)
        assert speed[0] < 1e-9 and speed[-1] < 1e-9
        assert 80 <= np.argmax(speed) <= 120  # peak in the middle
        # between reaches the arm is at rest
        _, qd_pause, _ = motion.joint_angles(np.array([end + 0.1]))
        assert np.linalg.norm(qd_pause) == 0.0


def test_generation_is_reproducible_from_the_seed() -> None:
    cfg = SyntheticConfig(duration_s=6.0, seed=11)
    a, b = generate_session(cfg), generate_session(cfg)
    c = generate_session(dataclasses.replace(cfg, seed=12))
    np.testing.assert_array_equal(a.kinect.positions_m, b.kinect.positions_m)
    np.testing.assert_array_equal(a.leap.device_time_ns, b.leap.device_time_ns)
    np.testing.assert_array_equal(a.truth.leap2kinect, b.truth.leap2kinect)
    assert not np.array_equal(
        np.nan_to_num(a.kinect.positions_m), np.nan_to_num(c.kinect.positions_m)
    )


@pytest.mark.parametrize("which", ["kinect", "leap"])
def test_synthetic_sources_are_frame_sources(session: SyntheticSession, which: str) -> None:
    source = session.kinect_source() if which == "kinect" else session.leap_source()
    assert isinstance(source, FrameSource)
    assert source.device == which
    with source:
        frames: list[KinectFrame | LeapFrame] = list(source.frames())
    assert len(frames) == len(getattr(session, which))
    times = [f.device_time_ns for f in frames]
    assert times == sorted(times)
    kind = KinectFrame if which == "kinect" else LeapFrame
    assert all(isinstance(f, kind) for f in frames)
    lo, hi = times[10], times[20]
    window: list[KinectFrame | LeapFrame] = list(source.frames(start_ns=lo, end_ns=hi))
    assert [f.device_time_ns for f in window] == times[10:20]


def test_arrays_are_read_only(session: SyntheticSession) -> None:
    with pytest.raises(ValueError):
        session.kinect.positions_m[0, 0, 0] = 1.0
    with pytest.raises(ValueError):
        session.truth.leap2kinect[0, 0] = 2.0


def test_board_views_use_the_sessions_true_leap2kinect() -> None:
    session = generate_session(SyntheticConfig(duration_s=2.0, seed=2))
    views = session.board_views(n_views=3)
    assert len(views) == 3
    board = session.config.board
    assert board.cols % 2 != board.rows % 2  # not 180-degree symmetric
    for view in views:
        np.testing.assert_allclose(
            view.board2kinect, session.truth.leap2kinect @ view.board2leap, atol=1e-12
        )
        assert view.kinect_image.shape == (424, 512) and view.kinect_image.dtype == np.uint8
        assert view.leap_image.shape == (480, 640)
    again = generate_session(SyntheticConfig(duration_s=2.0, seed=2)).board_views(n_views=3)
    np.testing.assert_array_equal(views[0].kinect_image, again[0].kinect_image)


def test_kinect_noise_sigma_m_is_the_noise_the_generator_draws() -> None:
    # the per-joint noise the generator draws: noise_spine_m at the spine, noise_hand_m
    # at the hand tip, the elbow 0.4 of the way; and the Tracked samples of a still
    # subject's SpineBase and HandTipRight scatter about the truth by those amounts
    from armcap.configs import KinectSimConfig

    kinect = KinectSimConfig(noise_spine_m=0.004, noise_hand_m=0.03)
    sigma = kinect_noise_sigma_m(kinect)
    assert sigma[KinectJoint.SpineBase] == pytest.approx(0.004)
    assert sigma[KinectJoint.HandTipRight] == pytest.approx(0.03)
    assert sigma[KinectJoint.ElbowLeft] == pytest.approx(0.004 + 0.4 * 0.026)
    session = generate_session(SyntheticConfig(duration_s=20.0, seed=1, kinect=kinect))
    truth = session.truth
    true_m = truth.motion.evaluate(truth.kinect_t_s)["joints_m"]
    measured_m = np.asarray(session.kinect.positions_m)
    kinect2world = truth.kinect2world
    world_m = measured_m @ kinect2world[:3, :3].T + kinect2world[:3, 3]
    tracked = np.asarray(session.kinect.tracking_state) == TrackingState.Tracked
    j = int(KinectJoint.SpineBase)
    rms = np.sqrt(np.mean((world_m[tracked[:, j], j] - true_m[tracked[:, j], j]) ** 2))
    assert rms == pytest.approx(0.004, rel=0.1)
