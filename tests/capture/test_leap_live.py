"""LeapWebSocketSource against FakeLeapService replaying the real leapjs-playback frames."""

from __future__ import annotations

import copy
import json
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import lzstring
import numpy as np
import pytest
from armcap.capture import (
    FakeLeapService,
    FrameSource,
    LeapFrame,
    LeapWebSocketSource,
    check_leap_url,
    parse_leap_frame,
)
from armcap.configs import CaptureConfig, ConfigError

DATA = Path(__file__).parent.parent / "data" / "leap-playback"
#: Replay speed-up: the real recordings last about 1 s each.
SPEED = 4.0
#: Generous upper bound on any wait in these tests, s (never reached when things work).
DEADLINE_S = 10.0


def _plain_frames(name: str) -> list[dict[str, Any]]:
    text = (DATA / name).read_text().strip()
    frames: list[dict[str, Any]] = json.loads(lzstring.LZString().decompressFromBase64(text))[
        "frames"
    ]
    return frames


@pytest.fixture(scope="module")
def waiting() -> list[dict[str, Any]]:
    return _plain_frames("waiting-short.json.lz")


@pytest.fixture(autouse=True)
def _no_thread_left_behind() -> Iterator[None]:
    yield
    names = [t.name for t in threading.enumerate() if t.name.startswith("armcap-")]
    assert names == [], f"threads still running after the test: {names}"


def _take(source: LeapWebSocketSource, n: int) -> list[LeapFrame]:
    """The next ``n`` frames, failing instead of hanging if they do not come."""
    out: list[LeapFrame] = []
    deadline = time.monotonic() + DEADLINE_S
    while len(out) < n:
        frame = source.poll(timeout_s=max(deadline - time.monotonic(), 0.0))
        if frame is None:
            pytest.fail(f"got {len(out)} of {n} frames; stats {source.stats()}")
        out.append(frame)
    return out


def _wait_until(predicate: Callable[[], object], what: str) -> None:
    deadline = time.monotonic() + DEADLINE_S
    while not predicate():
        if time.monotonic() > deadline:
            pytest.fail(f"timed out waiting for {what}")
        time.sleep(0.01)


def _fast_source(url: str, **kwargs: Any) -> LeapWebSocketSource:
    kwargs.setdefault("reconnect_initial_s", 0.02)
    kwargs.setdefault("reconnect_max_s", 0.08)
    return LeapWebSocketSource(url, **kwargs)


def test_client_receives_every_recorded_frame_in_order_in_si(waiting: list[dict[str, Any]]) -> None:
    with (
        FakeLeapService(waiting, speed=SPEED) as service,
        _fast_source(service.url) as source,
    ):
        assert isinstance(source, FrameSource)
        assert source.device == "leap"
        got = _take(source, len(waiting))
        stats = source.stats()
        hello = list(service.client_messages)

    assert [f.frame_id for f in got] == [f["id"] for f in waiting]
    assert [f.device_time_ns for f in got] == [f["timestamp"] * 1000 for f in waiting]
    # SI values equal the reader's conversion of the same real frames (mm -> m).
    for frame, raw in zip(got, waiting, strict=True):
        expected = parse_leap_frame(raw)
        assert len(frame.hands) == len(raw["hands"])
        for hand, ref, raw_hand in zip(frame.hands, expected.hands, raw["hands"], strict=True):
            np.testing.assert_array_equal(hand.palm_position_m, ref.palm_position_m)
            np.testing.assert_allclose(
                hand.palm_position_m, np.array(raw_hand["palmPosition"]) / 1000.0
            )
            np.testing.assert_array_equal(hand.finger_tips_m, ref.finger_tips_m)
            assert hand.side == "right"
    confidences = [h.confidence for f in got for h in f.hands]
    assert min(confidences) >= 0.69 and max(confidences) <= 1.0
    palms_y = np.array([h.palm_position_m[1] for f in got for h in f.hands])
    assert np.all((palms_y > 0.03) & (palms_y < 0.6))  # metres above the device

    host = np.array([f.host_time_ns for f in got], dtype=np.int64)
    assert np.all(np.diff(host) > 0)
    # Replayed at the recorded pace (sped up): arrival spans most of the recording.
    recorded_span_ns = (waiting[-1]["timestamp"] - waiting[0]["timestamp"]) * 1000
    assert host[-1] - host[0] >= 0.8 * recorded_span_ns / SPEED

    assert stats.frames_received == len(waiting)
    assert (stats.dropped, stats.malformed, stats.reconnects) == (0, 0, 0)
    assert stats.events == 1
    assert stats.protocol_version == 6 and stats.service_version == service.service_version
    assert hello[:3] == [{"enableGestures": False}, {"background": True}, {"focused": True}]


def test_client_reconnects_after_the_service_goes_away(waiting: list[dict[str, Any]]) -> None:
    down_s = 0.3
    with (
        FakeLeapService(waiting, speed=2 * SPEED, disconnect_after=40, down_s=down_s) as service,
        _fast_source(service.url) as source,
    ):
        got = _take(source, len(waiting))
        stats = source.stats()
        connections = service.connections

    assert [f.frame_id for f in got] == [f["id"] for f in waiting]
    assert stats.reconnects == 1 and stats.connections == 2 == connections
    assert stats.failed_attempts >= 1  # it retried while the service was down
    assert stats.connected
    host = np.array([f.host_time_ns for f in got], dtype=np.int64)
    assert np.all(np.diff(host) > 0)
    # The outage shows as a gap of at least down_s between frames 40 and 41.
    assert host[40] - host[39] >= down_s * 1e9
    assert stats.frames_received == len(waiting) and stats.dropped == 0


def test_client_retries_with_backoff_until_the_service_appears(
    waiting: list[dict[str, Any]],
) -> None:
    absent_s = 0.4
    with (
        FakeLeapService(waiting[:20], speed=SPEED, absent_for_s=absent_s) as service,
        _fast_source(service.url) as source,
    ):
        _wait_until(lambda: source.stats().failed_attempts >= 1, "a failed attempt")
        assert not source.stats().connected
        assert "refused" in (source.stats().last_error or "").lower()
        got = _take(source, 20)
        stats = source.stats()

    assert [f.frame_id for f in got] == [f["id"] for f in waiting[:20]]
    assert stats.connections == 1 and stats.reconnects == 0
    # Backoff 0.02, 0.04, 0.08, 0.08 ... s: a handful of attempts in 0.4 s, where a
    # fixed 0.02 s retry would make about 20.
    assert 2 <= stats.failed_attempts <= 12


def test_malformed_messages_are_skipped_and_counted(waiting: list[dict[str, Any]]) -> None:
    bad_field = copy.deepcopy(waiting[21])
    bad_field["hands"][0]["palmPosition"] = "here"
    no_id = copy.deepcopy(waiting[22])
    del no_id["id"]
    frames: list[dict[str, Any] | str] = [
        *waiting[:20],
        "{not json",
        bad_field,
        no_id,
        "[1, 2]",
        *waiting[23:40],
    ]
    with (
        FakeLeapService(frames, speed=SPEED) as service,
        _fast_source(service.url) as source,
    ):
        got = _take(source, 20 + 17)
        _wait_until(service.wait_done, "the end of the replay")
        stats = source.stats()

    expected_ids = [f["id"] for f in waiting[:20]] + [f["id"] for f in waiting[23:40]]
    assert [f.frame_id for f in got] == expected_ids
    assert stats.malformed == 4
    assert stats.frames_received == 37
    assert stats.connections == 1  # not fatal: the same connection went on
    assert stats.last_error is not None
    assert "list" in stats.last_error or "expected a frame" in stats.last_error


def test_the_parse_error_names_the_field(waiting: list[dict[str, Any]]) -> None:
    bad_field = copy.deepcopy(waiting[1])
    bad_field["hands"][0]["palmPosition"] = "here"
    with (
        FakeLeapService([waiting[0], bad_field, waiting[2]], realtime=False) as service,
        _fast_source(service.url) as source,
    ):
        got = _take(source, 2)
        stats = source.stats()
    assert [f.frame_id for f in got] == [waiting[0]["id"], waiting[2]["id"]]
    assert stats.malformed == 1
    # Message 1 is the greeting, 2 the device event, 3 the first frame.
    assert stats.last_error is not None
    assert "connection 1, message 4: Leap frame field 'hands[0].palmPosition'" in stats.last_error


def test_full_queue_drops_the_oldest_and_counts(waiting: list[dict[str, Any]]) -> None:
    n = len(waiting)
    with (
        FakeLeapService(waiting, realtime=False) as service,
        _fast_source(service.url, queue_size=10) as source,
    ):
        _wait_until(lambda: source.stats().frames_received == n, "every frame")
        assert source.dropped == n - 10
        assert source.stats().dropped == n - 10
    # Closed: the queue still holds the 10 newest frames, then frames() ends.
    kept = list(source.frames())
    assert [f.frame_id for f in kept] == [f["id"] for f in waiting[-10:]]
    assert source.poll() is None


def test_frames_filters_on_device_time(waiting: list[dict[str, Any]]) -> None:
    start_ns = waiting[10]["timestamp"] * 1000
    end_ns = waiting[30]["timestamp"] * 1000
    with (
        FakeLeapService(waiting[:40], realtime=False) as service,
        _fast_source(service.url) as source,
    ):
        got = list(source.frames(start_ns=start_ns, end_ns=end_ns))
    assert [f.frame_id for f in got] == [f["id"] for f in waiting[10:30]]


def test_closed_source_cannot_restart() -> None:
    source = _fast_source("ws://127.0.0.1:9/v6.json")  # nothing listens on port 9
    source.start()
    _wait_until(lambda: source.stats().failed_attempts >= 1, "a failed attempt")
    source.close()
    assert not source.stats().connected
    with pytest.raises(ConfigError, match="closed"):
        source.start()


def test_only_loopback_by_default() -> None:
    with pytest.raises(ConfigError, match="not loopback"):
        LeapWebSocketSource("ws://192.168.1.20:6437/v6.json")
    with pytest.raises(ConfigError, match="not loopback"):
        LeapWebSocketSource("ws://leap.example.org:6437/v6.json")
    with pytest.raises(ConfigError, match="expected a ws:// URL"):
        LeapWebSocketSource("http://127.0.0.1:6437/v6.json")
    assert check_leap_url("ws://[::1]:6437/v6.json") == "ws://[::1]:6437/v6.json"
    remote = "ws://192.168.1.20:6437/v6.json"
    assert check_leap_url(remote, allow_remote=True) == remote


def test_bad_settings_are_rejected() -> None:
    with pytest.raises(ConfigError, match="reconnect_max_s"):
        LeapWebSocketSource(reconnect_initial_s=1.0, reconnect_max_s=0.5)
    with pytest.raises(ConfigError, match="queue_size"):
        LeapWebSocketSource(queue_size=0)
    with pytest.raises(ConfigError, match="disconnect_after"):
        FakeLeapService([{"id": 1, "timestamp": 0}], disconnect_after=1)


def test_from_config_takes_the_capture_settings() -> None:
    config = CaptureConfig(reconnect_initial_s=0.1, reconnect_max_s=0.4, leap_queue_size=7)
    source = LeapWebSocketSource.from_config(config, url="ws://127.0.0.1:7000/v6.json")
    assert source.name == "ws://127.0.0.1:7000/v6.json"
    assert (source.reconnect_initial_s, source.reconnect_max_s) == (0.1, 0.4)
    assert source.queue_size == 7
    assert LeapWebSocketSource.from_config(CaptureConfig()).name == CaptureConfig().leap_url


def test_demo_repeat_continues_ids_and_time_stamps(waiting: list[dict[str, Any]]) -> None:
    from armcap.capture._fake_leap_demo import _repeated

    frames = _repeated(waiting[:5], 3)
    ids = [f["id"] for f in frames]
    stamps = np.array([f["timestamp"] for f in frames])
    assert len(frames) == 15 and len(set(ids)) == 15 and ids == sorted(ids)
    assert np.all(np.diff(stamps) > 0)
    assert frames[5]["hands"] == waiting[0]["hands"]


def test_capture_cli_allows_a_remote_leap_only_when_asked(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Before: the error said "pass allow_remote=True", which the command line could not.
    from armcap._cli import main
    from armcap._cli_capture import _open, _SyntheticCache
    from armcap.configs import ArmcapConfig

    remote = "ws://192.168.1.20:6437/v6.json"
    out = tmp_path / "s.mcap"
    assert main(["capture", "--leap", remote, "--out", str(out), "--duration", "0.2"]) == 2
    assert "not loopback" in (err := capsys.readouterr().err) and "--leap-allow-remote" in err
    config = ArmcapConfig()
    source = _open(remote, "leap", config, _SyntheticCache(config), allow_remote=True)
    assert isinstance(source, LeapWebSocketSource) and source.name == remote
