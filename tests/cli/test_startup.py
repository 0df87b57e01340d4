"""The CLI starts fast: ``estwork --help`` and each command's options import none of the heavy libraries."""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import cast

import pytest

import estwork
from estwork.cli import COMMANDS, build_parser, chosen_command

HEAVY = ("pandas", "scipy", "matplotlib", "filterpy", "numba", "rosbags", "pyarrow")
"""Libraries that cost from a tenth of a second to seconds to import; none is needed to parse arguments."""

# sample and simulate list the writable formats in their --help, which asks the format registry
LIGHT_HELP = sorted(set(COMMANDS) - {"sample", "simulate"})

PROBE = """
import json, sys
from estwork.cli import main
try:
    main(sys.argv[1:])
except SystemExit:
    pass
print(json.dumps(sorted(m for m in {heavy!r} if m in sys.modules)), file=sys.stderr)
"""


def _heavy_imports(*argv: str, heavy: tuple[str, ...] = HEAVY) -> list[str]:
    """Those of ``heavy`` in ``sys.modules`` after ``estwork ARGV`` in a fresh interpreter."""
    env = dict(os.environ)
    root = str(Path(estwork.__file__).resolve().parents[1])
    env["PYTHONPATH"] = os.pathsep.join([root, env.get("PYTHONPATH", "")])
    proc = subprocess.run(
        [sys.executable, "-c", PROBE.format(heavy=heavy), *argv],
        capture_output=True,
        text=True,
        check=True,
        env=env,
    )
    loaded: list[str] = json.loads(proc.stderr.strip().splitlines()[-1])
    return loaded


def test_estwork_help_imports_none_of_pandas_scipy_matplotlib_filterpy_numba() -> None:
    assert _heavy_imports("--help") == []


@pytest.mark.parametrize("command", LIGHT_HELP)
def test_the_help_of_a_command_imports_no_heavy_library(command: str) -> None:
    assert _heavy_imports(command, "--help") == []


def test_simulate_imports_neither_scipy_linalg_nor_scipy_spatial(tmp_path: Path) -> None:
    """The flight's kernels need no linear algebra, its sensors only estwork.conventions' numpy."""
    out = tmp_path / "flight.bag"
    unneeded = ("scipy.linalg", "scipy.spatial", "scipy.signal", "filterpy", "matplotlib")
    loaded = _heavy_imports("simulate", "t3_2_wind", "--duration", "2", "-o", str(out), "-q", heavy=unneeded)
    assert out.is_file()
    assert loaded == []


def test_building_every_subcommands_options_imports_no_heavy_library() -> None:
    code = (
        "import sys; from estwork.cli import build_parser; build_parser(); "
        f"print([m for m in {HEAVY!r} if m in sys.modules])"
    )
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(Path(estwork.__file__).resolve().parents[1]), env.get("PYTHONPATH", "")]
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env)
    assert proc.stdout.strip() == "[]"


def test_the_command_is_found_after_the_global_flags_and_typos_find_none() -> None:
    assert chosen_command(["-v", "info", "x.bag"]) == "info"
    assert chosen_command(["--verbose", "replay", "--help"]) == "replay"
    assert chosen_command(["--help"]) is None
    assert chosen_command(["inof", "x.bag"]) is None
    assert chosen_command([]) is None


def test_a_parser_for_one_command_lists_every_command_but_adds_only_its_options() -> None:
    parser = build_parser(["info"])
    sub = next(a for a in parser._actions if a.dest == "command")
    choices = cast("dict[str, argparse.ArgumentParser]", sub.choices)
    assert set(choices) == set(COMMANDS)
    info_dests = {a.dest for a in choices["info"]._actions}
    assert {"log", "imu_topic", "quiet"} <= info_dests
    assert {a.dest for a in choices["replay"]._actions} == {"help"}


def test_the_cli_time_offset_limit_is_the_loaders() -> None:
    from estwork.cli.options import MAX_TIME_OFFSET_S
    from estwork.io.load import MAX_POSE_TIME_OFFSET_S

    assert MAX_TIME_OFFSET_S == MAX_POSE_TIME_OFFSET_S


def test_a_bad_format_choice_still_names_the_writable_formats(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from estwork.cli import main

    with pytest.raises(SystemExit):
        main(["sample", str(tmp_path / "x.bag"), "--format", "bogus"])
    err = capsys.readouterr().err
    assert "invalid choice: 'bogus'" in err and "'ros1'" in err and "'parquet'" in err


def test_the_cli_lever_arm_limit_is_the_tunings() -> None:
    from estwork.cli.options import MAX_LEVER_ARM_M
    from estwork.filters.tuning import MAX_LEVER_ARM_M as TUNING_LIMIT

    assert MAX_LEVER_ARM_M == TUNING_LIMIT
