"""The sensor streams processing reads, as plain arrays, from any of armcap's array records.

:func:`kinect_input` and :func:`leap_input` accept the synthetic world's streams
(:class:`armcap.capture.KinectStream`, :class:`~armcap.capture.LeapStream`), a dataset's
arrays (:class:`armcap.datasets.KinectArrays`, :class:`~armcap.datasets.LeapArrays`) or
these records themselves, and check shapes at the boundary.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from ..capture import KINECT_N_JOINTS
from ._errors import ProcessingError

__all__ = ["KinectInput", "LeapInput", "kinect_input", "leap_input"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


@dataclass(frozen=True, slots=True)
class KinectInput:
    """One body of a Kinect stream.

    Attributes
    ----------
    device_time_ns : ndarray of shape (n,), int64
    host_time_ns : ndarray of shape (n,), int64, or None
    positions_m : ndarray of shape (n, 25, 3)
        ``kinect`` frame; NaN where NotTracked or the body is absent.
    tracking_state : ndarray of shape (n, 25), uint8
    """

    device_time_ns: IntArray
    host_time_ns: IntArray | None
    positions_m: FloatArray
    tracking_state: npt.NDArray[np.uint8]

    def __len__(self) -> int:
        return int(self.device_time_ns.size)


@dataclass(frozen=True, slots=True)
class LeapInput:
    """One hand of a Leap stream (``leap`` frame, SI).

    Attributes
    ----------
    device_time_ns : ndarray of shape (n,), int64
    host_time_ns : ndarray of shape (n,), int64, or None
    confidence : ndarray of shape (n,)
        0 where the hand is absent.
    palm_position_m, wrist_m, elbow_m : ndarray of shape (n, 3)
    finger_tips_m : ndarray of shape (n, 5, 3)
    """

    device_time_ns: IntArray
    host_time_ns: IntArray | None
    confidence: FloatArray
    palm_position_m: FloatArray
    wrist_m: FloatArray
    elbow_m: FloatArray
    finger_tips_m: FloatArray

    def __len__(self) -> int:
        return int(self.device_time_ns.size)

    @property
    def n_hand_frames(self) -> int:
        """Frames in which the hand was seen."""
        return int(np.count_nonzero(self.confidence > 0))


#: Arrays of at least this many points are checked by the compiled pass (smaller ones,
#: as in the online processor's frames, never import numba for it).
_COMPILED_MIN_POINTS = 4096


def finite_points(points: FloatArray) -> npt.NDArray[np.bool_]:
    """Points (..., 3) with all three coordinates finite (...,): np.all(np.isfinite(p),
    axis=-1) without numpy's slow reduction over a trailing axis of 3 (large C-contiguous
    float64 arrays in one compiled pass, :mod:`._input_kernels`)."""
    if (
        isinstance(points, np.ndarray)
        and points.dtype == np.float64
        and points.ndim >= 2
        and points.shape[-1] == 3
        and points.flags.c_contiguous
        and points.size >= 3 * _COMPILED_MIN_POINTS
    ):
        from . import _input_kernels as kern  # numba: imported on first use

        flat = np.empty(points.size // 3, bool)
        view = points.reshape(-1, 3)
        view.flags.writeable = False  # read-only whoever the caller: one compiled signature
        kern.finite_points_into(view, flat)
        return flat.reshape(points.shape[:-1])
    fin = np.isfinite(points)
    out: npt.NDArray[np.bool_] = fin[..., 0] & fin[..., 1] & fin[..., 2]
    return out


def _get(obj: Any, *names: str) -> Any:
    for name in names:
        if hasattr(obj, name):
            return getattr(obj, name)
    raise ProcessingError(
        f"{type(obj).__name__}: has none of the fields {', '.join(names)}",
    )


def _check(name: str, arr: np.ndarray, shape: tuple[int, ...], stream: str) -> None:
    if arr.shape != shape:
        raise ProcessingError(
            f"{stream} stream: '{name}' has shape {arr.shape}, expected {shape}", stream=stream
        )


def kinect_input(obj: Any) -> KinectInput:
    """A :class:`KinectInput` from a KinectStream, KinectArrays or KinectInput."""
    if isinstance(obj, KinectInput):
        return obj
    device = np.asarray(_get(obj, "device_time_ns", "device_times_ns"), dtype=np.int64)
    host_raw = _get(obj, "host_time_ns", "times_ns")
    host = None if host_raw is None else np.asarray(host_raw, dtype=np.int64)
    positions = np.asarray(_get(obj, "positions_m"), dtype=np.float64)
    state = np.asarray(_get(obj, "tracking_state", "states"), dtype=np.uint8)
    n = device.size
    _check("positions_m", positions, (n, KINECT_N_JOINTS, 3), "kinect")
    _check("tracking_state", state, (n, KINECT_N_JOINTS), "kinect")
    if host is not None:
        _check("host_time_ns", host, (n,), "kinect")
    # a joint is missing when NotTracked or not finite, never at the origin
    missing, fixes = _kinect_missing(positions, state)
    if fixes & 1:
        state = np.where(missing, 0, state).astype(np.uint8)
    if fixes & 2:
        positions = np.where(missing[..., None], np.nan, positions)
    return KinectInput(device, host, positions, state)


def _kinect_missing(
    positions: FloatArray, state: npt.NDArray[np.uint8]
) -> tuple[npt.NDArray[np.bool_], int]:
    """The missing joints (n, 25) and which fixes they need: 1 a state that is not 0, 2 a
    position that is not NaN (one compiled pass over a long session)."""
    if positions.flags.c_contiguous and positions.size >= 3 * _COMPILED_MIN_POINTS:
        from . import _input_kernels as kern  # numba: imported on first use

        missing = np.empty(state.shape, bool)
        view, st = positions.view(), np.ascontiguousarray(state).view()
        view.flags.writeable = st.flags.writeable = False  # one compiled signature
        return missing, int(kern.kinect_missing_into(view, st, missing))
    missing = (state == 0) | ~finite_points(positions)
    fixes = 1 if np.any(missing & (state != 0)) else 0
    fixes |= 2 if np.any(missing & np.isfinite(positions[..., 0])) else 0
    return missing, fixes


def leap_input(obj: Any) -> LeapInput:
    """A :class:`LeapInput` from a LeapStream, LeapArrays or LeapInput."""
    if isinstance(obj, LeapInput):
        return obj
    device = np.asarray(_get(obj, "device_time_ns", "device_times_ns"), dtype=np.int64)
    host_raw = _get(obj, "host_time_ns", "times_ns")
    host = None if host_raw is None else np.asarray(host_raw, dtype=np.int64)
    n = device.size
    conf = np.asarray(_get(obj, "confidence"), dtype=np.float64)
    present = np.asarray(getattr(obj, "present", conf > 0), dtype=bool)
    fields = {}
    for name in ("palm_position_m", "wrist_m", "elbow_m"):
        arr = np.asarray(_get(obj, name), dtype=np.float64)
        _check(name, arr, (n, 3), "leap")
        fields[name] = _nan_where_absent(arr, present)
    tips = np.asarray(_get(obj, "finger_tips_m"), dtype=np.float64)
    _check("finger_tips_m", tips, (n, 5, 3), "leap")
    _check("confidence", conf, (n,), "leap")
    conf = np.where(present & np.isfinite(conf), np.clip(conf, 0.0, 1.0), 0.0)
    return LeapInput(
        device,
        host,
        conf,
        fields["palm_position_m"],
        fields["wrist_m"],
        fields["elbow_m"],
        _nan_where_absent(tips, present),
    )


def _nan_where_absent(arr: FloatArray, present: npt.NDArray[np.bool_]) -> FloatArray:
    """``arr`` (n, ...) NaN in the frames not ``present`` (n,): the array itself, not a
    copy, when those frames are NaN already (as recorded streams have them)."""
    if np.all(np.isnan(arr[~present])):
        return arr
    out: FloatArray = np.where(present.reshape((-1,) + (1,) * (arr.ndim - 1)), arr, np.nan)
    return out
