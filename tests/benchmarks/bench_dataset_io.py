"""Dataset write and read throughput, and size per minute of session, side by side.

Run: ``python tests/benchmarks/bench_dataset_io.py [--minutes 10] [--repeat 3]``.

One synthetic session (seed 3, default world) is recorded to a raw MCAP file by a fast
replay (``record_session``: sensor threads, queue, protobuf, zstd chunks, summary), then
processed (``process_file``: the dataset with fused, derived and viewer topics). Prints, best
of ``--repeat`` (wall time, one process), messages/s and MB/s of the file on disk:

- writing: the fast replay; ``DatasetWriter.write_batch`` of the raw file's decoded
  messages (the writer alone: serialising, chunking, compressing); of the dataset's;
- reading: the raw topics as arrays (``read_raw_arrays``, from the chunk bytes), the fused,
  body-frame and TCP topics as arrays (``_derived_arrays``), every message decoded in log-time
  order (``DatasetReader.messages``), and, for reference, the plain ``mcap`` library's
  ``iter_messages`` without decoding and ``iter_decoded_messages`` with its protobuf decoder.

Last, the file sizes per minute of session. The array reads give no MB/s for the
dataset: they read only their topics' chunks. Asserts nothing.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from armcap.capture import generate_session, record_session
from armcap.configs import CaptureConfig, SyntheticConfig
from armcap.datasets import DatasetReader, DatasetWriter
from armcap.datasets._derived_arrays import (
    read_body_frame_arrays,
    read_fused_arrays,
    read_tcp_arrays,
)
from armcap.processing import process_file
from bench_processing import clock_offset_ns
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory


def best_of(repeat: int, run: Callable[[], int]) -> tuple[float, int]:
    """(best wall seconds, messages) of ``run`` (which returns its message count)."""
    times, count = [], 0
    for _ in range(repeat):
        t0 = time.perf_counter()
        count = run()
        times.append(time.perf_counter() - t0)
    return min(times), count


def line(what: str, seconds: float, messages: int, megabytes: float | None) -> None:
    rate = "" if megabytes is None else f"  {megabytes / seconds:7.1f} MB/s"
    print(f"  {what:<44} {seconds:7.3f} s  {messages / seconds:>11,.0f} msg/s{rate}")


def rewrite(src: Path, out: Path, repeat: int) -> tuple[float, int]:
    """(best wall seconds, messages) of writing every message of ``src``, decoded
    beforehand, again with ``DatasetWriter.write_batch``."""
    with DatasetReader(src) as reader:
        meta = dict(reader.session)
        rows = [(m.topic, m.message, m.log_time_ns, m.publish_time_ns) for m in reader.messages()]
    seconds = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        with DatasetWriter(out, metadata=meta, fsync=False) as writer:
            writer.write_batch(rows)
        seconds.append(time.perf_counter() - t0)
    return min(seconds), len(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    minutes = args.minutes
    session = generate_session(SyntheticConfig(duration_s=60.0 * minutes, seed=3))
    with tempfile.TemporaryDirectory() as tmp:
        raw, dataset = Path(tmp) / "raw.mcap", Path(tmp) / "dataset.mcap"

        def record() -> int:
            summary = record_session(
                [session.kinect_source(), session.leap_source()],
                raw,
                config=CaptureConfig(fsync=False),
            )
            return sum(summary.messages.values())

        record_s, record_n = best_of(args.repeat, record)
        offset = clock_offset_ns(session)
        leap2kinect = session.truth.leap2kinect
        process_file(raw, dataset, leap2kinect=leap2kinect, clock_offset_ns=offset, fsync=False)
        raw_mb, data_mb = raw.stat().st_size / 1e6, dataset.stat().st_size / 1e6
        with DatasetReader(raw) as r:
            raw_n = r.info.message_count
        with DatasetReader(dataset) as r:
            data_n = r.info.message_count

        print(f"== {minutes:g}-minute synthetic session, best of {args.repeat} (wall) ==")
        print("writing")
        line("fast replay (record_session), raw", record_s, record_n, raw_mb)
        again = Path(tmp) / "again.mcap"
        line("DatasetWriter.write_batch, raw", *rewrite(raw, again, args.repeat), raw_mb)
        line("DatasetWriter.write_batch, dataset", *rewrite(dataset, again, args.repeat), data_mb)

        print("reading")

        def raw_arrays() -> int:
            with DatasetReader(raw) as reader:
                kinect, leap = reader.read_raw_arrays(side="right")
            return kinect.times_ns.size + (0 if leap is None else leap.times_ns.size)

        def derived_arrays() -> int:
            with DatasetReader(dataset) as reader:
                parts = (read_fused_arrays(reader), read_body_frame_arrays(reader))
                tcp = read_tcp_arrays(reader)
            return sum(p.times_ns.size for p in (*parts, tcp) if p is not None)

        def decoded(path: Path) -> Callable[[], int]:
            def run() -> int:
                with DatasetReader(path) as reader:
                    return sum(1 for _ in reader.messages())

            return run

        def plain(path: Path, decode: bool) -> Callable[[], int]:
            def run() -> int:
                with path.open("rb") as f:
                    if decode:
                        reader = make_reader(f, decoder_factories=[DecoderFactory()])
                        return sum(1 for _ in reader.iter_decoded_messages())
                    return sum(1 for _ in make_reader(f).iter_messages())

            return run

        line("raw topics as arrays (read_raw_arrays)", *best_of(args.repeat, raw_arrays), raw_mb)
        line("fused + body frame + TCP as arrays", *best_of(args.repeat, derived_arrays), None)
        for name, path, mb in (("raw", raw, raw_mb), ("dataset", dataset, data_mb)):
            line(f"DatasetReader.messages, {name}", *best_of(args.repeat, decoded(path)), mb)
            line(f"mcap iter_messages, {name}", *best_of(args.repeat, plain(path, False)), mb)
            line(
                f"mcap iter_decoded_messages, {name}", *best_of(args.repeat, plain(path, True)), mb
            )
        print(
            f"size: raw {raw_mb:.1f} MB ({raw_n} messages), {raw_mb / minutes:.2f} MB per minute; "
            f"dataset {data_mb:.1f} MB ({data_n} messages), {data_mb / minutes:.2f} MB per minute"
        )


if __name__ == "__main__":
    main()
