"""Writers: real file -> reader -> writer -> reader gives the same values; synthetic
sessions saved in the real formats read back equal to their ground truth."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from armcap.capture import (
    KinectBody,
    KinectCsvReader,
    KinectFrame,
    LeapFrame,
    LeapJsonlReader,
    LeapPlaybackReader,
    SyntheticSession,
    generate_session,
    open_source,
    write_kinect_csv,
    write_leap_jsonl,
    write_leap_playback,
)
from armcap.capture._lzstring import decompress_from_base64
from armcap.configs import SyntheticConfig

LEAP_FILES = ["waiting-short.json.lz", "wave.json.lz", "pinch-57fps.json.lz"]


@pytest.fixture(scope="module")
def session() -> SyntheticSession:
    return generate_session(SyntheticConfig(duration_s=3.0, seed=4))


def _assert_same_leap(
    a: list[LeapFrame], b: list[LeapFrame], *, rtol: float = 2e-6, atol: float = 2e-9
) -> None:
    """Equal to the files' printed precision (6 significant digits of mm)."""
    assert len(a) == len(b)
    for fa, fb in zip(a, b, strict=True):
        assert (fa.frame_id, fa.device_time_ns) == (fb.frame_id, fb.device_time_ns)
        assert len(fa.hands) == len(fb.hands)
        for ha, hb in zip(fa.hands, fb.hands, strict=True):
            assert (ha.hand_id, ha.side) == (hb.hand_id, hb.side)
            assert hb.confidence == pytest.approx(ha.confidence, rel=1e-6)
            for name in ("palm_position_m", "palm_normal", "direction", "palm_velocity_m_s",
                         "wrist_m", "elbow_m", "finger_joints_m", "finger_tips_m"):  # fmt: skip
                np.testing.assert_allclose(
                    getattr(hb, name), getattr(ha, name), rtol=rtol, atol=atol, err_msg=name
                )
            np.testing.assert_allclose(hb.pinch_strength, ha.pinch_strength, rtol=rtol)


@pytest.mark.parametrize("name", ["Ges01_wavehand.csv", "joints.csv"])
def test_kinect_csv_round_trip_is_byte_identical(data_dir: Path, tmp_path: Path, name: str) -> None:
    src = data_dir / "kinect-csv" / name
    out = tmp_path / name
    n = write_kinect_csv(out, KinectCsvReader(src).frames())
    assert n == len(src.read_bytes().splitlines())
    assert out.read_bytes() == src.read_bytes()


def test_kinect_csv_crlf_and_not_tracked(data_dir: Path, tmp_path: Path) -> None:
    frames = list(KinectCsvReader(data_dir / "kinect-csv" / "Ges01_wavehand.csv").frames())
    body = frames[0].bodies[0]
    state = body.tracking_state.copy()
    state[10] = 0
    edited = KinectFrame(
        frames[0].device_time_ns, None, 0, (KinectBody(0, body.positions_m, state),)
    )
    no_body = KinectFrame(frames[1].device_time_ns, None, 1, ())
    out = tmp_path / "crlf.csv"
    assert write_kinect_csv(out, [edited, no_body, *frames[2:]], line_ending="\r\n") == 153
    raw = out.read_bytes()
    assert raw.count(b"\r\n") == 153 and raw.endswith(b",\r\n")
    assert b",0,0,0,0," in raw.split(b"\r\n")[0]
    back = list(KinectCsvReader(out).frames())
    assert back[0].bodies[0].tracking_state[10] == 0
    assert np.isnan(back[0].bodies[0].positions_m[10]).all()
    np.testing.assert_array_equal(back[1].bodies[0].positions_m, frames[2].bodies[0].positions_m)
    with pytest.raises(ValueError, match="line_ending"):
        write_kinect_csv(out, frames, line_ending="\r")


@pytest.mark.parametrize("name", LEAP_FILES)
def test_leap_playback_round_trip(data_dir: Path, tmp_path: Path, name: str) -> None:
    original = list(LeapPlaybackReader(data_dir / "leap-playback" / name).frames())
    out = tmp_path / "out.json"
    assert write_leap_playback(out, original, compress=False, metadata={"title": "t"}) == len(
        original
    )
    reader = LeapPlaybackReader(out)
    _assert_same_leap(original, list(reader.frames()))
    assert reader.metadata["formatVersion"] == 1 and reader.metadata["frames"] == len(original)
    assert reader.metadata["title"] == "t" and not reader.packed


def test_leap_playback_compressed_has_the_real_keys(data_dir: Path, tmp_path: Path) -> None:
    src = data_dir / "leap-playback" / "waiting-short.json.lz"
    original = list(LeapPlaybackReader(src).frames())
    out = tmp_path / "out.json.lz"
    write_leap_playback(out, original)  # compress=True by default
    reader = open_source(out)
    assert isinstance(reader, LeapPlaybackReader) and reader.compressed
    _assert_same_leap(original, list(reader.frames()))
    written = json.loads(decompress_from_base64(out.read_text()))["frames"][1]
    real = json.loads(decompress_from_base64(src.read_text()))["frames"][1]
    core_hand = {"id", "type", "confidence", "direction", "palmNormal", "palmPosition"}
    core_pointable = {
        "id",
        "handId",
        "type",
        "tipPosition",
        "mcpPosition",
        "pipPosition",
        "dipPosition",
    }
    assert core_hand <= set(written["hands"][0]) <= set(real["hands"][0])
    assert core_pointable <= set(written["pointables"][0]) <= set(real["pointables"][0])
    assert {"id", "timestamp", "hands", "pointables", "gestures", "interactionBox"} <= set(written)
    assert [p["id"] for p in written["pointables"]] == [p["id"] for p in real["pointables"]]


def test_packed_carp_btip_survive_the_plain_writer(data_dir: Path, tmp_path: Path) -> None:
    original = list(LeapPlaybackReader(data_dir / "leap-playback" / "pinch-57fps.json.lz").frames())
    out = tmp_path / "pinch.jsonl"
    write_leap_jsonl(out, original)
    back = list(LeapJsonlReader(out).frames())
    _assert_same_leap(original, back)
    assert np.isfinite(back[0].hands[0].finger_joints_m).all()


def test_synthetic_kinect_saved_as_csv_matches_ground_truth(
    session: SyntheticSession, tmp_path: Path
) -> None:
    stream = session.kinect
    out = tmp_path / "synthetic.csv"
    n = write_kinect_csv(out, session.kinect_source().frames())
    back = list(open_source(out).frames())
    assert n == len(back) == len(stream)
    # 100 ns ticks: device time truncated to the tick
    np.testing.assert_array_equal(
        [f.device_time_ns for f in back], stream.device_time_ns // 100 * 100
    )
    positions = np.array([f.bodies[0].positions_m for f in back])
    states = np.array([f.bodies[0].tracking_state for f in back])
    np.testing.assert_array_equal(states, stream.tracking_state)
    seen = stream.tracking_state > 0
    np.testing.assert_allclose(positions[seen], stream.positions_m[seen], rtol=1e-5, atol=1e-6)
    assert np.isnan(positions[~seen]).all()


def test_synthetic_leap_saved_in_both_formats_matches_ground_truth(
    session: SyntheticSession, tmp_path: Path
) -> None:
    frames = list(session.leap_source().frames())
    assert any(f.hands for f in frames)
    write_leap_jsonl(tmp_path / "s.jsonl", frames)
    back = list(LeapJsonlReader(tmp_path / "s.jsonl").frames())
    _assert_same_leap(frames, back, rtol=1e-5, atol=1e-8)
    assert [f.host_time_ns for f in back] == [f.host_time_ns for f in frames]
    write_leap_playback(tmp_path / "s.json", frames, compress=False)
    played = list(LeapPlaybackReader(tmp_path / "s.json").frames())
    _assert_same_leap(frames, played, rtol=1e-5, atol=1e-8)
    assert all(f.host_time_ns is None for f in played)  # the playback format has no host time


def test_service_fields_derived_per_finger(session: SyntheticSession, tmp_path: Path) -> None:
    """The fields the record does not keep, derived per finger: the distal bone's unit
    direction (left out where it has no length), the mcp-pip-dip-tip length in mm, and
    the hand's timeVisible on each of its pointables."""
    import dataclasses

    frames = [f for f in session.leap_source().frames() if f.hands][:3]
    hand = frames[2].hands[0]
    joints = hand.finger_joints_m.copy()
    joints[1, 3] = hand.finger_tips_m[1]  # index: a distal bone of no length
    frames[2] = dataclasses.replace(
        frames[2], hands=(dataclasses.replace(hand, finger_joints_m=joints),)
    )
    out = tmp_path / "s.json"
    write_leap_playback(out, frames, compress=False)
    written = json.loads(out.read_text())["frames"]
    last = written[2]
    by_type = {p["type"]: p for p in last["pointables"]}
    assert "direction" not in by_type[1]
    for kind in (0, 2, 3, 4):
        d = np.array(by_type[kind]["direction"])
        distal = hand.finger_tips_m[kind] - hand.finger_joints_m[kind, 3]
        np.testing.assert_allclose(d, distal / np.linalg.norm(distal), rtol=1e-5)
    chain = np.vstack([joints[1, 1:4], hand.finger_tips_m[1][None]])
    length_mm = 1e3 * np.linalg.norm(np.diff(chain, axis=0), axis=1).sum()
    assert by_type[1]["length"] == pytest.approx(length_mm, rel=1e-5)
    visible = (frames[2].device_time_ns - frames[0].device_time_ns) / 1e9
    assert last["hands"][0]["timeVisible"] == pytest.approx(visible, rel=1e-5)
    assert {p["timeVisible"] for p in last["pointables"]} == {last["hands"][0]["timeVisible"]}
