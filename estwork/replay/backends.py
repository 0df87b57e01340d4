"""Whole-loop backends by name: each runs a prepared replay and returns the same Estimates.

The ``filterpy`` backend is the reference: the Python loop of :class:`Replayer` over
the events, the filter and strategy objects as they are.  A compiled backend (a
numba kernel of a built-in model) registers itself here with the same signature:
it reads the arrays of ``job.inputs``, the filter's name, ``x0``/``P0`` and tuning,
and assembles the same :class:`Estimates` (the recorders' ``frame`` methods are the
reference layout).
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from estwork.conventions import quat_to_rotmat_rows
from estwork.errors import CovarianceError, OosmError
from estwork.filters.base import Filter, ImuSample
from estwork.filters.tuning import Tuning
from estwork.oosm.base import StrategyOptions
from estwork.oosm.gate import Gate
from estwork.oosm.registry import STRATEGIES, make_strategy
from estwork.replay.estimates import DivergenceError, Estimates
from estwork.replay.inputs import EVENT_IMU, ReplayInputs
from estwork.replay.recorders import CompensatedRecorder, InnovationRecorder, OnlineRecorder, Recorder
from estwork.replay.stats import ReplayStats
from estwork.replay.stepper import BATCH_CHECK_EVERY, Replayer

__all__ = [
    "BACKENDS",
    "BACKEND_NAMES",
    "DEFAULT_BACKEND",
    "PLUGIN_BACKENDS",
    "Backend",
    "ReplayJob",
    "backend_for",
    "register_backend",
    "run_auto",
    "run_filterpy",
]

TICK_EVERY_EVENTS = 1000
"""Progress is reported every this many events."""


@dataclass(frozen=True)
class ReplayJob:
    """Everything a backend needs for one replay.

    Attributes:
        inputs: The events as arrays.
        filt: The filter, initialised at ``inputs.t0_ns`` with the first IMU sample's inputs.
        strategy: Registered strategy name.
        options: Its typed options.
        tuning: The tuning the filter was built with (gate included).
        keep_pv_cov: Record the position/velocity covariance (the log has truth to score).
        recorders: Extra recorders that see every result as it is produced.
        tick: Progress callback (events done since the last call), or None.
    """

    inputs: ReplayInputs
    filt: Filter
    strategy: str
    options: StrategyOptions
    tuning: Tuning
    keep_pv_cov: bool = False
    recorders: tuple[Recorder, ...] = ()
    tick: Callable[[int], None] | None = field(default=None, compare=False)


Backend = Callable[[ReplayJob], Estimates]
"""Runs a whole replay; raises :class:`DivergenceError` with the estimates so far."""

BACKENDS: dict[str, Backend] = {}
"""Every registered backend by name."""

DEFAULT_BACKEND = "filterpy"
"""The reference backend."""


def register_backend(name: str) -> Callable[[Backend], Backend]:
    """Decorator: register a whole-loop backend under ``name``."""

    def wrap(backend: Backend) -> Backend:
        BACKENDS[name] = backend
        return backend

    return wrap


PLUGIN_BACKENDS: dict[str, str] = {"fast": "estwork.fast.backend:run"}
"""Backends imported on first use, ``name → "module:function"`` (the replay package never
imports them: ``estwork.fast`` imports the replay, not the other way round)."""

SUPPORTS: dict[str, str] = {"fast": "estwork.fast.backend:supports"}
"""For ``auto``: ``name → "module:function"`` saying whether that backend runs a job exactly."""

AUTO_ORDER: tuple[str, ...] = ("fast",)
"""``auto`` takes the first of these that supports the job, else ``filterpy``."""


def _resolve(target: str) -> Callable[..., object]:
    module, _, attr = target.partition(":")
    fn: Callable[..., object] = getattr(importlib.import_module(module), attr)
    return fn


def backend_names() -> list[str]:
    """Every backend name ``backend_for`` accepts."""
    return sorted({*BACKENDS, *PLUGIN_BACKENDS, "auto"})


def backend_for(name: str) -> Backend:
    """The backend ``name`` (a plugin is imported now); an unknown name lists the known ones."""
    if name == "auto":
        return run_auto
    if name not in BACKENDS and name in PLUGIN_BACKENDS:
        BACKENDS[name] = _resolve(PLUGIN_BACKENDS[name])  # type: ignore[assignment]
    if name not in BACKENDS:
        msg = f"Unknown replay backend {name!r}; choose one of {backend_names()}."
        raise OosmError(msg)
    return BACKENDS[name]


def auto_backend(job: ReplayJob) -> str:
    """The backend ``auto`` picks for a job: the first of :data:`AUTO_ORDER` that runs it, else filterpy."""
    for name in AUTO_ORDER:
        try:
            supports = _resolve(SUPPORTS[name])
        except ImportError:  # the plugin's dependencies (numba) are not installed
            continue
        if supports(job):
            return name
    return DEFAULT_BACKEND


def run_auto(job: ReplayJob) -> Estimates:
    """``auto``: a compiled kernel where one runs the job exactly, else the filterpy loop."""
    return backend_for(auto_backend(job))(job)


BACKEND_NAMES: tuple[str, ...] = ("auto", DEFAULT_BACKEND, *PLUGIN_BACKENDS)
"""The names the command line offers."""


@register_backend(DEFAULT_BACKEND)
def run_filterpy(job: ReplayJob) -> Estimates:
    """The Python loop: every event through the strategy and the filter objects, in arrival order.

    Runs in the stepper's batch mode (health checks and online recording every
    :data:`~estwork.replay.stepper.BATCH_CHECK_EVERY` steps, vectorised).  When that run fails
    in any way (a health check, a covariance or linear-algebra error), the replay runs again
    from the start in live mode, checking every step: that run stops at the failing step
    itself, with the estimates, counts and message as of that step.  With extra recorders
    (which must see every result in order, once) the live mode runs from the start.
    """
    if job.recorders:
        return _run(job, check_every=1)
    start = job.filt.snapshot()
    try:
        return _run(job, check_every=BATCH_CHECK_EVERY)
    except Exception:
        job.filt.restore(start)
        return _run(replace(job, tick=None), check_every=1)


def _matrix_input(filt: Filter) -> bool:
    """Whether ``filt`` reads the IMU's orientation as ``ImuSample.R_wb`` when it is given."""
    return bool(getattr(filt, "attitude_matrix_input", False))


def _run(job: ReplayJob, *, check_every: int) -> Estimates:
    inputs, filt = job.inputs, job.filt
    gate = Gate(job.tuning.gate)
    strategy = make_strategy(job.strategy, filt, gate, job.options)
    online = OnlineRecorder(filt, inputs.imu_t_ns, keep_pv_cov=job.keep_pv_cov)
    innovations = InnovationRecorder(inputs.n_meas)
    compensated = CompensatedRecorder(filt, keep_pv_cov=job.keep_pv_cov)
    recorders: tuple[Recorder, ...] = (online, innovations, compensated, *job.recorders)
    stepper = Replayer(filt, strategy, recorders, check_every=check_every)
    first, tick = inputs.first, job.tick
    kinds, indices = inputs.event_kind.tolist(), inputs.event_index.tolist()
    imu_t_ns = inputs.imu_t_ns.tolist()
    omega_rows, f_rows, q_rows = inputs.imu_rows()
    omega_b, f_b = list(omega_rows), list(f_rows)
    q_wb = [None] * len(imu_t_ns) if q_rows is None else list(q_rows)
    # a filter that reads the attitude input as a matrix gets every sample's at once
    R_rows = quat_to_rotmat_rows(q_rows) if q_rows is not None and _matrix_input(filt) else None
    R_wb = [None] * len(imu_t_ns) if R_rows is None else list(R_rows)
    start = time.perf_counter()

    def result() -> Estimates:
        wall_s = time.perf_counter() - start
        stepper.finish()
        c = strategy.counts
        stats = ReplayStats(
            imu_steps=stepper.steps,
            updates_applied=c.applied,
            updates_gated=c.gated,
            updates_dropped=c.dropped,
            updates_too_late=c.too_late,
            gate_readmissions=gate.readmitted,
            reprocessed_steps=c.reprocessed_steps,
            wall_s=wall_s,
            imu_steps_per_s=stepper.steps / wall_s if wall_s > 0 else float("nan"),
        ).with_after_end(inputs.n_meas)
        produces = STRATEGIES[job.strategy].produces_compensated
        return Estimates(
            online.frame(),
            innovations.frame(),
            stats,
            filt.name,
            job.strategy,
            compensated.frame() if produces else None,
            online.pv_cov(),
            tuple(m.name for m in inputs.sensors),
            DEFAULT_BACKEND,
            compensated.pv_cov() if produces else None,
        )

    stepper.start(first)
    push_imu, push_measurement = stepper.push_imu, stepper.push_measurement
    measurement = inputs.measurements()
    try:
        for n, (kind, i) in enumerate(zip(kinds, indices, strict=True)):
            if kind == EVENT_IMU:
                if i > first:
                    push_imu(ImuSample(imu_t_ns[i], omega_b[i], f_b[i], q_wb[i], R_wb[i]), i)
            else:
                push_measurement(measurement[i])
            if tick is not None and n % TICK_EVERY_EVENTS == TICK_EVERY_EVENTS - 1:
                tick(TICK_EVERY_EVENTS)
        if check_every > 1:
            stepper.drain()  # the last block's checks, inside the try: a failure re-runs
    except CovarianceError as err:
        if check_every > 1:
            raise
        k = max(stepper.last_step, 0)
        msg = (
            f"{err} (step {k + 1} of {inputs.n_imu}); the estimates up to t_ns "
            f"{int(inputs.imu_t_ns[k])} are kept"
        )
        raise DivergenceError(msg, result()) from None
    except np.linalg.LinAlgError as err:
        if check_every > 1:
            raise
        k = max(stepper.last_step, 0)
        msg = (
            f"filter {filt.name!r} failed at step {k + 1} (t_ns {int(inputs.imu_t_ns[k])}): {err}; the "
            "estimates so far are kept"
        )
        raise DivergenceError(msg, result()) from None
    return result()
