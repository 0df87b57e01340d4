"""The replay (DESIGN §5): prepare the events, start the filter, run a backend.

The loop itself lives in :class:`~estwork.replay.stepper.Replayer` (driven over the
sorted events by the ``filterpy`` backend, or live by a closed-loop flight); what it
produces goes to recorders; scoring against truth is ``estwork.eval``'s job.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from estwork.errors import DataError, DataWarning, FilterError
from estwork.filters.base import Filter
from estwork.filters.registry import make_filter
from estwork.filters.tuning import Tuning
from estwork.io.log import Log
from estwork.oosm.base import StrategyOptions
from estwork.oosm.registry import strategy_options as build_options
from estwork.replay.backends import DEFAULT_BACKEND, ReplayJob, backend_for
from estwork.replay.estimates import DivergenceError, Estimates
from estwork.replay.init import initial_covariance, initial_state
from estwork.replay.inputs import prepare_inputs, with_stamp_jitter
from estwork.replay.recorders import Recorder
from estwork.replay.sensors import needs_models, sensor_models, sensor_offsets_ns

__all__ = ["DivergenceError", "Estimates", "prepare_replay", "replay", "warn_unused"]


def _first_index(log: Log, init: str | None) -> int:
    """The IMU sample the filter starts at: the first, or where the truth starts for ``--init truth``."""
    t_imu = log.imu.index.to_numpy()
    truth = log.truth
    if init != "truth" or truth is None or not len(truth) or truth.index[0] <= t_imu[0]:
        return 0
    first = int(np.searchsorted(t_imu, truth.index[0]))  # start where the truth starts
    if first >= len(t_imu) - 1:
        msg = f"{log.meta.source}: the truth starts after the last IMU sample; use --init data"
        raise DataError(msg)
    return first


def prepare_replay(
    log: Log,
    filt: Filter | str,
    strategy: str,
    tuning: Tuning,
    *,
    init: str | None = None,
    strategy_options: Mapping[str, Any] | StrategyOptions | None = None,
    tick: Callable[[int], None] | None = None,
    recorders: Sequence[Recorder] = (),
) -> ReplayJob:
    """What :func:`replay` hands a backend: the events, the filter started at t0, the options.

    Args and Raises are those of :func:`replay` (without the backend).
    """
    f = make_filter(filt, tuning) if isinstance(filt, str) else filt
    if len(log.imu) < 2:
        msg = f"{log.meta.source}: a replay needs IMU samples; the log has {len(log.imu)}"
        raise DataError(msg)
    if f.needs_orientation and not log.has_orientation:
        msg = (
            f"filter {f.name!r} takes the attitude from the IMU's orientation output, and the IMU of "
            f"{log.meta.source} reports none; use eskf or ukf-eskf, which integrate the gyro"
        )
        raise FilterError(msg)
    if isinstance(strategy_options, StrategyOptions):
        options = strategy_options
    else:
        options = build_options(strategy, strategy_options)
    multi = needs_models(log, tuning)  # several pose sensors: each measurement carries its model
    inputs = prepare_inputs(
        log,
        _first_index(log, init),
        sensor_models(log, tuning) if multi else (),
        sensor_offsets_ns(log, tuning) if multi else (),
    )
    inputs = with_stamp_jitter(inputs, tuning.measurement.stamp_jitter_s)
    t0 = inputs.t0_ns
    f.initialize(initial_state(f, log, tuning, init, t0), initial_covariance(f, tuning), t0)
    f.predict(inputs.imu_sample(inputs.first))  # the inputs at t0, no step
    keep_pv_cov = log.truth is not None and len(log.truth) > 0
    job = ReplayJob(inputs, f, strategy, options, tuning, keep_pv_cov, tuple(recorders), tick)
    if not inputs.n_meas:
        msg = f"{log.meta.source}: the log has no pose measurements; the replay only integrates the IMU"
        warnings.warn(msg, DataWarning, stacklevel=3)  # the caller of replay
    return job


def replay(
    log: Log,
    filt: Filter | str,
    strategy: str,
    tuning: Tuning,
    *,
    init: str | None = None,
    strategy_options: Mapping[str, Any] | StrategyOptions | None = None,
    tick: Callable[[int], None] | None = None,
    backend: str = DEFAULT_BACKEND,
    recorders: Sequence[Recorder] = (),
) -> Estimates:
    """Replay a log through a filter and a delay strategy.

    Events are sorted by arrival (``t_recv_ns``), IMU before measurement on ties.
    A log with several pose sensors (``log.extra_poses``) interleaves them all, each
    measurement with its sensor's model (:mod:`estwork.replay.sensors`).
    The filter starts at the first IMU stamp (where the truth starts for ``init="truth"``);
    each later IMU sample predicts to its stamp and records the online estimate; each
    measurement goes through the strategy.

    Args:
        log: Validated log with IMU samples (and pose measurements).
        filt: A fresh filter, or a registered filter name (built with ``tuning``).
        strategy: A registered delay strategy (``naive``, ``drop``, ``reprocess``).
        tuning: Tuning (initial state/covariance, gate).
        init: ``truth``, ``data`` or None (the tuning's x0, else data).
        strategy_options: The strategy's options, typed or as keywords (``horizon_s``, ``tolerance_s``).
        tick: Progress callback (events done).
        backend: Registered whole-loop backend (``filterpy``, the reference).
        recorders: Extra recorders that receive every result as it is produced.

    Returns:
        The estimates.

    Raises:
        FilterError: The filter needs an IMU orientation the log lacks, or bad init.
        OosmError: Unknown strategy, option or backend.
        DivergenceError: Non-finite or non-PD covariance; carries the estimates so far.
    """
    run = backend_for(backend)
    options = strategy_options
    job = prepare_replay(
        log, filt, strategy, tuning, init=init, strategy_options=options, tick=tick, recorders=recorders
    )
    est = run(job)  # its stats count updates_after_end (every backend's ReplayStats.with_after_end)
    warn_unused(log, est)
    return est


def warn_unused(log: Log, est: Estimates) -> None:
    """A named warning when measurements arrived but none, or few for reasons of timing, were applied.

    Also when the pose stream holds one message (a static transform taken for a sensor).  The
    warnings that depend on the tuning (the gate's) are left out of the second case, so that a
    tune's evaluations do not repeat it with other numbers.
    """
    s = est.stats
    n_meas = sum(len(f) for f in log.poses.values())
    if n_meas == 1:
        msg = (
            f"{log.meta.source}: the pose stream {log.meta.pose_topic or ''!r} holds a single message: "
            "is it a static transform rather than a pose sensor? `estwork info` lists the streams"
        )
        warnings.warn(msg, DataWarning, stacklevel=3)
    late = s.updates_too_late + s.updates_dropped
    if s.updates_applied and n_meas >= 10 and late > n_meas / 2:
        hint = (
            "--oosm drop discards every pose later than --drop-tolerance; reprocess fuses late poses at "
            "their stamps"
            if s.updates_dropped >= s.updates_too_late
            else "give a --horizon longer than the poses' delay"
        )
        msg = (
            f"{log.meta.source}: {late} of {n_meas} pose measurements were never applied "
            f"({s.updates_too_late} too late or stamped before the start, {s.updates_dropped} dropped): "
            f"the estimate runs mostly on the IMU; {hint}"
        )
        warnings.warn(msg, DataWarning, stacklevel=3)
    _warn_silent_sensors(log, est)
    if s.updates_applied or not n_meas:
        return
    counted = s.updates_too_late + s.updates_dropped + s.updates_gated + s.updates_after_end
    unheard = f", {n_meas - counted} arriving after the end" if n_meas > counted else ""  # a flight's
    msg = (
        f"{log.meta.source}: no measurement was ever applied ({n_meas} in the log: "
        f"{s.updates_too_late} too late or stamped before the start, {s.updates_dropped} dropped, "
        f"{s.updates_gated} gated, {s.updates_after_end} stamped after the last IMU sample{unheard}); "
        + (
            "--oosm drop discards every pose later than --drop-tolerance: give a larger one, or use reprocess"
            if s.updates_dropped and s.updates_dropped >= n_meas - s.updates_gated
            else "check the pose stamps against the IMU's (--pose-time-offset)"
        )
    )
    warnings.warn(msg, DataWarning, stacklevel=3)


def _warn_silent_sensors(log: Log, est: Estimates) -> None:
    """Of a replay of several pose sensors, one named warning per sensor that gave no update
    while others did (the counts above are over all sensors together)."""
    inn = est.innovations
    if len(est.sensor_names) < 2 or not est.stats.updates_applied or "sensor" not in inn.columns:
        return
    frames = log.poses
    which, accepted = inn["sensor"].to_numpy(), inn["accepted"].to_numpy(dtype=bool)
    for i, name in enumerate(est.sensor_names):
        n = len(frames[name]) if name in frames else 0
        if n == 0:
            msg = f"{log.meta.source}: pose sensor {name!r} (--pose-topic {i + 1}) has no messages"
        elif accepted[which == i].any():
            continue
        else:
            gated = int((which == i).sum())
            msg = (
                f"{log.meta.source}: pose sensor {name!r} (--pose-topic {i + 1}) gave no update: none of "
                f"its {n} measurements was applied ({gated} gated, the others too late for the horizon, "
                "dropped or stamped after the last IMU sample); check its --pose-time-offset and noise, "
                "or give a longer --horizon"
            )
        warnings.warn(msg, DataWarning, stacklevel=4)
