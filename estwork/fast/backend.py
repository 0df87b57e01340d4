"""The ``fast`` replay backend: a prepared :class:`~estwork.replay.backends.ReplayJob` through a kernel.

Registered lazily by :mod:`estwork.replay.backends` (``"fast"`` resolves to :func:`run`)
so that the replay package never imports the kernels.  The estimates are laid out as
the ``filterpy`` backend lays out its own (the recorders' frames), and equal them to
1e-9.
"""

from __future__ import annotations

import numpy as np

from estwork.errors import FilterError
from estwork.fast.api import FastInputs, FastResult, has_kernel, run_fast
from estwork.fast.frames import to_frames
from estwork.oosm.base import StrategyOptions
from estwork.oosm.registry import STRATEGIES
from estwork.replay.backends import ReplayJob
from estwork.replay.estimates import DivergenceError, Estimates
from estwork.replay.stats import ReplayStats

__all__ = ["fast_inputs", "run", "supports"]


def supports(job: ReplayJob) -> bool:
    """Whether a kernel runs this job exactly as the ``filterpy`` backend would.

    A kernel exists for the filter and strategy, the IMU samples arrive in stamp order,
    the ``ekf``/``ukf`` have an IMU orientation, no extra recorders watch the loop (a kernel
    hands results out only at the end), and the measurements need no per-sensor model
    (one pose sensor, no ``[[sensors]]`` table: a kernel takes h and R from the tuning).
    """
    inputs = job.inputs
    if not has_kernel(job.filt.name, job.strategy) or job.recorders or inputs.sensors:
        return False
    if job.filt.name in ("ekf", "ukf") and inputs.q_wb is None:
        return False
    return not (inputs.n_imu > 1 and bool(np.any(np.diff(inputs.imu_t_recv_ns) < 0)))


def _options(options: StrategyOptions) -> dict[str, float]:
    """The typed strategy options as the keywords :func:`run_fast` takes."""
    names = ("tolerance_s", "horizon_s")
    return {n: float(getattr(options, n)) for n in names if hasattr(options, n)}


def fast_inputs(job: ReplayJob) -> FastInputs:
    """The kernel's arrays of a job: the engine's events and the filter's initial state.

    The IMU stamps and vector columns are the job's (the log's own arrays): nothing of the
    IMU stream's size is copied for the kernel.

    ``ukf-eskf`` keeps ``[p, v, θ, b_a, b_g]`` and its reference quaternion apart: the kernel's
    nominal state is put together from them, its quaternion already the filter's unit one.
    """
    inputs = job.inputs
    arrays = job.filt.snapshot().arrays  # (x, P, ...): the state as initialised, not normalised
    x0 = np.asarray(arrays[0], dtype=np.float64).ravel()
    P0 = np.asarray(arrays[1], dtype=np.float64)
    unit = job.filt.name == "ukf-eskf"
    if unit:  # arrays: (x (15), P, sigma points, q_ref)
        x0 = np.concatenate([x0[0:6], np.asarray(arrays[3], dtype=np.float64), x0[9:15]])
    return FastInputs(
        t_imu_ns=inputs.imu_t_ns,
        t_recv_imu_ns=inputs.imu_t_recv_ns,
        omega_b=inputs.omega_b,
        f_b=inputs.f_b,
        q_wb=inputs.q_wb,
        t_meas_ns=inputs.meas_t_ns,
        t_recv_meas_ns=inputs.meas_t_recv_ns,
        p_ws=inputs.p_ws,
        q_ws=inputs.q_ws,
        var=inputs.meas_var,
        first=inputs.first,
        x0=x0,
        P0=P0,
        event_kind=inputs.event_kind,
        event_index=inputs.event_index,
        stamp_var=inputs.meas_stamp_var,
        x0_unit=unit,
    )


def _estimates(job: ReplayJob, inputs: FastInputs, result: FastResult) -> Estimates:
    frames = to_frames(job.filt.name, inputs, result)
    c = result.counts
    stats = ReplayStats(
        imu_steps=c.imu_steps,
        updates_applied=c.updates_applied,
        updates_gated=c.updates_gated,
        updates_dropped=c.updates_dropped,
        updates_too_late=c.updates_too_late,
        gate_readmissions=c.gate_readmissions,
        reprocessed_steps=c.reprocessed_steps,
        wall_s=result.wall_s,
        imu_steps_per_s=c.imu_steps / result.wall_s if result.wall_s > 0 else float("nan"),
    ).with_after_end(job.inputs.n_meas)  # a batched pass's tunings come here too
    produces = STRATEGIES[job.strategy].produces_compensated
    pv_cov = None
    if job.keep_pv_cov and result.pv_cov is not None:
        pv_cov = result.pv_cov if bool(result.done.all()) else result.pv_cov[result.done]
    filtered_pv_cov = None
    if produces and result.filtered_pv_cov is not None and result.filtered_done is not None:
        f_done = result.filtered_done
        filtered_pv_cov = result.filtered_pv_cov if bool(f_done.all()) else result.filtered_pv_cov[f_done]
    return Estimates(
        frames.states,
        frames.innovations,
        stats,
        job.filt.name,
        job.strategy,
        frames.filtered if produces else None,
        pv_cov,
        backend="fast",
        filtered_pv_cov=filtered_pv_cov,
    )


def run(job: ReplayJob) -> Estimates:
    """The ``fast`` backend: the whole event loop compiled.

    Raises:
        FilterError: No kernel runs this job (see :func:`supports`).
        DivergenceError: The state or covariance stopped being finite or positive, or S was
            singular; carries the estimates up to the step before.
    """
    if job.inputs.sensors:
        names = [m.name for m in job.inputs.sensors]
        msg = (
            f"--backend fast runs one pose sensor modelled by the tuning; {job.inputs.source} is replayed "
            f"with per-sensor models {names}; use --backend filterpy or auto"
        )
        raise FilterError(msg)
    if not supports(job):
        msg = (
            f"--backend fast cannot run {job.filt.name!r} with {job.strategy!r} on {job.inputs.source} "
            "(no kernel, IMU samples out of stamp order, no IMU orientation, or extra recorders); "
            "use --backend filterpy or auto"
        )
        raise FilterError(msg)
    inputs = fast_inputs(job)
    result = run_fast(
        job.filt.name,
        job.strategy,
        inputs,
        job.tuning,
        strategy_options=_options(job.options),
        keep_pv_cov=job.keep_pv_cov,
    )
    if job.tick is not None:
        job.tick(int(job.inputs.event_kind.shape[0]))
    estimates = _estimates(job, inputs, result)
    if result.status != "ok":
        t_ns = result.fail_t_ns
        where = (
            f"step {result.fail_index + 1} of {job.inputs.n_imu}" if result.fail_index >= 0 else "an update"
        )
        msg = (
            f"filter {job.filt.name!r} diverged ({result.status.replace('_', ' ')}) at {where} "
            f"(t_ns {t_ns}); the estimates so far are kept"
        )
        raise DivergenceError(msg, estimates)
    return estimates
