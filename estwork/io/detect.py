"""Recognise a log's format from its content, not its name."""

from __future__ import annotations

from pathlib import Path

from estwork.errors import DataError

__all__ = ["BAG_FORMATS", "detect_format"]

BAG_FORMATS = ("ros1", "ros2", "mcap", "db3")

_ROS1_MAGIC = b"#ROSBAG V"
_MCAP_MAGIC = b"\x89MCAP0\r\n"
_SQLITE_MAGIC = b"SQLite format 3\x00"
_PARQUET_MAGIC = b"PAR1"


def detect_format(path: Path) -> str:
    """Name the format of ``path``.

    Returns:
        ``ros1``, ``ros2`` (bag folder), ``mcap`` (bare file), ``db3`` (bare sqlite3),
        ``euroc`` (ASL folder), ``euroc-csv`` (one ASL ``data.csv``), ``tum``,
        ``csv`` (canonical columns), ``parquet`` (file), ``parquet-dir`` (folder
        written by :func:`estwork.io.save`), ``ulog`` (PX4), ``hdf5`` (learned-inertial
        dataset layout) or ``named-csv`` (Xsens-style IMU or NED position export).

    Raises:
        DataError: The path is missing, empty, or holds no log estwork knows.
    """
    if not path.exists():
        msg = f"{str(path)!r} does not exist; check the path."
        raise DataError(msg)
    if path.is_dir():
        from estwork.io.euroc import euroc_root

        if (path / "metadata.yaml").is_file():
            return "ros2"
        if euroc_root(path) is not None:
            return "euroc"
        if (path / "meta.json").is_file() and any(path.glob("*.parquet")):
            return "parquet-dir"
        msg = (
            f"{str(path)!r} is a folder but no log: expected a ROS 2 bag (metadata.yaml), a "
            "EuRoC ASL folder (mav0/imu0/data.csv ...) or a folder written by estwork."
        )
        raise DataError(msg)
    size = path.stat().st_size
    if size == 0:
        msg = f"{str(path)!r} is empty (0 bytes); the recording was probably interrupted."
        raise DataError(msg)
    with path.open("rb") as fh:
        head = fh.read(4096)
    if head.startswith(_ROS1_MAGIC):
        return "ros1"
    if head.startswith(_MCAP_MAGIC):
        return "mcap"
    if head.startswith(_SQLITE_MAGIC):
        return "db3"
    if head.startswith(_PARQUET_MAGIC):
        return "parquet"
    if head.startswith(b"ULog\x01\x12\x35"):
        return "ulog"
    if head.startswith(b"\x89HDF\r\n\x1a\n"):
        return "hdf5"
    try:
        text = head.decode("utf-8")
    except UnicodeDecodeError:
        text = ""
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    if lines:
        first = lines[0].lstrip("#").strip()
        names = [n.strip() for n in first.split(",")]
        if "t_ns" in names and ("px" in names or "ax" in names):
            return "csv"
        from estwork.io.named_csv import named_csv_kind

        if named_csv_kind(names):
            return "named-csv"
        if any(n.split("[")[0].strip() in ("w_RS_S_x", "p_RS_R_x") for n in names) or (
            names and names[0].startswith("time(ns)")
        ):
            return "euroc-csv"
        data = [ln for ln in lines if not ln.startswith("#")]
        if data:
            fields = data[0].split()
            if len(fields) in (8, 11) and all(_is_float(f) for f in fields):
                return "tum"
            csv_fields = data[0].split(",")
            if len(csv_fields) >= 4 and all(_is_float(f) for f in csv_fields):
                return "euroc-csv"
    msg = (
        f"{str(path)!r} is no log estwork knows: expected a ROS 1 bag, a ROS 2 bag or MCAP "
        "file, a EuRoC folder or CSV, TUM text, canonical CSV/Parquet, PX4 ULog or HDF5."
    )
    raise DataError(msg)


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True
