"""How the CLI's own process stops on Ctrl-C (SIGINT) and ``kill`` (SIGTERM).

- The first stop raises where Python is: ``KeyboardInterrupt`` for SIGINT, :class:`Terminated`
  for SIGTERM, so that every path that keeps finished work and removes temporary outputs on
  Ctrl-C does so on ``kill`` too.  The command says so in one line and exits 130 or 143.
- A stop that comes while the first one is being cleaned up (a temporary output removed, a
  pool closed) is held, so that the clean-up finishes; one more after that ends the process
  at once (:data:`HELD_STOPS`).
- A stop whose exception landed where Python drops exceptions (a ``__del__``, a weak-reference
  callback) comes back a moment later (:func:`stop_again`, the process's ``sys.unraisablehook``).
- Once the command has reported its outcome, nothing is left to clean up: a stopped command
  ends at once (:func:`leave`), and a later stop of a finished one ends the process with the
  exit code already reported (:func:`exit_on_a_later_stop`), not with the signal's.

Only :func:`estwork.cli.main`, run as the process's own command, installs these (:func:`arm`).
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
from typing import Any, NoReturn

__all__ = [
    "HELD_STOPS",
    "Terminated",
    "arm",
    "exit_code",
    "exit_on_a_later_stop",
    "leave",
    "stop_again",
    "stop_code",
    "stopped",
]

HELD_STOPS = 1
"""Stops held while the first one is cleaned up; the next one ends the process at once."""

AGAIN_AFTER_S = 0.05
"""How long after a dropped stop its signal is sent again [s]: the hook has long returned by then."""


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where Python next runs: the same clean stop as Ctrl-C (exit 143).

    A ``KeyboardInterrupt`` so that every path that keeps finished work and removes
    temporary outputs on Ctrl-C does so on ``kill`` too.
    """


class _State:
    """The process's stops: the signals it handles, the exit code of the first stop (0 while
    none), how many later ones were held, and the exit code of a dropped stop whose signal is
    on its way again."""

    signals: tuple[int, ...] = ()
    code = 0
    held = 0
    resent = 0


_STATE = _State()


def arm() -> None:
    """Install the handlers: the next SIGINT or SIGTERM stops the command (main thread only).

    A signal the process was started with ignored (``SIG_IGN``: the background job of a
    shell script, a supervisor's choice) stays ignored, as in any Python program.
    """
    if not _STATE.signals:
        _STATE.signals = tuple(
            s for s in (signal.SIGINT, signal.SIGTERM) if signal.getsignal(s) is not signal.SIG_IGN
        )
    for s in _STATE.signals:
        signal.signal(s, _first_stop)


def exit_code(stop: KeyboardInterrupt) -> int:
    """The exit code of a stop: 143 for :class:`Terminated`, 130 for Ctrl-C (128 + the signal)."""
    return 143 if isinstance(stop, Terminated) else 130


def stop_code() -> int:
    """The exit code of the stop that reached the process since :func:`arm` (a dropped one on
    its way again included), 0 when none did."""
    return _STATE.code or _STATE.resent


def stopped() -> bool:
    """Whether a stop has reached the process since :func:`arm`."""
    return stop_code() != 0


def _first_stop(signum: int, frame: object) -> None:
    del frame
    stop = Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()
    _STATE.code, _STATE.held, _STATE.resent = exit_code(stop), 0, 0
    for s in _STATE.signals:
        signal.signal(s, _stop_while_stopping)
    raise stop


def _stop_while_stopping(signum: int, frame: object) -> None:
    del signum, frame
    _STATE.held += 1
    if _STATE.held > HELD_STOPS:
        leave(_STATE.code)


def leave(code: int) -> NoReturn:
    """End the process now with ``code``, its output streams flushed, skipping the interpreter's shutdown."""
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):
            stream.flush()
    os._exit(code)


def exit_on_a_later_stop(code: int) -> None:
    """From now on, SIGINT and SIGTERM end the process at once with ``code``.

    The command has finished and said so; what is left is the interpreter's shutdown
    (threads joined, pools closed, exit handlers), which can take a moment.  A stop there
    would otherwise kill the process with the default handler, and its exit status would no
    longer be the one the command reported.
    """

    def later(signum: int, frame: object) -> None:
        del signum, frame
        leave(code)

    for s in _STATE.signals:
        signal.signal(s, later)


def stop_again(unraisable: Any) -> None:
    """``sys.unraisablehook`` of the CLI: a stop that landed where Python drops exceptions comes back.

    A signal's handler runs wherever the interpreter is, a garbage-collection or weak-reference
    callback included, where the ``KeyboardInterrupt`` it raises is only printed and dropped.
    The handlers are armed again and the signal is sent again a moment later
    (:func:`_send_later`), so that its handler runs in the command itself; if it lands in a
    callback again, it comes back again.  Every other exception goes to Python's own hook.
    """
    exc = getattr(unraisable, "exc_value", None)
    if not isinstance(exc, KeyboardInterrupt):
        try:
            sys.__unraisablehook__(unraisable)
        except KeyboardInterrupt as stop:  # a stop landed while that exception was being printed
            exc = stop
        else:
            return
    code = exit_code(exc)
    while True:
        try:
            _STATE.code, _STATE.resent = 0, code  # the command may finish before it is back
            arm()
            _send_later(signal.SIGTERM if code == 143 else signal.SIGINT)
        except KeyboardInterrupt as stop:  # another stop ran its handler here, in the hook: again
            code = exit_code(stop)
            continue
        else:
            return


def _send_later(signum: int) -> None:
    """Send ``signum`` to this process from a helper thread after :data:`AGAIN_AFTER_S`.

    Not from the hook itself: ``signal.raise_signal`` runs the handler before it returns, inside
    the hook, and an exception raised in ``sys.unraisablehook`` is dropped as well.
    """
    import threading

    timer = threading.Timer(AGAIN_AFTER_S, os.kill, (os.getpid(), signum))
    timer.daemon = True
    timer.start()
