"""The prepared inputs of a replay: plain arrays in arrival order, for any backend to consume."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from estwork.filters.base import ImuSample, Measurement, SensorModel
from estwork.io.log import Log
from estwork.io.schema import POSE_VAR_COLUMNS, frame_columns
from estwork.typing import FloatArray, FloatColumns

__all__ = [
    "EVENT_IMU",
    "EVENT_MEASUREMENT",
    "STAMP_VELOCITY_BASELINE_S",
    "ReplayInputs",
    "arrival_order",
    "prepare_inputs",
    "stamp_variances",
    "with_stamp_jitter",
]

EVENT_IMU = 0
"""``event_kind`` of an IMU sample."""
EVENT_MEASUREMENT = 1
"""``event_kind`` of a measurement."""

IntArray = NDArray[np.int64]


@dataclass(frozen=True, slots=True)
class ReplayInputs:
    """IMU samples, measurements and their order of arrival, as arrays.

    The IMU stamps and vectors are the log's own arrays, not copies (read-only where the
    log's frame makes them so): a long log's IMU stream is not held twice during a replay.

    Attributes:
        source: Where the log came from (for messages).
        imu_t_ns: IMU stamps [ns], shape (N,).
        imu_t_recv_ns: IMU arrival times [ns], shape (N,).
        omega_b: Gyro ω_wb_b [rad/s], the columns ``(wx, wy, wz)``, each shape (N,).
        f_b: Specific force f_b [m/s²], the columns ``(ax, ay, az)``, each shape (N,).
        q_wb: IMU orientation output R_wb, the columns ``(qx, qy, qz, qw)``, each shape (N,), or None.
        meas_t_ns: Measurement stamps [ns], shape (M,).
        meas_t_recv_ns: Measurement arrival times [ns], shape (M,).
        p_ws: Measured sensor positions [m], shape (M, 3).
        q_ws: Measured sensor orientations (x, y, z, w), shape (M, 4), or None.
        meas_var: Message variances ``var_px …`` [m², rad²], shape (M, k), or None.
        first: Index of the IMU sample the filter starts at.
        event_kind: ``EVENT_IMU`` or ``EVENT_MEASUREMENT`` per event in arrival order, shape (N + M,).
        event_index: Index into the IMU or measurement arrays per event, shape (N + M,).
        meas_sensor: Index into ``sensors`` of each measurement, shape (M,) (zeros for one sensor).
        sensors: The measurement model of each pose sensor, attached to every measurement;
            empty for a log with one sensor and no ``[[sensors]]`` table (the filter's
            tuning is the model then).  Rows of ``q_ws`` of a position-only sensor are NaN.
        meas_stamp_var: Position variance of each measurement from its stamp's jitter
            (:func:`stamp_variances`) [m²], shape (M, 3), or None.
    """

    source: str
    imu_t_ns: IntArray
    imu_t_recv_ns: IntArray
    omega_b: FloatColumns
    f_b: FloatColumns
    q_wb: FloatColumns | None
    meas_t_ns: IntArray
    meas_t_recv_ns: IntArray
    p_ws: FloatArray
    q_ws: FloatArray | None
    meas_var: FloatArray | None
    first: int
    event_kind: IntArray
    event_index: IntArray
    meas_sensor: IntArray | None = None
    sensors: tuple[SensorModel, ...] = ()
    meas_stamp_var: FloatArray | None = None

    @property
    def t0_ns(self) -> int:
        """Stamp the filter starts at [ns]."""
        return int(self.imu_t_ns[self.first])

    @property
    def n_imu(self) -> int:
        """Number of IMU samples."""
        return len(self.imu_t_ns)

    @property
    def n_sensors(self) -> int:
        """Number of pose sensors (1 when ``sensors`` is empty)."""
        return max(len(self.sensors), 1)

    @property
    def n_meas(self) -> int:
        """Number of measurements."""
        return len(self.meas_t_ns)

    def imu_sample(self, i: int) -> ImuSample:
        """IMU sample ``i`` (its vectors as arrays of shape (3,) and (4,))."""
        q = self.q_wb
        return ImuSample(
            int(self.imu_t_ns[i]),
            np.array([c[i] for c in self.omega_b]),
            np.array([c[i] for c in self.f_b]),
            None if q is None else np.array([c[i] for c in q]),
        )

    def imu_rows(self) -> tuple[FloatArray, FloatArray, FloatArray | None]:
        """``omega_b`` (N, 3), ``f_b`` (N, 3) and ``q_wb`` (N, 4) or None, as new row-major arrays."""
        q = self.q_wb
        q_rows = None if q is None else np.column_stack(q)
        return np.column_stack(self.omega_b), np.column_stack(self.f_b), q_rows

    def measurement(self, j: int) -> Measurement:
        """Measurement ``j``."""
        q, var = self.q_ws, self.meas_var
        q_j = None if q is None or np.isnan(q[j, 3]) else q[j]  # NaN: a position-only sensor
        sensor = None
        if self.sensors:
            sensor = self.sensors[0 if self.meas_sensor is None else int(self.meas_sensor[j])]
        return Measurement(
            int(self.meas_t_ns[j]),
            int(self.meas_t_recv_ns[j]),
            self.p_ws[j],
            q_j,
            None if var is None else var[j],
            sensor,
            None if self.meas_stamp_var is None else self.meas_stamp_var[j],
        )

    def measurements(self) -> list[Measurement]:
        """Every measurement, as :meth:`measurement` makes each (built in one pass)."""
        m = self.n_meas
        q, var, stamp_var = self.q_ws, self.meas_var, self.meas_stamp_var
        oriented = [False] * m if q is None else (~np.isnan(q[:, 3])).tolist()  # NaN: position only
        if self.sensors:
            which = [0] * m if self.meas_sensor is None else self.meas_sensor.tolist()
            sensors: list[SensorModel | None] = [self.sensors[k] for k in which]
        else:
            sensors = [None] * m
        none: list[None] = [None] * m
        q_rows = none if q is None else list(q)
        var_rows = none if var is None else list(var)
        stamp_rows = none if stamp_var is None else list(stamp_var)
        return [
            Measurement(t, recv, p, q_j if has_q else None, v, sensor, sv)
            for t, recv, p, q_j, has_q, v, sensor, sv in zip(
                self.meas_t_ns.tolist(),
                self.meas_t_recv_ns.tolist(),
                list(self.p_ws),
                q_rows,
                oriented,
                var_rows,
                sensors,
                stamp_rows,
                strict=True,
            )
        ]


def _pose_arrays(
    log: Log, sensors: tuple[SensorModel, ...], offsets_ns: tuple[int, ...]
) -> tuple[IntArray, IntArray, FloatArray, FloatArray | None, FloatArray | None, IntArray]:
    """Stamps, arrivals, positions, orientations, variances and sensor index of every pose stream."""
    frames = [s.frame for s in log.pose_streams] if sensors else [log.pose]
    var_cols = [c for c in POSE_VAR_COLUMNS if any(c in f.columns for f in frames)]
    oriented = any("qw" in f.columns for f in frames)
    t, recv, p, q, var, which = [], [], [], [], [], []
    for i, f in enumerate(frames):
        n = len(f)
        t.append(f.index.to_numpy().astype(np.int64) + (offsets_ns[i] if offsets_ns else 0))
        recv.append(f["t_recv_ns"].to_numpy().astype(np.int64))
        p.append(f[["px", "py", "pz"]].to_numpy(dtype=np.float64))
        q.append(
            f[["qx", "qy", "qz", "qw"]].to_numpy(dtype=np.float64)
            if "qw" in f.columns
            else np.full((n, 4), np.nan)
        )
        var.append(
            np.column_stack(
                [f[c].to_numpy(dtype=np.float64) if c in f.columns else np.full(n, np.nan) for c in var_cols]
            )
            if var_cols
            else np.zeros((n, 0))
        )
        which.append(np.full(n, i, np.int64))
    return (
        np.concatenate(t),
        np.concatenate(recv),
        np.concatenate(p) if p else np.zeros((0, 3)),
        np.concatenate(q) if oriented else None,
        np.concatenate(var) if var_cols else None,
        np.concatenate(which),
    )


def arrival_order(
    t_imu_ns: IntArray, recv_imu_ns: IntArray, t_meas_ns: IntArray, recv_meas_ns: IntArray
) -> tuple[IntArray, IntArray]:
    """Events sorted by arrival, an IMU sample before a measurement on ties, equal kinds by stamp.

    The order of ``np.lexsort((stamp, kind, recv))`` over the concatenated streams (ties
    beyond that in input order).  IMU samples that already arrive in stamp order (the
    usual case) are merged with the sorted measurements instead of sorted again.

    Args:
        t_imu_ns: IMU stamps [ns], shape (N,).
        recv_imu_ns: IMU arrivals [ns], shape (N,).
        t_meas_ns: Measurement stamps [ns], shape (M,).
        recv_meas_ns: Measurement arrivals [ns], shape (M,).

    Returns:
        ``(event_kind, event_index)``, each shape (N + M,).
    """
    n_imu, n_meas = len(t_imu_ns), len(t_meas_ns)
    d_recv, d_t = np.diff(recv_imu_ns), np.diff(t_imu_ns)
    if np.all((d_recv > 0) | ((d_recv == 0) & (d_t > 0))):
        by_arrival = np.lexsort((t_meas_ns, recv_meas_ns))
        at = np.searchsorted(recv_imu_ns, recv_meas_ns[by_arrival], side="right") + np.arange(n_meas)
        kind = np.full(n_imu + n_meas, EVENT_IMU, np.int64)
        kind[at] = EVENT_MEASUREMENT
        index = np.empty(n_imu + n_meas, np.int64)
        index[at] = by_arrival
        index[kind == EVENT_IMU] = np.arange(n_imu, dtype=np.int64)
        return kind, index
    recv = np.concatenate([recv_imu_ns, recv_meas_ns])
    kind = np.concatenate([np.full(n_imu, EVENT_IMU, np.int64), np.full(n_meas, EVENT_MEASUREMENT, np.int64)])
    stamp = np.concatenate([t_imu_ns, t_meas_ns])
    index = np.concatenate([np.arange(n_imu, dtype=np.int64), np.arange(n_meas, dtype=np.int64)])
    order = np.lexsort((stamp, kind, recv))
    return kind[order], index[order]


def prepare_inputs(
    log: Log, first: int = 0, sensors: tuple[SensorModel, ...] = (), offsets_ns: tuple[int, ...] = ()
) -> ReplayInputs:
    """Arrays of a log's IMU and pose streams and their arrival order.

    Events are sorted by arrival (``t_recv_ns``); an IMU sample comes before a
    measurement on ties, and equal kinds by stamp.  With ``sensors`` (one model per
    stream of ``log.pose_streams``) the measurements of every pose sensor are
    interleaved, each carrying its sensor's model.

    Args:
        log: A validated log.
        first: Index of the IMU sample the filter starts at.
        sensors: The measurement models of ``log.pose_streams`` (see
            :func:`estwork.replay.sensors.sensor_models`), or empty: ``log.pose`` only,
            modelled by the filter's tuning.
        offsets_ns: Added to each sensor's stamps [ns] (``[[sensors]] time_offset_s``), one
            per model, or empty.

    Returns:
        The inputs.

    Raises:
        ValueError: ``sensors`` does not pair with ``log.pose_streams``.
    """
    if sensors and len(sensors) != len(log.pose_streams):
        msg = f"{len(sensors)} sensor models for {len(log.pose_streams)} pose streams"
        raise ValueError(msg)
    if offsets_ns and len(offsets_ns) != len(sensors):
        msg = f"{len(offsets_ns)} stamp offsets for {len(sensors)} sensor models"
        raise ValueError(msg)
    imu = log.imu
    t_imu = np.asarray(imu.index.to_numpy(), dtype=np.int64)  # the log's arrays, not copies
    recv_imu = np.asarray(imu["t_recv_ns"].to_numpy(), dtype=np.int64)
    t_meas, recv_meas, p_ws, q_ws, meas_var, meas_sensor = _pose_arrays(log, sensors, offsets_ns)
    kind, index = arrival_order(t_imu, recv_imu, t_meas, recv_meas)
    return ReplayInputs(
        source=str(log.meta.source),
        imu_t_ns=t_imu,
        imu_t_recv_ns=recv_imu,
        omega_b=frame_columns(imu, ("wx", "wy", "wz")),
        f_b=frame_columns(imu, ("ax", "ay", "az")),
        q_wb=frame_columns(imu, ("qx", "qy", "qz", "qw")) if log.has_orientation else None,
        meas_t_ns=t_meas,
        meas_t_recv_ns=recv_meas,
        p_ws=p_ws,
        q_ws=q_ws,
        meas_var=meas_var,
        first=first,
        event_kind=kind,
        event_index=index,
        meas_sensor=meas_sensor,
        sensors=tuple(sensors),
    )


STAMP_VELOCITY_BASELINE_S = 0.2
"""Span [s] over which :func:`stamp_variances` takes a sensor's velocity from its own track."""


def stamp_variances(
    t_ns: IntArray, p_ws: FloatArray, sensor: IntArray | None, stamp_jitter_s: float
) -> FloatArray:
    """Position variance of each measurement from the jitter of its stamp, ``σ_t² v_i²``.

    A position taken at a stamp off by ``δt`` (σ ``stamp_jitter_s``) is off by ``v δt``.
    ``v`` is the sensor's velocity from its own earlier measurements (by stamp), never
    from ``k`` itself (whose error would then set its own variance): with ``i`` the
    previous one and ``j`` the latest at least :data:`STAMP_VELOCITY_BASELINE_S` older than
    ``i`` (else the sensor's first), ``v = (p_i − p_j) / (t_i − t_j)``; the long baseline
    keeps the jitter of the two positions from dominating ``v``.  0 where there is no such
    pair (a sensor's first two measurements).  Only the diagonal of ``σ_t² v vᵀ`` is kept.

    Args:
        t_ns: Measurement stamps [ns], shape (M,).
        p_ws: Measured sensor positions [m], shape (M, 3).
        sensor: Sensor index of each measurement, shape (M,), or None (one sensor).
        stamp_jitter_s: σ_t [s], >= 0.

    Returns:
        Variances [m²] per world axis, shape (M, 3).
    """
    t = np.asarray(t_ns, dtype=np.int64)
    p = np.asarray(p_ws, dtype=np.float64)
    which = np.zeros(len(t), np.int64) if sensor is None else np.asarray(sensor, dtype=np.int64)
    baseline_ns = round(STAMP_VELOCITY_BASELINE_S * 1e9)
    v = np.zeros((len(t), 3))
    for s in np.unique(which):
        rows = np.flatnonzero(which == s)
        rows = rows[np.argsort(t[rows], kind="stable")]
        if len(rows) < 2:
            continue
        ts = t[rows]
        prev = np.arange(len(rows) - 1)  # i of rows[1:]
        back = np.maximum(np.searchsorted(ts, ts[prev] - baseline_ns, side="right") - 1, 0)
        dt_s = (ts[prev] - ts[back]).astype(np.float64) * 1e-9
        ok = dt_s > 0
        v[rows[1:][ok]] = (p[rows[prev[ok]]] - p[rows[back[ok]]]) / dt_s[ok, None]
    out: FloatArray = stamp_jitter_s * stamp_jitter_s * v * v
    return out


def with_stamp_jitter(inputs: ReplayInputs, stamp_jitter_s: float) -> ReplayInputs:
    """``inputs`` whose measurements carry the stamp variances of ``stamp_jitter_s`` (unchanged at 0)."""
    if stamp_jitter_s <= 0:
        return inputs
    var = stamp_variances(inputs.meas_t_ns, inputs.p_ws, inputs.meas_sensor, stamp_jitter_s)
    return replace(inputs, meas_stamp_var=var)
