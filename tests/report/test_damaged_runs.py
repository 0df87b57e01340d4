"""``estwork report`` on damaged run folders, compare jobs and flight folders: one line that says
what is wrong and what rebuilds it."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import pytest

from estwork.cli import main
from estwork.io import save
from estwork.outputs import MARKER, atomic_dir
from estwork.replay.rundir import FILES_DIGEST, file_digest
from estwork.sim.kinematic import SyntheticSpec, synthetic_log


def _report(capsys: pytest.CaptureFixture[str], run: Path, out: Path) -> tuple[int, list[str]]:
    code = main(["report", str(run), "-o", str(out)])
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    return code, captured.err.strip().splitlines()


@pytest.fixture(scope="module")
def compare_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A one-job compare (ekf/naive) of a 2 s synthetic flight."""
    base = tmp_path_factory.mktemp("cmp")
    bag = save(synthetic_log(SyntheticSpec(duration_s=2.0), seed=5), base / "two.bag", format="ros1")
    out = base / "cmp"
    argv = [
        "compare",
        str(bag),
        "--filters",
        "ekf",
        "--oosm",
        "naive",
        "--init",
        "truth",
        "-o",
        str(out),
        "-q",
    ]
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(sys, "argv", ["estwork", *argv])  # as typed: the jobs record the whole command
        assert main(argv) == 0
    return out


def _copy_compare(compare_dir: Path, tmp_path: Path) -> tuple[Path, Path]:
    cmp = tmp_path / "cmp"
    shutil.copytree(compare_dir, cmp)
    (job,) = sorted((cmp / "jobs").iterdir())
    return cmp, job


@pytest.mark.parametrize("damage", ["metrics_list", "marker_gone", "file_gone"])
def test_a_damaged_compare_job_is_rebuilt_by_running_the_compare_again(
    compare_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], damage: str
) -> None:
    cmp, job = _copy_compare(compare_dir, tmp_path)
    if damage == "metrics_list":
        (job / "metrics.json").write_text("[]")
    elif damage == "marker_gone":
        (job / MARKER).unlink()
    else:
        (job / "innovations.parquet").unlink()
    code, err = _report(capsys, job, tmp_path / "r")
    assert code == 1 and len(err) == 1, err
    assert "estwork replay" not in err[0] and "--force" not in err[0], err[0]
    assert "estwork compare " in err[0] and "again" in err[0] and "re-runs its damaged jobs" in err[0]
    assert f"-o {compare_dir}" in err[0]  # the command the compare recorded
    if damage != "marker_gone":
        assert f"job {job.name}" in err[0]
    assert not (tmp_path / "r").exists()
    if damage != "metrics_list":
        return
    # the advice holds: the same compare again rebuilds the job, and the report then works
    command = err[0].split("`")[1].split()[1:]
    command[command.index(str(compare_dir))] = str(cmp)
    assert main(command) == 0
    code, err = _report(capsys, job, tmp_path / "r")
    assert code == 0, err


def test_a_damaged_replay_run_still_advises_a_replay(
    run_folders: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    broken = tmp_path / "broken"
    shutil.copytree(run_folders[1], broken)
    (broken / "metrics.json").write_text("[]")
    code, err = _report(capsys, broken, tmp_path / "r")
    assert code == 1 and len(err) == 1
    assert f"rerun `estwork replay ... -o {broken} --force`" in err[0] and "compare" not in err[0]


def _metrics(run: Path) -> dict[str, object]:
    doc: dict[str, object] = json.loads((run / "metrics.json").read_text())
    return doc


@pytest.mark.parametrize(
    ("change", "needles"),
    [
        ("empty", ["has no keys 'filter', 'oosm', 'imu_steps', 'updates_applied'"]),
        ("no_filter", ["has no key 'filter'"]),
        ("rmse_text", ["'position_rmse_m' is \"abc\", not a number"]),
        ("axis_text", ["'position_rmse_xyz_m' is [0.1, \"x\", 0.2], not a number"]),
        ("filter_number", ["'filter' is 3, not a name"]),
        ("stats_object", ["'imu_steps' is {\"n\": 3}, not a number"]),
    ],
)
def test_report_refuses_metrics_without_a_key_or_with_text_for_a_number(
    run_folders: list[Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    change: str,
    needles: list[str],
) -> None:
    broken = tmp_path / "broken"
    shutil.copytree(run_folders[1], broken)
    doc = _metrics(broken)
    if change == "empty":
        doc = {}
    elif change == "no_filter":
        del doc["filter"]
    elif change == "rmse_text":
        doc["position_rmse_m"] = "abc"
    elif change == "axis_text":
        doc["position_rmse_xyz_m"] = [0.1, "x", 0.2]
    elif change == "filter_number":
        doc["filter"] = 3
    else:
        doc["imu_steps"] = {"n": 3}
    (broken / "metrics.json").write_text(json.dumps(doc))
    code, err = _report(capsys, broken, tmp_path / "r")
    assert code == 1 and len(err) == 1, err
    assert err[0].startswith("estwork: error: run folder") and "metrics.json is damaged" in err[0]
    for needle in needles:
        assert needle in err[0], err[0]
    assert not (tmp_path / "r").exists()


def test_report_takes_the_metrics_estwork_writes(
    run_folders: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Flags, nulls (non-finite values), lists and a divergence message are what metrics hold."""
    run = tmp_path / "run"
    shutil.copytree(run_folders[0], run)
    doc = _metrics(run)
    assert any(isinstance(v, bool) for v in doc.values()) and any(isinstance(v, list) for v in doc.values())
    doc |= {"diverged": "position beyond 1e6 m at t_ns 5", "nis_mean": None, "wall_s": None}
    (run / "metrics.json").write_text(json.dumps(doc))
    marker = json.loads((run / MARKER).read_text())  # as if the run had written these values
    marker[FILES_DIGEST]["metrics.json"] = file_digest(run / "metrics.json")
    (run / MARKER).write_text(json.dumps(marker))
    code, err = _report(capsys, run, tmp_path / "r")
    assert code == 0, err


def test_report_on_a_flight_folder_points_to_the_flights_report(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    fl = tmp_path / "fl"
    assert main(["fly", "t3_1_hover", "--on-truth", "--duration", "10", "-q", "-o", str(fl)]) == 0
    capsys.readouterr()
    assert (fl / "report.html").is_file()
    code, err = _report(capsys, fl, tmp_path / "r")
    assert code == 1 and len(err) == 1, err
    assert "estwork flight folder, not a run folder" in err[0]
    assert f"its own report is {str(fl / 'report.html')!r}" in err[0]
    assert not (tmp_path / "r").exists()


def test_report_on_a_folder_of_several_flights_points_to_their_reports(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    several = tmp_path / "seeds"
    with atomic_dir(several, "flights", marker={"scenario": "x", "seeds": [1, 2]}) as tmp:
        for seed in (1, 2):
            (tmp / f"seed-{seed}").mkdir()
            (tmp / f"seed-{seed}" / "report.html").write_text("<html></html>")
        (tmp / "metrics.json").write_text("{}")
    code, err = _report(capsys, several, tmp_path / "r")
    assert code == 1 and len(err) == 1, err
    assert "estwork flights folder, not a run folder" in err[0]
    assert str(several / "seed-1" / "report.html") in err[0]
