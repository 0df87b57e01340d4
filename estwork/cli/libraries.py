"""A command's libraries loaded with the cyclic garbage collector out of the way.

pandas, pyarrow and numba (with numba's CPU target) leave about a million objects behind
that live to the end of the process, and next to no garbage.  Every full collection walks
them all: three times while ``estwork simulate`` starts and again while the interpreter
shuts down, together about a quarter of that command's CPU time.  In a process that runs
one command and ends (the console script, ``python -m estwork``: ``main()`` reading
``sys.argv``), :func:`loading_libraries` runs the imports with the collector off and then
freezes what they left (``gc.freeze``): later collections, the shutdown's included, look
only at the objects made after them.  When ``main`` is given its arguments (tests,
notebooks, other programs running commands in-process) it changes nothing, so that the
caller's objects stay collectable.
"""

from __future__ import annotations

import argparse
import gc
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["loading_libraries"]


@contextmanager
def loading_libraries(args: argparse.Namespace) -> Iterator[None]:
    """Run the block (a command's imports) without collections, then freeze what it made.

    Only where ``args.own_process`` (set by :func:`estwork.cli.main` when it reads
    ``sys.argv``); otherwise the block runs as it is.
    """
    if not getattr(args, "own_process", False):
        yield
        return
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        gc.freeze()
        if enabled:
            gc.enable()
