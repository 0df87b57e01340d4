"""``retrodict``: Bar-Shalom's one-step-lag OOSM update (A1, TAES 38(3), 2002) on a lumped step.

A measurement ``z`` taken at τ arrives when the filter is at ``k``.  The interval τ → k is
treated as **one lumped step**: ``F = F(k,τ) = Π F_j`` (product of the step Jacobians) and
``Q = Q(k,τ) = Σ_j F(k,j) Q_j F(k,j)ᵀ`` (the process noise accumulated as the filter
accumulated it), as the literature's "Al1 applied to a multi-step lag" approximation
(Bar-Shalom, Chen, Mallick 2004).  Then, with ``x(τ) = F⁻¹ (x(k) − v)``, ``v ~ N(0, Q)``:

    v̂     = E[v | Z^k]                 = Q Hₖᵀ Sₖ⁻¹ νₖ
    P_vv  = cov(v | Z^k)               = Q − Q Hₖᵀ Sₖ⁻¹ Hₖ Q
    P_xv  = cov(x̃(k|k), ṽ)            = Q − P(k|k−1) Hₖᵀ Sₖ⁻¹ Hₖ Q
    x̂(τ|k) = F⁻¹ (x̂(k|k) − v̂)
    P(τ|k) = F⁻¹ (P(k|k) + P_vv − P_xv − P_xvᵀ) F⁻ᵀ
    P_xz  = cov(x(k), z | Z^k)         = (P(k|k) − P_xv) F⁻ᵀ Hᵀ
    S     = H P(τ|k) Hᵀ + R,   W = P_xz S⁻¹
    x̂(k|k) ← x̂(k|k) + W (z ⊖ h(x̂(τ|k))),   P(k|k) ← P(k|k) − W S Wᵀ

Derivation (checked here, the formulas were recalled): ``v`` is independent of the
measurements before τ, so only the updates inside ``(τ, k]`` inform it; for one update at
``k`` with ``νₖ = Hₖ(x̃(k|k−1)) + wₖ``, ``cov(v, νₖ) = Q Hₖᵀ`` gives ``v̂`` and ``P_vv`` (Gaussian
conditioning); ``x̃(k|k) = x̃(k|k−1) − Kₖνₖ`` with ``cov(x̃(k|k−1), v) = Q`` gives
``P_xv = Q − P(k|k−1)Hₖᵀ Sₖ⁻¹ Hₖ Q − Kₖ Hₖ Q + Kₖ Sₖ Sₖ⁻¹ Hₖ Q``, the last two cancelling;
``x(τ) − x̂(τ|k) = F⁻¹ (x̃(k|k) − ṽ)`` gives ``P(τ|k)`` and ``P_xz``.

The updates of the interval enter only through ``Hᵀ S⁻¹ ν`` and ``Hᵀ S⁻¹ H``, written here as
one equivalent update (Al1): with ``D_x = Σ F(k,j) δx_j`` and ``D_P = Σ F(k,j) ΔP_j F(k,j)ᵀ``
over the corrections ``(δx_j, ΔP_j)`` applied in ``(τ, k]``, the prior without them is
``P⁻ = P(k|k) + D_P`` and, for a single update, ``Hᵀ S⁻¹ ν = P⁻⁻¹ D_x``,
``Hᵀ S⁻¹ H = P⁻⁻¹ D_P P⁻⁻¹`` (from ``x̂ − x̂⁻ = P⁻HᵀS⁻¹ν`` and ``P⁻ − P = P⁻HᵀS⁻¹HP⁻``), so
``v̂ = Q P⁻⁻¹ D_x``, ``P_vv = Q − Q P⁻⁻¹ D_P P⁻⁻¹ Q``, ``P_xv = Q − D_P P⁻⁻¹ Q``.  Several updates
in the interval are lumped as if made at ``k`` (the approximation).  With none,
``v̂ = 0``, ``P_vv = P_xv = Q`` and ``P(τ|k) = F⁻¹ (P(k|k) − Q) F⁻ᵀ = P(τ)``: the update equals
reprocessing for a linear model (``P_xz = F P(τ) Hᵀ``).

The residual is linearised at the stored state at τ (:mod:`estwork.oosm.linearized`):
``z ⊖ h(x̂(τ|k)) ≈ ν_τ − H F⁻¹ (D_x − v̂)`` with ``x̂(τ|k) = x̂_τ ⊞ F⁻¹ (D_x − v̂)``
(exact for a linear model, first order for the ``eskf``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from estwork.oosm.linearized import AtStamp, Correction, HistoryOptions, LinearizedStrategy, solve
from estwork.oosm.registry import register_strategy
from estwork.typing import FloatArray

__all__ = ["Retrodict", "RetrodictOptions"]


@dataclass(frozen=True, slots=True)
class RetrodictOptions(HistoryOptions):
    """Options of ``retrodict``.

    Attributes:
        horizon_s: History kept for late measurements [s]; older ones are counted as too late.
    """


@register_strategy("retrodict", options=RetrodictOptions)
class Retrodict(LinearizedStrategy[RetrodictOptions]):
    """Bar-Shalom's A1 retrodiction over the lumped step from the stamp to now."""

    def _correction(self, at: AtStamp, widen: FloatArray | None) -> Correction:
        """``W ν`` and ``W S Wᵀ`` of the retrodicted update (module docstring)."""
        del widen  # already in the current covariance, which P(τ|k) is retrodicted from
        P = self.filt.estimate().P
        m = len(P)
        M, Q = np.eye(m), np.zeros((m, m))  # F(k, j) and Q(k, j), walking back from k
        D_x, D_P = np.zeros(m), np.zeros((m, m))
        updated = False
        for tr, corr in zip(reversed(at.transitions), reversed(at.corrections), strict=True):
            if corr is not None:  # applied at the end of this step, where F(k, ·) = M
                D_x += M @ corr[0]
                D_P += M @ corr[1] @ M.T
                updated = True
            Q += M @ tr.Q @ M.T  # Q(k,τ) = Σ F(k,j) Q_j F(k,j)ᵀ
            M = M @ tr.F  # F(k,τ) = Π F_j
        if updated:
            P_prior = P + D_P  # P(k|k0): the interval's updates undone
            A_D = solve(P_prior, D_P)  # P⁻⁻¹ D_P
            HSH = solve(P_prior, A_D.T)  # Hᵀ S⁻¹ H = P⁻⁻¹ D_P P⁻⁻¹
            HSH = 0.5 * (HSH + HSH.T)
            v_hat = Q @ solve(P_prior, D_x)  # v̂ = Q Hᵀ S⁻¹ ν
            P_vv = Q - Q @ HSH @ Q
            P_xv = Q - A_D.T @ Q  # Q − P⁻ Hᵀ S⁻¹ H Q = Q − D_P P⁻⁻¹ Q
        else:
            v_hat, P_vv, P_xv = np.zeros(m), Q, Q
        C = P + P_vv - P_xv - P_xv.T  # F P(τ|k) Fᵀ
        H, R = at.lin.H, at.lin.R
        HF = solve(M.T, H.T).T  # H F(τ,k) = H F(k,τ)⁻¹
        nu = at.lin.nu - HF @ (D_x - v_hat)  # z ⊖ h(x̂(τ|k))
        S = HF @ C @ HF.T + R  # S = H P(τ|k) Hᵀ + R
        S = 0.5 * (S + S.T)
        P_xz = (P - P_xv) @ HF.T  # cov(x(k), z | Z^k)
        W = solve(S, P_xz.T).T  # W = P_xz S⁻¹
        return Correction(nu, S, W @ nu, W @ P_xz.T)
