"""Replay of logs through filters and delay strategies (DESIGN §5)."""

from __future__ import annotations

from estwork.replay.engine import DivergenceError, Estimates, replay

__all__ = ["DivergenceError", "Estimates", "replay"]
