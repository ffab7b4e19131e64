"""The command line: help, --config everywhere, clear errors, unbuilt stages."""

from __future__ import annotations

import argparse
import subprocess
import sys
import warnings
from collections.abc import Iterator
from pathlib import Path

import pytest
from armcap._cli import build_parser, main

TOP = ["capture", "calibrate", "process", "dataset", "ioc", "view", "demo"]


def _leaf_parsers(
    parser: argparse.ArgumentParser, prefix: tuple[str, ...] = ()
) -> Iterator[tuple[tuple[str, ...], argparse.ArgumentParser]]:
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield prefix, parser
        return
    for name, child in subs[0].choices.items():
        yield from _leaf_parsers(child, prefix + (name,))


def test_every_stage_has_a_subcommand() -> None:
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    assert set(TOP) <= set(sub.choices)


def test_every_command_takes_config() -> None:
    leaves = list(_leaf_parsers(build_parser()))
    assert len(leaves) >= len(TOP)
    for path, parser in leaves:
        options = {o for a in parser._actions for o in a.option_strings}
        assert "--config" in options, " ".join(path)


@pytest.mark.parametrize("command", TOP)
def test_help_of_each_command(command: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main([command, "--help"])
    assert info.value.code == 0
    assert "--config" in capsys.readouterr().out or command == "dataset"


def test_python_dash_m_armcap_runs(tmp_path: Path) -> None:
    out = subprocess.run(
        [sys.executable, "-m", "armcap", "--help"], cwd=tmp_path, capture_output=True, text=True
    )
    assert out.returncode == 0 and "demo" in out.stdout


def test_bad_config_is_one_clear_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "bad.toml"
    path.write_text("[synthetic]\nduration = 3\n")
    code = main(["demo", "--config", str(path), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2
    assert "bad.toml" in err and "unknown key 'synthetic.duration'" in err
    assert "Traceback" not in err


def test_a_warning_is_one_line_naming_the_file_and_line(
    data_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Before: Python's format, "<the library's source path>:295: SkippedFramesWarning:
    # ..." and then that source line ("  for frame in frames:").
    lines = (data_dir / "kinect-csv" / "Ges01_wavehand.csv").read_text().splitlines()
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join([*lines[:40], "1,2,3", *lines[40:80]]) + "\n")
    with warnings.catch_warnings():
        warnings.simplefilter("default")  # pytest makes warnings errors
        code = main(["capture", "--kinect", str(bad), "--out", str(tmp_path / "raw.mcap")])
    err_lines = capsys.readouterr().err.splitlines()
    assert code == 0
    warned = [line for line in err_lines if "warning" in line]
    assert len(warned) == 1, err_lines
    assert warned[0].startswith(f"armcap capture: warning: {bad}: skipped 1 malformed record")
    assert "line 41" in warned[0]
    assert not any(line.startswith(" ") and "frame" in line for line in err_lines)
    assert "_recorder.py" not in "\n".join(err_lines)


@pytest.mark.parametrize(
    "command",
    [["demo", "--no-ioc", "--out"], ["calibrate", "render-synthetic", "--out"]],
)
def test_an_output_folder_that_is_a_file_is_one_clear_line(
    command: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Before: FileExistsError from mkdir, as a traceback.
    taken = tmp_path / "notes.txt"
    taken.write_text("not a folder\n")
    code = main([*command, str(taken)])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    assert f"{taken}: exists and is not a folder" in err
    assert taken.read_text() == "not a folder\n"


def test_every_command_is_built() -> None:
    """No subcommand is left on the ``not_built`` placeholder."""
    for path, leaf in _leaf_parsers(build_parser()):
        handler = leaf.get_default("handler")
        assert handler is not None, path
        assert not getattr(handler, "__qualname__", "").startswith("not_built"), path


def test_a_stage_not_built_says_so_and_exits_3(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import armcap._cli as cli

    real = cli.build_parser

    def parser_with_a_placeholder() -> argparse.ArgumentParser:
        parser = real()
        parser.set_defaults(handler=cli.not_built("armcap future", "a later issue"))
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        sub.choices["view"].set_defaults(handler=cli.not_built("armcap view", "a later issue"))
        return parser

    monkeypatch.setattr(cli, "build_parser", parser_with_a_placeholder)
    assert cli.main(["view", "x.mcap"]) == 3
    assert "'armcap view' is not built yet (a later issue)" in capsys.readouterr().err


def test_capture_status_shows_the_leap_kinect_offset_and_warns_once() -> None:
    """``capture --process``: the status line shows the online processor's offset once it
    has 100 pairs, and one warning names the file once 1000 pairs put it over the limit."""
    from types import SimpleNamespace

    from armcap._cli_capture import _OffsetCheck
    from armcap.processing import CalibrationMismatchWarning

    proc = SimpleNamespace(n_offset_pairs=50, leap_kinect_offset_m=0.27)
    check = _OffsetCheck(proc, 0.05, "raw.mcap")
    assert check.text() == ""
    proc.n_offset_pairs = 500
    assert check.text() == "  Leap-Kinect 27.0 cm (!)"  # not yet warned: too few pairs
    proc.n_offset_pairs = 1000
    with pytest.warns(CalibrationMismatchWarning, match=r"raw.mcap: the Leap's hand lies 27.0 cm"):
        check.text()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check.text()  # once
        proc.leap_kinect_offset_m = 0.002
        assert _OffsetCheck(proc, 0.05, "raw.mcap").text() == "  Leap-Kinect 0.2 cm"
    assert _OffsetCheck(None, 0.05, "raw.mcap").text() == ""
