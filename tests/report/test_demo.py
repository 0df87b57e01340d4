"""``estwork demo``: the quick demo runs, prints its three numbers and reproduces the committed report."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from estwork.cli import main
from estwork.cli.demo import FILTERS, FLIGHTS, STRATEGIES, SUMMARY_KEYS, demo_spec, side_tasks, summarise
from estwork.compare import plan_compare
from estwork.errors import DataWarning, OutputError
from estwork.outputs import is_complete

COMMITTED = Path(__file__).resolve().parents[2] / "reports" / "demo"


def _row(log: str, filt: str, oosm: str, rmse: float, nees: float = 0.5) -> dict[str, object]:
    return {"log": log, "filter": filt, "oosm": oosm, "position_rmse_m": rmse, "nees_in_band_fraction": nees}


def test_summarise_picks_the_best_run_the_median_gain_and_each_strategy_against_reprocess() -> None:
    rows: list[dict[str, object]] = [
        _row("a", "ekf", "naive", 0.04),
        _row("a", "ekf", "reprocess", 0.02, 0.9),
        _row("a", "eskf", "naive", 0.03, 0.6),
        _row("a", "eskf", "reprocess", 0.01, 0.8),
        _row("a", "ekf", "larsen", 0.021),
        _row("a", "eskf", "larsen", 0.013),
        _row("a", "eskf", "horizon", 0.02),
        {"log": "a", "filter": "ekf", "oosm": "horizon", "position_rmse_m": None},  # a failed job
    ]
    s = summarise(rows)
    assert s["best_position_rmse_m"] == 0.01 and s["best_run"] == "eskf/reprocess on a"
    assert s["reprocess_gain"] == pytest.approx((2.0 + 3.0) / 2)
    assert s["nees_in_band_fraction"] == 0.8
    assert s["strategy_rmse_vs_reprocess"] == pytest.approx({"horizon": 2.0, "larsen": (1.05 + 1.3) / 2})
    assert list(s["strategy_rmse_vs_reprocess"]) == ["horizon", "larsen"] and s["runs"] == 8


def test_job_ids_differ_per_job_and_repeat() -> None:
    jobs = plan_compare(demo_spec(quick=True))
    ids = [j.job_id for j in jobs]
    assert len(set(ids)) == len(ids) == len(FILTERS) * len(STRATEGIES) == 10
    assert ids == [j.job_id for j in plan_compare(demo_spec(quick=True))]
    assert {j.strategy for j in jobs} == {"naive", "reprocess", "horizon", "larsen", "retrodict"}


def test_the_side_tasks_write_into_the_demo_folder_and_show_as_typed(tmp_path: Path) -> None:
    tasks = side_tasks()
    assert [t.name for t in tasks] == ["tune", *(f"flights/{s}_{f}_{o}" for s, f, o in FLIGHTS)]
    for task in tasks:
        assert task.argv[task.argv.index("-o") + 1] == task.name and "--quiet" in task.argv
        shown = task.shown(tmp_path / "demo")
        assert shown.startswith(f"estwork {task.argv[0]} ") and f"-o {tmp_path / 'demo' / task.name}" in shown


@pytest.fixture(scope="module")
def quick_demo(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    out = tmp_path_factory.mktemp("demo") / "demo"
    capsys_out = tmp_path_factory.mktemp("log") / "stdout.txt"
    import contextlib
    import io

    from estwork.cli.side_tasks import SideRunner

    def stopped(self: SideRunner, tick: object) -> None:
        raise KeyboardInterrupt  # Ctrl-C once the compare is done

    with pytest.MonkeyPatch.context() as m, contextlib.redirect_stderr(io.StringIO()):
        m.setattr(SideRunner, "wait", stopped)
        assert main(["demo", "--quick", "-o", str(out), "--jobs", "2"]) == 130
    partial = out.with_name("demo.partial")
    kept = {p.name: p.stat().st_mtime_ns for p in (partial / "jobs").iterdir()}
    (out.parent / "kept_jobs.json").write_text(json.dumps(kept))
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):  # the same command again: goes on from the kept jobs
        assert main(["demo", "--quick", "-o", str(out), "--jobs", "2"]) == 0
    capsys_out.write_text(buf.getvalue())
    return out, buf.getvalue()


def test_a_demo_stopped_after_its_compare_goes_on_from_the_finished_jobs(
    quick_demo: tuple[Path, str],
) -> None:
    out, _ = quick_demo
    kept = json.loads((out.parent / "kept_jobs.json").read_text())
    assert len(kept) == 10
    assert {p.name: p.stat().st_mtime_ns for p in (out / "jobs").iterdir()} == kept  # none run again
    assert not out.with_name("demo.partial").exists()


def test_the_quick_demo_writes_runs_results_and_report(quick_demo: tuple[Path, str]) -> None:
    out, printed = quick_demo
    assert is_complete(out, "compare")
    assert len([p for p in (out / "jobs").iterdir() if is_complete(p, "run")]) == 10
    assert (out / "results.csv").is_file() and (out / "report" / "index.html").is_file()
    assert is_complete(out / "tune", "tune") and (out / "tune" / "tuning.toml").is_file()
    for scenario, filt, oosm in FLIGHTS:
        assert is_complete(out / "flights" / f"{scenario}_{filt}_{oosm}", "flight")
    lines = printed.strip().splitlines()
    assert lines[0] == f"report: {out / 'report' / 'index.html'}"
    assert "best online position RMSE" in lines[1] and "reprocess vs naive" in lines[2] and "NEES" in lines[3]
    assert lines[4].startswith("other delay strategies") and "horizon" in lines[4]
    assert lines[5].startswith("tuning from the data") and lines[6].startswith("closed-loop flights")
    assert not any(line.startswith("failed") for line in lines)
    page = (out / "report" / "index.html").read_text(encoding="utf-8")
    at = [page.index(anchor) for anchor in ("id=comparison", "id=tuning", "id=flights", "<h2>Runs</h2>")]
    assert at == sorted(at)


def test_the_demo_summary_holds_what_its_tune_and_flights_wrote(quick_demo: tuple[Path, str]) -> None:
    out, printed = quick_demo
    summary = json.loads((out / "summary.json").read_text())
    fit = json.loads((out / "tune" / "fit.json").read_text())
    (log,) = fit["logs"].values()
    tune = summary["tune"]
    assert tune["fitted"]["position_rmse_m"] == log["fitted"]["position_rmse_m"]
    assert tune["start"]["nees_in_band_fraction"] == log["start"]["nees_in_band_fraction"]
    # the reference is the compare's eskf/reprocess job on figure8, with the simulator's tuning
    table = pd.read_csv(out / "results.csv")
    (ref,) = table[(table["filter"] == "eskf") & (table["oosm"] == "reprocess")].itertuples()
    assert tune["reference"]["position_rmse_m"] == pytest.approx(ref.position_rmse_m, rel=1e-12)
    inn = pd.read_parquet(out / "jobs" / str(ref.job_id) / "innovations.parquet")
    ok = inn["accepted"].to_numpy(dtype=bool)
    terms = inn["dim"].to_numpy()[ok] * math.log(2 * math.pi) + inn["logdet_S"].to_numpy()[ok]
    loglik = -0.5 * float(np.sum(terms + inn["nis"].to_numpy()[ok]))
    assert tune["reference"]["loglik"] == pytest.approx(loglik, rel=1e-12)
    # the fit beats the filter's defaults and comes within 1.1x of the simulator's own noise
    assert tune["fitted"]["loglik"] > tune["start"]["loglik"]
    assert tune["fitted"]["position_rmse_m"] < 1.1 * tune["reference"]["position_rmse_m"]
    for name, flight in summary["flights"].items():
        metrics = json.loads((out / "flights" / name / "metrics.json").read_text())
        assert flight["position_rms_m"] == metrics["position_rms_m"]
        assert flight["seed_scores"]["settling_time_s"] == metrics["seed_scores"]["settling_time_s"]
        assert f"{flight['position_rms_m']:.4f} m" in printed


def test_the_committed_demo_report_matches_a_fresh_quick_run(quick_demo: tuple[Path, str]) -> None:
    out, _ = quick_demo
    fresh = json.loads((out / "summary.json").read_text())
    committed = json.loads((COMMITTED / "summary.json").read_text())
    for key in SUMMARY_KEYS:
        assert math.isclose(fresh[key], committed[key], rel_tol=1e-6), (key, fresh[key], committed[key])
    assert fresh["best_run"] == committed["best_run"]
    assert fresh["strategy_rmse_vs_reprocess"] == pytest.approx(
        committed["strategy_rmse_vs_reprocess"], rel=1e-6
    )
    # an optimiser's path and a closed loop may differ in the last digits on another machine
    for what in ("start", "fitted", "reference"):
        assert fresh["tune"][what] == pytest.approx(committed["tune"][what], rel=1e-4), what
    assert fresh["flights"].keys() == committed["flights"].keys()
    for name, flight in fresh["flights"].items():
        numbers = {k: v for k, v in flight.items() if isinstance(v, float)}
        assert numbers == pytest.approx({k: committed["flights"][name][k] for k in numbers}, rel=1e-4), name
        assert flight["seed_scores"] == committed["flights"][name]["seed_scores"]
        assert flight["flown_on"] == committed["flights"][name]["flown_on"]
    # the committed Markdown shows the same best number (4 significant digits, as the tables print)
    md = (COMMITTED / "report" / "index.md").read_text(encoding="utf-8")
    assert f"{committed['best_position_rmse_m']:.4g}" in md
    figures = list((COMMITTED / "report" / "figures").glob("*.png"))
    report = COMMITTED / "report"
    kept = [*figures, report / "index.md", COMMITTED / "summary.json", COMMITTED / "results.csv"]
    assert figures and sum(p.stat().st_size for p in kept) < 3_000_000  # what git keeps (reports/.gitignore)


def test_the_finished_demo_names_its_own_folder_not_the_one_it_was_built_in(
    quick_demo: tuple[Path, str],
) -> None:
    out, _ = quick_demo
    suffixes = {".json", ".toml", ".csv", ".html", ".md"}
    texts = [p for p in out.rglob("*") if p.is_file() and p.suffix in suffixes]
    assert texts
    for path in texts:
        text = path.read_text(encoding="utf-8", errors="replace")
        assert "demo.partial" not in text, path
    assert not list(out.parent.glob("*demo.partial*")) and not list(out.rglob("*.partial"))


def test_an_interrupted_demo_leaves_the_earlier_folder_as_it_was_and_its_work_for_the_next(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from estwork import compare
    from estwork.cli import demo
    from estwork.compare.run import _write_marker

    out = tmp_path / "demo"
    out.mkdir()
    (out / "summary.json").write_text('{"best_position_rmse_m": 1.0}')
    (out / "results.csv").write_text("job_id\n")
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    seen: list[bool] = []

    def interrupted(spec: object, folder: Path, **_: object) -> None:
        seen.append((folder / "jobs" / "done").is_dir())
        (folder / "jobs" / "done").mkdir(parents=True, exist_ok=True)
        _write_marker(folder, complete=False, jobs=10, failed=0)
        raise KeyboardInterrupt

    monkeypatch.setattr(compare, "run_compare", interrupted)
    for _ in range(2):
        with pytest.raises(KeyboardInterrupt):
            demo.run_demo(out, quick=True, force=True)
        assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert seen == [False, True]  # the second run went on in the first one's folder
    assert "finished work is kept in" in capsys.readouterr().err
    with (
        pytest.warns(DataWarning, match="of another size; its work is discarded"),
        pytest.raises(KeyboardInterrupt),
    ):
        demo.run_demo(out, quick=False, force=True)
    assert seen[-1] is False


def test_a_partial_folder_that_is_no_demos_is_refused(tmp_path: Path) -> None:
    from estwork.cli import demo

    partial = tmp_path / "demo.partial"
    partial.mkdir()
    (partial / "notes.txt").write_text("mine")
    with pytest.raises(OutputError, match=r"demo\.partial \(where the demo is built while it runs\) is not"):
        demo.run_demo(tmp_path / "demo", quick=True)
    assert [p.name for p in partial.iterdir()] == ["notes.txt"]
