"""The body frame as the smoothed pose of the rigid trunk (``body_frame = "trunk_pose"``)."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import TypedDict, cast

import numpy as np
import numpy.typing as npt
import pytest
from armcap.capture import SyntheticSession, open_source, record_session
from armcap.configs import CaptureConfig, ProcessingConfig
from armcap.datasets import DatasetReader, KinectArrays
from armcap.processing import (
    TRUNK_JOINTS,
    OnlineProcessor,
    ProcessedSession,
    process_session,
    trunk_template_m,
)
from armcap.processing._derived import fit_trunk_template
from armcap.processing._trunk_pose import PROCESS_NOISE_CANDIDATES, smooth_trunk_pose
from scipy.spatial.transform import Rotation

FloatArray = npt.NDArray[np.float64]


class _ClockKw(TypedDict):
    """The true calibration and clock offset of a synthetic session, as keywords."""

    leap2kinect: FloatArray
    clock_offset_ns: int


class _TrunkPoseKw(TypedDict):
    block_s: float
    gate_probability: float
    max_gap_s: float
    trunk: tuple[int, ...]


class _ModelKw(TypedDict):
    model: str
    process_noise: float


def _rotation_error_deg(result: ProcessedSession, session: SyntheticSession) -> float:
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
    session_factory: Callable[..., SyntheticSession],
    offset_of: Callable[[SyntheticSession], int],
    metrics_of: Callable[[ProcessedSession, SyntheticSession], dict[str, float]],
    sway: dict[str, float],
) -> None:
    """Measured (20 s, seeds 0-3; the default world, a trunk swaying 6 deg at 0.6 Hz and a
    Kinect 1.2x noisier): rotation error about its mean 0.12-0.30 deg against 0.26-0.53
    for ``"trunk_fit"``, TCP 1.5-2.8 mm against 1.9-5.0 while the Leap sees the hand; the
    arm angle and the TCP's orientation the same or better."""
    s = session_factory(20.0, 0, **sway)
    kw: _ClockKw = {"leap2kinect": s.truth.leap2kinect, "clock_offset_ns": offset_of(s)}
    pose = process_session(s.kinect, s.leap, **kw)
    fit = process_session(s.kinect, s.leap, config=ProcessingConfig(body_frame="trunk_fit"), **kw)
    assert _rotation_error_deg(pose, s) < 0.8 * _rotation_error_deg(fit, s)
    m_pose, m_fit = metrics_of(pose, s), metrics_of(fit, s)
    assert m_pose["tcp_leap_mm"] < 0.9 * m_fit["tcp_leap_mm"], (m_pose, m_fit)
    assert m_pose["psi_deg"] <= m_fit["psi_deg"] + 0.05
    assert m_pose["ori_deg"] <= m_fit["ori_deg"] + 0.05
    np.testing.assert_array_equal(pose.valid_tcp, fit.valid_tcp)
    assert pose.summary.valid_body_fraction == fit.summary.valid_body_fraction


def test_each_pose_coordinate_gets_its_own_process_noise(
    session_factory: Callable[..., SyntheticSession],
    offset_of: Callable[[SyntheticSession], int],
) -> None:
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


#: The pipeline's settings for a 30 Hz Kinect, on (m, 6, 3) arrays of the trunk alone.
_KW: _TrunkPoseKw = {
    "block_s": 0.1,
    "gate_probability": 0.999,
    "max_gap_s": 0.25,
    "trunk": tuple(range(6)),
}


def _trunk_track(
    t_s: FloatArray,
    roll_rad: FloatArray,
    yaw_rad: FloatArray,
    shift_m: FloatArray,
    rng: np.random.Generator,
    sigma_m: float = 0.004,
) -> tuple[FloatArray, FloatArray, FloatArray]:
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
def test_smoothed_pose_follows_a_turning_trunk_and_stops_at_gaps(grid_hz: float) -> None:
    """A trunk that turns 30 deg in 4 s (minimum jerk) and sways in roll: the smoothed
    frame follows it within a fraction of the per-frame fit's error, on the samples' grid
    and on a finer one (the model's interpolant between the 0.1 s blocks); nodes not
    ``valid`` (a 2 s gap) are NaN."""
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
    res = smooth_trunk_pose(grid, t, pts, var, template, valid, **_KW)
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
    rms: Callable[[FloatArray], float] = lambda x: float(np.sqrt(np.mean(x**2)))  # noqa: E731
    # measured: 0.21 deg on both grids against the per-frame fit's 1.09 deg
    assert rms(err_deg) < 0.3 * rms(raw_deg), (rms(err_deg), rms(raw_deg))
    org_mm = 1e3 * np.linalg.norm(b2k[:, :3, 3] - [0.1, 0.2, 2.0], axis=1)
    assert np.sqrt(np.mean(org_mm**2)) < 1.0
    assert res.process_noise.shape == (6,) and np.all(res.process_noise > 0)
    assert set(res.process_noise) <= set(PROCESS_NOISE_CANDIDATES)


def test_too_few_frames_give_no_pose() -> None:
    rng = np.random.default_rng(1)
    t = np.arange(5) / 30
    template, pts, _ = _trunk_track(t, np.zeros(5), np.zeros(5), np.zeros(3), rng)
    res = smooth_trunk_pose(t, t, pts, np.full((5, 6), 1e-5), template, np.ones(5, bool), **_KW)
    assert np.all(np.isnan(res.body2kinect[:, :3])) and np.all(np.isnan(res.process_noise))


def _real_kinect(data_dir: Path, tmp_path: Path, name: str) -> KinectArrays:
    raw = tmp_path / f"{name}.mcap"
    record_session(
        [open_source(data_dir / "kinect-csv" / name, device="kinect")],
        raw,
        config=CaptureConfig(fsync=False),
    )
    with DatasetReader(raw) as reader:
        return reader.read_kinect_arrays()


def _angle_deg(a2k: FloatArray, b2k: FloatArray) -> FloatArray:
    rel = np.einsum("nji,njk->nik", a2k[:, :3, :3], b2k[:, :3, :3])
    angle: FloatArray = np.degrees(Rotation.from_matrix(rel).magnitude())
    return angle


def test_real_recordings_trunk_pose(data_dir: Path, tmp_path: Path) -> None:
    """The real recordings' trunks move more than the synthetic one (process noises of
    roll, pitch and yaw 1-100 against 1e-3, 3e-4 and 3e-8 or less), and "trunk_pose" follows them.
    joints.csv: the subject turns 37 deg, 3 deg per frame near the end; over its last 71
    frames the frame stays within a median 0.53 deg of each frame's own trunk fit, the
    fit of the smoothed trunk 1.52 deg behind it (measured). Ges01_wavehand (a wave, 5
    s): within 0.82 deg and 2.8 mm of the fit of the smoothed trunk everywhere."""
    for name in ("joints.csv", "Ges01_wavehand.csv"):
        kinect = _real_kinect(data_dir, tmp_path, name)
        pose = process_session(kinect)
        fit = process_session(kinect, config=ProcessingConfig(body_frame="trunk_fit"))
        assert pose.summary.valid_body_fraction == 1.0
        q = np.array(pose.summary.body_frame_process_noise)
        assert q.shape == (6,) and q[:3].min() >= 0.1, q
        json.dumps(pose.summary.to_json())  # plain JSON values
        template = trunk_template_m(pose.positions_m)
        assert template is not None
        trunk = kinect.positions_m[:, list(TRUNK_JOINTS)]
        per_frame = fit_trunk_template(trunk, np.ones(len(TRUNK_JOINTS)), template)
        if name == "joints.csv":
            end = slice(300, None)
            lag_pose = np.median(_angle_deg(per_frame[end], pose.body2kinect[end]))
            lag_fit = np.median(_angle_deg(per_frame[end], fit.body2kinect[end]))
            assert lag_pose < 0.5 * lag_fit, (lag_pose, lag_fit)
        else:
            assert _angle_deg(fit.body2kinect, pose.body2kinect).max() < 1.5
            shift_mm = 1e3 * np.linalg.norm(
                fit.body2kinect[:, :3, 3] - pose.body2kinect[:, :3, 3], axis=1
            )
            assert shift_mm.max() < 5.0


def test_online_processor_takes_trunk_pose_as_trunk_fit(
    session_factory: Callable[..., SyntheticSession],
    offset_of: Callable[[SyntheticSession], int],
) -> None:
    s = session_factory(20.0, 0)
    frames = list(s.kinect_source().frames()) + list(s.leap_source().frames())
    frames.sort(key=lambda f: cast(int, f.host_time_ns))  # synthetic frames: all stamped
    kw: _ClockKw = {"leap2kinect": s.truth.leap2kinect, "clock_offset_ns": offset_of(s)}
    out = {}
    for body_frame in ("trunk_pose", "trunk_fit"):
        proc = OnlineProcessor(config=ProcessingConfig(body_frame=body_frame), **kw)
        out[body_frame] = np.array(
            [o.body2kinect for o in (proc.process(f) for f in frames) if o is not None]
        )
    np.testing.assert_array_equal(out["trunk_pose"], out["trunk_fit"])


# -- the compiled kernels against references ----------------------------------------------


def _series(rng: np.random.Generator, m: int = 400) -> tuple[FloatArray, FloatArray, FloatArray]:
    t = np.cumsum(rng.uniform(0.02, 0.05, m))
    z = np.sin(2 * np.pi * 0.3 * t) * 0.01 + rng.normal(0.0, 1e-3, m)
    return t, z, np.full(m, 1e-6)


def test_smooth_series_equals_the_textbook_rts() -> None:
    from armcap.processing import _noise_kernels as kern
    from armcap.processing._kalman import kalman_filter, rts_smooth

    t, z, var = _series(np.random.default_rng(2))
    q = 1e-3
    out, start = np.empty((t.size, 3)), np.empty(t.size, bool)
    kern.smooth_series(t, z, var, q, 1.0, out, start)
    # the reference starts from the kernel's first state: the first sample as a prior
    z3 = np.zeros((t.size, 1, 3))
    z3[:, 0, 0] = z
    z3[0] = np.nan
    x0 = np.zeros((1, 3, 3))
    x0[0, 0, 0] = z[0]
    kw: _ModelKw = {"model": "constant_acceleration", "process_noise": q}
    filtered = kalman_filter(t, z3, var[:, None], x0=x0, p0=np.diag([1e-6, 1.0, 100.0]), **kw)
    ref, _ = rts_smooth(t, filtered, **kw)
    np.testing.assert_allclose(out, ref[:, 0, 0, :], rtol=1e-7, atol=1e-12)
    assert start.tolist() == [True] + [False] * (t.size - 1)
    # a gap longer than max_gap_s starts the filter again: nothing passes across it
    t_gap = t.copy()
    t_gap[200:] += 2.0
    z_gap = z.copy()
    z_gap[200:] += 1.0  # the subject stepped aside
    a, s_a = np.empty_like(out), np.empty_like(start)
    kern.smooth_series(t_gap, z_gap, var, q, 1.0, a, s_a)
    b = np.empty((200, 3))
    kern.smooth_series(t_gap[:200], z_gap[:200], var[:200], q, 1.0, b, s_a[:200].copy())
    np.testing.assert_array_equal(a[:200], b)
    assert s_a[200] and np.abs(a[200:, 0] - z_gap[200:]).max() < 0.01


def test_scalar_log_likelihoods_equal_the_point_kernel_on_a_repeated_coordinate() -> None:
    """A point whose three coordinates are one series scores exactly three times the
    series (its innovation has three times the squared norm, its gate is tripled)."""
    from armcap.processing import _noise_kernels as kern
    from scipy.stats import chi2

    rng = np.random.default_rng(3)
    t, z, var = _series(rng)
    z[[50, 51, 52, 120]] += 0.05  # three gated in a row (a restart) and one alone
    var[300:310] = np.inf  # no samples
    q = np.asarray(PROCESS_NOISE_CANDIDATES[::4])
    gate = float(chi2.ppf(0.999, 1))
    ours = np.empty(q.size)
    kern.scalar_log_likelihoods(t, z, var, np.zeros(t.size, bool), q, gate, 0.25, ours)
    point = np.empty(q.size)
    z3 = np.repeat(z[:, None, None], 3, axis=2)
    kern.robust_log_likelihood(t, z3, var[:, None], q, 3 * gate, 0.25, point)
    np.testing.assert_allclose(point, 3 * ours, rtol=1e-12)
    # restart: a window that starts again scores as the series cut there
    restart = np.zeros(t.size, bool)
    restart[200] = True
    split = np.empty(q.size)
    kern.scalar_log_likelihoods(t, z, var, restart, q, gate, 0.25, split)
    head, tail = np.empty(q.size), np.empty(q.size)
    kern.scalar_log_likelihoods(t[:200], z[:200], var[:200], restart[:200], q, gate, 0.25, head)
    kern.scalar_log_likelihoods(t[200:], z[200:], var[200:], restart[200:], q, gate, 0.25, tail)
    np.testing.assert_allclose(split, head + tail, rtol=1e-12)


def test_block_means_equal_numpy() -> None:
    from armcap.processing import _trunk_pose_kernels as kern

    rng = np.random.default_rng(4)
    m, n_j = 50, 8
    t = np.arange(m) / 30.0 + rng.uniform(-0.005, 0.005, m)  # no frame on a block's edge
    z = rng.normal(size=(m, n_j, 3))
    var = rng.uniform(0.5, 2.0, (m, n_j))
    var[3, 2] = np.inf
    z[4, 5, 1] = np.nan
    gated = np.zeros((m, n_j), bool)
    gated[7, 5] = True
    block = np.floor((t - t[0]) / 0.1).astype(int)
    var[block == 3] = np.inf  # a whole block without samples is left out
    joints = np.array([2, 5, 6], np.int64)
    t_b, z_b, w_b = np.empty(m), np.empty((m, 3, 3)), np.empty((m, 3))
    nb = kern.block_means(t, z, var, gated, joints, 0.1, t_b, z_b, w_b)
    w = 1.0 / var[:, joints]
    w[~np.isfinite(w) | gated[:, joints] | np.isnan(z[:, joints]).any(axis=2)] = 0.0
    got = 0
    for b in np.unique(block):
        rows = (block == b) & (w.sum(axis=1) > 0)
        if not rows.any():
            continue
        wb = w[rows].sum(axis=0)
        zb = np.einsum("kj,kjc->jc", w[rows], np.nan_to_num(z[rows][:, joints])) / wb[:, None]
        np.testing.assert_allclose(t_b[got], t[rows].mean())
        np.testing.assert_allclose(z_b[got], zb)
        np.testing.assert_allclose(w_b[got], wb)
        got += 1
    assert nb == got == np.unique(block).size - 1  # the block without samples left out


def test_pose_coordinates_round_trip_and_rotation_vectors() -> None:
    from armcap.processing import _trunk_pose_kernels as kern

    rng = np.random.default_rng(6)
    rot_ref = Rotation.random(random_state=1).as_matrix()
    o_ref = np.array([0.1, -0.2, 2.0])
    rv = rng.normal(0.0, 0.5, (200, 3))
    rv[0] = 0.0
    rv[1] = [1e-9, 0, 0]  # the small-angle branches
    poses = np.repeat(np.eye(4)[None], 200, axis=0)
    poses[:, :3, :3] = rot_ref @ Rotation.from_rotvec(rv).as_matrix()
    poses[:, :3, 3] = o_ref + rng.normal(0.0, 0.1, (200, 3))
    coords = np.empty((200, 6))
    kern.pose_coordinates(poses, rot_ref, o_ref, coords)
    np.testing.assert_allclose(coords[:, :3], rv, atol=1e-9)
    np.testing.assert_allclose(coords[:, 3:], (poses[:, :3, 3] - o_ref) @ rot_ref, atol=1e-12)
    back = np.full((200, 4, 4), np.nan)
    valid = np.ones(200, bool)
    valid[5] = False
    kern.poses_from_coordinates(np.ascontiguousarray(coords.T), rot_ref, o_ref, valid, back)
    np.testing.assert_allclose(back[valid, :3], poses[valid, :3], atol=1e-9)
    assert np.all(np.isnan(back[5]))


def test_trunk_fit_with_per_frame_weights_equals_the_svd_fit() -> None:
    from armcap.processing._derived import _trunk_fit_svd

    rng = np.random.default_rng(8)
    template, pts, _ = _trunk_track(
        np.arange(40) / 30.0, rng.normal(0, 0.1, 40), rng.normal(0, 0.3, 40), np.zeros(3), rng
    )
    w = rng.uniform(0.1, 10.0, (40, 6))
    pts[3, :4] = np.nan  # two joints: undefined
    got = fit_trunk_template(pts, w, template)
    ref = _trunk_fit_svd(pts, w, template)
    np.testing.assert_allclose(got, ref, atol=1e-12, equal_nan=True)
    assert np.all(np.isnan(got[3, :3])) and np.all(np.isfinite(got[4:]))
    # per-frame weights matter: the same frames with uniform weights differ
    assert not np.allclose(got[4:], fit_trunk_template(pts, np.ones(6), template)[4:])


def test_an_unknown_body_frame_is_a_clear_error() -> None:
    # it used to fall through to the definition's frame without a word
    with pytest.raises(ValueError, match=r"body_frame: expected one of \['trunk_pose'"):
        ProcessingConfig(body_frame="trunk")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="fusion"):
        ProcessingConfig(fusion="average")  # type: ignore[arg-type]


def test_the_process_noise_search_finds_the_exhaustive_maximum() -> None:
    """On series drawn from the model at process noises six decades apart the search (12
    likelihoods) picks what comparing all 29 candidates picks, near the true one."""
    from armcap.processing import _noise_kernels as kern

    rng = np.random.default_rng(9)
    t = np.arange(600) / 10.0
    dt = 0.1
    series, truths = [], (1e-8, 1e-4, 1.0)
    for q_true in truths:
        x = np.zeros(3)
        path = []
        for _ in t:  # the exact discretisation of white jerk
            x = np.array([x[0] + dt * x[1] + dt * dt / 2 * x[2], x[1] + dt * x[2], x[2]])
            cov = q_true * np.array(
                [[dt**5 / 20, dt**4 / 8, dt**3 / 6], [dt**4 / 8, dt**3 / 3, dt**2 / 2],
                 [dt**3 / 6, dt**2 / 2, dt]]
            )  # fmt: skip
            x = x + rng.multivariate_normal(np.zeros(3), cov)
            path.append(x[0])
        series.append(np.array(path) + rng.normal(0.0, 1e-3, t.size))
    z = np.ascontiguousarray(series)
    var = np.full(z.shape, 1e-6)
    restart = np.zeros(t.size, bool)
    q = PROCESS_NOISE_CANDIDATES
    best = np.empty(3, np.int64)
    kern.most_likely(t, z, var, restart, q, 10.83, 0.25, best)
    for c, q_true in enumerate(truths):
        ll = np.empty(q.size)
        kern.scalar_log_likelihoods(t, z[c], var[c], restart, q, 10.83, 0.25, ll)
        assert best[c] == int(np.argmax(ll)), (c, best[c], int(np.argmax(ll)))
        assert abs(np.log10(q[best[c]] / q_true)) <= 1.0 or q_true < 1e-6
