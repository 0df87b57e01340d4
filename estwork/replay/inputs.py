"""The prepared inputs of a replay: plain arrays in arrival order, for any backend to consume."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from estwork.filters.base import ImuSample, Measurement
from estwork.io.log import Log
from estwork.typing import FloatArray

__all__ = ["EVENT_IMU", "EVENT_MEASUREMENT", "ReplayInputs", "prepare_inputs"]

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

    @property
    def t0_ns(self) -> int:
        """Stamp the filter starts at [ns]."""
        return int(self.imu_t_ns[self.first])

    @property
    def n_imu(self) -> int:
        """Number of IMU samples."""
        return len(self.imu_t_ns)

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
        return Measurement(
            int(self.meas_t_ns[j]),
            int(self.meas_t_recv_ns[j]),
            self.p_ws[j],
            None if q is None else q[j],
            None if var is None else var[j],
        )


def prepare_inputs(log: Log, first: int = 0) -> ReplayInputs:
    """Arrays of a log's IMU and pose streams and their arrival order.

    Events are sorted by arrival (``t_recv_ns``); an IMU sample comes before a
    measurement on ties, and equal kinds by stamp.

    Args:
        log: A validated log.
        first: Index of the IMU sample the filter starts at.

    Returns:
        The inputs.
    """
    imu, pose = log.imu, log.pose
    t_imu = imu.index.to_numpy().astype(np.int64)
    recv_imu = imu["t_recv_ns"].to_numpy().astype(np.int64)
    t_meas = pose.index.to_numpy().astype(np.int64)
    recv_meas = pose["t_recv_ns"].to_numpy().astype(np.int64)
    var_cols = [c for c in ("var_px", "var_py", "var_pz", "var_rx", "var_ry", "var_rz") if c in pose.columns]
    n_imu, n_meas = len(t_imu), len(t_meas)
    recv = np.concatenate([recv_imu, recv_meas])
    kind = np.concatenate([np.full(n_imu, EVENT_IMU, np.int64), np.full(n_meas, EVENT_MEASUREMENT, np.int64)])
    stamp = np.concatenate([t_imu, t_meas])
    index = np.concatenate([np.arange(n_imu, dtype=np.int64), np.arange(n_meas, dtype=np.int64)])
    order = np.lexsort((stamp, kind, recv))
    return ReplayInputs(
        source=str(log.meta.source),
        imu_t_ns=t_imu,
        imu_t_recv_ns=recv_imu,
        omega_b=imu[["wx", "wy", "wz"]].to_numpy(),
        f_b=imu[["ax", "ay", "az"]].to_numpy(),
        q_wb=imu[["qx", "qy", "qz", "qw"]].to_numpy() if log.has_orientation else None,
        meas_t_ns=t_meas,
        meas_t_recv_ns=recv_meas,
        p_ws=pose[["px", "py", "pz"]].to_numpy(),
        q_ws=pose[["qx", "qy", "qz", "qw"]].to_numpy() if log.pose_has_orientation else None,
        meas_var=pose[var_cols].to_numpy() if var_cols else None,
        first=first,
        event_kind=kind[order],
        event_index=index[order],
    )
