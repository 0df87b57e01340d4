"""The file and folder formats other than bags, as registry functions.

EuRoC ASL folders and single ``data.csv`` files, TUM trajectories, canonical
CSV/Parquet streams and Log folders, PX4 ULog, HDF5 and named-column CSV: for
each, its detection predicate, reader and (where it has one) truth reader and
stream listing.  The parsing itself lives in the module of each format.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import pandas as pd

from estwork.errors import DataError, DataWarning
from estwork.io import euroc
from estwork.io.format import Probe, ReadRequest, Streams, pick, single_stream, stream_meta
from estwork.io.log import Log, LogMeta
from estwork.io.schema import empty_imu, empty_pose
from estwork.io.streaminfo import StreamInfo, frame_info, stream_summary
from estwork.io.table import read_log_dir, read_stream_file, write_log_dir
from estwork.io.tum import read_tum

__all__ = [
    "euroc_streams",
    "is_canonical_csv",
    "is_euroc",
    "is_euroc_csv",
    "is_hdf5",
    "is_named_csv",
    "is_parquet",
    "is_tum",
    "is_ulog",
    "read_csv",
    "read_csv_truth",
    "read_euroc",
    "read_euroc_csv",
    "read_euroc_csv_truth",
    "read_euroc_truth",
    "read_hdf5_log",
    "read_named_csv_log",
    "read_parquet",
    "read_parquet_truth",
    "read_tum_log",
    "read_tum_truth",
    "read_ulog_log",
    "ulog_streams",
    "write_euroc",
    "write_parquet",
]


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


# --------------------------------------------------------------------------- EuRoC


def is_euroc(probe: Probe) -> bool:
    """A EuRoC ASL folder (``mav0/imu0/data.csv`` ...)."""
    return probe.is_dir and euroc.euroc_root(probe.path) is not None


def _root(path: Path) -> Path:
    root = euroc.euroc_root(path)
    if root is None:
        msg = f"{str(path)!r} is no EuRoC ASL folder (no mav0/imu0/data.csv ...)."
        raise DataError(msg)
    return root


def read_euroc(path: Path, request: ReadRequest) -> Streams:
    """A EuRoC folder: ``imu0``, the pose stream (``leica0`` or ``vicon0``) and ground truth."""
    root = _root(path)
    imu_csv = root / "imu0" / "data.csv"
    imu = euroc.read_stream(imu_csv, "imu", where=str(imu_csv)) if imu_csv.is_file() else empty_imu()
    if not imu_csv.is_file():
        msg = f"{str(path)!r}: the EuRoC folder has no imu0/data.csv, so the log has no IMU samples to replay"
        warnings.warn(msg, DataWarning, stacklevel=2)
    present = [s for s in euroc.POSE_STREAMS if (root / s / "data.csv").is_file()]
    given = request.pose_topic.strip().strip("/") if request.pose_topic is not None else None  # leica0/
    stream = pick("pose stream", given, present, str(path), "--pose-topic (leica0 or vicon0)")
    pose = empty_pose()
    p_bs = q_bs = None
    if stream:
        csv = root / stream / "data.csv"
        if stream not in euroc.POSE_STREAMS:
            msg = (
                f"--pose-topic {request.pose_topic!r}: a EuRoC folder's pose streams are leica0 (position) "
                f"and vicon0 (pose); {str(root)!r} has {present or 'neither'}"
            )
            raise DataError(msg)
        if not csv.is_file():
            msg = f"EuRoC stream {stream!r} not in {str(root)!r}; it has {present or 'no pose stream'}."
            raise DataError(msg)
        pose = euroc.read_stream(csv, "position" if stream == "leica0" else "pose", where=str(csv))
        t_bs = euroc.read_t_bs(root / stream / "sensor.yaml", required=True)
        if t_bs is not None:
            p_bs, q_bs = t_bs
    truth = None
    truth_name = ""
    if request.truth_topic is None:
        for s in euroc.TRUTH_STREAMS:
            csv = root / s / "data.csv"
            if csv.is_file():
                truth = euroc.read_gt_csv(csv, where=str(csv))
                truth_name = s
                break
    meta = LogMeta(
        source=str(path),
        format="euroc",
        imu_topic="imu0" if len(imu) else "",
        pose_topic=stream,
        truth_topic=truth_name,
        msgtypes={"imu0": "euroc/imu", **({stream: f"euroc/{stream}"} if stream else {})},
        frame_ids={"imu": "imu0", **({"pose": stream} if stream else {})},
        p_bs=p_bs,
        q_bs=q_bs,
    )
    return Streams(imu, pose, truth, meta)


def read_euroc_truth(path: Path) -> pd.DataFrame | None:
    """The first ground-truth stream of a EuRoC folder (None when it has none)."""
    root = _root(path)
    for stream in euroc.TRUTH_STREAMS:
        if (root / stream / "data.csv").is_file():
            return euroc.read_gt_csv(root / stream / "data.csv", where=str(root / stream))
    return None


_EUROC_KINDS = {
    "imu0": ("imu", "imu"),
    "leica0": ("position", "position"),
    "vicon0": ("pose", "pose"),
    "state_groundtruth_estimate0": ("truth", "truth"),
    "gt0": ("truth", "truth"),
}


def euroc_streams(path: Path, progress: bool) -> list[StreamInfo]:
    """Every stream folder of a EuRoC folder, read and summarised."""
    del progress  # CSV reads are quick
    root = _root(path)
    streams = []
    for stream, (kind, role) in _EUROC_KINDS.items():
        csv = root / stream / "data.csv"
        if not csv.is_file():
            continue
        frame = (
            euroc.read_gt_csv(csv, where=str(csv))
            if kind == "truth"
            else euroc.read_stream(csv, kind, where=str(csv))
        )
        streams.append(frame_info(stream, f"euroc/{stream}", role, frame))
    return streams


def write_euroc(log: Log, path: Path, compress: bool) -> None:
    """An ASL folder (``compress`` does not apply)."""
    del compress
    euroc.write_euroc(log, path)


def _euroc_header(probe: Probe) -> bool:
    names = probe.header_names
    return any(n.split("[")[0].strip() in ("w_RS_S_x", "p_RS_R_x") for n in names) or bool(
        names and names[0].startswith("time(ns)")
    )


def is_euroc_csv(probe: Probe) -> bool:
    """One EuRoC ``data.csv``: its header names, or rows of at least four comma-separated numbers."""
    if _euroc_header(probe):
        return True
    fields = probe.first_data_line.split(",")
    return bool(probe.first_data_line) and len(fields) >= 4 and all(_is_float(f) for f in fields)


def _euroc_csv_kind(path: Path) -> str:
    with path.open(errors="replace") as fh:
        header = fh.readline()
    names = {n.split("[")[0].strip().lstrip("#").strip() for n in header.split(",")}
    if "w_RS_S_x" in names:
        return "imu"
    if names & {"v_RS_R_x", "vx", "time(ns)"} or ("q_RS_w" in names and "b_w_RS_S_x" in names):
        return "truth"
    if "q_RS_w" in names:
        return "pose"
    if "p_RS_R_x" in names:
        return "position"
    ncols = len(header.split(","))
    return {7: "imu", 4: "position", 8: "pose"}.get(ncols, "truth")


def read_euroc_csv(path: Path, request: ReadRequest) -> Streams:
    """One EuRoC ``data.csv``: IMU, pose, position or ground truth, by its header."""
    del request
    kind = _euroc_csv_kind(path)
    if kind == "truth":
        return single_stream(path, "euroc-csv", kind, euroc.read_gt_csv(path, where=str(path)))
    return single_stream(path, "euroc-csv", kind, euroc.read_stream(path, kind, where=str(path)))


def read_euroc_csv_truth(path: Path) -> pd.DataFrame | None:
    """A EuRoC / vicon2gt ground-truth CSV."""
    return euroc.read_gt_csv(path, where=str(path))


# --------------------------------------------------------------------------- TUM


def is_tum(probe: Probe) -> bool:
    """TUM text: rows of 8 (or 11) whitespace-separated numbers."""
    if _euroc_header(probe):
        return False
    fields = probe.first_data_line.split()
    return len(fields) in (8, 11) and all(_is_float(f) for f in fields)


def read_tum_log(path: Path, request: ReadRequest) -> Streams:
    """A TUM trajectory as the truth stream."""
    del request
    return single_stream(path, "tum", "truth", read_tum(path, where=str(path)))


def read_tum_truth(path: Path) -> pd.DataFrame | None:
    """A TUM trajectory."""
    return read_tum(path, where=str(path))


# --------------------------------------------------------------------------- canonical tables


def is_canonical_csv(probe: Probe) -> bool:
    """A CSV with canonical column names (``t_ns`` and ``px`` or ``ax``)."""
    names = probe.header_names
    return "t_ns" in names and ("px" in names or "ax" in names)


def read_csv(path: Path, request: ReadRequest) -> Streams:
    """A canonical CSV stream."""
    del request
    kind, frame = read_stream_file(path, "csv")
    return single_stream(path, "csv", kind, frame)


def read_csv_truth(path: Path) -> pd.DataFrame | None:
    """A canonical CSV file when it holds a truth stream."""
    kind, frame = read_stream_file(path, "csv")
    return frame if kind == "truth" else None


def is_parquet(probe: Probe) -> bool:
    """A Parquet stream file, or a Log folder written by :func:`estwork.io.save`."""
    if probe.is_dir:
        return (probe.path / "meta.json").is_file() and any(probe.path.glob("*.parquet"))
    return probe.head.startswith(b"PAR1")


def read_parquet(path: Path, request: ReadRequest) -> Streams:
    """A Log folder as saved, or one canonical Parquet stream."""
    del request
    if path.is_dir():
        log, _doc = read_log_dir(path)
        return Streams.of(log)
    kind, frame = read_stream_file(path, "parquet")
    return single_stream(path, "parquet", kind, frame)


def read_parquet_truth(path: Path) -> pd.DataFrame | None:
    """The truth of a Log folder or of a Parquet truth stream."""
    if path.is_dir():
        return read_log_dir(path)[0].truth
    kind, frame = read_stream_file(path, "parquet")
    return frame if kind == "truth" else None


def write_parquet(log: Log, path: Path, compress: bool) -> None:
    """A Log folder: one Parquet file per stream and ``meta.json`` (``compress`` does not apply)."""
    del compress
    write_log_dir(log, path)


# --------------------------------------------------------------------------- PX4 ULog, HDF5, named CSV


def is_ulog(probe: Probe) -> bool:
    """A PX4 ULog file."""
    return probe.head.startswith(b"ULog\x01\x12\x35")


def read_ulog_log(path: Path, request: ReadRequest) -> Streams:
    """``sensor_combined`` as the IMU and a visual or mocap odometry topic as the pose."""
    from estwork.io.ulog import read_ulog

    imu, pose, pose_name = read_ulog(path, request.pose_topic)
    meta = stream_meta(
        path, "ulog", imu_topic="sensor_combined" if imu is not None else "", pose_topic=pose_name
    )
    return Streams(
        imu if imu is not None else empty_imu(),
        pose if pose is not None else empty_pose(),
        None,
        meta,
    )


def ulog_streams(path: Path, progress: bool) -> list[StreamInfo]:
    """Every topic instance of a ULog file."""
    del progress
    from estwork.io.ulog import POSE_TOPICS, ulog_topics

    streams = []
    for topic in sorted(ulog_topics(path), key=lambda t: t.name):
        role = "imu" if topic.name == "sensor_combined" else "pose" if topic.name in POSE_TOPICS else "other"
        streams.append(
            StreamInfo(topic.name, "px4/ulog", role, len(topic.t_ns), **stream_summary(topic.t_ns, None))
        )
    return streams


def is_hdf5(probe: Probe) -> bool:
    """An HDF5 file (the learned-inertial dataset layout)."""
    return probe.head.startswith(b"\x89HDF\r\n\x1a\n")


def read_hdf5_log(path: Path, request: ReadRequest) -> Streams:
    """IMU and the target trajectory as truth."""
    del request
    from estwork.io.hdf5 import read_hdf5

    imu, truth = read_hdf5(path)
    meta = stream_meta(path, "hdf5", imu_topic="imu", truth_topic="traj_target" if truth is not None else "")
    return Streams(imu, empty_pose(), truth, meta)


def is_named_csv(probe: Probe) -> bool:
    """An Xsens-style IMU or NED position CSV export."""
    from estwork.io.named_csv import named_csv_kind

    return bool(probe.lines) and named_csv_kind(probe.header_names) is not None


def read_named_csv_log(path: Path, request: ReadRequest) -> Streams:
    """The IMU or position stream of a named-column CSV."""
    del request
    from estwork.io.named_csv import read_named_csv

    kind, frame = read_named_csv(path)
    return single_stream(path, "named-csv", kind, frame)
