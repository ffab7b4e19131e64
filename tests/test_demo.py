"""``armcap demo`` end to end on a short synthetic session, checked against its truth."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from armcap._cli import main


def test_demo_runs_every_stage_and_checks_it_against_the_truth(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "demo"
    code = main(["demo", "--out", str(out), "--duration", "10", "--seed", "5", "--no-ioc"])
    assert code == 0
    err = capsys.readouterr().err
    assert "armcap demo: done" in err
    summary = json.loads((out / "summary.json").read_text())
    steps = summary["steps"]
    expected = {"generate", "save", "read back", "calibrate", "record", "clock", "process",
                "segment", "view"}  # fmt: skip
    assert expected <= set(steps)
    assert steps["read back"]["matches_stream"] is True
    # the Kinect noise is what the synthetic world says: centimetres, not metres
    assert 5.0 < steps["read back"]["kinect_rms_error_mm"] < 60.0
    assert steps["record"]["all_frames_recorded"] is True
    # the checkerboard calibration recovers the true leap2kinect from the rendered views
    assert steps["calibrate"]["error_vs_truth_mm"] < 3.0
    assert steps["calibrate"]["error_vs_truth_deg"] < 0.3
    # skeleton clock offset and processing land near the truth
    assert abs(steps["clock"]["clock_error_vs_truth_ms"]) < 15.0
    assert steps["process"]["tcp_rmse_mm"] < 8.0
    assert steps["process"]["arm_angle_rmse_deg"] < 3.0
    # every true reach is found once
    assert steps["segment"]["matched"] == steps["segment"]["true_segments"]
    assert steps["segment"]["segments"] == steps["segment"]["true_segments"]
    for path in summary["files"].values():
        assert Path(path).exists(), path


def test_demo_json_output_from_a_subprocess(tmp_path: Path) -> None:
    out = tmp_path / "d"
    proc = subprocess.run(
        [sys.executable, "-m", "armcap", "demo", "--out", str(out), "--duration", "3",
         "--no-ioc", "--json"],
        capture_output=True, text=True, cwd=tmp_path, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["steps"]["generate"]["kinect_frames"] > 80
    assert Path(summary["files"]["view"]).stat().st_size > 0
