"""Clock offset of the pose sensor relative to the IMU, by the innovation likelihood.

A pose sensor whose clock runs ``τ`` late stamps a measurement taken at IMU time
``t`` as ``t − τ``… or, as ``--pose-time-offset`` puts it, the corrected stamp is
``t_ns + offset``.  For each candidate offset the log is replayed with the pose
stamps shifted by it and the Gaussian log-likelihood of the innovations
(:func:`~estwork.eval.likelihood.innovation_loglik`) is taken; the offset is its
maximiser.  The search is a coarse grid over ``[min_s, max_s]`` followed by a bounded
scalar search (``scipy.optimize.minimize_scalar``, method ``bounded``) within one grid
step either side of the best grid point.  The uncertainty is the curvature of the
log-likelihood at the optimum (the observed Fisher information of the one
parameter):  ``σ_τ = 1 / sqrt(d²(−log L)/dτ²)``, the second derivative that of the
least-squares parabola through the evaluations inside the likelihood-ratio interval below
(:data:`FIT_POINTS` of them spread over it), or, where that interval does not close, a
central difference of step ``curvature_step_s``.  Beside it, the 95 % likelihood-ratio
interval ``{τ : log L(τ) ≥ log L_max − χ²₁(0.95)/2}`` (Wilks; the half-width 1.92 nats
from ``scipy.stats.chi2``) is read off the evaluated curve, interpolated linearly between
evaluations: when it reaches an end of the search range the log does not determine the
offset there (too little motion, or the offset lies outside), and the curvature's σ would
claim a precision the data do not hold; :attr:`OffsetResult.identified` is then False.

Each candidate replays the measurements in stamp order (their arrival set to their
shifted stamp): the likelihood of an offset is that of the exact, stamp-ordered
filter, which every exact delay strategy reproduces, so arrival times and the
strategy do not enter the search, and no re-running is needed.  Only a window of the
log is replayed (the one with the most motion in the pose stream: a stationary sensor
carries no information on its clock), preceded by a warm-up whose innovations are not
counted; every candidate replays the same measurements (the slice shrunk by the largest
|offset| at both ends) and counts the same ones (the window so shrunk), so the likelihoods
compare and the curve has no step where a shifted stamp crosses an end of the slice.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.optimize import minimize_scalar
from scipy.stats import chi2

from estwork.errors import DataError
from estwork.eval.likelihood import innovation_loglik
from estwork.filters.tuning import Tuning
from estwork.io.log import Log
from estwork.replay.engine import DivergenceError, replay

__all__ = [
    "MIN_SCORED",
    "OffsetResult",
    "OffsetSearch",
    "estimate_pose_time_offset",
    "lr_interval",
    "motion_window",
    "shift_pose_stamps",
]

_NS = 1_000_000_000


@dataclass(frozen=True, slots=True)
class OffsetSearch:
    """How the offset is searched.

    Attributes:
        min_s: Smallest candidate offset [s].
        max_s: Largest candidate offset [s].
        step_s: Coarse grid step [s].
        window_s: Length of the log slice whose innovations are scored [s].
        warmup_s: Replayed before the window, not scored [s].
        xatol_s: Absolute tolerance of the scalar refinement [s].
        curvature_step_s: Step of the central difference for the curvature [s].
        filter: Registered filter name replayed for the likelihood.
        init: ``truth``, ``data`` or None (as in :func:`estwork.replay.replay`).
    """

    min_s: float = -0.3
    max_s: float = 0.3
    step_s: float = 0.05
    window_s: float = 20.0
    warmup_s: float = 3.0
    xatol_s: float = 2e-4
    curvature_step_s: float = 2e-3
    filter: str = "eskf"
    init: str | None = None

    def __post_init__(self) -> None:
        if not self.max_s > self.min_s:
            msg = f"offset search range is empty: [{self.min_s}, {self.max_s}] s"
            raise DataError(msg)
        if not (self.step_s > 0 and self.window_s > 0 and self.warmup_s >= 0):
            msg = "offset search: step_s and window_s must be positive, warmup_s not negative"
            raise DataError(msg)
        if not (self.xatol_s > 0 and self.curvature_step_s > 0):
            msg = "offset search: xatol_s and curvature_step_s must be positive"
            raise DataError(msg)


MIN_SCORED = 20
"""Fewest scored pose measurements an offset is taken from (fewer: not identified)."""


@dataclass(frozen=True, slots=True)
class OffsetResult:
    """The estimated offset and the likelihood evaluations behind it.

    Attributes:
        offset_s: The maximum-likelihood offset, the value for ``--pose-time-offset`` [s].
        std_s: Its standard deviation from the curvature [s] (inf when the curvature is not negative).
        loglik: log L at ``offset_s`` [nats].
        curvature: d²(log L)/dτ² at the optimum [nats/s²].
        offsets_s: Every offset evaluated, sorted [s], shape (K,).
        logliks: log L at each of them [nats], shape (K,).
        window_ns: Scored window ``(start, stop)`` of IMU time [ns].
        measurements: Measurements scored per candidate.
        interval_s: The 95 % likelihood-ratio interval ``(low, high)`` [s]; an end is None
            where the interval reaches that end of the search range.
    """

    offset_s: float
    std_s: float
    loglik: float
    curvature: float
    offsets_s: tuple[float, ...]
    logliks: tuple[float, ...]
    window_ns: tuple[int, int]
    measurements: int
    interval_s: tuple[float | None, float | None] = (None, None)

    @property
    def identified(self) -> bool:
        """Whether the data fix the offset: the 95 % interval closes inside the search range, on
        at least :data:`MIN_SCORED` measurements."""
        closed = self.interval_s[0] is not None and self.interval_s[1] is not None
        return closed and self.measurements >= MIN_SCORED

    def as_dict(self) -> dict[str, object]:
        """The JSON form (``calibration.json``)."""
        return {
            "pose_time_offset_s": self.offset_s,
            "pose_time_offset_std_s": self.std_s if self.identified and math.isfinite(self.std_s) else None,
            "pose_time_offset_interval95_s": list(self.interval_s),
            "identified": self.identified,
            "loglik": self.loglik,
            "loglik_curvature_per_s2": self.curvature,
            "window_t_ns": list(self.window_ns),
            "measurements_scored": self.measurements,
            "curve": {"offset_s": list(self.offsets_s), "loglik": list(self.logliks)},
        }


def shift_pose_stamps(log: Log, offset_s: float) -> Log:
    """The log with ``offset_s`` added to every pose stamp (what ``--pose-time-offset`` does at load).

    Args:
        log: A validated log.
        offset_s: Added to every pose stamp [s]; arrivals (``t_recv_ns``) are unchanged.

    Returns:
        A new log; ``meta.pose_time_offset_s`` grows by ``offset_s``.
    """
    if not offset_s or not len(log.pose):
        return log
    offset_ns = round(offset_s * _NS)
    pose = log.pose.set_axis(pd.Index(log.pose.index.to_numpy() + offset_ns, name="t_ns"), axis=0)
    meta = dataclasses.replace(log.meta, pose_time_offset_s=log.meta.pose_time_offset_s + offset_s)
    return dataclasses.replace(log, pose=pose, meta=meta)


def motion_window(log: Log, window_s: float, *, earliest_ns: int | None = None) -> tuple[int, int]:
    """The IMU-time window of ``window_s`` where the pose stream moves most.

    Motion is the mean norm of the pose acceleration (second differences of the
    positions over about 0.25 s); a clock offset shows only where the velocity changes.

    Args:
        log: The log (pose positions).
        window_s: Window length [s].
        earliest_ns: The window starts no earlier than this stamp [ns].

    Returns:
        ``(start_ns, stop_ns)``; the whole pose span when it is shorter than ``window_s``.

    Raises:
        DataError: The log holds no pose or no IMU samples.
    """
    if not len(log.pose) or not len(log.imu):
        what = "pose" if len(log.imu) else "IMU"
        msg = (
            f"{log.meta.source}: the log holds no {what} samples to calibrate the clock offset on; "
            "choose the streams with --pose-topic / --imu-topic (`estwork info` lists them)"
        )
        raise DataError(msg)
    t = log.pose.index.to_numpy().astype(np.int64)
    lo = int(t[0]) if earliest_ns is None else max(int(t[0]), earliest_ns)
    hi = int(min(t[-1], log.imu.index[-1]))
    if hi <= lo and earliest_ns is not None and t[-1] >= log.imu.index[0] and t[0] <= log.imu.index[-1]:
        msg = (
            f"{log.meta.source}: the log ({(hi - int(t[0])) / _NS:.2f} s of poses over the IMU) ends before "
            f"the warm-up does ({(earliest_ns - int(t[0])) / _NS:.2f} s): a clock offset needs a log of "
            "several seconds of motion after it; give a longer log"
        )
        raise DataError(msg)
    if hi <= lo or t[-1] < log.imu.index[0]:
        msg = (
            f"{log.meta.source}: the pose stamps ({t[0] / _NS:.3f} to {t[-1] / _NS:.3f} s, with the "
            f"given offset) do not overlap the IMU's ({log.imu.index[0] / _NS:.3f} to "
            f"{log.imu.index[-1] / _NS:.3f} s); check --pose-time-offset"
        )
        raise DataError(msg)
    width = round(window_s * _NS)
    if hi - lo <= width:
        return lo, hi
    p = log.pose[["px", "py", "pz"]].to_numpy()
    dt_s = float(np.median(np.diff(t))) / _NS
    lag = max(1, round(0.25 / dt_s)) if dt_s > 0 else 1
    if len(p) <= 2 * lag:
        return lo, lo + width
    acc = np.linalg.norm(p[2 * lag :] - 2.0 * p[lag:-lag] + p[: -2 * lag], axis=1)
    t_acc = t[lag:-lag]
    starts = np.linspace(lo, hi - width, 50).astype(np.int64)
    cum = np.concatenate([[0.0], np.cumsum(acc)])
    a = np.searchsorted(t_acc, starts)
    b = np.searchsorted(t_acc, starts + width)
    score = (cum[b] - cum[a]) / np.maximum(b - a, 1)
    start = int(starts[int(np.argmax(score))])
    return start, start + width


LR_HALF_WIDTH_NATS = 0.5 * float(chi2.ppf(0.95, df=1))
"""Drop of log L from its maximum at the ends of the 95 % likelihood-ratio interval [nats] (1.92)."""


def lr_interval(
    offsets_s: np.ndarray,
    logliks: np.ndarray,
    best_s: float,
    drop_nats: float = LR_HALF_WIDTH_NATS,
    *,
    score: Callable[[float], float] | None = None,
    tol_s: float = 0.0,
) -> tuple[float | None, float | None]:
    """The likelihood-ratio interval around ``best_s`` read off an evaluated curve.

    Going outward from ``best_s``, each end lies between the last evaluation at or above the
    level ``max log L − drop_nats`` and the first one below it (a non-finite log L counts as
    below).  With ``score`` that bracket is bisected by evaluating log L until it is at most
    ``tol_s`` wide, so a curve sharper than the evaluations' spacing is not cut short by
    the straight line between two of them; the end is then interpolated linearly inside the
    final bracket.

    Args:
        offsets_s: Evaluated offsets, sorted [s], shape (K,).
        logliks: log L at each [nats], shape (K,).
        best_s: The maximiser (one of ``offsets_s``) [s].
        drop_nats: How far below the maximum the interval ends [nats].
        score: log L of any offset [s] → [nats], to refine each end; None: interpolate only.
        tol_s: Width the bisection stops at [s].

    Returns:
        ``(low, high)`` [s], None for an end the curve never falls below the level before
        its last evaluation (the interval reaches that end of the search).
    """
    finite = logliks[np.isfinite(logliks)]
    if not len(finite):
        return None, None
    i = int(np.argmin(np.abs(offsets_s - best_s)))
    level = float(finite.max()) - drop_nats

    def below(value: float) -> bool:
        return not value >= level  # NaN and −inf are below

    def end(inside: float, l_in: float, outside: float, l_out: float) -> float:
        if score is not None:
            while abs(outside - inside) > tol_s:
                mid = 0.5 * (inside + outside)
                value = score(mid)
                if below(value):
                    outside, l_out = mid, value
                else:
                    inside, l_in = mid, value
        if not math.isfinite(l_out):
            return inside
        return inside + (l_in - level) / (l_in - l_out) * (outside - inside)

    def crossing(step: int) -> float | None:
        j = i
        while 0 <= j + step < len(offsets_s):
            k = j + step
            if below(float(logliks[k])):
                return end(float(offsets_s[j]), float(logliks[j]), float(offsets_s[k]), float(logliks[k]))
            j = k
        return None

    return crossing(-1), crossing(+1)


FIT_POINTS = 7
"""Evaluations spread over the 95 % likelihood-ratio interval for the curvature's parabola."""


def _fitted_curvature(cache: dict[int, float], tau: float, low: float, high: float, fallback: float) -> float:
    """d²(log L)/dτ² of the least-squares parabola through the evaluations in ``[low, high]`` [nats/s²].

    Over the interval (about ±2σ) rather than from three points 2 ms apart: a likelihood curve
    that is rough on the scale of the IMU period (each shifted stamp falls between other samples)
    gives a local second difference that says more about the roughness than about the width.
    ``fallback`` when fewer than five evaluations lie there or the parabola opens upward.
    """
    points = [(k / _NS - tau, v) for k, v in cache.items() if low <= k / _NS <= high and math.isfinite(v)]
    if len(points) < 5:
        return fallback
    dt, values = np.array(points).T
    c2 = float(np.polyfit(dt, values, 2)[0])
    return 2.0 * c2 if c2 < 0 else fallback


class _Scorer:
    """log L of one offset on the prepared slice (cached per offset)."""

    def __init__(self, log: Log, tuning: Tuning, search: OffsetSearch) -> None:
        earliest = None
        if search.init == "truth" and log.truth is not None and len(log.truth):
            earliest = int(log.truth.index[0]) + round(search.warmup_s * _NS)
        margin = round(max(abs(search.min_s), abs(search.max_s)) * _NS) + 1
        start, stop = motion_window(log, search.window_s, earliest_ns=earliest)
        self.window_ns = (start, stop)
        first = start - round(search.warmup_s * _NS)
        imu = log.imu[(log.imu.index >= first) & (log.imu.index <= stop)]
        t_pose = log.pose.index.to_numpy()
        # scored: unshifted stamps in the window shrunk by the largest |offset|; replayed: those whose
        # shifted stamp stays inside the slice for every candidate, so that no candidate loses or gains
        # an update of the warm-up (one stamped before the slice's first IMU sample would be left out,
        # and log L would jump wherever a stamp crosses it)
        lo_ns = int(imu.index[0]) if len(imu) else first  # the slice's first and last IMU samples
        hi_ns = int(imu.index[-1]) if len(imu) else stop
        scored = (t_pose >= start + margin) & (t_pose <= hi_ns - margin)
        used = (t_pose >= lo_ns + margin) & (t_pose <= hi_ns - margin)
        if not scored.any() or len(imu) < 2:
            span_s = (stop - start) / _NS
            msg = (
                f"{log.meta.source}: the calibration window holds no pose measurements to score (its "
                f"{span_s:.3g} s less the largest |offset| {margin / _NS:.3g} s at both ends); narrow "
                "--offset-min/--offset-max or give a longer --calib-window and log"
            )
            raise DataError(msg)
        self.pose = log.pose[used]
        self.scored_t_ns = t_pose[scored]
        self.measurements = int(scored.sum())
        self.log = dataclasses.replace(log, imu=imu, pose=self.pose)
        self.tuning, self.search = tuning, search
        self.cache: dict[int, float] = {}

    def __call__(self, offset_s: float) -> float:
        key = round(offset_s * _NS)
        if key in self.cache:
            return self.cache[key]
        t = self.pose.index.to_numpy() + key
        pose = self.pose.set_axis(pd.Index(t, name="t_ns"), axis=0).assign(t_recv_ns=t)
        try:
            est = replay(
                dataclasses.replace(self.log, pose=pose),
                self.search.filter,
                "reprocess",
                self.tuning,
                init=self.search.init,
            )
        except DivergenceError:  # this offset throws the filter off: as unlikely as can be
            self.cache[key] = -math.inf
            return -math.inf
        inn = est.innovations
        counted = np.isin(inn.index.to_numpy() - key, self.scored_t_ns)
        value = innovation_loglik(inn[counted])
        self.cache[key] = value
        return value


def estimate_pose_time_offset(
    log: Log,
    tuning: Tuning,
    search: OffsetSearch | None = None,
    *,
    progress: Callable[[float, float], None] | None = None,
) -> OffsetResult:
    """Maximum-likelihood clock offset of the pose sensor (see the module docstring).

    Args:
        log: The log, loaded without a pose time offset (or with the one to refine).
        tuning: Tuning of the filter (lever arm, noise); the same a replay would use.
        search: Grid, window and filter of the search.
        progress: Called with ``(offset_s, loglik)`` after every new evaluation.

    Returns:
        The offset to give ``--pose-time-offset`` (added to the stamps of ``log``), its
        standard deviation and the likelihood curve.

    Raises:
        DataError: The log is too short or holds no measurements in the window.
    """
    s = search or OffsetSearch()
    score = _Scorer(log, tuning, s)

    def evaluate(tau: float) -> float:
        fresh = round(tau * _NS) not in score.cache
        value = score(tau)
        if fresh and progress is not None:
            progress(tau, value)
        return value

    n = math.floor((s.max_s - s.min_s) / s.step_s + 1e-9) + 1
    # a step wider than the range gives the range's two ends, never a candidate outside it
    grid = np.array([s.min_s, s.max_s]) if n < 2 else np.linspace(s.min_s, s.min_s + (n - 1) * s.step_s, n)
    n = len(grid)
    values = np.array([evaluate(float(tau)) for tau in grid])
    best = int(np.argmax(values))
    lo = float(grid[max(best - 1, 0)])
    hi = float(grid[min(best + 1, n - 1)])
    res = minimize_scalar(
        lambda tau: -evaluate(float(tau)), bounds=(lo, hi), method="bounded", options={"xatol": s.xatol_s}
    )
    tau = float(res.x)
    if values[best] > -float(res.fun):  # the refinement never does worse than the grid
        tau = float(grid[best])
    h = s.curvature_step_s
    # the second difference on three offsets inside the search range (moved in from an end)
    c = min(max(tau, s.min_s + h), s.max_s - h) if s.max_s - s.min_s >= 2 * h else tau
    l0, lp, lm = evaluate(c), evaluate(c + h), evaluate(c - h)
    curvature = (lp - 2.0 * l0 + lm) / (h * h)
    best_k = max(score.cache, key=lambda k: score.cache[k])
    if score.cache[best_k] > score(tau):  # an evaluation beside the refinement did better
        tau = best_k / _NS
    l0 = score(tau)
    offsets = sorted(score.cache)
    offsets_s = np.array([k / _NS for k in offsets])
    interval = lr_interval(
        offsets_s, np.array([score.cache[k] for k in offsets]), tau, score=evaluate, tol_s=s.xatol_s
    )
    low, high = interval
    if low is not None and high is not None and high - low > 2.0 * h:
        for t in np.linspace(low, high, FIT_POINTS):
            evaluate(float(t))
        curvature = _fitted_curvature(score.cache, tau, low, high, curvature)
    std = 1.0 / math.sqrt(-curvature) if curvature < 0 else math.inf
    offsets = sorted(score.cache)  # with the evaluations that refined the interval
    return OffsetResult(
        offset_s=tau,
        std_s=std,
        loglik=l0,
        curvature=curvature,
        offsets_s=tuple(k / _NS for k in offsets),
        logliks=tuple(score.cache[k] for k in offsets),
        window_ns=score.window_ns,
        measurements=score.measurements,
        interval_s=interval,
    )
