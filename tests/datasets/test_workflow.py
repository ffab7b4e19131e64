"""A directory of raw sessions to a segmented, validated, indexed dataset, exported for
Matlab (mat), NumPy (npz), pandas (csv) and OpenSim (trc), through the command line as a
new user runs it (README, "Curating datasets"); a bad file on the way is named and the
others go on."""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest
from armcap._cli import main
from armcap.capture import SyntheticSession, generate_session, record_session
from armcap.configs import CaptureConfig, SyntheticConfig
from armcap.datasets import TOPIC_TCP, DatasetReader
from scipy.io import loadmat

NAMES = ("s01_reach.mcap", "s02_reach.mcap")

# the study folder, the synthetic session behind each raw file, the calibration TOML
_RawDir = tuple[Path, dict[str, SyntheticSession], Path]


@pytest.fixture(scope="module")
def raw_dir(
    tmp_path_factory: pytest.TempPathFactory,
    write_calibration_toml: Callable[[Path, npt.NDArray[np.float64]], Path],
) -> _RawDir:
    """Two synthetic raw sessions and a file that is not an MCAP, with their truths and
    the calibration."""
    root = tmp_path_factory.mktemp("study")
    raw = root / "raw"
    raw.mkdir()
    sessions: dict[str, SyntheticSession] = {}
    for seed, name in enumerate(NAMES, start=1):
        s = generate_session(SyntheticConfig(duration_s=12.0, seed=seed))
        record_session(
            [s.kinect_source(), s.leap_source()], raw / name, config=CaptureConfig(fsync=False)
        )
        sessions[name] = s
    (raw / "s03_broken.mcap").write_bytes(b"\x89MCAP0\r\nthis is not a recording")
    l2k = [np.asarray(s.truth.leap2kinect) for s in sessions.values()]
    assert np.array_equal(l2k[0], l2k[1])  # one rig: one calibration
    cal = write_calibration_toml(root / "calibration.toml", l2k[0])
    return root, sessions, cal


def _json(
    argv: Sequence[str | Path], capsys: pytest.CaptureFixture[str], status: int = 0
) -> tuple[Any, str]:
    assert main([str(a) for a in argv]) == status
    captured = capsys.readouterr()
    return json.loads(captured.out), captured.err


def test_raw_directory_to_segmented_validated_indexed_exported_dataset(
    raw_dir: _RawDir, capsys: pytest.CaptureFixture[str]
) -> None:
    root, sessions, cal = raw_dir
    raws = sorted((root / "raw").glob("*.mcap"))
    ds = root / "dataset"

    # process all three: the broken one is named, fails alone, leaves no file
    rows, err = _json(
        ["process", *raws, "--calibration", cal, "--out-dir", ds, "--json"], capsys, status=2
    )
    assert [Path(r["raw"]).name for r in rows] == [*NAMES, "s03_broken.mcap"]
    assert "error" in rows[2] and "s03_broken.mcap" in rows[2]["error"]
    assert "s03_broken.mcap" in err and "Traceback" not in err
    assert all(r["valid_tcp_fraction"] > 0.95 for r in rows[:2])
    assert sorted(p.name for p in ds.iterdir()) == list(NAMES)
    files = [ds / name for name in NAMES]

    # segment both in place: every true reach, each boundary within 100 ms (the 50 ms
    # target is bench_segmentation's)
    rows, _ = _json(["dataset", "segment", *files, "--json"], capsys)
    for row, name in zip(rows, NAMES, strict=True):
        truth = sessions[name].truth
        with DatasetReader(ds / name) as reader:
            times = np.array([m.log_time_ns for m in reader.messages(TOPIC_TCP)], float)
        true_ns = np.interp(truth.segments_s, truth.kinect_t_s[: times.size], times)
        inside = (true_ns[:, 0] > times[0]) & (true_ns[:, 1] < times[-1])
        found = np.array([[s["start_ns"], s["end_ns"]] for s in row["segments"]], float)
        assert found.shape == (int(inside.sum()), 2), name
        assert np.max(np.abs(found - true_ns[inside])) < 100e6, name

    # validate, index, list
    assert main(["dataset", "validate", *map(str, files)]) == 0
    capsys.readouterr()
    _json(["dataset", "index", ds, "--json"], capsys)
    listed, _ = _json(["dataset", "ls", ds, "--segmented", "--processed", "--json"], capsys)
    assert sorted(Path(r["path"]).name for r in listed["rows"]) == list(NAMES)
    assert all(r["quality"] == "ok" for r in listed["rows"]), listed["rows"]
    assert not any(listed["stale"].values()), listed["stale"]

    # export for Matlab, pandas and OpenSim
    out = root / "export"
    for fmt in ("mat", "npz", "csv", "trc"):
        rows, _ = _json(
            ["dataset", "export", *files, "--format", fmt, "--out-dir", out, "--json"], capsys
        )
        assert [Path(r["file"]).name for r in rows] == list(NAMES)
        assert all(r["written"] for r in rows)
    for name in NAMES:
        stem = Path(name).stem
        with DatasetReader(ds / name) as reader:
            n_tcp = reader.info.topics[TOPIC_TCP].messages
        tables = {p.name for p in out.glob(f"{stem}.*")}
        assert f"{stem}.trc" in tables, tables
        npz = [out / t for t in tables if t.endswith(".npz") and "tcp" in t]
        assert npz, tables
        with np.load(npz[0]) as arrays:
            assert max(len(arrays[k]) for k in arrays.files) == n_tcp
        assert f"{stem}.mat" in tables, tables
        mat = loadmat(out / f"{stem}.mat")
        assert mat["derived_tcp"][0, 0]["position_m_x"].shape == (n_tcp, 1)


def test_segment_and_export_of_several_files_go_on_past_a_bad_one(
    raw_dir: _RawDir, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    root, _, cal = raw_dir
    good = tmp_path / "good.mcap"
    assert main(["process", str(root / "raw" / NAMES[0]), "--calibration", str(cal),
                 "--out", str(good)]) == 0  # fmt: skip
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap at all")
    capsys.readouterr()
    rows, err = _json(["dataset", "segment", bad, good, "--json"], capsys, status=2)
    # one row per file, in the files' order
    assert "error" in rows[0] and "bad.mcap" in rows[0]["error"] and rows[1]["segments"]
    assert err.count("armcap dataset segment: error:") == 1
    rows, err = _json(
        ["dataset", "export", good, bad, "--format", "npz", "--out-dir", tmp_path / "x", "--json"],
        capsys,
        status=2,
    )
    assert rows[0]["written"] and "bad.mcap" in rows[1]["error"]


def test_several_inputs_with_out_is_a_usage_error(
    raw_dir: _RawDir, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    root, _, cal = raw_dir
    raws = [str(root / "raw" / n) for n in NAMES]
    assert main(["process", *raws, "--calibration", str(cal), "--out", str(tmp_path / "a")]) == 2
    assert "use --out-dir" in capsys.readouterr().err
    assert main(["dataset", "segment", *raws, "--out", str(tmp_path / "b")]) == 2
    assert "--out names one file" in capsys.readouterr().err
    # an output that would overwrite its raw session
    assert main(["process", raws[0], "--calibration", str(cal), "--out-dir",
                 str(root / "raw")]) == 2  # fmt: skip
    assert "would overwrite the raw session" in capsys.readouterr().err
    assert not any(p.suffix == ".tmp" for p in (root / "raw").iterdir())
    # two raw sessions of one name would write one output
    other = tmp_path / "other"
    other.mkdir()
    (other / NAMES[0]).write_bytes((root / "raw" / NAMES[0]).read_bytes())
    assert main(["process", raws[0], str(other / NAMES[0]), "--calibration", str(cal),
                 "--out-dir", str(tmp_path / "c")]) == 2  # fmt: skip
    assert f"both named {NAMES[0]}" in capsys.readouterr().err
    assert not (tmp_path / "c").exists()


def test_process_out_dir_prints_a_list_even_for_one_file(
    raw_dir: _RawDir, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    root, _, cal = raw_dir
    rows, _ = _json(["process", root / "raw" / NAMES[0], "--calibration", cal, "--out-dir",
                     tmp_path / "one", "--json"], capsys)  # fmt: skip
    assert isinstance(rows, list) and len(rows) == 1 and rows[0]["frames_out"] > 0
    rows, err = _json(["process", root / "raw" / "s03_broken.mcap", "--out-dir",
                       tmp_path / "bad", "--json"], capsys, status=2)  # fmt: skip
    assert rows[0]["raw"].endswith("s03_broken.mcap") and "recover" in rows[0]["error"]
    assert "s03_broken.mcap" in err and not any((tmp_path / "bad").iterdir())
