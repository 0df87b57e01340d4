"""How a flight's scores read in text: a settling time never reached, the time at the actuator limits.

Shared by the flight page, the compare table of flights and ``estwork fly``'s summary line; it reads
the flight's ``metrics.json`` values only.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

__all__ = ["limits_text", "never_settled_text"]


def never_settled_text(final_position_error_m: float | None) -> str:
    """How a settling time that was never reached is shown: ``never (0.33 m off at the end)``.

    Args:
        final_position_error_m: ``‖p − p_ref‖`` at the end of the flight [m], None when unknown.
    """
    if final_position_error_m is None or not math.isfinite(final_position_error_m):
        return "never (outside the settling band at the end)"
    return f"never ({final_position_error_m:.2f} m off at the end)"


def limits_text(metrics: Mapping[str, Any]) -> str | None:
    """``at the tilt limit 2.00 s from 12.20 s, rotors at their speed limit 0.10 s from …``.

    Args:
        metrics: A flight's ``metrics.json``: ``tilt_limit_s``, ``tilt_limit_from_s``,
            ``rotor_speed_limit_s``, ``rotor_speed_limit_from_s`` [s]
            (:meth:`estwork.sim.closed_loop.LimitTimes.as_dict`).

    Returns:
        The text, None when the flight was never at a limit (or the keys are absent).
    """
    parts = []
    for key, what in (
        ("tilt_limit", "at the tilt limit"),
        ("rotor_speed_limit", "rotors at their speed limit"),
    ):
        held_s, from_s = metrics.get(f"{key}_s"), metrics.get(f"{key}_from_s")
        if isinstance(held_s, int | float) and held_s > 0 and isinstance(from_s, int | float):
            parts.append(f"{what} {held_s:.2f} s from {from_s:.2f} s")
    return ", ".join(parts) or None
