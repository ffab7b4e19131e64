"""Numeric options out of range are one argparse line (exit 2), never a traceback.

Before: ``calibrate render-synthetic --views 0``, ``capture --duration 0`` (or ``nan``) and
``demo --duration 0`` / ``--seed -1`` printed the config's ValueError as a traceback;
``--noise -5`` and ``--blur -1`` rendered with a negative noise or blur, ``dataset ls
--min-duration nan`` matched nothing, and ``ioc fit --segment -1`` looked for a segment -1.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from armcap._cli import at_least_one, main, non_negative_float, positive_float

RS = "calibrate render-synthetic --out x"
CAP = "capture --kinect k.csv --out c.mcap"


@pytest.mark.parametrize(
    ("command", "option", "expected"),
    [
        (f"{RS} --views 0", "--views", "an integer >= 1"),
        (f"{RS} --seed -1", "--seed", "an integer >= 0"),
        (f"{RS} --noise -5", "--noise", "a number >= 0"),
        (f"{RS} --blur nan", "--blur", "a number >= 0"),
        (
            "calibrate intrinsics a.png --board 7x6 --square 0 --out i.toml",
            "--square",
            "a number > 0",
        ),
        (f"{CAP} --duration 0", "--duration", "a number > 0"),
        (f"{CAP} --duration nan", "--duration", "a number > 0"),
        ("demo --out d --duration -5", "--duration", "a number > 0"),
        ("demo --out d --seed -1", "--seed", "an integer >= 0"),
        ("dataset ls . --min-duration nan", "--min-duration", "a number >= 0"),
        ("ioc fit d.mcap --segment -1", "--segment", "an integer >= 0"),
    ],
)
def test_out_of_range_numbers_are_one_argparse_line(
    capsys: pytest.CaptureFixture[str], command: str, option: str, expected: str
) -> None:
    with pytest.raises(SystemExit) as exc:
        main(command.split())
    err = capsys.readouterr().err
    assert exc.value.code == 2 and "Traceback" not in err
    assert f"argument {option}: expected {expected}, got" in err


def test_demo_duration_outside_the_synthetic_world_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--duration", "0.2", "--no-ioc"]) == 2
    err = capsys.readouterr().err
    assert "--duration/--seed: duration_s: expected 0.5 s to 6 h, got 0.2" in err
    assert not out.exists()  # nothing written


def test_number_types_accept_what_they_name() -> None:
    assert positive_float("0.5") == 0.5 and non_negative_float("0") == 0.0
    assert at_least_one("3") == 3
    for parse, text in (
        (positive_float, "inf"),
        (non_negative_float, "-0.1"),
        (at_least_one, "1.5"),
    ):
        with pytest.raises(Exception, match="expected"):
            parse(text)
