"""``estwork fly --seeds N``: an interrupted run keeps its finished seeds; the same command reuses them."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from estwork.cli import main
from estwork.outputs import is_complete
from estwork.sim import closed_loop

REAL_FLY: Callable[..., Any] = closed_loop.fly
"""The simulator's flight, before any test wraps it."""

ARGV = ["fly", "t3_1_hover", "--on-truth", "--duration", "10", "--seed", "3", "--seeds", "3", "--quiet"]


def _counting(monkeypatch: pytest.MonkeyPatch, *, interrupt_at: int | None = None) -> list[int]:
    """Count the flights flown; raise KeyboardInterrupt (Ctrl-C) when flight ``interrupt_at`` starts."""
    flown: list[int] = []

    def fly(sc: Any, *args: Any, **kwargs: Any) -> Any:
        if interrupt_at is not None and len(flown) + 1 == interrupt_at:
            raise KeyboardInterrupt
        flown.append(sc.seed)
        return REAL_FLY(sc, *args, **kwargs)

    monkeypatch.setattr(closed_loop, "fly", fly)
    return flown


def _scores(out: Path) -> dict[str, Any]:
    doc = json.loads((out / "metrics.json").read_text(encoding="utf-8"))
    return {k: doc[k] for k in ("seeds", "scores", "per_seed")}


def test_an_interrupted_seeds_run_keeps_the_finished_seeds_and_the_rerun_flies_only_the_rest(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "s3"
    partial = tmp_path / "s3.partial"
    flown = _counting(monkeypatch, interrupt_at=3)
    assert main([*ARGV, "-o", str(out)]) == 130
    assert flown == [3, 4]
    assert not out.exists()
    assert is_complete(partial / "seed-3", "flight") and is_complete(partial / "seed-4", "flight")

    flown = _counting(monkeypatch)
    assert main([*ARGV, "-o", str(out)]) == 0
    assert flown == [5]  # seeds 3 and 4 reused
    assert not partial.exists()
    assert all(is_complete(out / f"seed-{s}", "flight") for s in (3, 4, 5))

    whole = tmp_path / "whole"
    flown = _counting(monkeypatch)
    assert main([*ARGV, "-o", str(whole)]) == 0
    assert flown == [3, 4, 5]
    assert _scores(out) == _scores(whole)  # resuming gives what one uninterrupted run gives


def test_finished_seeds_are_flown_again_when_an_input_changed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "s3"
    gains = tmp_path / "gains.toml"
    gains.write_text("[controller]\nc_x = 3.0\n", encoding="utf-8")
    argv = [*ARGV[:-2], "2", "--quiet", "--controller", str(gains), "-o", str(out)]  # --seeds 2
    _counting(monkeypatch, interrupt_at=2)
    assert main(argv) == 130

    gains.write_text("[controller]\nc_x = 2.5\n", encoding="utf-8")  # same path, other gains
    flown = _counting(monkeypatch)
    assert main(argv) == 0
    assert flown == [3, 4]
    config = (out / "seed-3" / "config.toml").read_text(encoding="utf-8")
    assert "c_x = 2.5" in config


def test_a_foreign_folder_where_the_finished_seeds_go_is_refused(tmp_path: Path) -> None:
    (tmp_path / "s3.partial").mkdir()
    assert main([*ARGV, "-o", str(tmp_path / "s3")]) == 1
    assert not (tmp_path / "s3").exists()


def test_an_interrupt_while_the_seeds_are_put_together_loses_none(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Ctrl-C after the last seed, while OUT is being written: OUT.partial still holds every seed."""
    from estwork.cli import fly as fly_cli

    out = tmp_path / "s3"
    real_link = fly_cli._link_seeds

    def link_then_interrupt(*args: Any) -> None:
        real_link(*args)
        raise KeyboardInterrupt

    monkeypatch.setattr(fly_cli, "_link_seeds", link_then_interrupt)
    _counting(monkeypatch)
    assert main([*ARGV, "-o", str(out)]) == 130
    assert not out.exists()
    partial = tmp_path / "s3.partial"
    assert all(is_complete(partial / f"seed-{s}", "flight") for s in (3, 4, 5))

    monkeypatch.setattr(fly_cli, "_link_seeds", real_link)
    flown = _counting(monkeypatch)
    assert main([*ARGV, "-o", str(out)]) == 0
    assert flown == []  # all three reused
    assert all(is_complete(out / f"seed-{s}", "flight") for s in (3, 4, 5)) and not partial.exists()


def test_force_flies_every_seed_again(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "s3"
    _counting(monkeypatch, interrupt_at=3)
    assert main([*ARGV, "-o", str(out)]) == 130
    flown = _counting(monkeypatch)
    assert main([*ARGV, "-o", str(out), "--force"]) == 0
    assert flown == [3, 4, 5]


def test_a_file_of_the_users_in_the_partial_folder_is_refused_not_deleted(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "s3"
    _counting(monkeypatch, interrupt_at=2)
    assert main([*ARGV, "-o", str(out)]) == 130
    mine = tmp_path / "s3.partial" / "mine.txt"
    mine.write_text("keep me", encoding="utf-8")
    assert main([*ARGV, "-o", str(out)]) == 1
    assert mine.read_text(encoding="utf-8") == "keep me" and not out.exists()
