"""``armcap process`` end to end: raw MCAP in, dataset out (synthetic and real files)."""

from __future__ import annotations

import json
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pytest
from armcap._cli import main
from armcap.capture import SyntheticSession, open_source, record_session
from armcap.configs import CaptureConfig
from armcap.datasets import (
    TOPIC_ARM_ANGLE,
    TOPIC_BODY_FRAME,
    TOPIC_FUSED_JOINTS,
    TOPIC_KINECT_FRAMES,
    TOPIC_LEAP_FRAMES,
    TOPIC_TCP,
    DatasetReader,
    validate_dataset,
)
from armcap.processing import (
    METADATA_PROCESSING,
    CalibrationMismatchWarning,
    process_file,
    process_session,
)

_FAST = CaptureConfig(fsync=False)


@pytest.fixture(scope="module")
def raw_synthetic(
    tmp_path_factory: pytest.TempPathFactory,
    session_factory: Callable[..., SyntheticSession],
    write_calibration_toml: Callable[[Path, npt.NDArray[np.float64]], Path],
) -> tuple[SyntheticSession, Path, Path]:
    s = session_factory(10.0, 5)
    folder = tmp_path_factory.mktemp("raw")
    raw = folder / "raw.mcap"
    record_session([s.kinect_source(), s.leap_source()], raw, config=_FAST)
    cal = folder / "calibration.toml"
    write_calibration_toml(cal, np.array(s.truth.leap2kinect))
    return s, raw, cal


def test_process_synthetic_session_writes_fused_and_derived_topics(
    raw_synthetic: tuple[SyntheticSession, Path, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    s, raw, cal = raw_synthetic
    out = tmp_path / "dataset.mcap"
    assert main(["process", str(raw), "--calibration", str(cal), "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["frames_out"] == len(s.kinect)
    assert summary["kinect_frames_in"] == len(s.kinect)
    assert summary["clock_source"] == "estimated"
    assert summary["valid_tcp_fraction"] > 0.95
    with DatasetReader(out) as reader:
        counts = {t: reader.info.topics[t].messages for t in reader.topics}
        assert counts[TOPIC_KINECT_FRAMES] == len(s.kinect)
        assert counts[TOPIC_LEAP_FRAMES] == len(s.leap)
        for topic in (TOPIC_FUSED_JOINTS, TOPIC_BODY_FRAME, TOPIC_TCP, TOPIC_ARM_ANGLE):
            assert counts[topic] == len(s.kinect), topic
        assert "calibration.toml" in reader.attachments()
        assert json.loads(reader.metadata[METADATA_PROCESSING]["summary_json"])[
            "frames_out"
        ] == len(s.kinect)
        fused = [m.message for m in reader.messages(TOPIC_FUSED_JOINTS)]
        tcp = [m.message for m in reader.messages(TOPIC_TCP)]
        psi = [m.message for m in reader.messages(TOPIC_ARM_ANGLE)]
        kinect = reader.read_kinect_arrays()
        leap = reader.read_leap_arrays(side="right")
    # the file holds exactly what the library computes from the same raw arrays
    ref = process_session(kinect, leap, leap2kinect=np.array(s.truth.leap2kinect))
    pos = np.array([np.asarray(m.positions_m).reshape(25, 3) for m in fused])
    np.testing.assert_allclose(pos, ref.positions_m, atol=1e-12, equal_nan=True)
    flags = np.array([np.frombuffer(m.flags, np.uint8) for m in fused])
    np.testing.assert_array_equal(flags, ref.joint_flags)
    np.testing.assert_allclose([m.quat_wxyz for m in tcp], ref.tcp_quat_wxyz, equal_nan=True)
    assert [m.valid for m in tcp] == ref.valid_tcp.tolist()
    np.testing.assert_allclose([m.arm_angle_rad for m in psi], ref.arm_angle_rad, equal_nan=True)
    assert {m.reference for m in psi} == {"human"}
    kt = s.truth.kinect_truth()
    err = np.linalg.norm(ref.tcp_position_m - kt["tcp2body"][:, :3, 3], axis=1)
    assert np.sqrt(np.nanmean(err**2)) < 0.006


def test_process_without_calibration_names_armcap_calibrate(
    raw_synthetic: tuple[SyntheticSession, Path, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    _, raw, _ = raw_synthetic
    out = tmp_path / "d.mcap"
    assert main(["process", str(raw), "--out", str(out)]) == 2
    assert "armcap calibrate" in capsys.readouterr().err
    assert main(["process", str(raw), "--out", str(out), "--kinect-only"]) == 0
    text = capsys.readouterr().out
    assert "Kinect only" in text and "valid TCP" in text
    assert main(["process", str(raw), "--out", str(raw)]) == 2
    assert "overwrite" in capsys.readouterr().err


def test_process_warns_when_the_calibration_does_not_fit_the_session(
    raw_synthetic: tuple[SyntheticSession, Path, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    write_calibration_toml: Callable[[Path, npt.NDArray[np.float64]], Path],
) -> None:
    """A leap2kinect 8 cm off: one warning line naming the file and the offset, which the
    summary holds; with the true one, 1-2 mm and no warning."""
    s, raw, cal = raw_synthetic
    out = tmp_path / "d.mcap"
    assert main(["process", str(raw), "--calibration", str(cal), "--out", str(out)]) == 0
    printed = capsys.readouterr()
    assert "warning" not in printed.err
    line = next(x for x in printed.out.splitlines() if "the Leap's hand lies" in x)
    assert float(line.split("lies ")[1].split(" mm")[0]) < 3.0
    shifted = np.array(s.truth.leap2kinect)
    shifted[:3, 3] += [0.0, 0.08, 0.0]  # the Leap 8 cm higher than it was
    bad = write_calibration_toml(tmp_path / "bad.toml", shifted)
    args = ["process", str(raw), "--calibration", str(bad), "--out", str(out), "--json"]
    with warnings.catch_warnings():
        warnings.simplefilter("default")  # pytest makes warnings errors
        assert main(args) == 0
    printed = capsys.readouterr()
    warning = [x for x in printed.err.splitlines() if "warning" in x]
    assert len(warning) == 1 and warning[0].startswith(f"armcap process: warning: {raw}: ")
    assert "leap2kinect" in warning[0]
    offset_m = json.loads(printed.out)["leap_kinect_offset_m"]
    assert offset_m == pytest.approx(0.08, abs=0.005)
    assert f"{100 * offset_m:.1f} cm" in warning[0]
    # validate reads it back from the processing summary
    found = [i for i in validate_dataset(out).issues if i.check == "calibration"]
    assert len(found) == 1 and f"{100 * offset_m:.1f} cm" in found[0].message
    relaxed = validate_dataset(out, max_leap_kinect_offset_m=0.1).issues
    assert not [i for i in relaxed if i.check == "calibration"]


def test_process_warns_when_the_data_do_not_tell_the_leaps_lag(
    tmp_path: Path, session_factory: Callable[..., SyntheticSession]
) -> None:
    """Synthetic seed 33, 5 s: one 10 cm reach and a noisy Kinect hand. The lag estimate
    found 133 ms (149 ms from the truth); now the host clocks align the Leap (16 ms from
    the truth) and a warning says so."""
    s = session_factory(5.0, 33)
    raw = tmp_path / "raw.mcap"
    record_session([s.kinect_source(), s.leap_source()], raw, config=_FAST)
    with pytest.warns(CalibrationMismatchWarning, match="lag behind the Kinect could not be told"):
        result = process_file(raw, tmp_path / "d.mcap", leap2kinect=np.array(s.truth.leap2kinect))
    assert result.summary.clock_source == "host" and result.summary.leap_lag_ms == 0.0


def test_process_real_kinect_recording(
    data_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    raw = tmp_path / "real.mcap"
    csv = data_dir / "kinect-csv" / "Ges01_wavehand.csv"
    leap_file = data_dir / "leap-playback" / "waiting-short.json.lz"
    record_session([open_source(csv, device="kinect")], raw, config=_FAST)
    out = tmp_path / "real-dataset.mcap"
    assert main(["process", str(raw), "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["kinect_only"] is True
    assert summary["frames_out"] == summary["kinect_frames_in"] == 154
    assert 29.0 < summary["kinect_rate_hz"] < 31.0  # measured from the stamps
    # the wave has every joint tracked: the whole session yields derived quantities
    assert summary["valid_body_fraction"] == 1.0
    assert summary["valid_tcp_fraction"] > 0.9
    with DatasetReader(out) as reader:
        assert reader.info.topics[TOPIC_TCP].messages == 154
    # the subject's trunk moves more than the default trunk process noise allows (at
    # 0.001, 44 of the 924 samples of the body frame's trunk joints, 4.8 %, are gated):
    # the most likely one is 0.3
    assert summary["process_noise_torso"] > 0.01
    assert summary["outliers_gated"] < 20
    # both real sensors (unrelated recordings) without a calibration: a clear error
    both = tmp_path / "both.mcap"
    record_session(
        [open_source(csv, device="kinect"), open_source(leap_file, device="leap")],
        both,
        config=_FAST,
    )
    assert main(["process", str(both), "--out", str(tmp_path / "x.mcap")]) == 2
    assert "armcap calibrate" in capsys.readouterr().err


def test_one_pass_read_in_file_order_equals_the_log_time_order(
    raw_synthetic: tuple[SyntheticSession, Path, Path],
) -> None:
    """process_file reads the raw file once in file order and sorts by log time: the same
    messages, order and arrays as the reader's log-time merge."""
    from armcap.datasets import kinect_arrays, leap_arrays

    _, raw, _ = raw_synthetic
    with DatasetReader(raw) as reader:
        merged = list(reader.messages())
        file_order = list(reader.messages(log_time_order=False))
        by_topic = {
            topic: [m for m in sorted(file_order, key=lambda m: m.log_time_ns) if m.topic == topic]
            for topic in (TOPIC_KINECT_FRAMES, TOPIC_LEAP_FRAMES)
        }
        k_ref = reader.read_kinect_arrays()
        l_ref = reader.read_leap_arrays(side="right")
    assert [(m.topic, m.log_time_ns) for m in merged] == [
        (m.topic, m.log_time_ns) for m in sorted(file_order, key=lambda m: m.log_time_ns)
    ]
    assert [m.message for m in merged] == [
        m.message for m in sorted(file_order, key=lambda m: m.log_time_ns)
    ]
    k = kinect_arrays(by_topic[TOPIC_KINECT_FRAMES])
    lp = leap_arrays(by_topic[TOPIC_LEAP_FRAMES], side="right")
    assert len(k.times_ns) > 200 and len(lp.times_ns) > 800
    np.testing.assert_array_equal(k.positions_m, k_ref.positions_m)
    np.testing.assert_array_equal(k.states, k_ref.states)
    np.testing.assert_array_equal(k.device_times_ns, k_ref.device_times_ns)
    np.testing.assert_array_equal(lp.finger_tips_m, l_ref.finger_tips_m)
    np.testing.assert_array_equal(lp.confidence, l_ref.confidence)
    np.testing.assert_array_equal(lp.device_times_ns, l_ref.device_times_ns)


def test_write_batch_writes_like_write(tmp_path: Path) -> None:
    """DatasetWriter.write_batch (what process_file uses) gives the file write() gives."""
    from armcap.datasets import TOPIC_SEGMENTS, DatasetWriter, Segment

    segs = [Segment(index=i, start_ns=10 * i, end_ns=10 * i + 5) for i in range(50)]
    one, many = tmp_path / "one.mcap", tmp_path / "many.mcap"
    with DatasetWriter(one, fsync=False) as w:
        for s in segs:
            w.write(TOPIC_SEGMENTS, s, log_time_ns=s.start_ns, publish_time_ns=s.end_ns)
    with DatasetWriter(many, fsync=False) as w:
        assert w.write_batch((TOPIC_SEGMENTS, s, s.start_ns, s.end_ns) for s in segs) == 50
        assert w.write_batch([]) == 0
        stats_queued = w.stats().messages_queued
    assert stats_queued == 51  # and the /session record
    with DatasetReader(one) as a, DatasetReader(many) as b:
        ma, mb = list(a.messages(TOPIC_SEGMENTS)), list(b.messages(TOPIC_SEGMENTS))
    assert [(m.log_time_ns, m.publish_time_ns, m.message) for m in ma] == [
        (m.log_time_ns, m.publish_time_ns, m.message) for m in mb
    ]
    assert len(mb) == 50


def test_a_cut_copy_of_a_processed_or_curated_file_recovers_its_metadata_and_calibration(
    raw_synthetic: tuple[SyntheticSession, Path, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """Metadata and the calibration are written before the messages, so that recover, which
    keeps only the records before the damage, keeps them from a file cut anywhere after."""
    _, raw, cal = raw_synthetic
    out = tmp_path / "dataset.mcap"
    assert main(["process", str(raw), "--calibration", str(cal), "--out", str(out)]) == 0
    processed = tmp_path / "processed.mcap"
    processed.write_bytes(out.read_bytes())
    assert main(["dataset", "segment", str(out)]) == 0  # rewritten in place by the copier
    capsys.readouterr()
    for source in (processed, out):
        data = source.read_bytes()
        cut = tmp_path / f"cut-{source.name}"
        cut.write_bytes(data[: int(0.6 * len(data))])
        fixed = tmp_path / f"fixed-{source.name}"
        assert main(["dataset", "recover", str(cut), "--out", str(fixed)]) == 0
        with DatasetReader(fixed) as reader:
            assert {"armcap.session", METADATA_PROCESSING} <= set(reader.metadata), source
            assert "calibration.toml" in reader.attachments(), source
            kept = sum(topic.messages for topic in reader.info.topics.values())
        with DatasetReader(source) as reader:
            whole = sum(topic.messages for topic in reader.info.topics.values())
        assert 0 < kept < whole, source
    capsys.readouterr()


def test_process_prints_the_trunk_pose_process_noise(
    data_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A real subject's trunk moves: the summary says how much the body frame followed."""
    raw = tmp_path / "real.mcap"
    csv = data_dir / "kinect-csv" / "joints.csv"
    record_session([open_source(csv, device="kinect")], raw, config=_FAST)
    assert main(["process", str(raw), "--out", str(tmp_path / "out.mcap")]) == 0
    line = [t for t in capsys.readouterr().out.splitlines() if "trunk pose" in t]
    assert len(line) == 1 and "roll, pitch, yaw" in line[0] and "m²/s⁵" in line[0]
    roll = float(line[0].split("roll, pitch, yaw ")[1].split(",")[0])
    assert roll >= 0.1  # the subject turns and sways (the synthetic trunk: 1e-3)


def test_a_damaged_message_index_is_reported_as_such_and_recover_mends_it(
    raw_synthetic: tuple[SyntheticSession, Path, Path],
    add_json_topic: Callable[[Path, Path, str], Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """Processing copies the raw chunks by their message indexes (reprocessing drops the
    derived topics' records): an index pointing past its chunk was copied as it was, or an
    IndexError traceback, and ``validate`` (which reads the chunks, not the indexes)
    called the file ok."""
    from mcap.reader import SeekingReader

    _, raw, cal = raw_synthetic
    data = tmp_path / "dataset.mcap"

    def damage(path: Path, topic: str) -> Path:
        with path.open("rb") as f:
            summary = SeekingReader(f).get_summary()
        assert summary is not None
        (cid,) = [c.id for c in summary.channels.values() if c.topic == topic]
        # the last chunk's: not the first, where /session always makes processing rebuild
        at = [
            c.message_index_offsets[cid]
            for c in summary.chunk_indexes
            if cid in c.message_index_offsets
        ][-1]
        damaged = bytearray(path.read_bytes())
        damaged[at + 23 : at + 31] = (1 << 60).to_bytes(8, "little")  # the first offset
        out = tmp_path / f"damaged-{path.name}"
        out.write_bytes(bytes(damaged))
        return out

    # a topic that processing copies without reading it: the chunk went out as it was
    raw_copy = damage(add_json_topic(raw, tmp_path / "notes.mcap", "/notes"), "/notes")
    assert main(["process", str(raw_copy), "--calibration", str(cal), "--out", str(data)]) == 2
    assert "damaged chunk at byte" in capsys.readouterr().err and not data.exists()
    assert main(["process", str(raw), "--calibration", str(cal), "--out", str(data)]) == 0
    data = damage(data, TOPIC_TCP)  # a derived topic, whose records reprocessing drops

    report = validate_dataset(data)
    assert report.corrupt and "recover" in report.issues[-1].message
    again = tmp_path / "again.mcap"
    assert main(["process", str(data), "--calibration", str(cal), "--out", str(again)]) == 2
    err = capsys.readouterr().err
    assert "damaged chunk at byte" in err and "dataset recover" in err and "Traceback" not in err
    assert not again.exists()
    mended = tmp_path / "mended.mcap"
    assert main(["dataset", "recover", str(data), "--out", str(mended)]) == 0
    assert validate_dataset(mended).ok()
    assert main(["process", str(mended), "--calibration", str(cal), "--out", str(again)]) == 0
