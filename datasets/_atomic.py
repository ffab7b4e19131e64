"""Atomic output files: written beside the target and renamed onto it only when complete."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from ._errors import DatasetWriteError

__all__ = ["atomic_output"]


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
