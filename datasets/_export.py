"""Export: per-topic tables (csv, npz, parquet, mat), TRC markers, the thesis's txt layout.

Tables are column name → 1-D array. Every table has ``log_time_ns`` (MCAP log time) and
``time_s`` (seconds from the file's first message); message fields follow, flattened
with suffixes (``HandRight_x``, ``quat_w``, ``body2frame_03``). NaN stays NaN (``NaN`` in
CSV, which pandas and Matlab's ``readtable`` read as missing; empty in TRC).
"""

from __future__ import annotations

import csv
import math
import re
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, Literal

import numpy as np

from ._atomic import atomic_output as _atomic_output
from ._errors import DatasetError
from ._reader import DatasetReader
from ._schemas import segment_sigma_s
from ._skeleton import KINECT_JOINT_NAMES, LEAP_FINGER_NAMES
from ._topics import (
    METADATA_SESSION,
    TOPIC_ARM_ANGLE,
    TOPIC_BODY_FRAME,
    TOPIC_FUSED_JOINTS,
    TOPIC_KINECT_FRAMES,
    TOPIC_LEAP_FRAMES,
    TOPIC_SEGMENTS,
    TOPIC_TCP,
)

__all__ = ["EXPORT_FORMATS", "ExportFormat", "export_dataset", "topic_tables"]

ExportFormat = Literal["csv", "parquet", "npz", "mat", "trc", "txt"]
EXPORT_FORMATS: tuple[str, ...] = ("csv", "parquet", "npz", "mat", "trc", "txt")

_KINECT_NAMES: list[str] = list(KINECT_JOINT_NAMES)
_XYZ = ("x", "y", "z")
_FINGERS = LEAP_FINGER_NAMES

Table = dict[str, np.ndarray]


def _slug(topic: str) -> str:
    return topic.strip("/").replace("/", "_") or "root"


def _kinect_table(reader: DatasetReader) -> Table:
    k = reader.read_kinect_arrays()
    table: Table = {
        "log_time_ns": k.times_ns,
        "device_time_ns": k.device_times_ns,
        "frame_index": k.frame_index,
        "present": k.present.astype(np.int8),
    }
    for j, name in enumerate(_KINECT_NAMES):
        for a, axis in enumerate(_XYZ):
            table[f"{name}_{axis}"] = k.positions_m[:, j, a]
        table[f"{name}_state"] = k.states[:, j]
    return table


def _leap_table(reader: DatasetReader) -> Table:
    h = reader.read_leap_arrays()
    table: Table = {
        "log_time_ns": h.times_ns,
        "device_time_ns": h.device_times_ns,
        "frame_id": h.frame_id,
        "present": h.present.astype(np.int8),
        "hand_id": h.hand_id,
        "confidence": h.confidence,
    }
    for name in ("palm_position_m", "palm_normal", "direction", "wrist_m", "elbow_m"):
        arr = getattr(h, name)
        for a, axis in enumerate(_XYZ):
            table[f"{name}_{axis}"] = arr[:, a]
    for f, finger in enumerate(_FINGERS):
        for a, axis in enumerate(_XYZ):
            table[f"{finger}_tip_m_{axis}"] = h.finger_tips_m[:, f, a]
    table["pinch_strength"] = h.pinch_strength
    table["grab_strength"] = h.grab_strength
    return table


def _rows(reader: DatasetReader, topic: str, row: Callable[[Any], dict[str, Any]]) -> Table:
    rows = [{"log_time_ns": m.log_time_ns, **row(m.message)} for m in reader.topic_messages(topic)]
    if not rows:
        return {}
    return {key: np.asarray([r[key] for r in rows]) for key in rows[0]}


def _fused_table(reader: DatasetReader, names: list[str]) -> Table:
    """``/fused/joints``: per joint x, y, z, confidence (NaN where a message has none)
    and flags (0 where none), arrays filled message by message, columns sliced from them."""
    items = reader.topic_messages(TOPIC_FUSED_JOINTS)
    if not items:
        return {}
    n = len(items)
    n_joints = len(items[0].message.positions_m) // 3
    log_time = np.empty(n, dtype=np.int64)
    time_ns = np.empty(n, dtype=np.int64)
    pos = np.empty((n, 3 * n_joints))
    conf = np.full((n, n_joints), math.nan)
    flags = np.zeros((n, n_joints), dtype=np.int64)
    for i, item in enumerate(items):
        m = item.message
        if len(m.positions_m) != 3 * n_joints:
            raise DatasetError(
                f"topic '{TOPIC_FUSED_JOINTS}': message {i} has {len(m.positions_m)} "
                f"position values, the first {3 * n_joints}"
            )
        log_time[i] = item.log_time_ns
        time_ns[i] = m.time_ns
        pos[i] = m.positions_m
        c = np.asarray(m.confidence, dtype=np.float64)[:n_joints]
        conf[i, : c.size] = c
        f = np.frombuffer(m.flags, dtype=np.uint8)[:n_joints]
        flags[i, : f.size] = f
    table: Table = {"log_time_ns": log_time, "time_ns": time_ns}
    for j in range(n_joints):
        name = names[j] if j < len(names) else f"joint{j:02d}"
        for a, axis in enumerate(_XYZ):
            table[f"{name}_{axis}"] = pos[:, 3 * j + a]
        table[f"{name}_confidence"] = conf[:, j]
        table[f"{name}_flags"] = flags[:, j]
    return table


def _tcp_row(m: Any) -> dict[str, Any]:
    pos = list(m.position_m) or [math.nan] * 3
    quat = list(m.quat_wxyz) or [math.nan] * 4
    return {
        "time_ns": m.time_ns,
        "valid": int(m.valid),
        **{f"position_m_{a}": pos[i] for i, a in enumerate(_XYZ)},
        **{f"quat_{c}": quat[i] for i, c in enumerate("wxyz")},
    }


def _body_row(m: Any) -> dict[str, Any]:
    mat = list(m.body2frame) or [math.nan] * 16
    out: dict[str, Any] = {"time_ns": m.time_ns, "valid": int(m.valid)}
    out.update({f"body2frame_{r}{c}": mat[4 * r + c] for r in range(4) for c in range(4)})
    return out


def _arm_row(m: Any) -> dict[str, Any]:
    return {"time_ns": m.time_ns, "valid": int(m.valid), "arm_angle_rad": m.arm_angle_rad}


def _segment_row(m: Any) -> dict[str, Any]:
    return {
        "index": m.index,
        "start_ns": m.start_ns,
        "end_ns": m.end_ns,
        "label": m.label,
        "peak_speed_m_s": m.peak_speed_m_s,
        "start_sigma_s": segment_sigma_s(m, "start_sigma_s"),
        "end_sigma_s": segment_sigma_s(m, "end_sigma_s"),
    }


def topic_tables(reader: DatasetReader) -> dict[str, Table]:
    """One table per exportable topic of an open file (raw, fused, derived, segments)."""
    info = reader.info
    start = info.start_ns or 0
    names = [n for n in info.session.get("joint_names", "").split(",") if n] or _KINECT_NAMES
    builders: dict[str, Callable[[], Table]] = {
        TOPIC_KINECT_FRAMES: lambda: _kinect_table(reader),
        TOPIC_LEAP_FRAMES: lambda: _leap_table(reader),
        TOPIC_FUSED_JOINTS: lambda: _fused_table(reader, names),
        TOPIC_BODY_FRAME: lambda: _rows(reader, TOPIC_BODY_FRAME, _body_row),
        TOPIC_TCP: lambda: _rows(reader, TOPIC_TCP, _tcp_row),
        TOPIC_ARM_ANGLE: lambda: _rows(reader, TOPIC_ARM_ANGLE, _arm_row),
        TOPIC_SEGMENTS: lambda: _rows(reader, TOPIC_SEGMENTS, _segment_row),
    }
    out: dict[str, Table] = {}
    for topic, build in builders.items():
        if topic not in info.topics:
            continue
        table = build()
        if not table:
            continue
        times = np.asarray(table["log_time_ns"], dtype=np.int64)
        table = {"log_time_ns": times, "time_s": (times - start) / 1e9, **table}
        out[topic] = table
    return out


#: Rows formatted at a time by ``_write_csv`` (bounds the strings held at once).
_CSV_BLOCK_ROWS = 4096


def _write_csv(table: Table, out: Path) -> None:
    columns = list(table)
    n = len(table[columns[0]])
    # Numbers never need quoting: their rows are joined directly (5x faster than the csv
    # writer); a table with a text column goes through the writer, which quotes.
    numeric = all(np.asarray(table[c]).dtype.kind in "fiub" for c in columns)
    with _atomic_output(out) as raw:
        import io

        text = io.TextIOWrapper(raw, encoding="utf-8", newline="")
        writer = csv.writer(text)  # its line ends, "\r\n", are the joined rows' too
        writer.writerow(columns)
        for start in range(0, n, _CSV_BLOCK_ROWS):
            block = slice(start, start + _CSV_BLOCK_ROWS)
            rows = zip(*(_cells(table[c][block]) for c in columns), strict=True)
            if numeric:
                text.write("".join([",".join(row) + "\r\n" for row in rows]))
            else:
                writer.writerows(rows)
        text.flush()
        text.detach()


def _cells(values: np.ndarray) -> list[str]:
    """A column's CSV cells: floats as their shortest round-trip ``repr`` (``NaN`` for
    NaN), bytes as UTF-8, everything else as ``str``; formatted a column at a time."""
    arr = np.asarray(values)
    if arr.dtype.kind == "f":
        cells = list(map(float.__repr__, arr.astype(np.float64).tolist()))
        return [c if c != "nan" else "NaN" for c in cells] if np.isnan(arr).any() else cells
    if arr.dtype.kind == "S":
        return [v.decode("utf-8", "replace") for v in arr.tolist()]
    if arr.dtype.kind == "O":
        return [_cell(v) for v in arr.tolist()]
    return list(map(str, arr.tolist()))


def _cell(value: Any) -> str:
    if isinstance(value, float | np.floating):
        return "NaN" if value != value else repr(float(value))
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    return str(value.item() if isinstance(value, np.generic) else value)


def _write_npz(table: Table, out: Path) -> None:
    with _atomic_output(out) as raw:
        arrays: dict[str, Any] = {k: np.asarray(v) for k, v in table.items()}
        np.savez_compressed(raw, **arrays)


def _matlab_name(name: str, taken: set[str]) -> str:
    """A valid, unused Matlab identifier for ``name`` (letters, digits, _; <= 63 chars)."""
    ident = re.sub(r"[^0-9A-Za-z_]", "_", name) or "x"
    if not ident[0].isalpha():
        ident = "x" + ident
    ident = ident[:63]
    base, k = ident, 1
    while ident in taken:
        suffix = f"_{k}"
        ident, k = base[: 63 - len(suffix)] + suffix, k + 1
    taken.add(ident)
    return ident


def _matlab_struct(fields: Mapping[str, Any]) -> dict[str, Any]:
    taken: set[str] = set()
    return {_matlab_name(k, taken): v for k, v in fields.items()}


def write_mat(tables: Mapping[str, Table], metadata: Mapping[str, Any], out: Path) -> None:
    """Every topic's table as a struct of column vectors in one Matlab v5 ``.mat`` file.

    ``s = load('x.mat')`` gives ``s.derived_tcp.position_m_x`` (n×1 double),
    ``s.kinect_frames.log_time_ns`` (int64) and so on, and ``s.metadata`` with the
    session's metadata records (strings). Names that are not Matlab identifiers have
    their other characters replaced by ``_`` (``x`` first where they start with a digit).
    """
    from scipy.io import savemat

    taken: set[str] = set()
    content: dict[str, Any] = {}
    for topic, table in tables.items():
        content[_matlab_name(_slug(topic), taken)] = _matlab_struct(
            {k: np.asarray(v) for k, v in table.items()}
        )
    content[_matlab_name("metadata", taken)] = _matlab_struct(
        {name: _matlab_struct(dict(record)) for name, record in metadata.items()}
    )
    with _atomic_output(out) as raw:
        savemat(raw, content, do_compression=True, oned_as="column", long_field_names=True)


def _write_parquet(table: Table, out: Path) -> None:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError as exc:
        raise DatasetError(
            "parquet export needs pyarrow: pip install 'armcap[export]' (or pip install "
            "pyarrow), or choose --format csv or npz",
            path=str(out),
        ) from exc
    arrow = pa.table({k: np.asarray(v) for k, v in table.items()})
    with _atomic_output(out) as raw:
        pq.write_table(arrow, raw)


def _markers(reader: DatasetReader) -> tuple[np.ndarray, list[str], np.ndarray]:
    """(times_ns, marker names, positions (n, m, 3) in m) for TRC: fused joints or Kinect."""
    info = reader.info
    if TOPIC_FUSED_JOINTS in info.topics:
        names = [n for n in info.session.get("joint_names", "").split(",") if n] or _KINECT_NAMES
        items = reader.topic_messages(TOPIC_FUSED_JOINTS)
        times = np.array([m.message.time_ns for m in items], dtype=np.int64)
        pos = np.array(
            [np.asarray(m.message.positions_m, dtype=np.float64).reshape(-1, 3) for m in items]
        )
        n_joints = pos.shape[1] if pos.ndim == 3 else 0
        names = [names[j] if j < len(names) else f"joint{j:02d}" for j in range(n_joints)]
    elif TOPIC_KINECT_FRAMES in info.topics:
        k = reader.read_kinect_arrays()
        times, pos, names = k.times_ns, np.asarray(k.positions_m), list(_KINECT_NAMES)
    else:
        raise DatasetError(
            f"{info.path}: TRC export needs '{TOPIC_FUSED_JOINTS}' or '{TOPIC_KINECT_FRAMES}'",
            path=info.path,
        )
    # The TCP is not added: it is in the body frame, the joints in the kinect frame.
    return times, names, pos


def write_trc(
    times_ns: np.ndarray,
    names: list[str],
    positions_m: np.ndarray,
    out: Path,
    *,
    units: Literal["mm", "m"] = "mm",
) -> None:
    """Write markers as an OpenSim/Mokka TRC file (tab-separated, NaN → empty).

    Parameters
    ----------
    times_ns : ndarray of shape (n,), int
    names : list of str
        Marker names (m of them).
    positions_m : ndarray of shape (n, m, 3)
        Metres; written in ``units``.
    out : Path
    units : {"mm", "m"}
    """
    n = int(times_ns.size)
    scale = 1000.0 if units == "mm" else 1.0
    t_s = (times_ns - times_ns[0]) / 1e9 if n else np.zeros(0)
    rate = 1.0 / float(np.median(np.diff(t_s))) if n > 1 else 0.0
    lines = [
        f"PathFileType\t4\t(X/Y/Z)\t{out.name}",
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\t"
        "OrigDataStartFrame\tOrigNumFrames",
        f"{rate:.4f}\t{rate:.4f}\t{n}\t{len(names)}\t{units}\t{rate:.4f}\t1\t{n}",
        "Frame#\tTime\t" + "\t\t\t".join(names) + "\t\t",
        "\t\t" + "\t".join(f"X{i}\tY{i}\tZ{i}" for i in range(1, len(names) + 1)),
        "",
    ]
    for i in range(n):
        values = positions_m[i].reshape(-1) * scale
        cells = ["" if v != v else f"{v:.6f}" for v in values]
        lines.append(f"{i + 1}\t{t_s[i]:.6f}\t" + "\t".join(cells))
    with _atomic_output(out) as raw:
        raw.write(("\n".join(lines) + "\n").encode("utf-8"))


def write_thesis_txt(reader: DatasetReader, out: Path) -> int:
    """The thesis's recording layout: one row per TCP frame, whitespace-separated.

    Columns: ``t_s x_m y_m z_m qw qx qy qz arm_angle_rad`` with time from the first TCP
    frame, the TCP position and orientation in the body frame and the arm angle at the
    same ``time_ns`` (NaN where absent). Returns the number of rows.
    """
    info = reader.info
    if TOPIC_TCP not in info.topics:
        raise DatasetError(
            f"{info.path}: txt export needs '{TOPIC_TCP}' (run 'armcap process' first)",
            path=info.path,
        )
    tcp = [(m.message.time_ns, _tcp_row(m.message)) for m in reader.topic_messages(TOPIC_TCP)]
    arm: dict[int, float] = {}
    reference = ""
    if TOPIC_ARM_ANGLE in info.topics:
        for m in reader.topic_messages(TOPIC_ARM_ANGLE):
            arm[int(m.message.time_ns)] = (
                float(m.message.arm_angle_rad) if m.message.valid else math.nan
            )
            reference = m.message.reference or reference
    session = info.metadata.get(METADATA_SESSION, {})
    t0 = tcp[0][0] if tcp else 0
    header = [
        f"# armcap thesis layout from {Path(info.path).name}",
        f"# subject: {session.get('subject', '')}  task: {session.get('task', '')}  "
        f"arm: {session.get('arm', '')}  arm angle reference: {reference or 'n/a'}",
        f"# time_ns of row 0: {t0}; TCP in the body frame (m), quaternion w x y z",
        "# t_s x_m y_m z_m qw qx qy qz arm_angle_rad",
    ]
    lines = list(header)
    for t, row in tcp:
        valid = bool(row["valid"])
        values = [(t - t0) / 1e9] + [
            row[k] if valid else math.nan for k in ("position_m_x", "position_m_y", "position_m_z")
        ]
        values += [row[f"quat_{c}"] if valid else math.nan for c in "wxyz"]
        values.append(arm.get(int(t), math.nan))
        lines.append(" ".join("NaN" if v != v else f"{v:.9g}" for v in values))
    with _atomic_output(out) as raw:
        raw.write(("\n".join(lines) + "\n").encode("utf-8"))
    return len(tcp)


def export_dataset(
    path: str | Path,
    fmt: ExportFormat,
    out_dir: str | Path | None = None,
    *,
    trc_units: Literal["mm", "m"] = "mm",
) -> list[Path]:
    """Export a dataset; returns the files written.

    Parameters
    ----------
    path : str or Path
    fmt : {"csv", "parquet", "npz", "mat", "trc", "txt"}
        ``csv``/``npz``/``parquet``: one ``<stem>.<topic>.<ext>`` per topic
        (e.g. ``s1.kinect_frames.csv``); ``mat``: ``<stem>.mat`` with one struct per
        topic and the metadata (:func:`write_mat`); ``trc``: ``<stem>.trc`` with the fused joints
        (else the Kinect joints) as markers; ``txt``: ``<stem>.txt`` in the thesis layout.
    out_dir : str or Path, optional
        Default: beside the input.
    trc_units : {"mm", "m"}
    """
    if fmt not in EXPORT_FORMATS:
        raise DatasetError(
            f"unknown export format {fmt!r}; formats: {', '.join(EXPORT_FORMATS)}", path=None
        )
    src = Path(path)
    folder = Path(out_dir) if out_dir is not None else src.parent
    written: list[Path] = []
    with DatasetReader(src) as reader:
        folder.mkdir(parents=True, exist_ok=True)
        if fmt == "trc":
            times, names, pos = _markers(reader)
            out = folder / f"{src.stem}.trc"
            write_trc(times, names, pos, out, units=trc_units)
            return [out]
        if fmt == "txt":
            out = folder / f"{src.stem}.txt"
            write_thesis_txt(reader, out)
            return [out]
        tables = topic_tables(reader)
        if not tables:
            raise DatasetError(f"{src}: no exportable topics", path=str(src))
        if fmt == "mat":
            out = folder / f"{src.stem}.mat"
            write_mat(tables, reader.info.metadata, out)
            return [out]
        writer = {"csv": _write_csv, "npz": _write_npz, "parquet": _write_parquet}[fmt]
        for topic, table in tables.items():
            out = folder / f"{src.stem}.{_slug(topic)}.{fmt}"
            writer(table, out)
            written.append(out)
    return written
