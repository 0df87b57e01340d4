"""The ``estwork`` console script: one subcommand per module in this package."""

from __future__ import annotations

import argparse
import importlib
import logging
import shlex
import sys
import warnings
from collections.abc import Sequence
from types import ModuleType

from estwork import __version__
from estwork.errors import DataWarning, EstworkError, one_line

__all__ = ["main"]

COMMANDS: dict[str, str] = {
    "info": "streams, types, counts, rates, time span and delays of a log",
    "sample": "write a small synthetic flight log (IMU, delayed pose, truth) to try estwork on",
    "replay": "one replay of a log through a filter and a delay strategy, with its metrics",
    "demo": "the main job end to end: shipped logs through several filters and strategies, then the report",
    "report": "an estimation report (HTML and Markdown with figures) of one or several run folders",
    "tune": "fit noise values by the innovation likelihood of the replays; writes tuning.toml for --config",
    "calibrate": "estimate the pose sensor's clock offset by the innovation likelihood",
    "simulate": "fly a scenario of the EuRoC Challenge 3 simulator and record IMU, delayed pose and truth",
    "fly": "a closed-loop flight: the controller on the online estimate (or truth), the contest scores",
    "compare": "every combination of logs, filters, delay strategies and tunings: a results table, a report",
}


def _module(name: str) -> ModuleType:
    return importlib.import_module(f"estwork.cli.{name}")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    parser = argparse.ArgumentParser(
        prog="estwork",
        description="State-estimation workbench for multirotors.",
    )
    parser.add_argument("--version", action="version", version=f"estwork {__version__}")
    parser.add_argument(
        "--verbose",
        "-v",
        action="store_true",
        help="log why bag decoding falls back to rosbags' per-message deserialize (debug log of estwork.io)",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name, help_text in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.add_argument("--quiet", "-q", action="store_true", help="no progress bar")
        _module(name).add_arguments(p)
    return parser


_SEEN: set[str] = set()


def _show_warning(
    message: Warning | str,
    category: type[Warning],
    filename: str,
    lineno: int,
    file: object = None,
    line: str | None = None,
) -> None:
    del filename, lineno, file, line
    if str(message) in _SEEN:  # the same file read twice in one command says it once
        return
    _SEEN.add(str(message))
    if issubclass(category, DataWarning):
        print(f"estwork: warning: {message}", file=sys.stderr)
    else:
        print(f"estwork: {category.__name__}: {message}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI in-process.

    Args:
        argv: Arguments without the program name (``sys.argv[1:]`` when None).

    Returns:
        Exit code: 0 on success, 1 on an estwork error, 2 on a usage error.
    """
    for stream in (sys.stdout, sys.stderr):  # file names with non-UTF-8 bytes print as \xff, never crash
        reconfigure = getattr(stream, "reconfigure", None)
        if reconfigure is not None:
            reconfigure(errors="backslashreplace")
    parser = build_parser()
    words = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(words)
    args.argv = words
    previous = warnings.showwarning
    _SEEN.clear()
    io_log = logging.getLogger("estwork.io")
    handler: logging.Handler | None = None
    level = io_log.level
    if args.verbose:
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("estwork: debug: %(message)s"))
        io_log.addHandler(handler)
        io_log.setLevel(logging.DEBUG)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("always", DataWarning)
            # numpy's floating-point warnings of a diverging filter: the health checks name the step
            warnings.filterwarnings(
                "ignore",
                message=r"(overflow|invalid value|divide by zero) encountered",
                category=RuntimeWarning,
            )
            warnings.showwarning = _show_warning
            return int(_module(args.command).run(args))
    except EstworkError as err:
        print(f"estwork: error: {one_line(str(err))}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("estwork: interrupted", file=sys.stderr)
        return 130
    finally:
        warnings.showwarning = previous
        if handler is not None:
            io_log.removeHandler(handler)
            io_log.setLevel(level)


def command_line(args: argparse.Namespace) -> str:
    """The command line that produced ``args`` (``estwork replay LOG …``), shell-quoted."""
    return shlex.join(["estwork", *getattr(args, "argv", [])])


def progress_enabled(args: argparse.Namespace) -> bool:
    """Progress bars only on a terminal and never under ``--quiet``."""
    return not getattr(args, "quiet", False) and sys.stderr.isatty()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
