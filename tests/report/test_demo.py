"""``estwork demo``: the quick demo runs, prints its three numbers and reproduces the committed report."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from estwork.cli import main
from estwork.cli.demo import SUMMARY_KEYS, demo_spec, summarise
from estwork.compare import plan_compare
from estwork.outputs import is_complete

COMMITTED = Path(__file__).resolve().parents[2] / "reports" / "demo"


def test_summarise_picks_the_best_run_and_the_median_gain() -> None:
    rows = [
        {"log": "a", "filter": "ekf", "oosm": "naive", "position_rmse_m": 0.04, "nees_in_band_fraction": 0.5},
        {
            "log": "a",
            "filter": "ekf",
            "oosm": "reprocess",
            "position_rmse_m": 0.02,
            "nees_in_band_fraction": 0.9,
        },
        {
            "log": "a",
            "filter": "eskf",
            "oosm": "naive",
            "position_rmse_m": 0.03,
            "nees_in_band_fraction": 0.6,
        },
        {
            "log": "a",
            "filter": "eskf",
            "oosm": "reprocess",
            "position_rmse_m": 0.01,
            "nees_in_band_fraction": 0.8,
        },
    ]
    s = summarise(rows)
    assert s["best_position_rmse_m"] == 0.01 and s["best_run"] == "eskf/reprocess on a"
    assert s["reprocess_gain"] == pytest.approx((2.0 + 3.0) / 2)
    assert s["nees_in_band_fraction"] == 0.8


def test_job_ids_differ_per_job_and_repeat() -> None:
    jobs = plan_compare(demo_spec(quick=True))
    ids = [j.job_id for j in jobs]
    assert len(set(ids)) == len(ids) == 4
    assert ids == [j.job_id for j in plan_compare(demo_spec(quick=True))]


@pytest.fixture(scope="module")
def quick_demo(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    out = tmp_path_factory.mktemp("demo") / "demo"
    capsys_out = tmp_path_factory.mktemp("log") / "stdout.txt"
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["demo", "--quick", "-o", str(out), "--jobs", "2"]) == 0
    capsys_out.write_text(buf.getvalue())
    return out, buf.getvalue()


def test_the_quick_demo_writes_runs_results_and_report(quick_demo: tuple[Path, str]) -> None:
    out, printed = quick_demo
    assert is_complete(out, "compare")
    assert len([p for p in (out / "jobs").iterdir() if is_complete(p, "run")]) == 4
    assert (out / "results.csv").is_file() and (out / "report" / "index.html").is_file()
    lines = printed.strip().splitlines()
    assert lines[0] == f"report: {out / 'report' / 'index.html'}"
    assert "best online position RMSE" in lines[1] and "reprocess vs naive" in lines[2] and "NEES" in lines[3]


def test_the_committed_demo_report_matches_a_fresh_quick_run(quick_demo: tuple[Path, str]) -> None:
    out, _ = quick_demo
    fresh = json.loads((out / "summary.json").read_text())
    committed = json.loads((COMMITTED / "summary.json").read_text())
    for key in SUMMARY_KEYS:
        assert math.isclose(fresh[key], committed[key], rel_tol=1e-6), (key, fresh[key], committed[key])
    assert fresh["best_run"] == committed["best_run"]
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
        assert ".demo.tmp-" not in path.read_text(encoding="utf-8", errors="replace"), path
    assert not list(out.parent.glob(".demo.tmp-*"))


def test_an_interrupted_demo_leaves_the_earlier_folder_as_it_was(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from estwork import compare
    from estwork.cli import demo

    out = tmp_path / "demo"
    out.mkdir()
    (out / "summary.json").write_text('{"best_position_rmse_m": 1.0}')
    (out / "results.csv").write_text("job_id\n")
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def interrupted(spec: object, folder: Path, **_: object) -> None:
        (folder / "jobs").mkdir(parents=True)
        raise KeyboardInterrupt

    monkeypatch.setattr(compare, "run_compare", interrupted)
    with pytest.raises(KeyboardInterrupt):
        demo.run_demo(out, quick=True, force=True)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert not list(tmp_path.glob(".demo.tmp-*"))
