"""``estwork.io.load``: any supported log into a validated :class:`Log`."""

from __future__ import annotations

import dataclasses
import os
import sys
import tempfile
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import pandas as pd

from estwork.errors import AmbiguousStreamError, DataError, DataWarning
from estwork.io import bag as bagio
from estwork.io import euroc
from estwork.io.cache import cache_get, cache_key, cache_put, content_sha256
from estwork.io.detect import BAG_FORMATS, detect_format
from estwork.io.log import Log, LogMeta
from estwork.io.schema import empty_imu, empty_pose, validate_stream
from estwork.io.table import read_log_dir, read_stream_file
from estwork.io.tum import read_tum

__all__ = ["load", "read_truth_file"]


@contextmanager
def bag_path(path: Path, fmt: str) -> Iterator[Path]:
    """A path AnyReader accepts: it tells ROS 1 from ROS 2 by the ``.bag`` suffix."""
    wrong = fmt != "ros1" and path.suffix == ".bag" and path.is_file()
    if not wrong:
        yield path
        return
    with tempfile.TemporaryDirectory(prefix="estwork-") as tmp:
        link = Path(tmp) / (path.stem + (".mcap" if fmt == "mcap" else ".db3"))
        os.symlink(path.resolve(), link)
        yield link


def progress_bar(total: int, enabled: bool, desc: str) -> tuple[Callable[[int], None], Callable[[], None]]:
    """A tqdm bar on stderr when ``enabled``; returns (tick, close)."""
    if not enabled:
        return (lambda _n: None), (lambda: None)
    from tqdm import tqdm

    bar = tqdm(total=total, unit="msg", unit_scale=True, desc=desc, file=sys.stderr, leave=False)
    return bar.update, bar.close


def read_truth_file(path: str | Path) -> pd.DataFrame:
    """Ground truth from a TUM text file or a EuRoC / vicon2gt ground-truth CSV, validated.

    Raises:
        DataError: The file is missing or not a trajectory.
    """
    path = Path(path)
    return validate_stream(_read_truth_file(path), "truth", where=str(path), recv_check=False)


def _read_truth_file(path: Path) -> pd.DataFrame:
    fmt = detect_format(path)
    if fmt == "tum":
        return read_tum(path, where=str(path))
    if fmt == "euroc-csv":
        return euroc.read_gt_csv(path, where=str(path))
    if fmt in ("csv", "parquet"):
        kind, frame = read_stream_file(path, fmt)
        if kind == "truth":
            return frame
    if fmt == "euroc":
        root = euroc.euroc_root(path)
        assert root is not None
        for stream in euroc.TRUTH_STREAMS:
            if (root / stream / "data.csv").is_file():
                return euroc.read_gt_csv(root / stream / "data.csv", where=str(root / stream))
    msg = f"{str(path)!r} holds no trajectory ({fmt}); give a TUM file or a EuRoC ground-truth CSV."
    raise DataError(msg)


def _pick(kind: str, given: str | None, candidates: list[str], where: str, option: str) -> str:
    if given is not None:
        return given
    if len(candidates) == 1:
        return candidates[0]
    if len(candidates) > 1:
        msg = f"{where} has several {kind} candidates {candidates}; choose one with {option}."
        raise AmbiguousStreamError(msg)
    return ""


def _read_bag(
    path: Path,
    fmt: str,
    imu_topic: str | None,
    pose_topic: str | None,
    truth: str | None,
    progress: bool,
) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame | None, LogMeta]:
    where = str(path)
    with bag_path(path, fmt) as bp, bagio.open_bag(bp, ros1=fmt == "ros1") as reader:
        topics = dict(reader.topics)
        imus = [t for t, m in topics.items() if m == bagio.IMU_TYPE]
        poses = [
            t
            for t, m in topics.items()
            if m in bagio.POSE_TYPES and not bagio.is_truth_topic(t) and not bagio.is_extrinsic_topic(t)
        ]
        truths = [t for t, m in topics.items() if m in bagio.POSE_TYPES and bagio.is_truth_topic(t)]
        imu_t = _pick("IMU topic", imu_topic, imus, where, "--imu-topic")
        pose_t = _pick("pose topic", pose_topic, poses, where, "--pose-topic")
        truth_t = _pick("truth topic", None, truths, where, "--truth") if truth is None else truth
        for topic, role, valid in (
            (imu_t, "IMU", (bagio.IMU_TYPE,)),
            (pose_t, "pose", bagio.POSE_TYPES),
            (truth_t, "truth", bagio.POSE_TYPES),
        ):
            if topic and topic not in topics:
                have = sorted(t for t, m in topics.items() if m in valid)
                msg = f"{role} topic {topic!r} not in {where}; topics of a {role} type: {have}."
                raise DataError(msg)
            if topic and topics[topic] not in valid:
                msg = (
                    f"{role} topic {topic!r} in {where} is {topics[topic]}; a {role} topic must be "
                    f"one of {list(valid)}."
                )
                raise DataError(msg)
        bias = {"velocity": f"{truth_t}/velocity"} if truth_t else {}
        bias |= {k: f"{truth_t}/bias_{k}" for k in ("accel", "gyro")} if truth_t else {}
        bias = {k: t for k, t in bias.items() if topics.get(t) == bagio.BIAS_TYPE}
        extrinsic = f"{pose_t}/extrinsic" if pose_t else ""
        if topics.get(extrinsic) != bagio.EXTRINSIC_TYPE:
            extrinsic = ""
        wanted = [t for t in (imu_t, pose_t, truth_t, *bias.values(), extrinsic) if t]
        total = sum(reader.counts[t] for t in wanted)
        tick, close = progress_bar(total, progress, f"loading {path.name}")
        try:
            data = bagio.read_topics(reader, wanted, tick=tick)
        finally:
            close()
        imu = bagio.to_imu_frame(data[imu_t], where) if imu_t else empty_imu()
        pose = bagio.to_pose_frame(data[pose_t], where) if pose_t else empty_pose()
        truth_frame = (
            bagio.to_truth_frame(data[truth_t], where, {k: data[t] for k, t in bias.items()})
            if truth_t
            else None
        )
        frame_ids: dict[str, str] = {}
        for key, topic in (("imu", imu_t), ("pose", pose_t), ("truth", truth_t)):
            if topic:
                dec = data[topic].decoded
                if dec.frame_ids:
                    frame_ids[key] = dec.frame_ids[0]
                if dec.child_frame_ids:
                    frame_ids[f"{key}_child"] = dec.child_frame_ids[0]
        if "pose" in frame_ids:
            frame_ids.setdefault("world", frame_ids["pose"])
        p_bs = q_bs = None
        if extrinsic and len(data[extrinsic].decoded.t_ns):
            ext = data[extrinsic].decoded
            p_bs = tuple(float(v) for v in ext.cols("transform.translation.", "xyz")[0])
            q_bs = tuple(float(v) for v in ext.cols("transform.rotation.", "xyzw")[0])
            if ext.child_frame_ids:
                frame_ids.setdefault("pose_child", ext.child_frame_ids[0])
        meta = LogMeta(
            source=str(path),
            format="ros1" if fmt == "ros1" else f"ros2-{_storage(path)}",
            imu_topic=imu_t,
            pose_topic=pose_t,
            truth_topic=truth_t,
            msgtypes={t: topics[t] for t in wanted},
            frame_ids=frame_ids,
            p_bs=p_bs,  # type: ignore[arg-type]
            q_bs=q_bs,  # type: ignore[arg-type]
        )
    return imu, pose, truth_frame, meta


def _storage(path: Path) -> str:
    if path.is_file():
        with path.open("rb") as fh:
            return "mcap" if fh.read(1) == b"\x89" else "sqlite3"
    return "mcap" if any(path.glob("*.mcap")) else "sqlite3"


def _read_euroc(
    path: Path, pose_topic: str | None, truth: str | None
) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame | None, LogMeta]:
    root = euroc.euroc_root(path)
    assert root is not None
    imu_csv = root / "imu0" / "data.csv"
    imu = euroc.read_stream(imu_csv, "imu", where=str(imu_csv)) if imu_csv.is_file() else empty_imu()
    present = [s for s in euroc.POSE_STREAMS if (root / s / "data.csv").is_file()]
    stream = _pick("pose stream", pose_topic, present, str(path), "--pose-topic (leica0 or vicon0)")
    pose = empty_pose()
    p_bs = q_bs = None
    if stream:
        csv = root / stream / "data.csv"
        if not csv.is_file():
            msg = f"EuRoC stream {stream!r} not in {str(root)!r}; it has {present or 'no pose stream'}."
            raise DataError(msg)
        pose = euroc.read_stream(csv, "position" if stream == "leica0" else "pose", where=str(csv))
        t_bs = euroc.read_t_bs(root / stream / "sensor.yaml")
        if t_bs is not None:
            p_bs, q_bs = t_bs
    truth_frame = None
    truth_name = ""
    if truth is None:
        for s in euroc.TRUTH_STREAMS:
            csv = root / s / "data.csv"
            if csv.is_file():
                truth_frame = euroc.read_gt_csv(csv, where=str(csv))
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
    return imu, pose, truth_frame, meta


def _read_any(
    path: Path,
    fmt: str,
    imu_topic: str | None,
    pose_topic: str | None,
    truth: str | None,
    progress: bool,
) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame | None, LogMeta]:
    if fmt in BAG_FORMATS:
        return _read_bag(path, fmt, imu_topic, pose_topic, truth, progress)
    if fmt == "euroc":
        return _read_euroc(path, pose_topic, truth)
    if fmt == "parquet-dir":
        log, _doc = read_log_dir(path)
        return log.imu, log.pose, log.truth, log.meta
    if fmt == "euroc-csv":
        csv_kind = _euroc_csv_kind(path)
        if csv_kind == "truth":
            frame = euroc.read_gt_csv(path, where=str(path))
            return (
                empty_imu(),
                empty_pose(),
                frame,
                LogMeta(source=str(path), format=fmt, truth_topic=path.name),
            )
        frame = euroc.read_stream(path, csv_kind, where=str(path))
        if csv_kind == "imu":
            return (
                frame,
                empty_pose(),
                None,
                LogMeta(source=str(path), format=fmt, imu_topic=path.name),
            )
        return empty_imu(), frame, None, LogMeta(source=str(path), format=fmt, pose_topic=path.name)
    if fmt == "tum":
        return (
            empty_imu(),
            empty_pose(),
            read_tum(path, where=str(path)),
            LogMeta(source=str(path), format=fmt, truth_topic=path.name),
        )
    if fmt in ("ulog", "hdf5", "named-csv"):
        return _read_other(path, fmt, pose_topic)
    kind, frame = read_stream_file(path, fmt)
    meta = LogMeta(source=str(path), format=fmt, **{f"{kind}_topic": path.name})
    if kind == "imu":
        return frame, empty_pose(), None, meta
    if kind == "pose":
        return empty_imu(), frame, None, meta
    return empty_imu(), empty_pose(), frame, meta


def _read_other(
    path: Path, fmt: str, pose_topic: str | None
) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame | None, LogMeta]:
    """PX4 ULog, HDF5 and named-column CSV files."""
    if fmt == "ulog":
        from estwork.io.ulog import read_ulog

        imu, pose, pose_name = read_ulog(path, pose_topic)
        meta = LogMeta(
            source=str(path),
            format=fmt,
            imu_topic="sensor_combined" if imu is not None else "",
            pose_topic=pose_name,
        )
        return (
            imu if imu is not None else empty_imu(),
            pose if pose is not None else empty_pose(),
            None,
            meta,
        )
    if fmt == "hdf5":
        from estwork.io.hdf5 import read_hdf5

        imu, truth_frame = read_hdf5(path)
        meta = LogMeta(
            source=str(path),
            format=fmt,
            imu_topic="imu",
            truth_topic="traj_target" if truth_frame is not None else "",
        )
        return imu, empty_pose(), truth_frame, meta
    from estwork.io.named_csv import read_named_csv

    kind, frame = read_named_csv(path)
    if kind == "imu":
        return frame, empty_pose(), None, LogMeta(source=str(path), format=fmt, imu_topic=path.name)
    return empty_imu(), frame, None, LogMeta(source=str(path), format=fmt, pose_topic=path.name)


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


def load(
    path: str | Path,
    *,
    imu_topic: str | None = None,
    pose_topic: str | None = None,
    truth: str | Path | None = None,
    pose_time_offset_s: float = 0.0,
    cache: bool = True,
    progress: bool = False,
) -> Log:
    """Load a log of any supported format into a validated :class:`Log`.

    The format is recognised by content: ROS 1 ``.bag``, ROS 2 bag folders
    (sqlite3 or mcap), bare ``.mcap``/``.db3`` files, EuRoC ASL folders or single
    ``data.csv`` files, TUM trajectories, canonical CSV/Parquet streams and Log
    folders written by :func:`estwork.io.save`.

    Args:
        path: The log.
        imu_topic: IMU topic; found by type when None (several is an error).
        pose_topic: Pose topic, or EuRoC stream (``leica0``, ``vicon0``); found by type
            when None.  Topics whose name contains "truth" are never picked as pose.
        truth: A topic of the same bag, a TUM / EuRoC ground-truth file, or None to
            use a truth topic or EuRoC ground-truth stream when the log has one.
        pose_time_offset_s: Added to every pose stamp [s], for sensors whose clock is
            off (arrival times are kept).
        cache: Use the Parquet cache for bags (see :mod:`estwork.io.cache`).
        progress: Show a progress bar on stderr while decoding.

    Returns:
        The validated Log.

    Raises:
        DataError: Missing, damaged or unrecognised input, missing or ambiguous
            topics, and data that fails validation.
    """
    path = Path(path)
    fmt = detect_format(path)
    truth_path: Path | None = None
    truth_topic: str | None = None
    if truth is not None:
        candidate = Path(truth)
        if fmt in BAG_FORMATS and str(truth).startswith("/") and not candidate.exists():
            truth_topic = str(truth)
        elif candidate.exists():
            truth_path = candidate
        elif fmt in BAG_FORMATS:
            truth_topic = str(truth)
        else:
            msg = f"Truth {str(truth)!r} does not exist; give a TUM or EuRoC ground-truth file."
            raise DataError(msg)
    use_cache = cache and fmt in BAG_FORMATS
    key = ""
    if use_cache:
        options = {
            "imu_topic": imu_topic,
            "pose_topic": pose_topic,
            "truth_topic": truth_topic,
            "truth_file": _file_id(truth_path),
            "pose_time_offset_s": pose_time_offset_s,
        }
        key = cache_key(path, options)
        hit = cache_get(key)
        if hit is not None:
            log, messages = hit
            for text in messages:
                warnings.warn(text, DataWarning, stacklevel=2)
            return log
    pending: list[warnings.WarningMessage] = []
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", DataWarning)
            try:
                log = _load_fresh(
                    path,
                    fmt,
                    imu_topic,
                    pose_topic,
                    truth_topic,
                    truth_path,
                    pose_time_offset_s,
                    content_sha256(path),
                    progress,
                )
            finally:
                pending = list(caught)
    finally:  # re-issued outside, so that callers see them even when loading failed
        for w in pending:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    messages = [str(w.message) for w in pending if issubclass(w.category, DataWarning)]
    if use_cache:
        cache_put(key, log, messages)
    return log


def _file_id(path: Path | None) -> list[object] | None:
    if path is None:
        return None
    st = path.stat()
    return [str(path.resolve()), st.st_size, st.st_mtime_ns]


def _load_fresh(
    path: Path,
    fmt: str,
    imu_topic: str | None,
    pose_topic: str | None,
    truth_topic: str | None,
    truth_path: Path | None,
    pose_time_offset_s: float,
    sha: str,
    progress: bool,
) -> Log:
    imu, pose, truth_frame, meta = _read_any(
        path, fmt, imu_topic, pose_topic, truth_topic if truth_path is None else "", progress
    )
    if truth_path is not None:
        truth_frame = _read_truth_file(truth_path)
        meta = dataclasses.replace(meta, truth_topic=str(truth_path))
    if pose_time_offset_s and len(pose):
        offset_ns = round(pose_time_offset_s * 1e9)
        pose = pose.set_axis(pd.Index(pose.index.to_numpy() + offset_ns, name="t_ns"), axis=0)
    where = str(path)
    imu = validate_stream(imu, "imu", where=f"{where} [{meta.imu_topic or 'imu'}]")
    pose = validate_stream(pose, "pose", where=f"{where} [{meta.pose_topic or 'pose'}]", recv_check=True)
    if truth_frame is not None:
        truth_frame = validate_stream(
            truth_frame, "truth", where=f"{where} [{meta.truth_topic or 'truth'}]", recv_check=False
        )
    meta = dataclasses.replace(
        meta,
        sha256=sha or meta.sha256,
        pose_time_offset_s=float(pose_time_offset_s) + meta.pose_time_offset_s
        if fmt == "parquet-dir"
        else float(pose_time_offset_s),
    )
    return Log(imu, pose, truth_frame, meta)
