"""The fit: a bounded optimiser over log-parameters, then the curvature at the optimum.

``θ = log(value)`` is searched by L-BFGS-B within ``bounds_decades`` decades of the
start, with forward finite differences of the replay likelihood for the gradient:
the likelihood is smooth in the noise values and a replay is deterministic, so a
small step ``h`` (1e-5 nepers) leaves a bias of about ``(h/2) ∂²(−log L)/∂θ²`` (on
MH_01 a tenth of the optimiser's gradient tolerance of 0.05 nats per neper) and a
roundoff far below it, at n + 1 replays per gradient instead of central
differences' 2n + 1.  The search runs on log-parameters scaled by the square root of the
curvature of ``−log L`` at the start (:func:`_preconditioner`, 2n evaluations; the scales
kept within a factor :data:`PRECONDITION_RATIO`), so that one parameter's steep start does
not set the step for all.  The uncertainty of each fitted value comes from the curvature:
``H`` = the numerical Hessian of ``−log L`` in θ at the optimum (second differences
with step ``hessian_step``), ``cov(θ) ≈ H⁻¹`` (the inverse observed information),
``std(θ_i) = sqrt((H⁻¹)_ii)``, reported as the multiplicative factor ``exp(std)``
(the value is known to within ×/÷ that factor at one sigma).  The same evaluations
give the profile of log L along each parameter around the optimum for the report.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize

from estwork.tune.objective import DIVERGED_PENALTY, Objective
from estwork.typing import FloatArray

__all__ = ["PROFILE_OFFSETS", "TuneResult", "curvature", "fit"]

PROFILE_OFFSETS = (-1.0, -0.5, 0.5, 1.0)
"""Offsets of log-parameters [nepers] of the profile points beyond the Hessian's."""


@dataclass(frozen=True)
class TuneResult:
    """What a fit found.

    Attributes:
        names: Fitted parameters (short names).
        theta0: Start log-values, shape (n,).
        theta: Fitted log-values, shape (n,).
        neg_loglik0: ``−log L`` at the start.
        neg_loglik: ``−log L`` at the optimum.
        std_theta: One-sigma std of each log-value from the curvature (nan where H is not PD), shape (n,).
        hessian: Hessian of ``−log L`` in θ at the optimum, shape (n, n).
        iterations: Optimiser iterations.
        evaluations: Objective evaluations (cached ones included).
        converged: Whether the optimiser reported success.
        message: The optimiser's message.
        profile: Per parameter: (offsets from the optimum in θ, ``−log L`` there).
        at_bound: ``upper`` or ``lower`` by name, for every parameter that ended on its search
            bound or within ``hessian_step`` of it (the likelihood may rise beyond it: the value
            is then no optimum).
    """

    names: tuple[str, ...]
    theta0: FloatArray
    theta: FloatArray
    neg_loglik0: float
    neg_loglik: float
    std_theta: FloatArray
    hessian: FloatArray
    iterations: int
    evaluations: int
    converged: bool
    message: str
    profile: dict[str, tuple[FloatArray, FloatArray]] = field(default_factory=dict)
    at_bound: dict[str, str] = field(default_factory=dict)

    def bound_of(self, name: str) -> str:
        """``upper`` or ``lower`` where the fit of ``name`` ended on its search bound, else ``""``."""
        return self.at_bound.get(name, "")

    @property
    def values(self) -> FloatArray:
        """Fitted values in the fields' units, shape (n,)."""
        return np.exp(self.theta)

    @property
    def factor(self) -> FloatArray:
        """One-sigma multiplicative uncertainty ``exp(std θ)`` of each value, shape (n,)."""
        return np.exp(self.std_theta)


PRECONDITION_RATIO = 10.0
"""Largest ratio between the preconditioner's scales: a start far from the optimum has
curvatures that say little about the optimum's, so they only reshape the search within a decade."""


def _preconditioner(objective: Objective, theta0: FloatArray, f0: float, step: float) -> FloatArray:
    """Scale of each log-parameter for the search, shape (n,).

    ``s_i = sqrt(∂²(−log L)/∂θ_i²)`` at the start (second differences of ``step``), divided by
    the largest and floored at ``1 / PRECONDITION_RATIO``; a direction whose curvature is not
    positive or whose points diverged gets the floor.  The optimiser then sees every parameter
    with about the same curvature (a diagonal Newton scaling), instead of one gradient scale
    that the steepest parameter sets.
    """
    n = len(theta0)
    e = np.eye(n) * step
    values = np.asarray(objective.evaluate_many([*(theta0 + e), *(theta0 - e)]))
    plus, minus = values[:n], values[n:]
    d = (plus - 2.0 * f0 + minus) / step**2
    ok = np.isfinite(d) & (d > 0) & (plus < DIVERGED_PENALTY) & (minus < DIVERGED_PENALTY)
    root = np.sqrt(np.where(ok, d, 0.0))
    top = float(root.max()) if _usable(f0) else 0.0
    if not top > 0:
        return np.ones(n)
    out: FloatArray = np.clip(root / top, 1.0 / PRECONDITION_RATIO, None)
    return out


def _usable(value: float) -> bool:
    """Whether an objective value is a likelihood (not the divergence penalty, not nan)."""
    return math.isfinite(value) and value < DIVERGED_PENALTY


def curvature(objective: Objective, theta: FloatArray, step: float) -> tuple[FloatArray, FloatArray]:
    """Numerical Hessian of the objective at ``theta`` and the std of each log-value.

    Diagonal: ``(f(θ+h e_i) − 2 f(θ) + f(θ−h e_i)) / h²``; off-diagonal from the
    points ``θ ± h(e_i + e_j)``: ``(f(++) − f(+i) − f(+j) + 2f − f(−i) − f(−j) + f(−−)) / 2h²``.

    Args:
        objective: The objective.
        theta: The optimum, shape (n,).
        step: ``h`` [nepers].

    Returns:
        The Hessian, shape (n, n), and ``sqrt(diag(H⁻¹))``, shape (n,) (nan when H is not PD).
    """
    n = len(theta)
    e = np.eye(n) * step
    points = [theta, *(theta + e[i] for i in range(n)), *(theta - e[i] for i in range(n))]
    for i in range(n):
        for j in range(i + 1, n):
            points += [theta + e[i] + e[j], theta - e[i] - e[j]]
    objective.evaluate_many(points)  # one batch (or one round on the pool); the rest are cache hits
    f0 = objective(theta)
    fp = np.array([objective(theta + e[i]) for i in range(n)])
    fm = np.array([objective(theta - e[i]) for i in range(n)])
    H = np.zeros((n, n))  # noqa: N806
    for i in range(n):
        H[i, i] = (fp[i] - 2.0 * f0 + fm[i]) / step**2
        for j in range(i + 1, n):
            fpp = objective(theta + e[i] + e[j])
            fmm = objective(theta - e[i] - e[j])
            H[i, j] = H[j, i] = (fpp - fp[i] - fp[j] + 2.0 * f0 - fm[i] - fm[j] + fmm) / (2.0 * step**2)
    std = np.full(n, np.nan)
    try:
        np.linalg.cholesky(H)
        std = np.sqrt(np.diag(np.linalg.inv(H)))
    except np.linalg.LinAlgError:
        diag = np.diag(H)
        std = np.where(diag > 0, 1.0 / np.sqrt(np.where(diag > 0, diag, 1.0)), np.nan)
    return H, std


def fit(
    objective: Objective,
    theta0: FloatArray,
    *,
    bounds_decades: float = 3.0,
    max_iterations: int = 60,
    fd_step: float = 1e-5,
    hessian_step: float = 0.1,
    profile: bool = True,
) -> TuneResult:
    """Maximise the likelihood over the log-parameters, starting from ``theta0``.

    Args:
        objective: ``θ ↦ −log L``.
        theta0: Start log-values, shape (n,).
        bounds_decades: Search within ×/÷ ``10**bounds_decades`` of the start.
        max_iterations: L-BFGS-B iteration limit.
        fd_step: Forward finite-difference step of the gradient [nepers].
        hessian_step: Step of the curvature's second differences [nepers].
        profile: Also evaluate the profile points (:data:`PROFILE_OFFSETS`) for the report.

    Returns:
        The result.
    """
    theta0 = np.asarray(theta0, dtype=np.float64)
    span = bounds_decades * math.log(10.0)
    bounds = [(t - span, t + span) for t in theta0]
    f0 = objective(theta0)

    upper = np.array([hi for _, hi in bounds])

    def gradient(theta: FloatArray) -> FloatArray:
        # the n points of the forward differences (and θ itself) are scored in one call; a
        # component whose forward point lies past the upper bound, or diverged (or left the
        # tuning's valid range), takes the backward difference instead
        steps = np.eye(len(theta)) * fd_step
        values = objective.evaluate_many([theta, *(theta + steps)])
        f_theta, forward = values[0], np.asarray(values[1:])
        g: FloatArray = (forward - f_theta) / fd_step
        back = [i for i in range(len(theta)) if theta[i] + fd_step > upper[i] or not _usable(forward[i])]
        if back and _usable(f_theta):
            backward = objective.evaluate_many([theta - steps[i] for i in back])
            for i, value in zip(back, backward, strict=True):
                g[i] = (f_theta - value) / fd_step
        return g

    # Scale −log L so that its gradient at the start is of order one: L-BFGS-B's first step is
    # 1/|g| long, and a raw gradient of 1e5 nats/neper would send it straight to the bounds
    # (components still scored against a penalty on both sides do not set the scale).
    g0 = gradient(theta0)
    g0 = np.where(np.abs(g0) * fd_step < 0.5 * DIVERGED_PENALTY, g0, np.nan)

    # L-BFGS-B runs on y = s ⊙ (θ − θ₀), s from the curvature at the start (_preconditioner)
    s = _preconditioner(objective, theta0, f0, hessian_step)
    scale = max(float(np.max(np.abs(g0[np.isfinite(g0)] / s[np.isfinite(g0)]), initial=1.0)), 1.0)

    def scaled(y: FloatArray) -> float:
        return objective(theta0 + y / s) / scale

    def scaled_gradient(y: FloatArray) -> FloatArray:
        g: FloatArray = gradient(theta0 + y / s) / s / scale
        return g

    res = minimize(
        scaled,
        np.zeros_like(theta0),
        jac=scaled_gradient,
        method="L-BFGS-B",
        bounds=[(-span * s_i, span * s_i) for s_i in s],
        # stop when an iteration gains less than ~1e-3 nats, or the gradient is below 0.05 nats/neper
        options={"maxiter": max_iterations, "ftol": 1e-3 / max(abs(f0), 1.0), "gtol": 0.05 / scale},
    )
    theta = np.asarray(theta0 + res.x / s, dtype=np.float64)
    theta = np.clip(theta, [lo for lo, _ in bounds], upper)  # y / s may round past a bound
    f_opt = objective(theta)
    H, std = curvature(objective, theta, hessian_step)  # noqa: N806
    profiles: dict[str, tuple[FloatArray, FloatArray]] = {}
    offsets = sorted({0.0, hessian_step, -hessian_step, *(PROFILE_OFFSETS if profile else ())})
    for i, name in enumerate(objective.names):
        points = []
        for off in offsets:
            d = np.zeros_like(theta)
            d[i] = off
            points.append(theta + d)
        profiles[name] = (np.asarray(offsets), np.asarray(objective.evaluate_many(points)))
    return TuneResult(
        names=objective.names,
        theta0=theta0,
        theta=theta,
        neg_loglik0=f0,
        neg_loglik=f_opt,
        std_theta=std,
        hessian=H,
        iterations=int(res.nit),
        evaluations=len(objective.rows),
        converged=bool(res.success),
        message=str(res.message),
        profile=profiles,
        # within a curvature step of a bound: the optimum is not inside the search, and the
        # curvature's points cross the bound
        at_bound={
            name: "upper" if theta[i] >= hi - hessian_step else "lower"
            for i, (name, (lo, hi)) in enumerate(zip(objective.names, bounds, strict=True))
            if theta[i] >= hi - hessian_step or theta[i] <= lo + hessian_step
        },
    )
