"""Compare over flight folders: one row per flight, the seed team's figures, bold where beaten."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from estwork.cli import main
from estwork.compare.flights import compare_flights, flight_row, is_flight_folder
from estwork.config import dump_toml
from estwork.errors import DataError
from estwork.outputs import atomic_dir

SEED_TEAM = {"position_rms_m": 0.031, "angular_velocity_rms_radps": 0.041, "settling_time_s": 4.63}


def _flight(path: Path, config: dict[str, Any], metrics: dict[str, Any]) -> Path:
    with atomic_dir(path, "flight", marker={"scenario": "t3_2_wind"}) as tmp:
        (tmp / "config.toml").write_text(dump_toml(config), encoding="utf-8")
        (tmp / "metrics.json").write_text(json.dumps(metrics), encoding="utf-8")
    return path


def _scores(pos: float, rate: float, settle: float | None) -> dict[str, Any]:
    return {
        "scenario": "t3_2_wind",
        "position_rms_m": pos,
        "angular_velocity_rms_radps": rate,
        "settling_time_s": settle,
        "seed_scores": SEED_TEAM,
    }


@pytest.fixture
def runs(tmp_path: Path) -> list[Path]:
    ekf = {
        "scenario": "t3_2_wind",
        "on_truth": False,
        "filter": "ekf",
        "oosm": "reprocess",
        "gains_file": "g",
    }
    truth = {"scenario": "t3_2_wind", "on_truth": True, "gains_file": "t3_2_wind"}
    a = _flight(tmp_path / "ekf", ekf, _scores(0.0287, 0.0572, 2.23))
    b = _flight(tmp_path / "truth", truth, _scores(0.0233, 0.0306, None) | {"diverged": "at 50.00 s: test"})
    seeds = tmp_path / "seeds"
    with atomic_dir(seeds, "flights", marker={"scenario": "t3_2_wind", "seeds": [1, 2]}) as tmp:
        for s in (1, 2):
            _flight(tmp / f"seed-{s}", ekf | {"oosm": "naive", "seed": s}, _scores(0.03, 0.05, 3.0))
        summary = {
            "scenario": "t3_2_wind",
            "seeds": [1, 2],
            "seed_scores": SEED_TEAM,
            "position_rms_m_mean": 0.030,
            "position_rms_m_worst": 0.035,
            "angular_velocity_rms_radps_mean": 0.04,
            "angular_velocity_rms_radps_worst": 0.045,
            "settling_time_s_mean": 3.0,
            "settling_time_s_worst": 3.5,
        }
        (tmp / "metrics.json").write_text(json.dumps(summary), encoding="utf-8")
    return [a, b, seeds]


def test_each_flight_is_a_row_with_its_scores_and_the_seed_teams(runs: list[Path]) -> None:
    rows = [flight_row(p) for p in runs]
    assert [r["loop"] for r in rows] == ["ekf/reprocess", "truth", "ekf/naive"]
    assert rows[0]["position_rms_m"] == 0.0287 and rows[0]["seed_team_settling_time_s"] == 4.63
    assert rows[1]["settling_time_s"] is None and rows[1]["diverged"] == "at 50.00 s: test"
    assert (
        rows[2]["seeds"] == 2
        and rows[2]["position_rms_m"] == 0.030
        and rows[2]["position_rms_m_worst"] == 0.035
    )


def test_the_markdown_table_bolds_what_beats_the_seed_team_by_its_worst_seed(
    runs: list[Path], tmp_path: Path
) -> None:
    result = compare_flights(runs, tmp_path / "table")
    lines = result.markdown.splitlines()
    assert lines[2] == "| t3_2_wind | (seed team) | 4.63 | 0.0310 | 0.0410 | | | |"
    assert lines[3].startswith("| t3_2_wind | ekf/reprocess | **2.23** | **0.0287** | 0.0572 | 1 |")
    assert "diverged at 50.00 s: test" in lines[4]
    # mean (worst); the worst seed decides: 0.035 > 0.031 is not bold, 0.045 > 0.041 neither, 3.5 < 4.63 is
    assert lines[5].startswith(
        "| t3_2_wind | ekf/naive | **3.00 (3.50)** | 0.0300 (0.0350) | 0.0400 (0.0450) | 2 |"
    )
    assert (tmp_path / "table" / "results.md").read_text() == result.markdown
    table = pd.read_csv(tmp_path / "table" / "results.csv")
    assert list(table["loop"]) == ["ekf/reprocess", "truth", "ekf/naive"]


def test_a_folder_that_is_not_a_flight_is_refused(tmp_path: Path) -> None:
    assert not is_flight_folder(tmp_path)
    with pytest.raises(DataError, match="not a complete flight folder"):
        flight_row(tmp_path)


def test_the_cli_tabulates_flights_and_refuses_a_mix_of_logs_and_flights(
    runs: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "cmp"
    assert main(["compare", *map(str, runs), "-o", str(out), "-q"]) == 0
    assert "| t3_2_wind | ekf/reprocess |" in capsys.readouterr().out
    assert main(["compare", *map(str, runs), "-o", str(out), "-q"]) == 0  # run again: rewritten
    log = tmp_path / "some.bag"
    log.write_bytes(b"")
    assert main(["compare", str(runs[0]), str(log), "-o", str(tmp_path / "mixed"), "-q"]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "not both" in err and "some.bag" in err
    assert main(["compare", str(log), "-o", str(tmp_path / "nofilters"), "-q"]) == 1
    assert "--filters" in capsys.readouterr().err
    assert not (tmp_path / "mixed").exists() and not (tmp_path / "nofilters").exists()


def test_a_flight_not_of_the_task_is_never_bold_and_one_that_never_settled_says_so(tmp_path: Path) -> None:
    from estwork.compare.flights import markdown_table

    truth = {"scenario": "t3_2_wind", "on_truth": True, "gains_file": "t3_2_wind"}
    note = "not the contest task t3_2_wind (duration_s 20, the task's 70): not comparable"
    short = _flight(tmp_path / "short", truth, _scores(0.001, 0.002, 1.0) | {"seed_scores_note": note})
    never = _scores(0.02, 0.03, None) | {"settled": False, "final_position_error_m": 0.33}
    table = pd.DataFrame([flight_row(short), flight_row(_flight(tmp_path / "never", truth, never))])
    rows = markdown_table(table).splitlines()[-2:]
    assert "**" not in rows[0] and note in rows[0], rows[0]
    assert "| never (0.33 m off at the end) | **0.0200** |" in rows[1], rows[1]
