"""``estwork replay`` without ``--config``: the defaults a log's description gives reach the run."""

from __future__ import annotations

import math
import sys
from pathlib import Path

from estwork.cli import main
from estwork.io import Log
from tests.conftest import ARRIVAL_PERIODS_MS, leica_folder

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


def test_a_replay_of_an_arrival_stamped_leica_records_its_stamp_jitter_and_provenance(
    flight: Log, tmp_path: Path
) -> None:
    folder = leica_folder(flight, tmp_path / "seq", list(ARRIVAL_PERIODS_MS) * 20, "Leica Nova MS50")
    out = tmp_path / "run"
    args = ["replay", str(folder), "--filter", "eskf", "--oosm", "reprocess", "--init", "truth"]
    assert main([*args, "--quiet", "-o", str(out)]) == 0
    config = tomllib.loads((out / "config.toml").read_text())
    jitter_s = config["tuning"]["measurement"]["stamp_jitter_s"]
    assert math.isclose(jitter_s, 0.050 / math.sqrt(12.0), rel_tol=1e-12)
    source = config["provenance"]["measurement"]["stamp_jitter_s"]
    assert source.startswith("data:") and "stamped on arrival" in source
