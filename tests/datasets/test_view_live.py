"""LiveViewer (per-frame logging for armcap capture --view), the CLI, and loopback serving."""

from __future__ import annotations

import socket
import sys
import time
import urllib.request
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pytest
from armcap._cli import main
from armcap.capture import (
    KinectFrame,
    LeapFrame,
    SyntheticSession,
    frame_to_message,
    generate_session,
)
from armcap.configs import SyntheticConfig
from armcap.datasets import (
    DatasetWriter,
    IocFitTrajectories,
    LiveViewer,
    ViewError,
    check_bind,
    serve_rrd,
    stop_server,
    write_ioc_fit,
)
from armcap.datasets._view import serve_command
from rerun.chunk import RrdReader


@pytest.fixture(scope="module")
def session() -> SyntheticSession:
    return generate_session(SyntheticConfig(duration_s=2.0, seed=5))


def _rows(path: Path, entity: str) -> dict[str, list[Any]]:
    cols: dict[str, list[Any]] = {}
    for chunk in RrdReader(path).stream():
        if chunk.entity_path.lstrip("/") != entity or chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        for name in batch.schema.names[1:]:
            col = batch.column(batch.schema.names.index(name))
            if pa.types.is_duration(col.type) or pa.types.is_timestamp(col.type):
                col = col.cast(pa.int64())
            cols.setdefault(name, []).extend(col.to_pylist())
    return cols


def _host_ns(frame: KinectFrame | LeapFrame) -> int:
    """A synthetic frame's host time (always set)."""
    assert frame.host_time_ns is not None
    return frame.host_time_ns


# -- LiveViewer --------------------------------------------------------------------------


def test_live_viewer_logs_every_frame(session: SyntheticSession, tmp_path: Path) -> None:
    kinect = list(session.kinect_source().frames())
    leap = list(session.leap_source().frames())
    frames: list[KinectFrame | LeapFrame] = sorted([*kinect, *leap], key=_host_ns)
    out = tmp_path / "live.rrd"
    with LiveViewer(mode="save", save_path=out, leap2kinect=session.truth.leap2kinect) as viewer:
        for frame in frames:
            viewer.log_frame(frame)
    assert viewer.frames_logged == len(frames)
    skel = _rows(out, "world/kinect/skeleton")
    assert len(skel["Points3D:positions"]) == len(kinect)
    assert sorted(skel["time"]) == [f.host_time_ns for f in kinect]
    first = kinect[0].bodies[0]
    i0 = int(np.argmin(skel["time"]))
    drawn = np.isfinite(first.positions_m).all(axis=1)
    np.testing.assert_allclose(skel["Points3D:positions"][i0], first.positions_m[drawn], atol=1e-6)
    assert skel["Points3D:keypoint_ids"][i0] == np.flatnonzero(drawn).tolist()
    hand = _rows(out, "world/kinect/leap/hand")
    assert len(hand["Points3D:positions"]) == len(leap)
    empty = sum(1 for p in hand["Points3D:positions"] if len(p) == 0)
    assert empty == sum(1 for f in leap if not f.hands)
    assert min(_rows(out, "series/leap/confidence")["session_time"]) >= 0


def test_live_viewer_from_one_thread_per_source(session: SyntheticSession, tmp_path: Path) -> None:
    import threading

    kinect = list(session.kinect_source().frames())
    leap = list(session.leap_source().frames())
    out = tmp_path / "threads.rrd"
    with LiveViewer(mode="save", save_path=out) as viewer:
        threads = [
            threading.Thread(target=lambda fs=fs: list(map(viewer.log_frame, fs)))
            for fs in (kinect, leap)
        ]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    assert viewer.frames_logged == len(kinect) + len(leap)
    assert sorted(_rows(out, "world/kinect/skeleton")["time"]) == [f.host_time_ns for f in kinect]
    assert sorted(_rows(out, "world/kinect/leap/hand")["time"]) == [f.host_time_ns for f in leap]


def test_live_viewer_takes_protobuf_messages(session: SyntheticSession, tmp_path: Path) -> None:
    frames = list(session.kinect_source().frames())[:10]
    out = tmp_path / "pb.rrd"
    with LiveViewer(mode="save", save_path=out) as viewer:
        for frame in frames:
            viewer.log_frame(frame_to_message(frame)[1])
    skel = _rows(out, "world/kinect/skeleton")
    assert sorted(skel["time"]) == [f.host_time_ns for f in frames]


def test_live_viewer_refuses_other_objects() -> None:
    viewer = LiveViewer(mode="buffer")
    try:
        with pytest.raises(TypeError, match="expected a Kinect or Leap frame, got str"):
            viewer.log_frame("frame")
    finally:
        viewer.close()
    with pytest.raises(ViewError, match="mode 'save' needs save_path"):
        LiveViewer(mode="save")


# -- bind rules --------------------------------------------------------------------------


def test_bind_is_loopback_unless_given_explicitly() -> None:
    assert check_bind("127.0.0.1", None) == "127.0.0.1"
    assert check_bind("::1", None) == "::1"
    with pytest.raises(ViewError, match="refusing to serve on non-loopback address 0.0.0.0"):
        check_bind("0.0.0.0", None)
    assert check_bind("0.0.0.0", "0.0.0.0") == "0.0.0.0"
    assert check_bind("127.0.0.1", "192.168.1.5") == "192.168.1.5"
    with pytest.raises(ViewError, match="--bind: expected an IP address"):
        check_bind("127.0.0.1", "example.org")
    cmd = serve_command("x.rrd", bind="127.0.0.1", grpc_port=1, web_port=2)
    assert cmd[cmd.index("--bind") + 1] == "127.0.0.1" and cmd[-1] == "x.rrd"


def test_cli_serve_refuses_a_configured_public_bind(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    config = tmp_path / "c.toml"
    config.write_text('[view]\nbind = "0.0.0.0"\n', encoding="utf-8")
    fit = write_ioc_fit(tmp_path / "f.npz", _tiny_fit())
    code = main(["view", str(fit), "--serve", "--config", str(config)])
    assert code == 2
    err = capsys.readouterr().err
    assert "refusing to serve on non-loopback address 0.0.0.0" in err and "--bind" in err


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_served_viewer_listens_on_loopback(tmp_path: Path) -> None:
    from armcap.datasets import save_view

    rrd, _ = save_view([write_ioc_fit(tmp_path / "f.npz", _tiny_fit())], tmp_path / "f.rrd")
    grpc, web = _free_port(), _free_port()
    server = serve_rrd(rrd, bind="127.0.0.1", grpc_port=grpc, web_port=web)
    try:
        status = None
        for _ in range(100):
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{web}/", timeout=1) as resp:
                    status = resp.status
                    page = resp.read(4096).decode("utf-8", "replace")
                break
            except OSError:
                if server.poll() is not None:
                    break
                time.sleep(0.1)
        assert status == 200, "the web viewer did not answer on 127.0.0.1"
        assert "<html" in page.lower()
        # nothing listens on the other interfaces: the kernel's table of listening
        # sockets shows both ports bound to 127.0.0.1 only (no traffic leaves loopback)
        for port in (web, grpc):
            listeners = _listening_addresses(port)
            assert listeners and set(listeners) == {"127.0.0.1"}, (port, listeners)
    finally:
        stop_server(server)
    assert server.poll() is not None


def _listening_addresses(port: int) -> list[str]:
    """Local IPv4/IPv6 addresses with a TCP socket listening on ``port`` (from /proc/net)."""
    import ipaddress

    found: list[str] = []
    for table, width in (("/proc/net/tcp", 8), ("/proc/net/tcp6", 32)):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            local, state = line.split()[1], line.split()[3]
            address_hex, port_hex = local.split(":")
            if state != "0A" or int(port_hex, 16) != port:  # 0A = LISTEN
                continue
            raw = bytes.fromhex(address_hex)
            if width == 8:
                found.append(str(ipaddress.IPv4Address(raw[::-1])))
            else:  # four little-endian 32-bit words
                words = b"".join(raw[i : i + 4][::-1] for i in range(0, 16, 4))
                ip6 = ipaddress.IPv6Address(words)
                found.append(str(ip6.ipv4_mapped or ip6))
    return found


# -- CLI ---------------------------------------------------------------------------------


def _tiny_fit() -> IocFitTrajectories:
    t = np.linspace(0, 1, 11)
    p = np.column_stack([t, t**2, np.zeros_like(t)])
    return IocFitTrajectories(
        model_t_s=t, model_tcp_positions_m=p, reference_t_s=t, reference_tcp_positions_m=p
    )


def test_cli_view_saves_next_to_the_input(
    session: SyntheticSession, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    mcap = tmp_path / "s.mcap"
    with DatasetWriter(mcap, fsync=False) as w:
        for frame in session.kinect_source().frames():
            assert frame.host_time_ns is not None
            w.write(*frame_to_message(frame), log_time_ns=frame.host_time_ns)
    assert main(["view", str(mcap)]) == 0
    out = capsys.readouterr().out
    assert (tmp_path / "s.rrd").is_file()
    assert f"rerun {tmp_path / 's.rrd'}" in out
    assert len(_rows(tmp_path / "s.rrd", "world/kinect/skeleton")["time"]) == len(session.kinect)
    assert main(["view", str(mcap), "--save", str(tmp_path / "x.rrd")]) == 0
    assert (tmp_path / "x.rrd").is_file()


def test_cli_view_calibration_json(session: SyntheticSession, tmp_path: Path) -> None:
    import json

    mcap = tmp_path / "s.mcap"
    with DatasetWriter(mcap, fsync=False) as w:
        for frame in session.leap_source().frames():
            assert frame.host_time_ns is not None
            w.write(*frame_to_message(frame), log_time_ns=frame.host_time_ns)
    truth = tmp_path / "truth.json"
    truth.write_text(json.dumps({"leap2kinect": session.truth.leap2kinect.tolist()}))
    assert main(["view", str(mcap), "--calibration", str(truth)]) == 0
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    assert main(["view", str(mcap), "--calibration", str(bad)]) == 2


def test_cli_view_errors(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    assert main(["view", str(tmp_path / "missing.mcap")]) == 2
    assert "missing.mcap: no such file" in capsys.readouterr().err
    not_mcap = tmp_path / "x.mcap"
    not_mcap.write_bytes(b"hello")
    assert main(["view", str(not_mcap)]) == 2
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    fit = write_ioc_fit(tmp_path / "f.npz", _tiny_fit())
    if sys.platform == "linux":
        assert main(["view", str(fit), "--spawn"]) == 2
        assert "--spawn needs a display" in capsys.readouterr().err


def test_cli_view_help_lists_the_sinks(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["view", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for flag in ("--save", "--spawn", "--serve", "--bind", "--calibration", "--config"):
        assert flag in out


def test_sigterm_to_view_serve_stops_its_server(tmp_path: Path) -> None:
    # Before: the rerun server runs in a session of its own, and SIGTERM ended only
    # armcap: the server went on serving, at 100 % of a core, until someone killed it.
    import signal
    import subprocess

    fit = write_ioc_fit(tmp_path / "f.npz", _tiny_fit())
    grpc, web = _free_port(), _free_port()
    config = tmp_path / "view.toml"
    config.write_text(f"[view]\ngrpc_port = {grpc}\nweb_port = {web}\n")
    proc = subprocess.Popen(
        [sys.executable, "-m", "armcap", "view", str(fit), "--serve", "--config", str(config)],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        assert proc.stdout is not None
        assert "serving on" in proc.stdout.readline()
        for _ in range(100):
            if _listening_addresses(web):
                break
            time.sleep(0.1)
        assert _listening_addresses(web), "the server never listened"
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=20) == 0
        for _ in range(50):
            if not (_listening_addresses(web) or _listening_addresses(grpc)):
                break
            time.sleep(0.1)
        assert not _listening_addresses(web) and not _listening_addresses(grpc)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        if proc.stdout is not None:
            proc.stdout.close()
