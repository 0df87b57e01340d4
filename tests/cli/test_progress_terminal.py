"""Progress bars on a real pseudo-terminal, including one that reports no size; none on a pipe."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _run_on_a_terminal(args: list[str], *, size: tuple[int, int] | None) -> str:
    """``estwork ARGS`` with stderr on a new pseudo-terminal (of ``size`` columns × lines, or none)."""
    import fcntl
    import pty
    import struct
    import termios

    master, slave = pty.openpty()
    if size is not None:
        fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", size[1], size[0], 0, 0))
    chunks: list[bytes] = []

    def drain() -> None:
        while True:
            try:
                data = os.read(master, 4096)
            except OSError:
                return
            if not data:
                return
            chunks.append(data)

    reader = threading.Thread(target=drain, daemon=True)
    reader.start()
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run(
        [sys.executable, "-m", "estwork", *args],
        stdout=subprocess.DEVNULL,
        stderr=slave,
        cwd=ROOT,
        env=env,
        timeout=600,
        check=False,
    )
    os.close(slave)
    reader.join(timeout=10)
    os.close(master)
    assert done.returncode == 0
    return b"".join(chunks).decode(errors="replace")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="pseudo-terminals as Linux has them")
@pytest.mark.parametrize("size", [(100, 30), None], ids=["sized", "no size"])
def test_a_replay_on_a_terminal_shows_its_bar(tmp_path: Path, size: tuple[int, int] | None) -> None:
    bag = ROOT / "datasets" / "t3_1_hover.bag"
    args = ["replay", str(bag), "--filter", "ekf", "--oosm", "naive", "--backend", "filterpy"]
    text = _run_on_a_terminal([*args, "-o", str(tmp_path / "run"), "--no-cache"], size=size)
    assert "replay ekf/naive:" in text and "%|" in text, text[:500]


def test_a_replay_into_a_pipe_shows_no_bar(tmp_path: Path) -> None:
    bag = ROOT / "datasets" / "t3_1_hover.bag"
    args = ["replay", str(bag), "--filter", "ekf", "--oosm", "naive", "--backend", "filterpy"]
    done = subprocess.run(
        [sys.executable, "-m", "estwork", *args, "-o", str(tmp_path / "run"), "--no-cache"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        timeout=600,
        check=False,
    )
    assert done.returncode == 0
    assert "\r" not in done.stderr and "%|" not in done.stderr
