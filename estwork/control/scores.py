"""The EuRoC 2014 Challenge 3 scores of a closed-loop flight (DESIGN §7).

The official scorer is not public; DESIGN §7 defines the three figures:

- **position RMS** ``√(mean ‖p − p_ref‖²)`` over the samples with ``t ≥ window_start_s``;
- **angular-velocity RMS** ``√(mean ‖ω‖²)`` of the true body rates over the same window;
- **settling time**: from the disturbance onset until ``‖p − p_ref‖`` enters the band
  ``band_m`` and stays inside it to the end of the flight.

Times are relative to the first sample (``t_ns[0]`` is the start of the flight).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from estwork.typing import FloatArray, IntArray

__all__ = [
    "SEED_SCORES",
    "SETTLING_BAND_M",
    "WINDOW_START_S",
    "ContestScores",
    "contest_scores",
    "score_summary",
    "settling_time",
]

SETTLING_BAND_M = 0.05
"""Half-width of the settling band around the reference [m] (DESIGN §7)."""


@dataclass(frozen=True, slots=True)
class ContestScores:
    """The three contest figures of one flight.

    Attributes:
        position_rms_m: RMS of ``‖p − p_ref‖`` over the window [m].
        angular_velocity_rms_radps: RMS of ``‖ω‖`` over the window [rad/s].
        settling_time_s: Seconds from the disturbance onset until the error stays inside the
            band; ``None`` without a disturbance, ``inf`` when it never settles.
        final_position_error_m: ``‖p − p_ref‖`` at the last sample [m] (None when not known,
            as for the seed team's figures).
    """

    position_rms_m: float
    angular_velocity_rms_radps: float
    settling_time_s: float | None
    final_position_error_m: float | None = None

    @property
    def settled(self) -> bool | None:
        """True when it settled, False when it never did, None without a disturbance."""
        if self.settling_time_s is None:
            return None
        return math.isfinite(self.settling_time_s)

    def as_dict(self) -> dict[str, float | None]:
        """The ``metrics.json`` keys (DESIGN §10) and their values."""
        return {
            "position_rms_m": self.position_rms_m,
            "angular_velocity_rms_radps": self.angular_velocity_rms_radps,
            "settling_time_s": self.settling_time_s,
        }

    def settling_dict(self) -> dict[str, bool | float | None]:
        """``settled`` (true, false, or None without a disturbance) and ``final_position_error_m``.

        They tell a flight that never settled (``settling_time_s`` ``inf``, null in strict JSON)
        from one that had nothing to settle from (``settling_time_s`` None).
        """
        return {"settled": self.settled, "final_position_error_m": self.final_position_error_m}

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any]) -> ContestScores:
        """The scores of :meth:`as_dict` (and ``final_position_error_m``); other keys are ignored.

        Raises:
            KeyError: One of the three contest keys is missing.
        """
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in doc.items() if k in names})


SEED_SCORES: dict[str, ContestScores] = {
    "t3_1_hover": ContestScores(0.027, 0.014, None),
    "t3_2_wind": ContestScores(0.031, 0.041, 4.63),
    "t3_3_gust": ContestScores(0.070, 0.017, 5.76),
}
"""The seed team's published figures per task (the closed loop's targets)."""


WINDOW_START_S = 10.0
"""Start of the position-RMS window after the first sample [s] (DESIGN §7)."""


def settling_time(t_s: FloatArray, error_m: FloatArray, onset_s: float, band_m: float) -> float:
    """Seconds from ``onset_s`` until ``error_m`` enters ``band_m`` and stays inside to the end.

    The error is taken as piecewise constant between samples: the flight counts as settled at
    the first sample after the last one outside the band (at ``onset_s`` when no sample after
    the onset is outside it).

    Args:
        t_s: Sample times [s], increasing, shape (N,).
        error_m: Position error norms [m], shape (N,).
        onset_s: Disturbance onset [s].
        band_m: Band half-width [m].

    Returns:
        The settling time [s]; ``inf`` when the last sample is outside the band.
    """
    after = t_s >= onset_s
    t_after, e_after = t_s[after], error_m[after]
    outside = np.flatnonzero(e_after >= band_m)
    if len(outside) == 0:
        return 0.0
    last = int(outside[-1])
    if last == len(t_after) - 1:
        return float("inf")
    return float(t_after[last + 1] - onset_s)


def contest_scores(
    t_ns: IntArray,
    p_wb: FloatArray,
    p_ref: FloatArray,
    omega_b: FloatArray,
    *,
    window_start_s: float = WINDOW_START_S,
    disturbance_onset_s: float | None = None,
    band_m: float = SETTLING_BAND_M,
) -> ContestScores:
    """The contest scores of a flight.

    Args:
        t_ns: Sample stamps [ns], increasing, shape (N,); times are relative to ``t_ns[0]``.
        p_wb: True body position in world [m], shape (N, 3).
        p_ref: Reference position in world [m], shape (N, 3).
        omega_b: True body rates ω_wb_b [rad/s], shape (N, 3).
        window_start_s: Start of the RMS window, relative to the first sample [s].
        disturbance_onset_s: Disturbance onset relative to the first sample [s]; ``None``
            gives no settling time, and so does an onset after the last sample (a flight
            that ends before its disturbance starts has nothing to settle from).
        band_m: Settling band [m].

    Returns:
        The three figures and the error at the last sample.

    Raises:
        ValueError: On mismatched shapes or an empty window.
    """
    t_ns = np.asarray(t_ns, dtype=np.int64)
    p_wb, p_ref, omega_b = (np.asarray(a, dtype=np.float64) for a in (p_wb, p_ref, omega_b))
    n = len(t_ns)
    for name, a in (("p_wb", p_wb), ("p_ref", p_ref), ("omega_b", omega_b)):
        if a.shape != (n, 3):
            msg = f"{name} must have shape ({n}, 3), got {a.shape}"
            raise ValueError(msg)
    t_s = (t_ns - t_ns[0]) * 1e-9 if n else np.zeros(0)
    window = t_s >= window_start_s
    if not np.any(window):
        span = t_s[-1] if n else 0.0
        msg = f"No samples at or after window_start_s = {window_start_s} s (the flight lasts {span} s)"
        raise ValueError(msg)
    err = np.linalg.norm(p_wb - p_ref, axis=1)
    rate = np.linalg.norm(omega_b, axis=1)
    onset_s = disturbance_onset_s
    felt = onset_s is not None and n > 0 and onset_s <= t_s[-1]
    settle = settling_time(t_s, err, onset_s, band_m) if onset_s is not None and felt else None
    return ContestScores(
        float(np.sqrt(np.mean(err[window] ** 2))),
        float(np.sqrt(np.mean(rate[window] ** 2))),
        settle,
        float(err[-1]),
    )


def score_summary(per_flight: Sequence[ContestScores | None]) -> dict[str, dict[str, float | None]]:
    """Mean and worst (largest) of each score over several flights (seeds) of one task.

    Args:
        per_flight: The scores of each flight; None for a flight stopped before the window.

    Returns:
        ``{key: {"mean": …, "worst": …}}`` for each key of :meth:`ContestScores.as_dict`.
        A flight that never settles (``inf``) or has no scores makes that key's mean and
        worst ``inf``; a key no flight has (settling in still air) gives None for both.
    """
    keys = ("position_rms_m", "angular_velocity_rms_radps", "settling_time_s")
    out: dict[str, dict[str, float | None]] = {}
    for key in keys:
        values = [math.inf if s is None else getattr(s, key) for s in per_flight]
        present = [float(v) for v in values if v is not None]
        if not present:
            out[key] = {"mean": None, "worst": None}
            continue
        out[key] = {"mean": math.fsum(present) / len(present), "worst": max(present)}
    return out
