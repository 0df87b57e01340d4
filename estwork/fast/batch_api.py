"""Typed entry point of the batched kernel: N noise tunings of one model over one log in one pass.

:func:`run_batch` takes the arrays of one replay (:class:`~estwork.fast.api.FastInputs`)
and a list of tunings that differ only in their noise (:func:`noise_only_differs`) and
returns every tuning's innovation log-likelihood, counts and status, and on request
its full outputs as a :class:`~estwork.fast.api.FastResult` (:meth:`BatchResult.result`),
equal to a single :func:`~estwork.fast.api.run_fast` of that tuning to 1e-9.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from estwork.errors import FilterError
from estwork.fast import layout
from estwork.fast.api import (
    FastCounts,
    FastInputs,
    FastResult,
    _check_inputs,
    _float_params,
    _history_capacity,
    _strategy_options,
    event_order,
    vector_rows,
)
from estwork.fast.batch import run_batch_events
from estwork.fast.batch_reprocess import run_batch_reprocess_events
from estwork.filters.tuning import Tuning
from estwork.typing import BoolArray, FloatArray, IntArray

__all__ = [
    "BATCH_FILTERS",
    "BATCH_STRATEGIES",
    "BatchResult",
    "has_batch_kernel",
    "noise_only_differs",
    "run_batch",
]

BATCH_FILTERS: tuple[str, ...] = ("ekf",)
"""Filters with a batched kernel."""
BATCH_STRATEGIES: tuple[str, ...] = ("naive", "drop", "reprocess")
"""Delay strategies the batched kernel runs."""

_STRATEGIES = {
    "naive": layout.STRATEGY_NAIVE,
    "drop": layout.STRATEGY_DROP,
    "reprocess": layout.STRATEGY_REPROCESS,
}


def has_batch_kernel(filter_name: str, strategy: str) -> bool:
    """Whether :func:`run_batch` runs this filter with this strategy."""
    return filter_name in BATCH_FILTERS and strategy in BATCH_STRATEGIES


def noise_only_differs(a: Tuning, b: Tuning) -> bool:
    """Whether two tunings differ at most in their ``process`` and ``measurement`` noise blocks."""
    return replace(b, process=a.process, measurement=a.measurement) == a


@dataclass(frozen=True, slots=True)
class BatchResult:
    """Outputs of one batched replay of N tunings.

    Attributes:
        loglik: Innovation log-likelihood ``−½ Σ (dim log 2π + log det S + NIS)`` over each tuning's
            accepted updates [nats] (as :func:`estwork.eval.likelihood.innovation_loglik`), shape (N,).
        status: Per tuning ``ok`` or what stopped it (the names of ``FastResult.status``); a tuning that
            is not ``ok`` must be run on its own (its numbers here are not its replay's).
        counts: Per tuning counts.
        fail_index: Per tuning IMU index of the failed step (-1: an update, or ok), shape (N,).
        fail_t_ns: Per tuning filter time of the failure [ns] (0 when ok), shape (N,).
        wall_s: Time in the compiled loop for all N tunings [s].
        n_rows: Innovation rows (updates made, the same for every tuning).
        innov_index: Measurement index of each row, shape (n_rows,).
        x: ``record``: online state per tuning and IMU step, shape (N, n, 9); else None.
        var: ``record``: its covariance diagonal, shape (N, n, 9); else None.
        done: Which IMU steps were recorded, shape (n,).
        pv_cov: ``keep_pv_cov``: position/velocity covariance, shape (N, n, 6, 6); else None.
        innov_nu: ``record``: ν per tuning, NaN-padded to 6 [m], shape (N, n_rows, 6); else None.
        innov_var_nu: ``record``: diag S, NaN-padded, shape (N, n_rows, 6); else None.
        innov_logdet_s: ``record``: log det S, shape (N, n_rows); else None.
        innov_nis: ``record``: NIS, shape (N, n_rows); else None.
        innov_accepted: ``record``: whether each update was applied, shape (N, n_rows); else None.
        filtered_x: ``record`` and ``reprocess``: delay-compensated states, shape (N, n, 9); else None.
        filtered_var: Their covariance diagonal, shape (N, n, 9); else None.
        filtered_done: ``reprocess``: which IMU steps have a delay-compensated state, shape (n,); else None.
        filtered_pv_cov: ``record``, ``reprocess`` and ``keep_pv_cov``: their position/velocity
            covariance, shape (N, n, 6, 6); else None.
    """

    loglik: FloatArray
    status: tuple[str, ...]
    counts: tuple[FastCounts, ...]
    fail_index: IntArray
    fail_t_ns: IntArray
    wall_s: float
    n_rows: int
    innov_index: IntArray
    done: BoolArray
    x: FloatArray | None = None
    var: FloatArray | None = None
    pv_cov: FloatArray | None = None
    innov_nu: FloatArray | None = None
    innov_var_nu: FloatArray | None = None
    innov_logdet_s: FloatArray | None = None
    innov_nis: FloatArray | None = None
    innov_accepted: BoolArray | None = None
    filtered_x: FloatArray | None = None
    filtered_var: FloatArray | None = None
    filtered_done: BoolArray | None = None
    filtered_pv_cov: FloatArray | None = None

    def result(self, k: int) -> FastResult:
        """Tuning ``k``'s outputs as a single run's :class:`FastResult` (``wall_s`` its 1/N share).

        Raises:
            ValueError: The batch was run without ``record``.
        """
        if (
            self.x is None
            or self.var is None
            or self.innov_nu is None
            or self.innov_var_nu is None
            or self.innov_logdet_s is None
            or self.innov_nis is None
            or self.innov_accepted is None
        ):
            msg = "run_batch(..., record=True) keeps the per-tuning outputs; this batch has only likelihoods"
            raise ValueError(msg)
        n_tun = len(self.status)
        return FastResult(
            x=self.x[k],
            var=self.var[k],
            nees_pv=np.full(self.x.shape[1], np.nan),
            done=self.done,
            pv_cov=None if self.pv_cov is None else self.pv_cov[k],
            filtered_x=None if self.filtered_x is None else self.filtered_x[k],
            filtered_var=None if self.filtered_var is None else self.filtered_var[k],
            filtered_done=self.filtered_done if self.filtered_x is not None else None,
            filtered_pv_cov=None if self.filtered_pv_cov is None else self.filtered_pv_cov[k],
            innov_index=self.innov_index,
            innov_nu=self.innov_nu[k],
            innov_var_nu=self.innov_var_nu[k],
            innov_logdet_s=self.innov_logdet_s[k],
            innov_nis=self.innov_nis[k],
            innov_accepted=self.innov_accepted[k],
            innov_dim=3,
            counts=self.counts[k],
            status=self.status[k],
            fail_index=int(self.fail_index[k]),
            fail_t_ns=int(self.fail_t_ns[k]),
            wall_s=self.wall_s / max(n_tun, 1),
        )


def _noise(tunings: Sequence[Tuning]) -> tuple[FloatArray, FloatArray, BoolArray]:
    """Each tuning's process parameters (``fp`` layout), pose variances and message-variance switch."""
    fpn = np.ascontiguousarray(np.stack([_float_params(t, False) for t in tunings], axis=1))
    r_default = np.array(
        [[t.measurement.position_std_m**2] * 3 + [t.measurement.orientation_std_rad**2] * 3 for t in tunings]
    ).T.copy()
    use_msg = np.array([t.measurement.use_message_covariance for t in tunings], dtype=np.bool_)
    return fpn, r_default, use_msg


def _message_variances(var: FloatArray | None, n_meas: int) -> tuple[FloatArray, BoolArray]:
    """The messages' own position variances and where all three are usable (``measurement_variances``)."""
    out = np.zeros((n_meas, 6))
    if var is None or var.shape[1] < 3:
        return out, np.zeros(n_meas, np.bool_)
    own = np.asarray(var[:, :3], dtype=np.float64)
    out[:, :3] = own
    return out, np.ascontiguousarray(np.all(own > 0, axis=1))


def run_batch(
    filter_name: str,
    strategy: str,
    inputs: FastInputs,
    tunings: Sequence[Tuning],
    *,
    strategy_options: Mapping[str, float] | None = None,
    initial: tuple[FloatArray, FloatArray] | None = None,
    record: bool = False,
    keep_pv_cov: bool = False,
) -> BatchResult:
    """Replay prepared arrays through the batched kernel for every tuning at once.

    Args:
        filter_name: ``ekf``.
        strategy: ``naive``, ``drop`` or ``reprocess``.
        inputs: The arrays (``inputs.x0``, ``inputs.P0`` the initial state of every tuning).
        tunings: N ≥ 1 tunings that differ only in their noise.
        strategy_options: ``tolerance_s`` (drop, default 0.02) or ``horizon_s`` (reprocess, 2.0).
        initial: Per-tuning ``(x0 (N, 9), P0 (N, 9, 9))`` instead of the inputs' own.
        record: Keep every tuning's states and innovation rows (for :meth:`BatchResult.result`).
        keep_pv_cov: With ``record``, also keep the position/velocity covariance of every step.

    Returns:
        The likelihoods, counts and statuses (and the outputs when recorded).

    Raises:
        FilterError: No batched kernel for this filter and strategy, or no IMU orientation.
        OosmError: A non-positive horizon.
        TypeError: An option the strategy does not take.
        ValueError: No tunings, tunings that differ beyond their noise, a force-aligned IMU
            orientation, IMU out of stamp order.
    """
    if not has_batch_kernel(filter_name, strategy):
        msg = (
            f"no batched kernel for {filter_name!r} with {strategy!r}; batched kernels: "
            f"{list(BATCH_FILTERS)} × {list(BATCH_STRATEGIES)}"
        )
        raise FilterError(msg)
    if not tunings:
        msg = "run_batch needs at least one tuning"
        raise ValueError(msg)
    if not all(noise_only_differs(tunings[0], t) for t in tunings[1:]):
        msg = "the tunings of one batch may differ only in their process and measurement noise"
        raise ValueError(msg)
    if inputs.stamp_var is not None or any(t.measurement.stamp_jitter_s > 0 for t in tunings):
        msg = "a pose stamp jitter gives every measurement its own R; such tunings are replayed one by one"
        raise ValueError(msg)
    if tunings[0].imu_orientation != "attitude":
        msg = (
            f"the batched kernels take the IMU orientation as an attitude; imu_orientation = "
            f"{tunings[0].imu_orientation!r} is replayed one tuning at a time"
        )
        raise ValueError(msg)
    _check_inputs(filter_name, strategy, inputs)
    tolerance_ns, horizon_ns = _strategy_options(strategy, strategy_options)
    n_tun, n_imu, n_meas = len(tunings), len(inputs.t_imu_ns), len(inputs.t_meas_ns)
    base = tunings[0]
    ip = np.zeros(layout.N_IP, np.int64)
    ip[layout.IP_MODEL] = layout.MODEL_EKF
    ip[layout.IP_STRATEGY] = _STRATEGIES[strategy]
    ip[layout.IP_TOLERANCE_NS] = tolerance_ns
    ip[layout.IP_HORIZON_NS] = horizon_ns
    ip[layout.IP_GATE_ON] = 1 if base.gate.enabled else 0
    ip[layout.IP_GATE_MAX_REJECTIONS] = base.gate.max_rejections
    ip[layout.IP_FIRST] = inputs.first
    fp = _float_params(base, base.gate.enabled)
    if initial is None:
        x0 = np.repeat(np.asarray(inputs.x0, dtype=np.float64)[:, None], n_tun, axis=1)
        P0 = np.repeat(np.asarray(inputs.P0, dtype=np.float64)[:, :, None], n_tun, axis=2)
    else:
        x0 = np.ascontiguousarray(np.moveaxis(np.asarray(initial[0], dtype=np.float64), 0, -1))
        P0 = np.ascontiguousarray(np.moveaxis(np.asarray(initial[1], dtype=np.float64), 0, -1))
    if inputs.q_wb is None:  # _check_inputs refuses it; this keeps the types exact
        msg = "filter 'ekf' needs the IMU's orientation output"
        raise FilterError(msg)
    imu = (
        np.ascontiguousarray(inputs.t_imu_ns, dtype=np.int64),
        vector_rows(inputs.f_b),
        vector_rows(inputs.q_wb),
    )
    var_msg, var_ok = _message_variances(inputs.var, n_meas)
    meas = (
        np.ascontiguousarray(inputs.t_meas_ns, dtype=np.int64),
        np.ascontiguousarray(inputs.p_ws, dtype=np.float64).reshape(n_meas, 3),
        var_msg,
        var_ok,
    )
    if inputs.event_kind is None or inputs.event_index is None:
        kind, index = event_order(
            inputs.t_imu_ns, inputs.t_recv_imu_ns, inputs.t_meas_ns, inputs.t_recv_meas_ns
        )
    else:
        kind, index = inputs.event_kind, inputs.event_index
    events = (np.ascontiguousarray(kind, dtype=np.int64), np.ascontiguousarray(index, dtype=np.int64))
    n_rec = n_tun if record else 0
    n_pv = n_tun if record and keep_pv_cov else 0
    reprocess = strategy == "reprocess"
    capacity = _history_capacity(inputs, horizon_ns) if reprocess else 1
    noise = _noise(tunings)
    while True:
        out = (
            np.full((n_rec, n_imu, 9), np.nan),
            np.full((n_rec, n_imu, 9), np.nan),
            np.zeros(n_imu, np.bool_),
            np.full((n_pv, n_imu if n_pv else 0, 6, 6), np.nan),
        )
        n_f = n_rec if reprocess else 0
        n_fpv = n_f if keep_pv_cov else 0
        filt = (
            np.full((n_f, n_imu, 9), np.nan),
            np.full((n_f, n_imu, 9), np.nan),
            np.zeros(n_imu, np.bool_),
            np.full((n_fpv, n_imu if n_fpv else 0, 6, 6), np.nan),
        )
        rows = (
            np.zeros(n_meas, np.int64),
            np.full((n_rec, n_meas, 6), np.nan),
            np.full((n_rec, n_meas, 6), np.nan),
            np.full((n_rec, n_meas), np.nan),
            np.full((n_rec, n_meas), np.nan),
            np.zeros((n_rec, n_meas), np.bool_),
        )
        sums = np.zeros(n_tun)
        counts = np.zeros(layout.N_COUNTS, np.int64)
        counts_n = np.zeros((layout.N_COUNTS, n_tun), np.int64)
        start = time.perf_counter()
        if reprocess:
            run_batch_reprocess_events(
                ip, fp, noise, imu, meas, events, (x0, P0), out, filt, rows, sums, counts, counts_n, capacity
            )
        else:
            run_batch_events(ip, fp, noise, imu, meas, events, (x0, P0), out, rows, sums, counts, counts_n)
        wall_s = time.perf_counter() - start
        if counts[layout.C_STATUS] != layout.STATUS_CAPACITY:
            break
        capacity *= 4  # the bound was wrong for this log: run again with room to spare
    n_rows = int(counts[layout.C_ROWS])
    per: list[FastCounts] = []
    for n in range(n_tun):
        c = counts.copy()
        for k in (layout.C_APPLIED, layout.C_GATED, layout.C_READMITTED, layout.C_REJECTED):
            c[k] = counts_n[k, n]
        per.append(FastCounts(*(int(c[k]) for k in range(len(layout.COUNT_NAMES)))))
    status_codes = counts_n[layout.C_STATUS]
    ok = status_codes == layout.STATUS_OK
    return BatchResult(
        loglik=-0.5 * sums,
        status=tuple(layout.STATUS_NAMES[int(s)] for s in status_codes),
        counts=tuple(per),
        fail_index=np.where(ok, -1, counts_n[layout.C_FAIL_INDEX]),
        fail_t_ns=np.where(ok, 0, counts_n[layout.C_FAIL_T_NS]),
        wall_s=wall_s,
        n_rows=n_rows,
        innov_index=rows[0][:n_rows],
        done=out[2],
        x=out[0] if record else None,
        var=out[1] if record else None,
        pv_cov=out[3] if n_pv else None,
        innov_nu=rows[1][:, :n_rows] if record else None,
        innov_var_nu=rows[2][:, :n_rows] if record else None,
        innov_logdet_s=rows[3][:, :n_rows] if record else None,
        innov_nis=rows[4][:, :n_rows] if record else None,
        innov_accepted=rows[5][:, :n_rows] if record else None,
        filtered_x=filt[0] if record and reprocess else None,
        filtered_var=filt[1] if record and reprocess else None,
        filtered_done=filt[2] if reprocess else None,
        filtered_pv_cov=filt[3] if record and reprocess and keep_pv_cov else None,
    )
