"""Report sections of a tune and of flights, their place in a report, and the palette PNGs."""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest
from PIL import Image

from estwork.errors import DataError
from estwork.replay.rundir import RunFolder, read_run
from estwork.report.build import ReportSection, write_report
from estwork.report.panels import DPI, STRATEGY_HATCH, comparison_bars, figure_png
from estwork.report.sections import flight_section, tune_section


def _tune_folder(path: Path) -> Path:
    path.mkdir()
    fit = {
        "command": "estwork tune recorded.bag --filter eskf --oosm reprocess -o t",
        "filter": "eskf",
        "oosm": "reprocess",
        "fit": {"neg_loglik_start": -100.0, "neg_loglik": -120.5, "iterations": 7, "evaluations": 30},
        "parameters": [
            {
                "field": "process.accel_noise_density_mps2_per_rthz",
                "start": 0.002,
                "fitted": 0.005,
                "factor": 1.4,
            },
            {"field": "process.gyro_bias_rw_radps2_per_rthz", "start": 2e-5, "fitted": 2e-6, "factor": 640.0},
        ],
        "logs": {
            "/data/figure8.bag": {
                "start": {"position_rmse_m": 0.0121, "loglik": 100.0},
                "fitted": {"position_rmse_m": 0.0108, "loglik": 120.5},
            }
        },
    }
    (path / "fit.json").write_text(json.dumps(fit))
    (path / "figures").mkdir()
    (path / "figures" / "loglik_profile.png").write_bytes(b"\x89PNG fake")
    return path


def test_the_tune_section_sets_each_fitted_value_beside_the_reference(tmp_path: Path) -> None:
    ref = tmp_path / "sim.toml"
    ref.write_text(
        "[process]\naccel_noise_density_mps2_per_rthz = 4.0e-3\ngyro_bias_rw_radps2_per_rthz = 4e-5\n"
    )
    section = tune_section(
        _tune_folder(tmp_path / "tune"),
        reference=ref,
        reference_run={"position_rmse_m": 0.01083, "loglik": 119.25},
        command="estwork tune datasets/figure8.bag --filter eskf --oosm reprocess -o demo/tune",
    )
    assert section.html.startswith("<section id=tuning>")
    assert "estwork tune datasets/figure8.bag" in section.html  # the command as given, not as recorded
    rows = [line for line in section.markdown.splitlines() if line.startswith("| process.")]
    accel, gyro = (r.split(" | ") for r in rows)
    assert accel[1:3] == ["0.002", "0.005"] and accel[-1].rstrip(" |") == f"{0.005 / 4e-3:.2f}"
    assert "not determined by this log" in gyro[3] and gyro[-1].rstrip(" |") == f"{2e-6 / 4e-5:.2f}"
    assert "| figure8: fitted by tune | 0.0108 |" in section.markdown
    assert "| reference tuning (sim.toml) | 0.01083 |" in section.markdown and "119.2" in section.markdown
    assert set(section.pngs) == {"tune_loglik_profile.png"}  # the NIS figure is absent: skipped
    assert "figures/tune_loglik_profile.png" in section.markdown


def test_a_tune_folder_without_fit_json_is_named(tmp_path: Path) -> None:
    (tmp_path / "tune").mkdir()
    with pytest.raises(DataError, match=r"fit\.json"):
        tune_section(tmp_path / "tune")


def _flight(path: Path, scenario: str, oosm: str, scores: tuple[float, float, float]) -> Path:
    path.mkdir(parents=True)
    keys = ("settling_time_s", "position_rms_m", "angular_velocity_rms_radps")
    metrics = {
        "scenario": scenario,
        **dict(zip(keys, scores, strict=True)),
        "seed_scores": {
            "settling_time_s": 4.63,
            "position_rms_m": 0.031,
            "angular_velocity_rms_radps": 0.041,
        },
        "estimation": {"position_rmse_m": 0.0101},
    }
    (path / "metrics.json").write_text(json.dumps(metrics))
    (path / "config.toml").write_text(
        f'command = "estwork fly {scenario} -o x"\nscenario = "{scenario}"\nfilter = "ekf"\noosm = "{oosm}"\n'
    )
    return path


def test_the_flight_section_bolds_what_beats_the_seed_team(tmp_path: Path) -> None:
    a = _flight(tmp_path / "f" / "a", "t3_2_wind", "reprocess", (2.04, 0.0268, 0.0322))
    b = _flight(tmp_path / "f" / "b", "t3_2_wind", "naive", (3.61, 0.0335, 0.0500))
    section = flight_section([a, b], commands=["estwork fly t3_2_wind --oosm reprocess -o demo/flights/a"])
    md = section.markdown
    assert md.count("(seed team)") == 1  # one row of the seed team's per scenario
    assert "| t3_2_wind | ekf/reprocess | **2.04** | **0.0268** | **0.0322** | 0.0101 |" in md
    assert "| t3_2_wind | ekf/naive | **3.61** | 0.0335 | 0.05 | 0.0101 |" in md
    assert "<b>0.0268</b>" in section.html and "<b>0.0335</b>" not in section.html
    assert "estwork fly t3_2_wind --oosm reprocess -o demo/flights/a" in section.html
    assert "estwork fly t3_2_wind -o x" in section.html  # the second falls back to the recorded command


def test_a_flight_folder_with_a_damaged_metrics_file_is_named(tmp_path: Path) -> None:
    bad = _flight(tmp_path / "bad", "t3_1_hover", "naive", (1.0, 0.01, 0.01))
    (bad / "metrics.json").write_text("{not json")
    with pytest.raises(DataError, match=r"bad.*metrics\.json"):
        flight_section([bad])


def test_sections_sit_between_the_comparison_and_the_runs(run_folders: list[Path], tmp_path: Path) -> None:
    extra = ReportSection(
        "<section id=extra><h2>Extra</h2></section>", "## Extra\n\ntext", {"extra.png": b"x"}
    )
    index = write_report(run_folders, tmp_path / "rep", title="T", sections=[extra], intro="What & why.")
    page = index.read_text(encoding="utf-8")
    assert page.index("id=comparison") < page.index("id=extra") < page.index("<h2>Runs</h2>")
    assert "<p>What &amp; why.</p>" in page
    md = (tmp_path / "rep" / "index.md").read_text(encoding="utf-8")
    assert md.index("## Comparison") < md.index("## Extra") < md.index("## Runs")
    assert (tmp_path / "rep" / "figures" / "extra.png").read_bytes() == b"x"
    clash = ReportSection("", "", {"compare_metrics.png": b"x"})
    with pytest.raises(ValueError, match=r"compare_metrics\.png"):
        write_report(run_folders, tmp_path / "rep2", title="T", sections=[clash])


def test_figure_png_is_a_palette_image_that_looks_like_the_figure() -> None:
    fig, ax = plt.subplots(figsize=(4, 3))
    t = np.linspace(0, 10, 500)
    ax.fill_between(t, -1 - 0.1 * t, 1 + 0.1 * t, alpha=0.3, label="±3σ")
    ax.plot(t, np.sin(t), label="error")
    ax.legend()
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI)
    rgba = np.asarray(Image.open(io.BytesIO(buf.getvalue())).convert("RGB"), dtype=np.float64)
    png = figure_png(fig, tight=False)
    with Image.open(io.BytesIO(png)) as image:
        assert image.mode == "P"
        rgb = np.asarray(image.convert("RGB"), dtype=np.float64)
    assert rgb.shape == rgba.shape
    assert np.abs(rgb - rgba).mean() < 1.0  # of 255: the palette is visually the same
    assert len(png) < len(buf.getvalue())


def test_the_bars_name_each_strategy_by_its_hatch(run_folders: list[Path]) -> None:
    runs = [read_run(p) for p in run_folders]  # eskf/reprocess and ekf/naive
    (fig,) = comparison_bars(runs, [("position_rmse_m", "pos. RMSE [m]")])
    assert "naive plain" in fig.caption and "reprocess hatched /" in fig.caption
    assert STRATEGY_HATCH["reprocess"] == "//" and STRATEGY_HATCH["naive"] is None
    assert len(set(STRATEGY_HATCH.values())) == len(STRATEGY_HATCH)  # every strategy its own hatch


def _grid_run(filt: str, oosm: str, position_std_m: float, rmse_m: float) -> RunFolder:
    """A compare job's run read back, as far as the bars need it (no estimates)."""
    params = {"log": "/data/f.bag", "filter": filt, "config": "default", "oosm": oosm}
    params["measurement.position_std_m"] = position_std_m
    return RunFolder(
        path=Path("jobs") / f"{filt}-{oosm}-{position_std_m}",
        config={"log": "/data/f.bag", "filter": filt, "oosm": oosm, "params": params},
        metrics={"filter": filt, "oosm": oosm, "position_rmse_m": rmse_m},
        states=pd.DataFrame(),
        innovations=pd.DataFrame(),
        filtered=None,
        truth_at=None,
        marker={},
    )


def test_the_bars_of_a_grid_compare_show_every_grid_point(monkeypatch: pytest.MonkeyPatch) -> None:
    from matplotlib.axes import Axes

    drawn: list[float] = []
    ticks: list[str] = []
    bar, set_xticks = Axes.bar, Axes.set_xticks

    def record_bar(self: Axes, x: Any, height: Any, *args: Any, **kw: Any) -> Any:
        drawn.extend(float(h) for h in np.atleast_1d(height) if np.isfinite(h))
        return bar(self, x, height, *args, **kw)

    def record_ticks(self: Axes, positions: Any, labels: Any = None, **kw: Any) -> Any:
        ticks.extend(str(t) for t in labels or ())
        return set_xticks(self, positions, labels, **kw)

    monkeypatch.setattr(Axes, "bar", record_bar)
    monkeypatch.setattr(Axes, "set_xticks", record_ticks)
    runs = [
        _grid_run(filt, oosm, std, rmse)
        for (filt, oosm), base in ((("ekf", "naive"), 0.08), (("eskf", "reprocess"), 0.01))
        for std, rmse in ((0.005, base + 0.001), (0.01, base + 0.002), (0.02, base + 0.003))
    ]
    (fig,) = comparison_bars(runs, [("position_rmse_m", "pos. RMSE [m]")])
    assert sorted(drawn) == sorted(r.metrics["position_rmse_m"] for r in runs)  # one bar per run
    assert [t for t in ticks if t] == ["0.005", "0.01", "0.02"]  # a group per grid point, in order
    assert "measurement.position_std_m" in fig.caption
