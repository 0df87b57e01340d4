"""Truth at given stamps: the one association that ``replay`` (initial state) and ``eval`` use."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from estwork.conventions import QUAT_COLUMNS, quat_slerp_batch
from estwork.typing import FloatArray

__all__ = ["TruthAtStamps", "associate_pv", "associate_truth"]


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
    at = _Bracket(truth, t_ns, max_gap_ns)
    columns = set(truth.columns)
    return TruthAtStamps(
        mask=at.mask,
        p_wb=at.linear(("px", "py", "pz")),
        v_wb=at.linear(("vx", "vy", "vz")),
        q_wb=quat_slerp_batch(at.base, at.truth[list(QUAT_COLUMNS)].to_numpy(), at.ts),
        b_a=at.linear(("bax", "bay", "baz")) if {"bax", "bay", "baz"} <= columns else None,
        b_g=at.linear(("bgx", "bgy", "bgz")) if {"bgx", "bgy", "bgz"} <= columns else None,
    )


def associate_pv(truth: pd.DataFrame, t_ns: NDArray[np.int64]) -> tuple[NDArray[np.bool_], FloatArray]:
    """Position and velocity of :func:`associate_truth` alone (no slerp of the attitude).

    Args:
        truth: Truth frame (DESIGN §2).
        t_ns: Stamps [ns], shape (N,).

    Returns:
        ``(mask, pv)``: which stamps have truth, shape (N,) bool, and ``[p_wb, v_wb]`` [m, m/s]
        at those stamps, shape (M, 6) — the same floats as ``associate_truth``'s.
    """
    at = _Bracket(truth, t_ns, None)
    return at.mask, np.hstack([at.linear(("px", "py", "pz")), at.linear(("vx", "vy", "vz"))])


class _Bracket:
    """The stamps inside the truth span and the truth samples that bracket them.

    Attributes:
        mask: Which stamps have truth, shape (N,) bool.
        ts: Their times from the first truth sample [s], shape (M,).
        base: The bracketing truth samples' times from the first truth sample [s].
        truth: Those samples (a slice of the frame).
    """

    def __init__(self, truth: pd.DataFrame, t_ns: NDArray[np.int64], max_gap_ns: int | None) -> None:
        tt = truth.index.to_numpy()
        t = np.asarray(t_ns, dtype=np.int64)
        mask = (t >= tt[0]) & (t <= tt[-1])
        if max_gap_ns is not None and len(tt) > 1:
            right = np.clip(np.searchsorted(tt, t, side="left"), 1, len(tt) - 1)
            on_sample = tt[right] == t
            gap = tt[right] - tt[right - 1]
            mask &= on_sample | (tt[np.maximum(right - 1, 0)] == t) | (gap <= max_gap_ns)
        self.mask = mask
        self.ts = (t[mask] - tt[0]) * 1e-9
        lo, hi = 0, len(tt)
        if len(self.ts):  # only the samples that bracket the stamps: each value comes from its two neighbours
            lo = max(int(np.searchsorted(tt, t[mask].min(), side="left")) - 1, 0)
            hi = min(int(np.searchsorted(tt, t[mask].max(), side="right")) + 1, len(tt))
            if hi - lo < len(tt):
                truth = truth.iloc[lo:hi]
        self.truth = truth
        self.base = (tt[lo:hi] - tt[0]) * 1e-9  # times from the first truth sample, as for the whole series

    def linear(self, cols: tuple[str, str, str]) -> FloatArray:
        """Three columns interpolated linearly at the stamps, shape (M, 3)."""
        return np.column_stack([np.interp(self.ts, self.base, self.truth[c].to_numpy()) for c in cols])
