"""CalibrationResult TOML round trip and the calibrate CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from armcap._cli import main
from armcap.calibration import CalibrationError, read_calibration

DATA = Path(__file__).resolve().parent.parent / "data" / "checkerboard"


@pytest.fixture(scope="module")
def synthetic_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("synthetic_board")
    assert main(["calibrate", "render-synthetic", "--out", str(out), "--views", "6"]) == 0
    return out


def test_cli_extrinsics_on_rendered_boards(
    synthetic_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    capsys.readouterr()
    out = synthetic_dir / "calibration.toml"
    args = ["calibrate", "extrinsics", "--board", "7x6", "--square", "0.04", "--json"]
    args += ["--kinect", *sorted(str(p) for p in synthetic_dir.glob("kinect_*.png"))]
    args += ["--leap", *sorted(str(p) for p in synthetic_dir.glob("leap_*.png"))]
    args += ["--kinect-intrinsics", str(synthetic_dir / "kinect_intrinsics.toml")]
    args += ["--leap-intrinsics", str(synthetic_dir / "leap_intrinsics.toml"), "--out", str(out)]
    assert main(args) == 0
    printed = json.loads(capsys.readouterr().out)
    assert {"leap2kinect", "spread_mm", "spread_deg"} <= printed.keys()
    truth = __import__("tomllib").loads((synthetic_dir / "ground_truth.toml").read_text())
    true_leap2kinect = np.asarray(truth["ground_truth"]["leap2kinect"])
    estimate = np.asarray(printed["leap2kinect"])
    assert np.linalg.norm(estimate[:3, 3] - true_leap2kinect[:3, 3]) < 0.003
    result = read_calibration(out)
    np.testing.assert_allclose(result.leap2kinect, estimate)
    assert result.board == (7, 6) and result.square_m == 0.04
    assert result.kinect_intrinsics.name == "kinect_ir"
    assert len(result.views_used) == 6 and result.software_version
    np.testing.assert_allclose(result.kinect_optical2kinect[:3, :3], np.diag([-1.0, -1.0, 1.0]))


def test_rendered_boards_calibrate_the_synthetic_capture(
    synthetic_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """render-synthetic's boards show the sensors where `capture --kinect synthetic --leap
    synthetic` has them (before: a fixed example pose, 27 cm away, and processing 20 s of that
    session with the boards' calibration gated 3627 samples as outliers)."""
    from armcap.capture import generate_session
    from armcap.configs import SyntheticConfig

    truth = __import__("tomllib").loads((synthetic_dir / "ground_truth.toml").read_text())
    np.testing.assert_allclose(
        truth["ground_truth"]["leap2kinect"], generate_session(SyntheticConfig()).truth.leap2kinect
    )
    calibration = synthetic_dir / "calibration.toml"
    if not calibration.exists():
        pytest.fail("the extrinsics CLI test must run first in this module")
    raw, out = tmp_path / "raw.mcap", tmp_path / "dataset.mcap"
    args = ["capture", "--kinect", "synthetic", "--leap", "synthetic", "--duration", "8"]
    assert main([*args, "--out", str(raw)]) == 0
    capsys.readouterr()
    args = ["process", str(raw), "--calibration", str(calibration), "--out", str(out), "--json"]
    assert main(args) == 0
    summary = json.loads(capsys.readouterr().out)
    samples = summary["kinect_frames_in"] * 25 + summary["leap_hand_frames"] * 5
    assert summary["outliers_gated"] < 0.002 * samples
    assert summary["leap_hand_fraction"] > 0.9


def test_cli_intrinsics_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    photos = sorted(str(p) for p in DATA.glob("left0*.jpg"))
    out = tmp_path / "left.toml"
    args = ["calibrate", "intrinsics", *photos, "--board", "9x6", "--square", "0.025"]
    assert (
        main([*args, "--out", str(out), "--json", "--fix-aspect-ratio", "--subpix-window", "11"])
        == 0
    )
    printed = json.loads(capsys.readouterr().out)
    assert {"fx", "fy", "cx", "cy", "dist", "rms_px"} <= printed.keys()
    assert abs(printed["fx"] - 535.9) < 2.5 and len(printed["dist"]) == 5
    assert out.exists()


def test_cli_errors_and_not_built(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    photo = str(DATA / "left01.jpg")
    args = ["calibrate", "intrinsics", photo, "--board", "8x6", "--square", "0.025"]
    assert main([*args, "--out", str(tmp_path / "x.toml")]) == 2
    assert "180-degree turn" in capsys.readouterr().err
    # calibrate skeleton is built now (tests/calibration/test_skeleton.py): a missing
    # session is an argparse usage error
    with pytest.raises(SystemExit) as exit_info:
        main(["calibrate", "skeleton"])
    assert exit_info.value.code == 2
    assert "RAW_MCAP" in capsys.readouterr().err


def test_read_calibration_rejects_a_non_rotation(synthetic_dir: Path, tmp_path: Path) -> None:
    text = (synthetic_dir / "calibration.toml").read_text()
    if "[calibration]" not in text:
        pytest.fail("the CLI test must run first in this module")
    broken = tmp_path / "broken.toml"
    start = text.index("leap2kinect = ")
    end = text.index("\n", start)
    broken.write_text(
        text[:start]
        + "leap2kinect = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], "
        "[0.0, 0.0, 0.0, 1.0]]" + text[end:]
    )
    with pytest.raises(CalibrationError, match="broken.toml: leap2kinect is not a rotation"):
        read_calibration(broken)
    with pytest.raises(CalibrationError, match="not a calibration file"):
        (tmp_path / "empty.toml").write_text("[board]\ncols = 7\n")
        read_calibration(tmp_path / "empty.toml")
