"""What a replay counted and how long it took."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields, replace

__all__ = ["ReplayStats"]


@dataclass(frozen=True, slots=True)
class ReplayStats:
    """Counts and timing of one replay (the keys of ``metrics.json`` that say what happened).

    Attributes:
        imu_steps: IMU samples processed after the first.
        updates_applied: Measurement updates applied (final decisions under ``reprocess``).
        updates_gated: Updates the innovation gate rejected (final decisions).
        updates_dropped: Measurements ``drop`` discarded.
        updates_too_late: Measurements older than the history horizon or the start.
        updates_after_end: Measurements still waiting when the replay ended: stamped after its
            last IMU step (or arriving after a replay that stopped), never decided.
        gate_readmissions: Times the gate released a locked-out filter.
        reprocessed_steps: IMU steps run again by ``reprocess``.
        wall_s: Wall time of the event loop [s].
        imu_steps_per_s: ``imu_steps / wall_s`` [1/s].
    """

    imu_steps: int = 0
    updates_applied: int = 0
    updates_gated: int = 0
    updates_dropped: int = 0
    updates_too_late: int = 0
    updates_after_end: int = 0
    gate_readmissions: int = 0
    reprocessed_steps: int = 0
    wall_s: float = math.nan
    imu_steps_per_s: float = math.nan

    def with_after_end(self, delivered: int) -> ReplayStats:
        """These stats with ``updates_after_end``: the ``delivered`` measurements that no decision
        or count took."""
        decided = self.updates_applied + self.updates_gated + self.updates_dropped + self.updates_too_late
        return replace(self, updates_after_end=max(delivered - decided, 0))

    def as_dict(self) -> dict[str, int | float]:
        """The stats under their ``metrics.json`` keys."""
        return asdict(self)

    def __getitem__(self, key: str) -> int | float:
        """``stats["updates_applied"]``: the value under its ``metrics.json`` key."""
        if key not in _KEYS:
            raise KeyError(key)
        value: int | float = getattr(self, key)
        return value

    def get(self, key: str, default: float | None = None) -> int | float | None:
        """The value under ``key``, or ``default`` for a key that is not a stat."""
        return self[key] if key in _KEYS else default

    @classmethod
    def from_mapping(cls, values: Mapping[str, int | float]) -> ReplayStats:
        """Stats from ``metrics.json``-style keys (missing keys take the defaults, others are ignored)."""
        return cls(**{k: v for k, v in values.items() if k in _KEYS})  # type: ignore[arg-type]


_KEYS = frozenset(f.name for f in fields(ReplayStats))
