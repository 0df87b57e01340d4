"""The ``estwork`` console script: one subcommand per module in this package."""

from __future__ import annotations

import argparse
import contextlib
import importlib
import logging
import os
import re
import shlex
import sys
import warnings
from collections.abc import Iterable, Sequence
from types import ModuleType

from estwork import __version__, lifetime
from estwork.cli import stops
from estwork.errors import SHOWN, DataWarning, EstworkError, one_line, show_warning_once

__all__ = ["COMMANDS", "build_parser", "chosen_command", "main"]

COMMANDS: dict[str, tuple[str, str]] = {
    "info": ("estwork.cli.info", "streams, types, counts, rates, time span and delays of a log"),
    "sample": (
        "estwork.cli.sample",
        "write a small synthetic flight log (IMU, delayed pose, truth) to try estwork on",
    ),
    "replay": (
        "estwork.cli.replay",
        "one replay of a log through a filter and a delay strategy, with its metrics",
    ),
    "demo": (
        "estwork.cli.demo",
        "the main job end to end: shipped logs through several filters and strategies, then the report",
    ),
    "report": (
        "estwork.cli.report",
        "an estimation report (HTML and Markdown with figures) of one or several run folders",
    ),
    "tune": (
        "estwork.cli.tune",
        "fit noise values by the innovation likelihood of the replays; writes tuning.toml for --config",
    ),
    "calibrate": (
        "estwork.cli.calibrate",
        "estimate the pose sensor's clock offset by the innovation likelihood",
    ),
    "simulate": (
        "estwork.cli.simulate",
        "fly a scenario of the EuRoC Challenge 3 simulator and record IMU, delayed pose and truth",
    ),
    "fly": (
        "estwork.cli.fly",
        "a closed-loop flight: the controller on the online estimate (or truth), the contest scores",
    ),
    "compare": (
        "estwork.cli.compare",
        "every combination of logs, filters, delay strategies and tunings: a results table, a report",
    ),
}
"""Subcommand name -> (module that implements it, one-line help).

The modules are imported only when their command runs (or its options are asked for), so
``estwork --help`` imports none of them; each keeps pandas, scipy, matplotlib, filterpy
and numba inside its ``run``.
"""

_GLOBAL_FLAGS = frozenset({"--verbose", "-v"})
"""Options of the top-level parser that come before the command and take no value."""


def _module(name: str) -> ModuleType:
    return importlib.import_module(COMMANDS[name][0])


def chosen_command(argv: Sequence[str]) -> str | None:
    """The subcommand an argument list runs (None for ``--help``, ``--version`` or a typo)."""
    for word in argv:
        if word in _GLOBAL_FLAGS:
            continue
        return word if word in COMMANDS else None
    return None


_UNSIGNED = r"(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_NUMBER = rf"[-+]?{_UNSIGNED}"


class _Parser(argparse.ArgumentParser):
    """A subcommand's parser that takes negative numbers as values, not as options, and names its own usage.

    argparse reads ``-0.1`` as a value only in its plain decimal form; ``-1e-3`` and the
    comma lists of ``--lever-arm -0.1,0,0.05`` would otherwise be taken for an unknown
    option.  No estwork option looks like a number, so every word matching
    :data:`_NUMBER` (or a comma list of them) after a ``-`` is a value.
    """

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        self._negative_number_matcher = re.compile(rf"^-{_UNSIGNED}(?:,\s*{_NUMBER})*$")

    def parse_known_args(  # type: ignore[override]
        self, args: Sequence[str] | None = None, namespace: argparse.Namespace | None = None
    ) -> tuple[argparse.Namespace, list[str]]:
        """Parse the subcommand's words; a word it does not know is its usage error, not the top level's.

        argparse otherwise hands unknown words back to ``estwork``'s parser, which prints the
        top-level usage (``estwork [-h] ... COMMAND``) instead of the subcommand's options.
        """
        parsed, extra = super().parse_known_args(args, namespace)
        if extra:
            self.error(f"unrecognized arguments: {' '.join(extra)}")
        return parsed, extra


def build_parser(commands: Iterable[str] | None = None) -> argparse.ArgumentParser:
    """The argument parser of ``estwork``.

    Args:
        commands: Subcommands whose options are added (their modules imported); every
            subcommand when None.  The others are listed with their help only, which is
            all ``estwork --help`` shows.

    Returns:
        The parser.
    """
    full = set(COMMANDS) if commands is None else set(commands)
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
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name, (_, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if name in full:
            p.add_argument("--quiet", "-q", action="store_true", help="no progress bar")
            _module(name).add_arguments(p)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI in-process.

    Run as the process's own command (``argv`` None), Ctrl-C and SIGTERM stop it as
    :mod:`estwork.cli.stops` describes from the start, argument parsing included (which
    imports the command's modules): one line, exit 130 or 143.

    Args:
        argv: Arguments without the program name (``sys.argv[1:]`` when None).

    Returns:
        Exit code: 0 on success, 1 on an estwork error, 2 on a usage error, 130/143 when stopped.
    """
    if argv is not None:
        return _run_command(list(argv), own_process=False)
    stops.arm()
    sys.unraisablehook = stops.stop_again
    try:
        if not lifetime.end_with_parent_from_environment():  # started for an estwork that has gone
            stops.leave(_stopped(143))
        code = _run_command(sys.argv[1:], own_process=True)
    except KeyboardInterrupt as stop:  # while the command line was parsed (or the parent looked up)
        code = _stopped(stops.exit_code(stop))
    except SystemExit as done:  # argparse's --help, --version and usage errors
        stops.exit_on_a_later_stop(0 if done.code is None else done.code if isinstance(done.code, int) else 1)
        raise
    except Exception:
        if not stops.stopped():
            raise
        # the stop landed in code that turned it into its own error (a C extension's import, as
        # numpy's turns it into "could not import module datetime"): it is still the stop
        code = _stopped(stops.stop_code())
    if stops.stopped():  # stopped and cleaned up: nothing is left to do
        if code not in (130, 143):  # a stop dropped in a callback, not back before the command ended
            code = _stopped(stops.stop_code())
        stops.leave(code)
    stops.exit_on_a_later_stop(code)
    return code


def _stopped(code: int) -> int:
    """Say that the command was stopped (``code`` 143: SIGTERM, 130: Ctrl-C); returns ``code``."""
    with contextlib.suppress(OSError):  # stderr may be a pipe its reader closed
        print(f"estwork: {'terminated' if code == 143 else 'interrupted'}", file=sys.stderr)
    return code


def _run_command(words: list[str], *, own_process: bool) -> int:
    """Parse ``words`` and run the command (warnings shown as estwork's lines, errors as one line)."""
    for stream in (sys.stdout, sys.stderr):  # file names with non-UTF-8 bytes print as \xff, never crash
        reconfigure = getattr(stream, "reconfigure", None)
        if reconfigure is not None:
            reconfigure(errors="backslashreplace")
    command = chosen_command(words)
    parser = build_parser(() if command is None else (command,))
    args = parser.parse_args(words)
    args.argv = words
    args.own_process = own_process  # the process runs this one command and ends
    previous = warnings.showwarning
    SHOWN.clear()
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
            warnings.showwarning = show_warning_once
            return int(_module(args.command).run(args))
    except EstworkError as err:
        print(f"estwork: error: {one_line(str(err))}", file=sys.stderr)
        return 1
    except KeyboardInterrupt as stop:
        return _stopped(stops.exit_code(stop))
    except BrokenPipeError:  # the reader went away (`estwork info LOG | head`): stop quietly
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # the interpreter's last flush finds no closed pipe
        return 141  # 128 + SIGPIPE, what a shell reports for a writer the pipe stopped
    except OSError as err:  # the file system refused (a read-only or virtual folder, a full disk)
        where = f" {os.fsdecode(err.filename)!r}" if err.filename else ""
        print(f"estwork: error: cannot use{where}: {err.strerror or err}; check the path", file=sys.stderr)
        return 1
    finally:
        outputs = sys.modules.get("estwork.outputs")  # loaded by a command that writes
        if outputs is not None:
            outputs.forget_claims()  # the next command in this process checks its outputs afresh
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
