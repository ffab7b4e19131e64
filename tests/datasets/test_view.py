"""Rerun view of sessions and datasets: .rrd files read back (entities, timelines, rows, values)."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pytest
from armcap.capture import (
    KINECT_BONES,
    KINECT_JOINT_NAMES,
    KinectFrame,
    LeapFrame,
    frame_to_message,
    generate_session,
)
from armcap.configs import SyntheticConfig, ViewConfig
from armcap.datasets import (
    TOPIC_ARM_ANGLE,
    TOPIC_BODY_FRAME,
    TOPIC_CALIBRATION,
    TOPIC_FUSED_JOINTS,
    TOPIC_SEGMENTS,
    TOPIC_TCP,
    ArmAngle,
    BodyFrame,
    Calibration,
    DatasetError,
    DatasetWriter,
    FusedJoints,
    Segment,
    Tcp,
    ViewError,
    read_session_view,
    save_view,
    session_metadata,
)
from armcap.datasets._view_style import (
    KINECT_BONE_NAMES,
    LEAP_HAND_CONNECTIONS,
    LEAP_HAND_KEYPOINTS,
    STATE_COLORS,
    bone_index_pairs,
    confidence_colors,
    fused_colors,
)
from armcap.datasets._view_style import KINECT_JOINT_NAMES as VIEW_JOINT_NAMES
from rerun.chunk import RrdReader

# -- fixtures ----------------------------------------------------------------------------


def _host_ns(frame: KinectFrame | LeapFrame) -> int:
    """A synthetic frame's host time (always set)."""
    assert frame.host_time_ns is not None
    return frame.host_time_ns


def _write_session(
    path: Path, *, processed: bool, seed: int = 3, duration_s: float = 6.0
) -> dict[str, Any]:
    """A synthetic session; ``processed`` adds fused/derived topics equal to the truth."""
    session = generate_session(SyntheticConfig(duration_s=duration_s, seed=seed))
    truth = session.truth
    kinect_frames = list(session.kinect_source().frames())
    leap_frames = list(session.leap_source().frames())
    kt = truth.kinect_truth()
    host_ns = np.array([f.host_time_ns for f in kinect_frames], dtype=np.int64)
    body2kinect = np.linalg.inv(truth.kinect2world) @ kt["body2world"]
    out: dict[str, Any] = {
        "path": path,
        "kinect_frames": kinect_frames,
        "leap_frames": leap_frames,
        "host_ns": host_ns,
        "leap2kinect": truth.leap2kinect,
        "body2kinect": body2kinect,
        "tcp2body": kt["tcp2body"],
        "arm_angle_rad": kt["arm_angle_rad"],
        "joints_m": kt["joints_m"],
        "segments_ns": truth.host_ns_from_true_s(truth.segments_s),
    }
    meta = session_metadata(subject="synthetic", arm="right", joint_names=KINECT_JOINT_NAMES)
    with DatasetWriter(path, metadata=meta, fsync=False) as w:
        frames: list[KinectFrame | LeapFrame] = [*kinect_frames, *leap_frames]
        for frame in sorted(frames, key=_host_ns):
            topic, msg = frame_to_message(frame)
            w.write(topic, msg, log_time_ns=_host_ns(frame))
        if not processed:
            return out
        l2k = truth.leap2kinect
        w.write(TOPIC_CALIBRATION, Calibration(leap2kinect=l2k.ravel().tolist()), log_time_ns=0)
        for i, t in enumerate(host_ns.tolist()):
            t = int(t)
            conf = np.full(25, 0.9)
            conf[10] = 0.2 if i % 2 else 0.8  # WristRight alternates
            w.write(
                TOPIC_FUSED_JOINTS,
                FusedJoints(
                    time_ns=t,
                    positions_m=kt["joints_m"][i].ravel().tolist(),
                    confidence=conf.tolist(),
                    flags=bytes(25),
                    frame="kinect",
                ),
                log_time_ns=t,
            )
            valid = i % 10 != 5  # some invalid frames
            w.write(
                TOPIC_BODY_FRAME,
                BodyFrame(
                    time_ns=t,
                    body2frame=body2kinect[i].ravel().tolist(),
                    valid=valid,
                    frame="kinect",
                ),
                log_time_ns=t,
            )
            w.write(
                TOPIC_TCP,
                Tcp(
                    time_ns=t,
                    position_m=kt["tcp2body"][i, :3, 3].tolist(),
                    quat_wxyz=kt["tcp_quat_wxyz"][i].tolist(),
                    valid=valid,
                ),
                log_time_ns=t,
            )
            w.write(
                TOPIC_ARM_ANGLE,
                ArmAngle(
                    time_ns=t,
                    arm_angle_rad=float(kt["arm_angle_rad"][i]),
                    valid=True,
                    reference="human",
                ),
                log_time_ns=t,
            )
        for k, (s, e) in enumerate(out["segments_ns"].tolist()):
            # the first with its boundaries' standard errors, the others without
            sigmas = {"start_sigma_s": 0.012, "end_sigma_s": 0.034} if k == 0 else {}
            w.write(
                TOPIC_SEGMENTS,
                Segment(
                    index=k, start_ns=int(s), end_ns=int(e), label="", peak_speed_m_s=0.5, **sigmas
                ),
                log_time_ns=int(s),
            )
    return out


@pytest.fixture(scope="module")
def raw(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    return _write_session(tmp_path_factory.mktemp("raw") / "raw.mcap", processed=False)


@pytest.fixture(scope="module")
def processed(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    return _write_session(tmp_path_factory.mktemp("proc") / "dataset.mcap", processed=True)


class Rrd:
    """An .rrd read back: rows and columns per entity, static and temporal apart."""

    def __init__(self, path: Path) -> None:
        reader = RrdReader(path)
        self.n_recordings = len(reader.recordings())
        self.n_blueprints = len(reader.blueprints())
        self.static: dict[str, dict[str, list[Any]]] = defaultdict(dict)
        self.temporal: dict[str, dict[str, list[Any]]] = defaultdict(lambda: defaultdict(list))
        self.timelines: dict[str, set[str]] = defaultdict(set)
        for chunk in reader.stream():
            batch = chunk.to_record_batch()
            entity = chunk.entity_path.lstrip("/")
            for name in batch.schema.names:
                if name == "rerun.controls.RowId":
                    continue
                column = batch.column(batch.schema.names.index(name))
                if pa.types.is_timestamp(column.type) or pa.types.is_duration(column.type):
                    column = column.cast(pa.int64())  # int ns
                values = column.to_pylist()
                if chunk.is_static:
                    self.static[entity][name] = values
                else:
                    self.temporal[entity][name].extend(values)
            if not chunk.is_static:
                self.timelines[entity].update(chunk.timeline_names)

    def rows(self, entity: str) -> int:
        cols = self.temporal.get(entity, {})
        index = "time" if "time" in cols else next(iter(cols), None)
        return 0 if index is None else len(cols[index])

    def entities(self) -> set[str]:
        return set(self.static) | set(self.temporal)


@pytest.fixture(scope="module")
def raw_rrd(raw: dict[str, Any], tmp_path_factory: pytest.TempPathFactory) -> Rrd:
    out, _ = save_view([raw["path"]], tmp_path_factory.mktemp("rrd") / "raw.rrd")
    return Rrd(out)


@pytest.fixture(scope="module")
def processed_rrd(processed: dict[str, Any], tmp_path_factory: pytest.TempPathFactory) -> Rrd:
    out, _ = save_view([processed["path"]], tmp_path_factory.mktemp("rrd") / "dataset.rrd")
    return Rrd(out)


# -- vocabulary --------------------------------------------------------------------------


def test_view_vocabulary_matches_capture() -> None:
    assert VIEW_JOINT_NAMES == KINECT_JOINT_NAMES
    assert KINECT_BONE_NAMES == KINECT_BONES
    pairs = bone_index_pairs(VIEW_JOINT_NAMES)
    assert len(pairs) == 24
    # a tree: 24 bones over 25 joints, every joint reached
    assert {j for p in pairs for j in p} == set(range(25))
    assert len(LEAP_HAND_KEYPOINTS) == 28
    assert all(0 <= a < 28 and 0 <= b < 28 and a != b for a, b in LEAP_HAND_CONNECTIONS)


def test_confidence_colors_go_from_red_to_green() -> None:
    c = confidence_colors(np.linspace(0, 1, 11)).astype(int)
    assert c.shape == (11, 4) and np.all(c[:, 3] == 255)
    assert np.all(np.diff(c[:, 0][5:]) <= 0) and np.all(np.diff(c[:, 1][:6]) >= 0)
    assert c[0, 0] > c[0, 1] and c[-1, 1] > c[-1, 0]
    assert np.array_equal(confidence_colors([np.nan]), confidence_colors([0.0]))


# -- raw sessions ------------------------------------------------------------------------


def test_raw_session_has_skeleton_hand_and_series(raw: dict[str, Any], raw_rrd: Rrd) -> None:
    n_k, n_l = len(raw["kinect_frames"]), len(raw["leap_frames"])
    assert raw_rrd.n_recordings == 1 and raw_rrd.n_blueprints == 1
    assert raw_rrd.rows("world/kinect/skeleton") == n_k
    assert raw_rrd.rows("world/kinect/leap/hand") == n_l
    assert raw_rrd.rows("series/kinect/tracked_joints") == n_k
    assert raw_rrd.rows("series/leap/confidence") == n_l
    for entity in ("world/kinect/skeleton", "world/kinect/leap/hand", "series/leap/confidence"):
        assert raw_rrd.timelines[entity] == {"time", "session_time"}
    # nothing processed in a raw session
    assert not any(
        e.startswith(("world/kinect/fused", "world/kinect/body", "segments"))
        for e in raw_rrd.entities()
    )
    # no calibration: a warning, and the Leap frame not moved
    assert "Transform3D:translation" not in raw_rrd.static["world/kinect/leap"]
    warning = raw_rrd.temporal["events"]
    assert "no calibration" in warning["TextLog:text"][0][0]
    assert warning["session_time"] == [0] and warning["TextLog:level"][0] == ["WARN"]


def test_kinect_joints_drop_not_tracked_and_are_coloured_by_state(
    raw: dict[str, Any], raw_rrd: Rrd
) -> None:
    cols = raw_rrd.temporal["world/kinect/skeleton"]
    times = np.array(cols["time"], dtype=np.int64)
    order = np.argsort(times, kind="stable")
    frames = raw["kinect_frames"]
    assert np.array_equal(np.sort(times), np.array([f.host_time_ns for f in frames]))
    n_missing = 0
    for row, i in enumerate(order):
        body = frames[row].bodies[0]
        drawn = np.isfinite(body.positions_m).all(axis=1)
        n_missing += int((~drawn).sum())
        assert cols["Points3D:keypoint_ids"][i] == np.flatnonzero(drawn).tolist()
        np.testing.assert_allclose(
            cols["Points3D:positions"][i], body.positions_m[drawn], atol=1e-6
        )
        colors = np.array(cols["Points3D:colors"][i], dtype=np.uint32)
        expected = STATE_COLORS[body.tracking_state[drawn]].astype(np.uint32)
        packed = (
            (expected[:, 0] << 24) | (expected[:, 1] << 16) | (expected[:, 2] << 8) | expected[:, 3]
        )
        assert colors.tolist() == packed.tolist()
    assert n_missing > 0  # the synthetic session has NotTracked joints


def test_session_time_starts_at_zero(raw_rrd: Rrd) -> None:
    durations = np.array(
        raw_rrd.temporal["world/kinect/skeleton"]["session_time"], dtype="timedelta64[ns]"
    )
    assert durations.min() >= np.timedelta64(0, "ns")
    assert durations.max() > np.timedelta64(5, "s")


def test_skeleton_connections_are_the_kinect_bones(raw_rrd: Rrd) -> None:
    context = raw_rrd.static["world/kinect/skeleton"]["AnnotationContext:context"][0][0]
    description = context[0]["class_description"]
    pairs = {(c["keypoint0"], c["keypoint1"]) for c in description["keypoint_connections"]}
    assert pairs == set(bone_index_pairs(KINECT_JOINT_NAMES))
    labels = [k["label"] for k in description["keypoint_annotations"]]
    assert labels == list(KINECT_JOINT_NAMES)
    hand = raw_rrd.static["world/kinect/leap/hand"]["AnnotationContext:context"][0][0][0]
    assert len(hand["class_description"]["keypoint_connections"]) == len(LEAP_HAND_CONNECTIONS)


# -- processed datasets ------------------------------------------------------------------


def test_processed_dataset_logs_every_entity_type(
    processed: dict[str, Any], processed_rrd: Rrd
) -> None:
    n = len(processed["kinect_frames"])
    n_valid = sum(1 for i in range(n) if i % 10 != 5)
    assert processed_rrd.rows("world/kinect/fused") == n
    assert processed_rrd.rows("world/kinect/body") == n_valid
    assert processed_rrd.rows("world/kinect/body/tcp") == n_valid
    assert processed_rrd.rows("world/kinect/body/tcp_trail") == n_valid
    assert processed_rrd.rows("series/arm_angle") == n
    assert processed_rrd.rows("series/tcp_speed") == n_valid
    for joint in ViewConfig().arm_series_joints:
        assert processed_rrd.rows(f"series/fusion_weights/{joint}") == n
    n_seg = processed["segments_ns"].shape[0]
    assert n_seg > 0
    assert processed_rrd.rows("segments") == 2 * n_seg
    assert processed_rrd.rows("events") == 2 * n_seg
    for entity in ("world/kinect/body", "world/kinect/body/tcp"):
        assert "TransformAxes3D:axis_length" in processed_rrd.static[entity]


def test_leap_frame_is_placed_by_the_calibration(
    processed: dict[str, Any], processed_rrd: Rrd
) -> None:
    static = processed_rrd.static["world/kinect/leap"]
    np.testing.assert_allclose(
        static["Transform3D:translation"][0][0], processed["leap2kinect"][:3, 3], rtol=0, atol=1e-6
    )
    mat = np.array(static["Transform3D:mat3x3"][0][0]).reshape(3, 3, order="F")  # column-major
    np.testing.assert_allclose(mat, processed["leap2kinect"][:3, :3], rtol=0, atol=1e-6)
    texts = [t[0] for t in processed_rrd.temporal["events"]["TextLog:text"]]
    assert not any("no calibration" in t for t in texts)


def test_body_frame_and_tcp_poses_are_the_truth(
    processed: dict[str, Any], processed_rrd: Rrd
) -> None:
    body = processed_rrd.temporal["world/kinect/body"]
    order = np.argsort(np.array(body["time"], dtype=np.int64))
    valid = [i for i in range(len(processed["kinect_frames"])) if i % 10 != 5]
    truth = processed["body2kinect"][valid]
    got_t = np.array(body["Transform3D:translation"])[order, 0]
    np.testing.assert_allclose(got_t, truth[:, :3, 3], rtol=0, atol=1e-6)
    mats = np.array(body["Transform3D:mat3x3"])[order, 0].reshape(-1, 3, 3).transpose(0, 2, 1)
    np.testing.assert_allclose(mats, truth[:, :3, :3], rtol=0, atol=1e-6)
    # rotations are proper: R^T R = I, det R = +1
    np.testing.assert_allclose(
        mats @ mats.transpose(0, 2, 1), np.broadcast_to(np.eye(3), mats.shape), rtol=0, atol=1e-6
    )
    np.testing.assert_allclose(np.linalg.det(mats), 1.0, rtol=0, atol=1e-6)
    tcp = processed_rrd.temporal["world/kinect/body/tcp"]
    order = np.argsort(np.array(tcp["time"], dtype=np.int64))
    np.testing.assert_allclose(
        np.array(tcp["Transform3D:translation"])[order, 0],
        processed["tcp2body"][valid, :3, 3],
        rtol=0,
        atol=1e-6,
    )
    quat_xyzw = np.array(tcp["Transform3D:quaternion"])[order, 0]
    np.testing.assert_allclose(np.linalg.norm(quat_xyzw, axis=1), 1.0, rtol=0, atol=1e-6)


def test_tcp_trail_fades_and_ends_at_the_tcp(processed: dict[str, Any], processed_rrd: Rrd) -> None:
    trail = processed_rrd.temporal["world/kinect/body/tcp_trail"]
    order = np.argsort(np.array(trail["time"], dtype=np.int64))
    valid = [i for i in range(len(processed["kinect_frames"])) if i % 10 != 5]
    tcp = processed["tcp2body"][valid, :3, 3]
    steps = ViewConfig().trail_fade_steps
    for row in (len(order) // 2, len(order) - 1):
        strips = trail["LineStrips3D:strips"][order[row]]
        colors = np.array(trail["LineStrips3D:colors"][order[row]], dtype=np.uint32)
        assert len(strips) == steps
        np.testing.assert_allclose(strips[-1][-1], tcp[row], atol=1e-6)
        alpha = colors & 0xFF
        assert np.all(np.diff(alpha.astype(int)) > 0)  # older pieces are fainter
        for a, b in zip(strips[:-1], strips[1:], strict=True):  # pieces join
            np.testing.assert_allclose(a[-1], b[0])
        # the trail covers at most tcp_trail_s of the path (30 Hz Kinect)
        assert sum(len(s) for s in strips) - (steps - 1) <= ViewConfig().tcp_trail_s * 32 + 1


def test_arm_angle_series_is_the_truth(processed: dict[str, Any], processed_rrd: Rrd) -> None:
    series = processed_rrd.temporal["series/arm_angle"]
    order = np.argsort(np.array(series["time"], dtype=np.int64))
    got = np.array([v[0] for v in series["Scalars:scalars"]])[order]
    np.testing.assert_allclose(got, processed["arm_angle_rad"], rtol=0, atol=1e-6)
    names = processed_rrd.static["series/arm_angle"]["SeriesLines:names"][0]
    assert "arm angle" in names[0]


def test_segments_are_events_on_the_timeline(processed: dict[str, Any], processed_rrd: Rrd) -> None:
    seg = processed_rrd.temporal["segments"]
    times = np.array(seg["time"], dtype=np.int64)
    order = np.argsort(times, kind="stable")
    states = [seg["StateChange:state"][i][0] for i in order]
    expected_t = np.sort(processed["segments_ns"].ravel())
    assert np.array_equal(times[order], expected_t)
    assert states[0::2] == [f"segment {k}" for k in range(len(states) // 2)]
    assert set(states[1::2]) == {"rest"}
    texts = [processed_rrd.temporal["events"]["TextLog:text"][i][0] for i in order]
    assert texts[0].startswith("segment 0 starts ±12 ms (") and "peak 0.50 m/s" in texts[0]
    assert texts[1] == "segment 0 ends ±34 ms"
    assert texts[2].startswith("segment 1 starts (") and texts[3] == "segment 1 ends"


def test_fusion_weights_follow_the_fused_confidence(processed_rrd: Rrd) -> None:
    series = processed_rrd.temporal["series/fusion_weights/WristRight"]
    values = sorted({round(v[0], 6) for v in series["Scalars:scalars"]})
    assert values == [0.2, 0.8]
    fused = processed_rrd.temporal["world/kinect/fused"]
    assert all(len(p) == 25 for p in fused["Points3D:positions"])
    # fused joints are blue (told apart from the Kinect's green), by confidence
    r, g, b, a = fused_colors([0.9])[0].astype(np.uint32)
    packed = int((r << 24) | (g << 16) | (b << 8) | a)
    assert fused["Points3D:colors"][0][0] == packed and b > g > 0 and b > r


def test_blueprint_is_stored_for_the_dataset(processed_rrd: Rrd) -> None:
    assert processed_rrd.n_blueprints == 1


# -- absent topics and errors ------------------------------------------------------------


def test_kinect_only_file_shows_no_leap(tmp_path: Path) -> None:
    session = generate_session(SyntheticConfig(duration_s=2.0, seed=1))
    path = tmp_path / "kinect_only.mcap"
    with DatasetWriter(path, fsync=False) as w:
        for frame in session.kinect_source().frames():
            topic, msg = frame_to_message(frame)
            w.write(topic, msg, log_time_ns=_host_ns(frame))
    out, contents = save_view([path], tmp_path / "k.rrd")
    rrd = Rrd(out)
    assert rrd.rows("world/kinect/skeleton") == len(session.kinect)
    assert not any(e.startswith("world/kinect/leap") for e in rrd.entities())
    assert contents.series == ["series/kinect/tracked_joints", "series/kinect/inferred_joints"]


def test_file_without_viewable_topics_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "segments_only.mcap"
    with DatasetWriter(path, fsync=False) as w:
        w.write(TOPIC_SEGMENTS, Segment(index=0, start_ns=0, end_ns=10), log_time_ns=0)
    with pytest.raises(DatasetError, match=r"segments_only\.mcap: nothing to view"):
        read_session_view(path)


def test_two_sessions_in_one_view_are_refused(raw: dict[str, Any], tmp_path: Path) -> None:
    with pytest.raises(ViewError, match="one session per view"):
        save_view([raw["path"], raw["path"]], tmp_path / "two.rrd")


def test_leap2kinect_from_the_caller_places_the_leap(raw: dict[str, Any], tmp_path: Path) -> None:
    out, _ = save_view([raw["path"]], tmp_path / "c.rrd", leap2kinect=raw["leap2kinect"])
    rrd = Rrd(out)
    np.testing.assert_allclose(
        rrd.static["world/kinect/leap"]["Transform3D:translation"][0][0], raw["leap2kinect"][:3, 3]
    )
    # the hand, carried through leap2kinect, lands near the Kinect's right hand
    view = read_session_view(raw["path"], leap2kinect=raw["leap2kinect"])
    assert view.leap is not None and view.kinect is not None
    both = view.leap.present.nonzero()[0]
    i = both[len(both) // 2]
    palm_kinect = (
        raw["leap2kinect"][:3, :3] @ view.leap.palm_position_m[i] + raw["leap2kinect"][:3, 3]
    )
    k = np.searchsorted(view.kinect.times_ns, view.leap.times_ns[i])
    hand_kinect = view.kinect.positions_m[min(k, len(view.kinect.times_ns) - 1), 11]  # HandRight
    assert np.linalg.norm(palm_kinect - hand_kinect) < 0.15
    with pytest.raises(ValueError, match="leap2kinect"):
        read_session_view(raw["path"], leap2kinect=np.eye(3))


def test_leap_placed_by_the_calibration_attachment(raw: dict[str, Any], tmp_path: Path) -> None:
    """``armcap process --calibration`` stores the calibration TOML only as an attachment."""
    from armcap.configs import dumps_toml

    l2k = raw["leap2kinect"]
    toml = dumps_toml({"calibration": {"method": "checkerboard", "leap2kinect": l2k.tolist()}})
    path = tmp_path / "attached.mcap"
    with DatasetWriter(path, fsync=False) as w:
        for frame in raw["leap_frames"][:50]:
            w.write(*frame_to_message(frame), log_time_ns=frame.host_time_ns)
        w.add_attachment("calibration.toml", toml.encode("utf-8"))
    view = read_session_view(path)
    assert view.leap2kinect is not None
    np.testing.assert_allclose(view.leap2kinect, l2k)
    bad = tmp_path / "bad.mcap"
    with DatasetWriter(bad, fsync=False) as w:
        for frame in raw["leap_frames"][:5]:
            w.write(*frame_to_message(frame), log_time_ns=frame.host_time_ns)
        w.add_attachment("calibration.toml", b"[calibration]\nleap2kinect = [[1, 2], [3, 4]]\n")
    with pytest.warns(UserWarning, match=r"bad\.mcap: attachment calibration\.toml: leap2kinect"):
        assert read_session_view(bad).leap2kinect is None


def test_view_of_a_dataset_written_by_armcap_process(raw: dict[str, Any], tmp_path: Path) -> None:
    from armcap.processing import process_file

    out = tmp_path / "processed.mcap"
    result = process_file(raw["path"], out, leap2kinect=raw["leap2kinect"], fsync=False)
    rrd_path, contents = save_view([out], tmp_path / "processed.rrd")
    rrd = Rrd(rrd_path)
    n = len(result)
    assert rrd.rows("world/kinect/fused") == n
    assert rrd.rows("series/arm_angle") == n
    body_ok = np.isfinite(result.body2kinect).all(axis=(1, 2))
    assert rrd.rows("world/kinect/body") == int(body_ok.sum())
    assert rrd.rows("world/kinect/body/tcp") == int(result.valid_tcp.sum())
    assert "series/tcp_speed" in contents.series
    assert "series/fusion_weights/WristRight" in contents.series
    # the raw streams are still shown beside the fused skeleton
    assert rrd.rows("world/kinect/skeleton") == len(raw["kinect_frames"])
