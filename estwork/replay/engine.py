"""The replay loop (DESIGN §5): events in arrival order through a strategy and a filter."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from estwork.errors import CovarianceError, DataError, FilterError
from estwork.filters.base import Estimate, Filter, ImuSample, Innovation, Measurement
from estwork.filters.common import check_covariance
from estwork.filters.tuning import Tuning
from estwork.io.log import Log
from estwork.oosm.gate import Gate
from estwork.oosm.strategies import make_strategy
from estwork.replay.init import initial_covariance, initial_state, truth_at

__all__ = ["DivergenceError", "Estimates", "replay"]


@dataclass(frozen=True, slots=True)
class Estimates:
    """What a replay produced.

    Attributes:
        states: Index IMU ``t_ns``; the filter's state columns, ``var_<name>`` of its
            covariance diagonal, and ``nees_pv`` (position+velocity NEES against truth, NaN
            without truth).  These are online estimates: what a controller had then.
        innovations: Index measurement ``t_ns``; ``t_recv_ns``, ``lag_ns``, ``dim``,
            ``nu_0 … nu_5``, ``nis``, ``accepted``.
        filtered: With ``reprocess``, the delay-compensated states: each IMU stamp with every
            measurement stamped up to it applied (what processing in stamp order gives);
            same columns as ``states`` without ``nees_pv``.  None for other strategies.
        stats: Counts and timing (``imu_steps``, ``updates_applied``, ``updates_gated``,
            ``updates_dropped``, ``updates_too_late``, ``gate_readmissions``,
            ``reprocessed_steps``, ``wall_s``, ``imu_steps_per_s``).
        filter_name: Filter that ran.
        strategy: Delay strategy that ran.
    """

    states: pd.DataFrame
    innovations: pd.DataFrame
    stats: dict[str, Any] = field(default_factory=dict)
    filter_name: str = ""
    strategy: str = ""
    filtered: pd.DataFrame | None = None


class DivergenceError(CovarianceError):
    """The filter diverged; ``estimates`` holds everything up to the step before."""

    def __init__(self, message: str, estimates: Estimates) -> None:
        super().__init__(message)
        self.estimates = estimates


def _measurements(log: Log) -> list[Measurement]:
    pose = log.pose
    t = pose.index.to_numpy()
    recv = pose["t_recv_ns"].to_numpy()
    p = pose[["px", "py", "pz"]].to_numpy()
    q = pose[["qx", "qy", "qz", "qw"]].to_numpy() if log.pose_has_orientation else None
    var_cols = [c for c in ("var_px", "var_py", "var_pz", "var_rx", "var_ry", "var_rz") if c in pose.columns]
    var = pose[var_cols].to_numpy() if var_cols else None
    return [
        Measurement(
            int(t[i]), int(recv[i]), p[i], None if q is None else q[i], None if var is None else var[i]
        )
        for i in range(len(t))
    ]


def _pv_indices(filt: Filter) -> tuple[list[int], list[int]] | None:
    want = ["px", "py", "pz", "vx", "vy", "vz"]
    if not (set(want) <= set(filt.state_names) and set(want) <= set(filt.cov_names)):
        return None
    return [filt.state_names.index(n) for n in want], [filt.cov_names.index(n) for n in want]


def replay(
    log: Log,
    filt: Filter,
    strategy: str,
    tuning: Tuning,
    *,
    init: str | None = None,
    strategy_options: dict[str, float] | None = None,
    tick: Callable[[int], None] | None = None,
) -> Estimates:
    """Replay a log through a filter and a delay strategy.

    Events are sorted by arrival (``t_recv_ns``), IMU before measurement on ties.
    The filter starts at the first IMU stamp; each later IMU sample predicts to its
    stamp and records the online estimate; each measurement goes through the strategy.

    Args:
        log: Validated log with IMU samples (and pose measurements).
        filt: A fresh filter.
        strategy: ``naive``, ``drop`` or ``reprocess``.
        tuning: Tuning (initial state/covariance, gate).
        init: ``truth``, ``data`` or None (the tuning's x0, else data).
        strategy_options: Keyword options of the strategy (``horizon_s``, ``tolerance_s``).
        tick: Progress callback (events done).

    Returns:
        The estimates.

    Raises:
        FilterError: The filter needs an IMU orientation the log lacks, or bad init.
        DivergenceError: Non-finite or non-PD covariance; carries the estimates so far.
    """
    if len(log.imu) < 2:
        msg = f"{log.meta.source}: a replay needs IMU samples; the log has {len(log.imu)}"
        raise DataError(msg)
    if filt.needs_orientation and not log.has_orientation:
        msg = (
            f"filter {filt.name!r} takes the attitude from the IMU's orientation output, and the IMU of "
            f"{log.meta.source} reports none; use eskf or ukf-eskf, which integrate the gyro"
        )
        raise FilterError(msg)
    imu = log.imu
    t_imu = imu.index.to_numpy()
    recv_imu = imu["t_recv_ns"].to_numpy()
    w = imu[["wx", "wy", "wz"]].to_numpy()
    f = imu[["ax", "ay", "az"]].to_numpy()
    q = imu[["qx", "qy", "qz", "qw"]].to_numpy() if log.has_orientation else None
    meas = _measurements(log)
    first = 0
    if init == "truth" and log.truth is not None and len(log.truth) and log.truth.index[0] > t_imu[0]:
        first = int(np.searchsorted(t_imu, log.truth.index[0]))  # start where the truth starts
        if first >= len(t_imu) - 1:
            msg = f"{log.meta.source}: the truth starts after the last IMU sample; use --init data"
            raise DataError(msg)
    t0 = int(t_imu[first])
    x0 = initial_state(filt, log, tuning, init, t0)
    P0 = initial_covariance(filt, tuning)
    filt.initialize(x0, P0, t0)
    filt.predict(ImuSample(t0, w[first], f[first], None if q is None else q[first]))  # inputs at t0, no step
    gate = Gate(tuning.gate)
    strat = make_strategy(strategy, filt, gate, **(strategy_options or {}))

    # events in arrival order; IMU (kind 0) before measurements (kind 1) on ties
    n_imu, n_meas = len(t_imu), len(meas)
    recv = np.concatenate([recv_imu, np.array([z.t_recv_ns for z in meas], dtype=np.int64)])
    kind = np.concatenate([np.zeros(n_imu, np.int64), np.ones(n_meas, np.int64)])
    stamp = np.concatenate([t_imu, np.array([z.t_ns for z in meas], dtype=np.int64)])
    idx = np.concatenate([np.arange(n_imu), np.arange(n_meas)])
    order = np.lexsort((stamp, kind, recv))

    n_x, n_p = len(filt.state_names), len(filt.cov_names)
    X = np.full((n_imu, n_x), np.nan)
    V = np.full((n_imu, n_p), np.nan)
    nees = np.full(n_imu, np.nan)
    pv = _pv_indices(filt)
    truth_p = truth_v = None
    has_truth = np.zeros(n_imu, dtype=bool)
    if log.truth is not None and len(log.truth) and pv is not None:
        tr = truth_at(log.truth, t_imu)
        has_truth = tr["mask"]
        truth_p = np.full((n_imu, 3), np.nan)
        truth_v = np.full((n_imu, 3), np.nan)
        truth_p[has_truth], truth_v[has_truth] = tr["p"], tr["v"]
    rows: list[tuple[Measurement, Innovation]] = []
    done_imu = np.zeros(n_imu, dtype=bool)
    start = time.perf_counter()
    steps = 0

    def record(k: int, est: Estimate) -> None:
        X[k] = est.x
        V[k] = np.diag(est.P)
        if pv is not None and has_truth[k] and truth_p is not None and truth_v is not None:
            xi, pi = pv
            e = np.concatenate([est.x[xi[:3]] - truth_p[k], est.x[xi[3:]] - truth_v[k]])
            block = est.P[np.ix_(pi, pi)]
            try:
                nees[k] = float(e @ np.linalg.solve(block, e))
            except np.linalg.LinAlgError:
                nees[k] = np.inf

    final: list[Any] = []

    def result(finish: bool = False) -> Estimates:
        wall = time.perf_counter() - start
        final.extend(strat.finish() if finish else strat.finalized())
        est = _estimates(filt, strategy, t_imu, X, V, nees, done_imu, rows, strat, gate, steps, wall)
        if strategy != "reprocess":
            return est
        return Estimates(
            est.states, est.innovations, est.stats, est.filter_name, est.strategy, _filtered(filt, final)
        )

    record(first, filt.estimate())
    done_imu[first] = True
    try:
        for n, e in enumerate(order):
            i = int(idx[e])
            if kind[e] == 0:
                if i <= first:
                    continue
                sample = ImuSample(int(t_imu[i]), w[i], f[i], None if q is None else q[i])
                rows.extend(strat.on_imu(sample))
                steps += 1
                est = filt.estimate()
                if not np.all(np.isfinite(est.x)):
                    msg = f"filter {filt.name!r}: state is not finite at IMU step {i} (t_ns {int(t_imu[i])})"
                    raise CovarianceError(msg)
                check_covariance(est.P, filt.name, int(t_imu[i]))
                record(i, est)
                done_imu[i] = True
                if i % 512 == 0:
                    final.extend(strat.finalized())
            elif meas[i].t_ns < t0:
                strat.counts.too_late += 1  # stamped before the filter starts
            else:
                rows.extend(strat.on_measurement(meas[i]))
            if tick is not None and n % 1000 == 999:
                tick(1000)
    except CovarianceError as err:
        k = int(np.flatnonzero(done_imu)[-1]) if done_imu.any() else 0
        msg = f"{err} (step {k + 1} of {n_imu}); the estimates up to t_ns {int(t_imu[k])} are kept"
        raise DivergenceError(msg, result(finish=True)) from None
    except np.linalg.LinAlgError as err:
        k = int(np.flatnonzero(done_imu)[-1])
        msg = (
            f"filter {filt.name!r} failed at step {k + 1} (t_ns {int(t_imu[k])}): {err}; the estimates "
            "so far are kept"
        )
        raise DivergenceError(msg, result(finish=True)) from None
    return result(finish=True)


def _filtered(filt: Filter, final: list[Any]) -> pd.DataFrame:
    t = np.array([e.t_ns for e in final], dtype=np.int64)
    order = np.argsort(t, kind="stable")
    keep = np.concatenate([[True], np.diff(t[order]) > 0]) if len(t) else np.array([], bool)
    pick = order[keep]
    cols = {n: np.array([final[k].x[j] for k in pick]) for j, n in enumerate(filt.state_names)}
    cols |= {f"var_{n}": np.array([final[k].P[j, j] for k in pick]) for j, n in enumerate(filt.cov_names)}
    return pd.DataFrame(cols, index=pd.Index(t[pick], name="t_ns"))


def _estimates(
    filt: Filter,
    strategy: str,
    t_imu: np.ndarray,
    X: np.ndarray,
    V: np.ndarray,
    nees: np.ndarray,
    done: np.ndarray,
    rows: list[tuple[Measurement, Innovation]],
    strat: Any,
    gate: Gate,
    steps: int,
    wall_s: float,
) -> Estimates:
    index = pd.Index(t_imu[done], name="t_ns")
    cols = {n: X[done, j] for j, n in enumerate(filt.state_names)}
    cols |= {f"var_{n}": V[done, j] for j, n in enumerate(filt.cov_names)}
    cols["nees_pv"] = nees[done]
    states = pd.DataFrame(cols, index=index)
    inn: dict[str, list[Any]] = {
        "t_ns": [],
        "t_recv_ns": [],
        "lag_ns": [],
        "dim": [],
        "nis": [],
        "accepted": [],
    }
    nus = np.full((len(rows), 6), np.nan)
    for r, (z, innovation) in enumerate(rows):
        inn["t_ns"].append(z.t_ns)
        inn["t_recv_ns"].append(z.t_recv_ns)
        inn["lag_ns"].append(z.t_recv_ns - z.t_ns)
        inn["dim"].append(len(innovation.nu))
        inn["nis"].append(innovation.nis)
        inn["accepted"].append(innovation.accepted)
        nus[r, : len(innovation.nu)] = innovation.nu
    innovations = pd.DataFrame(
        {
            "t_recv_ns": np.asarray(inn["t_recv_ns"], dtype=np.int64),
            "lag_ns": np.asarray(inn["lag_ns"], dtype=np.int64),
            "dim": np.asarray(inn["dim"], dtype=np.int64),
            **{f"nu_{j}": nus[:, j] for j in range(6)},
            "nis": np.asarray(inn["nis"], dtype=np.float64),
            "accepted": np.asarray(inn["accepted"], dtype=bool),
        },
        index=pd.Index(np.asarray(inn["t_ns"], dtype=np.int64), name="t_ns"),
    )
    c = strat.counts
    stats = {
        "imu_steps": int(steps),
        "updates_applied": int(c.applied),
        "updates_gated": int(c.gated),
        "updates_dropped": int(c.dropped),
        "updates_too_late": int(c.too_late),
        "gate_readmissions": int(gate.readmitted),
        "reprocessed_steps": int(c.reprocessed_steps),
        "wall_s": float(wall_s),
        "imu_steps_per_s": float(steps / wall_s) if wall_s > 0 else float("nan"),
    }
    return Estimates(states, innovations, stats, filt.name, strategy)
