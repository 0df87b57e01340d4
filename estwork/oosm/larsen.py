"""``larsen``: Larsen, Andersen, Ravn, Poulsen (1998) — one stored correction, extrapolated to now.

"Incorporation of time delayed measurements in a discrete-time Kalman filter" (CDC 1998):
a measurement ``y_s`` taken at ``s`` and available at ``k`` is fused at ``k`` through the
gain it would have had at ``s``, carried to ``k`` by the transitions between:

    S_s = H_s P_s H_sᵀ + R,        K_s = P_s H_sᵀ S_s⁻¹,        ν_s = y_s ⊖ h(x̂_s),
    M*  = Π_{j=s+1..k} (I − K'_j H'_j) F_j        (the factor only where a measurement was fused),
    x̂_k ← x̂_k ⊞ M* K_s ν_s,        P_k ← P_k − M* K_s S_s K_sᵀ M*ᵀ  (= P_k − M* K_s H_s P_s M*ᵀ).

Derivation (why it equals reprocessing when no measurement stamped after ``s`` was fused
before ``y_s`` arrived): for a linear model ``x_{j+1} = F_j x_j + w_j`` the estimate without
``y_s`` is ``x̂_k = M x̂_s + (inputs)``, ``P_k = M P_s Mᵀ + Q(k,s)`` with ``M = Π F_j``.
Reprocessing fuses ``y_s`` at ``s`` (``x̂_s⁺ = x̂_s + K_s ν_s``, ``P_s⁺ = P_s − K_s S_s K_sᵀ``)
and re-predicts with the same ``F_j``, ``Q_j`` and inputs: ``x̂_k⁺ = x̂_k + M K_s ν_s`` and
``P_k⁺ = M P_s⁺ Mᵀ + Q(k,s) = P_k − M K_s S_s K_sᵀ Mᵀ`` — the lines above.  A measurement
``y'`` stamped at ``s' > s`` and fused before (it overtook ``y_s``) made
``x̂_k = F(k,s')[(I − K'H') x̂_{s'} + K'y'] + …``, so ``∂x̂_k/∂x̂_s`` gains the factor
``(I − K'H')`` at ``s'``: Larsen's ``M*``.  (Its gain is then the one without ``y'``,
``S_s ≥ cov(ν_s | y')``, so the covariance reduction is smaller than the optimal one and
``P`` stays positive definite; the result is approximate, not exact, there.)  For the
``ekf`` family (attitude an input, ``h = p + R p_bs``) the model is exactly linear in
``x``; for the ``eskf`` the same holds to first order along the trajectory it flew.

``P_s``, ``x̂_s`` come from the history's snapshot at the stamp (a replay learns of a
measurement only when it arrives, so nothing is stored when the sensor fires) and ``M*``
is formed at arrival from the stored step Jacobians (the products the paper accumulates
step by step); see :mod:`estwork.oosm.linearized`.  So that a later measurement stamped
inside this one's delay sees a state at its stamp that knows ``y_s`` (the usual case at
20 Hz with 0.1 s delay), the same correction ``M*(j) K_s ν_s`` (and its covariance) is kept
with every stored step ``j`` between ``s`` and ``k`` and applied when that step is restored:
one ``n × (k+1)`` product per step (``M*`` itself is never formed: ``[K_s L | K_s ν_s]`` with
``S_s = L Lᵀ`` is carried instead), no filter step re-run.  With that, measurements arriving in
stamp order give exactly the reprocessed filter for a linear model.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from estwork.oosm.linearized import AtStamp, Correction, HistoryOptions, LinearizedStrategy, solve
from estwork.oosm.registry import register_strategy
from estwork.typing import FloatArray

__all__ = ["Larsen", "LarsenOptions"]


@dataclass(frozen=True, slots=True)
class LarsenOptions(HistoryOptions):
    """Options of ``larsen``.

    Attributes:
        horizon_s: History kept for late measurements [s]; older ones are counted as too late.
    """


def _cholesky(S: FloatArray) -> FloatArray | None:
    """``L`` with ``S = L Lᵀ`` (of S's symmetric part), or None where S is not positive definite."""
    try:
        return np.asarray(np.linalg.cholesky(0.5 * (S + S.T)), dtype=np.float64)
    except np.linalg.LinAlgError:
        return None


@register_strategy("larsen", options=LarsenOptions)
class Larsen(LinearizedStrategy[LarsenOptions]):
    """Larsen et al. 1998: the gain at the stamp, extrapolated to now by the product of the ``F``s."""

    def _correction(self, at: AtStamp, widen: FloatArray | None) -> Correction:
        """``δx = M K_s ν_s``, ``ΔP = M K_s S_s K_sᵀ Mᵀ`` (module docstring).

        ``M`` is never formed: ``Z = [K_s L | K_s ν_s]`` (``S_s = L Lᵀ``) is carried through the
        transitions and factors instead, so each step costs one ``n × (k+1)`` product and its
        ``ΔP = Y Yᵀ`` (``Y`` the first ``k`` columns) one more, not two ``n × n`` products.
        """
        H, R, nu = at.lin.H, at.lin.R, at.lin.nu
        P_s = at.P if widen is None else at.P + widen
        S = H @ P_s @ H.T + R  # S_s = H P_s Hᵀ + R
        K = solve(S, H @ P_s).T  # K_s = P_s Hᵀ S_s⁻¹
        k = len(nu)
        L = _cholesky(S)
        if L is None:  # S not positive definite to working precision: the products with M formed
            return self._correction_dense(K, S, nu, at)
        Z = np.hstack([K @ L, (K @ nu)[:, None]])  # [Y | δx] at the stamp
        for f in at.factors[0]:  # measurements fused already, stamped after s (overtaking ones)
            Z = f @ Z
        carried = []
        last = len(at.transitions) - 1
        for j, tr in enumerate(at.transitions):  # M* = Π (I − K' H') F_j, oldest first
            Z = tr.F @ Z
            if j < last:  # the stored state at the end of step j gets the same correction
                Y = Z[:, :k]
                carried.append((Z[:, k].copy(), Y @ Y.T))
            for f in at.factors[j + 1]:
                Z = f @ Z
        Y = Z[:, :k]
        at_base = (K @ nu, K @ S @ K.T) if at.transitions else None
        factor = np.eye(len(P_s)) - K @ H
        return Correction(nu, S, Z[:, k].copy(), Y @ Y.T, tuple(carried), at_base=at_base, factor=factor)

    @staticmethod
    def _correction_dense(K: FloatArray, S: FloatArray, nu: FloatArray, at: AtStamp) -> Correction:
        """The same with ``M`` formed (where ``S`` has no Cholesky factor)."""
        M = np.eye(len(K))
        for f in at.factors[0]:
            M = f @ M
        carried = []
        last = len(at.transitions) - 1
        for j, tr in enumerate(at.transitions):
            M = tr.F @ M
            if j < last:
                MK = M @ K
                carried.append((MK @ nu, MK @ S @ MK.T))
            for f in at.factors[j + 1]:
                M = f @ M
        MK = M @ K
        at_base = (K @ nu, K @ S @ K.T) if at.transitions else None
        factor = np.eye(len(K)) - K @ at.lin.H
        return Correction(nu, S, MK @ nu, MK @ S @ MK.T, tuple(carried), at_base=at_base, factor=factor)
