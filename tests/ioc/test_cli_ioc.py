"""``armcap ioc generate`` and ``armcap ioc fit`` argument handling and output."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from armcap._cli import main
from armcap.ioc import TRAJECTORY_COLUMNS


def _small_config(tmp_path: Path) -> str:
    path = tmp_path / "small.toml"
    path.write_text("[ioc]\nn_knots = 8\n")
    return str(path)


def test_generate_writes_trajectory_csv(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "motion.csv"
    code = main(
        [
            "ioc",
            "generate",
            "--config",
            _small_config(tmp_path),
            "--model",
            "yumi",
            "--weights",
            "time=1,energy=0.02,geodesic=0.97,hand_acceleration=0.52",
            "--start",
            "0.35,-0.20,0.25,0,1,0,0",
            "--end",
            "0.30,-0.45,0.35",
            "--out",
            str(out),
        ]
    )
    assert code == 0, capsys.readouterr().err
    assert "T = " in capsys.readouterr().out
    lines = out.read_text().splitlines()
    assert tuple(lines[0].split(",")) == TRAJECTORY_COLUMNS
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert data.shape == (8, len(TRAJECTORY_COLUMNS))
    np.testing.assert_allclose(data[0, 8:11], [0.35, -0.20, 0.25], atol=1e-4)
    np.testing.assert_allclose(data[-1, 8:11], [0.30, -0.45, 0.35], atol=1e-4)
    # quaternion (0, 1, 0, 0) = rotation by pi about x: TCP z down, up to sign
    assert abs(data[0, 12]) == pytest.approx(1.0, abs=1e-4)


@pytest.mark.parametrize(
    ("start", "match"),
    [
        ("1,2", "expected x,y,z"),
        ("q=1,2,3", "expected 7 joint angles"),
        ("a,b,c", "numbers"),
        # Before: a ValueError traceback from the TCP target.
        ("nan,0,0.3", "--start: expected finite numbers, got 'nan,0,0.3'"),
        ("0.3,0,0.3,0,0,0,0", "--start: the quaternion qw,qx,qy,qz is zero"),
        ("q=0,0,0,0,inf,0,0", "--start: joint angles must be finite"),
        # Before: an IK failure "for position [...]" that named no joint.
        ("q=0,0,0,0,300,0,0", "--start: joint 5 at 300 deg is outside its limits [-290.0, 290.0]"),
    ],
)
def test_generate_bad_pose_is_one_clear_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], start: str, match: str
) -> None:
    code = main(
        [
            "ioc",
            "generate",
            "--start",
            start,
            "--end",
            "0.3,-0.4,0.3",
            "--out",
            str(tmp_path / "x.csv"),
        ]
    )
    assert code == 2
    assert match in capsys.readouterr().err


def test_fit_missing_reference_is_an_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(["ioc", "fit", str(tmp_path / "nope.csv")])
    assert code == 2
    assert "nope.csv" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("weights", "match"),
    [
        ("time=1,foo=2", "--weights: unknown cost term 'foo' (terms: time, angle_acceleration"),
        ("time=-1", "--weights: 'time': expected a finite value >= 0, got -1"),
        ("time=nan", "--weights: 'time': expected a finite value >= 0, got nan"),
        ("time", "--weights: expected name=value items, got 'time'"),
    ],
)
def test_bad_weights_are_one_clear_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], weights: str, match: str
) -> None:
    # Before: the ValueError of weights_dict as a traceback, exit 1.
    args = ["--start", "0.35,-0.2,0.25", "--end", "0.3,-0.4,0.3", "--out", str(tmp_path / "x.csv")]
    code = main(["ioc", "generate", *args, "--weights", weights])
    err = capsys.readouterr().err
    assert code == 2 and match in err and "Traceback" not in err


def test_unknown_free_weight_is_one_clear_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for command in (["fit", str(tmp_path / "r.csv")], ["batch", str(tmp_path)]):
        code = main(["ioc", *command, "--free", "energy,foo"])
        err = capsys.readouterr().err
        assert code == 2 and "Traceback" not in err
        assert "--free: unknown cost term(s) ['foo'] (terms: time," in err


@pytest.mark.parametrize(
    "command",
    [
        ["fit", "r.csv", "--starts", "0"],
        ["fit", "r.csv", "--branches", "0"],
        ["fit", "r.csv", "--branches", "two"],
        ["batch", ".", "--workers", "0"],
    ],
)
def test_counts_below_one_are_one_clear_line(
    capsys: pytest.CaptureFixture[str], command: list[str]
) -> None:
    # Before: fit_weights' ValueError (starts, branches) or the process pool's as a traceback.
    with pytest.raises(SystemExit) as exc:
        main(["ioc", *command])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and "Traceback" not in err
    assert f"argument {command[2]}: expected an integer >= 1, got" in err
