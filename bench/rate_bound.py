"""A lower bound on the angular-velocity score of any controller rejecting a task's wind.

A multirotor makes horizontal force only by tilting: per horizontal axis ``ẍ = d(t) − g θ`` with
``θ̇ = ω`` (small angles, perfect and instantaneous attitude).  For a known disturbance ``d(t)``
(even known in advance: a non-causal controller), the least ``∫ ω²`` that keeps ``∫ x²`` small
is a least-squares problem in the sampled ``ω``:

    min ‖ω‖² dt + ρ ‖x_d + M ω‖² dt,    x = x_d + M ω  (x_d: drift under d alone)

Sweeping ``ρ`` traces the frontier of (position RMS, ω RMS) over the DESIGN §7 window
(60 s from 10 s to 70 s; the disturbance starts at 40 s, before it everything is zero).
Any real controller, which cannot see the gust coming, lies above this frontier.

    python bench/rate_bound.py
"""

from __future__ import annotations

import numpy as np

from estwork.sim import load_scenario
from estwork.sim.wind import Wind


def frontier(task: str, rhos: list[float], *, dt_s: float = 0.04, horizon_s: float = 30.0) -> list[str]:
    """Rows ``ρ | position RMS | ω RMS | settling`` of the task's frontier."""
    sc = load_scenario(task)
    wind = Wind(sc.wind)
    onset = wind.disturbance_start_s or 0.0
    g, m = sc.vehicle.gravity_mps2, sc.vehicle.mass_kg
    n = round(horizon_s / dt_s)
    t = np.arange(n) * dt_s
    f = np.array([wind.force_w(onset + tk) for tk in t]) / m
    window = sc.duration_s - 10.0
    L = np.tril(np.ones((n, n))) * dt_s
    M = -g * (L @ L @ L)
    rows = []
    for rho in rhos:
        e2 = w2 = 0.0
        x_axes = []
        for axis in range(2):
            x_d = L @ (L @ f[:, axis])
            A = np.vstack([np.sqrt(dt_s) * np.eye(n), np.sqrt(rho * dt_s) * M])
            b = np.concatenate([np.zeros(n), -np.sqrt(rho * dt_s) * x_d])
            w = np.linalg.lstsq(A, b, rcond=None)[0]
            x = x_d + M @ w
            x_axes.append(x)
            e2 += float(np.sum(x**2) * dt_s)
            w2 += float(np.sum(w**2) * dt_s)
        err = np.hypot(*x_axes)
        out = np.flatnonzero(err >= 0.05)
        settle = t[out[-1]] + dt_s if len(out) else 0.0
        rows.append(
            f"| {task} | {rho:g} | {np.sqrt(e2 / window):.4f} | {np.sqrt(w2 / window):.4f} | {settle:.2f} |"
        )
    return rows


def main() -> None:
    """Print the frontier of tasks 3.2 and 3.3."""
    print("| task | ρ | position RMS [m] | ω RMS [rad/s] | settling [s] |")
    print("|---|---|---|---|---|")
    for task in ("t3_2_wind", "t3_3_gust"):
        for row in frontier(task, [0.01, 0.1, 0.3, 1.0, 3.0, 10.0]):
            print(row)


if __name__ == "__main__":
    main()
