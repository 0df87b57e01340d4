"""What a late measurement does to the filter (DESIGN §4): ``naive``, ``drop``, ``reprocess``."""

from __future__ import annotations

from estwork.oosm.gate import Gate
from estwork.oosm.strategies import STRATEGIES, Drop, Naive, Reprocess, Strategy, make_strategy

__all__ = ["STRATEGIES", "Drop", "Gate", "Naive", "Reprocess", "Strategy", "make_strategy"]
