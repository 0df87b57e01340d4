"""PX4 ULog flight logs through pyulog.

The IMU comes from ``sensor_combined`` (gyro stamp, FRD body axes as logged: the
body frame is the IMU frame, as everywhere in estwork).  External pose comes from
``vehicle_visual_odometry`` or ``vehicle_mocap_odometry`` when logged, converted
from PX4's NED world into estwork's z-up world (x = east, y = north, z = up).
Stamps are microseconds since boot; arrival times are not logged.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from estwork.conventions import quat_multiply_batch
from estwork.errors import DataError
from estwork.io.schema import make_frame

__all__ = ["ULOG_MAGIC", "UlogTopic", "read_ulog", "ulog_topics"]

ULOG_MAGIC = b"ULog\x01\x12\x35"
POSE_TOPICS = ("vehicle_visual_odometry", "vehicle_mocap_odometry")
# R_enu_ned: x_enu = y_ned, y_enu = x_ned, z_enu = -z_ned, as the quaternion (x, y, z, w)
_Q_ENU_NED = np.array([np.sqrt(0.5), np.sqrt(0.5), 0.0, 0.0])


@dataclass(frozen=True, slots=True)
class UlogTopic:
    """One logged topic instance: name (with ``.N`` for instances > 0), stamps [ns], fields."""

    name: str
    t_ns: np.ndarray
    data: dict[str, np.ndarray]


def _open(path: Path) -> Any:
    try:
        from pyulog import ULog
    except ImportError:  # pragma: no cover - pyulog is a dependency
        msg = "Reading ULog files needs pyulog: pip install pyulog"
        raise DataError(msg) from None
    try:
        return ULog(str(path))
    except Exception as err:  # pyulog raises plain exceptions on damaged files
        msg = f"Cannot read ULog {str(path)!r}: {err}. The file may be truncated or damaged."
        raise DataError(msg) from None


def ulog_topics(path: Path) -> list[UlogTopic]:
    """Every topic instance of a ULog file."""
    out = []
    for d in _open(path).data_list:
        name = d.name if d.multi_id == 0 else f"{d.name}.{d.multi_id}"
        t_ns = np.asarray(d.data["timestamp"], dtype=np.int64) * 1000
        out.append(UlogTopic(name, t_ns, dict(d.data)))
    return out


def _field(topic: UlogTopic, *names: str) -> np.ndarray:
    for name in names:
        if name in topic.data:
            return np.asarray(topic.data[name], dtype=np.float64)
    msg = f"ULog topic {topic.name!r} has none of the fields {list(names)}"
    raise DataError(msg)


def read_ulog(path: Path, pose_topic: str | None) -> tuple[pd.DataFrame | None, pd.DataFrame | None, str]:
    """IMU and (when logged) external pose of a ULog file, not yet validated.

    Returns:
        ``(imu, pose, pose_topic_name)``; a stream the log lacks is None.
    """
    topics = {t.name: t for t in ulog_topics(path)}
    imu = None
    if "sensor_combined" in topics:
        sc = topics["sensor_combined"]
        cols: dict[str, np.ndarray] = {"t_recv_ns": sc.t_ns}
        for i, axis in enumerate("xyz"):
            cols[f"w{axis}"] = _field(sc, f"gyro_rad[{i}]")
        for i, axis in enumerate("xyz"):
            cols[f"a{axis}"] = _field(sc, f"accelerometer_m_s2[{i}]")
        imu = make_frame(sc.t_ns, cols)
    wanted = [pose_topic] if pose_topic else [t for t in POSE_TOPICS if t in topics]
    pose = None
    name = ""
    if wanted:
        name = wanted[0]
        if name not in topics:
            have = sorted(t for t in topics if "odometry" in t)
            msg = f"ULog topic {name!r} not in {str(path)!r}; odometry topics there: {have}."
            raise DataError(msg)
        od = topics[name]
        p_ned = np.column_stack([_field(od, f"position[{i}]", "xyz"[i]) for i in range(3)])
        q_wxyz = np.column_stack([_field(od, f"q[{i}]") for i in range(4)])
        q_ned_b = q_wxyz[:, [1, 2, 3, 0]]
        q_enu_b = quat_multiply_batch(np.tile(_Q_ENU_NED, (len(q_ned_b), 1)), q_ned_b)
        pose = make_frame(
            od.t_ns,
            {
                "t_recv_ns": od.t_ns,
                "px": p_ned[:, 1],
                "py": p_ned[:, 0],
                "pz": -p_ned[:, 2],
                "qx": q_enu_b[:, 0],
                "qy": q_enu_b[:, 1],
                "qz": q_enu_b[:, 2],
                "qw": q_enu_b[:, 3],
            },
        )
    return imu, pose, name
