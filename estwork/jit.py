"""numba's CPU target started without importing ``scipy.linalg``.

numba sets up its CPU target (the typing and lowering registries) at the first call of any
compiled function, cached or not.  One of those registries, ``numba.np.arraymath``, asks at
import whether BLAS is available by importing ``scipy.linalg.cython_blas``, and with it the
whole of ``scipy.linalg`` (about 0.15 s of CPU on a cold start), which a command whose kernels
use no linear algebra (``estwork simulate``) never needs.  :func:`start_numba` sets the target
up with that one question answered "yes" without the import: SciPy is a dependency of
estwork.  The check itself stays numba's: every compile of a function that does call BLAS
or LAPACK still runs ``ensure_blas`` / ``ensure_lapack``, which import SciPy's wrappers then.
"""

from __future__ import annotations

import sys

__all__ = ["start_numba"]


def start_numba() -> None:
    """Set up numba's CPU target now, without importing ``scipy.linalg``.

    Call it before the first compiled function of a process runs; afterwards (the target
    already up) it does nothing.  numba's own ``ensure_blas`` is back in place on return.
    """
    if "numba.np.arraymath" in sys.modules:  # the target is up, or being set up
        return
    try:
        from numba.core.registry import cpu_target
        from numba.np import linalg

        ensure_blas = linalg.ensure_blas
        context = cpu_target.target_context
    except (ImportError, AttributeError):  # a numba laid out otherwise starts at its first call
        return
    linalg.ensure_blas = _blas_is_present
    try:
        context.refresh()
    finally:
        linalg.ensure_blas = ensure_blas
        arraymath = sys.modules.get("numba.np.arraymath")
        if arraymath is not None and getattr(arraymath, "ensure_blas", None) is _blas_is_present:
            setattr(arraymath, "ensure_blas", ensure_blas)  # noqa: B010 (a module seen as ModuleType)


def _blas_is_present() -> None:
    """Stands in for numba's ``ensure_blas`` while the target starts: SciPy is installed."""
