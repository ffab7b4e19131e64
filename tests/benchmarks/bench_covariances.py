"""Speed of the compiled smoothed covariances against kalman_filter + rts_smooth, side by side.

Run: ``python tests/benchmarks/bench_covariances.py [--minutes 10] [--chains 4]
[--repeat 5]``. The segmentation's noise floor (``segment_motions``' ``smoother``) needs
the RTS smoother's posterior covariances of a few one-coordinate chains (the frames'
own noises and one per noise level) at 30 Hz: this times
:func:`armcap.processing._kalman.smoothed_covariances` (numba) and the numpy
:func:`~armcap.processing.kalman_filter` + :func:`~armcap.processing.rts_smooth` on the
same chains (Leap-like 2 mm frames with Kinect-like 25 mm and 75 mm stretches), prints
the best-of-``repeat`` CPU time of each and the ratio, and checks that they agree.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np
from armcap.processing import kalman_filter, rts_smooth, state_dim
from armcap.processing._kalman import smoothed_covariances, weak_prior_cov

MODEL = "constant_acceleration"
PROCESS_NOISE = 50.0


def best_s(run: Callable[[], object], repeat: int) -> float:
    """The best CPU time of ``repeat`` calls, seconds."""
    times = []
    for _ in range(repeat):
        t0 = time.process_time()
        run()
        times.append(time.process_time() - t0)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--chains", type=int, default=4)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    n = int(args.minutes * 60 * 30)
    t_s = np.arange(n) / 30.0
    rng = np.random.default_rng(0)
    sigma = np.where(rng.random(n) < 0.1, 0.025, 0.002)
    sigma[rng.random(n) < 0.02] = 0.075
    var = np.tile(sigma[:, None] ** 2, (1, args.chains))
    var[:, 1:] = np.array([0.002, 0.025, 0.075, 0.01] * args.chains)[: args.chains - 1] ** 2
    d = state_dim(MODEL)

    def numpy_version() -> np.ndarray:
        filtered = kalman_filter(
            t_s,
            np.zeros((n, args.chains, 3)),
            var,
            model=MODEL,
            process_noise=PROCESS_NOISE,
            x0=np.zeros((args.chains, 3, d)),
            p0=weak_prior_cov(d),
        )
        return rts_smooth(t_s, filtered, model=MODEL, process_noise=PROCESS_NOISE)[1]

    def compiled() -> np.ndarray:
        return smoothed_covariances(t_s, var, model=MODEL, process_noise=PROCESS_NOISE)

    compiled()  # compile (or load the cache) outside the timing
    np.testing.assert_allclose(compiled(), numpy_version(), rtol=1e-6, atol=1e-12)
    slow, fast = best_s(numpy_version, args.repeat), best_s(compiled, args.repeat)
    print(
        f"{n} frames x {args.chains} chains, best of {args.repeat} (CPU): "
        f"kalman_filter + rts_smooth {slow * 1e3:.0f} ms, compiled {fast * 1e3:.1f} ms, "
        f"{slow / fast:.0f}x"
    )


if __name__ == "__main__":
    main()
