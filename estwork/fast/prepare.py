"""The kernel's arrays from a :class:`~estwork.io.Log`, as the replay engine reads it."""

from __future__ import annotations

import numpy as np

from estwork.fast.api import FastInputs, event_order
from estwork.io.log import Log
from estwork.io.schema import frame_columns
from estwork.typing import FloatArray

__all__ = ["VAR_COLUMNS", "inputs_from_log"]

VAR_COLUMNS = ("var_px", "var_py", "var_pz", "var_rx", "var_ry", "var_rz")
"""Message variance columns, in the order the engine reads the ones present."""


def inputs_from_log(
    log: Log,
    *,
    first: int,
    x0: FloatArray,
    P0: FloatArray,
    truth_p: FloatArray | None = None,
    truth_v: FloatArray | None = None,
) -> FastInputs:
    """Pack a log's IMU and pose streams with an initial state for :func:`estwork.fast.api.run_fast`.

    The IMU stamps and vectors are the log's own arrays (columns, not copies).

    Args:
        log: Validated log.
        first: Index of the IMU sample the filter starts at.
        x0: Initial state, shape (nx,).
        P0: Initial covariance, shape (np, np).
        truth_p: Truth position at every IMU stamp [m] (NaN rows without truth), shape (N, 3).
        truth_v: Truth velocity at every IMU stamp [m/s], shape (N, 3).
    """
    imu, pose = log.imu, log.pose
    t_imu = np.asarray(imu.index.to_numpy(), dtype=np.int64)
    recv_imu = np.asarray(imu["t_recv_ns"].to_numpy(), dtype=np.int64)
    t_meas = pose.index.to_numpy().astype(np.int64)
    recv_meas = pose["t_recv_ns"].to_numpy().astype(np.int64)
    var_cols = [c for c in VAR_COLUMNS if c in pose.columns]
    kind, index = event_order(t_imu, recv_imu, t_meas, recv_meas)
    return FastInputs(
        t_imu_ns=t_imu,
        t_recv_imu_ns=recv_imu,
        omega_b=frame_columns(imu, ("wx", "wy", "wz")),
        f_b=frame_columns(imu, ("ax", "ay", "az")),
        q_wb=frame_columns(imu, ("qx", "qy", "qz", "qw")) if log.has_orientation else None,
        t_meas_ns=t_meas,
        t_recv_meas_ns=recv_meas,
        p_ws=pose[["px", "py", "pz"]].to_numpy(dtype=np.float64),
        q_ws=pose[["qx", "qy", "qz", "qw"]].to_numpy(dtype=np.float64) if log.pose_has_orientation else None,
        var=pose[var_cols].to_numpy(dtype=np.float64) if var_cols else None,
        first=first,
        x0=np.asarray(x0, dtype=np.float64),
        P0=np.asarray(P0, dtype=np.float64),
        truth_p=truth_p,
        truth_v=truth_v,
        event_kind=kind,
        event_index=index,
    )
