"""HDF5 logs in the layout of the learned-inertial-odometry datasets (Blackbird, ...).

Datasets: ``ts`` [s], ``gyro_raw`` or ``gyro_calib`` [rad/s], ``accel_raw`` or
``accel_calib`` [m/s²] (body = IMU frame), and ``traj_target`` (x, y, z, qx, qy,
qz, qw of the body in a z-up world) as truth, whose velocity is differentiated.
Stamps are float seconds in the file and become integer ns at the nearest ns.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from estwork.errors import DataError
from estwork.io.schema import make_frame

__all__ = ["HDF5_MAGIC", "read_hdf5"]

HDF5_MAGIC = b"\x89HDF\r\n\x1a\n"


def read_hdf5(path: Path) -> tuple[pd.DataFrame, pd.DataFrame | None]:
    """IMU and truth of an HDF5 log (not yet validated).

    Raises:
        DataError: The file lacks the datasets or is damaged.
    """
    try:
        import h5py
    except ImportError:  # pragma: no cover - h5py is a dependency
        msg = "Reading HDF5 logs needs h5py: pip install h5py"
        raise DataError(msg) from None
    try:
        with h5py.File(path, "r") as f:
            names = set(f.keys())
            gyro = next((n for n in ("gyro_raw", "gyro_calib", "gyro") if n in names), None)
            accel = next((n for n in ("accel_raw", "accel_calib", "accel") if n in names), None)
            if "ts" not in names or gyro is None or accel is None:
                msg = (
                    f"{str(path)!r} is HDF5 but lacks the datasets ts, gyro_raw and accel_raw "
                    f"estwork reads; it has {sorted(names)}."
                )
                raise DataError(msg)
            t_ns = np.round(np.asarray(f["ts"][()], dtype=np.float64) * 1e9).astype(np.int64)
            w = np.asarray(f[gyro][()], dtype=np.float64)
            a = np.asarray(f[accel][()], dtype=np.float64)
            target = np.asarray(f["traj_target"][()], dtype=np.float64) if "traj_target" in names else None
    except OSError as err:
        msg = f"Cannot read HDF5 file {str(path)!r}: {err}. It may be truncated or damaged."
        raise DataError(msg) from None
    if w.shape != (len(t_ns), 3) or a.shape != (len(t_ns), 3):
        msg = f"{str(path)!r}: {gyro} {w.shape} / {accel} {a.shape} do not match ts ({len(t_ns)},)."
        raise DataError(msg)
    imu = make_frame(
        t_ns,
        {
            "t_recv_ns": t_ns,
            "wx": w[:, 0],
            "wy": w[:, 1],
            "wz": w[:, 2],
            "ax": a[:, 0],
            "ay": a[:, 1],
            "az": a[:, 2],
        },
    )
    truth = None
    if target is not None and target.shape == (len(t_ns), 7):
        from estwork.io.derive import differentiate

        v = differentiate(t_ns, target[:, 0:3])
        truth = make_frame(
            t_ns,
            {
                "px": target[:, 0],
                "py": target[:, 1],
                "pz": target[:, 2],
                "vx": v[:, 0],
                "vy": v[:, 1],
                "vz": v[:, 2],
                "qx": target[:, 3],
                "qy": target[:, 4],
                "qz": target[:, 5],
                "qw": target[:, 6],
            },
        )
    return imu, truth
