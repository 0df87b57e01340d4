"""estwork commands run as child processes beside the caller's own work (``estwork demo``'s tune and flights).

:class:`SideRunner` starts each command as ``python -m estwork ARGS`` in a given folder, in a
few lanes (threads, each running its commands one after the other), keeps each command's exit
code and last stderr line, and stops them all when asked: plain child processes, so that a
child killed by a signal (Ctrl-C and SIGTERM reach the whole process group) never leaves a
lock held the way a ``multiprocessing.Pool`` worker can, which makes its ``terminate`` hang.
"""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path

__all__ = ["SideRunner"]


class SideRunner:
    """Run estwork commands in ``cwd`` in ``lanes`` parallel lanes (command ``k`` in lane ``k % lanes``).

    Args:
        commands: ``(name, argv)`` per command; ``argv`` without the program name.
        cwd: Folder the commands run in (their relative ``-o`` paths land there).
        lanes: Commands run at once.
    """

    def __init__(self, commands: Sequence[tuple[str, Sequence[str]]], cwd: Path, *, lanes: int = 2) -> None:
        self.cwd = Path(cwd)
        self.results: dict[str, tuple[int, str]] = {}
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._procs: list[subprocess.Popen[str]] = []
        n = max(1, min(lanes, len(commands)))
        self._threads = [
            threading.Thread(target=self._lane, args=(list(commands[k::n]),), daemon=True) for k in range(n)
        ]
        for t in self._threads:
            t.start()

    def _lane(self, commands: list[tuple[str, Sequence[str]]]) -> None:
        for name, argv in commands:
            with self._lock:
                if self._stop.is_set():
                    return
                proc = subprocess.Popen(
                    [sys.executable, "-m", "estwork", *argv],
                    cwd=self.cwd,
                    stdin=subprocess.DEVNULL,
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.PIPE,
                    text=True,
                    errors="replace",
                )
                self._procs.append(proc)
            _, err = proc.communicate()
            lines = [line for line in err.splitlines() if line.strip()]
            self.results[name] = (proc.returncode, lines[-1] if lines else "")

    @property
    def done(self) -> int:
        """Commands finished so far."""
        return len(self.results)

    def wait(self, on_progress: Callable[[int], None] | None = None) -> dict[str, tuple[int, str]]:
        """Wait for every command; ``on_progress(n)`` is told of each ``n`` newly finished.

        Returns:
            Name → (exit code, last stderr line) of every command that ran.
        """
        seen = 0
        while any(t.is_alive() for t in self._threads):
            time.sleep(0.1)
            if on_progress is not None and self.done > seen:
                on_progress(self.done - seen)
                seen = self.done
        if on_progress is not None and self.done > seen:
            on_progress(self.done - seen)
        return dict(self.results)

    def stop(self, grace_s: float = 5.0) -> None:
        """Start nothing more; end the running commands (SIGTERM, then SIGKILL after ``grace_s``)."""
        with self._lock:
            self._stop.set()
            procs = list(self._procs)
        for proc in procs:
            if proc.poll() is None:
                proc.terminate()
        deadline = time.monotonic() + grace_s
        for proc in procs:
            try:
                proc.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        for t in self._threads:
            t.join(timeout=grace_s)
