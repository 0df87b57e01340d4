"""The slice of a log that ``tune --window-s`` fits on.

A noise fit needs motion (a sensor at rest shows neither vibration nor its bias
walk through the accelerations), so the window is the one of the given length where
the pose stream moves most (:func:`~estwork.eval.time_offset.motion_window`, as the
clock calibration uses), starting no earlier than the first truth sample (so that
``--init truth`` can start there).  Its IMU samples, measurements (by stamp) and
truth are kept; the replay starts at the window's first IMU sample.
"""

from __future__ import annotations

import dataclasses

import pandas as pd

from estwork.errors import DataError
from estwork.eval.time_offset import motion_window
from estwork.io.log import Log

__all__ = ["log_window"]

_TRUTH_MARGIN_NS = 100_000_000
"""Truth kept either side of the window [ns] (interpolation at its ends)."""


def log_window(log: Log, window_s: float) -> Log:
    """The ``window_s`` seconds of ``log`` with the most motion.

    Args:
        log: The whole log.
        window_s: Window length [s], > 0; a log shorter than that is returned whole.

    Returns:
        The log cut to the window (``imu``, ``pose`` by stamp, ``truth`` with a 0.1 s margin).

    Raises:
        DataError: The window holds no measurement.
    """
    if not window_s > 0:
        msg = f"--window-s must be positive, got {window_s}"
        raise ValueError(msg)
    t_imu = log.imu.index.to_numpy()
    if not len(log.pose) or not len(t_imu) or (int(t_imu[-1]) - int(t_imu[0])) * 1e-9 <= window_s:
        return log
    earliest = int(log.truth.index[0]) if log.truth is not None and len(log.truth) else None
    start, stop = motion_window(log, window_s, earliest_ns=earliest)

    def cut(frame: pd.DataFrame, margin_ns: int = 0) -> pd.DataFrame:
        t = frame.index.to_numpy()
        return frame[(t >= start - margin_ns) & (t <= stop + margin_ns)]

    pose = cut(log.pose)
    if not len(pose):
        msg = f"{log.meta.source}: the {window_s:g} s tune window holds no measurement; widen --window-s"
        raise DataError(msg)
    truth = None if log.truth is None else cut(log.truth, _TRUTH_MARGIN_NS)
    return dataclasses.replace(log, imu=cut(log.imu), pose=pose, truth=truth)
