"""A one-line progress bar on a text stream, for commands that work through many items."""

from __future__ import annotations

import time
from typing import IO

__all__ = ["Progress"]


class Progress:
    """``[#####-----] 3/6 files, 1 failed, 12 s, eta 12 s  s01/reach.mcap`` on one line.

    Parameters
    ----------
    total : int
        Items to do.
    unit : str
        What an item is, plural (``"files"``, ``"fits"``).
    stream : text stream or None
        Where the bar goes (e.g. ``sys.stderr``); None draws nothing. On a terminal the
        bar is redrawn in place; elsewhere (a log file, a cluster job's output) it is one
        line per ``log_interval_s`` at most, plus the first and the last, so that a log
        does not become a single line of carriage returns.
    done : int
        Items already done before this run (they count toward the bar, not the eta).
    log_interval_s : float
        Least time between two lines where the stream is not a terminal.
    count_failed : bool
        False: items do not fail (the bar leaves out "0 failed").

    Examples
    --------
    >>> import sys
    >>> bar = Progress(2, "files", None)
    >>> bar.advance(note="a.mcap"); bar.advance(failed=True); bar.close()
    >>> (bar.done, bar.failed)
    (2, 1)
    """

    def __init__(
        self,
        total: int,
        unit: str,
        stream: IO[str] | None,
        *,
        done: int = 0,
        log_interval_s: float = 10.0,
        count_failed: bool = True,
    ) -> None:
        self.total, self.unit, self.stream = int(total), unit, stream
        self.done, self.failed = int(done), 0
        self._start_done = self.done
        self._start = time.perf_counter()
        self._width = 0
        isatty = getattr(stream, "isatty", None)
        self._tty = bool(isatty()) if callable(isatty) else False
        self._log_interval_s = float(log_interval_s)
        self._count_failed = bool(count_failed)
        self._last_log: float | None = None
        self._draw("")

    def advance(self, *, failed: bool = False, note: str = "") -> None:
        """One more item done (``failed``: and it failed); ``note`` names the next one."""
        self.done += 1
        self.failed += bool(failed)
        self._draw(note)

    def _draw(self, note: str) -> None:
        if self.stream is None:
            return
        width = 30
        frac = self.done / self.total if self.total else 1.0
        bar = "#" * int(round(width * min(frac, 1.0)))
        elapsed = time.perf_counter() - self._start
        new = self.done - self._start_done
        eta = f", eta {elapsed / new * (self.total - self.done):.0f} s" if new else ""
        failed = f"{self.failed} failed, " if self._count_failed else ""
        line = (
            f"[{bar:-<{width}}] {self.done}/{self.total} {self.unit}, {failed}"
            f"{elapsed:.0f} s{eta}  {note}"
        )
        if self._tty:
            # pad over the previous line's tail (a shorter line would leave it visible)
            self.stream.write("\r" + line.ljust(self._width))
            self._width = len(line)
        else:
            now = time.perf_counter()
            last = self._last_log
            if not (last is None or self.done >= self.total or now - last >= self._log_interval_s):
                return
            self.stream.write(line.rstrip() + "\n")
            self._last_log = now
        self.stream.flush()

    def close(self) -> None:
        """End the bar's line."""
        if self.stream is not None and self._tty:
            self.stream.write("\n")
            self.stream.flush()
