"""The body frame as the smoothed pose of the rigid trunk (``body_frame = "trunk_pose"``)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from armcap.capture import open_source, record_session
from armcap.configs import CaptureConfig, ProcessingConfig
from armcap.datasets import DatasetReader
from armcap.processing import TRUNK_JOINTS, OnlineProcessor, process_session, trunk_template_m
from armcap.processing._derived import fit_trunk_template
from armcap.processing._trunk_pose import PROCESS_NOISE_CANDIDATES, smooth_trunk_pose
from scipy.spatial.transform import Rotation


def _rotation_error_deg(result, session) -> float:
    """RMS (3-D) of the body frame's rotation error about its mean, degrees."""
    truth = session.truth
    true_b2k = (
        np.linalg.inv(truth.kinect2world)[None]
        @ truth.motion.evaluate(truth.kinect_t_s)["body2world"]
    )
    est = result.body2kinect
    ok = np.all(np.isfinite(est), axis=(1, 2))
    rel = np.einsum("nji,njk->nik", true_b2k[ok, :3, :3], est[ok, :3, :3])
    deg = np.degrees(Rotation.from_matrix(rel).as_rotvec())
    return float(np.sqrt(np.mean(np.sum((deg - deg.mean(axis=0)) ** 2, axis=1))))


@pytest.mark.parametrize("sway", [{}, {"sway_deg": 6.0, "sway_hz": 0.6}], ids=["still", "sway"])
def test_trunk_pose_beats_the_fit_of_the_smoothed_trunk(
    session_factory, offset_of, metrics_of, sway
):
    """Measured (20 s, seeds 0-3; the default world, a trunk swaying 6 deg at 0.6 Hz and a
    Kinect 1.2x noisier): rotation error about its mean 0.12-0.29 deg against 0.26-0.53
    for ``"trunk_fit"``, TCP 1.5-2.9 mm against 1.9-5.0 while the Leap sees the hand; the
    arm angle and the TCP's orientation the same or better."""
    s = session_factory(20.0, 0, **sway)
    kw = {"leap2kinect": s.truth.leap2kinect, "clock_offset_ns": offset_of(s)}
    pose = process_session(s.kinect, s.leap, **kw)
    fit = process_session(s.kinect, s.leap, config=ProcessingConfig(body_frame="trunk_fit"), **kw)
    assert _rotation_error_deg(pose, s) < 0.8 * _rotation_error_deg(fit, s)
    m_pose, m_fit = metrics_of(pose, s), metrics_of(fit, s)
    assert m_pose["tcp_leap_mm"] < 0.9 * m_fit["tcp_leap_mm"], (m_pose, m_fit)
    assert m_pose["psi_deg"] <= m_fit["psi_deg"] + 0.05
    assert m_pose["ori_deg"] <= m_fit["ori_deg"] + 0.05
    np.testing.assert_array_equal(pose.valid_tcp, fit.valid_tcp)
    assert pose.summary.valid_body_fraction == fit.summary.valid_body_fraction


def test_each_pose_coordinate_gets_its_own_process_noise(session_factory, offset_of):
    """The synthetic trunk rolls and pitches about SpineBase and never turns or shifts:
    the most likely process noises say so, and a faster sway raises roll and pitch."""
    noises = []
    for sway in ({}, {"sway_deg": 6.0, "sway_hz": 0.6}):
        s = session_factory(20.0, 0, **sway)
        r = process_session(
            s.kinect, s.leap, leap2kinect=s.truth.leap2kinect, clock_offset_ns=offset_of(s)
        )
        q = np.array(r.summary.body_frame_process_noise)
        assert q.shape == (6,)
        noises.append(q)
        # roll and pitch follow the sway; yaw and the shifts (rad²/s⁵, m²/s⁵) stay still
        assert q[:2].min() > 1e3 * q[2:].max(), q
    still, swaying = noises
    assert np.all(swaying[:2] > 100 * still[:2]), (still, swaying)
    assert r.summary.to_json()["body_frame_process_noise"] == pytest.approx(list(swaying))


def _trunk_track(t_s, roll_rad, yaw_rad, shift_m, rng, sigma_m=0.004):
    """Samples (n, 6, 3) of a rigid trunk template turned by roll about x and yaw about z
    (body axes) and shifted, with white noise; and the true poses (n, 4, 4)."""
    template = np.array(
        [[0, 0, 0], [0, 0, 0.26], [0, 0.18, 0.45], [0, -0.18, 0.45], [0, 0, 0.47], [0, 0, 0.55]],
        float,
    )
    rot = Rotation.from_euler("zx", np.column_stack([yaw_rad, roll_rad])).as_matrix()
    poses = np.repeat(np.eye(4)[None], t_s.size, axis=0)
    poses[:, :3, :3] = rot
    poses[:, :3, 3] = np.array([0.1, 0.2, 2.0]) + shift_m
    pts = np.einsum("nij,kj->nki", rot, template) + poses[:, None, :3, 3]
    return template, pts + rng.normal(0.0, sigma_m, pts.shape), poses


@pytest.mark.parametrize("grid_hz", [30.0, 120.0])
def test_smoothed_pose_follows_a_turning_trunk_and_stops_at_gaps(grid_hz):
    """A trunk that turns 30 deg in 4 s (minimum jerk) and sways in roll: the smoothed
    frame follows it within a fraction of the per-frame fit's error, on the samples' grid
    and on a finer one (where the smallest process noises are left out: the banded solve
    conditions them badly); nodes not ``valid`` (a 2 s gap) are NaN."""
    rng = np.random.default_rng(5)
    t = np.arange(0.0, 20.0, 1 / 30)
    s = np.clip((t - 8.0) / 4.0, 0.0, 1.0)
    yaw = np.radians(30.0) * s**3 * (10 - 15 * s + 6 * s**2)
    roll = np.radians(1.5) * np.sin(2 * np.pi * 0.2 * t)
    template, pts, _ = _trunk_track(t, roll, yaw, np.zeros(3), rng)
    gap = (t > 3.0) & (t < 5.0)
    pts[gap] = np.nan
    var = np.where(gap[:, None], np.inf, 0.004**2 * np.ones((t.size, 6)))
    grid = np.arange(0.0, t[-1], 1 / grid_hz)
    valid = ~((grid > 3.0 + 0.25) & (grid < 5.0 - 0.25))
    res = smooth_trunk_pose(
        grid, t, pts, var, template, valid, gate_probability=0.999, max_gap_s=0.25
    )
    assert np.all(np.isnan(res.body2kinect[~valid, :3]))
    np.testing.assert_array_equal(res.body2kinect[:, 3], [[0, 0, 0, 1]] * grid.size)
    b2k = res.body2kinect[valid]
    true_yaw = np.interp(grid[valid], t, yaw)
    true_roll = np.interp(grid[valid], t, roll)
    true_rot = Rotation.from_euler("zx", np.column_stack([true_yaw, true_roll]))
    err_deg = np.degrees((true_rot.inv() * Rotation.from_matrix(b2k[:, :3, :3])).magnitude())
    per_frame = fit_trunk_template(pts, 1.0 / var, template)
    seen = ~gap
    raw_deg = np.degrees(
        (
            Rotation.from_euler("zx", np.column_stack([yaw, roll]))[seen].inv()
            * Rotation.from_matrix(per_frame[seen, :3, :3])
        ).magnitude()
    )
    rms = lambda x: float(np.sqrt(np.mean(x**2)))  # noqa: E731
    # measured: 0.21 and 0.22 deg against the per-frame fit's 1.10 deg
    assert rms(err_deg) < 0.3 * rms(raw_deg), (rms(err_deg), rms(raw_deg))
    org_mm = 1e3 * np.linalg.norm(b2k[:, :3, 3] - [0.1, 0.2, 2.0], axis=1)
    assert np.sqrt(np.mean(org_mm**2)) < 1.0
    assert res.process_noise.shape == (6,) and np.all(res.process_noise > 0)
    assert set(res.process_noise) <= set(PROCESS_NOISE_CANDIDATES) | {res.process_noise.min()}


def test_too_few_frames_give_no_pose():
    rng = np.random.default_rng(1)
    t = np.arange(5) / 30
    template, pts, _ = _trunk_track(t, np.zeros(5), np.zeros(5), np.zeros(3), rng)
    res = smooth_trunk_pose(
        t, t, pts, np.full((5, 6), 1e-5), template, np.ones(5, bool),
        gate_probability=0.999, max_gap_s=0.25,
    )  # fmt: skip
    assert np.all(np.isnan(res.body2kinect[:, :3])) and np.all(np.isnan(res.process_noise))


def test_real_recording_trunk_pose(data_dir, tmp_path):
    """Ges01_wavehand (a subject waving, 5 s): every frame gets a body frame, within a
    fraction of a degree of the fit of the smoothed trunk (measured median 0.22 deg, at
    most 1.1; origins 1.2 mm, at most 7.9), and the yaw, which turns with the wave (72 %
    of its power at 0.5-1.5 Hz), gets a larger process noise than roll and pitch."""
    raw = tmp_path / "real.mcap"
    record_session(
        [open_source(data_dir / "kinect-csv" / "Ges01_wavehand.csv", device="kinect")],
        raw,
        config=CaptureConfig(fsync=False),
    )
    with DatasetReader(raw) as reader:
        kinect = reader.read_kinect_arrays()
    pose = process_session(kinect)
    fit = process_session(kinect, config=ProcessingConfig(body_frame="trunk_fit"))
    assert pose.summary.valid_body_fraction == 1.0
    q = np.array(pose.summary.body_frame_process_noise)
    assert q[2] > q[:2].max()
    rel = np.einsum("nji,njk->nik", fit.body2kinect[:, :3, :3], pose.body2kinect[:, :3, :3])
    deg = np.degrees(Rotation.from_matrix(rel).magnitude())
    assert np.median(deg) < 0.5 and deg.max() < 2.0
    shift_mm = 1e3 * np.linalg.norm(fit.body2kinect[:, :3, 3] - pose.body2kinect[:, :3, 3], axis=1)
    assert np.median(shift_mm) < 3.0
    json.dumps(pose.summary.to_json())  # plain JSON values
    # the template is the smoothed trunk's, as for "trunk_fit"
    assert trunk_template_m(pose.positions_m).shape == (len(TRUNK_JOINTS), 3)


def test_online_processor_takes_trunk_pose_as_trunk_fit(session_factory, offset_of):
    s = session_factory(20.0, 0)
    frames = list(s.kinect_source().frames()) + list(s.leap_source().frames())
    frames.sort(key=lambda f: f.host_time_ns)
    kw = {"leap2kinect": s.truth.leap2kinect, "clock_offset_ns": offset_of(s)}
    out = {}
    for body_frame in ("trunk_pose", "trunk_fit"):
        proc = OnlineProcessor(config=ProcessingConfig(body_frame=body_frame), **kw)
        out[body_frame] = np.array(
            [o.body2kinect for o in (proc.process(f) for f in frames) if o is not None]
        )
    np.testing.assert_array_equal(out["trunk_pose"], out["trunk_fit"])
