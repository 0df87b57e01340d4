"""What a late measurement does to the filter (DESIGN §4): strategies by name, each with typed options.

Built in: ``naive``, ``drop``, ``reprocess``, ``horizon``, ``larsen``, ``retrodict``.  A new
strategy is a module with a ``Strategy`` subclass decorated
``@register_strategy(name, options=ItsOptions)``, imported here.
"""

from __future__ import annotations

from estwork.oosm.base import Counts, NoOptions, Strategy, StrategyOptions, widen_covariance, widening
from estwork.oosm.gate import Gate, GateState
from estwork.oosm.horizon import Horizon, HorizonOptions
from estwork.oosm.larsen import Larsen, LarsenOptions
from estwork.oosm.linearized import HistoryOptions, LinearizedStrategy
from estwork.oosm.registry import (
    STRATEGIES,
    StrategyEntry,
    make_strategy,
    pick_options,
    register_strategy,
    strategy_names,
    strategy_options,
)
from estwork.oosm.reprocess import Reprocess, ReprocessOptions
from estwork.oosm.retrodict import Retrodict, RetrodictOptions
from estwork.oosm.strategies import Drop, DropOptions, Naive

__all__ = [
    "STRATEGIES",
    "Counts",
    "Drop",
    "DropOptions",
    "Gate",
    "GateState",
    "HistoryOptions",
    "Horizon",
    "HorizonOptions",
    "Larsen",
    "LarsenOptions",
    "LinearizedStrategy",
    "Naive",
    "NoOptions",
    "Reprocess",
    "ReprocessOptions",
    "Retrodict",
    "RetrodictOptions",
    "Strategy",
    "StrategyEntry",
    "StrategyOptions",
    "make_strategy",
    "pick_options",
    "register_strategy",
    "strategy_names",
    "strategy_options",
    "widen_covariance",
    "widening",
]
