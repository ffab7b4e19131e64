"""The body frame by a weighted rigid fit of the trunk, against the frame of the definition."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt
from armcap.capture import KinectJoint, SyntheticSession
from armcap.configs import KinectSimConfig, ProcessingConfig
from armcap.processing import (
    TRUNK_JOINTS,
    ProcessedSession,
    body2kinect_frames,
    process_session,
    trunk_body_frames,
    trunk_template_m,
)

SIGMA_M = np.array([0.005, 0.006, 0.009, 0.009, 0.0055, 0.006])


def _angles_deg(
    a2k: npt.NDArray[np.float64], b2k: npt.NDArray[np.float64]
) -> npt.NDArray[np.float64]:
    r = np.einsum("nji,njk->nik", a2k[:, :3, :3], b2k[:, :3, :3])
    cos: npt.NDArray[np.float64] = (np.trace(r, axis1=1, axis2=2) - 1.0) / 2.0
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def test_rigid_trunk_gives_the_frame_of_the_definition(
    session_factory: Callable[..., SyntheticSession],
) -> None:
    truth = session_factory(20.0, 0).truth.kinect_truth()["joints_m"]
    fitted = trunk_body_frames(truth, SIGMA_M)
    np.testing.assert_allclose(fitted, body2kinect_frames(truth), atol=1e-9)
    template = trunk_template_m(truth)
    assert template is not None and template.shape == (len(TRUNK_JOINTS), 3)
    np.testing.assert_allclose(template[0], 0.0, atol=1e-12)  # SpineBase is the origin


def test_fit_of_noisy_joints_tilts_less_than_the_definition(
    session_factory: Callable[..., SyntheticSession],
) -> None:
    truth = session_factory(20.0, 0).truth.kinect_truth()["joints_m"]
    rng = np.random.default_rng(3)
    noisy = truth.copy()
    noisy[:, list(TRUNK_JOINTS)] += rng.normal(0.0, 1.0, (truth.shape[0], 6, 3)) * SIGMA_M[:, None]
    true_b2k = body2kinect_frames(truth)
    err_def = _angles_deg(body2kinect_frames(noisy), true_b2k)
    err_fit = _angles_deg(trunk_body_frames(noisy, SIGMA_M), true_b2k)
    rms: Callable[[npt.NDArray[np.float64]], float] = lambda x: float(np.sqrt(np.mean(x**2)))  # noqa: E731
    # measured: definition 2.4 deg, fit 1.7 deg
    assert rms(err_fit) < 0.8 * rms(err_def), (rms(err_fit), rms(err_def))
    org_fit = trunk_body_frames(noisy, SIGMA_M)[:, :3, 3] - true_b2k[:, :3, 3]
    org_def = body2kinect_frames(noisy)[:, :3, 3] - true_b2k[:, :3, 3]
    assert np.sqrt(np.mean(org_fit**2)) < 0.8 * np.sqrt(np.mean(org_def**2))


def test_missing_trunk_joints(session_factory: Callable[..., SyntheticSession]) -> None:
    truth = np.array(session_factory(20.0, 0).truth.kinect_truth()["joints_m"])
    template = trunk_template_m(truth)
    j = truth.copy()
    # frame 5: SpineBase gone, the other five trunk joints still fix the frame
    j[5, KinectJoint.SpineBase] = np.nan
    # frame 6: only two trunk joints left; frame 7: three on one line (the spine)
    j[6, list(TRUNK_JOINTS[2:])] = np.nan
    j[7, [KinectJoint.ShoulderLeft, KinectJoint.ShoulderRight]] = np.nan
    j[7, [KinectJoint.SpineMid, KinectJoint.SpineShoulder, KinectJoint.Neck]] = j[7, 0] + (
        np.array([[0.0, 0.3, 0.0], [0.0, 0.5, 0.0], [0.0, 0.6, 0.0]])
    )
    fitted = trunk_body_frames(j, SIGMA_M, template_m=template)
    np.testing.assert_allclose(fitted[5], body2kinect_frames(truth)[5], atol=1e-9)
    assert np.all(np.isnan(body2kinect_frames(j)[5, :3]))
    assert np.all(np.isnan(fitted[6:8, :3]))
    np.testing.assert_array_equal(fitted[6:8, 3], [[0, 0, 0, 1]] * 2)
    assert np.all(np.isfinite(fitted[8:]))
    # a session that never sees the whole trunk falls back to the definition
    j[:, KinectJoint.Neck] = np.nan
    assert trunk_template_m(j) is None
    np.testing.assert_array_equal(trunk_body_frames(j, SIGMA_M), body2kinect_frames(j))


def test_pipeline_tcp_is_better_with_the_trunk_fit(
    session_factory: Callable[..., SyntheticSession],
    metrics_of: Callable[[ProcessedSession, SyntheticSession], dict[str, float]],
    offset_of: Callable[[SyntheticSession], int],
) -> None:
    s = session_factory(20.0, 1, kinect=KinectSimConfig(noise_hand_m=0.035))
    kw: dict[str, Any] = {"leap2kinect": s.truth.leap2kinect, "clock_offset_ns": offset_of(s)}
    fit = process_session(s.kinect, s.leap, config=ProcessingConfig(body_frame="trunk_fit"), **kw)
    joints = process_session(s.kinect, s.leap, config=ProcessingConfig(body_frame="joints"), **kw)
    m_fit, m_joints = metrics_of(fit, s), metrics_of(joints, s)
    # measured: 2.91 vs 3.05 mm while the Leap sees the hand (seeds 0-3, default and this
    # noisier Kinect: ratios 0.76-0.96; at the former trunk process noise 0.001, 0.77-0.90)
    assert m_fit["tcp_leap_mm"] < 0.97 * m_joints["tcp_leap_mm"], (m_fit, m_joints)
    assert m_fit["psi_deg"] <= m_joints["psi_deg"] + 0.05
    np.testing.assert_array_equal(fit.valid_tcp, joints.valid_tcp)


def test_median_rows_equals_numpy_median_bitwise() -> None:
    from armcap.processing._derived import _median_rows

    rng = np.random.default_rng(7)
    for n in (1, 2, 5, 6, 1001):
        x = rng.normal(size=(n, 6, 3))
        assert np.array_equal(_median_rows(x), np.median(x, axis=0)), n
