"""A run folder, written atomically with its completion marker and read back for reports.

Files (DESIGN §9): ``config.toml`` (resolved, with ``command``, the command line),
``estimates.parquet`` (online), ``innovations.parquet``, ``estimate.tum``, ``metrics.json``
and, where the strategy produces delay-compensated states (``reprocess``),
``estimates_filtered.parquet`` and ``estimate_filtered.tum``; with truth,
``truth_at_estimates.parquet`` (the truth associated at the online stamps, so a report
needs no log).  The folder is written through :func:`estwork.outputs.atomic_dir` with
kind ``run``: its marker carries ``filter``, ``oosm`` and ``log``.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from estwork.config import dump_toml, read_toml
from estwork.errors import ConfigError, DataError, one_line
from estwork.io.parquet import read_frame, write_frame
from estwork.io.tum import write_tum_columns
from estwork.outputs import MARKER, atomic_dir, is_complete, read_marker
from estwork.replay.estimates import Estimates

__all__ = [
    "FILES_DIGEST",
    "REQUIRED_FILES",
    "REQUIRED_METRICS",
    "RUN_KIND",
    "RunFolder",
    "changed_files",
    "file_digest",
    "read_run",
    "write_run",
]

RUN_KIND = "run"
"""Marker kind of a run folder."""

REQUIRED_FILES: tuple[str, ...] = (
    "config.toml",
    "estimates.parquet",
    "innovations.parquet",
    "estimate.tum",
    "metrics.json",
)
"""Files every complete run folder holds."""


def _tum(path: Path, states: pd.DataFrame, attitude_wb: pd.DataFrame | None = None) -> None:
    """``t px py pz qx qy qz qw``; for a filter without attitude the one it took as input
    (``attitude_wb``), else the identity.

    Read from the frame's own columns (no copy of the trajectory next to the outputs).
    """
    n = len(states)
    quat = ["qx", "qy", "qz", "qw"]
    if set(quat) <= set(states.columns):
        q = [states[c].to_numpy() for c in quat]
    elif attitude_wb is not None and set(quat) <= set(attitude_wb.columns):
        at = attitude_wb[quat].reindex(states.index)  # the IMU's stamps: every row has its sample
        at = at.fillna({"qx": 0.0, "qy": 0.0, "qz": 0.0, "qw": 1.0})
        q = [at[c].to_numpy() for c in quat]
    else:
        q = [np.broadcast_to(v, (n,)) for v in (0.0, 0.0, 0.0, 1.0)]
    p = [states[c].to_numpy() for c in ("px", "py", "pz")]
    write_tum_columns(path, states.index.to_numpy(), p + q)


def write_run(
    out: Path,
    est: Estimates,
    config: dict[str, Any],
    metrics: dict[str, Any],
    *,
    truth_at: pd.DataFrame | None = None,
    marker: dict[str, Any] | None = None,
    attitude_wb: pd.DataFrame | None = None,
) -> Path:
    """Write a complete run folder at ``out``, atomically (replacing what is there).

    The caller checks the path first (:func:`estwork.outputs.check_output`, kind ``run``).

    Args:
        out: The run folder.
        est: What the replay produced.
        config: The resolved configuration (``log``, ``filter``, ``oosm``, ``command`` …).
        attitude_wb: For a filter without attitude (``ekf``), the attitude it took as input:
            the IMU's orientation output (``qx qy qz qw`` by ``t_ns``), which the TUM files then
            carry; without it they carry the identity.
        metrics: The ``metrics.json`` dict (:func:`estwork.eval.metrics`).
        truth_at: Truth at the online stamps (:func:`estwork.eval.metrics.truth_at_estimates`),
            written as ``truth_at_estimates.parquet``; None writes none.
        marker: More marker fields (e.g. ``diverged``).

    Returns:
        The run folder.
    """
    fields = {"filter": est.filter_name, "oosm": est.strategy, "log": str(config.get("log", ""))}
    writes: list[tuple[str, Callable[[Path], object]]] = [
        ("config.toml", lambda p: p.write_text(dump_toml(config), encoding="utf-8")),
        ("estimates.parquet", lambda p: write_frame(est.states, p)),
        ("innovations.parquet", lambda p: write_frame(est.innovations, p)),
        ("estimate.tum", lambda p: _tum(p, est.states, attitude_wb)),
        (
            "metrics.json",
            lambda p: p.write_text(json.dumps(metrics, indent=1, sort_keys=True) + "\n", encoding="utf-8"),
        ),
    ]
    filtered = est.filtered
    if filtered is not None:
        writes += [
            ("estimates_filtered.parquet", lambda p: write_frame(filtered, p)),
            ("estimate_filtered.tum", lambda p: _tum(p, filtered, attitude_wb)),
        ]
    if truth_at is not None:
        writes.append(("truth_at_estimates.parquet", lambda p: write_frame(truth_at, p)))
    record = fields | (marker or {})
    with atomic_dir(out, RUN_KIND, marker=record) as tmp:
        for name, write in writes:
            write(tmp / name)
        record[FILES_DIGEST] = {name: file_digest(tmp / name) for name, _ in writes}  # the marker, last
    return out


FILES_DIGEST = "files_sha256"
"""Marker field of a run folder: ``{file name: SHA-256}`` of every file the run wrote."""


def file_digest(path: Path) -> str | None:
    """SHA-256 of a file (hex), or None when it cannot be read."""
    import hashlib

    h = hashlib.sha256()
    try:
        with path.open("rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    except OSError:
        return None
    return h.hexdigest()


def changed_files(path: Path, marker: dict[str, Any]) -> list[str]:
    """The files of a run folder whose content is no longer what its marker records (none recorded: [])."""
    files = marker.get(FILES_DIGEST)
    if not isinstance(files, dict):
        return []
    return [str(name) for name, digest in files.items() if file_digest(path / str(name)) != digest]


@dataclass(frozen=True, slots=True)
class RunFolder:
    """A complete run folder, read back.

    Attributes:
        path: The folder.
        config: ``config.toml``.
        metrics: ``metrics.json``.
        states: Online estimates, index ``t_ns``.
        innovations: Innovations, index measurement ``t_ns``.
        filtered: Delay-compensated estimates, or None.
        truth_at: Truth at the online stamps, or None.
        marker: The folder's marker.
    """

    path: Path
    config: dict[str, Any]
    metrics: dict[str, Any]
    states: pd.DataFrame
    innovations: pd.DataFrame
    filtered: pd.DataFrame | None
    truth_at: pd.DataFrame | None
    marker: dict[str, Any]

    @property
    def label(self) -> str:
        """``filter/oosm``, the run's name in tables and legends."""
        filt = self.metrics.get("filter") or self.marker.get("filter")
        oosm = self.metrics.get("oosm") or self.marker.get("oosm")
        return f"{filt}/{oosm}"


REQUIRED_METRICS: tuple[str, ...] = ("filter", "oosm", "imu_steps", "updates_applied")
"""Keys every run's ``metrics.json`` holds (:func:`estwork.eval.metrics`)."""

_TEXT_METRICS = ("filter", "oosm", "diverged", "backend_used")
"""Keys of ``metrics.json`` whose value is text; every other value is a number, a flag, null
(not finite) or a list of those."""


def _is_number(value: object) -> bool:
    return value is None or isinstance(value, int | float)


def _check_metrics(metrics: dict[str, Any]) -> None:
    """Refuse a ``metrics.json`` without a required key or with text where a number belongs.

    Raises:
        ValueError: A required key is missing (named).
        TypeError: A value of the wrong type (the key named).
    """
    missing = [k for k in REQUIRED_METRICS if k not in metrics]
    if missing:
        msg = f"has no key{'s' if len(missing) > 1 else ''} {', '.join(repr(k) for k in missing)}"
        raise ValueError(msg)
    for key in ("filter", "oosm"):
        if not isinstance(metrics[key], str):
            msg = f"{key!r} is {json.dumps(metrics[key])}, not a name"
            raise TypeError(msg)
    for key, value in metrics.items():
        if key in _TEXT_METRICS:
            continue
        ok = _is_number(value) or (isinstance(value, list) and all(_is_number(v) for v in value))
        if not ok:
            msg = f"{key!r} is {one_line(json.dumps(value))[:60]}, not a number"
            raise TypeError(msg)


def _rebuild_hint(path: Path, marker: dict[str, Any] | None) -> str:
    """How to write the run folder ``path`` again: its compare for a compare's job, else a replay."""
    compare = path.parent.parent if path.parent.name == "jobs" else None
    compare_marker = read_marker(compare) if compare is not None and compare.is_dir() else None
    job_id = (marker or {}).get("job_id")
    if job_id is None and (compare_marker or {}).get("kind") != "compare":
        return f"rerun `estwork replay ... -o {path} --force`"
    try:
        command = str(read_toml(path / "config.toml").get("command", ""))
    except (OSError, ValueError, TypeError, ConfigError):
        command = ""
    if not command.startswith("estwork compare ") or "\n" in command:
        command = f"estwork compare ... -o {compare}" if compare is not None else "estwork compare ..."
    job = f"it is job {job_id} of a compare" if job_id is not None else "it is a job of a compare"
    return f"{job}: run the same `{command}` again, which re-runs its damaged jobs"


_OWN_REPORTS = ("report/index.html", "index.html", "report.html")
"""Where the folders of other commands keep their report (compare, tune, fly)."""


def _own_report(path: Path, kind: object) -> str:
    """``; its own report is ...`` for a folder of another command that has one, else ""."""
    own = next((path / r for r in _OWN_REPORTS if (path / r).is_file()), None)
    if own is not None:
        mine = f"; its own report is {str(own)!r}"
    else:
        inner = sorted(path.glob("*/report.html"))  # fly --seeds: one flight folder per seed
        if not inner:
            return ""
        mine = f"; its flights' own reports are <seed folder>/report.html, e.g. {str(inner[0])!r}"
    if kind in ("flight", "flights"):
        mine += f"; to tabulate flights: `estwork compare {path} ... -o DIR`"
    return mine


def read_run(path: Path) -> RunFolder:
    """Read a complete run folder.

    Args:
        path: The run folder.

    Returns:
        Its contents.

    Raises:
        DataError: Not a folder, no complete ``run`` marker, or a required file missing or
            unreadable; the message names the folder and the file.
    """
    shown = repr(str(path))
    if not path.is_dir():
        msg = f"run folder {shown} does not exist or is not a folder"
        raise DataError(msg)
    found = read_marker(path)
    if found is None:
        if (path / "config.toml").is_file():  # a run's files without the marker written last
            hint = _rebuild_hint(path, None)
            again = "rerun the replay into a new folder" if hint.startswith("rerun `estwork replay") else hint
            msg = f"run folder {shown} is not a complete run (its {MARKER} is missing or unreadable); {again}"
        else:
            msg = (
                f"{shown} is not a run folder: estwork wrote no {MARKER} there; pass a folder that "
                "`estwork replay LOG --filter F -o RUN` wrote (or a job folder inside a compare's jobs/)"
            )
        raise DataError(msg)
    if found.get("kind") != RUN_KIND:
        kind = found.get("kind")
        mine = _own_report(path, kind)
        msg = (
            f"{shown} is an estwork {kind} folder, not a run folder (`estwork replay ... -o RUN`, "
            f"or a job folder inside a compare's jobs/){mine}"
        )
        raise DataError(msg)
    for name in REQUIRED_FILES:
        if not (path / name).is_file():
            msg = f"run folder {shown} is missing {name}; {_rebuild_hint(path, found)}"
            raise DataError(msg)
    if not is_complete(path, RUN_KIND):
        msg = (
            f"run folder {shown} is not a complete run (its {MARKER} says {found!r}); "
            f"{_rebuild_hint(path, found)}"
        )
        raise DataError(msg)
    reading = "config.toml"
    try:
        config = read_toml(path / reading)
        reading = "metrics.json"
        metrics = json.loads((path / reading).read_text(encoding="utf-8"))
        if not isinstance(metrics, dict):
            msg = f"holds a JSON {type(metrics).__name__}, not an object"
            raise TypeError(msg)
        _check_metrics(metrics)
        reading = "estimates.parquet"
        states = read_frame(path / reading)
        missing = [c for c in ("px", "py", "pz") if c not in states.columns]
        if missing:
            msg = f"has no column {', '.join(missing)}"
            raise ValueError(msg)
        reading = "innovations.parquet"
        innovations = read_frame(path / reading)
        f_path, t_path = path / "estimates_filtered.parquet", path / "truth_at_estimates.parquet"
        reading = f_path.name
        filtered = read_frame(f_path) if f_path.is_file() else None
        reading = t_path.name
        truth_at = read_frame(t_path) if t_path.is_file() else None
    except (OSError, ValueError, TypeError, ConfigError) as err:
        msg = (
            f"run folder {shown}: {reading} is damaged or not estwork's ({one_line(str(err))}); "
            f"{_rebuild_hint(path, found)}"
        )
        raise DataError(msg) from err
    changed = changed_files(path, found)  # read back fine, but not what the run wrote
    if changed:
        more = f", and {len(changed) - 1} more file(s)" if len(changed) > 1 else ""
        msg = (
            f"run folder {shown}: {changed[0]} is not what the run wrote (its SHA-256 differs from the "
            f"one in {MARKER}{more}); {_rebuild_hint(path, found)}"
        )
        raise DataError(msg)
    return RunFolder(
        path=path,
        config=config,
        metrics=metrics,
        states=states,
        innovations=innovations,
        filtered=filtered,
        truth_at=truth_at,
        marker=read_marker(path) or {},
    )
