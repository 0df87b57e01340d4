"""EuRoC ASL folders (``mav0/<stream>/data.csv`` + ``sensor.yaml``) and ground-truth CSVs.

Streams: ``imu0`` (IMU), ``leica0`` (position of the prism), ``vicon0`` (pose),
``state_groundtruth_estimate0`` (truth; ``gt0`` is read too).  Columns are matched
by header name, so the canonical extras estwork writes (``t_recv_ns`` for arrival
times, ``var_*``, truth body rates ``wx wy wz``) come back as they went in.
"""

from __future__ import annotations

import os
import re
import shutil
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from estwork.errors import DataError, DataWarning
from estwork.io.schema import POSE_VAR_COLUMNS, TRUTH_COLUMNS, TRUTH_OPTIONAL_COLUMNS, make_frame
from estwork.io.text import parse_stamps, read_numeric_table

__all__ = [
    "POSE_STREAMS",
    "TRUTH_STREAMS",
    "euroc_root",
    "read_gt_csv",
    "read_stream",
    "read_t_bs",
    "write_euroc",
]

POSE_STREAMS = ("vicon0", "leica0")
TRUTH_STREAMS = ("state_groundtruth_estimate0", "gt0")

_NAMES: dict[str, str] = {
    "timestamp": "t",
    "time(ns)": "t",
    "time": "t",
    "t_ns": "t",
    "w_RS_S_x": "wx",
    "w_RS_S_y": "wy",
    "w_RS_S_z": "wz",
    "a_RS_S_x": "ax",
    "a_RS_S_y": "ay",
    "a_RS_S_z": "az",
    "p_RS_R_x": "px",
    "p_RS_R_y": "py",
    "p_RS_R_z": "pz",
    "q_RS_w": "qw",
    "q_RS_x": "qx",
    "q_RS_y": "qy",
    "q_RS_z": "qz",
    "v_RS_R_x": "vx",
    "v_RS_R_y": "vy",
    "v_RS_R_z": "vz",
    "b_w_RS_S_x": "bgx",
    "b_w_RS_S_y": "bgy",
    "b_w_RS_S_z": "bgz",
    "b_a_RS_S_x": "bax",
    "b_a_RS_S_y": "bay",
    "b_a_RS_S_z": "baz",
    "bwx": "bgx",
    "bwy": "bgy",
    "bwz": "bgz",
}
_CANONICAL = {
    "t_recv_ns",
    "px",
    "py",
    "pz",
    "qx",
    "qy",
    "qz",
    "qw",
    "vx",
    "vy",
    "vz",
    "wx",
    "wy",
    "wz",
    "ax",
    "ay",
    "az",
    "bax",
    "bay",
    "baz",
    "bgx",
    "bgy",
    "bgz",
    *POSE_VAR_COLUMNS,
}
_DEFAULT_ORDER = {
    "imu": ("t", "wx", "wy", "wz", "ax", "ay", "az"),
    "position": ("t", "px", "py", "pz"),
    "pose": ("t", "px", "py", "pz", "qw", "qx", "qy", "qz"),
    "truth": (
        "t",
        "px",
        "py",
        "pz",
        "qw",
        "qx",
        "qy",
        "qz",
        "vx",
        "vy",
        "vz",
        "bgx",
        "bgy",
        "bgz",
        "bax",
        "bay",
        "baz",
    ),
}
_HEADERS = {
    "t": "#timestamp [ns]",
    "wx": "w_RS_S_x [rad s^-1]",
    "wy": "w_RS_S_y [rad s^-1]",
    "wz": "w_RS_S_z [rad s^-1]",
    "ax": "a_RS_S_x [m s^-2]",
    "ay": "a_RS_S_y [m s^-2]",
    "az": "a_RS_S_z [m s^-2]",
    "px": "p_RS_R_x [m]",
    "py": "p_RS_R_y [m]",
    "pz": "p_RS_R_z [m]",
    "qw": "q_RS_w []",
    "qx": "q_RS_x []",
    "qy": "q_RS_y []",
    "qz": "q_RS_z []",
    "vx": "v_RS_R_x [m s^-1]",
    "vy": "v_RS_R_y [m s^-1]",
    "vz": "v_RS_R_z [m s^-1]",
    "bgx": "b_w_RS_S_x [rad s^-1]",
    "bgy": "b_w_RS_S_y [rad s^-1]",
    "bgz": "b_w_RS_S_z [rad s^-1]",
    "bax": "b_a_RS_S_x [m s^-2]",
    "bay": "b_a_RS_S_y [m s^-2]",
    "baz": "b_a_RS_S_z [m s^-2]",
}


def euroc_root(path: Path) -> Path | None:
    """The folder holding the stream folders (``mav0``), or None if ``path`` is no EuRoC folder."""
    for cand in (path / "mav0", path):
        if cand.is_dir() and any(
            (cand / s / "data.csv").is_file() for s in ("imu0", *POSE_STREAMS, *TRUTH_STREAMS)
        ):
            return cand
    return None


def _canonical_name(raw: str) -> str | None:
    name = raw.split("[", maxsplit=1)[0].strip().lstrip("#").strip()
    if name in _CANONICAL:
        return name
    return _NAMES.get(name)


def _columns(header: tuple[str, ...], kind: str, n: int, where: str) -> list[str]:
    if not header:
        order = list(_DEFAULT_ORDER[kind])
        if n > len(order):
            msg = f"{where}: {n} columns but no header naming them; add the EuRoC header line."
            raise DataError(msg)
        return order[:n]
    expected = ",".join(_HEADERS[c] for c in _required(kind))
    if len(header) != n:
        msg = (
            f"{where}: the header names {len(header)} column(s) but the rows hold {n}; "
            "name every column once, in the order of the rows"
        )
        raise DataError(msg)
    names: list[str] = []
    for raw in header:
        name = _canonical_name(raw)
        if name is None:
            msg = (
                f"{where}: unknown column {raw!r}; a EuRoC {kind} data.csv starts with the header {expected}"
            )
            raise DataError(msg)
        if name in names:
            first = header[names.index(name)]
            msg = f"{where}: columns {first!r} and {raw!r} are the same quantity; name each once."
            raise DataError(msg)
        names.append(name)
    if names[0] != "t":
        msg = f"{where}: the first column must be the timestamp, got {header[0]!r}."
        raise DataError(msg)
    missing = [_HEADERS[c] for c in _required(kind) if c not in names]
    if missing:
        msg = (
            f"{where}: no column {', '.join(repr(m) for m in missing)} in the header; "
            f"a EuRoC {kind} data.csv starts with the header {expected}"
        )
        raise DataError(msg)
    return names


def _required(kind: str) -> tuple[str, ...]:
    """The columns a ``kind`` stream must have, timestamp first (truth: velocity and biases optional)."""
    order = _DEFAULT_ORDER[kind]
    return order[:8] if kind == "truth" else order


def read_stream(csv: Path, kind: str, *, where: str) -> pd.DataFrame:
    """Read one EuRoC ``data.csv`` as a canonical stream frame (not yet validated).

    Args:
        csv: The ``data.csv`` file.
        kind: ``imu``, ``position``, ``pose`` or ``truth``.
        where: Name for messages.

    Returns:
        Frame indexed by ``t_ns``; IMU and pose frames get ``t_recv_ns`` (= ``t_ns``
        unless the file carries a ``t_recv_ns`` column).
    """
    n_min = len(_DEFAULT_ORDER[kind]) if kind != "truth" else 8
    table = read_numeric_table(csv, sep=",", n_min=n_min, scale_ns=1, where=where)
    names = _columns(table.header, kind, table.values.shape[1] + 1, where)
    cols: dict[str, np.ndarray] = {}
    if kind != "truth":
        cols["t_recv_ns"] = table.t_ns
    for j, name in enumerate(names[1:]):
        if name == "t_recv_ns":
            t_recv, ok, _ = parse_stamps(table.text.iloc[:, j + 1], 1)
            if not ok.all():
                row = int(np.argmin(ok))
                msg = f"{where}: t_recv_ns at line {int(table.lines[row])} is not an integer."
                raise DataError(msg)
            cols[name] = t_recv
        else:
            cols[name] = table.values[:, j]
    order = _order(kind, cols)
    return make_frame(table.t_ns, {c: cols[c] for c in order})


def _order(kind: str, cols: dict[str, np.ndarray]) -> list[str]:
    canon = {
        "imu": ("t_recv_ns", "wx", "wy", "wz", "ax", "ay", "az", "qx", "qy", "qz", "qw"),
        "position": ("t_recv_ns", "px", "py", "pz", *POSE_VAR_COLUMNS),
        "pose": ("t_recv_ns", "px", "py", "pz", "qx", "qy", "qz", "qw", *POSE_VAR_COLUMNS),
        "truth": (*TRUTH_COLUMNS, *TRUTH_OPTIONAL_COLUMNS),
    }[kind]
    return [c for c in canon if c in cols] + [c for c in cols if c not in canon]


def read_gt_csv(csv: Path, *, where: str) -> pd.DataFrame:
    """A ground-truth CSV (EuRoC ``state_groundtruth_estimate0`` or vicon2gt style)."""
    frame = read_stream(csv, "truth", where=where)
    if "vx" not in frame.columns:
        from estwork.io.derive import differentiate

        v = differentiate(frame.index.to_numpy(), frame[["px", "py", "pz"]].to_numpy())
        for i, c in enumerate(("vx", "vy", "vz")):
            frame.insert(3 + i, c, v[:, i])
    return frame


_TBS = re.compile(r"T_BS\s*:.*?data\s*:\s*\[([^\]]*)\]", re.DOTALL)


def read_t_bs(
    sensor_yaml: Path, *, required: bool = False
) -> tuple[tuple[float, float, float], tuple[float, float, float, float]] | None:
    """``T_BS`` of a EuRoC ``sensor.yaml`` as (p_bs [m], q_bs x,y,z,w), or None if absent.

    A ``T_BS`` that is there but cannot be read (not 16 numbers, not a rigid transform), or
    one missing from the ``sensor.yaml`` of the pose stream a replay uses (``required``),
    gives a named :class:`DataWarning`: the sensor is then taken at the body origin, which a
    replay must not do silently.

    Args:
        sensor_yaml: The file.
        required: The stream's extrinsic matters (the selected pose stream).
    """
    if not sensor_yaml.is_file():
        if required:  # the pose stream's extrinsic, absent: say so rather than drop the lever arm
            what = "is not a file" if sensor_yaml.exists() else "is missing"
            msg = (
                f"{sensor_yaml} {what}; the sensor is taken at the body origin (no lever arm, no "
                "rotation): restore the file or pass --lever-arm"
            )
            warnings.warn(msg, DataWarning, stacklevel=2)
        return None
    match = _TBS.search(sensor_yaml.read_text(errors="replace"))
    values: list[float] = []
    if match:
        try:
            values = [float(v) for v in match.group(1).replace("\n", " ").split(",") if v.strip()]
        except ValueError:
            values = []
    T = np.array(values).reshape(4, 4) if len(values) == 16 else None  # noqa: N806
    rigid = (
        T is not None
        and bool(np.all(np.isfinite(T)))
        and bool(np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-3))
        and bool(np.allclose(T[3], [0.0, 0.0, 0.0, 1.0]))
    )
    if T is None and not required and "T_BS" not in sensor_yaml.read_text(errors="replace"):
        return None
    if T is None or not rigid:
        why = "no T_BS with 16 numbers" if T is None else "T_BS is not a rigid transform"
        msg = (
            f"{sensor_yaml}: {why}; the sensor is taken at the body origin (no lever arm, no "
            "rotation): fix the file or pass --lever-arm"
        )
        warnings.warn(msg, DataWarning, stacklevel=2)
        return None
    from estwork.conventions import rotmat_to_quat_batch

    q = rotmat_to_quat_batch(T[:3, :3])
    return (float(T[0, 3]), float(T[1, 3]), float(T[2, 3])), (
        float(q[0]),
        float(q[1]),
        float(q[2]),
        float(q[3]),
    )


# --------------------------------------------------------------------------- writing


def _write_csv(frame: pd.DataFrame, kind: str, path: Path) -> None:
    standard = [c for c in _DEFAULT_ORDER[kind][1:] if c in frame.columns]
    extras = [c for c in frame.columns if c not in standard]
    header = [_HEADERS["t"], *(_HEADERS[c] for c in standard), *extras]
    out = pd.DataFrame({"t": frame.index.to_numpy()})
    for c in (*standard, *extras):
        out[c] = frame[c].to_numpy()
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as fh:
        fh.write(",".join(header) + "\n")
        out.to_csv(fh, header=False, index=False, float_format="%.17g", lineterminator="\n")


def _sensor_yaml(kind: str, p_bs: tuple[float, ...] | None, q_bs: tuple[float, ...] | None) -> str:
    T = np.eye(4)  # noqa: N806
    if p_bs is not None:
        T[:3, 3] = p_bs
    if q_bs is not None:
        from estwork.conventions import quat_to_rotmat_batch

        T[:3, :3] = quat_to_rotmat_batch(np.asarray(q_bs))
    data = ",\n         ".join(", ".join(f"{v:.17g}" for v in row) for row in T)
    return (
        "%YAML:1.0\n# Written by estwork.\n"
        f"sensor_type: {kind}\n"
        "T_BS:\n  cols: 4\n  rows: 4\n"
        f"  data: [{data}]\n"
    )


def write_euroc(log: object, path: Path) -> None:
    """Write a Log as a EuRoC ASL folder ``path/mav0/...`` (atomically).

    The pose stream goes to ``vicon0`` (full pose) or ``leica0`` (position only),
    or to the stream the Log was read from; ``t_recv_ns`` and variances follow the
    standard columns so that estwork reads them back.
    """
    from estwork.io.log import Log

    assert isinstance(log, Log)
    from estwork.outputs import scratch_dir

    tmp = scratch_dir(path)  # hidden, named after the output, with the umask's mode
    try:
        mav0 = tmp / "mav0"
        mav0.mkdir()
        (mav0 / "body.yaml").write_text("# Written by estwork.\ncomment: 'body frame = imu0'\n")
        if len(log.imu) or not len(log.pose):
            _write_csv(log.imu, "imu", mav0 / "imu0" / "data.csv")
            (mav0 / "imu0" / "sensor.yaml").write_text(_sensor_yaml("imu", None, None))
        if len(log.pose):
            kind = "pose" if "qw" in log.pose.columns else "position"
            stream = (
                log.meta.pose_topic
                if log.meta.pose_topic in POSE_STREAMS
                else ("vicon0" if kind == "pose" else "leica0")
            )
            _write_csv(log.pose, kind, mav0 / stream / "data.csv")
            (mav0 / stream / "sensor.yaml").write_text(
                _sensor_yaml(
                    "position" if kind == "position" else "visualization",
                    log.meta.p_bs,
                    log.meta.q_bs,
                )
            )
        if log.truth is not None:
            _write_csv(log.truth, "truth", mav0 / "state_groundtruth_estimate0" / "data.csv")
        os.replace(tmp, path)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
