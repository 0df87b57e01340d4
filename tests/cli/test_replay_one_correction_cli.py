"""``estwork replay --oosm larsen|retrodict``: the one-correction strategies through the command line."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from estwork.cli import main
from estwork.io import Log, save


@pytest.fixture
def bag(flight: Log, tmp_path: Path) -> Path:
    return save(flight, tmp_path / "f.bag", format="ros1")


def _replay(bag: Path, out: Path, filter_name: str, strategy: str) -> int:
    return main(
        [
            "replay",
            str(bag),
            "--filter",
            filter_name,
            "--oosm",
            strategy,
            "--init",
            "truth",
            "--lever-arm",
            "0.03,-0.07,0.1",
            "-o",
            str(out),
            "--quiet",
        ]
    )


@pytest.mark.parametrize("strategy", ["larsen", "retrodict"])
def test_a_one_correction_replay_writes_its_run_and_matches_reprocess(
    bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], strategy: str
) -> None:
    assert _replay(bag, tmp_path / "ref", "ekf", "reprocess") == 0, capsys.readouterr().err
    assert _replay(bag, tmp_path / "run", "ekf", strategy) == 0, capsys.readouterr().err
    run = tmp_path / "run"
    m = json.loads((run / "metrics.json").read_text())
    ref = json.loads((tmp_path / "ref" / "metrics.json").read_text())
    assert m["updates_applied"] == ref["updates_applied"] == 200  # every pose of the 10 s flight
    assert m["position_rmse_m"] < 1.05 * ref["position_rmse_m"]
    assert (run / "estimates.parquet").is_file()
    assert not (run / "estimates_filtered.parquet").exists()  # online estimates only


@pytest.mark.parametrize("strategy", ["larsen", "retrodict"])
def test_an_unscented_filter_is_refused_with_one_line(
    bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], strategy: str
) -> None:
    assert _replay(bag, tmp_path / "run", "ukf", strategy) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert err[0].startswith("estwork: error: ")
    assert f"delay strategy {strategy!r} needs a filter with linearised steps" in err[0]
