"""The compiled Leap measurement preparation equals the numpy functions it replaced."""

from __future__ import annotations

from typing import cast

import numpy as np
import numpy.typing as npt
from armcap.configs import ProcessingConfig
from armcap.processing import leap_points_m, leap_variance_m2
from armcap.processing._inputs import LeapInput
from armcap.processing._pipeline import _leap_measurements


def _rotation(rng: np.random.Generator) -> npt.NDArray[np.float64]:
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return cast(npt.NDArray[np.float64], q * np.sign(np.linalg.det(q)))


def test_leap_measurements_equal_points_variance_and_transform() -> None:
    rng = np.random.default_rng(11)
    n = 500
    conf = rng.uniform(-0.2, 1.2, n)  # out of [0, 1] on purpose: clipped for the variance
    conf[::7] = 0.0  # hand absent
    conf[5] = np.nan
    palm, wrist, elbow = (rng.normal(0, 0.3, (n, 3)) + [0, 0.25, 0] for _ in range(3))
    tips = rng.normal(0, 0.3, (n, 5, 3)) + [0, 0.25, 0]
    wrist[3] = np.nan  # one NaN point
    tips[9, 1, 2] = np.inf
    elbow[20:30] *= 4.0  # far from the device: range factor above 1
    lp = LeapInput(np.arange(n), None, conf, palm, wrist, elbow, tips)
    l2k = np.eye(4)
    l2k[:3, :3] = _rotation(rng)
    l2k[:3, 3] = [0.1, -0.4, 1.2]
    keep = rng.uniform(size=n) > 0.1
    keep[[3, 5, 9]] = True
    cfg = ProcessingConfig()
    pts, var, c = _leap_measurements(lp, keep, l2k, cfg)

    ref_leap = leap_points_m(palm[keep], wrist[keep], elbow[keep], tips[keep])
    ref_var = leap_variance_m2(
        conf[keep], ref_leap, sigma_m=cfg.leap_sigma_m, best_range_m=cfg.leap_best_range_m
    )
    ref_pts = ref_leap @ l2k[:3, :3].T + l2k[:3, 3]
    np.testing.assert_array_equal(c, conf[keep])
    np.testing.assert_array_equal(np.isinf(var), np.isinf(ref_var))
    assert np.count_nonzero(np.isinf(var)) > keep.sum() // 7 * 5  # absent hands, NaN points
    fin = np.isfinite(ref_var)
    np.testing.assert_allclose(var[fin], ref_var[fin], rtol=1e-14, atol=0)
    np.testing.assert_array_equal(np.isnan(pts), np.isnan(ref_pts))
    np.testing.assert_allclose(pts, ref_pts, rtol=0, atol=1e-14)
