"""Dataset segment -> reference motion: exact on known transforms, left arm, errors."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np
import pytest
from armcap.capture import human_arm_base2body
from armcap.configs import IocConfig
from armcap.datasets import (
    TOPIC_SEGMENTS,
    DatasetWriter,
    Segment,
    read_segments,
    session_metadata,
)
from armcap.ioc import (
    ReferenceMotion,
    SegmentReferenceError,
    TcpTarget,
    arm_model_functions,
    prepare_ocp,
    reference_body2base,
    reference_from_segment,
    rotation_from_rpy_deg,
    sample_trajectory,
    write_motion_dataset,
)

if TYPE_CHECKING:
    from armcap.ioc import ArmFunctions, OcpResult

THESIS = {"time": 1.0, "energy": 0.02, "geodesic": 0.97, "hand_acceleration": 0.52}


@pytest.fixture(scope="module")
def human_motion() -> tuple[IocConfig, ArmFunctions, OcpResult]:
    cfg = IocConfig(model="human", n_knots=8, human_reference_orientation=True)
    fns = arm_model_functions(cfg)
    ocp = prepare_ocp(fns, config=cfg)
    q0 = fns.natural_q_rad
    start = TcpTarget.from_joints(fns, q0)
    end = TcpTarget.from_joints(fns, q0 + np.deg2rad([-20.0, 20.0, 10.0, 30.0, 0, 0, 0]))
    result = ocp.solve(start, end, THESIS)
    assert result.converged, result.message
    return cfg, fns, result


def test_body2base_per_model() -> None:
    human, scale = reference_body2base(IocConfig(model="human"))
    np.testing.assert_allclose(human @ human_arm_base2body(), np.eye(4), atol=1e-12)
    assert scale == 1.0
    cfg = IocConfig(model="yumi", yumi_body2base_rpy_deg=(0.0, 0.0, 90.0))
    yumi, scale = reference_body2base(cfg)
    np.testing.assert_allclose(yumi[:3, 3], cfg.yumi_body2base_xyz_m)
    np.testing.assert_allclose(yumi[:3, :3] @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-12)
    assert scale == 0.8
    r = rotation_from_rpy_deg([10.0, -20.0, 30.0])
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)


@pytest.mark.parametrize("model", ["human", "yumi"])
def test_hand_off_is_exact_on_known_transform(
    tmp_path: Path,
    human_motion: tuple[IocConfig, ArmFunctions, OcpResult],
    model: Literal["human", "yumi"],
) -> None:
    """Model motion -> dataset (body frame, kinect frame) -> reference: the same motion."""
    cfg, fns, result = human_motion
    # the same human motion as seen through the other model's body2base (YuMi: rotated, scaled)
    cfg = dataclasses.replace(
        cfg,
        model=model,
        yumi_body2base_rpy_deg=(5.0, -10.0, 20.0),
        yumi_reference_orientation=True,
        human_reference_orientation=True,
    )
    path = write_motion_dataset(tmp_path / "m.mcap", [result, result], fns, cfg, subject="s")
    segments = read_segments(path)
    assert len(segments) == 2
    n_frames = int(np.ceil(result.duration_s * 30.0)) + 1
    cfg = dataclasses.replace(cfg, reference_samples=n_frames)  # the frames, no resampling
    ref = reference_from_segment(path, 1, config=cfg, arm_angle_reference=fns.arm_angle_reference)
    assert ref.name == "m.mcap#1"
    assert ref.duration_s == pytest.approx(result.duration_s, abs=1e-9)
    s = np.linspace(0.0, 1.0, n_frames)
    _, p_model, psi = sample_trajectory(result, fns, s)
    if model == "human":
        # the data's model is the human arm itself: the base frame comes back exactly
        np.testing.assert_allclose(ref.tcp_positions_m, p_model, atol=1e-9)
        np.testing.assert_allclose(ref.arm_angle_rad, psi, atol=1e-9)
        assert ref.end_rotation is not None
        np.testing.assert_allclose(ref.end_rotation, result.tcp_rotations[-1], atol=1e-9)
    else:
        # the human motion, written through the YuMi's body2base, comes back in its base frame
        body2base, scale = reference_body2base(cfg)
        np.testing.assert_allclose(
            ref.tcp_positions_m, p_model, atol=1e-9
        )  # writer and reader use the same map
        assert scale == 0.8 and not np.allclose(body2base[:3, :3], np.eye(3))
    assert ref.start_rotation is not None
    np.testing.assert_allclose(ref.start_rotation @ ref.start_rotation.T, np.eye(3), atol=1e-9)


def test_reference_resampled_matches_truth(
    tmp_path: Path, human_motion: tuple[IocConfig, ArmFunctions, OcpResult]
) -> None:
    cfg, fns, result = human_motion
    path = write_motion_dataset(tmp_path / "m.mcap", [result], fns, cfg, rate_hz=60.0)
    ref = reference_from_segment(path, 0, config=cfg)
    truth = ReferenceMotion.from_result(result, fns, n_samples=cfg.reference_samples)
    assert len(ref.s) == cfg.reference_samples == 50
    np.testing.assert_allclose(ref.tcp_positions_m, truth.tcp_positions_m, atol=2e-4)
    assert np.nanmax(np.abs(ref.arm_angle_rad - truth.arm_angle_rad)) < 2e-3


def test_left_arm_is_mirrored(
    tmp_path: Path, human_motion: tuple[IocConfig, ArmFunctions, OcpResult]
) -> None:
    cfg, fns, result = human_motion
    right = write_motion_dataset(tmp_path / "r.mcap", [result], fns, cfg)
    ref_r = reference_from_segment(right, 0, config=cfg)
    # mirror the body frame: a left-arm session is the right one seen in a mirror
    mirror = np.diag([1.0, -1.0, 1.0, 1.0])
    left = tmp_path / "l.mcap"
    from armcap.capture import matrices_from_quaternions_wxyz, quaternions_wxyz_from_matrices
    from armcap.datasets import TOPIC_FUSED_JOINTS, TOPIC_TCP, DatasetReader

    with DatasetReader(right) as reader:
        msgs = list(reader.messages())
    meta = session_metadata(arm="left")
    b2k = None
    with DatasetWriter(left, metadata=meta, fsync=False) as w:
        for m in msgs:
            msg = m.message
            if m.topic == TOPIC_TCP:
                p = np.array(msg.position_m) * [1.0, -1.0, 1.0]
                r = matrices_from_quaternions_wxyz(np.array([msg.quat_wxyz]))[0]
                q = quaternions_wxyz_from_matrices((mirror[:3, :3] @ r @ mirror[:3, :3])[None])[0]
                msg.position_m[:] = p.tolist()
                msg.quat_wxyz[:] = q.tolist()
            elif m.topic == TOPIC_FUSED_JOINTS:
                if b2k is None:
                    b2k = np.eye(4)
                pos = np.array(msg.positions_m).reshape(-1, 3)
                # kinect -> body is the writer's default; mirror in body coordinates
                from armcap.ioc._motion_dataset import DEFAULT_BODY2KINECT

                body = (pos - DEFAULT_BODY2KINECT[:3, 3]) @ DEFAULT_BODY2KINECT[:3, :3]
                body = body * [1.0, -1.0, 1.0]
                pos = body @ DEFAULT_BODY2KINECT[:3, :3].T + DEFAULT_BODY2KINECT[:3, 3]
                pos[[4, 5, 6, 8, 9, 10]] = pos[[8, 9, 10, 4, 5, 6]]  # left joints <-> right
                msg.positions_m[:] = pos.ravel().tolist()
            elif m.topic == "/session":
                continue
            w.write(m.topic, msg, log_time_ns=m.log_time_ns)
    ref_l = reference_from_segment(left, 0, config=cfg)
    np.testing.assert_allclose(ref_l.tcp_positions_m, ref_r.tcp_positions_m, atol=1e-9)
    np.testing.assert_allclose(ref_l.arm_angle_rad, ref_r.arm_angle_rad, atol=1e-9)
    assert ref_l.end_rotation is not None and ref_r.end_rotation is not None
    np.testing.assert_allclose(ref_l.end_rotation, ref_r.end_rotation, atol=1e-9)


def test_segment_errors(
    tmp_path: Path, human_motion: tuple[IocConfig, ArmFunctions, OcpResult]
) -> None:
    cfg, fns, result = human_motion
    path = write_motion_dataset(tmp_path / "m.mcap", [result], fns, cfg)
    with pytest.raises(
        SegmentReferenceError, match="no segment 7 on '/segments'; it has segments 0..0"
    ):
        reference_from_segment(path, 7, config=cfg)
    unsegmented = tmp_path / "unsegmented.mcap"
    with DatasetWriter(unsegmented, fsync=False):  # a raw session: no /segments
        pass
    with pytest.raises(SegmentReferenceError, match=r"it has none \(run 'armcap process'"):
        reference_from_segment(unsegmented, 0, config=cfg)
    raw = tmp_path / "raw.mcap"
    with DatasetWriter(raw, fsync=False) as w:
        w.write(TOPIC_SEGMENTS, Segment(index=0, start_ns=0, end_ns=10), log_time_ns=0)
    with pytest.raises(SegmentReferenceError, match="segment 0: no topic '/derived/tcp'"):
        reference_from_segment(raw, 0, config=cfg)
    # a segment outside the frames has no valid frame
    outside = tmp_path / "outside.mcap"
    write_motion_dataset(outside, [result], fns, cfg)
    from armcap.datasets import SegmentRecord

    seg = SegmentRecord(0, 10**15, 10**15 + 10**9)
    with pytest.raises(SegmentReferenceError, match=r"outside.mcap#0: 0 valid frames"):
        reference_from_segment(outside, seg, config=cfg)
