"""Speed of armcap's LZ-string codec against the PyPI ``lzstring`` port, side by side.

Run: ``python tests/benchmarks/bench_lzstring.py [--mb 4] [--repeat 3]``. The input is a
synthetic leapjs-playback-like JSON document (random 6-significant-digit numbers in the
v2 frame layout), which compresses about as well as the real recordings (~3x in base64).
Prints the best-of-``repeat`` time of each implementation and the speed-up, and checks
the outputs are identical. The PyPI port is timed once (it takes seconds).
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable

import lzstring
import numpy as np
from armcap.capture._lzstring import compress_to_base64, decompress_from_base64


def synthetic_leap_json(n_bytes: int, seed: int = 0) -> str:
    """A leapjs-playback-like JSON document of about ``n_bytes`` characters."""
    rng = np.random.default_rng(seed)

    def vec(scale: float) -> list[float]:
        return [float(f"{v:.6g}") for v in rng.normal(0.0, scale, 3)]

    frames = []
    size = 0
    frame_id = 148000
    while size < n_bytes:
        frame_id += 1
        frame = {
            "currentFrameRate": float(f"{rng.uniform(100, 120):.6g}"),
            "hands": [
                {
                    "confidence": float(f"{rng.uniform(0, 1):.6g}"),
                    "direction": vec(1.0),
                    "id": 11,
                    "palmNormal": vec(1.0),
                    "palmPosition": vec(100.0),
                    "palmVelocity": vec(200.0),
                    "type": "right",
                }
            ],
            "id": frame_id,
            "pointables": [
                {
                    "dipPosition": vec(100.0),
                    "direction": vec(1.0),
                    "handId": 11,
                    "id": 110 + k,
                    "length": float(f"{rng.uniform(40, 70):.4g}"),
                    "tipPosition": vec(100.0),
                    "tool": False,
                    "type": k,
                }
                for k in range(5)
            ],
            "timestamp": 12630006689 + 9000 * frame_id,
        }
        frames.append(frame)
        size += len(json.dumps(frame, separators=(",", ":"))) + 1
    doc = {"metadata": {"formatVersion": 1, "frames": len(frames)}, "frames": frames}
    return json.dumps(doc, separators=(",", ":"))


def best_of(fn: Callable[[str], str], arg: str, repeat: int) -> tuple[float, str]:
    best = float("inf")
    out = ""
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn(arg)
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mb", type=float, default=4.0, help="JSON size in MB (default 4)")
    parser.add_argument("--repeat", type=int, default=3, help="runs of armcap's codec")
    args = parser.parse_args()

    text = synthetic_leap_json(int(args.mb * 1e6))
    ref = lzstring.LZString()
    t_ref_c, ref_b64 = best_of(ref.compressToBase64, text, 1)
    t_ours_c, ours_b64 = best_of(compress_to_base64, text, args.repeat)
    t_ref_d, ref_text = best_of(ref.decompressFromBase64, ref_b64, 1)
    t_ours_d, ours_text = best_of(decompress_from_base64, ref_b64, args.repeat)

    print(f"input: {len(text) / 1e6:.2f} MB JSON -> {len(ref_b64) / 1e6:.2f} MB base64")
    print(f"{'':12s} {'lzstring (PyPI)':>16s} {'armcap':>10s} {'speed-up':>9s}  identical")
    for name, t_ref, t_ours, same in [
        ("compress", t_ref_c, t_ours_c, ours_b64 == ref_b64),
        ("decompress", t_ref_d, t_ours_d, ours_text == ref_text == text),
    ]:
        print(f"{name:12s} {t_ref:15.3f}s {t_ours:9.3f}s {t_ref / t_ours:8.1f}x  {same}")


if __name__ == "__main__":
    main()
