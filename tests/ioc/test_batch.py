"""Batch IOC over a synthetic dataset root: sequential, 2 local workers, Dask, failures, resume.

The root holds optimal motions of the human model with known weights (the thesis's YuMi cost),
written as processed datasets, so the truth is exact: s1 (two reaches), s2 (one reach), and s3
whose reach is 2.5 times too long for the arm (a segment that must fail, with its reason).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path
from typing import Literal, TypedDict

import numpy as np
import pytest
from armcap.configs import IocConfig
from armcap.datasets import Catalog, read_ioc_fit
from armcap.ioc import (
    BatchError,
    ReferenceMotion,
    TcpTarget,
    arm_model_functions,
    prepare_ocp,
    run_batch,
    write_motion_dataset,
)
from armcap.ioc._batch import fit_task_payload

THESIS = {"time": 1.0, "energy": 0.02, "geodesic": 0.97, "hand_acceleration": 0.52}
START = dict(THESIS, hand_acceleration=0.52 * 1.3)
CONFIG = IocConfig(
    model="human",
    n_knots=10,
    human_reference_orientation=True,
    reference_samples=20,
    fit_max_evals=14,
    fit_xtol_log=2e-2,
)


class _FitOptions(TypedDict):
    free: tuple[str, ...]
    initial: dict[str, float]
    method: Literal["bobyqa", "cobyla", "cobyla+bobyqa", "lm"]


FIT: _FitOptions = {"free": ("hand_acceleration",), "initial": START, "method": "cobyla"}
CONFIG_TOML = """[ioc]
model = "human"
n_knots = 10
human_reference_orientation = true
reference_samples = 20
fit_max_evals = 14
fit_xtol_log = 0.02
"""


@pytest.fixture(scope="module")
def source(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("source")
    fns = arm_model_functions(CONFIG)
    ocp = prepare_ocp(fns, config=CONFIG)
    q0 = fns.natural_q_rad
    moves = {
        "s1": [[-20, 20, 10, 30, 0, 0, 0], [-10, 25, 0, 40, 0, 0, 0]],
        "s2": [[15, 10, -10, 25, 0, 0, 0]],
        "s3": [[-20, 20, 10, 30, 0, 0, 0]],
    }
    for subject, dqs in moves.items():
        results = []
        for dq in dqs:
            end = TcpTarget.from_joints(fns, q0 + np.deg2rad(dq))
            result = ocp.solve(TcpTarget.from_joints(fns, q0), end, THESIS)
            assert result.converged, result.message
            results.append(result)
        # s3 is written as if the subject's arm were 2.5 times the model's: unreachable
        cfg = CONFIG if subject != "s3" else IocConfig(model="human", human_reference_scale=0.4)
        (root / subject).mkdir()
        write_motion_dataset(
            root / subject / "reach.mcap", results, fns, cfg, subject=subject, task="reach"
        )
    return root


def _copy(source: Path, dest: Path) -> Path:
    for mcap in source.rglob("*.mcap"):
        target = dest / mcap.relative_to(source)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(mcap, target)
    return dest


def _weights(summary_or_root: Path) -> dict[str, float]:
    with Catalog(summary_or_root) as cat:
        return {
            f"{r.session}#{r.seg_index}": r.weights["hand_acceleration"]
            for r in cat.ioc_results(model="human")
            if r.status == "converged"
        }


@pytest.fixture(scope="module")
def sequential(source: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = _copy(source, tmp_path_factory.mktemp("sequential"))
    summary = run_batch(root, config=CONFIG, workers=1, **FIT)
    assert summary.total == 4 and summary.skipped == 0 and not summary.interrupted
    return root


@pytest.mark.slow
def test_sequential_batch_recovers_weights_and_fills_the_catalog(sequential: Path) -> None:
    with Catalog(sequential) as cat:
        rows = {f"{r.session}#{r.seg_index}": r for r in cat.ioc_results()}
    assert sorted(rows) == [
        "s1/reach.mcap#0",
        "s1/reach.mcap#1",
        "s2/reach.mcap#0",
        "s3/reach.mcap#0",
    ]
    failed = rows.pop("s3/reach.mcap#0")
    assert failed.status == "failed" and "unreachable" in failed.reason
    for key, row in rows.items():
        assert row.status == "converged", (key, row.reason)
        assert row.weights["hand_acceleration"] == pytest.approx(0.52, rel=0.05)
        assert row.weights["geodesic"] == 0.97  # fixed weights stay
        assert row.model == "human" and row.cost is not None
        summary = (sequential / row.result_path).read_text()
        assert '"identifiability"' in summary
        fit = read_ioc_fit(sequential / row.result_path.replace(".json", ".npz"))
        # the model's motion matches the reference (exact synthetic truth) to well under 1 mm
        ref_end = fit.reference_tcp_positions_m[-1]
        np.testing.assert_allclose(fit.model_tcp_positions_m[-1], ref_end, atol=1e-6)
        assert abs(fit.model_duration_s - fit.reference_duration_s) < 0.01
    assert (sequential / failed.result_path).is_file()
    assert not list(sequential.rglob(".*.tmp")) and not list(sequential.rglob(".*.json"))
    # written atomically, yet readable as a plain write would leave them (not mkstemp's 0o600)
    umask = os.umask(0o022)
    os.umask(umask)
    results = list((sequential / "ioc").rglob("*.*"))
    assert len(results) >= 2
    for result in results:
        assert result.stat().st_mode & 0o777 == 0o666 & ~umask, result


@pytest.mark.slow
def test_second_run_skips_everything(sequential: Path) -> None:
    before = {p: p.stat().st_mtime_ns for p in (sequential / "ioc").rglob("*.json")}
    summary = run_batch(sequential, config=CONFIG, workers=1, **FIT)
    assert summary.outcomes == () and summary.skipped == summary.total == 4
    assert {p: p.stat().st_mtime_ns for p in (sequential / "ioc").rglob("*.json")} == before


@pytest.mark.slow
def test_two_local_workers_give_the_sequential_results(
    source: Path, sequential: Path, tmp_path: Path
) -> None:
    root = _copy(source, tmp_path)
    summary = run_batch(root, config=CONFIG, workers=2, **FIT)
    assert len(summary.outcomes) == 4 and summary.failed == 1
    assert _weights(root) == pytest.approx(_weights(sequential), rel=1e-6)


@pytest.mark.slow
def test_dask_local_cluster_gives_the_sequential_results(
    source: Path, sequential: Path, tmp_path: Path
) -> None:
    distributed = pytest.importorskip("distributed")
    root = _copy(source, tmp_path)
    with distributed.LocalCluster(
        processes=True,
        n_workers=2,
        threads_per_worker=1,
        host="127.0.0.1",
        dashboard_address=None,
    ) as cluster:
        summary = run_batch(
            root,
            config=CONFIG,
            scheduler=cluster.scheduler_address,
            **FIT,
        )
    assert len(summary.outcomes) == 4 and summary.failed == 1
    failed = [o for o in summary.outcomes if o.status == "failed"]
    assert failed[0].key == "s3/reach.mcap#0" and "unreachable" in failed[0].reason
    assert _weights(root) == pytest.approx(_weights(sequential), rel=1e-6)


def _rows(root: Path) -> list[tuple[str, int, str, str]]:
    for _ in range(50):
        try:
            db = sqlite3.connect(root / "catalog.sqlite", timeout=5)
            try:
                return db.execute(
                    "SELECT session, seg_index, status, result_path FROM ioc_results"
                ).fetchall()
            finally:
                db.close()
        except sqlite3.OperationalError:  # the table is being created
            time.sleep(0.1)
    return []


@pytest.mark.slow
def test_interrupted_batch_resumes_without_redoing_finished_fits(
    source: Path, sequential: Path, tmp_path: Path
) -> None:
    root = _copy(source, tmp_path / "root")
    # two more copies of s1's two reaches: 8 fits, so that several are still to come when
    # the first one lands and the interrupt cannot arrive after the last (a loaded machine)
    for extra in ("s4", "s5"):
        (root / extra).mkdir()
        shutil.copy2(root / "s1" / "reach.mcap", root / extra / "reach.mcap")
    n_fits = 8
    cfg = tmp_path / "ioc.toml"
    cfg.write_text(CONFIG_TOML)
    cmd = [
        sys.executable,
        "-m",
        "armcap",
        "ioc",
        "batch",
        str(root),
        "--config",
        str(cfg),
        "--workers",
        "2",
        "--free",
        "hand_acceleration",
        "--weights",
        f"hand_acceleration={START['hand_acceleration']}",
        "--method",
        "cobyla",
        "--no-progress",
    ]
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,
        text=True,
        # SIGINT at its default, as in a terminal, even if this test runs with it ignored
        # (a background job), which the child would inherit and Python leave ignored
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            if any(r[2] == "converged" for r in _rows(root)):
                break
            time.sleep(0.2)
        assert proc.poll() is None, "the batch finished before it could be interrupted"
        os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C reaches the whole foreground group
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, (out, err)
    assert "run the same command again to resume" in err
    finished = _rows(root)
    assert 1 <= len(finished) < n_fits
    for *_, result_path in finished:
        assert (root / result_path).is_file()  # every catalogued fit has its files
    assert not list(root.rglob(".*.tmp"))
    mtimes = {r[3]: (root / r[3]).stat().st_mtime_ns for r in finished}

    summary = run_batch(root, config=CONFIG, workers=1, **FIT)
    assert summary.skipped == len(finished)
    redone = {o.key for o in summary.outcomes}
    assert redone.isdisjoint({f"{s}#{i}" for s, i, _, _ in finished})
    assert {r[3]: (root / r[3]).stat().st_mtime_ns for r in finished} == mtimes
    assert len(_rows(root)) == n_fits
    weights, expected = _weights(root), _weights(sequential)
    for extra in ("s4", "s5"):  # the copies' fits are s1's
        expected.update({k.replace("s1", extra, 1): v for k, v in expected.items() if "s1" in k})
    assert weights == pytest.approx(expected, rel=1e-6)


def test_exception_while_fitting_is_a_failed_result() -> None:
    bad = ReferenceMotion(np.linspace(0, 1, 3), np.full((3, 3), np.nan), np.zeros(3), 1.0)
    cfg = IocConfig(model="human", n_knots=5)
    payload = fit_task_payload([bad], cfg, ("hand_acceleration",), THESIS, "cobyla")
    assert payload["status"] == "failed"
    assert payload["reason"].startswith("ValueError: position_m")
    assert payload["references"] == []


def test_batch_without_segments_is_an_error(tmp_path: Path) -> None:
    with pytest.raises(BatchError, match="no segments in the catalog"):
        run_batch(tmp_path, config=CONFIG)
    with pytest.raises(ValueError, match="workers"):
        run_batch(tmp_path, config=CONFIG, workers=0)


@pytest.mark.slow
def test_cli_json_summary_of_a_retried_failure(
    sequential: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from armcap._cli import main

    root = tmp_path / "root"
    shutil.copytree(sequential, root)
    cfg = tmp_path / "ioc.toml"
    cfg.write_text(CONFIG_TOML)
    code = main(["ioc", "batch", str(root), "--config", str(cfg), "--workers", "1",
                 "--free", "hand_acceleration", "--method", "cobyla", "--retry-failed",
                 "--no-progress", "--json"])  # fmt: skip
    captured = capsys.readouterr()
    assert code == 1  # the unreachable s3 fails again
    summary = json.loads(captured.out)
    assert (summary["total"], summary["skipped"], summary["failed"]) == (4, 3, 1)
    (outcome,) = summary["outcomes"]
    assert outcome["key"] == "s3/reach.mcap#0" and outcome["status"] == "failed"
    assert "unreachable" in outcome["reason"] and outcome["segments"] == [["s3/reach.mcap", 0]]


@pytest.mark.slow
def test_sessions_the_catalog_lists_as_corrupt_are_named(
    sequential: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Before: the batch said nothing of them; only 'dataset ls' showed them as corrupt.
    from armcap._cli import main

    root = tmp_path / "root"
    shutil.copytree(sequential, root)
    (root / "s9").mkdir()
    (root / "s9" / "broken.mcap").write_bytes(b"\x89MCAP0\r\n" + bytes(100))
    summary = run_batch(root, config=CONFIG, workers=1, **FIT)
    assert summary.unreadable == ("s9/broken.mcap",) and summary.skipped == summary.total == 4
    assert summary.to_json()["unreadable"] == ["s9/broken.mcap"]
    cfg = tmp_path / "ioc.toml"
    cfg.write_text(CONFIG_TOML)
    code = main(["ioc", "batch", str(root), "--config", str(cfg), "--workers", "1",
                 "--free", "hand_acceleration", "--method", "cobyla", "--no-progress"])  # fmt: skip
    out = capsys.readouterr().out
    assert code == 0 and "this run: nothing new" in out  # every fit done before
    assert "not fitted: 1 session that the catalog lists as corrupt (s9/broken.mcap;" in out
