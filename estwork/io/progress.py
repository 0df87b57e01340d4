"""Progress reporting for long reads and writes: a tqdm bar on stderr, or nothing."""

from __future__ import annotations

import os
import shutil
import sys
from collections.abc import Callable

__all__ = ["progress_bar"]


def progress_bar(
    total: int, enabled: bool, desc: str, unit: str = "msg"
) -> tuple[Callable[[int], None], Callable[[], None]]:
    """A tqdm bar on stderr when ``enabled``.

    Args:
        total: Expected number of items.
        enabled: Whether to show a bar at all.
        desc: Label in front of the bar.
        unit: What an item is (``msg``: a message or event; ``step``: a simulation tick).

    Returns:
        ``(tick, close)``: ``tick(n)`` advances by n items, ``close()`` removes the bar.
    """
    if not enabled:
        return (lambda _n: None), (lambda: None)
    from tqdm import tqdm

    size = _fixed_size()
    bar = tqdm(
        total=total,
        unit=unit,
        unit_scale=True,
        desc=desc,
        file=sys.stderr,
        leave=False,
        ncols=size and size[0],
        nrows=size and size[1],
    )

    def tick(n: int) -> None:
        bar.update(n)

    return tick, bar.close


def _fixed_size() -> tuple[int, int] | None:
    """None (tqdm follows the terminal's size), or 80×24 for a terminal that reports no size.

    A pseudo-terminal that was never given a size (``script``, some CI runners) reports 0
    columns and 0 lines; tqdm would then draw a bar of no width, or hide it below line 0.
    """
    try:
        size = os.get_terminal_size(sys.stderr.fileno())
    except (OSError, ValueError, AttributeError):
        return None
    if size.columns and size.lines:
        return None
    fallback = shutil.get_terminal_size((80, 24))
    return (size.columns or fallback.columns or 80, size.lines or fallback.lines or 24)
