"""Atomic output files: written beside the target and renamed onto it only when complete."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from ._errors import DatasetWriteError

__all__ = ["atomic_output", "new_file_mode"]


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


@contextlib.contextmanager
def atomic_output(out: Path, *, fsync: bool = True) -> Iterator[IO[bytes]]:
    """A temporary file beside ``out``, renamed onto it when the block succeeds (after an
    ``fsync`` unless told otherwise); removed when it fails."""
    folder = out.parent if str(out.parent) else Path(".")
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".tmp", dir=folder)
    except OSError as exc:
        raise DatasetWriteError(f"{out}: cannot write: {exc}", path=str(out)) from exc
    tmp = Path(tmp_name)
    try:
        with os.fdopen(fd, "wb") as stream:
            os.fchmod(stream.fileno(), new_file_mode(out))
            yield stream
            stream.flush()
            if fsync:
                os.fsync(stream.fileno())
        os.replace(tmp, out)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise DatasetWriteError(f"{out}: cannot write: {exc}", path=str(out)) from exc
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
