"""Reader of leapjs-playback recordings (``*.json.lz`` or plain ``*.json``).

A recording is ``{"metadata": {...}, "frames": [...]}``, stored as one line of
``LZString.compressToBase64(JSON.stringify(...))`` or as plain JSON. Two frame encodings:

- plain (``formatVersion`` 0.1 and 1): each frame is the object the WebSocket sent;
- packed (``formatVersion`` 2): ``frames[0]`` is the key structure and every later frame
  is a nested array in that order, unpacked by ``Recording.unPackArray`` of
  ``leapmotion/leapjs-playback`` ``src/recording.js`` (re-implemented in
  :func:`unpack_frame`).

``metadata.frames`` and ``metadata.frameRate`` are known to be wrong in real files, so
the reader counts frames and measures the rate from the time stamps.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Iterator, Mapping
from pathlib import Path
from types import MappingProxyType
from typing import Any

from ..configs import RecordingFormatError
from ._frame import LeapFrame
from ._leap_json import parse_leap_frame
from ._lzstring import decompress_from_base64
from ._report import RecordingReader

__all__ = ["LeapPlaybackReader", "unpack_frame"]

_log = logging.getLogger(__name__)

EXPECTED = (
    "leapjs-playback recording: LZ-string base64 or plain JSON of an object with "
    "'metadata' and 'frames'"
)
_BASE64 = frozenset(b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/=\r\n")


def unpack_frame(structure: list[Any], data: Any) -> Any:
    """Unpack one packed (format 2) frame with the recording's key structure.

    A port of ``Recording.unPackArray``: a string key takes the element at its position;
    a list ``[keys]`` means ``data`` is a list of records each packed with ``keys``; a
    one-key object ``{name: sub}`` unpacks the element at its position with ``sub``.

    Raises
    ------
    ValueError
        If ``data`` does not have the shape the structure describes.

    Examples
    --------
    >>> unpack_frame(["id", {"hands": [["id", "type"]]}], [7, [[3, "left"], [4, "right"]]])
    {'id': 7, 'hands': [{'id': 3, 'type': 'left'}, {'id': 4, 'type': 'right'}]}
    """
    if not isinstance(data, list):
        raise ValueError(f"expected a packed array, found {type(data).__name__}")
    if len(structure) == 1 and isinstance(structure[0], list):
        return [unpack_frame(structure[0], item) for item in data]
    if len(data) != len(structure):
        raise ValueError(f"expected {len(structure)} packed values, found {len(data)}")
    out: dict[str, Any] = {}
    for key, value in zip(structure, data, strict=True):
        if isinstance(key, str):
            out[key] = value
        elif isinstance(key, dict) and len(key) == 1:
            ((name, sub),) = key.items()
            try:
                out[name] = unpack_frame(sub, value)
            except ValueError as exc:
                raise ValueError(f"{name}: {exc}") from None
        else:
            raise ValueError(f"bad key structure element {key!r}")
    return out


def looks_like_lz_base64(head: bytes) -> bool:
    """Whether the first bytes could be an LZ-string base64 recording (one line)."""
    text = head.strip()
    return len(text) >= 16 and set(text) <= _BASE64 and not text[:20].isdigit()


def _decode(raw: bytes, name: str) -> Any:
    text = raw.strip()
    if text.startswith(b"{"):
        try:
            return json.loads(text)
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            found = f"JSON that does not parse ({exc})"
    elif looks_like_lz_base64(text[:4096]):
        try:
            decoded = decompress_from_base64(text.decode("ascii"))
        except ValueError as exc:
            decoded = ""
            found = f"LZ-string data that does not decompress ({exc})"
        else:
            found = "LZ-string data that decompresses to nothing"
        if decoded:
            try:
                return json.loads(decoded)
            except json.JSONDecodeError as exc:
                found = f"LZ-string data whose content is not JSON ({exc}); corrupt bytes?"
    else:
        found = repr(raw[:40]) if raw else "an empty file"
    raise RecordingFormatError(
        f"{name}: not a leapjs-playback recording: expected {EXPECTED}, found {found}",
        path=name,
        expected=EXPECTED,
        found=found,
    )


class LeapPlaybackReader(RecordingReader[LeapFrame]):
    """A leapjs-playback recording as a :class:`FrameSource` of :class:`LeapFrame`.

    Parameters
    ----------
    path : str or Path
        A ``.json.lz`` (LZ-string base64) or ``.json`` file; the encoding is detected
        from the content.

    Attributes
    ----------
    device : str
        ``"leap"``.
    metadata : Mapping
        The recording's ``metadata`` as stored (read-only). Its ``frames`` and
        ``frameRate`` are not trusted: see :attr:`report` and :attr:`measured_rate_hz`.
    format_version : float or None
        ``metadata.formatVersion``; 2 means packed frames.
    packed : bool
        Whether frames were packed (``frames[0]`` is a key structure).
    compressed : bool
        Whether the file was LZ-string base64.

    Notes
    -----
    Frames are converted by :func:`parse_leap_frame` (mm → m, µs → ns); ``host_time_ns``
    is ``None``. A frame that does not unpack or parse is skipped and reported.

    Raises
    ------
    RecordingFormatError
        If the file is neither JSON nor LZ-string base64, does not decompress, or lacks
        ``frames``.
    """

    device = "leap"

    def __init__(self, path: str | Path) -> None:
        super().__init__(path)
        raw = self.path.read_bytes()
        self.compressed = not raw.lstrip().startswith(b"{")
        doc = _decode(raw, self.name)
        if not isinstance(doc, dict) or not isinstance(doc.get("frames"), list):
            if not isinstance(doc, dict):
                found = type(doc).__name__
            elif "frames" in doc:  # the key is there, its value is not a list of frames
                found = f"'frames' of type {type(doc['frames']).__name__}, not a list"
            else:
                found = f"keys {sorted(doc)[:8]}"
            raise RecordingFormatError(
                f"{self.name}: not a leapjs-playback recording: expected {EXPECTED}, found {found}",
                path=self.name,
                expected=EXPECTED,
                found=found,
            )
        meta = doc.get("metadata")
        self.metadata: Mapping[str, Any] = MappingProxyType(meta if isinstance(meta, dict) else {})
        version = self.metadata.get("formatVersion")
        self.format_version = float(version) if isinstance(version, (int, float)) else None
        frames: list[Any] = doc["frames"]
        self.packed = (
            bool(frames)
            and isinstance(frames[0], list)
            and (self.format_version is None or self.format_version >= 2)
        )
        self._structure: list[Any] | None = frames[0] if self.packed else None
        self._raw_frames = frames[1:] if self.packed else frames
        claimed = self.metadata.get("frames")
        if isinstance(claimed, int) and claimed != len(self._raw_frames):
            _log.info(
                "%s: metadata says %d frames, the file has %d",
                self.name,
                claimed,
                len(self._raw_frames),
            )

    @property
    def measured_rate_hz(self) -> float:
        """Frame rate from the median time-stamp gap (not ``metadata.frameRate``)."""
        return self.report.rate_hz

    def _records(self) -> Iterator[LeapFrame | str]:
        for i, raw in enumerate(self._raw_frames):
            where = f"{self.name}: frame {i}"
            try:
                obj = raw if self._structure is None else unpack_frame(self._structure, raw)
            except ValueError as exc:
                yield f"{where}: does not unpack with the key structure: {exc}; skipped"
                continue
            try:
                yield parse_leap_frame(obj, where=where)
            except RecordingFormatError as exc:
                yield f"{exc}; skipped"
