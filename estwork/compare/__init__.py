"""``estwork compare``: every combination of logs, filters, strategies and tunings as resumable jobs.

A compare is planned into jobs (:mod:`estwork.compare.jobs`), each identified by a hash of
its inputs and written atomically into its own folder by whichever executor runs it
(:mod:`estwork.compare.executor`: local processes or Dask); :func:`run_compare` then
tabulates every job and writes the report.
"""

from __future__ import annotations

from estwork.compare.executor import EXECUTORS, check_executor, run_jobs
from estwork.compare.jobs import Job, expand_jobs, job_id, log_fingerprint
from estwork.compare.run import TIMING_COLUMNS, CompareResult, plan_compare, results_table, run_compare
from estwork.compare.spec import (
    CompareSpec,
    Grid,
    GridAxis,
    GridMode,
    LogSource,
    ReplayOptions,
    load_grid,
    parse_grid,
)
from estwork.compare.worker import JobOutcome, execute_job

__all__ = [
    "EXECUTORS",
    "TIMING_COLUMNS",
    "CompareResult",
    "CompareSpec",
    "Grid",
    "GridAxis",
    "GridMode",
    "Job",
    "JobOutcome",
    "LogSource",
    "ReplayOptions",
    "check_executor",
    "execute_job",
    "expand_jobs",
    "job_id",
    "load_grid",
    "log_fingerprint",
    "parse_grid",
    "plan_compare",
    "results_table",
    "run_compare",
    "run_jobs",
]
