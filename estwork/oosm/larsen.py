"""``larsen``: Larsen, Andersen, Ravn, Poulsen (1998) — one stored correction, extrapolated to now.

"Incorporation of time delayed measurements in a discrete-time Kalman filter" (CDC 1998):
a measurement ``y_s`` taken at ``s`` and available at ``k`` is fused at ``k`` through the
gain it would have had at ``s``, carried to ``k`` by the transitions between:

    S_s = H_s P_s H_sᵀ + R,        K_s = P_s H_sᵀ S_s⁻¹,        ν_s = y_s ⊖ h(x̂_s),
    M   = Π_{j=s+1..k} F_j                                   (product of the step Jacobians),
    x̂_k ← x̂_k ⊞ M K_s ν_s,        P_k ← P_k − M K_s S_s K_sᵀ Mᵀ  (= P_k − M K_s H_s P_s Mᵀ).

The paper's ``M* = Π (I − K'_j C'_j) A_j`` also carries the factor ``(I − K' C')`` of every
measurement fused between ``s`` and ``k``; here ``M = Π F`` (no other measurement inside the
delay), which is where the method is exact for a linear model.

Derivation (why it equals reprocessing when no other measurement falls in ``(s, k]``):
for a linear model ``x_{j+1} = F_j x_j + w_j`` the estimate without ``y_s`` is
``x̂_k = M x̂_s + (inputs)`` and ``P_k = M P_s Mᵀ + Q(k,s)``.  Reprocessing fuses ``y_s`` at
``s`` (``x̂_s⁺ = x̂_s + K_s ν_s``, ``P_s⁺ = P_s − K_s S_s K_sᵀ``) and re-predicts with the same
``F_j``, ``Q_j`` and inputs: ``x̂_k⁺ = M x̂_s⁺ + (inputs) = x̂_k + M K_s ν_s`` and
``P_k⁺ = M P_s⁺ Mᵀ + Q(k,s) = P_k − M K_s S_s K_sᵀ Mᵀ`` — the two lines above.  For the
``ekf`` family (attitude an input, ``h = p + R p_bs``) the model is exactly linear in ``x``;
for the ``eskf`` the same holds to first order along the trajectory the filter flew.

Here ``P_s``, ``x̂_s`` come from the history's snapshot at the stamp (not stored when the
sensor fires: a replay learns of a measurement only when it arrives) and ``M`` is formed at
arrival from the stored step Jacobians (the same ``ℓ`` products the paper accumulates step
by step); see :mod:`estwork.oosm.linearized`.  With other measurements inside the delay the
state at ``s`` misses the corrections fused later than ``s``, and ``M`` their factors, so the
result is approximate there (the jitter and two-sensor cases of the study).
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


@register_strategy("larsen", options=LarsenOptions)
class Larsen(LinearizedStrategy[LarsenOptions]):
    """Larsen et al. 1998: the gain at the stamp, extrapolated to now by the product of the ``F``s."""

    def _correction(self, at: AtStamp, widen: FloatArray | None) -> Correction:
        """``δx = M K_s ν_s``, ``ΔP = M K_s S_s K_sᵀ Mᵀ`` (module docstring)."""
        H, R, nu = at.lin.H, at.lin.R, at.lin.nu
        P_s = at.P if widen is None else at.P + widen
        S = H @ P_s @ H.T + R  # S_s = H P_s Hᵀ + R
        K = solve(S, H @ P_s).T  # K_s = P_s Hᵀ S_s⁻¹
        M = np.eye(len(P_s))
        carried = []
        for tr in at.transitions:  # M = F_k ⋯ F_{s+1}, and the same correction of every stored step
            M = tr.F @ M
            MK = M @ K
            carried.append((MK @ nu, MK @ S @ MK.T))
        if not carried:  # stamped now
            return Correction(nu, S, K @ nu, K @ S @ K.T)
        return Correction(nu, S, *carried[-1], carried=tuple(carried[:-1]))
