"""Compiled (numba) replay kernels of the built-in ``ekf``, ``eskf``, ``ukf`` and ``ukf-eskf`` (DESIGN §12).

The whole event loop (``naive``, ``drop``, ``reprocess`` and the innovation gate) runs
compiled on plain arrays; the filterpy path in ``estwork.replay`` stays the reference,
and the two agree to 1e-9.  Layout:

- ``linalg``: small fixed-size helpers (rotations, quaternions, inverses, Cholesky NIS);
- ``ekf``, ``eskf``: one model each (predict, update, output layout) on flat arrays;
- ``sigma``, ``lapack``: filterpy's unscented transform and update, and the LAPACK calls
  numpy makes, for the sigma-point filters;
- ``ukf``, ``ukf_eskf``: the sigma-point models on them;
- ``layout``: the parameter and count vectors the kernels share;
- ``loop``: the event loop and the delay strategies, for any model (the sigma-point
  filters compile their own specialisation, on first use);
- ``api``: typed entry points, :func:`estwork.fast.api.run_fast`.

Importing this package imports nothing heavy; numba loads with ``estwork.fast.api``.
"""
