"""One Leap Motion WebSocket frame object (JSON) to and from a :class:`LeapFrame`.

The service's JSON protocol (v6, Leap SDK 2.x) sends one object per tracking frame;
leapjs-playback stores the same objects in its plain recordings, and the packed format 2
unpacks to them. Ultraleap-era services add ``wrist``, ``elbow`` and ``armBasis`` to each
hand and ``carpPosition``/``btipPosition`` to each pointable. Positions are mm, velocities
mm/s and time stamps µs in the ``leap`` frame; :func:`parse_leap_frame` converts to m, m/s
and ns at this boundary.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, cast

import numpy as np

from ..configs import RecordingFormatError
from ._frame import FloatArray, LeapFrame, LeapHand, nan_array

__all__ = ["is_leap_tracking_frame", "leap_frame_to_json", "parse_leap_frame"]

_MM = 1e-3
#: Pointable keys of the five finger joints, in ``LEAP_FINGER_JOINT_NAMES`` order.
_JOINT_KEYS = ("carpPosition", "mcpPosition", "pipPosition", "dipPosition", "btipPosition")
#: A confidence this far outside [0, 1] is rounding in the service and is clipped.
_CONFIDENCE_SLACK = 1e-6


class _Malformed(Exception):
    """Internal: a field is missing or has the wrong type (turned into RecordingFormatError)."""

    def __init__(self, field: str, expected: str, found: object) -> None:
        super().__init__(field)
        self.field = field
        self.expected = expected
        self.found = found


def _describe(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _number(obj: Mapping[str, Any], key: str, field: str, *, required: bool) -> float:
    value = obj.get(key)
    if value is None:
        if required:
            raise _Malformed(field, "a number", "nothing" if key not in obj else "null")
        return math.nan
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _Malformed(field, "a number", _describe(value))
    return float(value)


def _vector(obj: Mapping[str, Any], key: str, field: str, *, required: bool) -> FloatArray:
    value = obj.get(key)
    if value is None:
        if required:
            raise _Malformed(field, "3 numbers", "nothing" if key not in obj else "null")
        return nan_array(3)
    if (
        not isinstance(value, Sequence)
        or isinstance(value, str)
        or len(value) != 3
        or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    ):
        raise _Malformed(field, "3 numbers", _describe(value))
    return np.array(value, dtype=np.float64)


def _finger_type(pointable: Mapping[str, Any], hand_id: int, field: str) -> int:
    """Finger type 0..4 from ``type``, else from the id convention ``handId*10 + type``."""
    kind = pointable.get("type")
    if kind is None:
        pid = pointable.get("id")
        if isinstance(pid, bool) or not isinstance(pid, int):
            raise _Malformed(f"{field}.id", "an integer id", _describe(pid))
        kind = pid - hand_id * 10
        if not 0 <= kind <= 4:
            raise _Malformed(f"{field}.type", f"a 'type' or an id {hand_id}*10+(0..4)", f"id {pid}")
        return kind
    if isinstance(kind, bool) or not isinstance(kind, int) or not 0 <= kind <= 4:
        raise _Malformed(f"{field}.type", "an integer 0..4", _describe(kind))
    return kind


def _parse_hand(hand: object, index: int, pointables: Sequence[Mapping[str, Any]]) -> LeapHand:
    field = f"hands[{index}]"
    if not isinstance(hand, Mapping):
        raise _Malformed(field, "an object", _describe(hand))
    hand_id = hand.get("id")
    if isinstance(hand_id, bool) or not isinstance(hand_id, int):
        raise _Malformed(f"{field}.id", "an integer", _describe(hand_id))
    side = hand.get("type")
    if side not in ("left", "right"):
        raise _Malformed(f"{field}.type", "'left' or 'right'", _describe(side))
    # v1 frames have no confidence; LeapC documents it as "always 1.0", so absent = 1.
    confidence = _number(hand, "confidence", f"{field}.confidence", required=False)
    if math.isnan(confidence):
        confidence = 1.0
    if not -_CONFIDENCE_SLACK <= confidence <= 1.0 + _CONFIDENCE_SLACK:
        raise _Malformed(f"{field}.confidence", "a value in [0, 1]", _describe(confidence))
    confidence = min(max(confidence, 0.0), 1.0)

    joints = nan_array(5, 5, 3)
    tips = nan_array(5, 3)
    seen: set[int] = set()
    for p_index, pointable in enumerate(pointables):
        if pointable.get("handId") != hand_id or pointable.get("tool") is True:
            continue
        p_field = f"pointables[{p_index}]"
        kind = _finger_type(pointable, hand_id, p_field)
        if kind in seen:
            raise _Malformed(f"{p_field}.type", f"one finger of type {kind} per hand", "two")
        seen.add(kind)
        for j, key in enumerate(_JOINT_KEYS):
            joints[kind, j] = _vector(pointable, key, f"{p_field}.{key}", required=False) * _MM
        tips[kind] = _vector(pointable, "tipPosition", f"{p_field}.tipPosition", required=True)
        tips[kind] *= _MM

    return LeapHand(
        hand_id=hand_id,
        side=side,
        confidence=confidence,
        palm_position_m=_vector(hand, "palmPosition", f"{field}.palmPosition", required=True) * _MM,
        palm_normal=_vector(hand, "palmNormal", f"{field}.palmNormal", required=True),
        direction=_vector(hand, "direction", f"{field}.direction", required=True),
        finger_joints_m=joints,
        finger_tips_m=tips,
        palm_velocity_m_s=_vector(hand, "palmVelocity", f"{field}.palmVelocity", required=False)
        * _MM,
        wrist_m=_vector(hand, "wrist", f"{field}.wrist", required=False) * _MM,
        elbow_m=_vector(hand, "elbow", f"{field}.elbow", required=False) * _MM,
        pinch_strength=_number(hand, "pinchStrength", f"{field}.pinchStrength", required=False),
        grab_strength=_number(hand, "grabStrength", f"{field}.grabStrength", required=False),
    )


def is_leap_tracking_frame(obj: object) -> bool:
    """Whether a decoded WebSocket message is a tracking frame.

    The service also sends a ``{"version": ..., "serviceVersion": ...}`` greeting and
    ``{"event": ...}`` messages (device attached, ...); those are not frames.

    Examples
    --------
    >>> is_leap_tracking_frame({"serviceVersion": "2.3.1", "version": 6})
    False
    >>> is_leap_tracking_frame({"id": 1, "timestamp": 10, "hands": [], "pointables": []})
    True
    """
    return isinstance(obj, Mapping) and "id" in obj and "timestamp" in obj and "event" not in obj


def parse_leap_frame(
    obj: Mapping[str, Any], *, host_time_ns: int | None = None, where: str = ""
) -> LeapFrame:
    """Turn one plain Leap WebSocket frame object into a :class:`LeapFrame` in SI units.

    Parameters
    ----------
    obj : dict
        The decoded JSON of one frame: ``id``, ``timestamp`` (µs), ``hands`` and
        ``pointables`` as the v6 protocol sends them (plain leapjs-playback frames are
        the same objects). Hands may carry ``wrist``/``elbow`` (Ultraleap era); pointables
        may carry ``carpPosition``/``btipPosition``. Fingers are matched to hands by
        ``handId``; the finger type comes from ``type``, or from the id convention
        ``id = handId*10 + type`` when ``type`` is absent (packed recordings). Tools and
        pointables of no hand are ignored. Absent hand ``confidence`` (protocol v1) is
        taken as 1, as LeapC documents it.
    host_time_ns : int, optional
        Arrival time on the recording machine, if known.
    where : str
        Where the frame came from, for error messages (``"wave.json.lz: frame 17"``).

    Returns
    -------
    LeapFrame
        ``device_time_ns = timestamp * 1000``; positions in metres, velocities in m/s in
        the ``leap`` frame; NaN for every field the frame lacks.

    Raises
    ------
    RecordingFormatError
        If a required field (``id``, ``timestamp``, hand ``id``/``type``/``palmPosition``/
        ``palmNormal``/``direction``, pointable ``tipPosition``) is missing or has the wrong
        type; the message names ``where`` and the field.
    """
    prefix = f"{where}: " if where else ""
    try:
        if not isinstance(obj, Mapping):
            raise _Malformed("frame", "a JSON object", _describe(obj))
        frame_id = obj.get("id")
        if isinstance(frame_id, bool) or not isinstance(frame_id, int):
            raise _Malformed("id", "an integer frame id", _describe(frame_id))
        timestamp_us = _number(obj, "timestamp", "timestamp", required=True)
        if not math.isfinite(timestamp_us):
            raise _Malformed("timestamp", "a finite number of µs", _describe(timestamp_us))
        hands = obj.get("hands", [])
        pointables = obj.get("pointables", [])
        if not isinstance(hands, list):
            raise _Malformed("hands", "a list", _describe(hands))
        if not isinstance(pointables, list) or not all(isinstance(p, Mapping) for p in pointables):
            raise _Malformed("pointables", "a list of objects", _describe(pointables))
        parsed = tuple(_parse_hand(h, i, pointables) for i, h in enumerate(hands))
        raw_ts = obj["timestamp"]
        device_time_ns = raw_ts * 1000 if isinstance(raw_ts, int) else round(timestamp_us * 1000)
        return LeapFrame(
            device_time_ns=device_time_ns,
            host_time_ns=host_time_ns,
            frame_id=frame_id,
            hands=parsed,
        )
    except _Malformed as exc:
        raise RecordingFormatError(
            f"{prefix}Leap frame field '{exc.field}': expected {exc.expected}, found {exc.found}",
            expected=f"{exc.field}: {exc.expected}",
            found=str(exc.found),
        ) from None
    except ValueError as exc:  # a record invariant (e.g. shape) the checks above missed
        raise RecordingFormatError(
            f"{prefix}malformed Leap frame: {exc}", expected="a Leap frame", found=str(exc)
        ) from None


def rows_6g(rows: FloatArray) -> list[list[float] | None]:
    """Each row of ``rows`` (k, 3) as a list of floats to 6 significant digits (the
    service's precision), None for a row with a NaN: one conversion per hand, not per
    vector (the per-vector NaN test and formatting were 1.3 s of the demo's 3.3 s save)."""
    ok = cast("list[bool]", (~np.isnan(rows).any(axis=1)).tolist())
    return [
        [float(f"{v:.6g}") for v in row] if good else None
        for row, good in zip(rows.tolist(), ok, strict=True)
    ]


#: The hand's vectors in a frame's JSON, with their scale from the record's units.
_HAND_VECTORS = (
    ("direction", 1.0),
    ("palmNormal", 1.0),
    ("palmPosition", 1e3),
    ("palmVelocity", 1e3),
    ("wrist", 1e3),
    ("elbow", 1e3),
)


def _hand_rows(hand: LeapHand) -> FloatArray:
    """The hand's vectors (6), fingertips (5) and finger joints (25) in the JSON's units,
    (36, 3)."""
    rows = np.empty((36, 3))
    rows[0] = hand.direction
    rows[1] = hand.palm_normal
    rows[2] = hand.palm_position_m * 1e3
    rows[3] = hand.palm_velocity_m_s * 1e3
    rows[4] = hand.wrist_m * 1e3
    rows[5] = hand.elbow_m * 1e3
    rows[6:11] = hand.finger_tips_m * 1e3
    rows[11:] = hand.finger_joints_m.reshape(25, 3) * 1e3
    return rows


def leap_frame_to_json(frame: LeapFrame) -> dict[str, Any]:
    """The v6 WebSocket JSON object of a :class:`LeapFrame` (mm, mm/s, µs).

    The inverse of :func:`parse_leap_frame` to 6 significant digits, the precision of
    the service's own output. Fields that are NaN in the record are left out; pointable
    ids follow the service's ``handId*10 + type`` convention.

    Parameters
    ----------
    frame : LeapFrame

    Returns
    -------
    dict
        Keys ``id``, ``timestamp``, ``hands``, ``pointables`` (and ``currentFrameRate``
        omitted: it is not in the record).
    """
    hands: list[dict[str, Any]] = []
    pointables: list[dict[str, Any]] = []
    for hand in frame.hands:
        h: dict[str, Any] = {"id": hand.hand_id, "type": hand.side}
        h["confidence"] = float(f"{hand.confidence:.6g}")
        listed = rows_6g(_hand_rows(hand))
        for (key, _), vector in zip(_HAND_VECTORS, listed[:6], strict=True):
            if vector is not None:
                h[key] = vector
        for key, value in (
            ("pinchStrength", hand.pinch_strength),
            ("grabStrength", hand.grab_strength),
        ):
            if not math.isnan(value):
                h[key] = float(f"{value:.6g}")
        hands.append(h)
        for kind in range(5):
            tip = listed[6 + kind]
            if tip is None:
                continue
            p: dict[str, Any] = {
                "id": hand.hand_id * 10 + kind,
                "handId": hand.hand_id,
                "type": kind,
                "tool": False,
                "tipPosition": tip,
            }
            for j, key in enumerate(_JOINT_KEYS):
                joint = listed[11 + 5 * kind + j]
                if joint is not None:
                    p[key] = joint
            pointables.append(p)
    ns = frame.device_time_ns
    timestamp_us: int | float = ns // 1000 if ns % 1000 == 0 else ns / 1000
    return {
        "id": frame.frame_id,
        "timestamp": timestamp_us,
        "hands": hands,
        "pointables": pointables,
    }
