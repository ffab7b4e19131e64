"""The stages chained through the command line, as a user runs them, checked against truth."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from armcap._cli import main
from armcap.capture import generate_session
from armcap.configs import SyntheticConfig
from armcap.datasets import DatasetReader


def _run_json(argv: list[str], capsys: pytest.CaptureFixture[str]) -> dict[str, Any]:
    assert main(argv) == 0
    result: dict[str, Any] = json.loads(capsys.readouterr().out)
    return result


def test_capture_calibrate_skeleton_then_process(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    raw, cal, ds = tmp_path / "raw.mcap", tmp_path / "skeleton.toml", tmp_path / "ds.mcap"
    assert main(["capture", "--kinect", "synthetic", "--leap", "synthetic", "--out", str(raw),
                 "--duration", "20", "--quiet"]) == 0  # fmt: skip
    capsys.readouterr()
    skeleton = _run_json(["calibrate", "skeleton", str(raw), "--out", str(cal), "--json"], capsys)
    truth = generate_session(SyntheticConfig()).truth
    err_mm = np.linalg.norm(np.array(skeleton["leap2kinect"])[:3, 3] - truth.leap2kinect[:3, 3])
    assert err_mm * 1000 < 10.0
    # process picks both the transform and the clock offset up from the skeleton TOML
    summary = _run_json(["process", str(raw), "--calibration", str(cal), "--out", str(ds),
                         "--json"], capsys)  # fmt: skip
    assert summary["clock_source"] == "calibration"
    kt = truth.kinect_truth()["tcp2body"][:, :3, 3]
    with DatasetReader(ds) as reader:
        tcp = np.array([list(m.message.position_m) for m in reader.messages("/derived/tcp")])
    err = np.linalg.norm(tcp - kt[: len(tcp)], axis=1)
    assert np.sqrt(np.nanmean(err**2)) * 1000 < 8.0
