"""End-to-end latency of the live Leap client: fake service send -> client yield.

Run: ``python tests/benchmarks/bench_leap_live.py [--frames N] [--speed S]``.
Replays the real ``waiting-short`` recording (repeated, ids and time stamps continued)
through :class:`FakeLeapService` on loopback at its recorded pace (~110 fps) and reads
it with :class:`LeapWebSocketSource`. Prints, in ms, the median and p99 of

- arrival: service ``send`` -> ``host_time_ns`` stamped by the receiving thread;
- yield: service ``send`` -> the consumer holding the parsed frame;

and the sustained rate of an as-fast-as-possible replay. Not collected by pytest.
"""

from __future__ import annotations

import argparse
import copy
import json
import time
from pathlib import Path
from typing import Any

import lzstring
import numpy as np
from armcap.capture import FakeLeapService, LeapWebSocketSource, host_time_ns

DATA = Path(__file__).resolve().parent.parent / "data" / "leap-playback"


def _frames(n: int) -> list[dict[str, Any]]:
    text = (DATA / "waiting-short.json.lz").read_text().strip()
    base: list[dict[str, Any]] = json.loads(lzstring.LZString().decompressFromBase64(text))[
        "frames"
    ]
    span_us = base[-1]["timestamp"] - base[0]["timestamp"] + 9000  # ~one frame gap
    out = []
    for i in range(n):
        rep, k = divmod(i, len(base))
        frame = copy.deepcopy(base[k])
        frame["id"] = base[0]["id"] + i
        frame["timestamp"] = base[k]["timestamp"] + rep * span_us
        out.append(frame)
    return out


def _run(frames: list[dict[str, Any]], *, realtime: bool, speed: float) -> dict[str, float]:
    n = len(frames)
    yield_ns = np.empty(n, dtype=np.int64)
    arrival_ns = np.empty(n, dtype=np.int64)
    with (
        FakeLeapService(frames, realtime=realtime, speed=speed) as service,
        LeapWebSocketSource(service.url, queue_size=n) as source,
    ):
        t0 = time.perf_counter()
        for i in range(n):
            frame = source.poll(timeout_s=10.0)
            if frame is None:
                raise SystemExit(f"only {i} of {n} frames arrived; {source.stats()}")
            yield_ns[i] = host_time_ns()
            assert frame.host_time_ns is not None  # the live source stamps every frame
            arrival_ns[i] = frame.host_time_ns
        elapsed_s = time.perf_counter() - t0
        service.wait_done(10.0)  # the last send stamp is stored just after its send
        sent_ns = np.array(service.send_times_ns[:n], dtype=np.int64)
        stats = source.stats()
    arrival_ms = (arrival_ns - sent_ns) / 1e6
    yield_ms = (yield_ns - sent_ns) / 1e6
    return {
        "frames": n,
        "arrival_median_ms": float(np.median(arrival_ms)),
        "arrival_p99_ms": float(np.percentile(arrival_ms, 99)),
        "yield_median_ms": float(np.median(yield_ms)),
        "yield_p99_ms": float(np.percentile(yield_ms, 99)),
        "rate_hz": n / elapsed_s,
        "dropped": stats.dropped,
        "malformed": stats.malformed,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=600, help="frames per run (default 600)")
    parser.add_argument("--speed", type=float, default=1.0, help="replay speed of the paced run")
    args = parser.parse_args()
    frames = _frames(args.frames)
    for label, realtime in (("recorded pace", True), ("as fast as possible", False)):
        r = _run(frames, realtime=realtime, speed=args.speed)
        print(
            f"{label:>20}: {r['frames']} frames at {r['rate_hz']:.0f} fps; "
            f"send->arrival median {r['arrival_median_ms']:.2f} ms, "
            f"p99 {r['arrival_p99_ms']:.2f} ms; "
            f"send->yield median {r['yield_median_ms']:.2f} ms, p99 {r['yield_p99_ms']:.2f} ms; "
            f"dropped {r['dropped']}, malformed {r['malformed']}"
        )


if __name__ == "__main__":
    main()
