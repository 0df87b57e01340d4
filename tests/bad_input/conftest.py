"""Fixtures of the bad-input suite: one tiny log per session, the CLI run in-process."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest

from estwork.cli import main
from estwork.io import save
from estwork.sim.kinematic import SyntheticSpec, synthetic_log
from tests.conftest import sha256_tree


@dataclass(frozen=True)
class Outcome:
    """What one CLI call did."""

    code: int
    out: str
    err: str

    @property
    def error_lines(self) -> list[str]:
        return [ln for ln in self.err.splitlines() if ln.startswith("estwork") and ": error:" in ln]

    @property
    def warnings(self) -> list[str]:
        return [ln for ln in self.err.splitlines() if ln.startswith("estwork: warning:")]


@pytest.fixture(scope="session")
def tiny_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 2 s synthetic flight as a ROS 1 bag (IMU with orientation, delayed pose, truth)."""
    log = synthetic_log(SyntheticSpec(duration_s=2.0), seed=3)
    return save(log, tmp_path_factory.mktemp("tiny") / "tiny.bag", format="ros1")


@pytest.fixture
def cli(capsys: pytest.CaptureFixture[str]):  # type: ignore[no-untyped-def]
    """Run ``estwork ARGS`` in-process; argparse's exit becomes the exit code."""

    def run(*args: str) -> Outcome:
        try:
            code = main(list(args))
        except SystemExit as exc:  # argparse usage errors
            code = int(exc.code) if isinstance(exc.code, int) else 2
        out, err = capsys.readouterr()
        assert "Traceback" not in err, err
        return Outcome(code, out, err)

    return run


def assert_one_error(result: Outcome, code: int, *needles: str) -> str:
    """Exactly one error line, the exit code, and every needle in the line."""
    assert result.code == code, (result.code, result.err)
    lines = result.error_lines
    assert len(lines) == 1, result.err
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


__all__ = ["Outcome", "assert_one_error", "sha256_tree"]
