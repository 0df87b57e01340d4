"""Typed entry points of the compiled replay kernels.

:func:`run_fast` replays prepared arrays (:class:`FastInputs`) through the compiled
``ekf``, ``eskf``, ``ukf`` or ``ukf-eskf`` with ``naive``, ``drop`` or ``reprocess`` and returns plain arrays
(:class:`FastResult`); :func:`estwork.fast.frames.to_frames` turns them into the
engine's frames.  The numbers equal the filterpy replay's to 1e-9.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from estwork.errors import FilterError, OosmError
from estwork.fast import layout
from estwork.fast.loop import history_capacity, run_events
from estwork.fast.sigma import merwe_scale, sigma_workspace
from estwork.filters.common import sensor_extrinsics
from estwork.filters.tuning import Tuning
from estwork.typing import BoolArray, FloatArray, FloatColumns, IntArray

__all__ = [
    "FAST_FILTERS",
    "FAST_STRATEGIES",
    "FastCounts",
    "FastInputs",
    "FastResult",
    "event_order",
    "has_kernel",
    "kernel_names",
    "measurement_variances",
    "run_fast",
    "vector_columns",
    "vector_rows",
]

FAST_FILTERS: tuple[str, ...] = ("ekf", "eskf", "ukf", "ukf-eskf")
"""Filters with a compiled kernel."""
FAST_STRATEGIES: tuple[str, ...] = ("naive", "drop", "reprocess")
"""Delay strategies the kernels run."""

_MODELS = {
    "ekf": layout.MODEL_EKF,
    "eskf": layout.MODEL_ESKF,
    "ukf": layout.MODEL_UKF,
    "ukf-eskf": layout.MODEL_UKF_ESKF,
}
_INS = (layout.MODEL_ESKF, layout.MODEL_UKF_ESKF)  # nominal state with a quaternion at x[6:10]
_NEEDS_ORIENTATION = ("ekf", "ukf")  # the IMU attitude is an input
_STRATEGIES = {
    "naive": layout.STRATEGY_NAIVE,
    "drop": layout.STRATEGY_DROP,
    "reprocess": layout.STRATEGY_REPROCESS,
}
_OPTIONS = {"naive": (), "drop": ("tolerance_s",), "reprocess": ("horizon_s",)}


def has_kernel(filter_name: str, strategy: str) -> bool:
    """Whether ``--backend fast`` (or ``auto``) can run this filter with this strategy."""
    return filter_name in _MODELS and strategy in _STRATEGIES


def kernel_names(filter_name: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """``(state_names, cov_names)`` of a kernel's outputs, as the filterpy filter names them."""
    if filter_name not in _MODELS:
        msg = f"no compiled kernel for filter {filter_name!r}; kernels exist for {list(FAST_FILTERS)}"
        raise FilterError(msg)
    from estwork.filters.registry import default_tuning, make_filter  # the layout is the filter's own

    filt = make_filter(filter_name, default_tuning(filter_name))
    return filt.state_names, filt.cov_names


@dataclass(frozen=True, slots=True)
class FastInputs:
    """The arrays of one replay, in the engine's layout.

    Attributes:
        t_imu_ns: IMU stamps [ns], strictly increasing, shape (N,).
        t_recv_imu_ns: IMU arrivals [ns], shape (N,); must not decrease (IMU in stamp order).
        omega_b: Gyro ω_wb_b [rad/s]: the columns ``(wx, wy, wz)``, each (N,), which the kernel
            reads in place when they are contiguous float64 (a log's columns are); or shape (N, 3).
        f_b: Specific force [m/s²]: the columns ``(ax, ay, az)``, each (N,); or shape (N, 3).
        q_wb: IMU orientation: the columns ``(qx, qy, qz, qw)``, each (N,), or shape (N, 4); or
            None (``ekf`` needs it).
        t_meas_ns: Measurement stamps [ns], shape (M,).
        t_recv_meas_ns: Measurement arrivals [ns], shape (M,).
        p_ws: Measured sensor positions [m], shape (M, 3).
        q_ws: Measured sensor orientations (x, y, z, w), shape (M, 4), or None (position only).
        var: The message variances present (``var_px … var_rz`` in that order, the columns the
            log has), shape (M, c), or None.
        first: Index of the IMU sample the filter starts at.
        x0: Initial state in the filter's ``state_names`` layout, shape (nx,).
        P0: Initial covariance, shape (np, np).
        truth_p: Truth position at the IMU stamps [m], shape (N, 3), NaN rows without truth, or None.
        truth_v: Truth velocity at the IMU stamps [m/s], shape (N, 3), like ``truth_p``.
        event_kind: Arrival-ordered events, 0 IMU / 1 measurement, shape (N + M,), or None to
            compute with :func:`event_order`.
        event_index: Index of each event in its stream, shape (N + M,), or None.
        stamp_var: Position variance of each measurement from its stamp's jitter [m²],
            shape (M, 3), added to its R (:func:`estwork.replay.inputs.stamp_variances`), or None.
        x0_unit: The quaternion of ``x0`` is the filter's own, as ``initialize`` normalised it
            (taken from an initialised filter): used as it is, not normalised again.
    """

    t_imu_ns: IntArray
    t_recv_imu_ns: IntArray
    omega_b: FloatColumns | FloatArray
    f_b: FloatColumns | FloatArray
    q_wb: FloatColumns | FloatArray | None
    t_meas_ns: IntArray
    t_recv_meas_ns: IntArray
    p_ws: FloatArray
    q_ws: FloatArray | None
    var: FloatArray | None
    first: int
    x0: FloatArray
    P0: FloatArray
    truth_p: FloatArray | None = None
    truth_v: FloatArray | None = None
    event_kind: IntArray | None = None
    event_index: IntArray | None = None
    stamp_var: FloatArray | None = None
    x0_unit: bool = False


@dataclass(frozen=True, slots=True)
class FastCounts:
    """What happened to the IMU samples and the measurements (the engine's ``stats`` counts)."""

    imu_steps: int
    updates_applied: int
    updates_gated: int
    updates_dropped: int
    updates_too_late: int
    reprocessed_steps: int
    gate_readmissions: int
    gate_rejections: int


@dataclass(frozen=True, slots=True)
class FastResult:
    """Outputs of one compiled replay (rows of IMU steps that were not recorded are NaN).

    Attributes:
        x: Online state per IMU step (eskf quaternion with ``qw ≥ 0``), shape (N, nx).
        var: Online covariance diagonal per IMU step, shape (N, np).
        nees_pv: Position+velocity NEES against truth, NaN without truth, shape (N,).
        done: Which IMU steps were recorded, shape (N,).
        pv_cov: Position/velocity covariance per IMU step [m², m²/s, m²/s²], shape (N, 6, 6), when kept.
        filtered_x: ``reprocess``: delay-compensated state per IMU step, shape (N, nx); else None.
        filtered_var: Its covariance diagonal, shape (N, np); else None.
        filtered_done: Which IMU steps have a delay-compensated state, shape (N,); else None.
        filtered_pv_cov: Their position/velocity covariance [m², m²/s, m²/s²], shape (N, 6, 6),
            when kept; else None.
        innov_index: Measurement index of each update, in the order they were made, shape (R,).
        innov_nu: Innovations ν, NaN-padded to 6 [m, rad], shape (R, 6).
        innov_var_nu: Diagonal of the innovation covariance S, NaN-padded to 6, shape (R, 6).
        innov_logdet_s: Natural log of det S (NaN where S was not positive definite), shape (R,).
        innov_nis: NIS of each update, shape (R,).
        innov_accepted: Whether each update was applied (False when gated), shape (R,).
        innov_dim: Residual size (3 or 6).
        counts: The counts.
        status: ``ok`` or what stopped the replay (``state_not_finite``, ``covariance_not_finite``,
            ``covariance_negative``, ``singular_innovation_covariance``).
        fail_index: IMU index of the step that failed (-1 when a measurement event failed or ok).
        fail_t_ns: Filter time of the failure [ns] (0 when ok).
        wall_s: Time in the compiled loop [s], every run of it included (a log whose history
            outgrew its bound, or a restore of a light step, runs it again).
    """

    x: FloatArray
    var: FloatArray
    nees_pv: FloatArray
    done: BoolArray
    pv_cov: FloatArray | None
    filtered_x: FloatArray | None
    filtered_var: FloatArray | None
    filtered_done: BoolArray | None
    filtered_pv_cov: FloatArray | None
    innov_index: IntArray
    innov_nu: FloatArray
    innov_var_nu: FloatArray
    innov_logdet_s: FloatArray
    innov_nis: FloatArray
    innov_accepted: BoolArray
    innov_dim: int
    counts: FastCounts
    status: str
    fail_index: int
    fail_t_ns: int
    wall_s: float


def event_order(
    t_imu_ns: IntArray, t_recv_imu_ns: IntArray, t_meas_ns: IntArray, t_recv_meas_ns: IntArray
) -> tuple[IntArray, IntArray]:
    """Events in arrival order, IMU before measurement on ties, then by stamp (the engine's sort).

    Returns:
        ``(kind, index)``: 0 IMU / 1 measurement, and the index in its stream, each (N + M,).
    """
    n_imu, n_meas = len(t_imu_ns), len(t_meas_ns)
    recv = np.concatenate([t_recv_imu_ns, t_recv_meas_ns]).astype(np.int64)
    kind = np.concatenate([np.zeros(n_imu, np.int64), np.ones(n_meas, np.int64)])
    stamp = np.concatenate([t_imu_ns, t_meas_ns]).astype(np.int64)
    idx = np.concatenate([np.arange(n_imu, dtype=np.int64), np.arange(n_meas, dtype=np.int64)])
    order = np.lexsort((stamp, kind, recv))
    return kind[order], idx[order]


def _read_only(a: NDArray[Any]) -> NDArray[Any]:
    """A read-only view of ``a``: the kernel is compiled for read-only inputs, whatever their source."""
    view = a.view()
    view.flags.writeable = False
    return view


def vector_columns(vectors: FloatColumns | FloatArray | None, n: int, k: int) -> FloatColumns:
    """The ``k`` components of ``n`` vectors as the kernel reads them: ``k`` read-only (N,) float64 arrays.

    Args:
        vectors: ``k`` columns, each (n,) (used in place when contiguous float64, else
            copied), an (n, k) array (its columns copied), or None (zeros).
        n: Number of vectors.
        k: Their size.

    Returns:
        The columns, C-contiguous and read-only.

    Raises:
        ValueError: The shapes are not ``k`` columns of ``n`` or (n, k).
    """
    if vectors is None:
        zeros = _read_only(np.zeros(n))
        return (zeros,) * k
    if isinstance(vectors, tuple):
        columns = tuple(np.ascontiguousarray(c, dtype=np.float64) for c in vectors)
    else:
        rows = np.asarray(vectors, dtype=np.float64)
        if rows.ndim != 2 or rows.shape[1] != k:
            msg = f"expected vectors of shape ({n}, {k}), got {rows.shape}"
            raise ValueError(msg)
        columns = tuple(np.ascontiguousarray(rows[:, j]) for j in range(k))
    if len(columns) != k or any(c.shape != (n,) for c in columns):
        msg = f"expected {k} columns of shape ({n},), got {[c.shape for c in columns]}"
        raise ValueError(msg)
    return tuple(_read_only(c) for c in columns)


def vector_rows(vectors: FloatColumns | FloatArray) -> FloatArray:
    """Vectors given as columns or rows (see :class:`FastInputs`) as one C-contiguous (N, k) float64 array."""
    if isinstance(vectors, tuple):
        return np.column_stack([np.asarray(c, dtype=np.float64) for c in vectors])
    return np.ascontiguousarray(vectors, dtype=np.float64)


def measurement_variances(
    var: FloatArray | None, tuning: Tuning, n_meas: int, dim: int, stamp_var: FloatArray | None = None
) -> FloatArray:
    """Per-measurement R diagonal, as :func:`estwork.filters.common.measurement_R` chooses it.

    Args:
        var: Message variances (the columns present, in ``var_px … var_rz`` order), (M, c), or None.
        tuning: Its ``measurement`` block.
        n_meas: M.
        dim: Residual size, 3 (position) or 6 (pose).
        stamp_var: Position variances from the stamps' jitter [m²], (M, 3), added; or None.

    Returns:
        Variances [m², rad²], shape (M, 6) (columns past ``dim`` unused).
    """
    m = tuning.measurement
    default = [m.position_std_m**2] * 3 + [m.orientation_std_rad**2] * 3
    out = np.tile(np.asarray(default, dtype=np.float64), (n_meas, 1))
    if m.use_message_covariance and var is not None and var.shape[1] >= dim:
        own = np.asarray(var[:, :dim], dtype=np.float64)
        ok = np.all(own > 0, axis=1)
        out[ok, :dim] = own[ok]
    if stamp_var is not None:
        out[:, :3] += np.asarray(stamp_var, dtype=np.float64)
    return out


def _none_nan(v: float | None) -> float:
    return math.nan if v is None else float(v)


def _float_params(tuning: Tuning, with_gate: bool) -> FloatArray:
    proc = tuning.process
    fp = np.zeros(layout.N_FP)
    p_bs, q_bs = sensor_extrinsics(tuning)
    fp[layout.FP_GRAVITY] = float(tuning.gravity_mps2)
    fp[layout.FP_P_BS : layout.FP_P_BS + 3] = p_bs
    fp[layout.FP_Q_BS : layout.FP_Q_BS + 4] = q_bs
    step = proc.position_step_var_m2 is not None or proc.velocity_step_var_m2ps2 is not None
    fp[layout.FP_KIN_STEP] = 1.0 if step else 0.0
    fp[layout.FP_Q_PP] = proc.position_step_var_m2 or 0.0
    fp[layout.FP_Q_VV] = proc.velocity_step_var_m2ps2 or 0.0
    fp[layout.FP_S2_ACC] = proc.accel_noise_density_mps2_per_rthz**2
    fp[layout.FP_BA_STEP] = _none_nan(proc.accel_bias_step_var_m2ps4)
    fp[layout.FP_BA_D2] = proc.accel_bias_rw_mps3_per_rthz * proc.accel_bias_rw_mps3_per_rthz
    fp[layout.FP_TH_STEP] = _none_nan(proc.attitude_step_var_rad2)
    fp[layout.FP_TH_D2] = proc.gyro_noise_density_radps_per_rthz * proc.gyro_noise_density_radps_per_rthz
    fp[layout.FP_BG_STEP] = _none_nan(proc.gyro_bias_step_var_rad2ps2)
    fp[layout.FP_BG_D2] = proc.gyro_bias_rw_radps2_per_rthz * proc.gyro_bias_rw_radps2_per_rthz
    fp[layout.FP_GATE_GAP_S] = tuning.gate.max_gap_s
    fp[layout.FP_FORCE_ALIGNED] = 1.0 if tuning.imu_orientation == "force_aligned" else 0.0
    if with_gate:
        from scipy.stats import chi2  # only when gating: scipy.stats is slow to import

        fp[layout.FP_GATE_THR3] = float(chi2.ppf(tuning.gate.probability, 3))
        fp[layout.FP_GATE_THR6] = float(chi2.ppf(tuning.gate.probability, 6))
    return fp


def _history_capacity(inputs: FastInputs, horizon_ns: int) -> int:
    """Upper bound of the live reprocess entries: stamps within ``horizon + largest IMU gap``."""
    t_imu = _read_only(np.ascontiguousarray(inputs.t_imu_ns[inputs.first :], dtype=np.int64))
    t_meas = np.sort(np.asarray(inputs.t_meas_ns, dtype=np.int64))
    return history_capacity(t_imu, t_meas, horizon_ns)


def _nan_rows(done: BoolArray, *arrays: FloatArray) -> None:
    """Rows the kernel did not record (``done`` False) set to NaN; the kernel writes every other row."""
    if not bool(done.all()):
        for a in arrays:
            a[~done] = np.nan


def _strategy_options(strategy: str, options: Mapping[str, float] | None) -> tuple[int, int]:
    opts = dict(options or {})
    unknown = sorted(set(opts) - set(_OPTIONS[strategy]))
    if unknown:
        msg = f"strategy {strategy!r} takes {list(_OPTIONS[strategy])}, not {unknown}"
        raise TypeError(msg)
    tolerance_ns = round(float(opts.get("tolerance_s", 0.02)) * 1e9)
    horizon_s = float(opts.get("horizon_s", 2.0))
    if strategy == "reprocess" and not horizon_s > 0:
        msg = f"reprocess horizon must be positive, got {horizon_s} s"
        raise OosmError(msg)
    return tolerance_ns, round(horizon_s * 1e9)


def _check_inputs(filter_name: str, strategy: str, inputs: FastInputs) -> None:
    if not has_kernel(filter_name, strategy):
        msg = (
            f"no compiled kernel for {filter_name!r} with {strategy!r}; kernels: {list(FAST_FILTERS)} × "
            f"{list(FAST_STRATEGIES)}"
        )
        raise FilterError(msg)
    if filter_name in _NEEDS_ORIENTATION and inputs.q_wb is None:
        msg = (
            f"filter {filter_name!r} takes the attitude from the IMU's orientation output; these IMU samples "
            "have none"
        )
        raise FilterError(msg)
    if len(inputs.t_imu_ns) > 1 and np.any(np.diff(inputs.t_recv_imu_ns) < 0):
        msg = "the compiled kernels need IMU samples that arrive in stamp order; use the filterpy backend"
        raise ValueError(msg)
    if not 0 <= inputs.first < len(inputs.t_imu_ns):
        msg = f"first IMU index {inputs.first} outside 0..{len(inputs.t_imu_ns) - 1}"
        raise ValueError(msg)


def run_fast(
    filter_name: str,
    strategy: str,
    inputs: FastInputs,
    tuning: Tuning,
    *,
    strategy_options: Mapping[str, float] | None = None,
    keep_pv_cov: bool = False,
    carry_corrections: bool = True,
    light_history: bool = True,
) -> FastResult:
    """Replay prepared arrays through a compiled kernel.

    Args:
        filter_name: ``ekf``, ``eskf``, ``ukf`` or ``ukf-eskf``.
        strategy: ``naive``, ``drop`` or ``reprocess``.
        inputs: The arrays (initial state and event order as the engine makes them).
        tuning: Process and measurement noise, sensor extrinsics, gravity, gate.
        strategy_options: ``tolerance_s`` (drop, default 0.02) or ``horizon_s`` (reprocess, 2.0).
        keep_pv_cov: Also return the position/velocity covariance block of every step.
        carry_corrections: ``ekf`` + ``reprocess``: carry a late update through the stored steps
            after it (state by ``F…F δx``, covariance by a rank-3 downdate) where that equals
            re-running them; False re-runs every step (the same numbers to rounding).  A
            ``force_aligned`` IMU orientation always re-runs.
        light_history: ``reprocess``: only the steps that a late measurement can restore (the
            last one at or before each measurement stamp, and the first) keep their state and
            covariance in the history; the others keep their attitude input and time, and their
            state and variances are their delay-compensated outputs (where a carried correction
            moves them).  False keeps every step (the same numbers, bit for bit).

    Returns:
        The outputs; ``status`` says whether the filter diverged (the engine raises then).

    Raises:
        FilterError: No kernel for this filter and strategy, or ``ekf``/``ukf`` without IMU orientation.
        OosmError: A non-positive horizon.
        TypeError: An option the strategy does not take.
        ValueError: IMU samples out of stamp order, or ``first`` out of range.
    """
    _check_inputs(filter_name, strategy, inputs)
    tolerance_ns, horizon_ns = _strategy_options(strategy, strategy_options)
    model = _MODELS[filter_name]
    n_imu, n_meas = len(inputs.t_imu_ns), len(inputs.t_meas_ns)
    full = model in _INS and inputs.q_ws is not None
    dim = 6 if full else 3
    x0 = np.array(inputs.x0, dtype=np.float64)
    if model in _INS and not inputs.x0_unit:
        x0[6:10] /= np.linalg.norm(x0[6:10])  # initialize normalises the quaternion
    P0 = np.array(inputs.P0, dtype=np.float64)
    nx, n_p = len(x0), P0.shape[0]

    ip = np.zeros(layout.N_IP, np.int64)
    ip[layout.IP_MODEL] = model
    ip[layout.IP_STRATEGY] = _STRATEGIES[strategy]
    ip[layout.IP_TOLERANCE_NS] = tolerance_ns
    ip[layout.IP_HORIZON_NS] = horizon_ns
    ip[layout.IP_GATE_ON] = 1 if tuning.gate.enabled else 0
    ip[layout.IP_GATE_MAX_REJECTIONS] = tuning.gate.max_rejections
    ip[layout.IP_FIRST] = inputs.first
    ip[layout.IP_POSE_ORIENTATION] = 1 if full else 0
    # the carried correction applies F's bias blocks as R: a force-aligned orientation re-runs
    carry = carry_corrections and tuning.imu_orientation == "attitude"
    ip[layout.IP_CARRY] = 1 if carry else 0
    ip[layout.IP_LIGHT] = 1 if light_history else 0
    fp = _float_params(tuning, tuning.gate.enabled)
    ws = None
    if model in (layout.MODEL_UKF, layout.MODEL_UKF_ESKF):
        fp[layout.FP_UKF_SCALE] = merwe_scale(n_p, tuning.ukf_alpha, tuning.ukf_kappa)
        ws = sigma_workspace(n_p, dim, tuning.ukf_alpha, tuning.ukf_beta, tuning.ukf_kappa)

    def f64(a: FloatArray | None, shape: tuple[int, int]) -> FloatArray:
        return np.zeros(shape) if a is None else np.ascontiguousarray(a, dtype=np.float64)

    imu = (  # the log's columns read in place: no copy of the IMU stream next to the outputs
        _read_only(np.ascontiguousarray(inputs.t_imu_ns, dtype=np.int64)),
        vector_columns(inputs.omega_b, n_imu, 3),
        vector_columns(inputs.f_b, n_imu, 3),
        vector_columns(inputs.q_wb, n_imu, 4),
    )
    meas = (
        np.ascontiguousarray(inputs.t_meas_ns, dtype=np.int64),
        np.ascontiguousarray(inputs.t_recv_meas_ns, dtype=np.int64),
        f64(inputs.p_ws, (n_meas, 3)).reshape(n_meas, 3),
        f64(inputs.q_ws, (n_meas, 4)).reshape(n_meas, 4),
        measurement_variances(inputs.var, tuning, n_meas, dim, inputs.stamp_var),
    )
    if inputs.event_kind is None or inputs.event_index is None:
        kind, index = event_order(
            inputs.t_imu_ns, inputs.t_recv_imu_ns, inputs.t_meas_ns, inputs.t_recv_meas_ns
        )
    else:
        kind, index = inputs.event_kind, inputs.event_index
    events = (np.ascontiguousarray(kind, dtype=np.int64), np.ascontiguousarray(index, dtype=np.int64))
    has_truth = np.zeros(n_imu, dtype=np.bool_)
    truth_p, truth_v = np.zeros((0, 3)), np.zeros((0, 3))  # read only where has_truth
    if inputs.truth_p is not None and inputs.truth_v is not None:
        truth_p = f64(inputs.truth_p, (n_imu, 3))
        truth_v = f64(inputs.truth_v, (n_imu, 3))
        has_truth = np.all(np.isfinite(truth_p), axis=1) & np.all(np.isfinite(truth_v), axis=1)
    reprocess = strategy == "reprocess"
    capacity = _history_capacity(inputs, horizon_ns) if reprocess else 1
    n_f = n_imu if reprocess else 0
    wall_s = 0.0
    while True:
        # the large per-step outputs are written once, by the kernel (NaN rows filled after)
        out = (
            np.empty((n_imu, nx)),
            np.empty((n_imu, n_p)),
            np.full(n_imu, np.nan),
            np.zeros(n_imu, np.bool_),
            np.empty((n_imu if keep_pv_cov else 0, 6, 6)),
        )
        filt = (
            np.empty((n_f, nx)),
            np.empty((n_f, n_p)),
            np.zeros(n_f, np.bool_),
            np.empty((n_f if keep_pv_cov else 0, 6, 6)),
        )
        rows = (
            np.zeros(n_meas, np.int64),
            np.full((n_meas, 6), np.nan),
            np.full((n_meas, 6), np.nan),
            np.full(n_meas, np.nan),
            np.full(n_meas, np.nan),
            np.zeros(n_meas, np.bool_),
        )
        counts = np.zeros(layout.N_COUNTS, np.int64)
        start = time.perf_counter()
        run_events(
            ip,
            fp,
            imu,
            meas,
            events,
            (x0, P0),
            (truth_p, truth_v, has_truth),
            out,
            filt,
            rows,
            counts,
            capacity,
            ws,
        )
        wall_s += time.perf_counter() - start
        if counts[layout.C_STATUS] == layout.STATUS_CAPACITY:
            capacity *= 4  # the bound was wrong for this log: run again with room to spare
        elif counts[layout.C_STATUS] == layout.STATUS_LIGHT:
            ip[layout.IP_LIGHT] = 0  # a restore reached a step kept light: run again keeping all
        else:
            break
    _nan_rows(out[3], out[0], out[1], *((out[4],) if keep_pv_cov else ()))
    _nan_rows(filt[2], filt[0], filt[1], *((filt[3],) if keep_pv_cov else ()))
    n_rows = int(counts[layout.C_ROWS])
    status = int(counts[layout.C_STATUS])
    return FastResult(
        x=out[0],
        var=out[1],
        nees_pv=out[2],
        done=out[3],
        pv_cov=out[4] if keep_pv_cov else None,
        filtered_x=filt[0] if reprocess else None,
        filtered_var=filt[1] if reprocess else None,
        filtered_done=filt[2] if reprocess else None,
        filtered_pv_cov=filt[3] if reprocess and keep_pv_cov else None,
        innov_index=rows[0][:n_rows],
        innov_nu=rows[1][:n_rows],
        innov_var_nu=rows[2][:n_rows],
        innov_logdet_s=rows[3][:n_rows],
        innov_nis=rows[4][:n_rows],
        innov_accepted=rows[5][:n_rows],
        innov_dim=dim,
        counts=FastCounts(*(int(counts[k]) for k in range(len(layout.COUNT_NAMES)))),
        status=layout.STATUS_NAMES[status],
        fail_index=int(counts[layout.C_FAIL_INDEX]) if status != layout.STATUS_OK else -1,
        fail_t_ns=int(counts[layout.C_FAIL_T_NS]),
        wall_s=wall_s,
    )
