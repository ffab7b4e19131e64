"""The progress bar: redrawn in place on a terminal, whole lines in a log."""

from __future__ import annotations

import io

from armcap.datasets._progress import Progress


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_on_a_terminal_the_bar_is_redrawn_in_place() -> None:
    out = _Terminal()
    bar = Progress(3, "files", out)
    for name in ("a.mcap", "b.mcap", "c.mcap"):
        bar.advance(note=name)
    bar.close()
    text = out.getvalue()
    assert text.count("\r") == 4 and text.count("\n") == 1 and text.endswith("\n")
    assert "[" + "#" * 30 + "] 3/3 files, 0 failed" in text


def test_in_a_log_it_writes_whole_lines_not_carriage_returns() -> None:
    # Before: a log file (or a cluster job's output) got one line of \r-joined bars.
    out = io.StringIO()
    bar = Progress(100, "fits", out, log_interval_s=3600.0)
    for i in range(100):
        bar.advance(failed=i == 7)
    bar.close()
    lines = out.getvalue().splitlines()
    assert "\r" not in out.getvalue()
    # The first (0/100) and the last line only: the interval keeps the rest out.
    assert len(lines) == 2
    assert lines[0].startswith("[" + "-" * 30 + "] 0/100 fits, 0 failed")
    assert lines[1].startswith("[" + "#" * 30 + "] 100/100 fits, 1 failed")
    every = io.StringIO()
    bar = Progress(5, "fits", every, log_interval_s=0.0)
    for _ in range(5):
        bar.advance()
    assert len(every.getvalue().splitlines()) == 6
