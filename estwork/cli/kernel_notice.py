"""A one-line notice before a compiled kernel's first use on this machine, when numba compiles it.

numba compiles a kernel the first time it runs and keeps it in its cache; that first run
takes about a minute (``ekf``/``eskf``) or two (``ukf``/``ukf-eskf``) with nothing to
show for it.  A marker file per filter, strategy and version in estwork's cache folder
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


def marker_path(filter_name: str, strategy: str) -> Path:
    """The marker file of a kernel (filter, strategy, estwork and numba versions)."""
    try:
        numba_version = version("numba")
    except PackageNotFoundError:  # pragma: no cover - numba is a dependency
        numba_version = "none"
    name = f"{filter_name}-{strategy}-estwork{__version__}-numba{numba_version}"
    return cache_dir() / "kernels" / re.sub(r"[^A-Za-z0-9_.-]", "_", name)


def first_use_notice(filter_name: str, strategy: str, *, enabled: bool) -> None:
    """Say on stderr that the kernel compiles now, when ``enabled`` and it never ran here.

    Args:
        filter_name: The filter (``ekf``, ``eskf``, ``ukf``, ``ukf-eskf``).
        strategy: The delay strategy.
        enabled: Whether to say anything (a terminal, no ``--quiet``).
    """
    if not enabled or marker_path(filter_name, strategy).exists():
        return
    minutes = "two minutes" if filter_name.startswith("ukf") else "a minute"
    print(
        f"estwork: first run of the compiled {filter_name}/{strategy} kernel here: numba compiles it now "
        f"(about {minutes}, once; later runs load it from its cache)",
        file=sys.stderr,
        flush=True,
    )


def mark_used(filter_name: str, strategy: str) -> None:
    """Record that the kernel ran here (best effort: an unwritable cache only repeats the notice)."""
    path = marker_path(filter_name, strategy)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.touch()
    except OSError:
        return
