"""export_dataset: per-topic csv/npz/parquet tables, TRC for OpenSim/Mokka, the thesis txt."""

from __future__ import annotations

import builtins
import csv
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest
from armcap._cli import main
from armcap.datasets import (
    TOPIC_ARM_ANGLE,
    TOPIC_KINECT_FRAMES,
    TOPIC_TCP,
    ArmAngle,
    DatasetError,
    DatasetWriter,
    KinectFrame,
    Tcp,
    export_dataset,
    session_metadata,
)

T0 = 7_000_000_000
DT = 33_000_000
N = 12


def _file(path: Path) -> tuple[Path, npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    rng = np.random.default_rng(3)
    joints = rng.normal(size=(N, 25, 3))
    joints[4, 11] = np.nan  # HandRight missing in frame 4
    tcp = rng.normal(size=(N, 3))
    with DatasetWriter(
        path, metadata=session_metadata(subject="s7", task="reach"), fsync=False
    ) as w:
        for i in range(N):
            t = T0 + i * DT
            k = KinectFrame(device_time_ns=100 + i, frame_index=i)
            k.bodies.add(
                body_id=1, positions_m=joints[i].ravel().tolist(), tracking_state=bytes([2] * 25)
            )
            w.write(TOPIC_KINECT_FRAMES, k, log_time_ns=t)
            w.write(
                TOPIC_TCP,
                Tcp(time_ns=t, position_m=tcp[i].tolist(), quat_wxyz=[1, 0, 0, 0], valid=i != 2),
                log_time_ns=t,
            )
            if i != 5:  # one arm angle missing
                w.write(
                    TOPIC_ARM_ANGLE,
                    ArmAngle(time_ns=t, arm_angle_rad=0.1 * i, valid=True, reference="human"),
                    log_time_ns=t,
                )
    return path, joints, tcp


def test_csv_tables_round_trip(tmp_path: Path) -> None:
    src, joints, tcp = _file(tmp_path / "s.mcap")
    written = export_dataset(src, "csv", tmp_path / "out")
    names = sorted(p.name for p in written)
    assert names == ["s.derived_arm_angle.csv", "s.derived_tcp.csv", "s.kinect_frames.csv"]
    with (tmp_path / "out" / "s.kinect_frames.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == N
    assert float(rows[3]["HandRight_y"]) == joints[3, 11, 1]  # repr: exact
    assert rows[4]["HandRight_x"] == "NaN"
    assert float(rows[1]["time_s"]) == pytest.approx(DT / 1e9)
    with (tmp_path / "out" / "s.derived_tcp.csv").open() as f:
        tcp_rows = list(csv.DictReader(f))
    assert [float(r["position_m_z"]) for r in tcp_rows] == tcp[:, 2].tolist()
    assert [r["valid"] for r in tcp_rows][:3] == ["1", "1", "0"]


def test_npz_and_parquet_tables(tmp_path: Path) -> None:
    src, joints, tcp = _file(tmp_path / "s.mcap")
    export_dataset(src, "npz", tmp_path)
    with np.load(tmp_path / "s.kinect_frames.npz", allow_pickle=False) as data:
        np.testing.assert_array_equal(data["ElbowRight_z"], joints[:, 9, 2])
        assert data["log_time_ns"].dtype == np.int64
    pq = pytest.importorskip("pyarrow.parquet")
    export_dataset(src, "parquet", tmp_path)
    table = pq.read_table(tmp_path / "s.derived_tcp.parquet")
    np.testing.assert_array_equal(table.column("position_m_x").to_numpy(), tcp[:, 0])


def test_parquet_without_pyarrow_says_how_to_install(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    src, _, _ = _file(tmp_path / "s.mcap")
    real_import = builtins.__import__

    def no_pyarrow(name: str, *args: Any, **kwargs: Any) -> ModuleType:
        if name.startswith("pyarrow"):
            raise ImportError("No module named 'pyarrow'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_pyarrow)
    with pytest.raises(DatasetError, match=r"pip install 'armcap\[export\]'"):
        export_dataset(src, "parquet", tmp_path / "p")
    assert not list((tmp_path / "p").glob("*.parquet"))


def test_trc_layout_units_and_missing_markers(tmp_path: Path) -> None:
    src, joints, _ = _file(tmp_path / "s.mcap")
    (trc,) = export_dataset(src, "trc", tmp_path)
    lines = trc.read_text().split("\n")
    assert lines[0] == "PathFileType\t4\t(X/Y/Z)\ts.trc"
    assert lines[1].split("\t")[:5] == [
        "DataRate",
        "CameraRate",
        "NumFrames",
        "NumMarkers",
        "Units",
    ]
    rate, _, frames, markers, units = lines[2].split("\t")[:5]
    assert float(rate) == pytest.approx(1e9 / DT, rel=1e-4) and (frames, markers, units) == (
        "12",
        "25",
        "mm",
    )
    header = lines[3].split("\t")
    assert header[:3] == ["Frame#", "Time", "SpineBase"] and header[2 + 3 * 11] == "HandRight"
    assert lines[4].split("\t")[2:5] == ["X1", "Y1", "Z1"]
    assert lines[5] == ""
    row4 = lines[6 + 4].split("\t")
    assert row4[0] == "5" and float(row4[1]) == pytest.approx(4 * DT / 1e9)
    assert row4[2 + 3 * 11 : 5 + 3 * 11] == ["", "", ""]  # NaN -> empty
    assert float(row4[2]) == pytest.approx(joints[4, 0, 0] * 1000, abs=1e-6)
    export_dataset(src, "trc", tmp_path / "m", trc_units="m")
    metres = (tmp_path / "m" / "s.trc").read_text().split("\n")
    assert metres[2].split("\t")[4] == "m"
    assert float(metres[6].split("\t")[2]) == pytest.approx(joints[0, 0, 0], abs=1e-6)


def test_thesis_txt_layout(tmp_path: Path) -> None:
    src, _, tcp = _file(tmp_path / "s.mcap")
    assert main(["dataset", "export", str(src), "--format", "txt", "--out-dir", str(tmp_path)]) == 0
    lines = (tmp_path / "s.txt").read_text().splitlines()
    comments = [ln for ln in lines if ln.startswith("#")]
    assert comments[-1] == "# t_s x_m y_m z_m qw qx qy qz arm_angle_rad"
    assert "subject: s7" in comments[1]
    rows = np.array([[float(v) for v in ln.split()] for ln in lines if not ln.startswith("#")])
    assert rows.shape == (N, 9)
    np.testing.assert_allclose(rows[:, 0], np.arange(N) * DT / 1e9)
    np.testing.assert_allclose(rows[0, 1:4], tcp[0], rtol=1e-8)
    assert np.isnan(rows[2, 1:8]).all()  # invalid TCP frame
    assert np.isnan(rows[5, 8]) and rows[6, 8] == pytest.approx(0.6)


def test_cli_export_json_lists_the_files(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import json

    src, _, _ = _file(tmp_path / "s.mcap")
    out = tmp_path / "csv"
    assert main(["dataset", "export", str(src), "--format", "csv", "--out-dir", str(out),
                 "--json"]) == 0  # fmt: skip
    data = json.loads(capsys.readouterr().out)
    assert data["format"] == "csv" and data["written"]
    assert sorted(data["written"]) == sorted(str(p) for p in out.iterdir())
    assert data["not_exported"] == []


def test_another_tools_topic_is_named_as_not_exported(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    add_json_topic: Callable[[Path, Path, str], Path],
) -> None:
    src, _, _ = _file(tmp_path / "s.mcap")
    notes = add_json_topic(src, tmp_path / "notes.mcap", "/notes")
    assert main(["dataset", "export", str(notes), "--format", "npz", "--out-dir",
                 str(tmp_path / "npz")]) == 0  # fmt: skip
    out = capsys.readouterr().out
    assert "not exported: /notes (not armcap topics)" in out
    assert not any("notes.notes" in p.name for p in (tmp_path / "npz").iterdir())


def test_cli_export_to_a_folder_that_is_a_file_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    src, _, _ = _file(tmp_path / "s.mcap")
    taken = tmp_path / "export"
    taken.write_bytes(b"")
    code = main(["dataset", "export", str(src), "--format", "csv", "--out-dir", str(taken)])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    assert f"{taken}: exists and is not a folder" in err


def test_txt_without_tcp_and_unknown_format(tmp_path: Path) -> None:
    path = tmp_path / "k.mcap"
    with DatasetWriter(path, fsync=False) as w:
        w.write(TOPIC_KINECT_FRAMES, KinectFrame(frame_index=0), log_time_ns=1)
    with pytest.raises(DatasetError, match="txt export needs '/derived/tcp'"):
        export_dataset(path, "txt", tmp_path)
    with pytest.raises(DatasetError, match="unknown export format 'xls'"):
        export_dataset(path, "xls", tmp_path)  # type: ignore[arg-type]


def test_mat_file_has_a_struct_per_topic_and_the_metadata(tmp_path: Path) -> None:
    """Matlab's ``load`` of the .mat gives one struct of column vectors per topic; the
    values are the tables' own, NaN kept, int64 time stamps exact."""
    from armcap.datasets import DatasetReader, topic_tables
    from scipy.io import loadmat

    src, joints, tcp = _file(tmp_path / "s.mcap")
    (out,) = export_dataset(src, "mat", tmp_path / "m")
    assert out.name == "s.mat"
    mat = loadmat(out, squeeze_me=False, struct_as_record=True)
    with DatasetReader(src) as reader:
        tables = topic_tables(reader)
    for topic, table in tables.items():
        struct = mat[topic.strip("/").replace("/", "_")][0, 0]
        for column, values in table.items():
            got = struct[column]
            assert got.shape == (len(values), 1), (topic, column)
            np.testing.assert_array_equal(got[:, 0], values)
            assert got.dtype == np.asarray(values).dtype, (topic, column)
    kinect = mat["kinect_frames"][0, 0]
    assert np.isnan(kinect["HandRight_x"][4, 0])
    np.testing.assert_array_equal(mat["derived_tcp"][0, 0]["position_m_y"][:, 0], tcp[:, 1])
    session = mat["metadata"][0, 0]["armcap_session"][0, 0]  # "armcap.session"
    assert str(session["subject"][0]) == "s7" and str(session["task"][0]) == "reach"


def test_matlab_names_are_identifiers() -> None:
    from armcap.datasets._export import _matlab_name

    taken: set[str] = set()
    assert _matlab_name("body2frame_03", taken) == "body2frame_03"
    assert _matlab_name("3d-pos.x", taken) == "x3d_pos_x"
    assert _matlab_name("3d pos x", taken) == "x3d_pos_x_1"  # unique
    long = _matlab_name("a" * 80, taken)
    assert len(long) == 63 and _matlab_name("a" * 80, taken) == "a" * 61 + "_1"


def _csv_cell_by_cell(table: dict[str, np.ndarray], out: Path) -> None:
    """The CSV as the csv module writes it cell by cell (the writer's reference)."""
    with out.open("w", newline="", encoding="utf-8") as f:
        writer = csv.writer(f)
        writer.writerow(list(table))
        for i in range(len(next(iter(table.values())))):
            row = []
            for values in table.values():
                v = values[i]
                if isinstance(v, float | np.floating):
                    row.append("NaN" if v != v else repr(float(v)))
                elif isinstance(v, bytes):
                    row.append(v.decode())
                else:
                    row.append(str(v.item() if isinstance(v, np.generic) else v))
            writer.writerow(row)


@pytest.mark.parametrize("with_text", [False, True])
def test_csv_writer_matches_cell_by_cell(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, with_text: bool
) -> None:
    from armcap.datasets import _export

    monkeypatch.setattr(_export, "_CSV_BLOCK_ROWS", 4)  # rows across several blocks
    rng = np.random.default_rng(5)
    n = 11
    x = rng.normal(size=n) * 10.0 ** rng.integers(-12, 12, size=n)
    x[[2, 7]] = np.nan
    x[3], x[4] = np.inf, -0.0
    table: dict[str, np.ndarray] = {
        "log_time_ns": np.arange(n, dtype=np.int64) * 33_000_000 + 2**62,
        "x": x,
        "x32": rng.normal(size=n).astype(np.float32),
        "state": rng.integers(0, 3, size=n).astype(np.uint8),
        "valid": rng.random(n) > 0.5,
    }
    if with_text:
        table["label"] = np.array(["reach, fast", 'say "hi"', "", "line\nbreak"] * 3)[:n]
    _export._write_csv(table, tmp_path / "fast.csv")
    _csv_cell_by_cell(table, tmp_path / "ref.csv")
    assert (tmp_path / "fast.csv").read_bytes() == (tmp_path / "ref.csv").read_bytes()
    with (tmp_path / "fast.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert [float(r["x"]) for r in rows][:2] == x[:2].tolist()  # shortest repr, exact
    assert rows[2]["x"] == "NaN" and rows[3]["x"] == "inf"
    if with_text:
        assert [r["label"] for r in rows[:4]] == ["reach, fast", 'say "hi"', "", "line\nbreak"]


def _fused_file(path: Path, joints_per_message: list[int]) -> Path:
    from armcap.datasets import TOPIC_FUSED_JOINTS, FusedJoints

    with DatasetWriter(path, metadata=session_metadata(subject="s7"), fsync=False) as w:
        for i, n_joints in enumerate(joints_per_message):
            t = T0 + i * DT
            message = FusedJoints(
                time_ns=t,
                positions_m=[0.001 * (i + k) for k in range(3 * n_joints)],
                frame="kinect",
            )
            if i != 1:  # message 1 without confidence and flags (an older file)
                message.confidence.extend([0.5] * n_joints)
                message.flags = bytes([1] * n_joints)
            w.write(TOPIC_FUSED_JOINTS, message, log_time_ns=t)
    return path


def test_fused_table_columns_and_missing_fields(tmp_path: Path) -> None:
    from armcap.datasets import TOPIC_FUSED_JOINTS, DatasetReader, topic_tables

    with DatasetReader(_fused_file(tmp_path / "f.mcap", [25, 25, 25])) as reader:
        table = topic_tables(reader)[TOPIC_FUSED_JOINTS]
    assert list(table)[:6] == [
        "log_time_ns", "time_s", "time_ns", "SpineBase_x", "SpineBase_y", "SpineBase_z"
    ]  # fmt: skip
    np.testing.assert_array_equal(table["time_ns"], T0 + DT * np.arange(3))
    assert table["HandRight_y"].tolist() == [0.001 * (i + 3 * 11 + 1) for i in range(3)]
    np.testing.assert_array_equal(table["HandRight_confidence"], [0.5, np.nan, 0.5])
    assert table["HandRight_flags"].tolist() == [1, 0, 1]


def test_fused_table_with_changing_joint_count_names_the_message(tmp_path: Path) -> None:
    from armcap.datasets import DatasetReader, topic_tables

    path = _fused_file(tmp_path / "f.mcap", [25, 25, 24])
    with (
        DatasetReader(path) as reader,
        pytest.raises(DatasetError, match=r"'/fused/joints': message 2 has 72 position"),
    ):
        topic_tables(reader)
