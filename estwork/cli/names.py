"""Filter and delay-strategy names as argparse types (and the options that take them), checked where parsed.

An unknown ``--filter``, ``--oosm``, or name in ``compare --filters``/``--oosm`` is
argparse's usage error naming the option, the value and the registered names (exit 2),
before any log is loaded.  The registries are imported when a value is checked, never
when the parser is built or a help is printed (argparse formats every option's
``choices`` for ``--help``, which is why these are types, not choices), so ``estwork
--help`` stays cheap.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

__all__ = [
    "DEFAULT_STRATEGY",
    "add_filter_option",
    "add_strategy_option",
    "filter_list",
    "filter_name",
    "strategy_list",
    "strategy_name",
]


def _filter_names() -> tuple[str, ...]:
    from estwork.filters.registry import names

    return names()


def _strategy_names() -> tuple[str, ...]:
    from estwork.oosm import strategy_names  # the package registers every built-in strategy

    return strategy_names()


def _one(what: str, known: Callable[[], tuple[str, ...]]) -> Callable[[str], str]:
    def parse(text: str) -> str:
        name = text.strip()
        valid = known()
        if name not in valid:
            msg = f"unknown {what} {text!r}; choose from {', '.join(valid)}"
            raise argparse.ArgumentTypeError(msg)
        return name

    parse.__name__ = what
    return parse


def _many(what: str, known: Callable[[], tuple[str, ...]]) -> Callable[[str], tuple[str, ...]]:
    one = _one(what, known)

    def parse(text: str) -> tuple[str, ...]:
        names = tuple(n for n in text.split(",") if n.strip())
        if not names:
            msg = f"expected comma-separated {what} names, got {text!r}"
            raise argparse.ArgumentTypeError(msg)
        parsed = tuple(one(n) for n in names)
        twice = next((n for i, n in enumerate(parsed) if n in parsed[:i]), None)
        if twice is not None:
            msg = f"lists the {what} {twice!r} twice; name each once"
            raise argparse.ArgumentTypeError(msg)
        return parsed

    parse.__name__ = f"{what} list"
    return parse


filter_name = _one("filter", _filter_names)
"""``type=`` of ``--filter``: a registered filter name (``estwork.filters.registry``)."""
strategy_name = _one("delay strategy", _strategy_names)
"""``type=`` of ``--oosm``: a registered delay-strategy name (``estwork.oosm.registry``)."""
filter_list = _many("filter", _filter_names)
"""``type=`` of ``compare --filters``: comma-separated filter names, in order."""
strategy_list = _many("delay strategy", _strategy_names)
"""``type=`` of ``compare --oosm``: comma-separated delay-strategy names, in order."""


def add_filter_option(
    p: argparse.ArgumentParser,
    *,
    default: str | None = None,
    help_text: str = "filter name (ekf, ukf, ekf-nobias, ekf-lever, eskf, ukf-eskf)",
) -> None:
    """``--filter FILTER``: required when there is no ``default``."""
    p.add_argument(
        "--filter",
        required=default is None,
        default=default,
        type=filter_name,
        metavar="FILTER",
        help=help_text,
    )


DEFAULT_STRATEGY = "reprocess"
"""``--oosm``'s default."""


def add_strategy_option(p: argparse.ArgumentParser) -> None:
    """``--oosm STRATEGY`` (default :data:`DEFAULT_STRATEGY`)."""
    p.add_argument(
        "--oosm",
        default=DEFAULT_STRATEGY,
        type=strategy_name,
        metavar="STRATEGY",
        help="delay strategy: naive, drop, reprocess, horizon, larsen or retrodict",
    )
