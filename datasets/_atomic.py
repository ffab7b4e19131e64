"""Atomic output files: written beside the target and renamed onto it only when complete.

A missing parent folder of the target is created (as ``--out-dir`` options do), so that
``--out sessions/2026-12-13/s01.mcap`` works without a ``mkdir`` first.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from ._errors import DatasetWriteError

__all__ = ["atomic_output", "atomic_path", "make_parent", "new_file_mode", "write_text_atomic"]


def _umask() -> int:
    """The process's umask, read without changing it where Linux says it."""
    with contextlib.suppress(OSError, ValueError):
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    mask = os.umask(0o022)  # elsewhere: set and restore (not atomic across threads)
    os.umask(mask)
    return mask


def new_file_mode(out: Path) -> int:
    """The permissions a plain ``open(out, "w")`` would leave: those of the file it
    replaces, else ``0o666`` less the umask (``mkstemp`` alone gives ``0o600``, which would
    hide a dataset from the other members of a group)."""
    try:
        return os.stat(out).st_mode & 0o7777
    except OSError:
        return 0o666 & ~_umask()


def make_parent(out: Path) -> Path:
    """The folder of ``out``, created with its parents when missing.

    Raises
    ------
    DatasetWriteError
        It cannot be made, named by ``out`` (a file where a folder of the path should be
        is said as such).
    """
    folder = out.parent if str(out.parent) else Path(".")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except FileExistsError as exc:
        raise DatasetWriteError(
            f"{out}: cannot write: {exc.filename} is a file, not a folder", path=str(out)
        ) from exc
    except OSError as exc:
        raise DatasetWriteError(
            f"{out}: cannot write: {exc.strerror or exc}", path=str(out)
        ) from exc
    return folder


@contextlib.contextmanager
def atomic_path(out: Path, *, suffix: str = ".tmp") -> Iterator[Path]:
    """A temporary file's path beside ``out`` (ending in ``suffix``, with the mode of
    :func:`new_file_mode`), renamed onto ``out`` when the block succeeds; removed when it
    fails. For writers that take a path; :func:`atomic_output` gives a stream. A missing
    parent folder is created."""
    folder = make_parent(out)
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{out.name}.", suffix=suffix, dir=folder)
    except OSError as exc:  # named by the target, not by a temporary name it never saw
        raise DatasetWriteError(
            f"{out}: cannot write: {exc.strerror or exc}", path=str(out)
        ) from exc
    tmp = Path(tmp_name)
    try:
        try:
            os.fchmod(fd, new_file_mode(out))
        finally:
            os.close(fd)
        yield tmp
        os.replace(tmp, out)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


@contextlib.contextmanager
def atomic_output(out: Path, *, fsync: bool = True) -> Iterator[IO[bytes]]:
    """A temporary file beside ``out``, renamed onto it when the block succeeds (after an
    ``fsync`` unless told otherwise); removed when it fails."""
    try:
        with atomic_path(out) as tmp, tmp.open("wb") as stream:
            yield stream
            stream.flush()
            if fsync:
                os.fsync(stream.fileno())
    except DatasetWriteError:
        raise
    except OSError as exc:
        raise DatasetWriteError(f"{out}: cannot write: {exc}", path=str(out)) from exc


def write_text_atomic(out: str | Path, text: str, *, encoding: str = "utf-8") -> None:
    """Write ``text`` to ``out`` by :func:`atomic_output` (synced before the rename): a
    crash leaves the old file or none, never half of the new one (a calibration or a fit
    report read later)."""
    with atomic_output(Path(out)) as stream:
        stream.write(text.encode(encoding))
