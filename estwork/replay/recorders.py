"""What the replay loop hands its results to: the Recorder protocol and the built-in recorders.

The loop calls ``on_online`` after every IMU step, ``on_innovation`` after every
update a strategy made, and ``on_compensated`` with every delay-compensated state a
strategy hands out.  A recorder may also take them in blocks (``on_online_block``,
``on_compensated_block``, in the same order): the batch loop then calls those instead of
the per-item methods.  The built-in recorders preallocate arrays and turn them into
the frames of :class:`~estwork.replay.estimates.Estimates`; a report, a live plot or
a closed-loop controller adds its own recorder instead of editing the loop.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from estwork.filters.base import Estimate, Filter, Innovation, Measurement
from estwork.filters.layout import POSITION, VELOCITY
from estwork.replay.estimates import state_frame
from estwork.typing import FloatArray

__all__ = ["CompensatedRecorder", "InnovationRecorder", "OnlineRecorder", "Recorder"]

MAX_RESIDUAL_DIM = 6
"""Innovations are stored padded to this many entries (``nu_0 … nu_5``)."""


@runtime_checkable
class Recorder(Protocol):
    """Receives what a replay produces, as it is produced."""

    def on_online(self, k: int, t_ns: int, x: FloatArray, P: FloatArray) -> None:
        """The online estimate after IMU step ``k`` (stamp ``t_ns`` [ns]); ``x`` (n,), ``P`` (m, m)."""

    def on_innovation(self, z: Measurement, innovation: Innovation) -> None:
        """An update a strategy made (or gated)."""

    def on_compensated(self, estimate: Estimate) -> None:
        """A delay-compensated state that can no longer change."""


def _pv_rows(filt: Filter) -> slice | NDArray[np.intp] | None:
    """Covariance rows of the position and velocity blocks (a slice when adjacent), or None."""
    blocks = filt.cov_blocks
    if POSITION not in blocks or VELOCITY not in blocks or POSITION not in filt.blocks:
        return None
    p, v = blocks[POSITION], blocks[VELOCITY]
    if p.stop == v.start:
        return slice(p.start, v.stop)
    rows = np.arange(len(filt.cov_names))
    return np.concatenate([rows[p], rows[v]])


class OnlineRecorder:
    """Preallocated online states: ``x``, the covariance diagonal, optionally the p/v covariance block.

    Args:
        filt: The filter (names and blocks).
        t_ns: IMU stamps of the replay [ns], shape (N,); ``k`` indexes them.
        keep_pv_cov: Also keep the position/velocity covariance block (for NEES).
    """

    def __init__(self, filt: Filter, t_ns: NDArray[np.int64], *, keep_pv_cov: bool = False) -> None:
        n = len(t_ns)
        self.t_ns = t_ns
        self.state_names, self.cov_names = filt.state_names, filt.cov_names
        self.x = np.full((n, len(self.state_names)), np.nan)
        self.var = np.full((n, len(self.cov_names)), np.nan)
        self.done = np.zeros(n, dtype=bool)
        self.last = -1
        rows = _pv_rows(filt) if keep_pv_cov else None
        self._pv: slice | NDArray[np.intp] | None = rows
        self._pv_ix = None if rows is None or isinstance(rows, slice) else np.ix_(rows, rows)
        self.pv_cov_rows = None if rows is None else np.full((n, 6, 6), np.nan)

    def on_online(self, k: int, t_ns: int, x: FloatArray, P: FloatArray) -> None:
        """Store row ``k``."""
        del t_ns
        self.x[k] = x
        self.var[k] = np.diag(P)
        self.done[k] = True
        self.last = k
        if self.pv_cov_rows is not None:
            rows = self._pv
            self.pv_cov_rows[k] = P[rows, rows] if isinstance(rows, slice) else P[self._pv_ix]

    def on_online_block(
        self, steps: Sequence[int], t_ns: Sequence[int], x: FloatArray, P: FloatArray
    ) -> None:
        """Store rows ``steps`` at once: ``x`` (B, n), ``P`` (B, m, m), as ``on_online`` per row does."""
        del t_ns
        b = len(steps)
        if not b:
            return
        first, last = int(steps[0]), int(steps[-1])
        consecutive = last - first == b - 1 and list(steps) == list(range(first, last + 1))
        # consecutive steps (the usual block): a slice, no fancy indexing
        k: slice | NDArray[np.intp] = (
            slice(first, last + 1) if consecutive else np.asarray(steps, dtype=np.intp)
        )
        self.x[k] = x
        self.var[k] = np.diagonal(P, axis1=1, axis2=2)
        self.done[k] = True
        self.last = last
        if self.pv_cov_rows is not None:
            rows = self._pv
            if isinstance(rows, slice):
                self.pv_cov_rows[k] = P[:, rows, rows]
            elif rows is not None:
                self.pv_cov_rows[k] = np.stack([p[self._pv_ix] for p in P])

    def on_innovation(self, z: Measurement, innovation: Innovation) -> None:
        """Not kept here."""

    def on_compensated(self, estimate: Estimate) -> None:
        """Not kept here."""

    def on_compensated_block(self, estimates: Sequence[Estimate]) -> None:
        """Not kept here."""

    def frame(self) -> pd.DataFrame:
        """Index IMU ``t_ns`` of the recorded steps; state columns and ``var_<name>``.

        The frame shares the recorder's arrays when every step was recorded (no copy of
        the largest output): ask for it once the replay is over.
        """
        t_ns = np.asarray(self.t_ns, dtype=np.int64)
        return state_frame(t_ns, self.x, self.var, self.state_names, self.cov_names, self.done)

    def pv_cov(self) -> FloatArray | None:
        """Position/velocity covariance of the recorded steps, shape (N, 6, 6), or None."""
        if self.pv_cov_rows is None:
            return None
        return self.pv_cov_rows if bool(self.done.all()) else self.pv_cov_rows[self.done]


class InnovationRecorder:
    """Innovations as they come, put into columns by :meth:`frame`.

    Args:
        capacity: Expected number of updates (the number of measurements; a hint only).
    """

    def __init__(self, capacity: int) -> None:
        del capacity  # rows are appended: a replay may make more updates than measurements
        self.n = 0
        self._rows: list[tuple[int, int, int, float, bool, int]] = []  # t, t_recv, dim, nis, accepted, sensor
        self._nu: list[FloatArray] = []
        self._S: list[FloatArray] = []

    def on_online(self, k: int, t_ns: int, x: FloatArray, P: FloatArray) -> None:
        """Not kept here."""

    def on_online_block(
        self, steps: Sequence[int], t_ns: Sequence[int], x: FloatArray, P: FloatArray
    ) -> None:
        """Not kept here."""

    def on_innovation(self, z: Measurement, innovation: Innovation) -> None:
        """Store one update (copies of its ``ν`` and ``S``)."""
        sensor = 0 if z.sensor is None else z.sensor.index
        nu = innovation.nu
        self._rows.append((z.t_ns, z.t_recv_ns, len(nu), innovation.nis, innovation.accepted, sensor))
        self._nu.append(np.array(nu, dtype=np.float64))
        self._S.append(np.array(innovation.S, dtype=np.float64))
        self.n += 1

    def on_compensated(self, estimate: Estimate) -> None:
        """Not kept here."""

    def on_compensated_block(self, estimates: Sequence[Estimate]) -> None:
        """Not kept here."""

    def frame(self) -> pd.DataFrame:
        """Index measurement ``t_ns``; ``t_recv_ns lag_ns dim nu_* var_nu_* logdet_S nis accepted sensor``.

        ``sensor`` is the index of the measurement's pose sensor (0: the first ``--pose-topic``).

        ``var_nu_j`` is the diagonal of the innovation covariance S (NaN past ``dim``),
        ``logdet_S`` the natural log of det S (``np.linalg.slogdet(S)[1]``).

        ``logdet_S`` is ``log det S`` of the full innovation covariance (for the innovation
        log-likelihood, :func:`estwork.eval.likelihood.innovation_loglik`).
        """
        n = self.n
        ints = np.array([(r[0], r[1], r[2], r[5]) for r in self._rows], dtype=np.int64).reshape(n, 4)
        t_ns, t_recv_ns, dims, sensor = ints.T
        nis = np.array([r[3] for r in self._rows], dtype=np.float64)
        accepted = np.array([r[4] for r in self._rows], dtype=bool)
        nu = np.full((n, MAX_RESIDUAL_DIM), np.nan)
        var_nu = np.full((n, MAX_RESIDUAL_DIM), np.nan)
        logdet_S = np.full(n, np.nan)
        for k in np.unique(dims).tolist():
            rows = np.flatnonzero(dims == k)
            nu[rows, :k] = np.array([self._nu[r] for r in rows.tolist()]).reshape(len(rows), k)
            S = np.array([self._S[r] for r in rows.tolist()]).reshape(len(rows), k, k)
            var_nu[rows, :k] = np.diagonal(S, axis1=1, axis2=2)
            logdet_S[rows] = np.linalg.slogdet(S)[1]  # log det S (natural log)
        return pd.DataFrame(
            {
                "t_recv_ns": t_recv_ns.copy(),
                "lag_ns": t_recv_ns - t_ns,
                "dim": dims.copy(),
                **{f"nu_{j}": nu[:, j].copy() for j in range(MAX_RESIDUAL_DIM)},
                **{f"var_nu_{j}": var_nu[:, j].copy() for j in range(MAX_RESIDUAL_DIM)},
                "logdet_S": logdet_S,
                "nis": nis,
                "accepted": accepted,
                "sensor": sensor.copy(),
            },
            index=pd.Index(t_ns.copy(), name="t_ns"),
        )


class CompensatedRecorder:
    """Delay-compensated states, one row per stamp (the first given for a stamp wins).

    Args:
        filt: The filter (names and blocks).
        keep_pv_cov: Also keep the position/velocity covariance block (for NEES).
    """

    def __init__(self, filt: Filter, *, keep_pv_cov: bool = False) -> None:
        self.state_names, self.cov_names = filt.state_names, filt.cov_names
        self.estimates: list[Estimate] = []
        self._pv = _pv_rows(filt) if keep_pv_cov else None

    def on_online(self, k: int, t_ns: int, x: FloatArray, P: FloatArray) -> None:
        """Not kept here."""

    def on_online_block(
        self, steps: Sequence[int], t_ns: Sequence[int], x: FloatArray, P: FloatArray
    ) -> None:
        """Not kept here."""

    def on_innovation(self, z: Measurement, innovation: Innovation) -> None:
        """Not kept here."""

    def on_compensated(self, estimate: Estimate) -> None:
        """Keep one state."""
        self.estimates.append(estimate)

    def on_compensated_block(self, estimates: Sequence[Estimate]) -> None:
        """Keep several states, oldest first (as ``on_compensated`` per state does)."""
        self.estimates.extend(estimates)

    def _rows(self) -> tuple[NDArray[np.int64], NDArray[np.intp]]:
        """Stamps of the kept estimates and, sorted by them, the index of the first one per stamp."""
        t = np.array([e.t_ns for e in self.estimates], dtype=np.int64)
        order = np.argsort(t, kind="stable")
        keep = np.concatenate([[True], np.diff(t[order]) > 0]) if len(t) else np.array([], bool)
        return t, order[keep]

    def pv_cov(self) -> FloatArray | None:
        """Position/velocity covariance of each row of :meth:`frame`, shape (M, 6, 6), or None."""
        rows = self._pv
        if rows is None:
            return None
        _, pick = self._rows()
        ix = rows if isinstance(rows, slice) else np.ix_(rows, rows)
        if isinstance(ix, slice):
            blocks = [self.estimates[k].P[ix, ix] for k in pick]
        else:
            blocks = [self.estimates[k].P[ix] for k in pick]
        return np.array(blocks, dtype=np.float64).reshape(len(pick), 6, 6)

    def frame(self) -> pd.DataFrame:
        """Index ``t_ns`` (sorted, unique); state columns and ``var_<name>``."""
        final = self.estimates
        t, pick = self._rows()
        n, m = len(self.state_names), len(self.cov_names)
        x = np.array([final[k].x for k in pick]).reshape(len(pick), n)
        var = np.array([final[k].P.diagonal() for k in pick]).reshape(len(pick), m)
        cols = {name: x[:, j] for j, name in enumerate(self.state_names)}
        cols |= {f"var_{name}": var[:, j] for j, name in enumerate(self.cov_names)}
        return pd.DataFrame(cols, index=pd.Index(t[pick], name="t_ns"))
