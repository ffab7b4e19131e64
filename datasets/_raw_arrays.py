"""``/kinect/frames`` and ``/leap/frames`` as arrays, decoded in bulk from the wire bytes.

The same arrays as :func:`armcap.datasets.kinect_arrays` and
:func:`armcap.datasets.leap_arrays` (the tests check equality), without a protobuf
object per message: the frames and then their bodies or hands are split into fields by
:func:`._wire.decode_fields`, and each packed array field is read as one ``(n, k)`` array.
Anything outside the layout armcap writes (a body without 25 joints, a hand missing a
vector, a field written twice) raises :class:`._wire.WireFormatError`, and the callers
fall back to decoding message by message, which handles (or reports) it as before.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from ._bulk_read import TopicPayloads
from ._errors import DatasetError
from ._skeleton import LEAP_HAND_VECTORS
from ._topics import TOPIC_KINECT_FRAMES
from ._wire import WT_FIXED64, WT_LEN, WT_VARINT, WireFields, WireFormatError, decode_fields

__all__ = ["kinect_arrays_from_payloads", "leap_arrays_from_payloads"]

_N_KINECT = 25


def _frozen(arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    for arr in arrays.values():
        arr.flags.writeable = False
    return arrays


def _frame_fields(p: TopicPayloads) -> tuple[WireFields, IntArrays]:
    fields = decode_fields(p.buffer, p.starts, p.ends)
    n = len(p)
    device = fields.last(1, WT_VARINT, n)[1].view(np.int64)
    index = fields.last(3, WT_VARINT, n)[1].view(np.int64)
    fields.select(2, WT_VARINT)
    return fields, (device.copy(), index.copy())


IntArrays = tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]


def _children(
    p: TopicPayloads, fields: WireFields, number: int
) -> tuple[npt.NDArray[np.int64], WireFields]:
    """The sub-messages in field ``number``: (parent frame of each, their fields)."""
    idx = fields.select(number, WT_LEN)
    starts = fields.offset[idx]
    ends = starts + fields.value[idx].astype(np.int64)
    return fields.message[idx], decode_fields(p.buffer, starts, ends)


def _first_per_parent(parent: npt.NDArray[np.int64], ok: npt.NDArray[np.bool_], n: int) -> Any:
    """Per frame, the index of its first child with ``ok`` (-1: none)."""
    first = np.full(n, -1, dtype=np.int64)
    cand = np.flatnonzero(ok)[::-1]  # reversed: the last write (the first child) wins
    first[parent[cand]] = cand
    return first


def _chosen(
    sub: WireFields, number: int, rows: npt.NDArray[np.int64], n_sub: int, n_bytes: int
) -> npt.NDArray[np.int64]:
    """Index into ``sub`` of length-delimited field ``number`` of children ``rows``.

    Raises WireFormatError unless every one of them holds it once with ``n_bytes`` bytes.
    """
    idx = sub.select(number, WT_LEN)
    msg = sub.message[idx]
    if np.any(np.bincount(msg, minlength=1) > 1):
        raise WireFormatError(f"field {number} written twice")
    where = np.full(n_sub, -1, dtype=np.int64)
    where[msg] = idx
    chosen = where[rows]
    if np.any(chosen < 0) or np.any(sub.value[chosen] != np.uint64(n_bytes)):
        raise WireFormatError(f"field {number}: not {n_bytes} bytes in every selected item")
    return chosen


def _packed(
    p: TopicPayloads,
    sub: WireFields,
    number: int,
    rows: npt.NDArray[np.int64],
    n_sub: int,
    count: int,
) -> npt.NDArray[np.float64]:
    """Field ``number`` (``count`` doubles) of children ``rows``, as ``(len(rows), count)``."""
    chosen = _chosen(sub, number, rows, n_sub, 8 * count)
    raw = np.lib.stride_tricks.sliding_window_view(p.buffer, 8 * count)[sub.offset[chosen]]
    return np.ascontiguousarray(raw).view("<f8")


def kinect_arrays_from_payloads(
    p: TopicPayloads, *, body_id: int | None = None, path: str | Path = ""
) -> dict[str, Any]:
    """Keyword arguments of :class:`armcap.datasets.KinectArrays` for ``/kinect/frames``.

    Raises
    ------
    WireFormatError
        Bytes outside armcap's layout (decode message by message instead).
    DatasetError
        ``body_id`` never appears.
    """
    n = len(p)
    fields, (device, index) = _frame_fields(p)
    parent, sub = _children(p, fields, 4)
    n_sub = parent.size
    _, ids = sub.last(1, WT_VARINT, n_sub)
    if body_id is None and n_sub:
        # the id present in the most frames, the first seen on a tie
        in_file_order = np.lexsort((np.arange(n_sub), parent))
        ids_f, parent_f = ids[in_file_order], parent[in_file_order]
        pairs = np.unique(np.stack([ids_f.view(np.int64), parent_f]), axis=1)
        uniq, counts = np.unique(pairs[0], return_counts=True)
        best = set(uniq[counts == counts.max()].tolist())
        first = next(i for i, u in enumerate(ids_f.view(np.int64).tolist()) if u in best)
        body_id = int(ids_f[first])
    present = np.zeros(n, dtype=bool)
    positions = np.full((n, _N_KINECT, 3), np.nan)
    states = np.zeros((n, _N_KINECT), dtype=np.uint8)
    if body_id is not None:
        match = ids == np.uint64(body_id & 0xFFFFFFFFFFFFFFFF)
        first = _first_per_parent(parent, match, n)
        present = first >= 0
        if not present.any():
            raise DatasetError(
                f"{path}: topic '{TOPIC_KINECT_FRAMES}': no frame has body id {body_id}",
                path=str(path),
            )
        rows = first[present]
        xyz = _packed(p, sub, 2, rows, n_sub, 3 * _N_KINECT)
        positions[present] = xyz.reshape(-1, _N_KINECT, 3)
        chosen = _chosen(sub, 3, rows, n_sub, _N_KINECT)
        win = np.lib.stride_tricks.sliding_window_view(p.buffer, _N_KINECT)
        states[present] = win[sub.offset[chosen]]
    n_bodies = np.bincount(parent, minlength=n).astype(np.int64)
    arrays = _frozen(
        {
            "times_ns": p.log_time_ns.copy(),
            "device_times_ns": device,
            "frame_index": index,
            "present": present,
            "n_bodies": n_bodies,
            "positions_m": positions,
            "states": states,
        }
    )
    return {"body_id": body_id, **arrays}


def _side_match(p: TopicPayloads, sub: WireFields, n_sub: int, side: str) -> Any:
    where, length = sub.last(2, WT_LEN, n_sub)
    want = side.encode("utf-8")
    ok = (where >= 0) & (length == np.uint64(len(want)))
    cand = np.flatnonzero(ok)
    if cand.size:
        win = np.lib.stride_tricks.sliding_window_view(p.buffer, len(want))
        same = np.all(win[sub.offset[where[cand]]] == np.frombuffer(want, np.uint8), axis=1)
        ok[cand[~same]] = False
    return ok


def leap_arrays_from_payloads(
    p: TopicPayloads, *, side: Literal["left", "right"] | None = None
) -> dict[str, Any]:
    """Keyword arguments of :class:`armcap.datasets.LeapArrays` for ``/leap/frames``.

    Raises
    ------
    WireFormatError
        Bytes outside armcap's layout (decode message by message instead).
    """
    n = len(p)
    fields, (device, frame_id) = _frame_fields(p)
    parent, sub = _children(p, fields, 4)
    n_sub = parent.size
    ok = np.ones(n_sub, dtype=bool) if side is None else _side_match(p, sub, n_sub, side)
    first = _first_per_parent(parent, ok, n)
    present = first >= 0
    rows = first[present]

    def scalar(number: int, wire: int, convert: Callable[[Any], Any]) -> Any:
        return convert(sub.last(number, wire, n_sub)[1][rows])

    def full(shape: tuple[int, ...], fill: float) -> npt.NDArray[np.float64]:
        return np.full((n, *shape), fill)

    hand_id = np.full(n, -1, dtype=np.int64)
    hand_id[present] = scalar(1, WT_VARINT, lambda v: v.view(np.int64))
    conf = np.zeros(n)
    conf[present] = scalar(3, WT_FIXED64, lambda v: v.view(np.float64))
    pinch, grab = full((), np.nan), full((), np.nan)
    pinch[present] = scalar(12, WT_FIXED64, lambda v: v.view(np.float64))
    grab[present] = scalar(13, WT_FIXED64, lambda v: v.view(np.float64))
    vec = {}
    for number, name in enumerate(LEAP_HAND_VECTORS, start=4):
        arr = full((3,), np.nan)
        arr[present] = _packed(p, sub, number, rows, n_sub, 3)
        vec[name] = arr
    joints = full((5, 5, 3), np.nan)
    joints[present] = _packed(p, sub, 10, rows, n_sub, 75).reshape(-1, 5, 5, 3)
    tips = full((5, 3), np.nan)
    tips[present] = _packed(p, sub, 11, rows, n_sub, 15).reshape(-1, 5, 3)
    arrays = _frozen(
        {
            "times_ns": p.log_time_ns.copy(),
            "device_times_ns": device,
            "frame_id": frame_id,
            "present": present,
            "hand_id": hand_id,
            "n_hands": np.bincount(parent, minlength=n).astype(np.int64),
            "confidence": conf,
            "finger_joints_m": joints,
            "finger_tips_m": tips,
            "pinch_strength": pinch,
            "grab_strength": grab,
            **vec,
        }
    )
    return {"side": side, **arrays}
