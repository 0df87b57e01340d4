"""The online estimate of a replay as ``nav_msgs/Odometry`` messages (ROS 1, ROS 2 or MCAP).

Frames follow REP 103/105: the pose is that of ``base_link`` (the body, b = IMU frame) in
``world`` (estwork's z-up world w), the twist is expressed in ``base_link`` as the message
definition says (``v_wb_b = R_wbᵀ v_wb``; angular rate ``omega_wb_b`` = gyro minus the
estimated gyro bias where the filter has one).  Covariances are row-major 6×6 over
(x, y, z, rotation about x, y, z):

- pose: position from the filter (the full p block where the replay kept it, else the
  diagonal); rotation ``R_wb diag(var_θ) R_wbᵀ`` for filters with an attitude error state
  (δθ in the body), else :data:`UNKNOWN_VAR` (the attitude was the IMU's, not estimated);
- twist: linear ``R_wbᵀ Σ_v R_wb``; angular :data:`UNKNOWN_VAR` (not estimated).

Each message is stamped with the IMU stamp of the estimate; its log time is that sample's
arrival, when a controller would have had it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from estwork.conventions import QUAT_COLUMNS, quat_to_rotmat_batch
from estwork.errors import DataError, OutputError
from estwork.io.bag_write import TRUTH_TYPE, write_odometry
from estwork.io.log import Log
from estwork.io.messages import SPECS
from estwork.replay.estimates import Estimates
from estwork.typing import FloatArray

__all__ = ["UNKNOWN_VAR", "odometry_floats", "odometry_storage", "write_odometry_bag"]

UNKNOWN_VAR = 1.0e6
"""Variance on the diagonal of a block the filter does not estimate [m², rad², (m/s)², (rad/s)²]."""


def odometry_storage(path: Path) -> str:
    """Bag storage chosen by the name: ``.bag`` ROS 1, ``.mcap`` MCAP file, a bare name a ROS 2 folder.

    Raises:
        OutputError: Another suffix (``odom.txt`` would otherwise become a bag folder of that name).
    """
    storage = {".bag": "ros1", ".mcap": "mcap", "": "sqlite3"}.get(path.suffix.lower())
    if storage is None:
        msg = (
            f"{str(path)!r}: --odometry-bag writes a .bag (ROS 1), a .mcap, or a ROS 2 bag folder; "
            "name it odom.bag, odom.mcap or odom/"
        )
        raise OutputError(msg)
    return storage


def _at(frame_index: np.ndarray, t_ns: np.ndarray, what: str) -> np.ndarray:
    pos = np.searchsorted(frame_index, t_ns)
    if (pos >= len(frame_index)).any() or (frame_index[np.minimum(pos, len(frame_index) - 1)] != t_ns).any():
        msg = f"the estimates are not at the log's {what} stamps; write the odometry from the same log"
        raise DataError(msg)
    return pos


def odometry_floats(est: Estimates, log: Log) -> tuple[np.ndarray, np.ndarray, FloatArray]:
    """Stamps, log times and message floats of the online estimate.

    Args:
        est: The replay's estimates (``states`` indexed by IMU ``t_ns``).
        log: The log that was replayed (its IMU gives the attitude of filters without one,
            the angular rate and the arrival times).

    Returns:
        ``(t_ns, t_log_ns, floats)``: shapes (N,), (N,) and (N, n_floats) in the layout of
        ``nav_msgs/msg/Odometry``.

    Raises:
        DataError: No attitude (neither estimated nor in the IMU), or estimates not at the
            log's IMU stamps.
    """
    s = est.states
    t_ns = s.index.to_numpy(dtype=np.int64)
    n = len(t_ns)
    imu_rows = _at(log.imu.index.to_numpy(dtype=np.int64), t_ns, "IMU")
    imu = log.imu.iloc[imu_rows]
    if set(QUAT_COLUMNS) <= set(s.columns):
        q_wb = s[list(QUAT_COLUMNS)].to_numpy(dtype=np.float64)
    elif set(QUAT_COLUMNS) <= set(imu.columns):
        q_wb = imu[list(QUAT_COLUMNS)].to_numpy(dtype=np.float64)
    else:
        msg = "the filter estimates no attitude and the IMU reports none; odometry needs an orientation"
        raise DataError(msg)
    R_wb = quat_to_rotmat_batch(q_wb)  # (N, 3, 3)
    p_wb = s[["px", "py", "pz"]].to_numpy(dtype=np.float64)
    v_wb = s[["vx", "vy", "vz"]].to_numpy(dtype=np.float64)
    v_wb_b = np.einsum("nji,nj->ni", R_wb, v_wb)  # R_wbᵀ v
    omega_wb_b = imu[["wx", "wy", "wz"]].to_numpy(dtype=np.float64)
    if {"bgx", "bgy", "bgz"} <= set(s.columns):
        omega_wb_b = omega_wb_b - s[["bgx", "bgy", "bgz"]].to_numpy(dtype=np.float64)

    def diag(names: list[str]) -> FloatArray:
        out = np.zeros((n, 3, 3))
        for i, name in enumerate(names):
            out[:, i, i] = s[name].to_numpy(dtype=np.float64)
        return out

    have_pv = est.pv_cov is not None and est.pv_cov.shape == (n, 6, 6)
    cov_p = (
        est.pv_cov[:, :3, :3] if have_pv and est.pv_cov is not None else diag(["var_px", "var_py", "var_pz"])
    )
    cov_v = (
        est.pv_cov[:, 3:, 3:] if have_pv and est.pv_cov is not None else diag(["var_vx", "var_vy", "var_vz"])
    )
    unknown = np.broadcast_to(np.eye(3) * UNKNOWN_VAR, (n, 3, 3))
    if {"var_thx", "var_thy", "var_thz"} <= set(s.columns):
        th = diag(["var_thx", "var_thy", "var_thz"])
        cov_th = R_wb @ th @ np.transpose(R_wb, (0, 2, 1))  # δθ in b, rotated into w
    else:
        cov_th = unknown
    pose_cov = np.zeros((n, 6, 6))
    pose_cov[:, :3, :3] = cov_p
    pose_cov[:, 3:, 3:] = cov_th
    twist_cov = np.zeros((n, 6, 6))
    twist_cov[:, :3, :3] = np.transpose(R_wb, (0, 2, 1)) @ cov_v @ R_wb  # Σ_v_b = R_wbᵀ Σ_v R_wb
    twist_cov[:, 3:, 3:] = unknown
    layout = SPECS[TRUTH_TYPE].layout
    floats = np.zeros((n, layout.n_floats))

    def put(prefix: str, names: str, values: FloatArray) -> None:
        for i, a in enumerate(names):
            floats[:, layout.index(f"{prefix}.{a}")] = values[:, i]

    put("pose.pose.position", "xyz", p_wb)
    put("pose.pose.orientation", "xyzw", q_wb)
    put("twist.twist.linear", "xyz", v_wb_b)
    put("twist.twist.angular", "xyz", omega_wb_b)
    first_pose, first_twist = layout.index("pose.covariance[0]"), layout.index("twist.covariance[0]")
    floats[:, first_pose : first_pose + 36] = pose_cov.reshape(n, 36)
    floats[:, first_twist : first_twist + 36] = twist_cov.reshape(n, 36)
    t_log_ns = imu["t_recv_ns"].to_numpy(dtype=np.int64)
    return t_ns, t_log_ns, floats


def write_odometry_bag(path: Path, est: Estimates, log: Log, *, topic: str = "/estwork/odometry") -> Path:
    """Write the online estimate as ``nav_msgs/Odometry`` (frames ``world`` → ``base_link``).

    Args:
        path: ``.bag`` (ROS 1), ``.mcap`` (MCAP file) or any other name (ROS 2 bag folder).
        est: The replay's estimates.
        log: The replayed log.
        topic: Topic name.

    Returns:
        ``path``.
    """
    t_ns, t_log_ns, floats = odometry_floats(est, log)
    path.parent.mkdir(parents=True, exist_ok=True)  # like the run folder's parents
    write_odometry(path, t_ns, t_log_ns, floats, storage=odometry_storage(path), topic=topic)
    return path
