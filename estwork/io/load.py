"""``estwork.io.load``: any supported log into a validated :class:`Log`."""

from __future__ import annotations

import dataclasses
import math
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from estwork.errors import DataError, DataWarning
from estwork.io.cache import cache_get, cache_key, cache_put, content_sha256
from estwork.io.format import Format, Option, ReadRequest
from estwork.io.formats import detect
from estwork.io.log import Log
from estwork.io.schema import validate_stream

__all__ = ["MAX_POSE_TIME_OFFSET_S", "load", "read_truth_file"]

TRUTH_FILE_SUFFIXES = frozenset({".txt", ".csv", ".tum"})
"""A ``truth`` argument ending so is a file, never a topic."""
MAX_POSE_TIME_OFFSET_S = 7 * 86400.0
"""Largest accepted ``pose_time_offset_s`` magnitude [s] (one week)."""


def read_truth_file(path: str | Path) -> pd.DataFrame:
    """Ground truth from a TUM text file or a EuRoC / vicon2gt ground-truth CSV, validated.

    Raises:
        DataError: The file is missing or not a trajectory.
    """
    path = Path(path)
    return validate_stream(_read_truth_file(path), "truth", where=str(path), recv_check=False)


def _read_truth_file(path: Path) -> pd.DataFrame:
    fmt = detect(path)
    truth = fmt.read_truth(path) if fmt.read_truth is not None else None
    if truth is None:
        msg = f"{str(path)!r} holds no trajectory ({fmt.name}); give a TUM file or a EuRoC ground-truth CSV"
        if fmt.name in ("ros1", "ros2", "mcap"):  # a bag's truth topic scores that bag only
            msg += ", or the truth topic of the replayed bag itself (--truth /TOPIC)"
        raise DataError(msg + ".")
    return truth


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

    The format is recognised by content (:data:`estwork.io.formats.FORMATS`): ROS 1
    ``.bag``, ROS 2 bag folders (sqlite3 or mcap), bare ``.mcap``/``.db3`` files,
    EuRoC ASL folders or single ``data.csv`` files, TUM trajectories, canonical
    CSV/Parquet streams, Log folders written by :func:`estwork.io.save`, PX4 ULog,
    HDF5 and named-column CSV.  Options a format does not take are ignored.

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
    if not (math.isfinite(pose_time_offset_s) and abs(pose_time_offset_s) <= MAX_POSE_TIME_OFFSET_S):
        msg = (
            f"pose time offset {pose_time_offset_s!r} s is not a finite number within "
            f"±{MAX_POSE_TIME_OFFSET_S:g} s; give the sensor's clock offset in seconds"
        )
        raise DataError(msg)
    fmt = detect(path)
    truth_path: Path | None = None
    truth_topic: str | None = None
    topics = fmt.takes(Option.TRUTH_TOPIC)
    if truth is not None:
        candidate = Path(truth)
        if candidate.suffix.lower() in TRUTH_FILE_SUFFIXES and not candidate.exists():
            msg = f"Truth file {str(truth)!r} does not exist; give a TUM or EuRoC truth file, or a topic."
            raise DataError(msg)
        if topics and str(truth).startswith("/") and not candidate.exists():
            truth_topic = str(truth)
        elif candidate.exists():
            truth_path = candidate
        elif topics:
            truth_topic = str(truth)
        else:
            msg = f"Truth {str(truth)!r} does not exist; give a TUM or EuRoC ground-truth file."
            raise DataError(msg)
    use_cache = cache and fmt.takes(Option.CACHE)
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
    fmt: Format,
    imu_topic: str | None,
    pose_topic: str | None,
    truth_topic: str | None,
    truth_path: Path | None,
    pose_time_offset_s: float,
    sha: str,
    progress: bool,
) -> Log:
    request = ReadRequest(imu_topic, pose_topic, truth_topic if truth_path is None else "", progress)
    streams = fmt.read(path, request)
    imu, pose, truth_frame, meta = streams.imu, streams.pose, streams.truth, streams.meta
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
    _check_imu_rate(imu, f"{where} [{meta.imu_topic or 'imu'}]")
    if truth_frame is not None and len(truth_frame) and len(imu):
        _check_truth_overlap(truth_frame, imu, meta.truth_topic or "truth", where)
        _check_truth_agrees(
            truth_frame, pose, meta.truth_topic or "truth", meta.pose_topic or "pose", meta.p_bs
        )
    offset_s = float(pose_time_offset_s)
    if fmt.takes(Option.KEEPS_OFFSET):
        offset_s += meta.pose_time_offset_s
    meta = dataclasses.replace(meta, sha256=sha or meta.sha256, pose_time_offset_s=offset_s)
    return Log(imu, pose, truth_frame, meta)


def _check_truth_overlap(truth: pd.DataFrame, imu: pd.DataFrame, name: str, where: str) -> None:
    """Refuse a truth whose stamps do not reach into the IMU's span: it belongs to another log.

    Raises:
        DataError: Naming the truth and both spans.
    """
    t0, t1 = int(truth.index[0]), int(truth.index[-1])
    i0, i1 = int(imu.index[0]), int(imu.index[-1])
    if t1 < i0 or t0 > i1:
        msg = (
            f"truth {name!r} (stamps {t0 * 1e-9:.3f} to {t1 * 1e-9:.3f} s) does not overlap the IMU of "
            f"{where} ({i0 * 1e-9:.3f} to {i1 * 1e-9:.3f} s): give this log's ground truth, with its "
            "stamps in seconds on the log's clock"
        )
        raise DataError(msg)
    if len(truth) < 2:
        msg = (
            f"truth {name!r} has one sample (t_ns {t0}); scoring interpolates between samples and "
            "needs two or more: give this log's whole ground truth"
        )
        raise DataError(msg)
    covered = (min(t1, i1) - max(t0, i0)) / max(i1 - i0, 1)
    if covered < TRUTH_COVER_WARN:
        msg = (
            f"truth {name!r} covers {100 * covered:.0f} % of the IMU's span ({t0 * 1e-9:.3f} to "
            f"{t1 * 1e-9:.3f} s against {i0 * 1e-9:.3f} to {i1 * 1e-9:.3f} s): the metrics score only "
            "that part, and --init truth starts there; is it this log's ground truth, on its clock?"
        )
        warnings.warn(msg, DataWarning, stacklevel=4)


IMU_RATE_HZ = (2.0, 40_000.0)
"""Median IMU rates outside these bounds [Hz] are stamps in the wrong unit, not an IMU."""


def _check_imu_rate(imu: pd.DataFrame, where: str) -> None:
    """Refuse an IMU whose median sample period no IMU has (µs or ms stamps read as ns, ...).

    Raises:
        DataError: Naming the stream, its rate and the likely unit mix-up.
    """
    if len(imu) < 3:
        return
    period_s = float(np.median(np.diff(imu.index.to_numpy()))) * 1e-9
    if period_s <= 0:
        return
    rate = 1.0 / period_s
    low, high = IMU_RATE_HZ
    if low <= rate <= high:
        return
    factor = "too close together (µs or ms read as ns?)" if rate > high else "too far apart (ms read as s?)"
    msg = (
        f"{where}: the IMU's median period is {period_s:.3g} s ({rate:.4g} Hz), which no IMU has: its stamps "
        f"look {factor}; write them in the unit the format takes (EuRoC and CSV t_ns: ns; TUM and "
        "time columns: s)"
    )
    raise DataError(msg)


TRUTH_COVER_WARN = 0.5
"""A truth that covers less of the IMU's span than this fraction is warned about."""

TRUTH_POSE_WARN_M = 0.5
"""Median distance [m] between the pose positions and the truth's above which the truth is doubted."""


def _check_truth_agrees(
    truth: pd.DataFrame,
    pose: pd.DataFrame,
    name: str,
    pose_name: str,
    p_bs: tuple[float, ...] | None = None,
) -> None:
    """Warn when the pose sensor's positions lie far from the truth's (another log's truth, another frame).

    The median over the pose stamps inside the truth's span of ``|p_pose − (p_wb + R_wb p_bs)|``,
    the truth's position interpolated linearly and its attitude that of the next truth sample,
    ``p_bs`` the sensor's lever arm as the log states it (zero when it does not).
    """
    cols = ["px", "py", "pz"]
    if len(truth) < 2 or not len(pose) or not (set(cols) <= set(truth.columns) & set(pose.columns)):
        return
    t_truth = truth.index.to_numpy()
    t_pose = pose.index.to_numpy()
    inside = (t_pose >= t_truth[0]) & (t_pose <= t_truth[-1])
    if inside.sum() < 10:
        return
    t = t_pose[inside].astype(np.float64)
    tt = t_truth.astype(np.float64)
    d = np.stack([pose[c].to_numpy()[inside] - np.interp(t, tt, truth[c].to_numpy()) for c in cols], axis=1)
    quat = ["qx", "qy", "qz", "qw"]
    if p_bs is not None and len(p_bs) == 3 and any(p_bs) and set(quat) <= set(truth.columns):
        from estwork.conventions import quat_to_rotmat_rows

        nearest = np.clip(np.searchsorted(t_truth, t_pose[inside]), 0, len(t_truth) - 1)
        R = quat_to_rotmat_rows(truth[quat].to_numpy()[nearest]).reshape(-1, 3, 3)  # noqa: N806
        d -= np.einsum("nij,j->ni", R, np.asarray(p_bs, dtype=np.float64))
    median = float(np.nanmedian(np.linalg.norm(d, axis=1)))
    if median > TRUTH_POSE_WARN_M:
        msg = (
            f"the positions of pose {pose_name!r} lie a median {median:.2f} m from those of truth {name!r}: "
            "is the truth this log's, in the pose's world frame, and on its clock (estwork calibrate)? "
            "The metrics are scored against it as it is"
        )
        warnings.warn(msg, DataWarning, stacklevel=4)
