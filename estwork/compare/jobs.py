"""A compare as a list of independent jobs, each identified by a hash of its inputs (DESIGN §11).

A job is one replay: a log (by content fingerprint and stream options), a filter, a delay
strategy, the fully resolved tuning and the replay options.  Its id is the first 16 hex digits
of a SHA-256 over those inputs, written as canonical JSON, so the same job has the same id in
every process, on every machine and on every resume; a different input gives a different id.
"""

from __future__ import annotations

import copy
import hashlib
import json
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from estwork.compare.spec import CompareSpec, GridAxis, GridMode, GridValue, LogSource, display_path
from estwork.config import from_mapping, to_mapping
from estwork.errors import ConfigError
from estwork.filters.tuning import Tuning
from estwork.io.log import Log

__all__ = ["JOB_ID_LENGTH", "Job", "expand_jobs", "job_id", "log_fingerprint"]

JOB_ID_LENGTH = 16
"""Hex digits of a job id."""


@dataclass(frozen=True, slots=True)
class Job:
    """One replay of a compare, with everything needed to run it anywhere.

    Attributes:
        job_id: Hash of the inputs (:func:`job_id`).
        log: The log and its stream options.
        log_sha256: Fingerprint of the log's content when the compare was planned.
        filter_name: Registered filter.
        strategy: Registered delay strategy.
        tuning: The resolved tuning as a TOML-ready mapping (``estwork.config.to_mapping``).
        strategy_options: The strategy's options as keywords.
        init: ``truth``, ``data`` or None.
        backend: Replay backend.
        params: What tells this job from the others, for the results table
            (``log``, ``filter``, ``oosm``, ``config`` and one column per grid axis).
        command: The command line of the compare.
    """

    job_id: str
    log: LogSource
    log_sha256: str
    filter_name: str
    strategy: str
    tuning: dict[str, Any]
    strategy_options: dict[str, Any]
    init: str | None
    backend: str
    params: dict[str, Any] = field(default_factory=dict)
    command: str = ""

    def resolved_tuning(self) -> Tuning:
        """The tuning as the frozen dataclass the filters take."""
        return from_mapping(Tuning, self.tuning, source=f"job {self.job_id}")


def log_fingerprint(log: Log) -> str:
    """The content fingerprint of a loaded log: ``LogMeta.sha256``, else the cache's sampled hash."""
    if log.meta.sha256:
        return log.meta.sha256
    from estwork.io.cache import content_fingerprint

    return content_fingerprint(Path(log.meta.source))


def job_id(
    *,
    log_sha256: str,
    log_options: Mapping[str, Any],
    filter_name: str,
    strategy: str,
    tuning: Mapping[str, Any],
    strategy_options: Mapping[str, Any],
    init: str | None,
    backend: str,
) -> str:
    """The id of a job: first :data:`JOB_ID_LENGTH` hex digits of SHA-256 over its inputs.

    Canonical JSON (sorted keys, no spaces, floats as Python writes them back exactly) makes
    the digest the same in every process.
    """
    doc = {
        "log": log_sha256,
        "log_options": dict(log_options),
        "filter": filter_name,
        "strategy": strategy,
        "tuning": dict(tuning),
        "strategy_options": dict(strategy_options),
        "init": init,
        "backend": backend,
    }
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:JOB_ID_LENGTH]


def _base_tuning(spec: CompareSpec, config: Path | None, filter_name: str, log: Log) -> Tuning:
    """The tuning a job starts from, resolved exactly as ``estwork replay`` resolves it.

    Highest first: ``--lever-arm`` / ``--gate``, the tuning file, the log's own description of its
    sensors (``sensor.yaml``, message covariances, extrinsics), the filter's defaults.
    """
    from estwork.io.sensors import describe_log
    from estwork.replay.sources import data_layer, resolve_tuning

    opts = spec.options
    overrides: dict[str, tuple[object, str]] = {}
    if opts.lever_arm_m is not None:
        overrides["lever_arm_m"] = ([float(v) for v in opts.lever_arm_m], "cli:--lever-arm")
    if opts.gate:
        overrides["gate.enabled"] = (True, "cli:--gate")
    data = data_layer(describe_log(log), log)
    return resolve_tuning(filter_name, config=config, data=data, overrides=overrides).tuning


def _plain(value: GridValue) -> Any:
    return list(value) if isinstance(value, tuple) else value


def _apply(mapping: dict[str, Any], axis: GridAxis, value: GridValue, context: str) -> Any:
    """Set or scale ``axis.key`` in the tuning mapping; returns the value it now has.

    A process density's block may be set by a per-step variance instead
    (:data:`estwork.replay.sources.STEP_VAR_OF_DENSITY`; the ``ekf``'s default tuning does
    that), which would hide the density: setting the density drops those variances, as a
    ``--config`` does, and scaling it by ``f`` scales them by ``f²`` (a variance goes with
    the density squared), so that factor 1 is the tuning the job starts from.
    """
    from estwork.replay.sources import STEP_VAR_OF_DENSITY

    *parents, leaf = axis.key.split(".")
    table = mapping
    for name in parents:
        table = table[name]
    shadows = [k for k in STEP_VAR_OF_DENSITY.get(leaf, ()) if table.get(k) is not None]
    if axis.mode is GridMode.SET:
        table[leaf] = _plain(value)
        for k in shadows:
            table[k] = None
        return table[leaf]
    assert isinstance(value, float)  # parse_grid gives float factors for scale axes
    for k in shadows:
        table[k] = float(table[k]) * value * value
    base = table[leaf]
    if base is None or (isinstance(base, list) and not base):
        msg = (
            f"grid key {axis.key!r} in {axis.source!r} scales a value that the tuning of {context} "
            "leaves unset; list the values instead of {scale = [...]}"
        )
        raise ConfigError(msg)
    table[leaf] = [float(v) * value for v in base] if isinstance(base, list) else float(base) * value
    return table[leaf]


def expand_jobs(spec: CompareSpec, logs: Sequence[Log]) -> list[Job]:
    """Every job of a compare, sorted by id.

    Args:
        spec: The compare (already validated).
        logs: The loaded logs, one per ``spec.logs`` entry.

    Returns:
        Log × tuning file × filter × strategy × grid point, one job each, sorted by id.

    Raises:
        ConfigError: A tuning file or grid point gives an invalid tuning, or two entries
            give the same job.
    """
    from estwork.oosm import pick_options

    jobs: dict[str, Job] = {}
    opts = spec.options
    configs: Sequence[Path | None] = spec.configs or (None,)
    points = list(spec.grid.points()) if spec.grid is not None else [()]
    for source, log in zip(spec.logs, logs, strict=True):
        sha = log_fingerprint(log)
        for config in configs:
            for filter_name in spec.filters:
                base = to_mapping(_base_tuning(spec, config, filter_name, log))
                context = f"filter {filter_name!r} ({config or 'default tuning'})"
                for point in points:
                    tuning = copy.deepcopy(base)
                    params: dict[str, Any] = {
                        "log": display_path(source.path),
                        "filter": filter_name,
                        "config": display_path(config) if config is not None else "default",
                    }
                    for axis, value in point:
                        now = _apply(tuning, axis, value, context)
                        params[axis.column] = _plain(value)
                        if axis.mode is GridMode.SCALE:
                            params[axis.key] = now
                    where = spec.grid.source if spec.grid is not None and point else str(config or "")
                    checked = from_mapping(Tuning, tuning, source=where or None)
                    tuning = to_mapping(checked)
                    for strategy in spec.strategies:
                        options = asdict(
                            pick_options(
                                strategy,
                                {"horizon_s": opts.horizon_s, "tolerance_s": opts.drop_tolerance_s},
                            )
                        )
                        ident = job_id(
                            log_sha256=sha,
                            log_options=source.options(),
                            filter_name=filter_name,
                            strategy=strategy,
                            tuning=tuning,
                            strategy_options=options,
                            init=opts.init,
                            backend=opts.backend,
                        )
                        row = {**params, "oosm": strategy}
                        if ident in jobs:
                            msg = (
                                f"two entries of the compare are the same job ({jobs[ident].params} and "
                                f"{row}); remove the repeated log, tuning or grid value"
                            )
                            raise ConfigError(msg)
                        jobs[ident] = Job(
                            job_id=ident,
                            log=source,
                            log_sha256=sha,
                            filter_name=filter_name,
                            strategy=strategy,
                            tuning=copy.deepcopy(tuning),
                            strategy_options=options,
                            init=opts.init,
                            backend=opts.backend,
                            params=row,
                            command=spec.command,
                        )
    return [jobs[k] for k in sorted(jobs)]
