"""armcap dataset segment: processed TCP and raw-Kinect fallback on synthetic sessions."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pytest
from armcap._cli import main
from armcap.capture import SyntheticSession, generate_session, record_session
from armcap.configs import DatasetConfig, SyntheticConfig, read_toml
from armcap.datasets import (
    METADATA_SEGMENTATION,
    TOPIC_TCP,
    DatasetWriter,
    Tcp,
    dataset_info,
    merge,
    read_segments,
    session_metadata,
    split,
    validate_dataset,
    write_segments,
)


@pytest.fixture(scope="module")
def session() -> SyntheticSession:
    return generate_session(SyntheticConfig(duration_s=12.0, seed=4))


def _tcp_file(
    path: Path, session: SyntheticSession, noise_m: float = 0.0
) -> tuple[Path, npt.NDArray[np.int64]]:
    truth = session.truth
    t = truth.kinect_t_s
    tcp = truth.motion.evaluate(t)["tcp2body"][:, :3, 3]
    tcp = tcp + np.random.default_rng(1).normal(0, noise_m, tcp.shape) if noise_m else tcp
    times = truth.host_ns_from_true_s(t)
    with DatasetWriter(path, metadata=session_metadata(subject="syn"), fsync=False) as w:
        for i in range(t.size):
            msg = Tcp(time_ns=int(times[i]), position_m=tcp[i].tolist(), quat_wxyz=[1, 0, 0, 0])
            msg.valid = True
            w.write(TOPIC_TCP, msg, log_time_ns=int(times[i]))
    return path, truth.host_ns_from_true_s(truth.segments_s)


def test_segment_in_place_matches_ground_truth(
    tmp_path: Path, session: SyntheticSession, capsys: pytest.CaptureFixture[str]
) -> None:
    path, truth = _tcp_file(tmp_path / "p.mcap", session)
    assert main(["dataset", "segment", str(path)]) == 0
    out = capsys.readouterr().out
    assert "segmented from /derived/tcp" in out and f"wrote {len(truth)} segments" in out
    segments = read_segments(path)
    assert len(segments) == len(truth)
    for seg, (a, b) in zip(segments, truth, strict=True):
        assert abs(seg.start_ns - a) < 50_000_000 and abs(seg.end_ns - b) < 50_000_000
    assert validate_dataset(path).ok()
    # Segmenting again replaces, never duplicates.
    assert main(["dataset", "segment", str(path), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert len(data["segments"]) == len(truth) == len(read_segments(path))


def test_segment_noisy_tcp_to_new_file(
    tmp_path: Path, session: SyntheticSession, capsys: pytest.CaptureFixture[str]
) -> None:
    path, truth = _tcp_file(tmp_path / "p.mcap", session, noise_m=0.003)
    before = path.read_bytes()
    out = tmp_path / "seg.mcap"
    assert main(["dataset", "segment", str(path), "--out", str(out)]) == 0
    assert path.read_bytes() == before
    assert len(read_segments(out)) == len(truth)
    capsys.readouterr()


def test_segment_processed_tcp_within_50_ms(
    tmp_path: Path, session: SyntheticSession, capsys: pytest.CaptureFixture[str]
) -> None:
    # The TCP armcap's processing produces (~3 mm error drifting slowly), not the truth.
    from armcap.processing import process_session

    truth = session.truth
    first = int(session.leap.device_time_ns[0])
    t0_s = float(truth.true_s_from_leap_device_ns(np.array([first]))[0])
    offset_ns = int(round(t0_s * 1e9)) + truth.kinect_clock_offset_ns - first
    result = process_session(
        session.kinect, session.leap, leap2kinect=truth.leap2kinect, clock_offset_ns=offset_ns
    )
    times, tcp = result.time_ns, result.tcp2body[:, :3, 3]
    path = tmp_path / "processed.mcap"
    with DatasetWriter(path, metadata=session_metadata(subject="syn"), fsync=False) as w:
        for i in range(times.size):
            msg = Tcp(time_ns=int(times[i]), position_m=tcp[i].tolist(), quat_wxyz=[1, 0, 0, 0])
            msg.valid = bool(np.isfinite(tcp[i]).all())
            w.write(TOPIC_TCP, msg, log_time_ns=int(times[i]))
    expected = np.interp(truth.segments_s, truth.kinect_t_s, times.astype(float))
    assert main(["dataset", "segment", str(path), "--json"]) == 0
    found = json.loads(capsys.readouterr().out)["segments"]
    assert len(found) == len(expected)
    for seg, (a, b) in zip(found, expected, strict=True):
        assert abs(seg["start_ns"] - a) < 50e6 and abs(seg["end_ns"] - b) < 50e6
        # each boundary's standard error, and it is stored with the segment
        assert 0.001 < seg["start_sigma_s"] < 0.05 and 0.001 < seg["end_sigma_s"] < 0.05
    stored = read_segments(path)
    assert [s.end_sigma_s for s in stored] == [seg["end_sigma_s"] for seg in found]
    assert main(["dataset", "segment", str(path)]) == 0
    listing = capsys.readouterr().out
    assert listing.count(" ms .. ") == len(found)  # "3.009 s ±9 ms .. 3.992 s ±12 ms"


def test_raw_session_falls_back_to_kinect_hand_and_says_so(
    tmp_path: Path, session: SyntheticSession, capsys: pytest.CaptureFixture[str]
) -> None:
    raw = tmp_path / "raw.mcap"
    record_session([session.kinect_source()], raw, metadata=session_metadata(subject="syn"))
    assert main(["dataset", "segment", str(raw)]) == 0
    out = capsys.readouterr().out
    assert "Kinect HandTipRight/ThumbRight midpoint (no /derived/tcp)" in out
    segments = read_segments(raw)
    truth = session.truth.segments_s
    # ~2.5 cm of Kinect noise at the hand: every true reach overlaps a found segment.
    starts = [(s.start_ns - session.truth.host_epoch_ns) / 1e9 for s in segments]
    ends = [(s.end_ns - session.truth.host_epoch_ns) / 1e9 for s in segments]
    for a, b in truth:
        assert any(s < b and e > a for s, e in zip(starts, ends, strict=True))
    assert dataset_info(raw).metadata["armcap.curation"]["operation"] == "segment"


def test_segment_without_tcp_or_kinect_is_a_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "e.mcap"
    with DatasetWriter(path, fsync=False):
        pass
    assert main(["dataset", "segment", str(path)]) == 2
    assert "neither '/derived/tcp' nor '/kinect/frames'" in capsys.readouterr().err


def test_a_processed_kinect_only_recording_says_what_the_noise_test_dropped(
    tmp_path: Path, data_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """joints.csv (real, Kinect only): a 2.4 cm wobble at 0.07 m/s is tracking error at
    the Kinect's 25 mm noise; the command keeps the five large motions and names it."""
    from armcap.capture import open_source
    from armcap.processing import process_file

    raw, out = tmp_path / "raw.mcap", tmp_path / "joints.mcap"
    record_session([open_source(data_dir / "kinect-csv" / "joints.csv", device="kinect")], raw)
    process_file(raw, out, fsync=False)
    assert main(["dataset", "segment", str(out)]) == 0
    text = capsys.readouterr().out
    assert "wrote 5 segments" in text
    assert "not kept: 1 motion(s) that moved the TCP less than 5 times" in text
    # no Leap: every boundary says so
    assert text.count("start and end: Kinect only") == 5
    assert "10 of 10 boundaries lie where only the Kinect saw the hand" in text
    # the arm model's joint-space reach fits none of these waves: with the Inferred samples
    # (17-38 % of the arm's) weighed as the smoother weighs them, the angles' noise in the
    # pauses is that of the Tracked ones, and the reduced chi-squares are 17-64 (at most
    # 8.3 on the synthetic sessions; 3.9-59 with every sample weighed as Tracked)
    assert "5 of 5 motions kept the fit to the points" in text
    assert main(["dataset", "segment", str(out), "--json"]) == 0
    row = json.loads(capsys.readouterr().out)
    (dropped,) = row["not_kept_below_noise"]
    assert dropped["distance_m"] < 0.125 < min(s["distance_m"] for s in row["segments"])
    assert {(s["start_leap_fraction"], s["end_leap_fraction"]) for s in row["segments"]} == {
        (0.0, 0.0)
    }
    assert [s["joint_space"] for s in row["segments"]] == [False] * 5


def test_segment_says_which_sensor_saw_each_boundary(
    tmp_path: Path, session: SyntheticSession, capsys: pytest.CaptureFixture[str]
) -> None:
    """A processed file with both sensors: the Leap fraction around each boundary, and
    a "Kinect only" note on exactly the boundaries where it is below one half."""
    from armcap.processing import process_file

    raw, out = tmp_path / "raw.mcap", tmp_path / "processed.mcap"
    record_session([session.kinect_source(), session.leap_source()], raw)
    process_file(raw, out, leap2kinect=session.truth.leap2kinect, fsync=False)
    assert main(["dataset", "segment", str(out), "--json"]) == 0
    segments = json.loads(capsys.readouterr().out)["segments"]
    fractions = np.array([(s["start_leap_fraction"], s["end_leap_fraction"]) for s in segments])
    assert fractions.shape == (len(session.truth.segments_s), 2)
    assert np.all((fractions >= 0) & (fractions <= 1)) and fractions.mean() > 0.5
    assert main(["dataset", "segment", str(out)]) == 0
    text = capsys.readouterr().out
    # one note per segment, naming its ends, and a summary line if there is any
    assert text.count("Kinect only") == int(np.count_nonzero((fractions < 0.5).any(axis=1)))
    kinect_only = int(np.count_nonzero(fractions < 0.5))
    summary = f"{kinect_only} of {fractions.size} boundaries lie where only the Kinect"
    assert (summary in text) == (kinect_only > 0)


def test_boundary_leap_fractions() -> None:
    from armcap.processing import MotionSegment, ProcessingError, boundary_leap_fractions

    t = np.arange(0, 3_000_000_000, 100_000_000, dtype=np.int64)  # 10 Hz, 0..2.9 s
    seen = t >= 1_500_000_000
    segs = [
        MotionSegment(0, 500_000_000, 1_500_000_000, 1.0, 0.1),
        MotionSegment(1, 2_000_000_000, 5_000_000_000, 1.0, 0.1),  # ends beyond the data
    ]
    got = boundary_leap_fractions(t, seen, segs, window_s=0.15)
    # around 0.5 s: frames 0.4, 0.5, 0.6 unseen; around 1.5 s: 1.4 unseen, 1.5, 1.6 seen
    np.testing.assert_allclose(got[0], [0.0, 2 / 3])
    assert got[1, 0] == 1.0 and np.isnan(got[1, 1])
    assert boundary_leap_fractions(t, seen, []).shape == (0, 2)
    with pytest.raises(ProcessingError, match="leap_seen"):
        boundary_leap_fractions(t, seen[:-1], segs)


def test_segment_records_how_its_segments_were_made(
    tmp_path: Path, session: SyntheticSession, capsys: pytest.CaptureFixture[str]
) -> None:
    path, _ = _tcp_file(tmp_path / "p.mcap", session)
    config = tmp_path / "change.toml"
    config.write_text('[datasets]\nsegment_path_prior = "bend_change"\nsegment_min_pause_s = 0.2\n')
    assert main(["dataset", "segment", str(path), "--config", str(config)]) == 0
    assert "(TCP in the body frame); path prior bend_change" in capsys.readouterr().out
    record = dataset_info(path).metadata[METADATA_SEGMENTATION]
    assert record["source"] == "/derived/tcp (TCP in the body frame)"
    (tmp_path / "used.toml").write_text(record["config_toml"])
    settings = read_toml(tmp_path / "used.toml")["datasets"]
    assert settings["segment_path_prior"] == "bend_change"
    assert settings["segment_min_pause_s"] == 0.2
    assert settings["segment_stop_speed_m_s"] == DatasetConfig().segment_stop_speed_m_s
    assert not any(not name.startswith("segment_") for name in settings)
    # trim, split and merge carry it with the segments; segments written without a method drop it
    cut = tmp_path / "cut.mcap"
    assert (
        main(["dataset", "trim", str(path), "--start", "0", "--end", "8", "--out", str(cut)]) == 0
    )
    assert dataset_info(cut).metadata[METADATA_SEGMENTATION] == record
    parts = split(path, tmp_path / "parts")
    assert parts and all(dataset_info(p).metadata[METADATA_SEGMENTATION] == record for p in parts)
    joined = merge(parts[:2], tmp_path / "joined.mcap")
    assert joined.metadata[METADATA_SEGMENTATION] == record
    write_segments(cut, read_segments(cut)[:1])
    assert METADATA_SEGMENTATION not in dataset_info(cut).metadata
    capsys.readouterr()


def test_one_file_on_a_terminal_shows_a_bar_over_its_fits(
    tmp_path: Path, session: SyntheticSession, monkeypatch: pytest.MonkeyPatch
) -> None:
    import io
    import re
    import sys

    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    path, truth = _tcp_file(tmp_path / "p.mcap", session)
    terminal = Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    monkeypatch.setattr(sys, "stdout", io.StringIO())
    assert main(["dataset", "segment", str(path)]) == 0
    last = terminal.getvalue().split("\r")[-1]
    done = re.search(r"\] (\d+)/\1 candidate motions fitted, ", last)
    assert done and int(done.group(1)) >= len(truth) and "failed" not in last
    assert terminal.getvalue().endswith("\n")
