"""IOC fit files and their Rerun view: model against reference on normalised time."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pytest
from armcap.datasets import (
    IocFitTrajectories,
    ViewError,
    ioc_fit_from_csv,
    read_ioc_fit,
    save_view,
    write_ioc_fit,
)
from rerun.chunk import RrdReader


def _min_jerk(t_s: np.ndarray, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    s = t_s / t_s[-1]
    blend = 10 * s**3 - 15 * s**4 + 6 * s**5
    out: np.ndarray = start + blend[:, None] * (end - start)
    return out


def _fit(k: int = 41, m: int = 57) -> IocFitTrajectories:
    start, end = np.array([0.3, -0.2, 0.1]), np.array([0.45, 0.1, 0.25])
    t_model = np.linspace(0.0, 1.2, k)
    t_ref = np.linspace(0.0, 1.35, m)
    model = _min_jerk(t_model, start, end)
    ref = _min_jerk(t_ref, start, end) + 0.01 * np.sin(np.linspace(0, np.pi, m))[:, None]
    shoulder = np.zeros((k, 3))
    elbow = np.tile([0.0, -0.28, 0.0], (k, 1))
    chain = np.stack([shoulder, elbow, model], axis=1)
    return IocFitTrajectories(
        model_t_s=t_model,
        model_tcp_positions_m=model,
        reference_t_s=t_ref,
        reference_tcp_positions_m=ref,
        model_arm_angle_rad=np.linspace(0.2, 0.5, k),
        reference_arm_angle_rad=np.linspace(0.25, 0.45, m),
        model_arm_points_m=chain,
        model_q_rad=np.zeros((k, 7)),
        joint_names=tuple(f"q{i}" for i in range(7)),
        weights={"jerk": 0.7, "energy": 0.3},
        converged=True,
        message="Solve_Succeeded",
        label="dataset.mcap segment 3",
    )


def test_fit_file_round_trip(tmp_path: Path) -> None:
    fit = _fit()
    path = write_ioc_fit(tmp_path / "fit", fit)
    assert path.name == "fit.npz"
    back = read_ioc_fit(path)
    for name in (
        "model_t_s",
        "model_tcp_positions_m",
        "reference_t_s",
        "reference_tcp_positions_m",
        "model_arm_angle_rad",
        "reference_arm_angle_rad",
        "model_arm_points_m",
        "model_q_rad",
    ):
        np.testing.assert_array_equal(getattr(back, name), getattr(fit, name))
    assert back.reference_tcp_rotations is None
    assert dict(back.weights) == {"jerk": 0.7, "energy": 0.3}
    assert back.joint_names == fit.joint_names and back.label == fit.label
    assert back.converged and back.message == "Solve_Succeeded"
    assert back.model_duration_s == pytest.approx(1.2)
    assert not back.model_t_s.flags.writeable


def test_fit_records_check_shapes() -> None:
    fit = _fit()
    with pytest.raises(ValueError, match=r"model_tcp_positions_m: expected shape \(41, 3\)"):
        IocFitTrajectories(
            model_t_s=fit.model_t_s,
            model_tcp_positions_m=fit.model_tcp_positions_m[:-1],
            reference_t_s=fit.reference_t_s,
            reference_tcp_positions_m=fit.reference_tcp_positions_m,
        )
    with pytest.raises(ValueError, match="reference_t_s: expected >= 2 increasing"):
        IocFitTrajectories(
            model_t_s=fit.model_t_s,
            model_tcp_positions_m=fit.model_tcp_positions_m,
            reference_t_s=fit.reference_t_s[::-1],
            reference_tcp_positions_m=fit.reference_tcp_positions_m,
        )


def test_foreign_and_incomplete_fit_files_are_refused(tmp_path: Path) -> None:
    other = tmp_path / "other.npz"
    np.savez(other, x=np.zeros(3))
    with pytest.raises(ViewError, match=r"other\.npz: not an armcap IOC fit: entry 'format'"):
        read_ioc_fit(other)
    partial = tmp_path / "partial.npz"
    np.savez(partial, format=np.array("armcap.ioc_fit"), version=np.array(1), model_t_s=[0.0, 1.0])
    with pytest.raises(ViewError, match="lacks the entries model_tcp_positions_m"):
        read_ioc_fit(partial)
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"not a zip file")
    # Before: numpy's "This file contains pickled (object) data" for any non-zip file.
    with pytest.raises(ViewError, match=r"garbage\.npz: not a NumPy \.npz file \(not a zip"):
        read_ioc_fit(garbage)
    array = tmp_path / "array.npz"
    with open(array, "wb") as f:  # a .npy saved under an .npz name
        np.save(f, np.zeros(3))
    with pytest.raises(ViewError, match=r"array\.npz: not a NumPy \.npz file \(not a zip"):
        read_ioc_fit(array)
    with pytest.raises(ViewError, match=r"gone\.npz: not a NumPy \.npz file \(no such file"):
        read_ioc_fit(tmp_path / "gone.npz")


def _temporal(
    path: Path,
) -> tuple[dict[str, dict[str, list[Any]]], dict[str, dict[str, list[Any]]]]:
    static: dict[str, dict[str, list[Any]]] = {}
    temporal: dict[str, dict[str, list[Any]]] = {}
    for chunk in RrdReader(path).stream():
        batch = chunk.to_record_batch()
        target = static if chunk.is_static else temporal
        cols = target.setdefault(chunk.entity_path.lstrip("/"), {})
        for name in batch.schema.names[1:]:
            col = batch.column(batch.schema.names.index(name))
            if pa.types.is_duration(col.type) or pa.types.is_timestamp(col.type):
                col = col.cast(pa.int64())
            cols.setdefault(name, []).extend(col.to_pylist())
    return static, temporal


def test_view_of_a_fit_lines_model_and_reference_up(tmp_path: Path) -> None:
    fit = _fit()
    path = write_ioc_fit(tmp_path / "reach3.npz", fit)
    out, contents = save_view([path], tmp_path / "fit.rrd")
    assert contents.ioc_roots == ["ioc/reach3"] and not contents.has_world
    static, temporal = _temporal(out)
    root = "ioc/reach3"
    # static paths: the whole model and reference TCP paths
    model_path = np.array(static[f"{root}/model/tcp_path"]["LineStrips3D:strips"][0][0])
    np.testing.assert_allclose(model_path, fit.model_tcp_positions_m, rtol=0, atol=1e-6)
    ref_path = np.array(static[f"{root}/reference/tcp_path"]["LineStrips3D:strips"][0][0])
    assert ref_path.shape == (57, 3)
    # moving points and the arm on both timelines; progress runs 0..1000 for both
    for side, k in (("model", 41), ("reference", 57)):
        cols = temporal[f"{root}/{side}/tcp"]
        assert len(cols["Points3D:positions"]) == k
        assert min(cols["ioc_progress"]) == 0 and max(cols["ioc_progress"]) == 1000
        assert max(cols["ioc_time"]) == round(1e9 * getattr(fit, f"{side}_duration_s"))
        for q in ("tcp_x", "tcp_y", "tcp_z", "tcp_speed", "arm_angle"):
            assert len(temporal[f"{root}/series/{q}/{side}"]["Scalars:scalars"]) == k
    arm = temporal[f"{root}/model/arm"]
    assert len(arm["LineStrips3D:strips"]) == 41
    assert len(arm["LineStrips3D:strips"][0][0]) == 3  # shoulder, elbow, TCP
    # the TCP speed is rest to rest: ~0 at both ends, peak in the middle
    speed = np.array([v[0] for v in temporal[f"{root}/series/tcp_speed/model"]["Scalars:scalars"]])
    order = np.argsort(temporal[f"{root}/series/tcp_speed/model"]["ioc_progress"])
    speed = speed[order]
    assert speed[0] < 0.05 * speed.max() and speed[-1] < 0.05 * speed.max()
    assert 15 <= int(np.argmax(speed)) <= 25
    text = static[f"{root}/info"]["TextDocument:text"][0][0]
    assert "converged" in text and "jerk 0.7" in text


def test_fit_next_to_a_session_gets_its_own_tab(tmp_path: Path) -> None:
    from armcap.capture import frame_to_message, generate_session
    from armcap.configs import SyntheticConfig
    from armcap.datasets import DatasetWriter

    session = generate_session(SyntheticConfig(duration_s=1.0, seed=2))
    mcap = tmp_path / "s.mcap"
    with DatasetWriter(mcap, fsync=False) as w:
        for frame in session.kinect_source().frames():
            assert frame.host_time_ns is not None
            w.write(*frame_to_message(frame), log_time_ns=frame.host_time_ns)
    fit = write_ioc_fit(tmp_path / "f.npz", _fit())
    out, contents = save_view([fit, mcap], tmp_path / "both.rrd")
    assert contents.has_world and contents.ioc_roots == ["ioc/f"]
    _, temporal = _temporal(out)
    assert "world/kinect/skeleton" in temporal and "ioc/f/model/tcp" in temporal


def test_model_csv_against_a_reference_csv(data_dir: Path, tmp_path: Path) -> None:
    from armcap._cli import main

    folder = data_dir / "ioc-trajectories"
    model, ref = folder / "model.csv", folder / "reference.csv"
    fit = ioc_fit_from_csv(model, ref)
    n_model = len(model.read_text().splitlines()) - 1
    assert fit.model_t_s.shape == (n_model,) and fit.model_q_rad is not None
    assert fit.model_q_rad.shape == (n_model, 7)
    assert fit.model_duration_s == pytest.approx(1.014, abs=1e-3)
    assert fit.reference_duration_s == pytest.approx(2.384, abs=1e-3)
    # same start and end poses, different paths in between
    np.testing.assert_allclose(
        fit.model_tcp_positions_m[[0, -1]], fit.reference_tcp_positions_m[[0, -1]], atol=1e-4
    )
    rot = fit.model_tcp_rotations
    assert rot is not None
    np.testing.assert_allclose(
        rot @ rot.transpose(0, 2, 1), np.broadcast_to(np.eye(3), rot.shape), atol=1e-6
    )
    np.testing.assert_allclose(np.linalg.det(rot), 1.0, atol=1e-6)
    out = tmp_path / "csv.rrd"
    assert main(["view", str(model), "--reference", str(ref), "--save", str(out)]) == 0
    static, temporal = _temporal(out)
    frames = temporal["ioc/model/model/tcp_frame"]
    assert len(frames["Transform3D:translation"]) == n_model
    assert max(frames["ioc_progress"]) == 1000
    assert "ioc/model/reference/tcp_frame" in temporal
    assert "TransformAxes3D:axis_length" in static["ioc/model/model/tcp_frame"]


def test_model_csv_needs_a_reference_and_the_columns(data_dir: Path, tmp_path: Path) -> None:
    model = data_dir / "ioc-trajectories" / "model.csv"
    with pytest.raises(ViewError, match=r"model\.csv: a model trajectory CSV is shown against"):
        save_view([model], tmp_path / "x.rrd")
    bad = tmp_path / "bad.csv"
    bad.write_text("t_s,tcp_x_m\n0,1\n1,2\n")
    with pytest.raises(
        ViewError, match=r"bad\.csv: trajectory CSV lacks the column\(s\) 'tcp_y_m', 'tcp_z_m'"
    ):
        ioc_fit_from_csv(bad, model)


def test_recording_ids_differ_between_files_of_the_same_name(tmp_path: Path) -> None:
    from armcap.datasets._view import recording_id_of

    a, b = tmp_path / "a" / "fit.npz", tmp_path / "b" / "fit.npz"
    a.parent.mkdir()
    b.parent.mkdir()
    write_ioc_fit(a, _fit())
    write_ioc_fit(b, _fit(k=30))
    assert recording_id_of([a]) == recording_id_of([a])
    assert recording_id_of([a]) != recording_id_of([b])
    out, _ = save_view([a], tmp_path / "a.rrd")
    (entry,) = RrdReader(out).recordings()
    assert entry.recording_id == recording_id_of([a])
