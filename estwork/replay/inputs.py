"""The prepared inputs of a replay: plain arrays in arrival order, for any backend to consume."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from estwork.filters.base import ImuSample, Measurement, SensorModel
from estwork.io.log import Log
from estwork.io.schema import POSE_VAR_COLUMNS
from estwork.typing import FloatArray

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["EVENT_IMU", "EVENT_MEASUREMENT", "ReplayInputs", "arrival_order", "prepare_inputs"]

EVENT_IMU = 0
"""``event_kind`` of an IMU sample."""
EVENT_MEASUREMENT = 1
"""``event_kind`` of a measurement."""

IntArray = NDArray[np.int64]


@dataclass(frozen=True, slots=True)
class ReplayInputs:
    """IMU samples, measurements and their order of arrival, as arrays.

    Attributes:
        source: Where the log came from (for messages).
        imu_t_ns: IMU stamps [ns], shape (N,).
        imu_t_recv_ns: IMU arrival times [ns], shape (N,).
        omega_b: Gyro ω_wb_b [rad/s], shape (N, 3).
        f_b: Specific force f_b [m/s²], shape (N, 3).
        q_wb: IMU orientation output R_wb (x, y, z, w), shape (N, 4), or None.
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
    """

    source: str
    imu_t_ns: IntArray
    imu_t_recv_ns: IntArray
    omega_b: FloatArray
    f_b: FloatArray
    q_wb: FloatArray | None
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
        """IMU sample ``i``."""
        q = self.q_wb
        return ImuSample(int(self.imu_t_ns[i]), self.omega_b[i], self.f_b[i], None if q is None else q[i])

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
        )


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


def _rows(frame: pd.DataFrame, columns: tuple[str, ...]) -> FloatArray:
    """Columns of a frame as one C-contiguous float64 array, shape (N, len(columns)), in one copy.

    ``frame[list].to_numpy()`` of a frame's column blocks is column-major, and the compiled
    backend would copy it once more into row-major order.
    """
    return np.column_stack([frame[c].to_numpy(dtype=np.float64) for c in columns])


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
    t_imu = imu.index.to_numpy().astype(np.int64)
    recv_imu = imu["t_recv_ns"].to_numpy().astype(np.int64)
    t_meas, recv_meas, p_ws, q_ws, meas_var, meas_sensor = _pose_arrays(log, sensors, offsets_ns)
    kind, index = arrival_order(t_imu, recv_imu, t_meas, recv_meas)
    return ReplayInputs(
        source=str(log.meta.source),
        imu_t_ns=t_imu,
        imu_t_recv_ns=recv_imu,
        omega_b=_rows(imu, ("wx", "wy", "wz")),
        f_b=_rows(imu, ("ax", "ay", "az")),
        q_wb=_rows(imu, ("qx", "qy", "qz", "qw")) if log.has_orientation else None,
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
