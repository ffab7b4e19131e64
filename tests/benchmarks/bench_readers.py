"""Reader throughput in frames per second for each recording format (a script, not a test).

Run: ``python tests/benchmarks/bench_readers.py``. Each format is read from the fixtures
in tests/data (or from a synthetic session written in that format), several passes,
best of three; the time includes opening (decompression and JSON parsing).
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from armcap.capture import (
    LeapPlaybackReader,
    generate_session,
    open_source,
    write_kinect_csv,
    write_leap_jsonl,
    write_leap_playback,
)
from armcap.configs import SyntheticConfig

DATA = Path(__file__).resolve().parent.parent / "data"

_Frame = TypeVar("_Frame")


def _rate(path: Path, repeat: int = 3) -> tuple[int, float]:
    best = float("inf")
    n = 0
    for _ in range(repeat):
        t0 = time.perf_counter()
        with open_source(path) as reader:
            n = sum(1 for _ in reader.frames())
        best = min(best, time.perf_counter() - t0)
    return n, n / best


def _write_rate(label: str, write: Callable[[list[_Frame]], object], frames: list[_Frame]) -> None:
    t0 = time.perf_counter()
    write(frames)
    dt = time.perf_counter() - t0
    print(f"{'write ' + label:<44s} {len(frames):6d} frames {len(frames) / dt:10.0f} frames/s")


def main() -> None:
    tmp = Path(tempfile.mkdtemp(prefix="armcap-bench-"))
    session = generate_session(SyntheticConfig(duration_s=60.0, seed=1))
    kinect = list(session.kinect_source().frames())
    leap = list(session.leap_source().frames())
    write_kinect_csv(tmp / "synthetic.csv", kinect)
    write_leap_jsonl(tmp / "synthetic.jsonl", leap)
    write_leap_playback(tmp / "synthetic.json", leap, compress=False)
    real_leap = list(LeapPlaybackReader(DATA / "leap-playback" / "wave.json.lz").frames())
    cases = {
        "kinect-csv (real joints.csv)": DATA / "kinect-csv" / "joints.csv",
        "kinect-csv (synthetic 60 s)": tmp / "synthetic.csv",
        "ntu .skeleton (fixture)": DATA / "ntu" / "S001C001P001R001A023.skeleton",
        "azure json (fixture)": DATA / "azure" / "wave_offline_processor.json",
        "leap-playback lz, plain (real wave)": DATA / "leap-playback" / "wave.json.lz",
        "leap-playback lz, packed (real pinch)": DATA / "leap-playback" / "pinch-57fps.json.lz",
        "leap-playback json (synthetic 60 s)": tmp / "synthetic.json",
        "leap jsonl (synthetic 60 s)": tmp / "synthetic.jsonl",
    }
    print(f"{'read':<44s} {'frames':>13s} {'frames/s':>10s}")
    for label, path in cases.items():
        n, rate = _rate(path)
        print(f"{label:<44s} {n:6d} frames {rate:10.0f} frames/s")
    _write_rate("kinect-csv", lambda f: write_kinect_csv(tmp / "w.csv", f), kinect)
    _write_rate("leap jsonl", lambda f: write_leap_jsonl(tmp / "w.jsonl", f), leap)
    _write_rate(
        "leap-playback lz (real wave)",
        lambda f: write_leap_playback(tmp / "w.json.lz", f, compress=True),
        real_leap,
    )


if __name__ == "__main__":
    main()
