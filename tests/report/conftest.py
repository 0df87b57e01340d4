"""Run folders for the report tests: a compensated and an online-only run of one small flight."""

from __future__ import annotations

from pathlib import Path

import pytest

from estwork.cli import main
from estwork.io import Log, save


@pytest.fixture(scope="session")
def run_folders(flight: Log, tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """``eskf/reprocess`` (with compensated estimates) and ``ekf/naive`` on the 10 s flight."""
    base = tmp_path_factory.mktemp("runs")
    bag = save(flight, base / "flight.bag", format="ros1")
    out = []
    for filt, oosm in (("eskf", "reprocess"), ("ekf", "naive")):
        run = base / f"{filt}-{oosm}"
        argv = ["replay", str(bag), "--filter", filt, "--oosm", oosm, "--init", "truth", "-o", str(run), "-q"]
        assert main(argv) == 0
        out.append(run)
    return out


@pytest.fixture(scope="session")
def single_report(run_folders: list[Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The report of the eskf/reprocess run; returns its index.html."""
    from estwork.report.build import write_report

    return write_report(run_folders[:1], tmp_path_factory.mktemp("rep") / "one", title="One run")


@pytest.fixture(scope="session")
def compare_report(run_folders: list[Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The report of both runs; returns its index.html."""
    from estwork.report.build import write_report

    return write_report(run_folders, tmp_path_factory.mktemp("rep") / "two", title="Two runs")
