"""The compiled trunk fit and template equal the batched-SVD / numpy computations."""

from __future__ import annotations

from typing import Literal

import numpy as np
import numpy.typing as npt
import pytest
from armcap.capture import KinectJoint, body_frames, transform_points
from armcap.processing import TRUNK_JOINTS, invert_transforms, trunk_body_frames
from armcap.processing._derived import _trunk_fit_svd, body2kinect_frames, trunk_template_m


def _skeletons(
    rng: np.random.Generator, n: int = 400
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    template = np.array(
        [
            [0, 0, 0],
            [0, 0, 0.26],
            [0.0, 0.18, 0.5],
            [0.0, -0.18, 0.5],
            [0.02, 0, 0.52],
            [0.03, 0, 0.6],
        ]  # fmt: skip
    )
    joints = rng.normal(0, 0.3, (n, 25, 3))
    for f in range(n):
        a = rng.normal(0, 0.4, 3)
        k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
        r = np.linalg.matrix_power(np.eye(3) + k / 64, 64)
        r = np.linalg.qr(r)[0] * np.sign(np.diag(np.linalg.qr(r)[1]))
        joints[f, list(TRUNK_JOINTS)] = template @ r.T + rng.normal(0, 0.01, (6, 3)) + [0, 0, 2]
    joints[5, list(TRUNK_JOINTS)[:4]] = np.nan  # two known joints: undefined
    joints[6, list(TRUNK_JOINTS)[1:3]] = np.nan  # four known
    joints[7, list(TRUNK_JOINTS)] = [0, 0, 2] + np.arange(6)[:, None] * [0.1, 0, 0]  # a line
    joints[8, list(TRUNK_JOINTS)] = joints[8, list(TRUNK_JOINTS)] * [1, 1, -1]  # mirrored
    return joints, template


def test_trunk_fit_equals_the_svd_fit() -> None:
    joints, template = _skeletons(np.random.default_rng(4))
    sigma = np.array([0.01, 0.012, 0.015, 0.015, 0.011, 0.013])
    got = trunk_body_frames(joints, sigma, template_m=template)
    ref = _trunk_fit_svd(joints[:, list(TRUNK_JOINTS)], 1.0 / sigma**2, template)
    np.testing.assert_array_equal(np.isnan(got), np.isnan(ref))
    assert np.all(np.isnan(got[[5, 7], :3])) and np.all(np.isfinite(got[[6, 8]]))
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12, equal_nan=True)
    rot = got[~np.isnan(got[:, 0, 0]), :3, :3]
    np.testing.assert_allclose(rot @ np.swapaxes(rot, 1, 2), np.broadcast_to(np.eye(3), rot.shape),
                               atol=1e-12)  # fmt: skip
    assert np.all(np.linalg.det(rot) > 0)


def test_trunk_template_equals_numpy() -> None:
    joints, _ = _skeletons(np.random.default_rng(5))
    trunk = joints[:, list(TRUNK_JOINTS)]
    b2k = body2kinect_frames(joints)
    ok = np.all(np.isfinite(trunk), axis=(1, 2)) & np.all(np.isfinite(b2k), axis=(1, 2))
    in_body = transform_points(invert_transforms(b2k[ok])[:, None], trunk[ok])
    ref = np.median(in_body, axis=0)
    got = trunk_template_m(joints)
    assert got is not None
    own = invert_transforms(body_frames(ref[0], ref[1], ref[2], ref[3]))
    np.testing.assert_allclose(got, transform_points(own, ref), atol=1e-12)


@pytest.mark.parametrize(("arm", "reference"), [("right", "human"), ("left", "yumi")])
def test_compiled_tcp_and_arm_angle_equal_the_numpy_definitions(
    arm: Literal["right", "left"], reference: Literal["human", "yumi"]
) -> None:
    from armcap.processing import arm_angles_rad, tcp_poses_in_body
    from armcap.processing._derived import tcp_and_arm_angle

    rng = np.random.default_rng(8)
    joints, _ = _skeletons(rng, 300)
    body = trunk_body_frames(joints, np.full(len(TRUNK_JOINTS), 0.01))
    joints[40:45] = np.nan  # a gap: NaN out, quaternion sign continuous across it
    side = "Right" if arm == "right" else "Left"
    joints[60, int(KinectJoint["Thumb" + side])] = joints[60, int(KinectJoint["HandTip" + side])]
    joints[61, int(KinectJoint["Elbow" + side])] = joints[61, int(KinectJoint["Shoulder" + side])]
    tcp, quat, psi = tcp_and_arm_angle(joints, body, arm=arm, reference=reference)
    ref_tcp, ref_quat = tcp_poses_in_body(joints, body, arm=arm)
    ref_psi = arm_angles_rad(joints, body, arm=arm, reference=reference)
    for got, want in ((tcp, ref_tcp), (quat, ref_quat), (psi, ref_psi)):
        np.testing.assert_array_equal(np.isnan(got), np.isnan(want))
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12, equal_nan=True)
    assert np.all(np.isnan(tcp[40:45])) and np.isnan(psi[61])
    assert np.isfinite(psi).sum() > 250 and np.isfinite(quat[:, 0]).sum() > 250
