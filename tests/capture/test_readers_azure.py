"""AzureKinectJsonReader on the fixture written here (no real sample) and edited copies."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from armcap.capture import (
    AZURE_TO_KINECT_JOINTS,
    KINECT_JOINT_NAMES,
    AzureKinectJsonReader,
    KinectCsvReader,
    SkippedFramesWarning,
)
from armcap.configs import RecordingFormatError


@pytest.fixture
def azure_path(data_dir: Path) -> Path:
    return data_dir / "azure" / "wave_offline_processor.json"


def test_mapping_covers_every_kinect_joint_once() -> None:
    assert sorted(AZURE_TO_KINECT_JOINTS.values()) == sorted(KINECT_JOINT_NAMES)
    assert AZURE_TO_KINECT_JOINTS["SPINE_CHEST"] == "SpineShoulder"
    assert AZURE_TO_KINECT_JOINTS["HANDTIP_RIGHT"] == "HandTipRight"


def test_fixture_in_kinect_frame_metres(azure_path: Path, data_dir: Path) -> None:
    reader = AzureKinectJsonReader(azure_path)
    assert reader.sdk_version == "1.1.2" and len(reader.joint_names) == 32
    assert reader.extra_joint_names == (
        "CLAVICLE_LEFT", "CLAVICLE_RIGHT", "NOSE", "EYE_LEFT", "EAR_LEFT", "EYE_RIGHT", "EAR_RIGHT",
    )  # fmt: skip
    frames = list(reader.frames())
    assert len(frames) == 8 and reader.report.n_skipped == 0
    assert [len(f.bodies) for f in frames] == [1, 1, 1, 1, 1, 0, 1, 1]
    # timestamp_usec * 1000; frame ids skip one value, so one gap is doubled
    doc = json.loads(azure_path.read_text())
    assert frames[0].device_time_ns == doc["frames"][0]["timestamp_usec"] * 1000
    assert reader.report.median_gap_ns is not None
    assert reader.report.max_gap_ns == 2 * reader.report.median_gap_ns == 66_666_000
    # the fixture's joints are the real CSV's: mm in depth-camera axes -> kinect frame, m
    csv = list(KinectCsvReader(data_dir / "kinect-csv" / "Ges01_wavehand.csv").frames())
    body = frames[0].bodies[0]
    np.testing.assert_allclose(body.positions_m, csv[0].bodies[0].positions_m, atol=1e-6)
    assert np.all(body.tracking_state == 2)
    assert body.extra_positions_m.shape == (7, 3) and np.isfinite(body.extra_positions_m).all()
    # subject's right at +X (as in the Kinect v2 files), head above the pelvis
    names = KINECT_JOINT_NAMES
    assert (
        body.positions_m[names.index("ShoulderRight"), 0]
        > 0
        > body.positions_m[names.index("ShoulderLeft"), 0]
    )
    assert body.positions_m[names.index("Head"), 1] > body.positions_m[names.index("SpineBase"), 1]
    # orientations rotated by diag(-1, -1, 1) stay unit quaternions
    assert body.orientations_wxyz is not None
    np.testing.assert_allclose(np.linalg.norm(body.orientations_wxyz, axis=1), 1.0, atol=1e-6)


def test_missing_joint_is_not_tracked_and_bad_frames_are_skipped(
    azure_path: Path, tmp_path: Path
) -> None:
    doc = json.loads(azure_path.read_text())
    doc["frames"][1]["bodies"][0]["joint_positions"][14] = [None, None, None]  # WRIST_RIGHT
    doc["frames"][2]["bodies"][0]["joint_positions"] = doc["frames"][2]["bodies"][0][
        "joint_positions"
    ][:31]
    del doc["frames"][3]["timestamp_usec"]
    path = tmp_path / "edited.json"
    path.write_text(json.dumps(doc, indent=4))
    reader = AzureKinectJsonReader(path)
    with pytest.warns(SkippedFramesWarning, match="skipped 2 malformed"):
        frames = list(reader.frames())
    assert len(frames) == 6
    wrist = KINECT_JOINT_NAMES.index("WristRight")
    assert frames[1].bodies[0].tracking_state[wrist] == 0
    assert np.isnan(frames[1].bodies[0].positions_m[wrist]).all()
    assert "frame 2: body 1: expected 32 positions" in reader.report.problems[0]
    assert "frame 3: timestamp_usec None is not an integer" in reader.report.problems[1]


@pytest.mark.parametrize(
    ("content", "found"),
    [
        (b'{"joint_names": ["PELVIS"], "frames": []}', "joint_names"),
        (b'{"frames": [] ', "does not parse"),
        (b"[1, 2]", "list"),
    ],
)
def test_not_azure_raises(tmp_path: Path, content: bytes, found: str) -> None:
    path = tmp_path / "a.json"
    path.write_bytes(content)
    with pytest.raises(
        RecordingFormatError, match=r"a\.json: not Azure Kinect offline_processor JSON"
    ) as info:
        AzureKinectJsonReader(path)
    assert found in info.value.found or found in str(info.value)
