"""Delay strategies by name, each with its typed options (so the CLI and configs build them by name)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from typing import Any, TypeVar

from estwork.errors import OosmError
from estwork.filters.base import Filter
from estwork.oosm.base import NoOptions, Strategy, StrategyOptions
from estwork.oosm.gate import Gate

__all__ = [
    "STRATEGIES",
    "StrategyEntry",
    "make_strategy",
    "pick_options",
    "register_strategy",
    "strategy_names",
    "strategy_options",
]


@dataclass(frozen=True, slots=True)
class StrategyEntry:
    """A registered strategy.

    Attributes:
        name: Registry key (``naive``, ``drop``, ``reprocess``).
        cls: The strategy class, built as ``cls(filt, gate, options)``.
        options: Its options dataclass; every field has a default.
    """

    name: str
    cls: type[Strategy[Any]]
    options: type[StrategyOptions]

    @property
    def produces_compensated(self) -> bool:
        """Whether the strategy gives delay-compensated states besides the online ones."""
        return self.cls.produces_compensated


STRATEGIES: dict[str, StrategyEntry] = {}
"""Every registered strategy by name."""

S = TypeVar("S", bound=type[Strategy[Any]])


def register_strategy(name: str, *, options: type[StrategyOptions] = NoOptions) -> Callable[[S], S]:
    """Class decorator: register a strategy under ``name`` with its ``options`` dataclass."""

    def wrap(cls: S) -> S:
        cls.name = name
        STRATEGIES[name] = StrategyEntry(name, cls, options)
        return cls

    return wrap


def strategy_names() -> tuple[str, ...]:
    """Registered strategy names, sorted."""
    return tuple(sorted(STRATEGIES))


def _entry(name: str) -> StrategyEntry:
    if name not in STRATEGIES:
        msg = f"Unknown delay strategy {name!r}; choose one of {sorted(STRATEGIES)}."
        raise OosmError(msg)
    return STRATEGIES[name]


def strategy_options(name: str, values: Mapping[str, Any] | None = None) -> StrategyOptions:
    """The options of strategy ``name`` from keyword values (defaults for the rest).

    Raises:
        OosmError: Unknown strategy, or a key the strategy does not take (the valid ones listed).
    """
    entry = _entry(name)
    values = dict(values or {})
    valid = [f.name for f in fields(entry.options)]
    unknown = sorted(set(values) - set(valid))
    if unknown:
        msg = f"delay strategy {name!r} takes no option {unknown}; it takes {valid}"
        raise OosmError(msg)
    return entry.options(**values)


def pick_options(name: str, available: Mapping[str, Any]) -> StrategyOptions:
    """The options of ``name`` from those of ``available`` it declares (CLI flags cover every strategy)."""
    entry = _entry(name)
    valid = {f.name for f in fields(entry.options)}
    return entry.options(**{k: v for k, v in available.items() if k in valid})


def make_strategy(
    name: str, filt: Filter, gate: Gate, options: StrategyOptions | None = None, **values: Any
) -> Strategy[Any]:
    """Build the strategy ``name``; an unknown name lists the valid ones.

    Args:
        name: Registered name.
        filt: An initialised filter.
        gate: The innovation gate.
        options: Typed options (of the strategy's own type), or None.
        **values: Options as keywords (``horizon_s=2.0``) when ``options`` is None.

    Raises:
        OosmError: Unknown name, unknown option, or options of another strategy.
    """
    entry = _entry(name)
    if options is None:
        options = strategy_options(name, values)
    elif values:
        msg = "give make_strategy either options or keyword values, not both"
        raise TypeError(msg)
    if not isinstance(options, entry.options):
        msg = f"delay strategy {name!r} takes {entry.options.__name__}, got {type(options).__name__}"
        raise OosmError(msg)
    return entry.cls(filt, gate, options)
