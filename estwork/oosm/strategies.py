"""The strategies that apply measurements on arrival: ``naive`` and ``drop``."""

from __future__ import annotations

from dataclasses import dataclass

from estwork.filters.base import Filter, Measurement
from estwork.oosm.base import NoOptions, Strategy, StrategyOptions, Update
from estwork.oosm.gate import Gate
from estwork.oosm.registry import register_strategy

__all__ = ["Drop", "DropOptions", "Naive"]


@register_strategy("naive")
class Naive(Strategy[NoOptions]):
    """Apply on arrival, ignoring the stamp."""

    def on_measurement(self, z: Measurement) -> list[Update]:
        """Update now, as if the measurement were current."""
        return [(z, self._apply(z).innovation)]


@dataclass(frozen=True, slots=True)
class DropOptions(StrategyOptions):
    """Options of ``drop``.

    Attributes:
        tolerance_s: Oldest lag still applied, filter time minus stamp [s].
    """

    tolerance_s: float = 0.02


@register_strategy("drop", options=DropOptions)
class Drop(Strategy[DropOptions]):
    """Discard measurements older than ``tolerance_s``; apply the rest on arrival."""

    def __init__(self, filt: Filter, gate: Gate, options: DropOptions) -> None:
        super().__init__(filt, gate, options)
        self.tolerance_ns = round(options.tolerance_s * 1e9)

    def on_measurement(self, z: Measurement) -> list[Update]:
        """Drop or update now."""
        if self.filt.t_ns - z.t_ns > self.tolerance_ns:
            self.counts.dropped += 1
            return []
        return [(z, self._apply(z).innovation)]
