"""parse_leap_frame: one Leap WebSocket frame object to a LeapFrame in SI units."""

from __future__ import annotations

import copy
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import lzstring
import numpy as np
import pytest
from armcap.capture import is_leap_tracking_frame, leap_frame_to_json, parse_leap_frame
from armcap.configs import RecordingFormatError

DATA = Path(__file__).parent.parent / "data" / "leap-playback"


def _plain_frames(name: str) -> list[dict[str, Any]]:
    text = (DATA / name).read_text().strip()
    frames: list[dict[str, Any]] = json.loads(lzstring.LZString().decompressFromBase64(text))[
        "frames"
    ]
    return frames


def _ultraleap_frame() -> dict[str, Any]:
    """A frame shaped like the Ultraleap-era example (LeapShape getExampleFrameJSON)."""
    pointables = []
    for kind in range(5):
        base = [10.0 * kind, 150.0, 20.0]
        pointables.append(
            {
                "id": 70 + kind,
                "handId": 7,
                "type": kind,
                "carpPosition": base,
                "mcpPosition": [base[0], 170.0, 0.0],
                "pipPosition": [base[0], 190.0, -20.0],
                "dipPosition": [base[0], 200.0, -30.0],
                "btipPosition": [base[0], 205.0, -40.0],
                "tipPosition": [base[0], 206.0, -42.0],
                "bases": [np.eye(3).tolist()] * 4,
            }
        )
    return {
        "currentFrameRate": 110.0,
        "devices": [],
        "id": 5,
        "timestamp": 439217709806,
        "hands": [
            {
                "id": 7,
                "type": "left",
                "confidence": 1,
                "direction": [0.0, 0.0, -1.0],
                "palmNormal": [0.0, -1.0, 0.0],
                "palmPosition": [10.0, 180.0, 5.0],
                "palmVelocity": [100.0, 0.0, 0.0],
                "wrist": [12.0, 175.0, 60.0],
                "elbow": [30.0, 120.0, 300.0],
                "armBasis": np.eye(3).tolist(),
                "armWidth": 60.0,
                "pinchStrength": 0.25,
                "grabStrength": 0.5,
            }
        ],
        "pointables": pointables,
    }


def test_plain_frame_in_si_units() -> None:
    raw = _plain_frames("waiting-short.json.lz")[0]
    frame = parse_leap_frame(raw, host_time_ns=123, where="waiting-short: frame 0")
    assert frame.frame_id == raw["id"] == 67866
    assert frame.device_time_ns == raw["timestamp"] * 1000
    assert frame.host_time_ns == 123
    (hand,) = frame.hands
    assert hand.side == "right"
    assert hand.confidence == pytest.approx(0.984332)
    np.testing.assert_allclose(
        hand.palm_position_m, np.array(raw["hands"][0]["palmPosition"]) / 1e3
    )
    np.testing.assert_allclose(hand.palm_velocity_m_s, np.array([10.7227, 22.1945, 5.42596]) / 1e3)
    # v2 plain frames have mcp/pip/dip but no carp/btip, and no arm
    assert np.isnan(hand.finger_joints_m[:, [0, 4]]).all()
    assert np.isfinite(hand.finger_joints_m[:, 1:4]).all()
    assert np.isnan(hand.wrist_m).all() and np.isnan(hand.elbow_m).all()
    thumb = raw["pointables"][0]
    assert thumb["type"] == 0
    np.testing.assert_allclose(hand.finger_tips_m[0], np.array(thumb["tipPosition"]) / 1e3)
    np.testing.assert_allclose(hand.finger_joints_m[0, 2], np.array(thumb["pipPosition"]) / 1e3)


def test_ultraleap_frame_keeps_arm_and_all_joints() -> None:
    frame = parse_leap_frame(_ultraleap_frame())
    (hand,) = frame.hands
    assert hand.side == "left"
    np.testing.assert_allclose(hand.wrist_m, [0.012, 0.175, 0.060])
    np.testing.assert_allclose(hand.elbow_m, [0.030, 0.120, 0.300])
    assert np.isfinite(hand.finger_joints_m).all()
    np.testing.assert_allclose(hand.finger_joints_m[3, 0], [0.030, 0.150, 0.020])
    assert hand.pinch_strength == 0.25 and hand.grab_strength == 0.5
    assert frame.device_time_ns == 439217709806000


def test_finger_type_from_id_when_type_missing() -> None:
    raw = _ultraleap_frame()
    raw["pointables"] = raw["pointables"][::-1]
    for p in raw["pointables"]:
        del p["type"]
    hand = parse_leap_frame(raw).hands[0]
    np.testing.assert_allclose(hand.finger_tips_m[:, 0], np.arange(5) * 0.010)


def test_round_trip_through_json() -> None:
    for raw in _plain_frames("wave.json.lz")[:10]:
        frame = parse_leap_frame(raw)
        again = parse_leap_frame(json.loads(json.dumps(leap_frame_to_json(frame))))
        assert again.frame_id == frame.frame_id
        assert again.device_time_ns == frame.device_time_ns
        for a, b in zip(frame.hands, again.hands, strict=True):
            np.testing.assert_allclose(b.finger_joints_m, a.finger_joints_m, rtol=1e-6)
            np.testing.assert_allclose(b.palm_position_m, a.palm_position_m, rtol=1e-6)
            assert b.confidence == pytest.approx(a.confidence, rel=1e-6)


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (lambda f: f.pop("timestamp"), "'timestamp'"),
        (lambda f: f.update(id="7"), "'id'"),
        (lambda f: f["hands"][0].update(type="middle"), r"'hands\[0\].type'"),
        (lambda f: f["hands"][0].update(palmPosition=[1, 2]), r"'hands\[0\].palmPosition'"),
        (lambda f: f["hands"][0].update(confidence=3.0), r"'hands\[0\].confidence'"),
        (lambda f: f["pointables"][2].pop("tipPosition"), r"'pointables\[2\].tipPosition'"),
        (lambda f: f["pointables"][1].update(type=0), r"'pointables\[1\].type'"),
        (lambda f: f.update(hands="none"), "'hands'"),
    ],
)
def test_malformed_frame_names_where_and_field(
    edit: Callable[[dict[str, Any]], object], field: str
) -> None:
    raw = copy.deepcopy(_ultraleap_frame())
    edit(raw)
    with pytest.raises(RecordingFormatError, match=rf"^rec\.json\.lz: frame 17: .*{field}"):
        parse_leap_frame(raw, where="rec.json.lz: frame 17")


def test_not_an_object_is_an_error() -> None:
    with pytest.raises(RecordingFormatError, match="expected a JSON object"):
        parse_leap_frame([1, 2, 3])  # type: ignore[arg-type]


def test_tracking_frame_detection() -> None:
    assert is_leap_tracking_frame(_ultraleap_frame())
    assert not is_leap_tracking_frame({"event": {"type": "deviceEvent"}, "id": 1, "timestamp": 1})
    assert not is_leap_tracking_frame({"version": 6, "serviceVersion": "2.3.1+33747"})
