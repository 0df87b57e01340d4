"""``write_report`` and ``estwork report``: every figure present, self-contained HTML, clear errors."""

from __future__ import annotations

import base64
import json
import re
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from estwork.cli import main
from estwork.errors import DataError
from estwork.outputs import MARKER, is_complete
from estwork.report.build import write_report
from estwork.report.panels import COMPACT, FIGURES

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _embedded(index: Path) -> list[bytes]:
    text = index.read_text(encoding="utf-8")
    return [base64.b64decode(m) for m in re.findall(r'src="data:image/png;base64,([^"]+)"', text)]


def test_a_single_run_report_has_every_figure_non_empty(single_report: Path) -> None:
    out = single_report.parent
    assert is_complete(out, "report")
    names = {p.stem for p in (out / "figures").glob("*.png")}
    assert names == set(FIGURES)  # eskf with truth and biases: every figure applies
    for png in (out / "figures").glob("*.png"):
        data = png.read_bytes()
        assert data.startswith(PNG_MAGIC) and len(data) > 5000, png.name
    embedded = _embedded(single_report)
    assert len(embedded) == len(FIGURES)
    assert all(e.startswith(PNG_MAGIC) for e in embedded)


def test_the_single_run_report_reads_like_an_appendix(single_report: Path) -> None:
    text = single_report.read_text(encoding="utf-8")
    assert "<th>online</th><th>compensated</th>" in text
    assert "estwork replay " in text  # the command line
    assert "Resolved configuration" in text and "[tuning" in text
    assert "position_rmse_m" in text and "http" not in text.replace("http-equiv", "")  # nothing fetched
    md = (single_report.parent / "index.md").read_text(encoding="utf-8")
    for link in re.findall(r"\]\((figures/[^)]+)\)", md):
        assert (single_report.parent / link).is_file(), link
    assert "| metric | unit | online | compensated |" in md


def test_a_compensated_metric_sits_beside_its_online_one(single_report: Path) -> None:
    text = single_report.read_text(encoding="utf-8")
    row = re.search(r"<tr><td>position_rmse_m</td><td>m</td><td>([^<]+)</td><td>([^<]+)</td></tr>", text)
    assert row is not None
    assert row.group(1) != "—" and row.group(2) != "—"


def test_a_comparison_report_has_a_sortable_table_bars_and_sections(compare_report: Path) -> None:
    text = compare_report.read_text(encoding="utf-8")
    assert 'class="sortable"' in text and "addEventListener('click'" in text
    assert text.count("<tr><td data-v=") == 2
    figures = sorted(p.name for p in (compare_report.parent / "figures").glob("*.png"))
    assert "compare_metrics.png" in figures
    assert any(n.startswith("run-00-") for n in figures) and any(n.startswith("run-01-") for n in figures)
    per_run = {n.split("-", 5)[-1].removesuffix(".png") for n in figures if n.startswith("run-")}
    assert per_run <= set(COMPACT)
    assert 'id="run-00"' in text and 'id="run-01"' in text
    assert len(_embedded(compare_report)) == len(figures)


def test_report_refuses_a_run_folder_missing_a_file(
    run_folders: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    broken = tmp_path / "broken"
    shutil.copytree(run_folders[0], broken)
    (broken / "metrics.json").unlink()
    assert main(["report", str(broken), "-o", str(tmp_path / "r")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert err[0].startswith("estwork: error: run folder") and "broken" in err[0] and "metrics.json" in err[0]
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("damage", ["metrics_list", "metrics_text", "estimates_swapped"])
def test_report_names_a_damaged_file_of_a_run_folder(
    run_folders: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture[str], damage: str
) -> None:
    broken = tmp_path / "broken"
    shutil.copytree(run_folders[0], broken)
    if damage == "metrics_list":
        (broken / "metrics.json").write_text("[]")
    elif damage == "metrics_text":
        (broken / "metrics.json").write_text("{not json")
    else:
        shutil.copyfile(broken / "innovations.parquet", broken / "estimates.parquet")
    name = "estimates.parquet" if damage == "estimates_swapped" else "metrics.json"
    assert main(["report", str(broken), "-o", str(tmp_path / "r")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{name} is damaged or not estwork's" in err[0] and "broken" in err[0], err
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("name", ["estimates.parquet", "metrics.json"])
def test_report_refuses_a_run_folder_whose_file_was_changed_after_the_run(
    run_folders: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str
) -> None:
    edited = tmp_path / "edited"
    shutil.copytree(run_folders[0], edited)
    if name == "metrics.json":  # still a valid metrics.json, with a better number
        metrics = json.loads((edited / name).read_text())
        metrics["position_rmse_m"] /= 2
        (edited / name).write_text(json.dumps(metrics))
    else:  # still a valid estimates frame, every value NaN
        states = pd.read_parquet(edited / name)
        states.loc[:, :] = np.nan
        states.to_parquet(edited / name)
    assert main(["report", str(edited), "-o", str(tmp_path / "r")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{name} is not what the run wrote" in err[0] and "edited" in err[0], err
    assert "estwork replay" in err[0]
    assert not (tmp_path / "r").exists()


def test_report_refuses_a_run_folder_that_is_not_complete(
    run_folders: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    half = tmp_path / "half"
    shutil.copytree(run_folders[0], half)
    (half / MARKER).unlink()
    assert main(["report", str(half), "-o", str(tmp_path / "r")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "half" in err[0] and "not a complete run" in err[0]
    with pytest.raises(DataError, match="not a complete run"):
        write_report([half], tmp_path / "r2", title="x")


def test_report_defaults_to_reports_name(
    run_folders: list[Path],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["report", str(run_folders[1])]) == 0
    index = tmp_path / "reports" / run_folders[1].name / "index.html"
    assert index.is_file()
    assert str(Path("reports") / run_folders[1].name / "index.html") in capsys.readouterr().out
    assert main(["report", str(run_folders[1])]) == 1  # exists: --force needed
    assert main(["report", str(run_folders[1]), "--force"]) == 0
