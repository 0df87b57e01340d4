"""The collector around a command's imports: off and then frozen in a one-command process only."""

from __future__ import annotations

import argparse
import gc
import hashlib
import os
import subprocess
import sys
from pathlib import Path

import estwork
from estwork.cli import main
from estwork.cli.libraries import loading_libraries


def test_in_process_the_collector_is_left_as_it_was() -> None:
    frozen = gc.get_freeze_count()
    with loading_libraries(argparse.Namespace(own_process=False)):
        assert gc.isenabled()
    with loading_libraries(argparse.Namespace()):  # options built by hand
        assert gc.isenabled()
    assert gc.isenabled()
    assert gc.get_freeze_count() == frozen


_OWN_PROCESS = """
import argparse, gc
from estwork.cli.libraries import loading_libraries

with loading_libraries(argparse.Namespace(own_process=True)):
    during = gc.isenabled()
    kept = [[] for _ in range(1000)]
print(during, gc.isenabled(), gc.get_freeze_count() >= 1000)
"""


def _env() -> dict[str, str]:
    env = dict(os.environ)
    root = str(Path(estwork.__file__).resolve().parents[1])
    env["PYTHONPATH"] = os.pathsep.join([root, env.get("PYTHONPATH", "")])
    return env


def test_in_its_own_process_the_imports_run_without_collections_and_stay_frozen() -> None:
    out = subprocess.run(
        [sys.executable, "-c", _OWN_PROCESS], capture_output=True, text=True, check=True, env=_env()
    )
    assert out.stdout.split() == ["False", "True", "True"]


def test_simulate_writes_the_same_bytes_in_its_own_process_and_in_process(tmp_path: Path) -> None:
    own, here = tmp_path / "own.bag", tmp_path / "here.bag"
    words = ["simulate", "t3_2_wind", "--duration", "3", "-q"]
    code = "import sys; from estwork.cli import main; sys.exit(main())"
    subprocess.run([sys.executable, "-c", code, *words, "-o", str(own)], check=True, env=_env())
    assert main([*words, "-o", str(here)]) == 0
    assert gc.isenabled()
    assert hashlib.sha256(own.read_bytes()).digest() == hashlib.sha256(here.read_bytes()).digest()
