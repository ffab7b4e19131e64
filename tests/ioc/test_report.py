"""The batch report: shared-weight fits per subject, spread across repetitions, failures, CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from armcap._cli import main
from armcap.configs import IocConfig
from armcap.datasets import CATALOG_NAME, Catalog
from armcap.ioc import (
    TcpTarget,
    arm_model_functions,
    batch_report,
    format_report,
    prepare_ocp,
    run_batch,
    write_motion_dataset,
)

THESIS = {"time": 1.0, "energy": 0.02, "geodesic": 0.97, "hand_acceleration": 0.52}
CONFIG = IocConfig(
    model="human",
    n_knots=8,
    human_reference_orientation=True,
    reference_samples=25,
    fit_max_evals=16,
    fit_xtol_log=1e-2,
    fit_method="cobyla",
)


@pytest.fixture(scope="module")
def shared_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """s1: two reaches fitted jointly (shared weights); s2: one unreachable segment."""
    root = tmp_path_factory.mktemp("report")
    fns = arm_model_functions(CONFIG)
    ocp = prepare_ocp(fns, config=CONFIG)
    q0 = fns.natural_q_rad
    results = []
    for dq in ([-20, 20, 10, 30, 0, 0, 0], [-10, 25, 0, 40, 0, 0, 0]):
        end = TcpTarget.from_joints(fns, q0 + np.deg2rad(dq))
        results.append(ocp.solve(TcpTarget.from_joints(fns, q0), end, THESIS))
    assert all(r.converged for r in results)
    (root / "s1").mkdir()
    (root / "s2").mkdir()
    write_motion_dataset(root / "s1" / "reach.mcap", results, fns, CONFIG, subject="s1", task="t")
    far = IocConfig(model="human", human_reference_scale=0.4)
    write_motion_dataset(root / "s2" / "reach.mcap", results[:1], fns, far, subject="s2", task="t")
    summary = run_batch(
        root,
        config=CONFIG,
        shared="subject",
        free=("hand_acceleration",),
        initial=dict(THESIS, hand_acceleration=0.7),
    )
    assert summary.model == "human:shared-subject" and summary.total == 2
    return root


@pytest.mark.slow
def test_shared_fit_gives_one_weight_set_per_subject(shared_root: Path) -> None:
    with Catalog(shared_root) as cat:
        rows = cat.ioc_results(model="human:shared-subject")
    ok = [r for r in rows if r.session == "s1/reach.mcap"]
    assert [r.seg_index for r in ok] == [0, 1]
    assert ok[0].result_path == ok[1].result_path == "ioc/human/shared-subject/s1.json"
    assert ok[0].weights == ok[1].weights
    assert ok[0].status == "converged"
    assert ok[0].weights["hand_acceleration"] == pytest.approx(0.52, rel=0.05)
    data = json.loads((shared_root / ok[0].result_path).read_text())
    assert [r["segment"] for r in data["references"]] == [0, 1]
    assert all((shared_root / r["npz"]).is_file() for r in data["references"])


@pytest.mark.slow
def test_report_tables_spread_and_failures(shared_root: Path) -> None:
    report = batch_report(shared_root)
    fits = {(f["session"], f["segment"]): f for f in report.fits}
    assert set(fits) == {("s1/reach.mcap", 0), ("s1/reach.mcap", 1), ("s2/reach.mcap", 0)}
    good = fits[("s1/reach.mcap", 0)]
    assert good["shared_with"] == 2 and good["subject"] == "s1" and good["task"] == "t"
    assert sum(good["contributions"].values()) == pytest.approx(1.0)
    assert good["rmse"]["path_mm"] < 1.0
    assert abs(good["duration_error_s"]) < 0.01
    assert good["identifiability"] == {
        "determined": 1,
        "free": 1,
        "summary": good["identifiability"]["summary"],
    }
    # spread over the two repetitions: shared alpha has sd 0, contributions differ per motion
    (spread,) = report.spread
    assert spread["n"] == 2 and spread["subject"] == "s1"
    assert spread["weights"]["hand_acceleration"]["sd"] == 0.0
    c = spread["contributions"]["hand_acceleration"]
    assert c["min"] <= c["mean"] <= c["max"] and c["min"] < c["max"]
    (failure,) = report.failures
    assert failure["session"] == "s2/reach.mcap" and "unreachable" in failure["reason"]
    text = format_report(report)
    assert "subject s1, task t" in text and "failures: 1" in text
    assert "alpha hand_acceleration" in text and "determined: +1.00 log hand_acceleration" in text


@pytest.mark.slow
def test_cli_report_json(shared_root: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["ioc", "report", str(shared_root), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert {"fits", "spread", "failures"} <= set(data)
    assert len(data["fits"]) == 3 and len(data["failures"]) == 1
    assert main(["ioc", "report", str(shared_root), "--model", "yumi"]) == 0
    assert "no IOC results of model 'yumi' in its catalog" in capsys.readouterr().out


def test_report_of_a_root_without_results(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Before: a folder without a catalog got an empty one written into it, and the
    # report of a root without IOC results was a bare "failures: 0".
    from armcap.datasets import DatasetError

    with pytest.raises(DatasetError, match=r"no catalog yet: run 'armcap dataset index"):
        batch_report(tmp_path)
    assert not (tmp_path / CATALOG_NAME).exists()
    with Catalog(tmp_path) as cat:
        cat.update()
    report = batch_report(tmp_path)
    assert report.fits == () and report.failures == ()
    assert format_report(report).endswith("failures: 0")
    assert main(["ioc", "report", str(tmp_path)]) == 0
    assert "no IOC results in its catalog: run 'armcap ioc batch" in capsys.readouterr().out


def test_an_unreadable_result_file_is_named(tmp_path: Path) -> None:
    # Before: its row lost contributions, RMSE and identifiability without a word.
    from armcap.datasets import TOPIC_TCP, DatasetWriter, SegmentRecord, Tcp, write_segments

    with DatasetWriter(tmp_path / "a.mcap", fsync=False) as w:
        for i in range(10):
            t = 10**9 + i * 10**8
            w.write(TOPIC_TCP, Tcp(time_ns=t, position_m=[0, 0, 0], valid=True), log_time_ns=t)
    write_segments(
        tmp_path / "a.mcap",
        [SegmentRecord(0, 10**9, 14 * 10**8), SegmentRecord(1, 15 * 10**8, 19 * 10**8)],
    )
    (tmp_path / "ioc").mkdir()
    (tmp_path / "ioc" / "seg000.json").write_text("{broken", encoding="utf-8")
    (tmp_path / "ioc" / "seg001.json").write_text("[1, 2]", encoding="utf-8")
    with Catalog(tmp_path) as cat:
        cat.update()
        for i in (0, 1):
            cat.add_ioc_result(
                "a.mcap", i, "yumi", status="converged", weights={"time": 1.0},
                result_path=f"ioc/seg00{i}.json",
            )  # fmt: skip
    report = batch_report(tmp_path)
    assert len(report.fits) == 2 and report.fits[0]["weights"] == {"time": 1.0}
    reasons = {u["result_path"]: u["reason"] for u in report.unreadable}
    assert reasons["ioc/seg000.json"].startswith("JSONDecodeError: Expecting property name")
    assert reasons["ioc/seg001.json"] == "ValueError: a JSON list, not an object"
    text = format_report(report)
    assert "unreadable result files: 2 (their rows show the catalog's weights only)" in text
    assert "  ioc/seg000.json: JSONDecodeError" in text
