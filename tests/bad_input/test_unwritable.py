"""An output on a file system that refuses new entries: one line naming it, for every command."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.bad_input.conftest import assert_one_error

PROC = Path("/proc")


@pytest.mark.skipif(not (PROC / "self").is_dir(), reason="needs Linux's /proc, where nothing can be created")
@pytest.mark.parametrize(
    "command",
    [
        ("replay", "LOG", "--filter", "eskf"),
        ("simulate", "t3_1_hover", "--duration", "1"),
        ("compare", "LOG", "--filters", "ekf", "--oosm", "naive"),
        ("tune", "LOG", "--filter", "ekf", "--oosm", "naive", "--params", "position_std"),
        ("calibrate", "LOG", "--filter", "ekf"),
    ],
)
def test_an_output_where_nothing_can_be_created_is_one_error(
    cli, tiny_bag: Path, command: tuple[str, ...]
) -> None:  # type: ignore[no-untyped-def]
    out = PROC / f"estwork-{command[0]}-output"
    words = [str(tiny_bag) if w == "LOG" else w for w in command]
    result = cli(*words, "-o", str(out), "--quiet")
    assert_one_error(result, 1, "/proc")
    assert not out.exists()
