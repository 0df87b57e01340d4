"""The numbers ``estwork demo`` prints and keeps in ``summary.json``, from its results and folders.

- :func:`summarise`: the best online position RMSE (and its run), how much lower
  ``reprocess`` makes it than ``naive``, the best run's NEES in band, and every other delay
  strategy's RMSE against ``reprocess``'s, from the compare's results rows.
- :func:`summarise_tune`: what ``estwork tune`` fitted against the reference tuning, and the
  replay with the filter's defaults, the fitted tuning and the reference tuning.
- :func:`summarise_flights`: the contest scores of each closed-loop flight and the seed team's.
"""

from __future__ import annotations

import json
import math
import statistics
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from estwork.config import read_toml

__all__ = ["STRICT_KEYS", "summarise", "summarise_flights", "summarise_tune"]

STRICT_KEYS = ("best_position_rmse_m", "reprocess_gain", "nees_in_band_fraction")
"""Keys of ``summary.json`` that a fresh run must reproduce to 1e-6 (wall times are not among them)."""

_RUN_KEYS = ("position_rmse_m", "nees_in_band_fraction", "nis_mean", "nis_in_band_fraction", "loglik")
_SCORES = ("settling_time_s", "position_rms_m", "angular_velocity_rms_radps")


def _finite(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(float(value)):
        return None
    return float(value)


def _stem(log: Any) -> str:
    return Path(str(log)).stem


def summarise(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The compare's numbers from its results rows (``log``, ``filter``, ``oosm`` + metrics).

    Args:
        rows: One mapping per job; ``log`` is the log's path or name (its stem is shown).

    Returns:
        ``best_position_rmse_m`` [m] and ``best_run`` (lowest online position RMSE),
        ``reprocess_gain`` (median over log × filter of naive / reprocess online position
        RMSE), ``reprocess_gain_by_log`` (the same median per log stem),
        ``strategy_rmse_vs_reprocess`` (per strategy other than naive and reprocess: median
        over log × filter of its online position RMSE / reprocess's),
        ``nees_in_band_fraction`` (of the best run; 0.95 for a consistent filter),
        ``runs`` (the number of rows).

    Raises:
        ValueError: No row has a finite ``position_rmse_m``.
    """
    scored = [r for r in rows if _finite(r.get("position_rmse_m")) is not None]
    if not scored:
        msg = "no demo run has a position RMSE; see the error column of results.csv"
        raise ValueError(msg)
    best = min(scored, key=lambda r: float(r["position_rmse_m"]))
    reprocess = {
        (r["log"], r["filter"]): float(r["position_rmse_m"]) for r in scored if r["oosm"] == "reprocess"
    }
    gains: list[float] = []
    by_log: dict[str, list[float]] = {}
    by_strategy: dict[str, list[float]] = {}
    for r in scored:
        base = reprocess.get((r["log"], r["filter"]))
        if base is None or r["oosm"] == "reprocess":
            continue
        ratio = float(r["position_rmse_m"]) / base
        if r["oosm"] == "naive":
            gains.append(ratio)
            by_log.setdefault(_stem(r["log"]), []).append(ratio)
        else:
            by_strategy.setdefault(str(r["oosm"]), []).append(ratio)
    return {
        "best_position_rmse_m": float(best["position_rmse_m"]),
        "best_run": f"{best['filter']}/{best['oosm']} on {_stem(best['log'])}",
        "reprocess_gain": statistics.median(gains) if gains else math.nan,
        "reprocess_gain_by_log": {k: statistics.median(v) for k, v in sorted(by_log.items())},
        "strategy_rmse_vs_reprocess": {k: statistics.median(v) for k, v in sorted(by_strategy.items())},
        "nees_in_band_fraction": _finite(best.get("nees_in_band_fraction")),
        "runs": len(rows),
    }


def summarise_tune(tune_dir: Path, reference: Mapping[str, Any] | None) -> dict[str, Any]:
    """What a tune fitted and how its replay compares with the start and a reference tuning.

    Args:
        tune_dir: The tune folder (``fit.json``).
        reference: The reference tuning's replay of the same log with the same filter and
            strategy (``position_rmse_m``, ``nees_in_band_fraction``, ``nis_mean``,
            ``loglik`` where known), or None.

    Returns:
        ``filter``, ``oosm``, ``log`` (stem of the first log), ``start``, ``fitted`` and
        ``reference`` (each a mapping of those metrics), and ``parameters``: field →
        ``start``, ``fitted``, ``factor`` (one-sigma ×/÷).

    Raises:
        OSError, ValueError: ``fit.json`` is missing or not JSON.
    """
    fit = json.loads((tune_dir / "fit.json").read_text(encoding="utf-8"))
    logs: Mapping[str, Any] = fit.get("logs", {})
    label, runs = next(iter(logs.items()))
    return {
        "filter": fit.get("filter"),
        "oosm": fit.get("oosm"),
        "log": _stem(label),
        "start": {k: _finite(runs["start"].get(k)) for k in _RUN_KEYS if k in runs["start"]},
        "fitted": {k: _finite(runs["fitted"].get(k)) for k in _RUN_KEYS if k in runs["fitted"]},
        "reference": None if reference is None else {k: _finite(reference.get(k)) for k in _RUN_KEYS},
        "parameters": {
            str(p["field"]): {
                "start": _finite(p.get("start")),
                "fitted": _finite(p.get("fitted")),
                "factor": _finite(p.get("factor")),
            }
            for p in fit.get("parameters", [])
        },
    }


def summarise_flights(flights: Sequence[Path]) -> dict[str, Any]:
    """The contest scores of closed-loop flight folders, by folder name.

    Args:
        flights: Flight folders (``metrics.json`` with the scores and ``seed_scores``).

    Returns:
        Folder name → ``scenario``, ``flown_on`` (``ekf/reprocess`` or ``truth``), the three
        scores, ``seed_scores`` (the same keys) and
        ``estimate_position_rmse_m`` (the estimate the position loop flew on).

    Raises:
        OSError, ValueError: A ``metrics.json`` or ``config.toml`` is missing or unreadable.
    """
    from estwork.report.sections import flight_label

    out: dict[str, Any] = {}
    for folder in flights:
        m = json.loads((folder / "metrics.json").read_text(encoding="utf-8"))
        config = read_toml(folder / "config.toml")
        seed = m.get("seed_scores") or {}
        est = m.get("estimation") or {}
        out[folder.name] = {
            "scenario": m.get("scenario"),
            "flown_on": flight_label(config, folder),
            **{k: _finite(m.get(k)) for k in _SCORES},
            "seed_scores": {k: _finite(seed.get(k)) for k in _SCORES},
            "estimate_position_rmse_m": _finite(est.get("position_rmse_m")),
        }
    return out
