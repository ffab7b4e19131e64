"""PNG plots of fits; ``armcap ioc generate --rapid --baselines``; ``ioc fit DATASET --segment``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from armcap._cli import main
from armcap.configs import IocConfig
from armcap.ioc import (
    TRAJECTORY_COLUMNS,
    ReferenceMotion,
    TcpTarget,
    arm_model_functions,
    plot_fit,
    prepare_ocp,
    write_motion_dataset,
)

DOWN = np.diag([1.0, -1.0, -1.0])
THESIS = {"time": 1.0, "energy": 0.02, "geodesic": 0.97, "hand_acceleration": 0.52}
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _small_config(tmp_path: Path) -> str:
    path = tmp_path / "small.toml"
    path.write_text("[ioc]\nn_knots = 8\n")
    return str(path)


def test_plot_fit_writes_png(tmp_path: Path) -> None:
    cfg = IocConfig(model="yumi", n_knots=8)
    fns = arm_model_functions(cfg)
    ocp = prepare_ocp(fns, config=cfg)
    start = TcpTarget(np.array([0.35, -0.20, 0.25]), DOWN)
    result = ocp.solve(start, TcpTarget(np.array([0.30, -0.45, 0.35]), DOWN), THESIS)
    assert result.converged, result.message
    ref = ReferenceMotion.from_result(result, fns, n_samples=20, name="reach")
    out = plot_fit(tmp_path / "fit.png", fns, [ref, ref], [result, result], title="two")
    data = out.read_bytes()
    assert data.startswith(PNG_SIGNATURE) and len(data) > 20_000
    width, height = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    assert width > height > 0  # one row of three panels per reference, two rows
    with pytest.raises(ValueError, match="one result per reference"):
        plot_fit(tmp_path / "x.png", fns, [ref], [result, result])


def _generate_with_baselines(tmp_path: Path, *extra: str) -> tuple[int, Path, Path, Path]:
    """``ioc generate`` of a small YuMi reach with ``--rapid`` and ``--baselines``."""
    out, rapid, base = tmp_path / "opt.csv", tmp_path / "opt.mod", tmp_path / "base"
    args = ["ioc", "generate", "--config", _small_config(tmp_path), "--model", "yumi"]
    args += ["--start", "0.35,-0.20,0.25,0,1,0,0", "--end", "0.30,-0.45,0.35,0,1,0,0"]
    code = main([*args, "--out", str(out), "--rapid", str(rapid), "--baselines", str(base), *extra])
    return code, out, rapid, base


def test_generate_writes_rapid_and_baselines(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, out, rapid, base = _generate_with_baselines(tmp_path)
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert rapid.read_text().count("MoveAbsJ") == 8
    for name in ("movej", "movel"):
        header = (base / f"{name}.csv").read_text().splitlines()[0]
        assert tuple(header.split(",")) == TRAJECTORY_COLUMNS
        assert (base / f"{name}.mod").read_text().startswith(f"MODULE {name}\n")
    optimal = np.loadtxt(out, delimiter=",", skiprows=1)
    movel = np.loadtxt(base / "movel.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(movel[[0, -1], 8:11], optimal[[0, -1], 8:11], atol=1e-6)
    np.testing.assert_allclose(movel[:, 0], optimal[:, 0], atol=1e-9)  # same duration, same times
    table = [
        line.split()
        for line in captured.out.splitlines()
        if line.lstrip()[:5] in ("optim", "movej", "movel")
    ]
    assert [row[0] for row in table] == ["optimal", "movej", "movel"]
    costs = {row[0]: float(row[-1]) for row in table}
    assert costs["optimal"] < min(costs["movej"], costs["movel"])


def test_generate_json_lists_the_files_and_the_baselines(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, out, rapid, base = _generate_with_baselines(tmp_path, "--json")
    captured = capsys.readouterr()
    assert code == 0, captured.err
    report = json.loads(captured.out)  # stdout is the JSON document alone
    assert report["files"] == [str(out), str(rapid)] + [
        str(base / f"{n}.{e}") for n in ("movej", "movel") for e in ("csv", "mod")
    ]
    assert all(Path(f).exists() for f in report["files"])
    costs = {b["name"]: b["cost"] for b in report["baselines"]}
    assert costs["optimal"] < min(costs["movej"], costs["movel"])
    optimal = np.loadtxt(out, delimiter=",", skiprows=1)
    assert report["duration_s"] == pytest.approx(optimal[-1, 0], abs=1e-6)
    assert sum(report["contributions"].values()) == pytest.approx(1.0, abs=1e-6)


def test_generate_rapid_needs_the_yumi(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = ["ioc", "generate", "--model", "human", "--start", "0.3,0.2,0.1", "--end", "0.3,0.1,0.2"]
    code = main([*args, "--out", str(tmp_path / "x.csv"), "--rapid", str(tmp_path / "x.mod")])
    assert code == 2
    assert "RAPID export is for the yumi model" in capsys.readouterr().err


@pytest.mark.slow
def test_fit_dataset_segment_with_plot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = IocConfig(model="yumi", n_knots=8)
    fns = arm_model_functions(cfg)
    ocp = prepare_ocp(fns, config=cfg)
    start = TcpTarget(np.array([0.35, -0.20, 0.25]), DOWN)
    result = ocp.solve(start, TcpTarget(np.array([0.30, -0.45, 0.35]), DOWN), THESIS)
    assert result.converged, result.message
    data = write_motion_dataset(tmp_path / "m.mcap", [result], fns, cfg, subject="s1")
    png = tmp_path / "fit.png"
    weights = "time=1,energy=0.02,geodesic=0.97,hand_acceleration=0.7"
    toml = tmp_path / "oriented.toml"  # the OCP keeps the segment's end orientations
    toml.write_text("[ioc]\nn_knots = 8\nyumi_reference_orientation = true\n")
    args = ["ioc", "fit", str(data), "--segment", "0", "--config", str(toml)]
    args += ["--model", "yumi", "--free", "hand_acceleration", "--weights", weights]
    code = main([*args, "--method", "cobyla", "--plot", str(png)])
    out = capsys.readouterr().out
    assert code == 0, out
    line = next(x for x in out.splitlines() if x.startswith("weights:"))
    fitted = float(line.split("hand_acceleration=")[1].split(",")[0])
    # the dataset round trip (body frame, 30 Hz frames resampled) is close, not exact
    assert fitted == pytest.approx(0.52, rel=0.05)
    assert png.read_bytes().startswith(PNG_SIGNATURE)


def test_fit_dataset_needs_a_segment(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["ioc", "fit", str(tmp_path / "m.mcap")])
    assert code == 2
    assert "needs --segment N" in capsys.readouterr().err
