"""Catalog: rebuild equals incremental, changed/deleted files, IOC results, queries, CLI."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import pytest
from armcap._cli import main
from armcap.datasets import (
    CATALOG_NAME,
    TOPIC_TCP,
    Catalog,
    DatasetError,
    DatasetWriter,
    SegmentRecord,
    SegmentRow,
    Tcp,
    session_metadata,
    write_segments,
)

T0 = 10**12
DT = 10_000_000


def _session(path: Path, subject: str, task: str, n_segments: int) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    with DatasetWriter(
        path, metadata=session_metadata(subject=subject, task=task), fsync=False
    ) as w:
        for i in range(200):
            w.write(
                TOPIC_TCP, Tcp(time_ns=T0 + i * DT, position_m=[0, 0, 0]), log_time_ns=T0 + i * DT
            )
    if n_segments:
        write_segments(
            path,
            [
                SegmentRecord(k, T0 + 40 * k * DT, T0 + (40 * k + 30) * DT)
                for k in range(n_segments)
            ],
        )
    return path


def _dump(catalog: Catalog) -> tuple[list[dict[str, Any]], list[SegmentRow]]:
    return (
        [r.to_json_dict() for r in catalog.sessions()],
        catalog.segments(),
    )


def test_rebuild_equals_incremental_and_tracks_changes(tmp_path: Path) -> None:
    _session(tmp_path / "s01" / "a.mcap", "s01", "reach", 2)
    with Catalog(tmp_path) as cat:
        assert cat.update() == {"added": 1, "updated": 0, "removed": 0, "unchanged": 0}
        _session(tmp_path / "s02" / "b.mcap", "s02", "reach", 3)
        assert cat.update()["added"] == 1
        write_segments(tmp_path / "s01" / "a.mcap", [SegmentRecord(0, T0, T0 + 5 * DT)])
        os.utime(tmp_path / "s01" / "a.mcap", ns=(1, 1))  # force a visible change
        _session(tmp_path / "s03" / "c.mcap", "s03", "wave", 0)
        (tmp_path / "s03" / "c.mcap").unlink()
        counts = cat.update()
        assert counts["updated"] == 1 and counts["unchanged"] == 1
        incremental = _dump(cat)
        cat.update(rebuild=True)
        assert _dump(cat) == incremental
    sessions, segments = incremental
    assert [(s["path"], s["subject"], s["segments"]) for s in sessions] == [
        ("s01/a.mcap", "s01", 1),
        ("s02/b.mcap", "s02", 3),
    ]
    assert [(s.session, s.seg_index) for s in segments][-1] == ("s02/b.mcap", 2)
    assert segments[-1].duration_s == pytest.approx(0.3)


def test_deleted_and_corrupt_files(tmp_path: Path) -> None:
    a = _session(tmp_path / "a.mcap", "s01", "reach", 1)
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(a.read_bytes()[:300])
    with Catalog(tmp_path) as cat:
        cat.update()
        rows = {r.path: r for r in cat.sessions()}
        assert rows["bad.mcap"].status == "corrupt" and "recover" in rows["bad.mcap"].reason
        a.unlink()
        assert cat.update()["removed"] == 1
        assert [r.path for r in cat.sessions()] == ["bad.mcap"]
        assert cat.segments() == []


def test_ioc_results_keyed_and_kept_across_rebuilds(tmp_path: Path) -> None:
    _session(tmp_path / "a.mcap", "s01", "reach", 2)
    with Catalog(tmp_path) as cat:
        cat.update()
        cat.add_ioc_result("a.mcap", 1, "yumi", status="converged", cost=0.5, weights={"jerk": 2.0})
        cat.add_ioc_result("a.mcap", 1, "human7", status="failed", reason="max iterations")
        cat.add_ioc_result("a.mcap", 1, "yumi", status="converged", cost=0.25)  # replaces
        with pytest.raises(DatasetError, match="no segment 7 of session 'a.mcap'"):
            cat.add_ioc_result("a.mcap", 7, "yumi", status="converged")
        cat.update(rebuild=True)
        got = cat.get_ioc_result("a.mcap", 1, "yumi")
        assert got is not None and got.cost == 0.25 and got.weights == {}
        failed = cat.ioc_results(status="failed")
        assert [(r.model, r.reason) for r in failed] == [("human7", "max iterations")]
        assert cat.get_ioc_result("a.mcap", 0, "yumi") is None
    assert (tmp_path / CATALOG_NAME).is_file()


def test_cli_catalog_lists_and_filters(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _session(tmp_path / "a.mcap", "s01", "reach", 2)
    _session(tmp_path / "b.mcap", "s02", "wave", 0)
    assert main(["dataset", "catalog", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "2 added" in out and "s01" in out and "wave" in out
    assert main(["dataset", "catalog", str(tmp_path), "--json", "--subject", "s02"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["update"]["unchanged"] == 2
    assert [(s["path"], s["task"], s["ioc_results"]) for s in data["sessions"]] == [
        ("b.mcap", "wave", 0)
    ]
    assert main(["dataset", "catalog", str(tmp_path / "nope")]) == 2
    assert "not a folder" in capsys.readouterr().err


def test_quality_date_and_filters(tmp_path: Path) -> None:
    _session(tmp_path / "a.mcap", "s01", "reach", 2)
    _session(tmp_path / "b.mcap", "s02", "wave", 0)
    dated = tmp_path / "c.mcap"
    t0 = 1_781_222_400 * 10**9  # 2026-06-12T00:00:00Z
    with DatasetWriter(dated, metadata=session_metadata(subject="s03"), fsync=False) as w:
        for i in range(50):
            w.write(
                TOPIC_TCP, Tcp(time_ns=t0 + i * DT, position_m=[0, 0, 0]), log_time_ns=t0 + i * DT
            )
    with Catalog(tmp_path) as cat:
        cat.update()
        rows = {r.path: r for r in cat.sessions()}
        # log times of 1e12 ns (1970) are a relative clock, not a date
        assert rows["a.mcap"].date == "" and rows["c.mcap"].date == "2026-06-12T00:00:00Z"
        assert all(r.processed for r in rows.values())  # all have /derived/tcp
        # no /fused/joints, no calibration: validate finds something in every file
        assert all(r.quality != "ok" and r.warnings + r.errors > 0 for r in rows.values())
        assert "calibration" in rows["a.mcap"].quality.split(",")
        assert [r.path for r in cat.sessions(date="2026-06")] == ["c.mcap"]
        assert cat.sessions(date="2025") == []
        assert [r.path for r in cat.sessions(segmented=True)] == ["a.mcap"]
        assert [r.path for r in cat.sessions(max_duration_s=1.0)] == ["c.mcap"]  # 0.49 s
        assert [r.path for r in cat.sessions(min_duration_s=1.0)] == ["a.mcap", "b.mcap"]
        assert cat.sessions(quality="ok") == [] and len(cat.sessions(quality="issues")) == 3
        assert cat.sessions(processed=False) == []
        with pytest.raises(ValueError, match="quality"):
            cat.sessions(quality="bad")  # type: ignore[arg-type]


def test_readonly_stale_and_an_older_catalog(tmp_path: Path) -> None:
    import sqlite3

    with pytest.raises(DatasetError, match="no catalog yet: run 'armcap dataset index"):
        Catalog(tmp_path, readonly=True)
    assert not (tmp_path / CATALOG_NAME).exists()  # a read-only open creates nothing
    a = _session(tmp_path / "a.mcap", "s01", "reach", 1)
    with Catalog(tmp_path) as cat:
        cat.update()
        cat.add_ioc_result("a.mcap", 0, "yumi", status="converged", cost=1.0)
    _session(tmp_path / "b.mcap", "s02", "reach", 0)
    os.utime(a, ns=(1, 1))
    with Catalog(tmp_path, readonly=True) as cat:
        assert cat.stale() == {
            "added": ["b.mcap"], "changed": ["a.mcap"], "removed": [], "unchanged": []
        }  # fmt: skip
        with pytest.raises(DatasetError, match="read-only"):
            cat.update()
    # a catalog of an older armcap: sessions without the quality columns
    db = sqlite3.connect(tmp_path / CATALOG_NAME)
    db.execute("ALTER TABLE sessions DROP COLUMN quality")
    db.commit()
    db.close()
    with pytest.raises(DatasetError, match="older armcap.*armcap dataset index"):
        Catalog(tmp_path, readonly=True)
    with Catalog(tmp_path) as cat:  # opened for update: the derived tables are rebuilt
        assert cat.sessions() == []
        assert cat.update()["added"] == 2
        assert [r.quality != "" for r in cat.sessions()] == [True, True]
        assert cat.get_ioc_result("a.mcap", 0, "yumi") is not None  # IOC results kept


def test_segment_standard_errors_in_the_catalog(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _session(tmp_path / "a.mcap", "s01", "reach", 0)
    write_segments(
        path,
        [
            SegmentRecord(0, T0, T0 + 30 * DT, "", 0.1, 0.009, 0.0125),
            SegmentRecord(1, T0 + 40 * DT, T0 + 70 * DT),  # none known
        ],
    )
    with Catalog(tmp_path) as cat:
        cat.update()
        rows = cat.segments()
    assert [(r.start_sigma_s, r.end_sigma_s) for r in rows] == [(0.009, 0.0125), (None, None)]
    assert main(["dataset", "ls", str(tmp_path), "--segments"]) == 0
    table = capsys.readouterr().out.splitlines()
    assert "± start/end" in table[0] and "9/12 ms" in table[1]


def test_cli_index_then_ls(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _session(tmp_path / "s01" / "a.mcap", "s01", "reach", 2)
    _session(tmp_path / "s02" / "b.mcap", "s02", "wave", 0)
    assert main(["dataset", "ls", str(tmp_path)]) == 2
    assert "armcap dataset index" in capsys.readouterr().err
    assert main(["dataset", "index", str(tmp_path), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["update"]["added"] == 2 and data["sessions"] == 2 and data["segments"] == 2
    assert {f["path"] for f in data["with_findings"]} == {"s01/a.mcap", "s02/b.mcap"}
    with Catalog(tmp_path) as cat:
        cat.add_ioc_result("s01/a.mcap", 1, "yumi", status="converged", cost=0.5)
    assert main(["dataset", "ls", str(tmp_path), "--task", "reach"]) == 0
    out = capsys.readouterr()
    assert "s01/a.mcap" in out.out and "s02/b.mcap" not in out.out and out.err == ""
    assert main(["dataset", "ls", str(tmp_path), "--segments", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["rows"]
    assert [(r["session"], r["seg_index"], r["ioc"]) for r in rows] == [
        ("s01/a.mcap", 0, []),
        ("s01/a.mcap", 1, ["yumi:converged"]),
    ]
    assert rows[1]["start_ns"] - rows[0]["start_ns"] == 40 * DT
    assert main(["dataset", "ls", str(tmp_path), "--segments"]) == 0
    assert "0.400 s" in capsys.readouterr().out  # segment 1 starts 0.4 s into the session
    _session(tmp_path / "s03" / "c.mcap", "s03", "wave", 0)
    assert main(["dataset", "ls", str(tmp_path), "--subject", "s03"]) == 0
    out = capsys.readouterr()
    assert "s03" not in out.out and "1 files changed since the last index (1 added)" in out.err
    assert main(["dataset", "index", str(tmp_path)]) == 0
    assert "1 added" in capsys.readouterr().out
    assert main(["dataset", "ls", str(tmp_path), "--raw"]) == 0
    assert "s0" not in capsys.readouterr().out.splitlines()[-1]  # only the header


def test_a_damaged_catalog_is_one_clear_line_and_left_alone(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Before: sqlite3.DatabaseError as a traceback from ls, index and ioc batch.
    _session(tmp_path / "s01" / "a.mcap", "s01", "reach", 1)
    damaged = tmp_path / CATALOG_NAME
    damaged.write_bytes(b"not an SQLite file, e.g. a half-copied one\n")
    for readonly in (True, False):
        with pytest.raises(DatasetError, match="not a readable SQLite catalog"):
            Catalog(tmp_path, readonly=readonly)
    for command in (["dataset", "ls"], ["dataset", "index"], ["ioc", "batch"]):
        assert main([*command, str(tmp_path)]) == 2
        err = capsys.readouterr().err
        assert "not a readable SQLite catalog" in err and "Traceback" not in err
        assert f"move it aside and run 'armcap dataset index {tmp_path}'" in err
    assert damaged.read_bytes() == b"not an SQLite file, e.g. a half-copied one\n"


@pytest.mark.parametrize("date", ["2026-13", "garbage", "2026-1-1", "2026-02-30", "26"])
def test_cli_ls_rejects_a_date_that_is_no_iso_prefix(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], date: str
) -> None:
    # Before: any text was taken as a prefix and listed nothing, without a word.
    with pytest.raises(SystemExit) as exit_info:
        main(["dataset", "ls", str(tmp_path), "--date", date])
    assert exit_info.value.code == 2
    assert f"--date: expected a date as YYYY, YYYY-MM or YYYY-MM-DD, got '{date}'" in (
        capsys.readouterr().err
    )
