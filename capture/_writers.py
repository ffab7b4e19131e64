"""Writers of records into the real recording formats (KinectReader CSV, leapjs-playback,
Leap JSON lines), so that synthetic sessions and edited data can be saved the way real
sensors' tools save them, and read back by the readers of this package.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..datasets import write_text_atomic
from ..datasets._skeleton import KINECT_N_JOINTS
from ._frame import KinectFrame, LeapFrame, LeapHand
from ._leap_json import leap_frame_to_json, rows_6g
from ._leap_jsonl import HOST_TIME_KEY
from ._lzstring import compress_to_base64

__all__ = ["write_kinect_csv", "write_leap_jsonl", "write_leap_playback"]

_TICK_NS = 100
#: The interaction box every real v2 recording reports (mm); leapjs expects the key.
_INTERACTION_BOX = {"center": [0, 200, 0], "size": [235.247, 235.247, 147.751]}


def _g(value: float) -> str:
    """C++ ``ostream << float`` formatting (6 significant digits), as KinectReader writes."""
    return f"{value:.6g}"


def write_kinect_csv(
    path: str | Path,
    frames: Iterable[KinectFrame],
    *,
    body_index: int = 0,
    line_ending: str = "\n",
) -> int:
    """Write Kinect frames as a Microsoft KinectReader CSV file.

    Each line is ``ticks,X0,Y0,Z0,State0,...,X24,Y24,Z24,State24,`` (trailing comma),
    with ``ticks = device_time_ns // 100`` and coordinates in metres printed with 6
    significant digits, exactly as the real files are. NotTracked or NaN joints are
    written ``0,0,0,0`` (the SDK's own spelling of "no data").

    Parameters
    ----------
    path : str or Path
        Output file (overwritten).
    frames : iterable of KinectFrame
        In time order.
    body_index : int
        Which body of each frame to write (the format holds one body). Frames without
        that body are not written, as KinectReader records only frames where it sees
        the body.
    line_ending : {"\\n", "\\r\\n"}
        The real files use LF although the format's README says CR/LF.

    Returns
    -------
    int
        Number of lines (frames) written.
    """
    if line_ending not in ("\n", "\r\n"):
        raise ValueError(f"line_ending: expected '\\n' or '\\r\\n', got {line_ending!r}")
    n = 0
    with open(path, "w", encoding="ascii", newline="") as f:
        for frame in frames:
            if body_index >= len(frame.bodies):
                continue
            body = frame.bodies[body_index]
            fields = [str(frame.device_time_ns // _TICK_NS)]
            for j in range(KINECT_N_JOINTS):
                xyz = body.positions_m[j]
                state = int(body.tracking_state[j])
                if state == 0 or not np.isfinite(xyz).all():
                    fields.append("0,0,0,0")
                else:
                    fields.append(f"{_g(xyz[0])},{_g(xyz[1])},{_g(xyz[2])},{state}")
            f.write(",".join(fields) + "," + line_ending)
            n += 1
    return n


_IDENTITY_MOTION: dict[str, Any] = {
    "r": [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
    "s": 1,
    "t": [0, 0, 0],
}


def _service_fields(frame: LeapFrame, obj: dict[str, Any], first_seen_ns: dict[int, int]) -> None:
    """Fields the Leap service sends that the record does not keep, derived from it.

    So that written recordings have the layout of real ones: stabilised positions equal
    the raw ones, the palm sphere sits 40 mm above the palm, finger direction and length
    come from the joints, ``timeVisible`` counts from the hand's first frame, and the
    motion factors ``r``, ``s``, ``t`` are the identity (the record has no reference
    frame to measure them against). Per hand, the fingers' quantities are computed for
    all five at once.
    """
    obj.update(_IDENTITY_MOTION)
    by_id = {h.hand_id: h for h in frame.hands}
    visible: dict[int, float] = {}
    fingers: dict[int, tuple[list[list[float] | None], list[float]]] = {}
    for h in obj["hands"]:
        hand = by_id[h["id"]]
        first_seen_ns.setdefault(hand.hand_id, frame.device_time_ns)
        visible_s = (frame.device_time_ns - first_seen_ns[hand.hand_id]) / 1e9
        h["timeVisible"] = visible[hand.hand_id] = float(f"{visible_s:.6g}")
        if "palmPosition" in h:
            h["stabilizedPalmPosition"] = h["palmPosition"]
            if "palmNormal" in h:
                center = hand.palm_position_m - 0.04 * hand.palm_normal
                h["sphereCenter"] = rows_6g((center * 1e3)[None])[0]
            h["sphereRadius"] = 60.0
        h.update(_IDENTITY_MOTION)
        fingers[hand.hand_id] = _finger_fields(hand)
    for p in obj["pointables"]:
        kind = p["type"]
        directions, lengths = fingers[p["handId"]]
        if directions[kind] is not None:
            p["direction"] = directions[kind]
        p["length"] = lengths[kind]
        p["width"] = 17.0 if kind else 19.0
        p["extended"] = True
        p["stabilizedTipPosition"] = p["tipPosition"]
        p["tipVelocity"] = [0.0, 0.0, 0.0]
        p["touchDistance"] = 1.0
        p["touchZone"] = "none"
        p["timeVisible"] = visible[p["handId"]]


def _finger_fields(hand: LeapHand) -> tuple[list[list[float] | None], list[float]]:
    """Per finger: the unit direction of the distal bone (None where it is undefined)
    and the length (mm) of the chain mcp-pip-dip-tip, to 6 significant digits."""
    tips = hand.finger_tips_m  # (5, 3)
    distal = tips - hand.finger_joints_m[:, 3]
    with np.errstate(invalid="ignore", divide="ignore"):
        norm = np.sqrt(np.einsum("ij,ij->i", distal, distal))
        unit = distal / norm[:, None]
    unit[~(np.isfinite(norm) & (norm > 0))] = np.nan
    chain = np.concatenate([hand.finger_joints_m[:, 1:4], tips[:, None]], axis=1)  # (5, 4, 3)
    steps = np.diff(chain, axis=1)
    bones = np.sqrt(np.einsum("fij,fij->fi", steps, steps))
    lengths = np.nansum(bones, axis=1) * 1e3
    return rows_6g(unit), [float(f"{v:.6g}") for v in lengths.tolist()]


def _frame_objects(frames: Iterable[LeapFrame]) -> Iterable[tuple[LeapFrame, dict[str, Any]]]:
    previous_ns: int | None = None
    first_seen_ns: dict[int, int] = {}
    pending: tuple[LeapFrame, dict[str, Any]] | None = None  # the first frame waits for a gap
    for frame in frames:
        obj = leap_frame_to_json(frame)
        if previous_ns is not None and frame.device_time_ns > previous_ns:
            rate = float(f"{1e9 / (frame.device_time_ns - previous_ns):.6g}")
            obj["currentFrameRate"] = rate
            if pending is not None:
                pending[1]["currentFrameRate"] = rate
        previous_ns = frame.device_time_ns
        obj["gestures"] = []
        obj["interactionBox"] = _INTERACTION_BOX
        _service_fields(frame, obj, first_seen_ns)
        if pending is not None:
            yield pending
            pending = None
        if "currentFrameRate" in obj:
            yield frame, obj
        else:
            pending = (frame, obj)
    if pending is not None:
        yield pending


def write_leap_playback(
    path: str | Path,
    frames: Iterable[LeapFrame],
    *,
    compress: bool = True,
    metadata: Mapping[str, Any] | None = None,
) -> int:
    """Write Leap frames as a leapjs-playback recording (formatVersion 1, plain frames).

    Frames are the v6 WebSocket objects of :func:`leap_frame_to_json` (mm, µs, the keys
    of the real plain files, pointable ids ``handId*10 + type``), plus ``gestures``,
    ``interactionBox``, ``currentFrameRate`` (from the gap to the previous frame) and
    the other fields the service sends, derived from the record (see ``_service_fields``).

    Parameters
    ----------
    path : str or Path
        Output file, by convention ``*.json.lz`` when compressed, else ``*.json``.
    frames : iterable of LeapFrame
    compress : bool
        LZ-string ``compressToBase64`` of the JSON, as leapjs-playback saves it.
    metadata : mapping, optional
        Extra metadata entries (e.g. ``title``); ``formatVersion``, ``generatedBy``,
        ``frames`` and ``protocolVersion`` are filled in (and ``frames`` is the true
        count).

    Returns
    -------
    int
        Number of frames written.
    """
    from .. import __version__

    objects = [obj for _, obj in _frame_objects(frames)]
    meta: dict[str, Any] = {
        "formatVersion": 1,
        "generatedBy": f"armcap {__version__}",
        "protocolVersion": 6,
        **dict(metadata or {}),
    }
    meta["frames"] = len(objects)
    text = json.dumps({"metadata": meta, "frames": objects}, separators=(",", ":"))
    if compress:
        text = compress_to_base64(text)
    write_text_atomic(path, text, encoding="ascii" if compress else "utf-8")
    return len(objects)


def write_leap_jsonl(path: str | Path, frames: Iterable[LeapFrame]) -> int:
    """Write Leap frames as JSON lines, one WebSocket frame object per line.

    Each line is :func:`leap_frame_to_json` of a frame, plus ``"armcap_host_time_ns"``
    when the frame has a host time, so :class:`LeapJsonlReader` gives the frames back.

    Returns
    -------
    int
        Number of frames written.
    """
    n = 0
    with open(path, "w", encoding="utf-8", newline="\n") as f:
        for frame, obj in _frame_objects(frames):
            if frame.host_time_ns is not None:
                obj[HOST_TIME_KEY] = frame.host_time_ns
            f.write(json.dumps(obj, separators=(",", ":")) + "\n")
            n += 1
    return n
