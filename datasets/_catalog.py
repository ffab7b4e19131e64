"""The catalog of a dataset root: an SQLite index of sessions, segments and IOC results.

``catalog.sqlite`` in the root has three tables:

- ``sessions``: one row per ``*.mcap`` under the root (path relative to the root, subject,
  task, arm, time range, the UTC date of its start, duration, messages, topics, segment
  count, calibration, processed (derived topics present), schema version, file size and
  mtime, ``status`` "ok" or "corrupt" with a ``reason``, and the quality flags of
  :func:`~armcap.datasets.validate_dataset`: ``quality`` "ok" or the comma-separated
  checks that found something, with the error and warning counts);
- ``segments``: one row per ``/segments`` record (session, index, start/end, duration,
  peak speed, label);
- ``ioc_results``: keyed by (session, segment index, model), with status, reason, cost,
  weights (JSON) and the result file; written by the batch IOC through
  :meth:`Catalog.add_ioc_result`.

``sessions`` and ``segments`` are derived from the MCAP files and can be rebuilt at any
time (:meth:`Catalog.update` with ``rebuild=True``); an incremental update re-reads only
files whose size or mtime changed and drops rows of deleted files. ``ioc_results`` are
not derivable from the files and are kept across rebuilds. A catalog written by an older
armcap (other ``sessions`` or ``segments`` columns) has those two tables rebuilt on
opening for update; opened read-only (``Catalog(root, readonly=True)``, what
``armcap dataset ls`` does) it is an error that names ``armcap dataset index``.
"""

from __future__ import annotations

import contextlib
import datetime
import json
import math
import sqlite3
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from types import TracebackType
from typing import IO, Any, Literal

from ._errors import DatasetError
from ._info import dataset_info
from ._progress import Progress
from ._schemas import segment_sigma_s
from ._topics import ATTACHMENT_CALIBRATION, TOPIC_CALIBRATION, TOPIC_SEGMENTS, TOPIC_TCP

__all__ = ["CATALOG_NAME", "Catalog", "IocResultRow", "SessionRow", "SegmentRow"]

CATALOG_NAME = "catalog.sqlite"

_SCHEMA = """
CREATE TABLE IF NOT EXISTS sessions (
    path TEXT PRIMARY KEY,
    subject TEXT NOT NULL,
    task TEXT NOT NULL,
    arm TEXT NOT NULL,
    start_ns INTEGER,
    end_ns INTEGER,
    date TEXT NOT NULL,
    duration_s REAL NOT NULL,
    messages INTEGER NOT NULL,
    topics TEXT NOT NULL,
    segments INTEGER NOT NULL,
    has_calibration INTEGER NOT NULL,
    processed INTEGER NOT NULL,
    schema_version TEXT NOT NULL,
    size_bytes INTEGER NOT NULL,
    mtime_ns INTEGER NOT NULL,
    status TEXT NOT NULL,
    reason TEXT NOT NULL,
    quality TEXT NOT NULL,
    errors INTEGER NOT NULL,
    warnings INTEGER NOT NULL
);
CREATE TABLE IF NOT EXISTS segments (
    session TEXT NOT NULL REFERENCES sessions(path) ON DELETE CASCADE,
    seg_index INTEGER NOT NULL,
    start_ns INTEGER NOT NULL,
    end_ns INTEGER NOT NULL,
    duration_s REAL NOT NULL,
    peak_speed_m_s REAL,
    label TEXT NOT NULL,
    start_sigma_s REAL,
    end_sigma_s REAL,
    PRIMARY KEY (session, seg_index)
);
CREATE TABLE IF NOT EXISTS ioc_results (
    session TEXT NOT NULL,
    seg_index INTEGER NOT NULL,
    model TEXT NOT NULL,
    status TEXT NOT NULL,
    reason TEXT NOT NULL,
    cost REAL,
    weights TEXT NOT NULL,
    result_path TEXT NOT NULL,
    PRIMARY KEY (session, seg_index, model)
);
"""


@dataclass(frozen=True, slots=True)
class SessionRow:
    """One row of ``sessions`` (see the module docstring).

    ``date`` is the UTC date and time of the first message (ISO 8601; "" for an empty or
    corrupt file, or log times of a relative clock, before 2000); ``quality`` "ok", or
    the comma-separated names of the validation checks that reported something (e.g.
    ``"calibration,gaps"``), ``errors`` and ``warnings``
    their counts.
    """

    path: str
    subject: str
    task: str
    arm: str
    start_ns: int | None
    end_ns: int | None
    date: str
    duration_s: float
    messages: int
    topics: str
    segments: int
    has_calibration: bool
    processed: bool
    schema_version: str
    size_bytes: int
    mtime_ns: int
    status: str
    reason: str
    quality: str
    errors: int
    warnings: int

    def to_json_dict(self) -> dict[str, Any]:
        return {name: getattr(self, name) for name in self.__slots__}


@dataclass(frozen=True, slots=True)
class SegmentRow:
    """One row of ``segments``; ``start_sigma_s``, ``end_sigma_s`` the boundaries' standard
    errors (None where the file has none)."""

    session: str
    seg_index: int
    start_ns: int
    end_ns: int
    duration_s: float
    peak_speed_m_s: float | None
    label: str
    start_sigma_s: float | None = None
    end_sigma_s: float | None = None

    def to_json_dict(self) -> dict[str, Any]:
        return {name: getattr(self, name) for name in self.__slots__}


@dataclass(frozen=True, slots=True)
class IocResultRow:
    """One row of ``ioc_results``.

    Attributes
    ----------
    session : str
        Session path relative to the root.
    seg_index : int
    model : str
        e.g. ``"human7"`` or ``"yumi"``.
    status : str
        e.g. ``"converged"``, ``"failed"``, ``"pending"``.
    reason : str
        Why (solver message, "max iterations", ...).
    cost : float or None
    weights : mapping of str to float
    result_path : str
    """

    session: str
    seg_index: int
    model: str
    status: str
    reason: str
    cost: float | None
    weights: Mapping[str, float]
    result_path: str


#: Log times before 2000-01-01 are a relative clock (a file replayed from a recording
#: that kept no wall-clock time), not a date.
_EARLIEST_DATE_NS = 946_684_800 * 10**9


def _utc_date(t_ns: int | None) -> str:
    if t_ns is None or t_ns < _EARLIEST_DATE_NS:
        return ""
    t = datetime.datetime.fromtimestamp(t_ns / 1e9, tz=datetime.timezone.utc)
    return t.strftime("%Y-%m-%dT%H:%M:%SZ")


def _session_row(root: Path, path: Path) -> tuple[SessionRow, list[SegmentRow]]:
    from ._validate import validate_dataset

    rel = path.relative_to(root).as_posix()
    stat = path.stat()
    base = {"size_bytes": stat.st_size, "mtime_ns": stat.st_mtime_ns}
    try:
        info = dataset_info(path)
        segments: list[SegmentRow] = []
        if TOPIC_SEGMENTS in info.topics and info.topics[TOPIC_SEGMENTS].messages:
            from ._reader import DatasetReader

            with DatasetReader(path) as reader:
                for m in reader.topic_messages(TOPIC_SEGMENTS):
                    s = m.message
                    peak = float(s.peak_speed_m_s)
                    segments.append(
                        SegmentRow(
                            rel,
                            int(s.index),
                            int(s.start_ns),
                            int(s.end_ns),
                            (s.end_ns - s.start_ns) / 1e9,
                            None if math.isnan(peak) else peak,
                            str(s.label),
                            *(
                                None if math.isnan(v) else v
                                for v in (
                                    segment_sigma_s(s, "start_sigma_s"),
                                    segment_sigma_s(s, "end_sigma_s"),
                                )
                            ),
                        )
                    )
    except DatasetError as exc:
        return (
            SessionRow(
                rel, "", "", "", None, None, "", 0.0, 0, "", 0, False, False, "", **base,
                status="corrupt", reason=str(exc), quality="corrupt", errors=1, warnings=0,
            ),
            [],
        )  # fmt: skip
    report = validate_dataset(path)
    checks = sorted({i.check for i in report.issues})
    session = info.session
    row = SessionRow(
        path=rel,
        subject=session.get("subject", ""),
        task=session.get("task", ""),
        arm=session.get("arm", ""),
        start_ns=info.start_ns,
        end_ns=info.end_ns,
        date=_utc_date(info.start_ns),
        duration_s=info.duration_s,
        messages=info.message_count,
        topics=",".join(info.topics),
        segments=len(segments),
        has_calibration=TOPIC_CALIBRATION in info.topics
        or ATTACHMENT_CALIBRATION in info.attachments,
        processed=TOPIC_TCP in info.topics,
        schema_version=session.get("schema_version", ""),
        status="corrupt" if report.corrupt else "ok",
        reason=report.errors[0].message if report.corrupt else "",
        quality=",".join(checks) if checks else "ok",
        errors=len(report.errors),
        warnings=len(report.warnings),
        **base,
    )
    return row, segments


_SESSION_COLUMNS = tuple(f.name for f in fields(SessionRow))
_SEGMENT_COLUMNS = tuple(f.name for f in fields(SegmentRow))


class Catalog:
    """The SQLite catalog of a dataset root; a context manager.

    Parameters
    ----------
    root : str or Path
        The dataset root (an existing folder); the catalog is ``root/catalog.sqlite``.
    readonly : bool
        Open an existing catalog for queries only (nothing is created or written; the
        root may be read-only).

    Raises
    ------
    DatasetError
        ``root`` is not a folder; with ``readonly``, no catalog or one written by an older
        armcap (both name ``armcap dataset index``).

    Examples
    --------
    >>> with Catalog("data/") as cat:  # doctest: +SKIP
    ...     cat.update()
    ...     [s.path for s in cat.sessions(subject="s01")]
    ['s01/reach.mcap']
    """

    def __init__(self, root: str | Path, *, readonly: bool = False) -> None:
        self.root = Path(root)
        if not self.root.is_dir():
            raise DatasetError(f"{self.root}: not a folder", path=str(self.root))
        self.path = self.root / CATALOG_NAME
        self.readonly = readonly
        try:
            self._open()
        except sqlite3.DatabaseError as exc:  # a damaged file, or not SQLite at all
            with contextlib.suppress(Exception):
                self._db.close()
            raise DatasetError(
                f"{self.path}: not a readable SQLite catalog ({exc}); move it aside and run "
                f"'armcap dataset index {self.root}' to rebuild it from the files (the next "
                "'armcap ioc batch' refits the IOC results it listed; their files stay)",
                path=str(self.path),
            ) from None

    def _open(self) -> None:
        hint = f"run 'armcap dataset index {self.root}'"
        readonly = self.readonly
        if readonly:
            if not self.path.is_file():
                raise DatasetError(f"{self.path}: no catalog yet: {hint}", path=str(self.path))
            self._db = sqlite3.connect(f"{self.path.resolve().as_uri()}?mode=ro", uri=True)
            if not self._current_schema():
                self._db.close()
                raise DatasetError(
                    f"{self.path}: written by an older armcap (other columns): {hint}",
                    path=str(self.path),
                )
            return
        self._db = sqlite3.connect(self.path)
        self._db.execute("PRAGMA foreign_keys = ON")
        if not self._current_schema():  # derivable tables of an older layout: rebuild
            with self._db:
                self._db.execute("DROP TABLE IF EXISTS segments")
                self._db.execute("DROP TABLE IF EXISTS sessions")
        self._db.executescript(_SCHEMA)

    def _current_schema(self) -> bool:
        """Whether ``sessions`` and ``segments`` have this armcap's columns (or are absent
        in a writable catalog)."""
        ok = True
        for table, columns in (("sessions", _SESSION_COLUMNS), ("segments", _SEGMENT_COLUMNS)):
            have = tuple(r[1] for r in self._db.execute(f"PRAGMA table_info({table})"))
            ok &= have == columns or (not have and not self.readonly)
        return ok

    def __enter__(self) -> Catalog:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def close(self) -> None:
        """Commit and close the database."""
        if not self.readonly:
            self._db.commit()
        self._db.close()

    def _files(self) -> Iterator[Path]:
        for path in sorted(self.root.rglob("*.mcap")):
            if path.is_file() and not path.name.startswith("."):
                yield path

    def _known(self) -> dict[str, tuple[int, int]]:
        rows = self._db.execute("SELECT path, size_bytes, mtime_ns FROM sessions")
        return {row[0]: (row[1], row[2]) for row in rows}

    def stale(self) -> dict[str, list[str]]:
        """Files that changed since the last :meth:`update`, without reading them.

        Returns
        -------
        dict
            ``{"added": [...], "changed": [...], "removed": [...], "unchanged": [...]}`` of
            paths relative to the root (all but ``unchanged`` empty: up to date).
        """
        known = self._known()
        out: dict[str, list[str]] = {"added": [], "changed": [], "removed": [], "unchanged": []}
        seen = set()
        for path in self._files():
            rel = path.relative_to(self.root).as_posix()
            seen.add(rel)
            stat = path.stat()
            if rel not in known:
                out["added"].append(rel)
            elif known[rel] != (stat.st_size, stat.st_mtime_ns):
                out["changed"].append(rel)
            else:
                out["unchanged"].append(rel)
        out["removed"] = sorted(set(known) - seen)
        return out

    def update(self, *, rebuild: bool = False, progress: IO[str] | None = None) -> dict[str, int]:
        """Bring ``sessions`` and ``segments`` up to date with the files.

        Each new or changed file is read and validated (:func:`validate_dataset`, which
        reads every message: about 1.2 s for a 10-minute raw session).

        Parameters
        ----------
        rebuild : bool
            Forget every session row and re-read every file (IOC results are kept).
        progress : text stream, optional
            Where a progress bar over the files to read goes (e.g. ``sys.stderr``).

        Returns
        -------
        dict
            ``{"added": n, "updated": n, "removed": n, "unchanged": n}``.
        """
        if self.readonly:
            raise DatasetError(f"{self.path}: opened read-only", path=str(self.path))
        counts = {"added": 0, "updated": 0, "removed": 0, "unchanged": 0}
        with self._db:
            if rebuild:
                self._db.execute("DELETE FROM segments")
                self._db.execute("DELETE FROM sessions")
            files = self.stale()
            counts["unchanged"] = len(files["unchanged"])
            todo = [(rel, "added") for rel in files["added"]]
            todo += [(rel, "updated") for rel in files["changed"]]
            todo.sort()
            bar = Progress(len(todo), "files", progress if todo else None)
            try:
                for rel, kind in todo:
                    row, segments = _session_row(self.root, self.root / rel)
                    counts[kind] += 1
                    self._db.execute("DELETE FROM segments WHERE session = ?", (rel,))
                    self._db.execute("DELETE FROM sessions WHERE path = ?", (rel,))
                    values = [getattr(row, c) for c in _SESSION_COLUMNS]
                    self._db.execute(
                        f"INSERT INTO sessions VALUES ({', '.join('?' * len(values))})", values
                    )
                    self._db.executemany(
                        f"INSERT INTO segments VALUES ({', '.join('?' * len(_SEGMENT_COLUMNS))})",
                        [[getattr(g, c) for c in _SEGMENT_COLUMNS] for g in segments],
                    )
                    bar.advance(failed=row.status != "ok", note=rel)
            finally:
                bar.close()
            for rel in files["removed"]:
                self._db.execute("DELETE FROM segments WHERE session = ?", (rel,))
                self._db.execute("DELETE FROM sessions WHERE path = ?", (rel,))
                counts["removed"] += 1
        return counts

    # -- queries ----------------------------------------------------------------------

    def sessions(
        self,
        *,
        subject: str | None = None,
        task: str | None = None,
        status: str | None = None,
        date: str | None = None,
        min_duration_s: float | None = None,
        max_duration_s: float | None = None,
        quality: Literal["ok", "issues"] | None = None,
        processed: bool | None = None,
        segmented: bool | None = None,
    ) -> list[SessionRow]:
        """Session rows ordered by path, optionally filtered.

        Parameters
        ----------
        subject, task, status : str, optional
            Equal to.
        date : str, optional
            A prefix of the ISO date (``"2026"``, ``"2026-12"``, ``"2026-12-12"``).
        min_duration_s, max_duration_s : float, optional
        quality : {"ok", "issues"}, optional
            Sessions that validate without a finding, or with at least one.
        processed, segmented : bool, optional
            With (True) or without (False) derived topics, or segments.
        """
        where: list[str] = []
        params: list[Any] = []
        for column, value in (("subject", subject), ("task", task), ("status", status)):
            if value is not None:
                where.append(f"{column} = ?")
                params.append(value)
        if date is not None:
            where.append("substr(date, 1, ?) = ?")
            params += [len(date), date]
        if min_duration_s is not None:
            where.append("duration_s >= ?")
            params.append(float(min_duration_s))
        if max_duration_s is not None:
            where.append("duration_s <= ?")
            params.append(float(max_duration_s))
        if quality is not None:
            if quality not in ("ok", "issues"):
                raise ValueError(f"quality: expected 'ok' or 'issues', got {quality!r}")
            where.append("quality = 'ok'" if quality == "ok" else "quality != 'ok'")
        if processed is not None:
            where.append("processed = ?")
            params.append(int(processed))
        if segmented is not None:
            where.append("segments > 0" if segmented else "segments = 0")
        sql = "SELECT * FROM sessions" + (f" WHERE {' AND '.join(where)}" if where else "")
        rows = self._db.execute(sql + " ORDER BY path", params).fetchall()
        out = []
        for r in rows:
            values: dict[str, Any] = dict(zip(_SESSION_COLUMNS, r, strict=True))
            values["has_calibration"] = bool(values["has_calibration"])
            values["processed"] = bool(values["processed"])
            out.append(SessionRow(**values))
        return out

    def segments(self, session: str | None = None) -> list[SegmentRow]:
        """Segment rows ordered by session and index."""
        sql = "SELECT * FROM segments"
        params: tuple[str, ...] = ()
        if session is not None:
            sql += " WHERE session = ?"
            params = (session,)
        rows = self._db.execute(sql + " ORDER BY session, seg_index", params).fetchall()
        return [SegmentRow(*r) for r in rows]

    # -- IOC results ------------------------------------------------------------------

    def add_ioc_result(
        self,
        session: str,
        seg_index: int,
        model: str,
        *,
        status: str,
        reason: str = "",
        cost: float | None = None,
        weights: Mapping[str, float] | None = None,
        result_path: str = "",
    ) -> None:
        """Insert or replace the IOC result of (session, segment, model).

        Raises
        ------
        DatasetError
            The session or segment is not in the catalog (run :meth:`update` first).
        """
        found = self._db.execute(
            "SELECT 1 FROM segments WHERE session = ? AND seg_index = ?", (session, seg_index)
        ).fetchone()
        if found is None:
            raise DatasetError(
                f"{self.path}: no segment {seg_index} of session '{session}' in the catalog",
                path=str(self.path),
            )
        with self._db:
            self._db.execute(
                "INSERT OR REPLACE INTO ioc_results VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                (
                    session,
                    int(seg_index),
                    model,
                    status,
                    reason,
                    None if cost is None or math.isnan(cost) else float(cost),
                    json.dumps(dict(weights or {}), sort_keys=True),
                    result_path,
                ),
            )

    def get_ioc_result(self, session: str, seg_index: int, model: str) -> IocResultRow | None:
        """The IOC result of (session, segment, model), or None."""
        rows = self.ioc_results(session=session, seg_index=seg_index, model=model)
        return rows[0] if rows else None

    def ioc_results(
        self,
        *,
        session: str | None = None,
        seg_index: int | None = None,
        model: str | None = None,
        status: str | None = None,
    ) -> list[IocResultRow]:
        """IOC results, optionally filtered, ordered by session, segment, model."""
        where, params = [], []
        for column, value in (
            ("session", session),
            ("seg_index", seg_index),
            ("model", model),
            ("status", status),
        ):
            if value is not None:
                where.append(f"{column} = ?")
                params.append(value)
        sql = "SELECT * FROM ioc_results" + (f" WHERE {' AND '.join(where)}" if where else "")
        rows = self._db.execute(sql + " ORDER BY session, seg_index, model", params).fetchall()
        return [
            IocResultRow(r[0], r[1], r[2], r[3], r[4], r[5], json.loads(r[6]), r[7]) for r in rows
        ]

    def ioc_counts(self) -> dict[str, int]:
        """IOC results per session path."""
        rows = self._db.execute("SELECT session, COUNT(*) FROM ioc_results GROUP BY session")
        return {r[0]: int(r[1]) for r in rows}
