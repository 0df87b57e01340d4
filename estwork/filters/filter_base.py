"""What every built-in filter (and the filterpy adapter) shares: time, layout, gate, snapshots.

The filterpy object stays a member (STYLE §2: wrapped, not subclassed); a subclass
supplies the arrays its steps change (``_arrays`` / ``_load``) and its covariance
(``_covariance`` / ``_set_covariance``), and the base turns them into
``snapshot``/``restore`` and ``inflate_covariance``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import ClassVar

import numpy as np

from estwork.filters.base import Estimate, Snapshot
from estwork.filters.common import check_covariance, step_s
from estwork.filters.layout import Layout
from estwork.typing import FloatArray

__all__ = ["FilterBase"]


class FilterBase(ABC):
    """Base of the built-in filters: the ``t_ns`` clock, named blocks, the gate test, snapshots."""

    name: ClassVar[str] = ""
    needs_orientation: ClassVar[bool] = False
    fresh_estimate_arrays: ClassVar[bool] = False
    """Set by a filter that never writes the arrays of :meth:`_arrays` in place (each step
    assigns new ones): its :meth:`estimate_arrays` stay valid after later steps, and its
    snapshots hold references instead of copies."""
    state_names: tuple[str, ...]
    cov_names: tuple[str, ...]
    blocks: Mapping[str, slice]
    cov_blocks: Mapping[str, slice]
    _t_ns: int | None = None

    def _set_layout(self, state: Layout, cov: Layout) -> None:
        """Export ``state_names``/``blocks`` of ``x`` and ``cov_names``/``cov_blocks`` of ``P``."""
        self.state_names, self.blocks = state.names, state.blocks
        self.cov_names, self.cov_blocks = cov.names, cov.blocks

    @property
    def t_ns(self) -> int:
        """Time of the current state [ns] (-1 before ``initialize``)."""
        return -1 if self._t_ns is None else self._t_ns

    def _step_s(self, t_to_ns: int) -> float:
        """``dt_s`` of a predict to ``t_to_ns``; refuses to run backwards or before ``initialize``."""
        return step_s(self._t_ns, t_to_ns, self.name)

    @staticmethod
    def _rejects(nis: float, gate: float | None) -> bool:
        """Whether a chi-square gate (None: no gate) rejects an innovation of this NIS."""
        return gate is not None and nis > gate

    @abstractmethod
    def _arrays(self) -> tuple[FloatArray, ...]:
        """The arrays ``predict``/``update`` change (references; the base copies them)."""

    @abstractmethod
    def _load(self, arrays: tuple[FloatArray, ...]) -> None:
        """Take back arrays of :meth:`_arrays` (fresh copies, the filter may own them)."""

    @abstractmethod
    def _covariance(self) -> FloatArray:
        """The covariance as ``Estimate.P`` holds it, shape (m, m) (a reference)."""

    @abstractmethod
    def _set_covariance(self, P: FloatArray) -> None:
        """Replace the covariance (and whatever is drawn from it, e.g. sigma points)."""

    @abstractmethod
    def estimate(self) -> Estimate:
        """Copy of the state (the Filter protocol's ``estimate``)."""

    def estimate_arrays(self) -> tuple[int, FloatArray, FloatArray]:
        """``(t_ns, x, P)`` of :meth:`estimate` without the copies: the filter's own arrays where it
        can (a subclass overrides this); read them before the next step, never write them."""
        est = self.estimate()
        return est.t_ns, est.x, est.P

    def snapshot(self) -> Snapshot:
        """Everything predict/update change: copies, or references where :attr:`fresh_estimate_arrays`."""
        arrays = self._arrays()
        return Snapshot(
            self._t_ns, arrays if self.fresh_estimate_arrays else tuple([a.copy() for a in arrays])
        )

    def restore(self, snapshot: Snapshot) -> None:
        """Go back to a snapshot (it stays valid for another restore)."""
        self._t_ns = snapshot.t_ns
        arrays = snapshot.arrays
        self._load(arrays if self.fresh_estimate_arrays else tuple([a.copy() for a in arrays]))

    def inflate_covariance(self, dP: FloatArray) -> None:
        """``P = P + dP``; the state and its time stay.

        Args:
            dP: Covariance to add, rows as ``cov_names``, shape (m, m).

        Raises:
            CovarianceError: The result is not finite or has a negative variance.
        """
        P = self._covariance() + np.asarray(dP, dtype=np.float64)
        check_covariance(P, self.name, self.t_ns)
        self._set_covariance(P)
