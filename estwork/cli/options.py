"""Validated argparse types: every numeric option is checked where it is parsed, and named.

Each factory returns a callable for ``add_argument(type=...)``.  A bad value becomes
argparse's one-line usage error, ``estwork COMMAND: error: argument --NAME: ...``, exit
code 2, before any work starts.  Non-finite values (``nan``, ``inf``) are refused
everywhere; ranges are closed intervals ``[lo, hi]``.

The documented limits (also in the README):

- ``--pose-time-offset``: ``|S| <= MAX_TIME_OFFSET_S`` (one week; a clock further off is a
  wrong unit, not an offset).
- ``--horizon``: ``MIN_HORIZON_S <= S <= MAX_HORIZON_S``; ``--drop-tolerance``: ``0 <= S <= MAX_HORIZON_S``.
- ``sample --duration``: ``MIN_SAMPLE_DURATION_S <= S <= MAX_SAMPLE_DURATION_S``.
- ``simulate --duration``: ``MIN_SIM_DURATION_S <= S <= MAX_SIM_DURATION_S``.
- ``--lever-arm``: three finite values, each ``|v| <= MAX_LEVER_ARM_M``.
- ``--seed``: an integer in ``[0, 2**63 - 1]``.
- ``--offset-min``/``--offset-max``: within ``MAX_TIME_OFFSET_S``; ``--offset-step``:
  ``MIN_OFFSET_STEP_S`` to ``MAX_HORIZON_S``; ``--calib-window``: ``MIN_CALIB_WINDOW_S`` to
  ``MAX_CALIB_WINDOW_S``.
- ``--jobs``: an integer in ``[1, MAX_JOBS]``.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable, Collection, Iterator, Sequence

__all__ = [
    "BACKEND_CHOICES",
    "MAX_CALIB_WINDOW_S",
    "MAX_HORIZON_S",
    "MAX_JOBS",
    "MAX_LEVER_ARM_M",
    "MAX_SAMPLE_DURATION_S",
    "MAX_SEED",
    "MAX_SIM_DURATION_S",
    "MAX_TIME_OFFSET_S",
    "MIN_CALIB_WINDOW_S",
    "MIN_HORIZON_S",
    "MIN_OFFSET_STEP_S",
    "MIN_SAMPLE_DURATION_S",
    "MIN_SIM_DURATION_S",
    "AppendOnce",
    "LazyChoices",
    "StoreOnce",
    "bounded_int",
    "finite_float",
    "non_negative_seconds",
    "parse_finite",
    "positive_seconds",
    "seed",
    "vector3",
]

MAX_TIME_OFFSET_S = 7 * 86400.0
"""Largest ``--pose-time-offset`` magnitude [s]: one week, ``estwork.io.load.MAX_POSE_TIME_OFFSET_S``
(written out here so that building the parser imports no pandas; tests/cli checks they agree)."""
MIN_HORIZON_S = 1e-3
"""Shortest reprocess history [s]."""
MAX_HORIZON_S = 3600.0
"""Largest history horizon or drop tolerance [s]."""
MIN_SAMPLE_DURATION_S = 0.5
"""Shortest ``sample --duration`` [s]: enough for several poses at 20 Hz after the 0.1 s delay."""
MAX_SAMPLE_DURATION_S = 3600.0
"""Longest ``sample --duration`` [s] (720 000 IMU samples, about 100 MiB of bag)."""
MIN_SIM_DURATION_S = 1.0
"""Shortest ``simulate --duration`` [s]: a few poses at 10 Hz after the 0.1 s delay."""
MAX_SIM_DURATION_S = 3600.0
"""Longest ``simulate --duration`` [s] (3.6 million physics steps at 1 kHz)."""
MAX_LEVER_ARM_M = 100.0
"""Largest magnitude of one ``--lever-arm`` component [m]."""
MAX_SEED = 2**63 - 1
"""Largest ``--seed``."""
MIN_OFFSET_STEP_S = 1e-4
"""Finest ``--offset-step`` of the clock-offset search [s]."""
MIN_CALIB_WINDOW_S = 0.1
"""Shortest ``--calib-window`` [s]."""
MAX_CALIB_WINDOW_S = 86400.0
"""Longest ``--calib-window`` [s] (a day)."""
MAX_JOBS = 1024
"""Most parallel ``--jobs``."""


def _number(text: str) -> float | None:
    """``float(text)``, or None for what is not a number (``float`` reads ``1_0`` as 10: refused)."""
    if "_" in text:
        return None
    try:
        return float(text)
    except ValueError:
        return None


def parse_finite(text: str, what: str) -> float:
    """``float(text)``, refusing what is not a finite number.

    Args:
        text: The option's text.
        what: What the value is, for the message (``"seconds"``).

    Returns:
        The value.

    Raises:
        argparse.ArgumentTypeError: Not a number, or nan / inf.
    """
    value = _number(text)
    if value is None:
        msg = f"expected a number ({what}), got {text!r}"
        raise argparse.ArgumentTypeError(msg)
    if not math.isfinite(value):
        msg = f"expected a finite number ({what}), got {text!r}"
        raise argparse.ArgumentTypeError(msg)
    return value


def finite_float(what: str, lo: float = -math.inf, hi: float = math.inf) -> Callable[[str], float]:
    """An argparse type for a finite float in ``[lo, hi]``.

    Args:
        what: Unit or meaning for the message (``"seconds"``, ``"metres"``).
        lo: Smallest accepted value.
        hi: Largest accepted value.

    Returns:
        The parser.
    """

    def parse(text: str) -> float:
        value = parse_finite(text, what)
        if not lo <= value <= hi:
            msg = f"must be in [{lo:g}, {hi:g}] ({what}), got {text!r}"
            raise argparse.ArgumentTypeError(msg)
        return value

    parse.__name__ = "number"  # argparse names the type in "invalid number value" messages
    return parse


def positive_seconds(lo: float, hi: float) -> Callable[[str], float]:
    """An argparse type for a duration [s] in ``[lo, hi]`` with ``lo > 0``."""
    if not lo > 0:
        msg = f"positive_seconds needs lo > 0, got {lo}"
        raise ValueError(msg)
    return finite_float("seconds", lo, hi)


def non_negative_seconds(hi: float) -> Callable[[str], float]:
    """An argparse type for a duration [s] in ``[0, hi]``."""
    return finite_float("seconds", 0.0, hi)


BACKEND_CHOICES = ("filterpy", "fast", "auto")
"""``--backend`` values (``estwork.replay.backends.BACKEND_NAMES``, spelled out: no import at start-up)."""


def bounded_int(what: str, lo: int, hi: int) -> Callable[[str], int]:
    """An argparse type for an integer in ``[lo, hi]``."""

    def parse(text: str) -> int:
        try:
            value = int(text, 10)
        except ValueError:
            msg = f"expected an integer ({what}), got {text!r}"
            raise argparse.ArgumentTypeError(msg) from None
        if not lo <= value <= hi:
            msg = f"must be in [{lo}, {hi}] ({what}), got {text!r}"
            raise argparse.ArgumentTypeError(msg)
        return value

    parse.__name__ = "integer"
    return parse


def seed(text: str) -> int:
    """An argparse type for a random seed, ``0 <= seed <= MAX_SEED``."""
    return bounded_int("seed", 0, MAX_SEED)(text)


def vector3(
    what: str = "metres", bound: float = MAX_LEVER_ARM_M
) -> Callable[[str], tuple[float, float, float]]:
    """An argparse type for ``X,Y,Z``: three finite numbers, each with ``|v| <= bound``.

    Args:
        what: Unit for the message.
        bound: Largest magnitude of one component.

    Returns:
        The parser, giving a 3-tuple.
    """

    def parse(text: str) -> tuple[float, float, float]:
        parts = text.split(",")
        if len(parts) != 3:
            msg = f"expected three values X,Y,Z ({what}), got {text!r}"
            raise argparse.ArgumentTypeError(msg)
        values = [parse_finite(v.strip(), what) for v in parts]
        if any(abs(v) > bound for v in values):
            msg = f"each of X,Y,Z must be within ±{bound:g} ({what}), got {text!r}"
            raise argparse.ArgumentTypeError(msg)
        return values[0], values[1], values[2]

    parse.__name__ = "vector"
    return parse


class LazyChoices(Collection[str]):
    """``add_argument(choices=...)`` computed on first use, so building the parser imports nothing heavy.

    argparse asks a choices container only for ``in`` (a given value) and iteration (a
    bad value's message, ``%(choices)s`` in a help text); give the option a ``metavar``
    so that usage lines do not list the choices when the parser is built.
    """

    def __init__(self, compute: Callable[[], Sequence[str]]) -> None:
        """Store the function that gives the choices (called once, when first needed)."""
        self._compute = compute
        self._values: tuple[str, ...] | None = None

    def _get(self) -> tuple[str, ...]:
        if self._values is None:
            self._values = tuple(self._compute())
        return self._values

    def __contains__(self, value: object) -> bool:
        """Whether ``value`` is one of the choices."""
        return value in self._get()

    def __iter__(self) -> Iterator[str]:
        """The choices in order."""
        return iter(self._get())

    def __len__(self) -> int:
        """How many choices there are."""
        return len(self._get())


class AppendOnce(argparse.Action):
    """``action="append"`` that refuses a value given twice (usage error, exit 2).

    For options repeated once per item (``--pose-topic`` per sensor, ``--config`` per tuning):
    the same item twice is a slip, caught before any log is read.  Paths compare as written.
    """

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: str | Sequence[object] | None,
        option_string: str | None = None,
    ) -> None:
        """Append ``values`` to the option's list, or stop with a usage error if it is there."""
        items = list(getattr(namespace, self.dest, None) or [])
        if values in items:
            msg = f"{values!s} is given twice; give each once"
            raise argparse.ArgumentError(self, msg)
        items.append(values)
        setattr(namespace, self.dest, items)


class StoreOnce(argparse.Action):
    """``action="store"`` that refuses the option given twice (usage error, exit 2).

    For options of which a command reads one value (``--pose-topic`` of a command that
    reads one pose sensor): argparse would keep the last silently.
    """

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: str | Sequence[object] | None,
        option_string: str | None = None,
    ) -> None:
        """Store ``values``, or stop with a usage error when the option was given before."""
        if getattr(namespace, self.dest, None) is not None:
            msg = f"given twice; this command reads one (estwork replay takes several {option_string})"
            raise argparse.ArgumentError(self, msg)
        setattr(namespace, self.dest, values)
