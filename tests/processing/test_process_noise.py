"""The trunk's process noise by maximum likelihood: candidates, recovery, noise vs motion."""

from __future__ import annotations

from typing import cast

import numpy as np
import numpy.typing as npt
import pytest
from armcap.processing._process_noise import process_noise_candidates, trunk_process_noise

GATE = 16.27  # chi-square 3 dof, 0.999


def _white_jerk(q: float, n: int, dt: float, rng: np.random.Generator) -> npt.NDArray[np.float64]:
    """(n, 3) positions of a constant-acceleration process driven by white jerk of
    spectral density q (exact discretisation)."""
    f = np.array([[1, dt, dt**2 / 2], [0, 1, dt], [0, 0, 1]])
    cov = q * np.array(
        [[dt**5 / 20, dt**4 / 8, dt**3 / 6], [dt**4 / 8, dt**3 / 3, dt**2 / 2],
         [dt**3 / 6, dt**2 / 2, dt]]
    )  # fmt: skip
    chol = np.linalg.cholesky(cov)
    x = np.zeros((3, 3))  # state (pos, vel, acc) x coordinate
    out = np.empty((n, 3))
    for k in range(n):
        x = f @ x + chol @ rng.normal(size=(3, 3))
        out[k] = x[0]
    return out


def test_candidates_are_half_decades_up_to_the_highest() -> None:
    got = process_noise_candidates(0.001, 50.0)
    assert got[0] == 0.001 and got[-1] == 50.0
    np.testing.assert_allclose(got[1:-1] / got[:-2], np.sqrt(10.0))
    assert process_noise_candidates(2.0, 2.0).tolist() == [2.0]
    with pytest.raises(ValueError, match="process noise range"):
        process_noise_candidates(1.0, 0.5)


def test_recovers_the_process_noise_of_simulated_motion() -> None:
    rng = np.random.default_rng(0)
    dt, n, sigma = 1 / 30, 3000, 0.005
    candidates = 10.0 ** np.arange(-4, 3.1, 0.5)
    for q_true in (0.01, 1.0):
        z = np.stack([_white_jerk(q_true, n, dt, rng) for _ in range(4)], axis=1)
        z += rng.normal(0.0, sigma, z.shape)
        var = np.full((n, 4), sigma**2)
        best, ll = trunk_process_noise(
            cast(npt.NDArray[np.float64], np.arange(n) * dt),
            z,
            var,
            candidates,
            gate=GATE,
            max_gap_s=0.25,
        )
        assert abs(np.log10(best / q_true)) <= 0.5, (q_true, best)
        assert ll.shape == candidates.shape and np.all(np.isfinite(ll))


def test_noise_larger_than_the_model_is_not_taken_for_motion() -> None:
    """A still point measured with 1.5x the modelled sigma: the smallest candidate wins."""
    rng = np.random.default_rng(1)
    dt, n, sigma = 1 / 30, 3000, 0.005
    z = rng.normal(0.0, 1.5 * sigma, (n, 4, 3))
    best, _ = trunk_process_noise(
        cast(npt.NDArray[np.float64], np.arange(n) * dt), z, np.full((n, 4), sigma**2),
        process_noise_candidates(1e-3, 50.0), gate=GATE, max_gap_s=0.25,
    )  # fmt: skip
    assert best == 1e-3


def test_missing_samples_and_gaps_are_skipped() -> None:
    rng = np.random.default_rng(2)
    dt, n = 1 / 30, 600
    z = _white_jerk(1.0, n, dt, rng)[:, None, :] + rng.normal(0.0, 0.005, (n, 1, 3))
    var = np.full((n, 1), 0.005**2)
    var[100:200] = np.inf  # a 3.3 s gap: the point starts again after it
    z[300:310] = np.nan
    best, ll = trunk_process_noise(
        cast(npt.NDArray[np.float64], np.arange(n) * dt),
        z,
        var,
        np.array([0.01, 1.0, 100.0]),
        gate=GATE,
        max_gap_s=0.25,
    )
    assert np.all(np.isfinite(ll)) and best == 1.0
