"""The armcap command line: one subcommand per stage, each defined in its own ``_cli_*`` module.

Every subcommand takes ``--config FILE``. Errors from the :class:`ArmcapError` tree, and
the machine's own (``OSError``: an output folder that is a file, a denied permission), are
printed as one clear line and exit with status 2; stages not built yet exit with 3.
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TypeVar

from . import __version__
from .configs import ArmcapConfig, ArmcapError, StageNotAvailableError, load_config

__all__ = [
    "UsageError",
    "add_common_args",
    "batch_end",
    "config_from_args",
    "for_each_file",
    "main",
    "not_built",
    "run_files",
]

Handler = Callable[[argparse.Namespace], int]
T = TypeVar("T")


class UsageError(ArmcapError, ValueError):
    """Arguments that argparse accepts but that do not go together (exit 2, like argparse's
    own usage errors)."""


def _number(text: str, kind: Callable[[str], T], what: str, ok: Callable[[T], bool]) -> T:
    try:
        value = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
    if not ok(value):  # NaN fails every comparison
        raise argparse.ArgumentTypeError(f"expected {what}, got {text}")
    return value


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0 (a duration, a length)."""
    return _number(text, float, "a number > 0", lambda v: 0.0 < v < float("inf"))


def non_negative_float(text: str) -> float:
    """argparse type: a finite number >= 0 (a noise level, a blur)."""
    return _number(text, float, "a number >= 0", lambda v: 0.0 <= v < float("inf"))


def at_least_one(text: str) -> int:
    """argparse type: an integer >= 1 (a count)."""
    return _number(text, int, "an integer >= 1", lambda v: v >= 1)


def non_negative_int(text: str) -> int:
    """argparse type: an integer >= 0 (an index, a seed)."""
    return _number(text, int, "an integer >= 0", lambda v: v >= 0)


def add_common_args(parser: argparse.ArgumentParser) -> None:
    """Flags every subcommand shares."""
    parser.add_argument(
        "--config",
        metavar="FILE",
        default=None,
        help="TOML file with [stage] tables overriding the defaults (see armcap/configs/*.toml)",
    )


def config_from_args(args: argparse.Namespace) -> ArmcapConfig:
    """The configuration named by ``--config`` (defaults when absent)."""
    return load_config(getattr(args, "config", None))


def not_built(what: str, issue: str) -> Handler:
    """A handler for a stage that is not built yet: says so and exits non-zero."""

    def handler(args: argparse.Namespace) -> int:
        raise StageNotAvailableError(f"'{what}' is not built yet ({issue})")

    return handler


def for_each_file(
    command: str, files: Sequence[str], one: Callable[[str], T], *, progress: bool = True
) -> list[tuple[str, T | None, str | None]]:
    """``one(file)`` for every file, in order: a file that fails with an :class:`ArmcapError`
    or an ``OSError`` is reported on stderr as ``armcap COMMAND: error: FILE: …`` and the
    others still run (anything else is a bug, and propagates).

    With more than one file, a progress bar on stderr when it is a terminal and
    ``progress``. Returns, in the files' order, (file, result, None) for each that worked
    and (file, None, message) for each that failed.
    """
    from .datasets import Progress

    many = len(files) > 1 and progress and sys.stderr.isatty()
    bar = Progress(len(files), "files", sys.stderr if many else None)
    outcomes: list[tuple[str, T | None, str | None]] = []
    try:
        for f in files:
            try:
                outcomes.append((f, one(f), None))
            except (ArmcapError, OSError) as exc:
                text = str(exc) or type(exc).__name__
                message = text if str(f) in text else f"{f}: {text}"
                outcomes.append((f, None, message))
                if many:
                    sys.stderr.write("\n")  # the message on a line of its own, below the bar
                print(f"armcap {command}: error: {message}", file=sys.stderr)
            bar.advance(failed=outcomes[-1][2] is not None, note=str(f))
    finally:
        bar.close()
    return outcomes


def batch_end(
    outcomes: list[tuple[str, Any, str | None]], done: str, as_json: bool, key: str = "file"
) -> int:
    """The end of a command over several files (:func:`for_each_file`): the JSON rows in
    the files' order (each file's result, or ``{key: file, "error": …}``) or ``N of M
    <done>``; returns the exit status, 2 if any failed."""
    failed = sum(error is not None for _, _, error in outcomes)
    if as_json:
        rows = [res if err is None else {key: f, "error": err} for f, res, err in outcomes]
        print(json.dumps(rows, indent=2))
    else:
        print(f"{len(outcomes) - failed} of {len(outcomes)} {done}")
    return 2 if failed else 0


def run_files(
    command: str,
    files: Sequence[str],
    one: Callable[[str], dict[str, Any]],
    *,
    as_json: bool,
    done: str,
    single: bool,
    key: str = "file",
) -> int:
    """A command over files: ``single`` (one file, its errors end the command with exit 2,
    as for every command; ``--json`` prints its row as an object), else
    :func:`for_each_file` then :func:`batch_end`."""
    if single:
        row = one(files[0])
        if as_json:
            print(json.dumps(row, indent=2))
        return 0
    outcomes = for_each_file(command, files, one, progress=not as_json)
    return batch_end(outcomes, done, as_json, key)


def _stage_modules() -> list[Any]:
    from . import (
        _cli_calibrate,
        _cli_capture,
        _cli_dataset,
        _cli_demo,
        _cli_ioc,
        _cli_process,
        _cli_view,
    )

    return [
        _cli_capture,
        _cli_calibrate,
        _cli_process,
        _cli_dataset,
        _cli_ioc,
        _cli_view,
        _cli_demo,
    ]


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser (used by ``main`` and by the CLI tests)."""
    parser = argparse.ArgumentParser(
        prog="armcap",
        description="Capture human arm motion (Kinect v2 + Leap Motion), curate MCAP datasets, "
        "fit inverse optimal control models.",
    )
    parser.add_argument("--version", action="version", version=f"armcap {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for module in _stage_modules():
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the process exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    handler: Handler = args.handler
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _warning_printer(f"armcap {args.command}")
            return handler(args)
    except StageNotAvailableError as exc:
        print(f"armcap {args.command}: {exc}", file=sys.stderr)
        return 3
    except ArmcapError as exc:
        print(f"armcap {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"armcap {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `armcap dataset ls ROOT --json | head`: the reader left
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no flush error
        return 141
    except OSError as exc:  # the machine said no (a folder that is a file, permissions, ...)
        print(f"armcap {args.command}: error: {_os_error_text(exc)}", file=sys.stderr)
        return 2


def _warning_printer(prefix: str) -> Callable[..., None]:
    """``warnings.showwarning`` for the CLI: one line, ``<prefix>: warning: <message>``.

    armcap's warnings name their file, frame and field themselves; Python's default
    format would add the library's source path and line instead. Other libraries'
    warnings keep their category's name.
    """

    def show(
        message: Warning | str,
        category: type[Warning],
        filename: str,
        lineno: int,
        file: Any = None,
        line: str | None = None,
    ) -> None:
        ours = category.__module__.split(".")[0] == "armcap"
        kind = "" if ours else f"{category.__name__}: "
        print(f"{prefix}: warning: {kind}{message}", file=sys.stderr if file is None else file)

    return show


def _os_error_text(exc: OSError) -> str:
    """``<path>: <reason>`` of an OSError, clearer where a folder was expected."""
    if exc.filename is None:
        return str(exc)
    path = Path(str(exc.filename))
    if isinstance(exc, FileExistsError) and path.exists() and not path.is_dir():
        return f"{path}: exists and is not a folder (an output folder was expected)"
    return f"{path}: {exc.strerror or exc}"
