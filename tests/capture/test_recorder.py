"""record_session and ``armcap capture``: complete files, Ctrl-C, SIGKILL + recover."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from armcap.capture import (
    KinectFrame,
    LeapFrame,
    LeapWebSocketSource,
    RecorderStatus,
    SyntheticSession,
    format_status,
    format_summary,
    frame_from_message,
    generate_session,
    record_session,
)
from armcap.configs import CaptureConfig, SyntheticConfig
from armcap.datasets import (
    TOPIC_KINECT_FRAMES,
    TOPIC_LEAP_FRAMES,
    DatasetReader,
    dataset_info,
    recover,
)


@pytest.fixture(scope="module")
def session() -> SyntheticSession:
    return generate_session(SyntheticConfig(duration_s=6.0, seed=5))


def _frames_equal(a: KinectFrame | LeapFrame, b: KinectFrame | LeapFrame) -> bool:
    if a.device_time_ns != b.device_time_ns or a.host_time_ns != b.host_time_ns:
        return False
    if isinstance(a, KinectFrame):
        assert isinstance(b, KinectFrame)
        return all(
            np.array_equal(x.positions_m, y.positions_m, equal_nan=True)
            and np.array_equal(x.tracking_state, y.tracking_state)
            for x, y in zip(a.bodies, b.bodies, strict=True)
        )
    assert isinstance(b, LeapFrame)
    return all(
        np.array_equal(x.finger_joints_m, y.finger_joints_m, equal_nan=True)
        and x.confidence == y.confidence
        for x, y in zip(a.hands, b.hands, strict=True)
    )


def test_fast_replay_writes_every_frame_unchanged(
    session: SyntheticSession, tmp_path: Path
) -> None:
    out = tmp_path / "raw.mcap"
    summary = record_session(
        [session.kinect_source(), session.leap_source()],
        out,
        metadata={"subject": "s9", "arm": "right"},
        calibration_toml="[calibration]\n",
    )
    assert summary.stopped_by == "end" and not summary.errors
    assert summary.messages[TOPIC_KINECT_FRAMES] == len(session.kinect)
    assert summary.messages[TOPIC_LEAP_FRAMES] == len(session.leap)
    assert summary.dropped == 0
    info = dataset_info(out)
    assert info.from_summary
    assert info.session["subject"] == "s9"
    assert info.session["kinect_source"].startswith("synthetic:kinect")
    assert info.attachments == ("calibration.toml",)
    with DatasetReader(out) as reader:
        for topic, source in (
            (TOPIC_KINECT_FRAMES, session.kinect_source()),
            (TOPIC_LEAP_FRAMES, session.leap_source()),
        ):
            got = list(reader.messages(topic))
            want: list[KinectFrame | LeapFrame] = list(source.frames())
            assert len(got) == len(want)
            assert all(
                _frames_equal(frame_from_message(topic, m.message), f)
                for m, f in zip(got, want, strict=True)
            )
            # Fast replay: log_time is the frame's own host time stamp (deterministic).
            assert [m.log_time_ns for m in got] == [f.host_time_ns for f in want]
            assert [m.publish_time_ns for m in got] == [f.device_time_ns for f in want]
    kinect = summary.sensors[0]
    assert kinect.device == "kinect" and kinect.frames == len(session.kinect)
    # The synthetic Kinect drops ~1% of frames; the recorder counts them from time gaps.
    true_missing = int(np.sum(np.round(np.diff(session.kinect.device_time_ns) / (1e9 / 30)) - 1))
    assert kinect.missing_frames == true_missing
    assert "kinect" in format_summary(summary)


def test_duration_cuts_recorded_time(session: SyntheticSession, tmp_path: Path) -> None:
    out = tmp_path / "short.mcap"
    summary = record_session([session.kinect_source()], out, duration_s=2.0)
    assert summary.stopped_by == "duration"
    with DatasetReader(out) as reader:
        arrays = reader.read_kinect_arrays()
    span_s = (arrays.device_times_ns[-1] - arrays.device_times_ns[0]) / 1e9
    assert 1.9 < span_s < 2.0
    assert 55 <= len(arrays.times_ns) <= 61


def test_duration_is_wall_time_with_a_live_source_that_never_connects(
    session: SyntheticSession, tmp_path: Path
) -> None:
    # Before: the Leap service not running, the recorder waited for its first frame
    # forever (--duration counted from a source's first frame) and said nothing of why.
    leap = LeapWebSocketSource(
        "ws://127.0.0.1:9/v6.json", reconnect_initial_s=0.02, reconnect_max_s=0.05
    )  # nothing listens on port 9
    statuses: list[RecorderStatus] = []
    t0 = time.monotonic()
    try:
        summary = record_session(
            [session.kinect_source(), leap],
            tmp_path / "no-leap.mcap",
            duration_s=0.5,
            config=CaptureConfig(status_interval_s=0.1),
            status_callback=statuses.append,
        )
    finally:
        leap.close()
    assert time.monotonic() - t0 < 5.0
    assert summary.stopped_by == "duration"
    kinect, live = summary.sensors
    assert 13 <= kinect.frames <= 16 and live.frames == 0  # 0.5 s of the file at 30 Hz
    assert live.link.startswith("never connected: connect ws://127.0.0.1:9/v6.json")
    assert "refused" in live.link.lower() and kinect.link == ""
    assert "NOT CONNECTED" in format_status(statuses[-1])
    assert "never connected" in format_summary(summary)
    assert dataset_info(tmp_path / "no-leap.mcap").from_summary


class _BrokenSource:
    device = "leap"
    name = "broken"

    def frames(
        self, *, start_ns: int | None = None, end_ns: int | None = None
    ) -> Iterator[LeapFrame]:
        yield from generate_session(SyntheticConfig(duration_s=1.0, seed=1)).leap_source().frames()
        raise OSError("device unplugged")


def test_failing_source_is_reported_and_file_stays_valid(
    session: SyntheticSession, tmp_path: Path
) -> None:
    out = tmp_path / "broken.mcap"
    summary = record_session([session.kinect_source(), _BrokenSource()], out)
    assert summary.stopped_by == "error"
    assert summary.errors == ("broken: OSError: device unplugged",)
    info = dataset_info(out)
    assert info.topics[TOPIC_KINECT_FRAMES].messages == len(session.kinect)
    assert info.topics[TOPIC_LEAP_FRAMES].messages > 50


def test_realtime_stop_event_finishes_file_and_reports_status(
    session: SyntheticSession, tmp_path: Path
) -> None:
    out = tmp_path / "rt.mcap"
    stop = threading.Event()
    statuses: list[RecorderStatus] = []
    timer = threading.Timer(0.8, stop.set)
    timer.start()
    summary = record_session(
        [session.kinect_source(), session.leap_source()],
        out,
        realtime=True,
        stop_event=stop,
        config=CaptureConfig(status_interval_s=0.2, flush_interval_s=0.2),
        status_callback=statuses.append,
    )
    timer.cancel()
    assert summary.stopped_by == "interrupt"
    assert 0.7 < summary.elapsed_s < 3.0
    assert len(statuses) >= 2
    line = format_status(statuses[-1])
    assert "kinect" in line and "leap" in line and "MB" in line
    info = dataset_info(out)  # complete, with a summary section
    assert info.from_summary
    # Paced at the recorded rate: about 0.8 s of 30 Hz Kinect frames, not all 6 s.
    assert 10 <= info.topics[TOPIC_KINECT_FRAMES].messages <= 60


class _EmptySource:
    device = "leap"
    name = "empty.json"

    def frames(
        self, *, start_ns: int | None = None, end_ns: int | None = None
    ) -> Iterator[LeapFrame]:
        yield from ()


def test_a_source_without_frames_is_named_in_the_summary(
    session: SyntheticSession, tmp_path: Path
) -> None:
    summary = record_session([session.kinect_source(), _EmptySource()], tmp_path / "e.mcap")
    text = format_summary(summary)
    assert "leap (empty.json): 0 frames" in text
    assert text.count("no frames: the source delivered none") == 1  # not for the Kinect


def test_no_sources_is_an_error(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="no sources"):
        record_session([], tmp_path / "x.mcap")


# -- the CLI as a subprocess: Ctrl-C and SIGKILL --------------------------------------


def _start_capture(tmp_path: Path, name: str) -> tuple[subprocess.Popen[bytes], Path]:
    cfg = tmp_path / "cfg.toml"
    cfg.write_text("[synthetic]\nduration_s = 20.0\n[capture]\nfsync = false\n")
    out = tmp_path / name
    cmd = [
        sys.executable,
        "-m",
        "armcap",
        "capture",
        "--kinect",
        "synthetic",
        "--leap",
        "synthetic",
        "--realtime",
        "--out",
        str(out),
        "--subject",
        "s1",
        "--config",
        str(cfg),
    ]
    # Ctrl-C in a terminal: SIGINT at its default, even when this test runs with it
    # ignored (a background job of a script), which the child would inherit and Python
    # would then leave ignored.
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, preexec_fn=_default_sigint
    )
    return proc, out


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _wait_recording(proc: subprocess.Popen[bytes], out: Path, *, seconds: float) -> None:
    """Wait until the recorder has flushed its first chunk, then ``seconds`` more."""
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            assert proc.stderr is not None
            raise AssertionError(f"recorder exited early: {proc.stderr.read().decode()}")
        if out.exists() and out.stat().st_size > 20_000:
            break
        time.sleep(0.05)
    else:
        proc.kill()
        raise AssertionError("recorder wrote nothing within 30 s")
    time.sleep(seconds)


def test_sigint_gives_a_valid_file(tmp_path: Path) -> None:
    proc, out = _start_capture(tmp_path, "int.mcap")
    try:
        _wait_recording(proc, out, seconds=0.5)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, stderr.decode()
    assert b"stopped by interrupt" in stdout
    info = dataset_info(out)
    assert info.from_summary
    assert info.session["subject"] == "s1"
    assert info.topics[TOPIC_KINECT_FRAMES].messages > 20


@pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs SIGKILL")
def test_sigkill_then_recover_loses_at_most_about_a_second(tmp_path: Path) -> None:
    proc, out = _start_capture(tmp_path, "killed.mcap")
    assert proc.stdout is not None and proc.stderr is not None
    try:
        _wait_recording(proc, out, seconds=1.7)
        killed_ns = time.time_ns()
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.stdout.close()
        proc.stderr.close()
    with pytest.raises(Exception, match="armcap dataset recover"):
        dataset_info(out)
    result = recover(out)
    assert not result.complete
    assert result.last_log_time_ns is not None
    assert result.messages[TOPIC_KINECT_FRAMES] >= 30  # at least a second was kept
    lost_s = (killed_ns - result.last_log_time_ns) / 1e9
    assert lost_s <= 1.5, f"lost {lost_s:.2f} s of data"
    info = dataset_info(result.output)
    assert info.session["subject"] == "s1"
    with DatasetReader(result.output) as reader:
        kinect = reader.read_kinect_arrays()
    assert np.all(np.diff(kinect.device_times_ns) > 0)
