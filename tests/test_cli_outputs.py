"""Output files: a missing parent folder is created, and text outputs are atomic."""

from __future__ import annotations

from pathlib import Path
from typing import NoReturn

import pytest
from armcap._cli import main
from armcap.datasets import DatasetReader, dataset_info, write_text_atomic


def test_capture_creates_the_output_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "sessions" / "2026-12-13" / "s01.mcap"
    code = main(["capture", "--kinect", "synthetic", "--out", str(out), "--duration", "1",
                 "--quiet"])  # fmt: skip
    assert code == 0, capsys.readouterr().err
    assert dataset_info(out).topics["/kinect/frames"].messages > 20


def test_curation_outputs_create_their_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    raw = tmp_path / "raw.mcap"
    assert main(["capture", "--kinect", "synthetic", "--out", str(raw), "--duration", "3",
                 "--quiet"]) == 0  # fmt: skip
    trimmed = tmp_path / "a" / "b" / "t.mcap"
    assert main(["dataset", "trim", str(raw), "--start", "0.5", "--end", "1.5",
                 "--out", str(trimmed)]) == 0  # fmt: skip
    second = tmp_path / "t2.mcap"
    assert main(["dataset", "trim", str(raw), "--start", "1.5", "--end", "2.5",
                 "--out", str(second)]) == 0  # fmt: skip
    merged = tmp_path / "c" / "m.mcap"
    assert main(["dataset", "merge", str(trimmed), str(second), "--out", str(merged)]) == 0
    processed = tmp_path / "d" / "p.mcap"
    assert main(["process", str(raw), "--kinect-only", "--out", str(processed)]) == 0
    capsys.readouterr()
    with DatasetReader(processed) as reader:
        assert any(True for _ in reader.messages("/derived/tcp"))
    frames = [dataset_info(p).topics["/kinect/frames"].messages for p in (trimmed, second)]
    assert dataset_info(merged).topics["/kinect/frames"].messages == sum(frames)


def test_write_text_atomic_keeps_the_old_file_when_writing_fails(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "new" / "calibration.toml"
    write_text_atomic(path, "a = 1\n")
    assert path.read_text() == "a = 1\n"

    def boom(*args: object, **kwargs: object) -> NoReturn:
        raise OSError("disk full (injected)")

    monkeypatch.setattr("armcap.datasets._atomic.os.replace", boom)
    with pytest.raises(OSError, match="disk full"):
        write_text_atomic(path, "a = 2\n")
    assert path.read_text() == "a = 1\n"
    assert [p.name for p in path.parent.iterdir()] == ["calibration.toml"]  # no temporary


def test_calibration_toml_lands_in_a_new_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    raw = tmp_path / "raw.mcap"
    assert main(["capture", "--kinect", "synthetic", "--leap", "synthetic", "--out", str(raw),
                 "--duration", "20", "--quiet"]) == 0  # fmt: skip
    out = tmp_path / "calibrations" / "cal.toml"
    assert main(["calibrate", "skeleton", str(raw), "--out", str(out)]) == 0
    capsys.readouterr()
    assert "leap2kinect" in out.read_text()


def test_view_save_creates_its_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    raw = tmp_path / "raw.mcap"
    assert main(["capture", "--kinect", "synthetic", "--out", str(raw), "--duration", "1",
                 "--quiet"]) == 0  # fmt: skip
    out = tmp_path / "views" / "raw.rrd"
    assert main(["view", str(raw), "--save", str(out)]) == 0, capsys.readouterr().err
    assert out.stat().st_size > 1000
    assert [p.name for p in out.parent.iterdir()] == ["raw.rrd"]  # no temporary left


def test_an_output_below_a_file_is_one_line_naming_the_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    raw = tmp_path / "raw.mcap"
    assert main(["capture", "--kinect", "synthetic", "--out", str(raw), "--duration", "2",
                 "--quiet"]) == 0  # fmt: skip
    capsys.readouterr()
    out = raw / "t.mcap"
    assert main(["dataset", "trim", str(raw), "--start", "0", "--end", "1", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert (
        err.strip() == f"armcap dataset: error: {out}: cannot write: {raw} is a file, not a folder"
    )


def test_a_recording_below_a_file_is_the_same_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    blocker = tmp_path / "day"
    blocker.write_text("not a folder")
    out = blocker / "s01.mcap"
    code = main(["capture", "--kinect", "synthetic", "--out", str(out), "--duration", "1",
                 "--quiet"])  # fmt: skip
    assert code == 2
    err = capsys.readouterr().err
    assert (
        err.strip()
        == f"armcap capture: error: {out}: cannot write: {blocker} is a file, not a folder"
    )
