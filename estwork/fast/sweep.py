"""Replays of many noise tunings of one log through the batched kernel, as ``replay`` gives them.

The log is prepared once (events, start index, initial state: these do not depend on
the noise), the batched kernel runs every tuning in one pass, and each tuning comes
back as the :class:`~estwork.replay.Estimates` (or the innovation log-likelihood) that
``replay(..., backend="fast")`` would give, to 1e-9.  A tuning the batch could not run
to the end (divergence, an innovation covariance that is not positive definite) comes
back as None: the caller replays it alone, which reports the failure at its own step.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from estwork.fast.backend import _estimates, _options, fast_inputs, supports
from estwork.fast.batch_api import BatchResult, has_batch_kernel, noise_only_differs, run_batch
from estwork.filters.tuning import Tuning
from estwork.io.log import Log
from estwork.oosm.base import StrategyOptions
from estwork.replay.backends import ReplayJob
from estwork.replay.engine import prepare_replay
from estwork.replay.estimates import Estimates

__all__ = ["batch_logliks", "can_batch", "replay_batch"]


def can_batch(filter_name: str, strategy: str, tunings: Sequence[Tuning]) -> bool:
    """Whether one batched pass can run these tunings (a kernel exists; they differ only in noise).

    The batched kernels take one R per tuning, so tunings with a pose stamp jitter
    (a variance per measurement) are replayed one by one, and the IMU orientation as an
    attitude (``imu_orientation = "force_aligned"`` is replayed one by one too).
    """
    return (
        len(tunings) > 0
        and has_batch_kernel(filter_name, strategy)
        and all(t.measurement.stamp_jitter_s == 0 for t in tunings)
        and tunings[0].imu_orientation == "attitude"
        and all(noise_only_differs(tunings[0], t) for t in tunings[1:])
    )


def _run(
    log: Log,
    filter_name: str,
    strategy: str,
    tunings: Sequence[Tuning],
    *,
    init: str | None,
    strategy_options: Mapping[str, Any] | StrategyOptions | None,
    record: bool,
) -> tuple[ReplayJob, BatchResult] | None:
    job = prepare_replay(log, filter_name, strategy, tunings[0], init=init, strategy_options=strategy_options)
    if not supports(job):
        return None
    result = run_batch(
        filter_name,
        strategy,
        fast_inputs(job),
        tunings,
        strategy_options=_options(job.options),
        record=record,
        keep_pv_cov=job.keep_pv_cov,
    )
    return job, result


def batch_logliks(
    log: Log,
    filter_name: str,
    strategy: str,
    tunings: Sequence[Tuning],
    *,
    init: str | None = None,
    strategy_options: Mapping[str, Any] | StrategyOptions | None = None,
) -> list[float | None]:
    """Each tuning's innovation log-likelihood [nats] (:func:`estwork.eval.likelihood.innovation_loglik`).

    Args:
        log: Validated log.
        filter_name: ``ekf`` (see :func:`can_batch`).
        strategy: ``naive`` or ``drop``.
        tunings: Tunings that differ only in their noise.
        init: ``--init`` of the replays.
        strategy_options: The strategy's options.

    Returns:
        Per tuning the log-likelihood, or None where the tuning must be replayed alone (it
        failed in the batch, or the job is one the kernels do not run exactly).

    Raises:
        ValueError: The tunings cannot share a batch (:func:`can_batch`).
    """
    if not can_batch(filter_name, strategy, tunings):
        msg = f"{filter_name!r} with {strategy!r} on these tunings has no batched kernel (see can_batch)"
        raise ValueError(msg)
    ran = _run(
        log, filter_name, strategy, tunings, init=init, strategy_options=strategy_options, record=False
    )
    if ran is None:
        return [None] * len(tunings)
    result = ran[1]
    return [float(ll) if s == "ok" else None for ll, s in zip(result.loglik, result.status, strict=True)]


def replay_batch(
    log: Log,
    filter_name: str,
    strategy: str,
    tunings: Sequence[Tuning],
    *,
    init: str | None = None,
    strategy_options: Mapping[str, Any] | StrategyOptions | None = None,
) -> list[Estimates | None]:
    """Each tuning's estimates, as ``replay(log, filter_name, strategy, tuning, backend="fast")`` gives them.

    Args and Raises as :func:`batch_logliks`.

    Returns:
        Per tuning the estimates (``stats.wall_s`` its 1/N share of the pass), or None where the tuning
        must be replayed alone.
    """
    if not can_batch(filter_name, strategy, tunings):
        msg = f"{filter_name!r} with {strategy!r} on these tunings has no batched kernel (see can_batch)"
        raise ValueError(msg)
    ran = _run(log, filter_name, strategy, tunings, init=init, strategy_options=strategy_options, record=True)
    if ran is None:
        return [None] * len(tunings)
    job, result = ran
    inputs = fast_inputs(job)
    return [
        _estimates(job, inputs, result.result(k)) if s == "ok" else None for k, s in enumerate(result.status)
    ]
