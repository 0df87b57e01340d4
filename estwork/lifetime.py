"""A child process that ends when the process that started it has gone (Linux).

A parent that is stopped normally stops its children; one killed outright (``kill -9``, out
of memory) cannot, and its children would run on for nobody.  On Linux the kernel can send
the child a signal then (``prctl(PR_SET_PDEATHSIG)``): the child's usual stop handler takes
it, so the child cleans up as if it had been stopped.  The signal comes when the *thread*
that started the child ends, so a parent starts such children from a thread that waits for
them.  Elsewhere nothing changes.

A parent that starts ``python -m estwork …`` puts its pid in the child's environment
(:data:`PARENT_ENV`, :func:`child_environment`); the child arms the signal at start-up
(:func:`end_with_parent_from_environment`) and removes the variable, so that its own
children do not take the pid for their parent's.
"""

from __future__ import annotations

import os
import signal
import sys
from collections.abc import Mapping

__all__ = ["PARENT_ENV", "child_environment", "end_with_parent", "end_with_parent_from_environment"]

PARENT_ENV = "ESTWORK_END_WITH_PARENT"
"""Environment variable: the pid whose end should end this estwork process (with SIGTERM)."""

_PR_SET_PDEATHSIG = 1
"""Linux ``prctl`` option: the signal a process gets when the thread that started it ends."""


def end_with_parent(parent_pid: int, signum: int = signal.SIGTERM) -> bool:
    """Have the kernel send this process ``signum`` when its parent ``parent_pid`` ends.

    Args:
        parent_pid: The process that started this one.
        signum: The signal to get then (this process's handler for it does the rest).

    Returns:
        False when the parent has already gone (this process should end now); True otherwise,
        also where the kernel cannot do it (not Linux, no ``prctl``: the process lives as before).
    """
    if not sys.platform.startswith("linux"):
        return True
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, int(signum), 0, 0, 0)
    except (OSError, AttributeError):  # no prctl here
        return True
    return os.getppid() == parent_pid  # else it ended before the call above took effect


def end_with_parent_from_environment() -> bool:
    """:func:`end_with_parent` for the pid in :data:`PARENT_ENV`, if any (the variable is removed).

    Returns:
        False when that parent has already gone; True otherwise (also without the variable).
    """
    value = os.environ.pop(PARENT_ENV, "")
    if not value.isdigit():
        return True
    return end_with_parent(int(value))


def child_environment(base: Mapping[str, str] | None = None) -> dict[str, str]:
    """The environment for an estwork child that should end with this process.

    Args:
        base: The environment to start from (``os.environ`` when None).

    Returns:
        ``base`` with :data:`PARENT_ENV` set to this process's pid.
    """
    env = dict(os.environ if base is None else base)
    env[PARENT_ENV] = str(os.getpid())
    return env
