"""Progress reporting for long reads and writes: a tqdm bar on stderr, or nothing."""

from __future__ import annotations

import sys
from collections.abc import Callable

__all__ = ["progress_bar"]


def progress_bar(total: int, enabled: bool, desc: str) -> tuple[Callable[[int], None], Callable[[], None]]:
    """A tqdm bar on stderr when ``enabled``.

    Args:
        total: Expected number of items.
        enabled: Whether to show a bar at all.
        desc: Label in front of the bar.

    Returns:
        ``(tick, close)``: ``tick(n)`` advances by n items, ``close()`` removes the bar.
    """
    if not enabled:
        return (lambda _n: None), (lambda: None)
    from tqdm import tqdm

    bar = tqdm(total=total, unit="msg", unit_scale=True, desc=desc, file=sys.stderr, leave=False)

    def tick(n: int) -> None:
        bar.update(n)

    return tick, bar.close
