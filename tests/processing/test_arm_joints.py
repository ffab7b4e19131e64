"""arm_joint_angles: least-squares inverse kinematics against synthetic ground truth."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import numpy.typing as npt
import pytest
from armcap.capture import KinectJoint, SyntheticSession, generate_session
from armcap.configs import ProcessingConfig, SyntheticConfig
from armcap.processing import (
    ProcessingError,
    arm_joint_angles,
    arm_points_in_body,
    process_session,
    shoulder_in_body,
    tcp_sigma_m,
)
from armcap.processing._arm_joints import _ArmModel

FloatArray = npt.NDArray[np.float64]
#: shoulder, elbow/wrist/hand, their sigma, TCP, TCP quaternion, TCP sigma
Inputs = tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]


@pytest.fixture(scope="module")
def session() -> SyntheticSession:
    return generate_session(SyntheticConfig(duration_s=12.0, seed=3))


def _true_inputs(session: SyntheticSession) -> tuple[Inputs, FloatArray]:
    """The true arm points in the body frame (1 mm noise claimed for each) and true q."""
    truth = session.truth
    state = truth.motion.evaluate(truth.kinect_t_s)
    world2body = np.linalg.inv(state["body2world"])
    idx = [KinectJoint.ShoulderRight, KinectJoint.ElbowRight]
    idx += [KinectJoint.WristRight, KinectJoint.HandRight]
    joints = (
        np.einsum("nij,nkj->nki", world2body[:, :3, :3], state["joints_m"][:, idx])
        + world2body[:, None, :3, 3]
    )
    n = joints.shape[0]
    inputs = (
        joints[:, 0],
        joints[:, 1:],
        np.full((n, 3), 1e-3),
        state["tcp2body"][:, :3, 3],
        state["tcp_quat_wxyz"],
        np.full(n, 1e-3),
    )
    return inputs, state["q_rad"]


def test_true_points_give_the_true_angles_and_the_arm_geometry(
    session: SyntheticSession,
) -> None:
    inputs, q_true = _true_inputs(session)
    got = arm_joint_angles(*inputs, arm="right")
    arm = session.config.arm
    assert got.upper_arm_m == pytest.approx(arm.upper_arm_m, abs=1e-9)
    assert got.forearm_m == pytest.approx(arm.forearm_m, abs=1e-9)
    assert got.hand_m == pytest.approx(arm.hand_m, abs=1e-9)
    np.testing.assert_allclose(got.q_rad, q_true, atol=1e-6)
    assert np.nanmax(got.residual_m) < 1e-8
    # information: J^T J of the seven points (weight 1 each), positive definite
    assert np.all(np.linalg.eigvalsh(got.information) > 0)


def test_left_arm_is_the_right_arm_mirrored(session: SyntheticSession) -> None:
    """A left arm is the right arm's mirror image in the body's x-z plane: its points
    with y negated and its TCP frame F R F (F = diag(1, -1, 1), the pipeline's TCP of the
    mirrored hand); it gets the right arm's angles."""
    from armcap.capture import matrices_from_quaternions_wxyz, quaternions_wxyz_from_matrices

    inputs, q_true = _true_inputs(session)
    shoulder, points, points_sigma, tcp, quat, sigma = inputs
    f = np.array([1.0, -1.0, 1.0])
    mirrored = matrices_from_quaternions_wxyz(quat) * f[:, None] * f[None, :]
    got = arm_joint_angles(
        shoulder * f,
        points * f,
        points_sigma,
        tcp * f,
        quaternions_wxyz_from_matrices(mirrored),
        sigma,
        arm="left",
    )
    np.testing.assert_allclose(got.q_rad, q_true, atol=1e-6)


def test_jacobian_is_exact() -> None:
    model = _ArmModel(np.array([0.0, -0.18, 0.5]), 0.28, 0.27, 0.19)
    q = np.random.default_rng(0).normal(0.0, 1.0, (6, 7))
    points, jac = model.points(q, 0.1)
    h = 1e-6
    numeric = np.stack(
        [
            (model.points(q + h * e, 0.1)[0] - model.points(q - h * e, 0.1)[0]) / (2 * h)
            for e in np.eye(7)
        ],
        axis=-1,
    )
    assert points.shape == (6, 7, 3) and jac.shape == (6, 7, 3, 7)
    np.testing.assert_allclose(jac, numeric, atol=1e-8)


def test_information_is_the_inverse_covariance_of_the_angles(session: SyntheticSession) -> None:
    """White noise of 1 mm per coordinate on the points, each point's sigma 1 mm, and a
    rotation error of the TCP of the covariance its axis tips' information implies: the
    angles' errors e then have e^T I e / (1 mm)^2 distributed as chi-square with 7
    degrees of freedom (to first order), mean 7."""
    inputs, q_true = _true_inputs(session)
    shoulder, points, points_sigma, tcp, quat, sigma = inputs
    rng = np.random.default_rng(5)
    from armcap.capture import matrices_from_quaternions_wxyz, quaternions_wxyz_from_matrices

    # three tips at 0.1 m, 1 mm each: information 2 (0.1 m / 1 mm)^2 per rotation axis
    rot = matrices_from_quaternions_wxyz(quat)
    axis_angle = rng.normal(0.0, 1e-3 / (np.sqrt(2.0) * 0.1), (quat.shape[0], 3))
    angle = np.linalg.norm(axis_angle, axis=1)[:, None, None]
    k = np.zeros((quat.shape[0], 3, 3))
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -axis_angle[:, 2], axis_angle[:, 1], -axis_angle[:, 0]
    k -= np.swapaxes(k, 1, 2)
    k /= np.maximum(angle, 1e-12)
    turn = np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)
    noisy = arm_joint_angles(
        shoulder,
        points + rng.normal(0.0, 1e-3, points.shape),
        points_sigma,
        tcp + rng.normal(0.0, 1e-3, tcp.shape),
        quaternions_wxyz_from_matrices(turn @ rot),
        sigma,
        arm="right",
    )
    e = noisy.q_rad - q_true
    chi2 = np.einsum("ni,nij,nj->n", e, noisy.information, e) / 1e-6
    assert 6.0 < np.mean(chi2) < 8.0, np.mean(chi2)  # measured 7.05 over 357 frames
    assert np.all(np.isfinite(noisy.q_rad))


def test_angles_of_a_processed_session_are_within_two_degrees(
    offset_of: Callable[[SyntheticSession], int],
) -> None:
    """Seed 0 processed as ``armcap demo`` does: RMS angle errors 0.25-1.07 degrees per
    joint (the wrist's the largest), the geometry within 1 mm."""
    session = generate_session(SyntheticConfig(duration_s=30.0, seed=0))
    truth = session.truth
    result = process_session(
        session.kinect,
        session.leap,
        leap2kinect=truth.leap2kinect,
        clock_offset_ns=offset_of(session),
    )
    cfg = ProcessingConfig()
    sigma = tcp_sigma_m(
        result.joint_flags, arm=result.arm, config=cfg, confidence=result.confidence
    )
    points, points_sigma = arm_points_in_body(
        result.positions_m,
        result.body2kinect,
        result.joint_flags,
        arm=result.arm,
        config=cfg,
        confidence=result.confidence,
    )
    got = arm_joint_angles(
        shoulder_in_body(result.positions_m, result.body2kinect, arm=result.arm),
        points,
        points_sigma,
        result.tcp2body[:, :3, 3],
        result.tcp_quat_wxyz,
        sigma,
        arm=result.arm,
    )
    q_true = truth.motion.evaluate(truth.kinect_t_s)["q_rad"]
    rms_deg = np.degrees(np.sqrt(np.nanmean((got.q_rad - q_true) ** 2, axis=0)))
    assert np.mean(np.isfinite(got.q_rad[:, 0])) > 0.99
    assert np.all(rms_deg < 2.0), rms_deg
    arm = session.config.arm
    assert abs(got.upper_arm_m - arm.upper_arm_m) < 1e-3
    assert abs(got.forearm_m - arm.forearm_m) < 1e-3
    assert abs(got.hand_m - arm.hand_m) < 1e-3


def test_frames_without_every_point_get_no_angles(session: SyntheticSession) -> None:
    inputs, q_true = _true_inputs(session)
    shoulder, points, points_sigma, tcp, quat, sigma = (a.copy() for a in inputs)
    points[3, 1] = np.nan  # no wrist
    quat[5] = np.nan  # no orientation
    got = arm_joint_angles(shoulder, points, points_sigma, tcp, quat, sigma, arm="right")
    assert np.isnan(got.q_rad[[3, 5]]).all() and not got.information[[3, 5]].any()
    keep = np.ones(len(q_true), bool)
    keep[[3, 5]] = False
    np.testing.assert_allclose(got.q_rad[keep], q_true[keep], atol=1e-6)


def test_bad_inputs_name_the_problem(session: SyntheticSession) -> None:
    inputs, _ = _true_inputs(session)
    shoulder, points, points_sigma, tcp, quat, sigma = inputs
    with pytest.raises(ProcessingError, match=r"arm_points_m: expected shape \(\d+, 3, 3\)"):
        arm_joint_angles(shoulder, points[:, :2], points_sigma, tcp, quat, sigma, arm="right")
    with pytest.raises(ProcessingError, match=r"tcp_quat_wxyz: expected shape"):
        arm_joint_angles(shoulder, points, points_sigma, tcp, quat[:, :3], sigma, arm="right")
    with pytest.raises(ProcessingError, match="arm: expected 'right' or 'left', got 'both'"):
        arm_joint_angles(*inputs, arm="both")
    with pytest.raises(ProcessingError, match="lever_m: expected > 0"):
        arm_joint_angles(*inputs, arm="right", lever_m=0.0)
    with pytest.raises(ProcessingError, match="no frame has the shoulder, elbow, wrist"):
        arm_joint_angles(shoulder * np.nan, points, points_sigma, tcp, quat, sigma, arm="right")


def test_shoulder_in_body_is_the_fused_shoulder_moved_into_the_body_frame() -> None:
    rng = np.random.default_rng(1)
    n = 4
    joints = rng.normal(0.0, 1.0, (n, 25, 3))
    rot, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    body = np.tile(np.eye(4), (n, 1, 1))
    body[:, :3, :3] = rot
    body[:, :3, 3] = [0.1, 0.2, 1.5]
    for arm, joint in (("right", KinectJoint.ShoulderRight), ("left", KinectJoint.ShoulderLeft)):
        got = shoulder_in_body(joints, body, arm=arm)
        np.testing.assert_allclose(got, (joints[:, joint] - body[:, :3, 3]) @ rot, atol=1e-12)
    with pytest.raises(ProcessingError, match=r"body2kinect: expected shape \(4, 4, 4\)"):
        shoulder_in_body(joints, body[:, :3], arm="right")


def test_the_eight_equivalent_angle_sets_give_the_same_points_and_one_is_kept() -> None:
    from armcap.capture import NATURAL_POSE_RAD
    from armcap.processing._arm_joints import _equivalent_solutions, _nearest_to_natural

    model = _ArmModel(np.array([0.0, -0.18, 0.5]), 0.28, 0.27, 0.19)
    rng = np.random.default_rng(2)
    q = NATURAL_POSE_RAD + rng.normal(0.0, 0.4, (5, 7))
    points = model.points(q, 0.1)[0]
    signs, offsets = _equivalent_solutions()
    assert signs.shape == offsets.shape == (8, 7)
    keys = np.round(np.concatenate([signs, np.mod(offsets, 2 * np.pi)], axis=1), 6)
    assert np.unique(keys, axis=0).shape[0] == 8  # all distinct
    for sign, offset in zip(signs, offsets, strict=True):
        other = q * sign + offset
        np.testing.assert_allclose(model.points(other, 0.1)[0], points, atol=1e-12)
        # whichever branch the solver found, the one near the natural pose is kept
        info = np.broadcast_to(np.diag(np.arange(1.0, 8.0)), (5, 7, 7)) + 0.1
        kept, kept_info = _nearest_to_natural(other, info * sign[:, None] * sign[None, :])
        np.testing.assert_allclose(kept, q, atol=1e-12)
        np.testing.assert_allclose(kept_info, info, atol=1e-12)
