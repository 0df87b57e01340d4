"""A one-line notice before a compiled kernel's first use on this machine, when numba compiles it.

numba compiles a kernel the first time it runs and keeps it in its cache; that first run
takes about a minute (``ekf``/``eskf``) or two (``ukf``/``ukf-eskf``) with nothing to
show for it.  The same holds, in seconds, for a strategy's compiled parts on the filterpy
path (``horizon``'s covariance window: ``Strategy.compiled_parts``).  A marker file per
filter, strategy, path and version in estwork's cache folder
(:func:`estwork.io.cache.cache_dir`) records that a kernel ran here, so the notice is
given once, not on every run.
"""

from __future__ import annotations

import re
import sys
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from estwork import __version__
from estwork.io.cache import cache_dir

__all__ = ["first_use_notice", "mark_used", "marker_path"]


def marker_path(filter_name: str, strategy: str, parts: str = "") -> Path:
    """The marker file of a kernel (filter, strategy, the strategy's ``parts``, versions).

    ``parts`` empty: the whole compiled replay; else the strategy's compiled parts on the
    filterpy path (``Strategy.compiled_parts``).
    """
    try:
        numba_version = version("numba")
    except PackageNotFoundError:  # pragma: no cover - numba is a dependency
        numba_version = "none"
    suffix = f"-{parts}" if parts else ""
    name = f"{filter_name}-{strategy}{suffix}-estwork{__version__}-numba{numba_version}"
    return cache_dir() / "kernels" / re.sub(r"[^A-Za-z0-9_.-]", "_", name)


def first_use_notice(filter_name: str, strategy: str, *, enabled: bool, parts: str = "") -> None:
    """Say on stderr that the kernel compiles now, when ``enabled`` and it never ran here.

    Args:
        filter_name: The filter (``ekf``, ``eskf``, ``ukf``, ``ukf-eskf``).
        strategy: The delay strategy.
        enabled: Whether to say anything (a terminal, no ``--quiet``).
        parts: Empty for the compiled replay kernel; else the strategy's compiled parts
            that run with the filterpy filter (``horizon``'s ``covariance window``).
    """
    if not enabled or marker_path(filter_name, strategy, parts).exists():
        return
    if parts:
        what, how_long = f"{strategy}'s compiled {parts} for {filter_name}", "5 to 20 seconds"
    else:
        what = f"the compiled {filter_name}/{strategy} kernel"
        how_long = "two minutes" if filter_name.startswith("ukf") else "a minute"
    print(
        f"estwork: first run of {what} here: numba compiles it now "
        f"(about {how_long}, once; later runs load it from its cache)",
        file=sys.stderr,
        flush=True,
    )


def mark_used(filter_name: str, strategy: str, parts: str = "") -> None:
    """Record that the kernel ran here (best effort: an unwritable cache only repeats the notice)."""
    path = marker_path(filter_name, strategy, parts)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.touch()
    except OSError:
        return
