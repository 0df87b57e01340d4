"""Every log format estwork reads or writes, in one registry.

:data:`FORMATS` maps a name to its :class:`~estwork.io.format.Format` record
(detection, reading, stream listing, writing, options), the way rosbags keeps
its storage plugins in one mapping.  Detection tries the records in this order,
so more specific formats come first.  A new format is one module with its
functions plus one entry here; :func:`~estwork.io.load`,
:func:`~estwork.io.inventory`, :func:`~estwork.io.save` and the CLI's
``--format`` choices follow the registry.
"""

from __future__ import annotations

from pathlib import Path

from estwork.errors import DataError
from estwork.io import bag_format as bags
from estwork.io import readers as r
from estwork.io.format import Format, Option, Probe

__all__ = ["FORMATS", "detect", "detect_format", "format_named", "probe", "writable_formats"]

_BAG_OPTIONS = frozenset(
    {Option.IMU_TOPIC, Option.POSE_TOPIC, Option.TRUTH_TOPIC, Option.PROGRESS, Option.CACHE, Option.COMPRESS}
)

FORMATS: dict[str, Format] = {
    f.name: f
    for f in (
        Format(
            "ros2",
            "ROS 2 bag folder (metadata.yaml; sqlite3 or MCAP storage), written with sqlite3",
            bags.is_ros2_folder,
            bags.read_bag,
            _BAG_OPTIONS,
            streams=bags.bag_streams,
            write=bags.write_ros2,
        ),
        Format(
            "euroc",
            "EuRoC ASL folder (mav0/imu0/data.csv ...)",
            r.is_euroc,
            r.read_euroc,
            frozenset({Option.POSE_TOPIC}),
            streams=r.euroc_streams,
            read_truth=r.read_euroc_truth,
            write=r.write_euroc,
        ),
        Format(
            "parquet",
            "Log folder written by estwork (Parquet per stream + meta.json), or one canonical Parquet stream",
            r.is_parquet,
            r.read_parquet,
            frozenset({Option.KEEPS_OFFSET}),
            read_truth=r.read_parquet_truth,
            write=r.write_parquet,
        ),
        Format(
            "ros1",
            "ROS 1 bag (.bag)",
            bags.is_ros1,
            bags.read_bag,
            _BAG_OPTIONS,
            streams=bags.bag_streams,
            write=bags.write_ros1,
        ),
        Format(
            "mcap",
            "MCAP file; written as a ROS 2 bag folder with MCAP storage, or a bare file for a .mcap path",
            bags.is_mcap,
            bags.read_bag,
            _BAG_OPTIONS,
            streams=bags.bag_streams,
            write=bags.write_mcap,
        ),
        Format(
            "db3",
            "bare ROS 2 sqlite3 file",
            bags.is_db3,
            bags.read_bag,
            _BAG_OPTIONS,
            streams=bags.bag_streams,
        ),
        Format(
            "ulog",
            "PX4 ULog",
            r.is_ulog,
            r.read_ulog_log,
            frozenset({Option.POSE_TOPIC}),
            streams=r.ulog_streams,
        ),
        Format("hdf5", "HDF5 in the learned-inertial dataset layout", r.is_hdf5, r.read_hdf5_log),
        Format(
            "csv",
            "canonical CSV stream (t_ns, px ... or ax ...)",
            r.is_canonical_csv,
            r.read_csv,
            read_truth=r.read_csv_truth,
        ),
        Format(
            "named-csv", "Xsens-style IMU or NED position CSV export", r.is_named_csv, r.read_named_csv_log
        ),
        Format("tum", "TUM trajectory text", r.is_tum, r.read_tum_log, read_truth=r.read_tum_truth),
        Format(
            "euroc-csv",
            "one EuRoC ASL data.csv",
            r.is_euroc_csv,
            r.read_euroc_csv,
            read_truth=r.read_euroc_csv_truth,
        ),
    )
}
"""The formats by name, in detection order."""


def writable_formats() -> tuple[str, ...]:
    """Names of the formats :func:`estwork.io.save` can write (the CLI's ``--format`` choices)."""
    return tuple(name for name, f in FORMATS.items() if f.write is not None)


def format_named(name: str) -> Format:
    """The record of a format.

    Raises:
        DataError: No format has that name.
    """
    if name not in FORMATS:
        msg = f"Unknown format {name!r}; estwork knows {list(FORMATS)}."
        raise DataError(msg)
    return FORMATS[name]


def probe(path: Path) -> Probe:
    """What detection looks at.

    Raises:
        DataError: The path is missing or an empty file.
    """
    if not path.exists():
        msg = f"{str(path)!r} does not exist; check the path."
        raise DataError(msg)
    if path.is_dir():
        return Probe(path, is_dir=True)
    if path.stat().st_size == 0:
        msg = f"{str(path)!r} is empty (0 bytes); the recording was probably interrupted."
        raise DataError(msg)
    with path.open("rb") as fh:
        head = fh.read(4096)
    try:
        text = head.decode("utf-8")
    except UnicodeDecodeError:
        text = ""
    lines = tuple(ln.strip() for ln in text.splitlines() if ln.strip())
    return Probe(path, is_dir=False, head=head, lines=lines)


def detect(path: Path) -> Format:
    """The format of ``path``, recognised by content, not by name.

    Raises:
        DataError: The path is missing, empty, or holds no log estwork knows.
    """
    p = probe(path)
    for fmt in FORMATS.values():
        if fmt.detect(p):
            return fmt
    if p.is_dir:
        msg = (
            f"{str(path)!r} is a folder but no log: expected a ROS 2 bag (metadata.yaml), a "
            "EuRoC ASL folder (mav0/imu0/data.csv ...) or a folder written by estwork."
        )
    else:
        msg = (
            f"{str(path)!r} is no log estwork knows{_text_hint(path)}: expected a ROS 1 bag, a ROS 2 "
            "bag or MCAP file, a EuRoC folder or CSV, TUM text, canonical CSV/Parquet, PX4 ULog or HDF5."
        )
    raise DataError(msg)


_NAMED_COLUMNS = {
    "a named IMU CSV (Xsens DOT style)": ("time", "acc_x", "acc_y", "acc_z", "gyr_x", "gyr_y", "gyr_z"),
    "a named position CSV (north/east/down)": ("time", "north", "east", "down"),
}


def _named_csv_hint(head: str) -> str:
    """Which columns a CSV whose header is nearly a named format's lacks, e.g. " (… lacks gyr_z)"; else ""."""
    first = head.splitlines()[0] if head else ""
    names = {n.strip().split("(")[0].strip().lower() for n in first.split(",")}
    for what, wanted in _NAMED_COLUMNS.items():
        have = [c for c in wanted if c in names]
        if len(have) >= 2 and len(have) < len(wanted):
            missing = [c for c in wanted if c not in names]
            return f" (its header is nearly {what}, which needs columns {list(wanted)}; it lacks {missing})"
    return ""


def _text_hint(path: Path) -> str:
    """Why a numeric text file is not TUM, e.g. " (rows of 7 numbers; TUM needs 8 or 11)"; else ""."""
    try:
        with path.open("rb") as fh:
            head = fh.read(4096).decode("utf-8")
    except (OSError, UnicodeDecodeError):
        return ""
    named = _named_csv_hint(head)
    if named:
        return named
    for line in head.splitlines():
        text = line.strip()
        if not text or text.startswith("#"):
            continue
        parts = text.replace(",", " ").split()
        try:
            [float(v) for v in parts]
        except ValueError:
            return ""
        return f" (rows of {len(parts)} numbers; TUM needs 8: t px py pz qx qy qz qw, or 11 with vx vy vz)"
    return ""


def detect_format(path: Path) -> str:
    """The name of the format of ``path`` (see :func:`detect`).

    Raises:
        DataError: The path is missing, empty, or holds no log estwork knows.
    """
    return detect(path).name
