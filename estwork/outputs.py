"""Where estwork writes: checked before the work, replaced only when estwork's own, atomically.

Every output folder estwork writes (a run, a compare, a report, a tune, a bag folder) carries a
marker file, :data:`MARKER`, that names its kind and says that it is complete.  The rules:

- An output path is checked before any work starts (:func:`check_output`): it must not be an
  input, lie inside an input folder, or contain an input; its parent must be a folder that can be
  written; an existing output is refused without ``force``.
- ``force`` replaces only what estwork wrote: a folder with a marker, or a file whose content is a
  format estwork writes (checked by the caller through ``recognise``).  Anything else is refused.
- Replacement is atomic (:func:`atomic_dir`, :func:`atomic_file`): the new output is written
  into a temporary sibling and renamed over the old one, so an interruption leaves the old output
  or the new one, never neither and never a mix.
- What :func:`check_output` found is checked again just before that rename (:func:`commit`): an
  output that appeared meanwhile (another program, another estwork writing the same path) or
  that is no longer estwork's own is left alone, and the finished result is set aside beside it
  (``NAME.estwork-PID``) with an error that says where.
- A temporary sibling (:func:`scratch_dir`, :func:`scratch_file`) is named after its output and
  the process that writes it (``.NAME.tmp-OWNER-PID-XXXX``, OWNER a digest of the host, its boot
  and its process namespace); one left by a process that was killed outright (``kill -9``, out of
  memory) is removed the next time estwork writes that output on the same machine.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import functools
import json
import os
import re
import shutil
import tempfile
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from estwork import __version__
from estwork.errors import OutputError

__all__ = [
    "MARKER",
    "atomic_dir",
    "atomic_file",
    "check_output",
    "commit",
    "forget_claims",
    "is_complete",
    "read_marker",
    "scratch_dir",
    "scratch_file",
    "write_atomic_text",
]

MARKER = ".estwork.json"
"""Name of the marker file in every folder estwork writes."""


def read_marker(path: Path) -> dict[str, Any] | None:
    """The marker of an estwork output folder, or None when ``path`` has none (or a broken one)."""
    try:
        data = json.loads((path / MARKER).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def is_complete(path: Path, kind: str | None = None) -> bool:
    """Whether ``path`` is a complete estwork output folder (of ``kind``, when given)."""
    marker = read_marker(path)
    if marker is None or marker.get("complete") is not True:
        return False
    return kind is None or marker.get("kind") == kind


def _display(path: Path) -> str:
    return repr(os.fsdecode(path))


def _overlaps(out: Path, inputs: Iterable[Path]) -> str | None:
    """Why ``out`` may not be written next to these inputs, or None."""
    for given in inputs:
        inp = Path(os.path.abspath(given))
        real = inp.resolve() if inp.exists() else inp
        for candidate in {inp, real}:
            if out == candidate:
                return f"it is the input {_display(given)}"
            if candidate in out.parents:
                return f"it lies inside the input {_display(given)} (inputs are never modified)"
            if out in candidate.parents:
                return f"it contains the input {_display(given)}"
    return None


def check_output(
    path: Path,
    *,
    inputs: Iterable[Path] = (),
    force: bool = False,
    kind: str,
    recognise: Callable[[Path], bool] | None = None,
    exists_hint: str = "pass --force to replace it (only outputs estwork wrote are replaced)",
) -> None:
    """Refuse an output path before the work starts.

    Args:
        path: The output (a folder for run-like outputs, a file or folder for logs).
        inputs: Paths the command reads; the output may not be one, lie in one, or contain one.
        force: Whether an existing output may be replaced.
        kind: What is written (``run``, ``compare``, ``report``, ``log`` …), for the messages
            and for recognising an existing folder through its marker.
        recognise: For outputs without a marker (a bag file or folder), tells whether an
            existing ``path`` is one estwork wrote (:func:`estwork.io.bag_owner.written_by_estwork`).
        exists_hint: What to do about an existing output when ``force`` is False (a command
            without ``--force`` says what it does instead).

    Raises:
        OutputError: The path is unusable; the message says why and what to do.
    """
    out = Path(os.path.abspath(path))
    shown = _display(path)
    why = _overlaps(out, inputs)
    if why is None and out.exists():
        why = _overlaps(out.resolve(), inputs)
    if why is not None:
        msg = f"output {shown} is not allowed: {why}; choose an output outside the inputs"
        raise OutputError(msg)
    if out == Path(out.anchor) or out == Path.cwd() or out in Path.cwd().parents:
        msg = f"output {shown} is the current folder or one above it; name a new folder for the {kind}"
        raise OutputError(msg)
    parent = out.parent
    while not parent.exists():
        if parent.is_symlink() or parent == parent.parent:
            break
        parent = parent.parent
    if not parent.is_dir():
        msg = f"output {shown} cannot be created: {_display(parent)} is not a folder"
        raise OutputError(msg)
    if not os.access(parent, os.W_OK | os.X_OK):
        msg = f"output {shown} cannot be created: {_display(parent)} is not writable"
        raise OutputError(msg)
    if not (out.exists() or out.is_symlink()):
        _CLAIMS[out] = _Claim(existed=False, kind=kind, recognise=recognise)
        return
    refusal = _not_replaceable(out, shown, kind, recognise)
    if refusal is not None:  # said whether or not --force was given: it would not help
        raise OutputError(refusal)
    if not force:
        msg = f"output {shown} exists; {exists_hint}"
        raise OutputError(msg)
    _CLAIMS[out] = _Claim(existed=True, kind=kind, recognise=recognise)


@dataclass(frozen=True, slots=True)
class _Claim:
    """What :func:`check_output` found at an output path: whether something was there (to replace)."""

    existed: bool
    kind: str
    recognise: Callable[[Path], bool] | None


_CLAIMS: dict[Path, _Claim] = {}
"""Outputs this process checked and has not written yet, by absolute path (:func:`commit`
checks them again); :func:`forget_claims` ends a command's."""


def forget_claims() -> None:
    """Drop what :func:`check_output` recorded (a command has ended: its checks no longer hold)."""
    _CLAIMS.clear()


def commit(tmp: Path, out: Path, replace: Callable[[Path, Path], None]) -> None:
    """Put the finished ``tmp`` at ``out`` with ``replace(tmp, out)``, if ``out`` is still what
    :func:`check_output` found: absent, or estwork's own output of that kind.

    Otherwise (it appeared, or was replaced by something else, while the work ran) ``out`` is
    left as it is and ``tmp`` is renamed to a free ``NAME.estwork-PID[-K][.SUFFIX]`` beside it.
    An output :func:`check_output` did not see is put in place as before.

    Raises:
        OutputError: ``out`` changed; the message names where the result is.
    """
    out = Path(os.path.abspath(out))
    claim = _CLAIMS.get(out)
    refusal = None
    if claim is not None and (out.exists() or out.is_symlink()):
        shown = _display(out)
        if not claim.existed:
            refusal = f"output {shown} appeared while this command ran and estwork did not put it there"
        else:
            refusal = _not_replaceable(out, shown, claim.kind, claim.recognise)
    if refusal is None:
        replace(tmp, out)
        _CLAIMS.pop(out, None)  # written: what is there now is this command's own
        return
    kept = _set_aside(tmp, out)
    msg = f"{refusal}; it is left as it is, and the finished result is in {_display(kept)}"
    raise OutputError(msg)


def _set_aside(tmp: Path, out: Path) -> Path:
    """Rename ``tmp`` to a free visible sibling of ``out`` named after this process."""
    suffix = out.suffix if not tmp.is_dir() else ""
    base = out.name[: len(out.name) - len(suffix)] if suffix else out.name
    k = 0
    while True:
        tag = f"estwork-{os.getpid()}" + (f"-{k}" if k else "")
        candidate = out.with_name(f"{base}.{tag}{suffix}")
        if not (candidate.exists() or candidate.is_symlink()):
            os.rename(tmp, candidate)
            return candidate
        k += 1


def _not_replaceable(
    out: Path, shown: str, kind: str, recognise: Callable[[Path], bool] | None
) -> str | None:
    """Why the existing output ``out`` is not estwork's own ``kind`` (never replaced), or None."""
    never = "estwork never replaces it: remove it yourself or choose another path"
    if out.is_symlink():
        return f"output {shown} is a symbolic link; {never}"
    if out.is_dir():
        marker = read_marker(out)
        if marker is None and recognise is not None and recognise(out):
            return None  # a folder output without a marker that carries estwork's own mark (a ROS 2 bag)
        if marker is None and (out / MARKER).exists():
            return (
                f"output {shown} exists and its {MARKER} cannot be read (damaged or not estwork's); {never}"
            )
        if marker is None:
            return f"output {shown} exists and is a folder estwork did not write (no {MARKER}); {never}"
        if marker.get("kind") not in (kind, None):
            article = "an" if kind[:1] in "aeiou" else "a"
            held = marker.get("kind")
            return f"output {shown} holds an estwork {held}, not {article} {kind}; choose another path"
        return None
    if recognise is None or not recognise(out):
        return f"output {shown} exists and is a file estwork did not write; {never}"
    return None


def _marker_text(kind: str, extra: dict[str, Any] | None) -> str:
    body = {"kind": kind, "complete": True, "estwork": __version__, **(extra or {})}
    return json.dumps(body, indent=1, sort_keys=True) + "\n"


_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths in one step (Linux ``renameat2(RENAME_EXCHANGE)``); False where unsupported."""
    name = ctypes.util.find_library("c")
    if name is None:
        return False
    try:
        libc = ctypes.CDLL(name, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    renameat2.restype = ctypes.c_int
    done = renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE)
    return bool(done == 0)


def replace_dir(tmp: Path, out: Path) -> None:
    """Put the finished folder ``tmp`` at ``out``, replacing what is there in one step where possible."""
    if not (out.exists() or out.is_symlink()):
        os.rename(tmp, out)
        return
    if out.is_dir() and not out.is_symlink() and _exchange(tmp, out):
        shutil.rmtree(tmp, ignore_errors=True)  # tmp now holds the old output
        return
    old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=out.parent))
    old.rmdir()
    os.rename(out, old)
    os.rename(tmp, out)
    if old.is_dir():
        shutil.rmtree(old, ignore_errors=True)
    else:
        old.unlink()


@functools.cache
def _owner() -> str:
    """8 hex digits naming this machine's boot and process namespace: where a process id means one process."""
    import hashlib
    import socket

    parts = [socket.gethostname()]
    with contextlib.suppress(OSError):
        parts.append(Path("/proc/sys/kernel/random/boot_id").read_text(encoding="ascii").strip())
    with contextlib.suppress(OSError):
        parts.append(str(os.stat("/proc/self/ns/pid").st_ino))
    return hashlib.sha256("\0".join(parts).encode()).hexdigest()[:8]


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True  # another user's process, or no way to tell: keep its files
    return True


def _sweep(out: Path, tag: str) -> None:
    """Remove ``out``'s temporary siblings of kind ``tag`` whose writer on this machine has died."""
    pattern = re.compile(rf"\.{re.escape(out.name)}\.{re.escape(tag)}-{_owner()}-(\d+)-")
    try:
        siblings = list(out.parent.iterdir())
    except OSError:
        return
    for path in siblings:
        m = pattern.match(path.name)
        if m is None or _alive(int(m.group(1))):
            continue
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path, ignore_errors=True)
        else:
            with contextlib.suppress(OSError):
                path.unlink()


def scratch_dir(out: Path, tag: str = "tmp") -> Path:
    """A new empty hidden folder beside ``out`` for work in progress on it (the caller removes it).

    Named ``.NAME.TAG-OWNER-PID-XXXX``; first removes the ones of that tag that a dead process
    on this machine left (see the module's notes).
    """
    _sweep(out, tag)
    try:
        path = Path(tempfile.mkdtemp(prefix=f".{out.name}.{tag}-{_owner()}-{os.getpid()}-", dir=out.parent))
    except OSError as err:
        raise _cannot_write(out, err) from None
    os.chmod(path, 0o777 & ~_umask())  # mkdtemp makes it private; the output gets the usual mode
    return path


def scratch_file(out: Path, tag: str = "tmp") -> Path:
    """:func:`scratch_dir` for a file: a new empty hidden file beside ``out``."""
    _sweep(out, tag)
    try:
        fd, name = tempfile.mkstemp(prefix=f".{out.name}.{tag}-{_owner()}-{os.getpid()}-", dir=out.parent)
    except OSError as err:
        raise _cannot_write(out, err) from None
    os.close(fd)
    os.chmod(name, 0o666 & ~_umask())  # mkstemp makes it private; the output gets the usual mode
    return Path(name)


def _cannot_write(out: Path, err: OSError) -> OutputError:
    """The one line for an output whose folder refuses new entries (a read-only or virtual file system)."""
    why = err.strerror or type(err).__name__
    return OutputError(
        f"output {_display(out)} cannot be written: {why} in {_display(out.parent)}; choose another place"
    )


def make_parent(out: Path) -> None:
    """Create the folders above ``out``.

    Raises:
        OutputError: They cannot be created (the message names the output and why).
    """
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise _cannot_write(out, err) from None


def _umask() -> int:
    """The process's umask, read without changing it (Linux), else by setting and restoring it."""
    with contextlib.suppress(OSError, ValueError):
        for line in Path("/proc/self/status").read_text(encoding="ascii").splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_dir(path: Path, kind: str, *, marker: dict[str, Any] | None = None) -> Iterator[Path]:
    """Write a folder atomically: yields a temporary sibling, renamed over ``path`` on success.

    The marker (:data:`MARKER`, ``complete: true``) is written last, inside the temporary folder,
    just before the rename; on any exception (Ctrl-C included) the temporary folder is removed
    and ``path`` keeps what it held before.

    Args:
        path: The folder to produce.
        kind: Its kind, recorded in the marker.
        marker: More fields for the marker (e.g. the command line).

    Yields:
        The temporary folder to fill.
    """
    out = Path(os.path.abspath(path))
    make_parent(out)
    tmp = scratch_dir(out)
    try:
        yield tmp
        (tmp / MARKER).write_text(_marker_text(kind, marker), encoding="utf-8")
        commit(tmp, out, replace_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


@contextlib.contextmanager
def atomic_file(path: Path) -> Iterator[Path]:
    """Write a file atomically: yields a temporary sibling path, renamed over ``path`` on success."""
    out = Path(os.path.abspath(path))
    make_parent(out)
    tmp = scratch_file(out)
    try:
        yield tmp
        commit(tmp, out, os.replace)
    except BaseException:
        if tmp.is_dir():
            shutil.rmtree(tmp, ignore_errors=True)
        else:
            tmp.unlink(missing_ok=True)
        raise


def write_atomic_text(path: Path, text: str) -> None:
    """Write a text file atomically (UTF-8)."""
    with atomic_file(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
