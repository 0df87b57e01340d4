"""Truth at given stamps: the one association that ``replay`` (initial state) and ``eval`` use."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from estwork.conventions import QUAT_COLUMNS, quat_slerp_batch
from estwork.typing import FloatArray

__all__ = ["TruthAtStamps", "associate_truth"]


@dataclass(frozen=True, slots=True)
class TruthAtStamps:
    """Truth interpolated at the stamps that it covers.

    Attributes:
        mask: Which of the asked stamps have truth, shape (N,) bool.
        p_wb: Body position in world [m], shape (M, 3), M = ``mask.sum()``.
        v_wb: Body velocity in world [m/s], shape (M, 3).
        q_wb: Body attitude R_wb (x, y, z, w, ``qw >= 0``), shape (M, 4).
        b_a: Accelerometer bias [m/s²], shape (M, 3), or None without bias columns.
        b_g: Gyro bias [rad/s], shape (M, 3), or None without bias columns.
    """

    mask: NDArray[np.bool_]
    p_wb: FloatArray
    v_wb: FloatArray
    q_wb: FloatArray
    b_a: FloatArray | None = None
    b_g: FloatArray | None = None


def associate_truth(
    truth: pd.DataFrame, t_ns: NDArray[np.int64], *, max_gap_ns: int | None = None
) -> TruthAtStamps:
    """Truth at ``t_ns``: position, velocity and biases linear, attitude by slerp.

    Args:
        truth: Truth frame (DESIGN §2), index ``t_ns`` increasing, columns ``px … qw`` and
            optionally ``bax … bgz``.
        t_ns: Stamps [ns], shape (N,).
        max_gap_ns: Stamps inside a gap between truth samples longer than this [ns] get no
            truth (a motion-capture dropout); None interpolates across any gap.

    Returns:
        The truth at the stamps inside the truth span (and outside long gaps).
    """
    tt = truth.index.to_numpy()
    t = np.asarray(t_ns, dtype=np.int64)
    mask = (t >= tt[0]) & (t <= tt[-1])
    if max_gap_ns is not None and len(tt) > 1:
        right = np.clip(np.searchsorted(tt, t, side="left"), 1, len(tt) - 1)
        on_sample = tt[right] == t
        gap = tt[right] - tt[right - 1]
        mask &= on_sample | (tt[np.maximum(right - 1, 0)] == t) | (gap <= max_gap_ns)
    ts = (t[mask] - tt[0]) * 1e-9
    lo, hi = 0, len(tt)
    if len(ts):  # only the samples that bracket the stamps: each value comes from its two neighbours
        lo = max(int(np.searchsorted(tt, t[mask].min(), side="left")) - 1, 0)
        hi = min(int(np.searchsorted(tt, t[mask].max(), side="right")) + 1, len(tt))
        if hi - lo < len(tt):
            truth = truth.iloc[lo:hi]
    base = (tt[lo:hi] - tt[0]) * 1e-9  # times from the first truth sample, as for the whole series

    def lin(cols: tuple[str, str, str]) -> FloatArray:
        return np.column_stack([np.interp(ts, base, truth[c].to_numpy()) for c in cols])

    columns = set(truth.columns)
    return TruthAtStamps(
        mask=mask,
        p_wb=lin(("px", "py", "pz")),
        v_wb=lin(("vx", "vy", "vz")),
        q_wb=quat_slerp_batch(base, truth[list(QUAT_COLUMNS)].to_numpy(), ts),
        b_a=lin(("bax", "bay", "baz")) if {"bax", "bay", "baz"} <= columns else None,
        b_g=lin(("bgx", "bgy", "bgz")) if {"bgx", "bgy", "bgz"} <= columns else None,
    )
