"""``estwork tune`` resumes only the same problem, keeps out of folders it did not write, and says
when a fit did not converge or a parameter does nothing."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import estwork.tune
from estwork.cli import main
from estwork.io import Log, save
from estwork.sim.kinematic import SyntheticSpec, synthetic_log


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    log: Log = synthetic_log(SyntheticSpec(duration_s=4.0, imu_rate_hz=100.0, pose_rate_hz=20.0), seed=5)
    return save(log, tmp_path_factory.mktemp("tune") / "s.bag", format="ros1")


def _tune(bag: Path, out: Path, *extra: str) -> int:
    return main(
        ["tune", str(bag), "--filter", "ekf", "--oosm", "reprocess", "--params", "position_std",
         "--init", "truth", "--max-iterations", "3", "-o", str(out), "--quiet", *extra]
    )  # fmt: skip


def _interrupt_after_two(monkeypatch: pytest.MonkeyPatch) -> None:
    def fit(objective: Any, theta0: Any, **_: Any) -> Any:
        objective(theta0)
        objective(theta0 + 0.3)
        raise KeyboardInterrupt

    monkeypatch.setattr(estwork.tune, "fit", fit)


def _interrupted_tune(bag: Path, out: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A tune into ``out`` stopped by Ctrl-C after two evaluations; its ``evaluations.csv``."""
    with monkeypatch.context() as m:
        _interrupt_after_two(m)
        assert _tune(bag, out) == 130
    return out.with_name(out.name + ".partial") / "evaluations.csv"


def test_a_resume_reuses_the_evaluations_only_for_the_same_problem(
    bag: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "t"
    evals = _interrupted_tune(bag, out, monkeypatch)
    assert len(evals.read_text().splitlines()) == 3  # header and two evaluations
    capsys.readouterr()
    # another clock offset is another problem: the interrupted tune's work is kept unless --force
    assert _tune(bag, out, "--pose-time-offset", "0.05") == 1
    err = capsys.readouterr().err
    assert "holds 2 evaluation(s) of an interrupted tune of a different problem" in err and "--force" in err
    assert len(evals.read_text().splitlines()) == 3 and not out.exists()
    assert _tune(bag, out, "--pose-time-offset", "0.05", "--force") == 0
    err = capsys.readouterr().err
    assert "discarding the 2 evaluation(s) of a different problem" in err
    assert json.loads((out / "fit.json").read_text())["fit"]["resumed_evaluations"] == 0
    fresh = json.loads((out / "fit.json").read_text())["fit"]["neg_loglik_start"]
    _interrupted_tune(bag, tmp_path / "u", monkeypatch)
    assert _tune(bag, tmp_path / "u") == 0  # the same problem resumes
    fit = json.loads((tmp_path / "u" / "fit.json").read_text())["fit"]
    assert fit["resumed_evaluations"] == 2
    assert fit["neg_loglik_start"] != fresh  # the offset changed the likelihood it resumed from


def test_evaluations_without_their_record_are_not_taken_for_this_problems(
    bag: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "t"
    evals = _interrupted_tune(bag, out, monkeypatch)
    (evals.parent / "inputs.json").unlink()
    capsys.readouterr()
    assert _tune(bag, out, "--pose-time-offset", "0.05") == 1
    err = capsys.readouterr().err.strip()
    assert "holds 2 evaluation(s) of a tune whose record inputs.json is missing" in err and "\n" not in err
    assert len(evals.read_text().splitlines()) == 3 and not out.exists()
    assert _tune(bag, out, "--pose-time-offset", "0.05", "--force") == 0
    assert json.loads((out / "fit.json").read_text())["fit"]["resumed_evaluations"] == 0


def test_an_edited_evaluation_is_found_and_not_resumed(
    bag: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "t"
    evals = _interrupted_tune(bag, out, monkeypatch)
    lines = evals.read_text().splitlines()
    header = lines[0].split(",")
    row = lines[1].split(",")
    col = header.index("neg_loglik")
    row[col] = repr(float(row[col]) - 500.0)  # made to look better than it is
    evals.write_text("\n".join([lines[0], ",".join(row), *lines[2:]]) + "\n")
    capsys.readouterr()
    assert _tune(bag, out) == 1
    err = capsys.readouterr().err.strip()
    assert "evaluation 0 does not reproduce" in err and "--force" in err and "\n" not in err
    assert not out.exists()
    assert _tune(bag, out, "--force") == 0
    assert "its evaluations are discarded" in capsys.readouterr().err
    fit = json.loads((out / "fit.json").read_text())["fit"]
    assert fit["resumed_evaluations"] == 0
    assert fit["neg_loglik_start"] == pytest.approx(float(row[col]) + 500.0, rel=1e-9)


def test_a_partial_folder_tune_did_not_write_is_left_alone(
    bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    partial = tmp_path / "t.partial"
    partial.mkdir()
    (partial / "notes.txt").write_text("mine")
    assert _tune(bag, tmp_path / "t") == 1
    err = capsys.readouterr().err.strip()
    assert "t.partial" in err and "'notes.txt'" in err and "\n" not in err
    assert (partial / "notes.txt").read_text() == "mine"
    assert not (tmp_path / "t").exists()


def test_an_unconverged_fit_and_a_parameter_without_effect_are_named(
    bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "t"
    code = main(
        ["tune", str(bag), "--filter", "ekf", "--oosm", "naive", "--params", "position_std,gyro_noise",
         "--init", "truth", "--max-iterations", "1", "-o", str(out), "--quiet"]
    )  # fmt: skip
    err = capsys.readouterr().err
    assert code == 0, err
    assert "gyro_noise has no effect on the likelihood" in err
    assert "position_std has no effect" not in err
    assert "without converging" in err and "--max-iterations" in err

    def no_nan(text: str) -> None:
        msg = f"fit.json holds {text}"
        raise AssertionError(msg)

    doc = json.loads((out / "fit.json").read_text(), parse_constant=no_nan)  # strict JSON
    gyro = next(p for p in doc["parameters"] if p["name"] == "gyro_noise")
    assert gyro["fitted"] == pytest.approx(gyro["start"])
    assert gyro["factor"] is None or math.isfinite(gyro["factor"])
    assert np.isfinite(doc["fit"]["neg_loglik"])


def test_a_row_cut_short_by_a_kill_is_dropped_and_the_rest_resumed(
    bag: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "t"
    evals = _interrupted_tune(bag, out, monkeypatch)
    with evals.open("a") as fh:
        fh.write("99,1,2")  # a kill in the middle of an append: no newline, columns missing
    assert _tune(bag, out) == 0
    fit = json.loads((out / "fit.json").read_text())["fit"]
    assert fit["resumed_evaluations"] == 2
    rows = (out / "evaluations.csv").read_text().splitlines()
    assert all(not r.startswith("99,1,2") for r in rows) and len(rows) == 1 + fit["evaluations"]


@pytest.mark.parametrize("damage", ["binary", "folder", "link"])
def test_a_damaged_or_linked_partial_is_one_line_or_a_fresh_start(
    bag: Path, tmp_path: Path, damage: str, capsys: pytest.CaptureFixture[str]
) -> None:
    out, partial = tmp_path / "t", tmp_path / "t.partial"
    if damage == "link":
        elsewhere = tmp_path / "elsewhere"
        elsewhere.mkdir()
        partial.symlink_to(elsewhere)
    else:
        partial.mkdir()
        if damage == "binary":
            (partial / "evaluations.csv").write_bytes(b"\xff\xfe\x00garbage")
        else:
            (partial / "evaluations.csv").mkdir()
    capsys.readouterr()
    code = _tune(bag, out)
    err = capsys.readouterr().err
    assert "Traceback" not in err
    if damage == "binary":
        assert code == 0  # not an evaluations file of this tune: started over
    else:
        assert code == 1 and "which tune did not write" in err
        assert not out.exists()
        if damage == "link":
            assert list((tmp_path / "elsewhere").iterdir()) == []
