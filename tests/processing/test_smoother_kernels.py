"""The compiled smoother: windowed gating re-solves equal a full solve without the outliers."""

from __future__ import annotations

import numpy as np
import pytest
from armcap.processing import Measurements, smooth_banded


@pytest.mark.parametrize("model", ["constant_acceleration", "constant_velocity"])
def test_windowed_gating_equals_a_full_solve_without_the_gated(model):
    rng = np.random.default_rng(7)
    n, n_pts = 600, 3
    t = np.arange(n) / 30.0
    truth = np.stack([np.sin(t + p) for p in range(n_pts)], axis=1)[:, :, None] * [1, 0.5, -1]
    var = np.full((n, n_pts), 1e-4)
    z = truth + rng.normal(0, 1e-2, truth.shape)
    z[[50, 300, 301, 480], [0, 1, 1, 2]] += 0.3  # outliers
    t_off = t[:-1] + 0.013  # a second, off-node sensor on point 1
    z_off = truth[:-1, 1:2] + rng.normal(0, 3e-3, (n - 1, 1, 3))
    var_off = np.full((n - 1, 1), 9e-6)
    sets = [Measurements(t, z, var, np.arange(n_pts)), Measurements(t_off, z_off, var_off, [1])]
    kw = dict(n_points=n_pts, model=model, process_noise=50.0)
    gated = smooth_banded(t, sets, gate_probability=0.999, **kw)
    assert np.count_nonzero(gated.gated[0]) >= 4
    clean_var = np.where(gated.gated[0], np.inf, var)
    clean_off = np.where(gated.gated[1], np.inf, var_off)
    full = smooth_banded(
        t,
        [
            Measurements(t, z, clean_var, np.arange(n_pts)),
            Measurements(t_off, z_off, clean_off, [1]),
        ],
        **kw,
    )
    np.testing.assert_allclose(gated.x[..., 0], full.x[..., 0], rtol=0, atol=1e-9)
