"""The web viewer renders a session: a screenshot from headless Chromium shows the skeleton.

Opt-in (slow: the viewer's WebAssembly runs on Chromium's software rasteriser): set
``ARMCAP_VIEW_SCREENSHOT=1`` and have ``chromium`` on the PATH. The screenshot is taken
through the DevTools protocol once the page has had time to draw, and is saved next to
the test's temporary files for a look by eye.
"""

from __future__ import annotations

import asyncio
import base64
import json
import os
import shutil
import socket
import subprocess
import time
import urllib.parse
import urllib.request
from pathlib import Path
from typing import Any

import numpy as np
import pytest

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
pytestmark = pytest.mark.skipif(
    CHROMIUM is None or os.environ.get("ARMCAP_VIEW_SCREENSHOT") != "1",
    reason="set ARMCAP_VIEW_SCREENSHOT=1 with chromium installed to run the screenshot check",
)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _green_pixels(png: bytes) -> int:
    import cv2

    decoded = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    if decoded is None:
        return 0
    img = decoded[:, :, ::-1].astype(int)
    # Tracked joints are (60, 200, 90); shading darkens and lightens them.
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return int(np.count_nonzero((g > 120) & (g > r + 60) & (g > b + 50)))


async def _screenshots(ws_url: str, url: str, *, until_s: float) -> bytes:
    import websockets

    async with websockets.connect(ws_url, max_size=None, proxy=None, ping_interval=None) as ws:
        n = 0

        async def call(method: str, **params: object) -> dict[str, Any]:
            nonlocal n
            n += 1
            await ws.send(json.dumps({"id": n, "method": method, "params": params}))
            while True:
                msg = json.loads(await ws.recv())
                if msg.get("id") == n:
                    return dict(msg)

        await call("Page.enable")
        await call("Page.navigate", url=url)
        deadline = time.monotonic() + until_s
        png = b""
        while time.monotonic() < deadline:
            await asyncio.sleep(5)
            shot = await call("Page.captureScreenshot", format="png")
            png = base64.b64decode(shot["result"]["data"])
            if _green_pixels(png) > 200:
                break
        return png


def test_web_viewer_draws_the_skeleton(tmp_path: Path) -> None:
    from armcap.capture import frame_to_message, generate_session
    from armcap.configs import SyntheticConfig
    from armcap.datasets import DatasetWriter, save_view, serve_rrd, stop_server

    session = generate_session(SyntheticConfig(duration_s=3.0, seed=4))
    mcap = tmp_path / "s.mcap"
    with DatasetWriter(mcap, fsync=False) as w:
        for frame in session.kinect_source().frames():
            assert frame.host_time_ns is not None
            w.write(*frame_to_message(frame), log_time_ns=frame.host_time_ns)
    rrd, _ = save_view([mcap], tmp_path / "s.rrd")
    grpc, web, devtools = _free_port(), _free_port(), _free_port()
    server = serve_rrd(rrd, bind="127.0.0.1", grpc_port=grpc, web_port=web)
    chrome = subprocess.Popen(
        [
            str(CHROMIUM),
            "--headless=new",
            "--no-sandbox",
            "--use-angle=swiftshader",
            "--enable-unsafe-swiftshader",
            "--window-size=1400,900",
            f"--remote-debugging-port={devtools}",
            "--remote-debugging-address=127.0.0.1",
            f"--user-data-dir={tmp_path / 'chromium'}",
            "about:blank",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        tabs: list[Any] = []
        for _ in range(200):
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{devtools}/json", timeout=1) as r:
                    tabs = json.load(r)
                break
            except OSError:
                time.sleep(0.1)
        page = next(t for t in tabs if t["type"] == "page")
        proxy = urllib.parse.quote(f"rerun+http://127.0.0.1:{grpc}/proxy", safe="")
        # WebGPU on the software rasteriser cannot allocate the viewer's buffers; WebGL can.
        url = f"http://127.0.0.1:{web}/?url={proxy}&renderer=webgl"
        png = asyncio.run(_screenshots(page["webSocketDebuggerUrl"], url, until_s=150))
    finally:
        chrome.terminate()
        chrome.wait(timeout=10)
        stop_server(server)
    (tmp_path / "screenshot.png").write_bytes(png)
    assert _green_pixels(png) > 200, f"no skeleton drawn; see {tmp_path / 'screenshot.png'}"
