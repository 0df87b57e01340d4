"""``estwork compare``: the table, resume, tunings compared, and one clear line on bad input."""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd
import pytest

from estwork.cli import main
from estwork.io import save
from estwork.sim.kinematic import SyntheticSpec, synthetic_log

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    log = synthetic_log(SyntheticSpec(duration_s=3.0), seed=5)
    return save(log, tmp_path_factory.mktemp("log") / "f.bag", format="ros1")


def _error_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("estwork: error: ")
    return err[0]


def test_compare_two_tunings_then_resume(
    bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    a, b = tmp_path / "a.toml", tmp_path / "b.toml"
    a.write_text("[measurement]\nposition_std_m = 0.01\nuse_message_covariance = false\n")
    b.write_text("[measurement]\nposition_std_m = 0.05\nuse_message_covariance = false\n")
    out = tmp_path / "cmp"
    args = [
        "compare",
        str(bag),
        "--filters",
        "ekf",
        "--oosm",
        "naive",
        "--config",
        str(a),
        "--config",
        str(b),
    ]
    args += ["--init", "truth", "-o", str(out), "--quiet"]
    assert main(args) == 0, capsys.readouterr().err
    first = capsys.readouterr().out
    assert "2 jobs, 2 run now, 0 done before, 0 failed" in first
    table = pd.read_csv(out / "results.csv")
    assert sorted(table["config"]) == sorted([str(a), str(b)])
    for job_id, config in zip(table["job_id"], table["config"], strict=True):
        cfg = tomllib.loads((out / "jobs" / job_id / "config.toml").read_text())
        assert cfg["job_id"] == job_id and cfg["params"]["config"] == config
        assert cfg["tuning"]["measurement"]["position_std_m"] == (0.01 if config == str(a) else 0.05)
        assert cfg["command"].startswith("estwork compare")
    assert main(args) == 0
    assert "2 jobs, 0 run now, 2 done before" in capsys.readouterr().out


def test_the_best_job_line_of_a_grid_compare_names_its_grid_point(
    bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    grid = tmp_path / "g.toml"
    grid.write_text("[measurement]\nposition_std_m = [0.01, 0.05]\n")
    out = tmp_path / "cmp"
    args = ["compare", str(bag), "--filters", "ekf", "--oosm", "naive", "--grid", str(grid)]
    assert main([*args, "--init", "truth", "-o", str(out), "-q"]) == 0, capsys.readouterr().err
    (line,) = [s for s in capsys.readouterr().out.splitlines() if s.startswith("lowest position_rmse_m")]
    table = pd.read_csv(out / "results.csv")
    best = table.sort_values("position_rmse_m").iloc[0]
    point = f"measurement.position_std_m = {best['measurement.position_std_m']:g}"
    assert f"ekf/naive (default, {point}, job {best['job_id']})" in line


def test_a_log_that_does_not_load_is_one_line_and_writes_nothing(
    bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "cmp"
    code = main(
        ["compare", str(bag), str(tmp_path / "missing.bag"), "--filters", "ekf", "-o", str(out), "-q"]
    )
    assert code == 1
    assert "missing.bag" in _error_line(capsys)
    assert not out.exists()


def test_backend_fast_with_a_pair_no_kernel_runs_is_refused_before_any_job(
    bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "cmp"
    argv = ["compare", str(bag), "--filters", "ekf", "--oosm", "naive,horizon", "--backend", "fast"]
    assert main([*argv, "--init", "truth", "-o", str(out), "-q"]) == 1
    line = _error_line(capsys)
    assert "no compiled kernel for 'ekf' with --oosm horizon" in line and "--backend auto" in line
    assert not out.exists()


def test_a_folder_whose_marker_cannot_be_read_is_named_so(
    bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "cmp"
    out.mkdir()
    (out / ".estwork.json").write_text("garbage{")
    assert main(["compare", str(bag), "--filters", "ekf", "--oosm", "naive", "-o", str(out), "-q"]) == 1
    assert "its .estwork.json cannot be read (damaged or not estwork's)" in _error_line(capsys)
    assert [p.name for p in out.iterdir()] == [".estwork.json"]


def test_a_bad_grid_is_one_line(bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    grid = tmp_path / "g.toml"
    grid.write_text("[process]\naccel_noise_density = {scale = [0.5, 2]}\n")
    code = main(
        ["compare", str(bag), "--filters", "ekf", "--grid", str(grid), "-o", str(tmp_path / "c"), "-q"]
    )
    assert code == 1
    line = _error_line(capsys)
    assert "process.accel_noise_density" in line and "g.toml" in line
    grid.write_text("[measurement]\nposition_std_m = []\n")
    assert (
        main(["compare", str(bag), "--filters", "ekf", "--grid", str(grid), "-o", str(tmp_path / "c")]) == 1
    )
    assert "the list is empty" in _error_line(capsys)


@pytest.mark.parametrize(
    ("extra", "words"),
    [
        (["--filters", "ekf,nope"], ["argument --filters", "unknown filter 'nope'", "ekf, ekf-lever"]),
        (["--filters", "ekf", "--oosm", "naive,later"], ["argument --oosm", "'later'", "reprocess"]),
        (["--filters", " , "], ["argument --filters", "expected comma-separated"]),
    ],
)
def test_an_unknown_name_is_a_usage_error_before_any_log_is_read(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], words: list[str]
) -> None:
    out = tmp_path / "cmp"
    with pytest.raises(SystemExit) as exit_info:  # the log does not exist: it is never opened
        main(["compare", str(tmp_path / "missing.bag"), *extra, "-o", str(out), "-q"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ": error:" in ln]  # argparse: usage, then one error line
    assert len(lines) == 1 and all(w in lines[0] for w in words), err
    assert not out.exists()


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        (["--filters", "ekf", "--scheduler", "tcp://127.0.0.1:1"], "needs --executor dask"),
    ],
)
def test_bad_names_and_options_are_one_line(
    bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], match: str
) -> None:
    out = tmp_path / "cmp"
    assert main(["compare", str(bag), *extra, "-o", str(out), "-q"]) == 1
    assert match in _error_line(capsys)
    assert not out.exists()
