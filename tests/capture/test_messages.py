"""Frame records <-> armcap protobuf messages: lossless, through a real MCAP file too."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from armcap.capture import (
    KinectBody,
    KinectFrame,
    LeapFrame,
    LeapHand,
    frame_from_message,
    frame_to_message,
    generate_session,
    kinect_frame_from_message,
    kinect_frame_to_message,
    leap_frame_from_message,
    leap_frame_to_message,
    open_source,
)
from armcap.configs import SyntheticConfig
from armcap.datasets import TOPIC_KINECT_FRAMES, TOPIC_LEAP_FRAMES, DatasetReader, DatasetWriter


def assert_frames_equal(a: KinectFrame | LeapFrame, b: KinectFrame | LeapFrame) -> None:
    assert type(a) is type(b)
    assert a.device_time_ns == b.device_time_ns
    assert a.host_time_ns == b.host_time_ns
    if isinstance(a, KinectFrame):
        assert isinstance(b, KinectFrame)
        assert a.frame_index == b.frame_index
        assert len(a.bodies) == len(b.bodies)
        for x, y in zip(a.bodies, b.bodies, strict=True):
            assert x.body_id == y.body_id
            np.testing.assert_array_equal(x.positions_m, y.positions_m)
            np.testing.assert_array_equal(x.tracking_state, y.tracking_state)
            if x.orientations_wxyz is None:
                assert y.orientations_wxyz is None
            else:
                np.testing.assert_array_equal(x.orientations_wxyz, y.orientations_wxyz)
            assert x.extra_joint_names == y.extra_joint_names
            np.testing.assert_array_equal(x.extra_positions_m, y.extra_positions_m)
    else:
        assert isinstance(b, LeapFrame)
        assert a.frame_id == b.frame_id
        assert len(a.hands) == len(b.hands)
        for hx, hy in zip(a.hands, b.hands, strict=True):
            for name in LeapHand.__slots__:
                vx, vy = getattr(hx, name), getattr(hy, name)
                if isinstance(vx, np.ndarray):
                    np.testing.assert_array_equal(vx, vy)
                elif isinstance(vx, float) and np.isnan(vx):
                    assert np.isnan(vy), name
                else:
                    assert vx == vy, name


def _kinect_frame(rng: np.random.Generator, *, host: int | None) -> KinectFrame:
    state = rng.integers(0, 3, 25).astype(np.uint8)
    orient = rng.normal(size=(25, 4))
    orient[3] = np.nan  # the SDK's "no orientation"
    bodies = (
        KinectBody(
            body_id=72057594037928806,  # real Kinect tracking ids are 64-bit
            positions_m=rng.normal(size=(25, 3)),
            tracking_state=state,
            orientations_wxyz=orient,
            extra_joint_names=("NOSE", "EAR_LEFT"),
            extra_positions_m=rng.normal(size=(2, 3)),
        ),
        KinectBody(body_id=3, positions_m=np.zeros((25, 3)), tracking_state=np.full(25, 2)),
    )
    return KinectFrame(device_time_ns=123456789012, host_time_ns=host, frame_index=7, bodies=bodies)


def _leap_frame(rng: np.random.Generator) -> LeapFrame:
    joints = rng.normal(size=(5, 5, 3))
    joints[:, 0] = np.nan  # v2 plain frames have no carp
    hand = LeapHand(
        hand_id=87,
        side="left",
        confidence=0.69,
        palm_position_m=rng.normal(size=3),
        palm_normal=rng.normal(size=3),
        direction=rng.normal(size=3),
        finger_joints_m=joints,
        finger_tips_m=rng.normal(size=(5, 3)),
    )  # velocity, wrist, elbow, pinch, grab: NaN defaults
    return LeapFrame(device_time_ns=3630530000, host_time_ns=None, frame_id=1234, hands=(hand,))


@pytest.mark.parametrize("host", [None, 0, 1767225600013445423])
def test_kinect_round_trip_keeps_nan_none_and_ids(host: int | None) -> None:
    frame = _kinect_frame(np.random.default_rng(2), host=host)
    back = kinect_frame_from_message(kinect_frame_to_message(frame))
    assert_frames_equal(frame, back)
    assert np.isnan(back.bodies[0].positions_m[frame.bodies[0].tracking_state == 0]).all()


def test_leap_round_trip_keeps_nan_and_missing_host_time() -> None:
    frame = _leap_frame(np.random.default_rng(3))
    msg = leap_frame_to_message(frame)
    assert not msg.HasField("host_time_ns")
    back = leap_frame_from_message(msg)
    assert_frames_equal(frame, back)
    assert np.isnan(back.hands[0].wrist_m).all() and np.isnan(back.hands[0].pinch_strength)


def test_empty_frames_and_dispatch() -> None:
    for frame in (
        KinectFrame(device_time_ns=1, host_time_ns=None, frame_index=0),
        LeapFrame(device_time_ns=2, host_time_ns=5, frame_id=9),
    ):
        topic, msg = frame_to_message(frame)
        assert topic == (
            TOPIC_KINECT_FRAMES if isinstance(frame, KinectFrame) else TOPIC_LEAP_FRAMES
        )
        assert_frames_equal(frame, frame_from_message(topic, msg))
    with pytest.raises(ValueError, match="'/segments' does not hold sensor frames"):
        frame_from_message("/segments", msg)


def test_bad_body_size_is_named() -> None:
    msg = kinect_frame_to_message(_kinect_frame(np.random.default_rng(0), host=None))
    del msg.bodies[1].positions_m[-3:]
    with pytest.raises(ValueError, match=r"frame 7: body 1 \(id 3\): expected 75 positions"):
        kinect_frame_from_message(msg)


def test_synthetic_and_real_frames_survive_a_file(tmp_path: Path) -> None:
    session = generate_session(SyntheticConfig(duration_s=2.0, seed=3))
    frames = list(session.kinect_source().frames()) + list(session.leap_source().frames())
    data = Path(__file__).resolve().parent.parent / "data"
    with open_source(data / "kinect-csv" / "Ges01_wavehand.csv") as src:
        frames += list(src.frames())
    with open_source(data / "leap-playback" / "pinch-57fps.json.lz") as src:
        frames += list(src.frames())
    path = tmp_path / "frames.mcap"
    with DatasetWriter(path, fsync=False) as w:
        for i, frame in enumerate(frames):
            topic, msg = frame_to_message(frame)
            w.write(topic, msg, log_time_ns=i)
    with DatasetReader(path) as reader:
        back = [
            frame_from_message(m.topic, m.message)
            for m in reader.messages([TOPIC_KINECT_FRAMES, TOPIC_LEAP_FRAMES])
        ]
    assert len(back) == len(frames)
    for a, b in zip(frames, back, strict=True):
        assert_frames_equal(a, b)
