"""``estwork compare RUN...`` over flight folders: the contest scores of each flight, one table.

A compare of logs replays them (:mod:`estwork.compare.run`); a compare of flight folders
(``estwork fly -o RUN``, one seed or ``--seeds N``) only reads what each flight measured, so
the table of the README is made from flights flown once.  The compare folder::

    DIR/.estwork.json   kind "flight-compare", with the runs
    DIR/results.csv     one row per flight: task, position loop, gains, seeds, the scores
                        (mean over seeds; ``*_worst`` the largest), the seed team's, diverged,
                        unsettled_seeds and final_position_error_m, seed_note
    DIR/results.md      the same as a Markdown table, one block per task with the seed
                        team's figures first
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from estwork.config import read_toml
from estwork.errors import DataError
from estwork.outputs import atomic_dir, check_output, read_marker
from estwork.report.flight_text import never_settled_text

__all__ = [
    "FLIGHT_COMPARE_KIND",
    "FLIGHT_FOLDER_KINDS",
    "SCORE_KEYS",
    "FlightCompare",
    "compare_flights",
    "flight_row",
    "flight_table",
    "is_flight_folder",
    "markdown_table",
]

FLIGHT_FOLDER_KINDS = ("flight", "flights")
"""Marker kinds of ``estwork fly`` folders: one flight, several seeds."""

FLIGHT_COMPARE_KIND = "flight-compare"
"""Marker kind of a compare folder over flights."""

SCORE_KEYS = ("settling_time_s", "position_rms_m", "angular_velocity_rms_radps")
"""The contest scores (DESIGN §7), in the order of the table."""

_HEADINGS = {
    "settling_time_s": "settling [s]",
    "position_rms_m": "position RMS [m]",
    "angular_velocity_rms_radps": "ω RMS [rad/s]",
}


@dataclass(frozen=True, slots=True)
class FlightCompare:
    """What a compare of flights wrote.

    Attributes:
        out: The compare folder.
        results: One row per flight (as in ``results.csv``).
        markdown: ``results.md``.
    """

    out: Path
    results: pd.DataFrame
    markdown: str


def is_flight_folder(path: Path) -> bool:
    """Whether ``path`` is a complete folder of ``estwork fly`` (one flight or several seeds)."""
    marker = read_marker(path) if Path(path).is_dir() else None
    return marker is not None and marker.get("kind") in FLIGHT_FOLDER_KINDS and bool(marker.get("complete"))


def _number(value: Any) -> float | None:
    return float(value) if isinstance(value, int | float) and math.isfinite(float(value)) else None


def flight_row(path: Path) -> dict[str, Any]:
    """The row of one flight folder: what flew, and its scores.

    Args:
        path: A flight folder (``kind`` flight: its scores; ``kind`` flights: the mean over its
            seeds as the score and the largest as ``<key>_worst``).

    Returns:
        ``run, task, loop, gains, seeds`` (count), the three scores, their ``_worst``, the seed
        team's as ``seed_team_<key>``, ``diverged`` (the first cause, or ""), ``unsettled_seeds``
        (how many flights never settled) with the largest ``final_position_error_m`` among them,
        and ``seed_note`` (why the seed team's figures do not compare, or "").

    Raises:
        DataError: Not a complete flight folder, or its files do not read.
    """
    shown = repr(str(path))
    if not is_flight_folder(path):
        msg = f"{shown} is not a complete flight folder of `estwork fly` (no flight marker)"
        raise DataError(msg)
    try:
        metrics: dict[str, Any] = json.loads((path / "metrics.json").read_text(encoding="utf-8"))
        several = read_marker(path) or {}
        if several.get("kind") == "flights":
            first = path / f"seed-{metrics['seeds'][0]}"
            config = read_toml(first / "config.toml")
        else:
            config = read_toml(path / "config.toml")
    except (OSError, ValueError, KeyError, IndexError) as err:
        msg = f"flight folder {shown} has a missing or unreadable file: {err}"
        raise DataError(msg) from err
    on_truth = bool(config.get("on_truth"))
    row: dict[str, Any] = {
        "run": str(path),
        "task": str(metrics.get("scenario", config.get("scenario", ""))),
        "loop": "truth" if on_truth else f"{config.get('filter')}/{config.get('oosm')}",
        "gains": str(config.get("gains_file", "")),
    }
    seed_team = metrics.get("seed_scores") or {}
    if several.get("kind") == "flights":
        row["seeds"] = len(metrics.get("seeds", []))
        for key in SCORE_KEYS:
            row[key] = _number(metrics.get(f"{key}_mean"))
            row[f"{key}_worst"] = _number(metrics.get(f"{key}_worst"))
        causes = metrics.get("diverged") or {}
        row["diverged"] = next(iter(causes.values()), "") if isinstance(causes, dict) else str(causes)
        row |= _unsettled_of_seeds(metrics)
    else:
        row["seeds"] = 1
        for key in SCORE_KEYS:
            row[key] = _number(metrics.get(key))
            row[f"{key}_worst"] = row[key]
        row["diverged"] = str(metrics.get("diverged") or "")
        never = metrics.get("settled") is False
        row["unsettled_seeds"] = int(never)
        row["final_position_error_m"] = _number(metrics.get("final_position_error_m")) if never else None
    for key in SCORE_KEYS:
        row[f"seed_team_{key}"] = _number(seed_team.get(key))
    row["seed_note"] = str(metrics.get("seed_scores_note") or "")
    return row


def _unsettled_of_seeds(metrics: dict[str, Any]) -> dict[str, Any]:
    """``unsettled_seeds`` (how many seeds never settled), the largest ``final_position_error_m`` of them."""
    unsettled = metrics.get("unsettled") or {}
    errors = [e for e in (_number(v) for v in unsettled.values()) if e is not None]
    return {"unsettled_seeds": len(unsettled), "final_position_error_m": max(errors) if errors else None}


def flight_table(runs: Sequence[Path]) -> pd.DataFrame:
    """One row per flight folder (:func:`flight_row`), in the order given."""
    return pd.DataFrame([flight_row(Path(p)) for p in runs])


def _cell(value: Any, key: str) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "—"
    return f"{value:.2f}" if key == "settling_time_s" else f"{value:.4f}"


def _missing(value: Any) -> bool:
    return value is None or (isinstance(value, float) and math.isnan(value))


def _score_cell(r: Any, key: str) -> str:
    """One score of a flight's row: ``mean (worst)`` for several seeds, ``never (…)`` for a settling
    time some seed never reached (its mean and worst are then never too), bold below the seed team's."""
    if key == "settling_time_s" and r["unsettled_seeds"]:
        final = None if _missing(r["final_position_error_m"]) else float(r["final_position_error_m"])
        return never_settled_text(final)
    text = _cell(r[key], key)
    if r["seeds"] > 1:
        text += f" ({_cell(r[f'{key}_worst'], key)})"
    target, value = r[f"seed_team_{key}"], r[f"{key}_worst"]
    if text != "—" and not r["seed_note"] and not _missing(target) and not _missing(value) and value < target:
        text = f"**{text}**"
    return text


def markdown_table(table: pd.DataFrame) -> str:
    """The scores as a Markdown table: per task the seed team's row, then each flight.

    A flight whose figure is below the seed team's has it in bold, unless the flight is not the
    contest task (its ``seed_scores_note``, shown in the last column); several seeds show
    ``mean (worst)``; a settling time never reached shows ``never (… m off at the end …)`` (``—``:
    no disturbance); a diverged flight says so in the last column.
    """
    head = ["task", "position loop on", *(_HEADINGS[k] for k in SCORE_KEYS), "seeds", "gains", "note"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for task, rows in table.groupby("task", sort=False):
        first = rows.iloc[0]
        team = [_cell(first[f"seed_team_{k}"], k) for k in SCORE_KEYS]
        if any(t != "—" for t in team):
            lines.append(f"| {task} | (seed team) | " + " | ".join(team) + " | | | |")
        for _, r in rows.iterrows():
            cells = [_score_cell(r, k) for k in SCORE_KEYS]
            notes = [f"diverged {r['diverged']}" if r["diverged"] else "", r["seed_note"]]
            note = "; ".join(n for n in notes if n)
            lines.append(
                f"| {task} | {r['loop']} | "
                + " | ".join(cells)
                + f" | {r['seeds']} | {r['gains']} | {note} |"
            )
    return "\n".join(lines) + "\n"


def compare_flights(
    runs: Sequence[Path], out: Path, *, command: str = "", force: bool = False
) -> FlightCompare:
    """Tabulate flight folders into ``out`` (``results.csv``, ``results.md``), atomically.

    Args:
        runs: Flight folders of ``estwork fly``.
        out: The compare folder.
        command: The command line, kept in the marker.
        force: Replace an existing flight compare folder.

    Returns:
        The table and the Markdown text.

    Raises:
        DataError: A run is not a complete flight folder.
        OutputError: ``out`` is unusable.
    """
    if not runs:
        msg = "compare_flights needs at least one flight folder"
        raise ValueError(msg)
    check_output(out, inputs=[Path(p) for p in runs], force=force, kind=FLIGHT_COMPARE_KIND)
    table = flight_table(runs)
    text = markdown_table(table)
    marker = {"runs": [str(p) for p in runs], "command": command}
    with atomic_dir(out, FLIGHT_COMPARE_KIND, marker=marker) as tmp:
        table.to_csv(tmp / "results.csv", index=False)
        (tmp / "results.md").write_text(text, encoding="utf-8")
    return FlightCompare(Path(out), table, text)
