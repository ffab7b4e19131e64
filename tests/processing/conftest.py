"""Fixtures of the processing tests: synthetic sessions with their ground truth."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest
from armcap.capture import SyntheticSession, generate_session
from armcap.configs import SyntheticConfig
from armcap.processing import ProcessedSession


def true_clock_offset_ns(session: SyntheticSession) -> int:
    """Leap device + offset = Kinect device at the Leap's first frame (from the truth)."""
    truth = session.truth
    first = int(session.leap.device_time_ns[0])
    t0_s = float(truth.true_s_from_leap_device_ns(np.array([first]))[0])
    return int(round(t0_s * 1e9)) + truth.kinect_clock_offset_ns - first


def wrap_rad(a: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Angle differences wrapped to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def metrics(result: ProcessedSession, session: SyntheticSession) -> dict[str, float]:
    """TCP position RMSE (mm, all and where the Leap sees the hand), TCP orientation
    RMS error (deg), arm angle RMSE (deg), over frames where the estimate exists."""
    kt = session.truth.kinect_truth()
    assert len(result) == len(session.kinect)
    pos_err = np.linalg.norm(result.tcp_position_m - kt["tcp2body"][:, :3, 3], axis=1)
    r, rt = result.tcp2body[:, :3, :3], kt["tcp2body"][:, :3, :3]
    cos = (np.einsum("nij,nij->n", r, rt) - 1.0) / 2.0
    ori = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    psi = np.degrees(wrap_rad(result.arm_angle_rad - kt["arm_angle_rad"]))
    leap = result.leap_sees_hand

    def rms(x: npt.NDArray[np.float64], mask: npt.NDArray[np.bool_] | None = None) -> float:
        x = x if mask is None else x[mask]
        x = x[np.isfinite(x)]
        return float(np.sqrt(np.mean(x**2))) if x.size else float("nan")

    return {
        "tcp_mm": 1e3 * rms(pos_err),
        "tcp_leap_mm": 1e3 * rms(pos_err, leap),
        "ori_deg": rms(ori),
        "psi_deg": rms(psi),
        "valid_tcp": float(np.mean(np.isfinite(pos_err))),
    }


@pytest.fixture(scope="session")
def session_factory() -> Callable[..., SyntheticSession]:
    """Cached synthetic sessions by (duration, seed, overrides)."""
    cache: dict[tuple[Any, ...], SyntheticSession] = {}

    def make(duration_s: float = 20.0, seed: int = 0, **kwargs: Any) -> SyntheticSession:
        key = (duration_s, seed, tuple(sorted(kwargs.items())))
        if key not in cache:
            cache[key] = generate_session(
                SyntheticConfig(duration_s=duration_s, seed=seed, **kwargs)
            )
        return cache[key]

    return make


@pytest.fixture(scope="session")
def metrics_of() -> Callable[[ProcessedSession, SyntheticSession], dict[str, float]]:
    """:func:`metrics` (errors of a result against the truth)."""
    return metrics


@pytest.fixture(scope="session")
def offset_of() -> Callable[[SyntheticSession], int]:
    """:func:`true_clock_offset_ns`."""
    return true_clock_offset_ns
