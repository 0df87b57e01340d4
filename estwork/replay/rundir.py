"""A run folder: ``config.toml``, ``estimates.parquet``, ``innovations.parquet``,
``estimate.tum``, ``metrics.json`` and, with ``reprocess``, ``estimates_filtered.parquet``,
each written atomically."""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from estwork.config import dump_toml
from estwork.io.tum import write_tum
from estwork.replay.estimates import Estimates

__all__ = ["write_run"]


def _atomic(path: Path, write: Callable[[Path], object]) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    os.close(fd)
    try:
        write(Path(tmp))
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_run(out: Path, est: Estimates, config: dict[str, Any], metrics: dict[str, Any]) -> None:
    """Write the run files into ``out`` (created if needed)."""
    out.mkdir(parents=True, exist_ok=True)
    _atomic(out / "config.toml", lambda p: p.write_text(dump_toml(config)))
    _atomic(out / "estimates.parquet", est.states.to_parquet)
    _atomic(out / "innovations.parquet", est.innovations.to_parquet)
    if est.filtered is not None:
        _atomic(out / "estimates_filtered.parquet", est.filtered.to_parquet)
    s = est.states
    if {"px", "qw"} <= set(s.columns):
        q = s[["qx", "qy", "qz", "qw"]].to_numpy()
    else:
        import numpy as np

        q = np.tile([0.0, 0.0, 0.0, 1.0], (len(s), 1))
    _atomic(
        out / "estimate.tum", lambda p: write_tum(p, s.index.to_numpy(), s[["px", "py", "pz"]].to_numpy(), q)
    )
    _atomic(
        out / "metrics.json", lambda p: p.write_text(json.dumps(metrics, indent=1, sort_keys=True) + "\n")
    )
