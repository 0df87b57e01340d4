"""estwork commands run as child processes beside the caller's own work (``estwork demo``'s tune and flights).

:class:`SideRunner` starts each command as ``python -m estwork ARGS`` in a given folder, in a
few lanes (threads that take the next command from one queue), keeps each command's exit
code, last stderr line and warnings, and stops them all when asked (or when a signal ended one):
plain child processes, so that a child killed by a signal (Ctrl-C and SIGTERM reach the whole
process group) never leaves a lock held the way a ``multiprocessing.Pool`` worker can, which
makes its ``terminate`` hang.  A child ends (as if stopped) when the process that started it
ends, however it ended (:mod:`estwork.lifetime`; Linux).
"""

from __future__ import annotations

import queue
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from estwork import lifetime

__all__ = ["SideRunner"]


class SideRunner:
    """Run estwork commands in ``cwd``, ``lanes`` at once, in the order given.

    Args:
        commands: ``(name, argv)`` per command; ``argv`` without the program name.
        cwd: Folder the commands run in (their relative ``-o`` paths land there).
        lanes: Commands run at once (each lane takes the next command when its last one ends).
    """

    def __init__(self, commands: Sequence[tuple[str, Sequence[str]]], cwd: Path, *, lanes: int = 2) -> None:
        self.cwd = Path(cwd)
        self.results: dict[str, tuple[int, str]] = {}
        self.warnings: list[str] = []  # the commands' ``estwork: warning:`` lines, in order, once each
        self._queue: queue.SimpleQueue[tuple[str, Sequence[str]]] = queue.SimpleQueue()
        for command in commands:
            self._queue.put(command)
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._procs: list[subprocess.Popen[str]] = []
        n = max(1, min(lanes, len(commands)))
        self._threads = [threading.Thread(target=self._lane, daemon=True) for _ in range(n)]
        for t in self._threads:
            t.start()

    def _lane(self) -> None:
        while True:
            with self._lock:
                if self._stop.is_set():
                    return
                try:
                    name, argv = self._queue.get_nowait()
                except queue.Empty:
                    return
                proc = subprocess.Popen(
                    [sys.executable, "-m", "estwork", *argv],
                    cwd=self.cwd,
                    stdin=subprocess.DEVNULL,
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.PIPE,
                    text=True,
                    errors="replace",
                    env=lifetime.child_environment(),  # it ends when this process does, even by kill -9
                )
                self._procs.append(proc)
            _, err = proc.communicate()
            lines = [line for line in err.splitlines() if line.strip()]
            with self._lock:
                self.results[name] = (proc.returncode, lines[-1] if lines else "")
                self.warnings += [
                    w for w in lines if w.startswith("estwork: warning:") and w not in self.warnings
                ]
                if proc.returncode in (130, 143) or proc.returncode < 0:  # interrupted: start nothing more
                    self._stop.set()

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
