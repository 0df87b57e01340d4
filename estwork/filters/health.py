"""Filter health checks: when an estimate can no longer mean anything, stop and say so.

In the spirit of PX4 EKF2's checks (innovation test ratios, covariance limits and state
limits, ``EKF2_*`` parameters), a :class:`HealthMonitor` looks at every online estimate
of a replay and at every innovation, and raises :class:`~estwork.errors.FilterDivergedError`
naming the filter and the stamp (the replay adds the step) at the first of these:

State and covariance (every step, cheap; the ranges only for registered filters, whose
blocks mean the multirotor state):

- any entry of the state ``x`` or of the covariance ``P`` is not finite;
- a variance (diagonal of ``P``) is negative beyond rounding
  (``< -1e-12 · max(1, max|diag P|)``);
- ``|p_wb| > max_position_m`` (1e7 m), ``|v_wb| > max_velocity_mps`` (1e4 m/s),
  ``|b_a| > max_accel_bias_mps2`` (10 m/s², about 1 g; PX4 limits the accelerometer bias
  to 0.4 m/s²), ``|b_g| > max_gyro_bias_radps`` (2 rad/s), ``|p_bs| > max_lever_arm_m``
  (100 m), for the blocks the filter has;
- a position or velocity variance above ``max_position_var_m2`` (1e14 m², σ = 1e7 m) or
  ``max_velocity_var_m2ps2`` (1e8 m²/s², σ = 1e4 m/s).

The position and velocity limits are far beyond any multirotor (PX4 would say 1e5 m and
500 m/s) on purpose: they catch the exponential blow-up of a diverging filter (1e16 m within
seconds) and leave alone the finite drift of a filter that dead-reckons for minutes because
every measurement was gated or too late (3 minutes of a 0.1 rad attitude error reach 160 km
and 2 km/s); that case is reported by the replay's "no measurement was ever applied" warning
and its counts instead.

A batch replay runs these checks on blocks of recorded steps (:meth:`HealthMonitor.check_block`):
a vectorised screen of the block, then the per-step check on every step the screen flags, in
order, so the first failing step is named exactly as a per-step check names it.

Positive definiteness (every ``cholesky_every_steps`` = 100 steps): a Cholesky
factorisation of ``P + ε I`` with ``ε = 1e-9 · max(max diag P, 1e-300)``; failing it means
``P`` has an eigenvalue clearly below zero.

Innovations (every update): the test ratio of PX4, ``NIS / (gate² · dim)`` with a
``gate_sigma`` = 10 σ gate, is above 1 for ``max_failed_innovations`` = 50 applied updates in a
row (an update the chi-square gate rejected breaks the run: the gate is doing its job):
the filter no longer predicts its measurements at all (a tuned filter that merely
rejects outliers never comes near this).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from estwork.errors import FilterDivergedError
from estwork.filters.base import Estimate, Filter, Innovation
from estwork.filters.layout import ACCEL_BIAS, GYRO_BIAS, LEVER_ARM, POSITION, VELOCITY
from estwork.typing import FloatArray

__all__ = ["HealthLimits", "HealthMonitor"]


@dataclass(frozen=True, slots=True)
class HealthLimits:
    """Where an estimate stops being plausible (see the module docstring for each check).

    Attributes:
        max_position_m: Largest ``|p_wb|`` [m].
        max_velocity_mps: Largest ``|v_wb|`` [m/s].
        max_accel_bias_mps2: Largest ``|b_a|`` [m/s²].
        max_gyro_bias_radps: Largest ``|b_g|`` [rad/s].
        max_lever_arm_m: Largest ``|p_bs|`` [m].
        max_position_var_m2: Largest position variance [m²].
        max_velocity_var_m2ps2: Largest velocity variance [m²/s²].
        cholesky_every_steps: Steps between two Cholesky checks of ``P``.
        gate_sigma: Gate of the innovation test ratio [σ].
        max_failed_innovations: Consecutive updates with a test ratio above 1 that mean divergence.
    """

    max_position_m: float = 1e7
    max_velocity_mps: float = 1e4
    max_accel_bias_mps2: float = 10.0
    max_gyro_bias_radps: float = 2.0
    max_lever_arm_m: float = 100.0
    max_position_var_m2: float = 1e14
    max_velocity_var_m2ps2: float = 1e8
    cholesky_every_steps: int = 100
    gate_sigma: float = 10.0
    max_failed_innovations: int = 50


class HealthMonitor:
    """Checks one filter's estimates and innovations against :class:`HealthLimits`.

    Args:
        filt: The filter watched (its ``name``, ``blocks`` and ``cov_blocks`` are read).
        limits: The limits.
        ranges: Apply the state and variance ranges; by default only to registered filters
            (the built-in multirotor models): a user's adapter filter may use other units, and
            gets the finiteness, variance-sign, Cholesky and innovation checks only.
    """

    def __init__(
        self, filt: Filter, limits: HealthLimits | None = None, *, ranges: bool | None = None
    ) -> None:
        from estwork.filters.registry import names

        self.name = filt.name
        self.limits = limits or HealthLimits()
        use_ranges = filt.name in names() if ranges is None else ranges
        blocks = filt.blocks if use_ranges else {}
        cov = filt.cov_blocks if use_ranges else {}
        lim = self.limits
        self._magnitudes = [
            (block, blocks[block], bound, unit)
            for block, bound, unit in (
                (POSITION, lim.max_position_m, "m"),
                (VELOCITY, lim.max_velocity_mps, "m/s"),
                (ACCEL_BIAS, lim.max_accel_bias_mps2, "m/s²"),
                (GYRO_BIAS, lim.max_gyro_bias_radps, "rad/s"),
                (LEVER_ARM, lim.max_lever_arm_m, "m"),
            )
            if block in blocks
        ]
        self._variances = [
            (block, cov[block], bound, unit)
            for block, bound, unit in (
                (POSITION, lim.max_position_var_m2, "m²"),
                (VELOCITY, lim.max_velocity_var_m2ps2, "m²/s²"),
            )
            if block in cov
        ]
        self._failed = 0

    def _fail(self, what: str, step: int, t_ns: int) -> FilterDivergedError:
        # the replay loop appends "(step k of n)" and what was kept
        del step
        msg = f"filter {self.name!r} diverged: {what} at t_ns {t_ns}"
        return FilterDivergedError(msg)

    def check_estimate(self, est: Estimate, step: int) -> None:
        """Check an online estimate.

        Args:
            est: The estimate after IMU step ``step``.
            step: Index of the IMU sample.

        Raises:
            FilterDivergedError: A check failed; the message names filter, step, stamp and check.
        """
        x, P, t_ns = est.x, est.P, est.t_ns
        # a finite sum means finite entries (a NaN or an inf makes it NaN or inf); only an
        # overflowing sum of finite entries needs the entry-wise look
        if not math.isfinite(x.sum()) and not np.isfinite(x).all():
            what = "the state is not finite"
            raise self._fail(what, step, t_ns)
        if not math.isfinite(P.sum()) and not np.isfinite(P).all():
            what = "the covariance is not finite"
            raise self._fail(what, step, t_ns)
        d = P.diagonal()
        dl: list[float] = d.tolist()
        if dl:
            d_min = min(dl)
            if d_min < 0 and d_min < -1e-12 * max(1.0, float(np.abs(d).max())):
                i = int(np.argmin(d))
                what = f"variance {i} is negative ({d[i]:.3g})"
                raise self._fail(what, step, t_ns)
        xl: list[float] = x.tolist()
        for block, rows, bound, unit in self._magnitudes:
            ss = sum(c * c for c in xl[rows])
            if ss > bound * bound * (1.0 - 1e-9):  # near the bound: v·v as numpy sums it decides
                v = x[rows]
                if v @ v > bound * bound:
                    what = f"|{block}| = {float(np.sqrt(v @ v)):.3g} {unit} exceeds {bound:g} {unit}"
                    raise self._fail(what, step, t_ns)
        for block, rows, bound, unit in self._variances:
            top = max(dl[rows])
            if top > bound:
                what = f"{block} variance {top:.3g} {unit} exceeds {bound:g} {unit}"
                raise self._fail(what, step, t_ns)
        every = self.limits.cholesky_every_steps
        if every > 0 and step % every == 0 and d.size:
            eps = 1e-9 * max(float(d.max()), 1e-300)
            try:
                np.linalg.cholesky((P + P.T) / 2 + eps * np.eye(len(d)))
            except np.linalg.LinAlgError:
                what = "the covariance is not positive definite"
                raise self._fail(what, step, t_ns) from None

    def check_block(self, steps: Sequence[int], t_ns: Sequence[int], x: FloatArray, P: FloatArray) -> None:
        """Check a block of recorded online estimates at once, as :meth:`check_estimate` per step would.

        A vectorised screen flags every step that may fail (it errs on the side of flagging:
        bounds are compared with a relative margin of 1e-9, and an overflowing sum of finite
        entries is flagged as if it were not finite); the Cholesky steps of the block are
        factorised together and all flagged when any fails; :meth:`check_estimate` then runs
        on the flagged steps in order, so the error raised is the one a per-step check raises
        at the first failing step.

        Args:
            steps: Index of the IMU sample of each row, shape (B,).
            t_ns: Stamp of each row [ns], shape (B,).
            x: States, shape (B, n).
            P: Covariances, shape (B, m, m).

        Raises:
            FilterDivergedError: The first failing step's check failed.
        """
        b = len(steps)
        if b == 0:
            return
        n, m = x.shape[1], P.shape[1]
        # a finite sum means finite entries (a NaN or an inf makes it NaN or inf)
        flag = ~np.isfinite(x @ np.ones(n) + P.reshape(b, m * m) @ np.ones(m * m))
        if m:  # reductions along the block, one row of dT per covariance row
            dT = np.diagonal(P, axis1=1, axis2=2).T.copy()
            d_max, d_min = dT.max(axis=0), dT.min(axis=0)
            scale = np.maximum(1.0, np.maximum(d_max, -d_min))
            flag |= d_min < -1e-12 * scale * (1.0 - 1e-9)
            for _, rows, bound, _ in self._variances:
                flag |= dT[rows].max(axis=0) > bound * (1.0 - 1e-9)
            every = self.limits.cholesky_every_steps
            if every > 0:
                due = _due_rows(steps, every)
                due = due[~flag[due]]
                if len(due):
                    Pd = P[due]
                    eps = 1e-9 * np.maximum(d_max[due], 1e-300)  # as check_estimate's
                    try:
                        np.linalg.cholesky((Pd + Pd.transpose(0, 2, 1)) / 2 + eps[:, None, None] * np.eye(m))
                    except np.linalg.LinAlgError:
                        flag[due] = True
        if self._magnitudes:
            xT = x.T.copy()
            for _, rows, bound, _ in self._magnitudes:
                v = xT[rows]
                flag |= (v * v).sum(axis=0) > bound * bound * (1.0 - 1e-9)
        if not flag.any():
            return
        for r in np.flatnonzero(flag).tolist():
            self.check_estimate(Estimate(int(t_ns[r]), x[r], P[r]), int(steps[r]))

    def check_innovation(self, innovation: Innovation, step: int, t_ns: int) -> None:
        """Count updates whose test ratio exceeds 1; too many in a row is divergence.

        Args:
            innovation: The innovation of an update.
            step: Index of the last IMU step.
            t_ns: Stamp of the measurement.

        Raises:
            FilterDivergedError: ``max_failed_innovations`` test ratios above 1 in a row.
        """
        dim = max(len(innovation.nu), 1)
        nis = float(innovation.nis)
        ratio = nis / (self.limits.gate_sigma**2 * dim) if math.isfinite(nis) else math.inf
        # a gated (rejected) update means the gate works: only accepted failures in a row count
        self._failed = self._failed + 1 if innovation.accepted and ratio > 1.0 else 0
        if self._failed >= self.limits.max_failed_innovations:
            what = (
                f"{self._failed} innovations in a row outside the {self.limits.gate_sigma:g} σ gate "
                f"(last test ratio {ratio:.3g})"
            )
            raise self._fail(what, step, t_ns)


def _due_rows(steps: Sequence[int], every: int) -> NDArray[np.intp]:
    """Rows of ``steps`` (IMU step indices, shape (B,)) that are multiples of ``every``."""
    b = len(steps)
    first = steps[0]
    if steps[-1] - first == b - 1 and list(steps) == list(range(first, first + b)):  # the usual block
        return np.arange((-first) % every, b, every, dtype=np.intp)
    return np.flatnonzero(np.asarray(steps) % every == 0)
