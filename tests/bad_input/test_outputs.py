"""Outputs of sample and simulate: checked before the work, --force only on estwork's own, atomic."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import pytest

from estwork.io import save
from estwork.io.save import LOG_MARKER
from estwork.outputs import MARKER
from estwork.sim.kinematic import SyntheticSpec, synthetic_log
from tests.bad_input.conftest import assert_one_error
from tests.conftest import sha256_tree


def test_the_log_marker_is_the_output_marker() -> None:
    assert LOG_MARKER == MARKER


def test_sample_refuses_an_existing_output_without_force(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "s.bag"
    out.write_bytes(b"precious")
    result = cli("sample", str(out), "--duration", "1")
    assert_one_error(result, 1, "exists", "--force")
    assert out.read_bytes() == b"precious"


def test_sample_force_refuses_a_file_estwork_did_not_write(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "s.bag"
    out.write_bytes(b"precious")
    result = cli("sample", str(out), "--duration", "1", "--force")
    assert_one_error(result, 1, "did not write")
    assert out.read_bytes() == b"precious"


def test_sample_force_refuses_a_foreign_folder(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "folder"
    out.mkdir()
    (out / "thesis.tex").write_text("years of work")
    result = cli("sample", str(out), "--duration", "1", "--force")
    assert_one_error(result, 1, "did not write")
    assert (out / "thesis.tex").read_text() == "years of work"


def test_sample_force_refuses_the_current_folder(
    cli, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.chdir(tmp_path)
    (tmp_path / "keep.txt").write_text("x")
    result = cli("sample", ".", "--duration", "1", "--force")
    assert_one_error(result, 1, "current folder")
    assert (tmp_path / "keep.txt").exists()


def test_sample_under_a_file_is_refused_before_the_work(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    (tmp_path / "plain").write_text("x")
    result = cli("sample", str(tmp_path / "plain" / "s.bag"), "--duration", "1")
    assert_one_error(result, 1, "not a folder")


@pytest.mark.parametrize("command", ["sample", "simulate t3_1_hover -o"])
def test_an_output_suffix_that_names_no_format_is_refused(cli, tmp_path: Path, command: str) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "flight.txt"  # without the check: a ROS 2 bag folder named flight.txt
    result = cli(*command.split(), str(out), "--duration", "1")
    assert_one_error(result, 1, "flight.txt", "flight.bag, flight.mcap or flight/", "--format")
    assert not out.exists()
    assert cli(*command.split(), str(out), "--duration", "1", "--format", "ros2", "--quiet").code == 0
    assert (out / "metadata.yaml").is_file()  # asked for by name: a ROS 2 bag folder


def test_simulate_may_not_overwrite_its_scenario(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    scenario = tmp_path / "sc.toml"
    scenario.write_text('name = "x"\n')
    before = sha256_tree(scenario)
    result = cli("simulate", str(scenario), "-o", str(scenario), "--force")
    assert_one_error(result, 1, "is the input")
    assert sha256_tree(scenario) == before


@pytest.mark.parametrize(("name", "fmt"), [("s.bag", "ros1"), ("s_ros2", "ros2")])
def test_sample_force_replaces_its_own_output(cli, tmp_path: Path, name: str, fmt: str) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / name
    assert cli("sample", str(out), "--duration", "1").code == 0
    first = sha256_tree(out)
    assert cli("sample", str(out), "--duration", "1", "--seed", "5", "--force").code == 0
    assert sha256_tree(out) != first
    leftovers = [p.name for p in tmp_path.iterdir() if p.name != name]
    assert leftovers == []


def test_save_overwrite_keeps_the_old_output_when_the_write_fails(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from estwork.io import formats

    log = synthetic_log(SyntheticSpec(duration_s=1.0), seed=0)
    out = save(log, tmp_path / "s.bag", format="ros1")
    before = sha256_tree(out)

    def broken(*args: object) -> None:
        raise KeyboardInterrupt

    fmt = formats.FORMATS["ros1"]
    monkeypatch.setitem(formats.FORMATS, "ros1", dataclasses.replace(fmt, write=broken))
    with pytest.raises(KeyboardInterrupt):
        save(log, out, format="ros1", overwrite=True)
    assert sha256_tree(out) == before
    assert sorted(os.listdir(tmp_path)) == ["s.bag"]
