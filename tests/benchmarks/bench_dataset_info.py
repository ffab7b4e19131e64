"""``armcap dataset info`` on a large file, with and without its summary section.

Run: ``python tests/benchmarks/bench_dataset_info.py [--mb 1000] [--keep DIR]``.

Writes a raw-session MCAP of about ``--mb`` MB in a temporary directory (removed after,
unless ``--keep``): a 60 s synthetic session is recorded once with ``record_session``, and
its raw topics (``/kinect/frames``, ``/leap/frames``) are written again and again with
shifted time stamps by ``DatasetWriter.write_batch`` (the project's writer: protobuf, zstd
chunks, summary section). Prints the file size and write time, then the time of
``dataset_info`` (library, CPU and wall) and of ``armcap dataset info FILE --json``
(subprocess, wall, including Python start-up), on the complete file, on a copy without its
summary section (data section and footer intact: ``info`` answers by a scan and says so)
and on a copy cut inside its last chunk (a crashed recording: ``info`` reports it as
truncated and suggests ``armcap dataset recover``, as the issue's ``validate`` asks).
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from armcap.capture import generate_session, record_session
from armcap.configs import CaptureConfig, SyntheticConfig
from armcap.datasets import (
    TOPIC_KINECT_FRAMES,
    TOPIC_LEAP_FRAMES,
    CorruptDatasetError,
    DatasetReader,
    DatasetWriter,
    dataset_info,
)


def write_large(folder: Path, target_mb: float) -> tuple[Path, float, int]:
    """A raw-session MCAP of about ``target_mb`` MB; returns (path, write wall s, repeats)."""
    seed = folder / "seed.mcap"
    session = generate_session(SyntheticConfig(duration_s=60.0, seed=0))
    record_session(
        [session.kinect_source(), session.leap_source()],
        seed,
        config=CaptureConfig(fsync=False),
    )
    with DatasetReader(seed) as reader:
        session_meta = dict(reader.session)
        rows = [
            (m.topic, m.message, m.log_time_ns, m.publish_time_ns)
            for m in reader.messages([TOPIC_KINECT_FRAMES, TOPIC_LEAP_FRAMES])
        ]
    span_ns = rows[-1][2] - rows[0][2] + 33_333_333
    seed_mb = seed.stat().st_size / 1e6
    repeats = max(1, round(target_mb / seed_mb))
    out = folder / "large.mcap"
    t0 = time.perf_counter()
    with DatasetWriter(out, metadata=session_meta, fsync=False) as writer:
        for k in range(repeats):
            shift = k * span_ns
            writer.write_batch((t, m, log + shift, pub + shift) for t, m, log, pub in rows)
    return out, time.perf_counter() - t0, repeats


def time_info(path: Path) -> tuple[float, float, dict[str, Any]]:
    """(CPU s, wall s, json dict) of the library call."""
    c0, w0 = time.process_time(), time.perf_counter()
    info = dataset_info(path)
    return time.process_time() - c0, time.perf_counter() - w0, info.to_json_dict()


def time_cli(path: Path) -> tuple[float, int, str]:
    """(wall s, exit code, first line of stdout or stderr) of ``armcap dataset info --json``."""
    w0 = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-m", "armcap", "dataset", "info", str(path), "--json"],
        capture_output=True,
        text=True,
        check=False,
    )
    wall = time.perf_counter() - w0
    if done.returncode == 0:
        summary = json.loads(done.stdout)
        line = f"from_summary={summary['from_summary']}, {summary['message_count']} messages"
    else:
        line = (done.stderr.strip().splitlines() or [""])[-1]
    return wall, done.returncode, line


MAGIC = b"\x89MCAP0\r\n"


def strip_summary(path: Path, out: Path) -> int:
    """Copy ``path`` without its summary section: data section, then a Footer whose
    summary_start is 0 (a valid MCAP file without summary, as some writers make).
    Returns the data section's end offset."""
    size = path.stat().st_size
    with path.open("rb") as f:
        f.seek(size - len(MAGIC) - 29)
        footer = f.read(29)
    if footer[0] != 0x02:
        raise SystemExit(f"{path}: no footer record before the closing magic")
    summary_start = int.from_bytes(footer[9:17], "little")
    with path.open("rb") as src, out.open("wb") as dst:
        remaining = summary_start
        while remaining:
            block = src.read(min(remaining, 64 << 20))
            dst.write(block)
            remaining -= len(block)
        dst.write(b"\x02" + (20).to_bytes(8, "little") + bytes(20) + MAGIC)
    return summary_start


def report(path: Path, what: str) -> None:
    """Time the library call and the CLI on ``path`` and print one line each."""
    try:
        cpu, wall, summary = time_info(path)
        print(
            f"dataset_info, {what}: {cpu:.2f} s CPU, {wall:.2f} s wall, "
            f"from_summary={summary['from_summary']}, {summary['message_count']} messages"
        )
    except CorruptDatasetError as exc:
        print(f"dataset_info, {what}: CorruptDatasetError: {exc}")
    wall, code, line = time_cli(path)
    print(f"armcap dataset info --json, {what}: {wall:.2f} s wall, exit {code}: {line}")
    done = subprocess.run(
        [sys.executable, "-m", "armcap", "dataset", "info", str(path)],
        capture_output=True,
        text=True,
        check=False,
    )
    first = (done.stdout or done.stderr).strip().splitlines()[:1]
    print(
        f"armcap dataset info (text), {what}: exit {done.returncode}: {first[0] if first else ''}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mb", type=float, default=1000.0, help="target file size (MB)")
    parser.add_argument("--keep", type=Path, help="write here and keep the files")
    args = parser.parse_args()
    folder = args.keep or Path(tempfile.mkdtemp(prefix="bench_info_"))
    folder.mkdir(parents=True, exist_ok=True)
    try:
        path, write_s, repeats = write_large(folder, args.mb)
        size_mb = path.stat().st_size / 1e6
        print(
            f"wrote {size_mb:.0f} MB ({repeats} x a 60 s raw session) in {write_s:.1f} s wall "
            f"({size_mb / write_s:.0f} MB/s)"
        )
        cpu, wall, summary = time_info(path)
        print(
            f"dataset_info, complete file: {cpu * 1e3:.1f} ms CPU, {wall * 1e3:.1f} ms wall, "
            f"from_summary={summary['from_summary']}, {summary['message_count']} messages, "
            f"{summary['chunk_count']} chunks"
        )
        wall, code, line = time_cli(path)
        print(f"armcap dataset info --json, complete file: {wall:.2f} s wall, exit {code}: {line}")

        no_summary = folder / "no_summary.mcap"
        data_end = strip_summary(path, no_summary)
        print(f"same file without its summary section: {data_end / 1e6:.0f} MB of data section")
        report(no_summary, "no summary section")
        cut = folder / "cut.mcap"
        with path.open("rb") as src, cut.open("wb") as dst:  # a recording cut mid-chunk
            shutil.copyfileobj(src, dst)
            dst.truncate(data_end - (1 << 19))
        report(cut, "truncated in its last chunk")
    finally:
        if args.keep is None:
            shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    main()
