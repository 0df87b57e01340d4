"""CSV exports with descriptive column names (Xsens DOT IMU files, DJI-style GNSS tracks).

- IMU: ``time`` [s], ``Acc_X..Z`` [m/s²], ``Gyr_X..Z`` [deg/s, converted to rad/s],
  optional ``Euler_X..Z`` [deg] (roll, pitch, yaw of the sensor in a z-up world,
  ZYX order) which become the IMU orientation.
- Position: ``time`` [s] with ``North``, ``East``, ``Down`` [m], converted to the
  z-up world (x = east, y = north, z = up).

Times are relative seconds and become integer ns; arrival times are unknown.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from estwork.conventions import quat_exp_batch, quat_multiply_batch
from estwork.errors import DataError
from estwork.io.schema import make_frame
from estwork.io.text import numbers_or_error, parse_stamps

__all__ = ["named_csv_kind", "read_named_csv"]


def _norm(name: str) -> str:
    return name.strip().split("(")[0].strip().lower()


def named_csv_kind(header: list[str]) -> str | None:
    """``imu`` or ``position`` when the header is one this module reads, else None."""
    names = {_norm(n) for n in header}
    if "time" in names and {"acc_x", "acc_y", "acc_z", "gyr_x", "gyr_y", "gyr_z"} <= names:
        return "imu"
    if "time" in names and {"north", "east", "down"} <= names:
        return "position"
    return None


def _quat_from_zyx_deg(rpy_deg: np.ndarray) -> np.ndarray:
    """q_wb from Euler angles (roll x, pitch y, yaw z) [deg], shape (N, 3).

    Intrinsic z-y-x order: ``R_wb = Rz(yaw) Ry(pitch) Rx(roll)``; returns shape (N, 4), ``qw >= 0``.
    """
    rad = np.deg2rad(rpy_deg)
    axes = np.eye(3)
    q_z, q_y, q_x = (quat_exp_batch(rad[:, [k]] * axes[k]) for k in (2, 1, 0))
    return quat_multiply_batch(quat_multiply_batch(q_z, q_y), q_x)


def read_named_csv(path: Path) -> tuple[str, pd.DataFrame]:
    """Read such a CSV as an IMU or position stream (not yet validated)."""
    where = str(path)
    try:
        raw = pd.read_csv(path, dtype=str, keep_default_na=False)
    except (pd.errors.ParserError, UnicodeDecodeError, ValueError) as err:
        msg = f"{where}: cannot parse as CSV: {err}"
        raise DataError(msg) from None
    cols = {_norm(c): c for c in raw.columns}
    kind = named_csv_kind(list(raw.columns))
    if kind is None:
        msg = f"{where}: unknown CSV columns {list(raw.columns)}."
        raise DataError(msg)
    t_ns, ok, _ = parse_stamps(raw[cols["time"]], 1_000_000_000)
    if not ok.all():
        row = int(np.argmin(ok))
        text = str(raw[cols["time"]].iat[row])
        value = pd.to_numeric(pd.Series([text.strip()]), errors="coerce").iat[0]
        if np.isfinite(value):  # a number, but no time in seconds that int64 nanoseconds hold
            msg = (
                f"{where}: time at line {row + 2} is {text!r} s, beyond any clock (292 years in ns); "
                "the column is in seconds: are these nanoseconds?"
            )
        else:
            msg = f"{where}: time at line {row + 2} is not a number: {text!r}."
        raise DataError(msg)

    def num(name: str) -> np.ndarray:
        return numbers_or_error(raw[cols[name]], where=where, name=cols[name], first_line=2)

    def num_or_nan(name: str) -> np.ndarray:
        return pd.to_numeric(raw[cols[name]].str.strip(), errors="coerce").to_numpy(np.float64)

    if kind == "imu":
        data: dict[str, np.ndarray] = {"t_recv_ns": t_ns}
        for axis in "xyz":
            data[f"w{axis}"] = np.deg2rad(num(f"gyr_{axis}"))
        for axis in "xyz":
            data[f"a{axis}"] = num(f"acc_{axis}")
        if {"euler_x", "euler_y", "euler_z"} <= set(cols):
            rpy = np.column_stack([num_or_nan("euler_x"), num_or_nan("euler_y"), num_or_nan("euler_z")])
            if np.isfinite(rpy).all():
                q = _quat_from_zyx_deg(rpy)
                for i, name in enumerate(("qx", "qy", "qz", "qw")):
                    data[name] = q[:, i]
        return kind, make_frame(t_ns, data)
    north, east, down = num("north"), num("east"), num("down")
    return kind, make_frame(t_ns, {"t_recv_ns": t_ns, "px": east, "py": north, "pz": -down})
