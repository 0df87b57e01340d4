"""How a replay's position innovations grow with the sensor's speed (the sign of stamp jitter).

A pose sensor whose stamps are off by ``δt`` (σ_t) reports positions off by ``v δt``:
its innovations grow in proportion to the speed, which a constant position noise
cannot describe (the innovation likelihood then inflates the accelerometer noise to
cover the fast parts).  This reads a run folder of ``estwork replay`` and prints,
per speed bin of the online velocity estimate at each update, the count, the RMS
innovation per axis and overall, the mean NIS, and the slope of a line
``rms² = σ_p² + σ_t² v²`` fitted over the bins (σ_p [mm], σ_t [ms]).

Usage::

    python bench/innovations_by_speed.py RUN_DIR [--bin 0.2]
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
import pandas as pd


def speed_table(run: Path, bin_mps: float) -> tuple[pd.DataFrame, float, float]:
    """Per speed bin: count, RMS innovation [mm] per axis and overall, mean NIS; and the (σ_p, σ_t) fit.

    Args:
        run: A replay's run folder (``innovations.parquet``, ``estimates.parquet``).
        bin_mps: Width of a speed bin [m/s].

    Returns:
        The table (one row per non-empty bin), σ_p [m] and σ_t [s] of the fit.
    """
    inn = pd.read_parquet(run / "innovations.parquet")
    inn = inn[inn["accepted"].to_numpy(dtype=bool)]
    est = pd.read_parquet(run / "estimates.parquet")
    at = est.index.get_indexer(inn.index, method="nearest")
    v_mps = est[["vx", "vy", "vz"]].to_numpy()[at]
    speed = np.linalg.norm(v_mps, axis=1)
    nu_m = inn[["nu_0", "nu_1", "nu_2"]].to_numpy()
    which = np.floor(speed / bin_mps).astype(int)
    rows = []
    for b in np.unique(which):
        m = which == b
        rows.append(
            {
                "speed_mps": (b + 0.5) * bin_mps,
                "n": int(m.sum()),
                **{
                    f"rms_{a}_mm": 1e3 * math.sqrt(float(np.mean(nu_m[m, j] ** 2)))
                    for j, a in enumerate("xyz")
                },
                "rms_mm": 1e3 * math.sqrt(float(np.mean(np.sum(nu_m[m] ** 2, axis=1)) / 3.0)),
                "nis_mean": float(inn["nis"].to_numpy()[m].mean()),
            }
        )
    table = pd.DataFrame(rows)
    # per-axis mean square: σ_p² + σ_t² E[v_i²]; least squares over the updates
    a = np.column_stack([np.ones(len(speed)), speed**2 / 3.0])
    coef = np.linalg.lstsq(a, np.sum(nu_m**2, axis=1) / 3.0, rcond=None)[0]
    return table, math.sqrt(max(coef[0], 0.0)), math.sqrt(max(coef[1], 0.0))


def main(argv: list[str] | None = None) -> int:
    """Print the table of one run folder."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run", type=Path, help="run folder of estwork replay")
    p.add_argument("--bin", type=float, default=0.2, help="speed bin width [m/s]")
    args = p.parse_args(argv)
    if not (args.run / "innovations.parquet").is_file():
        print(f"innovations_by_speed: {args.run} is not a replay run folder", file=sys.stderr)
        return 2
    table, sigma_p, sigma_t = speed_table(args.run, args.bin)
    print(table.to_string(index=False, float_format=lambda x: f"{x:.2f}"))
    fit = f"σ_p {1e3 * sigma_p:.2f} mm, σ_t {1e3 * sigma_t:.1f} ms"
    print(f"fit rms² = σ_p² + σ_t² v²/3 over the updates: {fit}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
