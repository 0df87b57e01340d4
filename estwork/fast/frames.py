"""The engine's frames (``states``, ``innovations``, ``filtered``, ``stats``) from a kernel's arrays."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from estwork.fast.api import FastInputs, FastResult, kernel_names
from estwork.replay.estimates import state_frame

__all__ = ["FastFrames", "to_frames"]


@dataclass(frozen=True, slots=True)
class FastFrames:
    """What :class:`estwork.replay.Estimates` holds, in the same columns.

    Attributes:
        states: Index IMU ``t_ns``; state columns and ``var_<name>`` (``nees_pv`` stays in the result).
        innovations: Index measurement ``t_ns``; ``t_recv_ns``, ``lag_ns``, ``dim``, ``nu_0 … nu_5``,
            ``var_nu_0 … var_nu_5``, ``logdet_S``, ``nis``, ``accepted``, ``sensor`` (0), in update order.
        filtered: ``reprocess``: the delay-compensated states (no ``nees_pv``); else None.
        stats: Counts and timing, the engine's keys.
    """

    states: pd.DataFrame
    innovations: pd.DataFrame
    filtered: pd.DataFrame | None
    stats: dict[str, Any]


def to_frames(filter_name: str, inputs: FastInputs, result: FastResult) -> FastFrames:
    """Frames of a compiled replay, laid out as :func:`estwork.replay.replay` lays out its own.

    Args:
        filter_name: ``ekf``, ``eskf``, ``ukf`` or ``ukf-eskf``.
        inputs: What the kernel ran on.
        result: What it returned.
    """
    names, cov_names = kernel_names(filter_name)
    done = result.done
    t_imu = np.asarray(inputs.t_imu_ns, dtype=np.int64)
    states = state_frame(t_imu, result.x, result.var, names, cov_names, done)
    k = result.innov_index
    t_meas = np.asarray(inputs.t_meas_ns, dtype=np.int64)[k]
    t_recv = np.asarray(inputs.t_recv_meas_ns, dtype=np.int64)[k]
    innovations = pd.DataFrame(
        {
            "t_recv_ns": t_recv,
            "lag_ns": t_recv - t_meas,
            "dim": np.full(len(k), result.innov_dim, dtype=np.int64),
            **{f"nu_{j}": result.innov_nu[:, j] for j in range(6)},
            **{f"var_nu_{j}": result.innov_var_nu[:, j] for j in range(6)},
            "logdet_S": result.innov_logdet_s,
            "nis": result.innov_nis,
            "accepted": result.innov_accepted,
            "sensor": np.zeros(len(k), dtype=np.int64),  # a kernel runs one pose sensor
        },
        index=pd.Index(t_meas, name="t_ns"),
    )
    filtered = None
    if result.filtered_x is not None and result.filtered_var is not None and result.filtered_done is not None:
        f_done = result.filtered_done
        filtered = state_frame(t_imu, result.filtered_x, result.filtered_var, names, cov_names, f_done)
    c = result.counts
    stats: dict[str, Any] = {
        "imu_steps": c.imu_steps,
        "updates_applied": c.updates_applied,
        "updates_gated": c.updates_gated,
        "updates_dropped": c.updates_dropped,
        "updates_too_late": c.updates_too_late,
        "gate_readmissions": c.gate_readmissions,
        "reprocessed_steps": c.reprocessed_steps,
        "wall_s": result.wall_s,
        "imu_steps_per_s": c.imu_steps / result.wall_s if result.wall_s > 0 else float("nan"),
    }
    return FastFrames(states, innovations, filtered, stats)
