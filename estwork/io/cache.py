"""Parquet cache of decoded logs, keyed by the input's path, size, mtime and content.

The content part of the key is a fingerprint: SHA-256 over the first and last
MiB and 32 evenly spaced 64 KiB blocks of every file, so that checking the cache
costs milliseconds even for hour-long bags (the full SHA-256 is computed on the
first load and kept in ``LogMeta.sha256``).  The cache lives in
``$ESTWORK_CACHE_DIR`` (default ``$XDG_CACHE_HOME/estwork`` or
``~/.cache/estwork``); each entry is a Log folder written atomically, so an
interrupted load never leaves a half entry behind.  Small JSON documents (what
``estwork info`` prints) sit beside the entries under the same kind of key.

Keys and JSON documents need neither pandas nor the decoders (the Parquet entries
import them when read or written), so that a cached ``estwork info`` starts fast.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from estwork.io.log import Log

__all__ = [
    "cache_dir",
    "cache_get",
    "cache_get_json",
    "cache_key",
    "cache_put",
    "cache_put_json",
    "content_fingerprint",
    "content_sha256",
]

SCHEMA_VERSION = 1


def cache_dir() -> Path:
    """Folder of the cache."""
    if env := os.environ.get("ESTWORK_CACHE_DIR"):
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "estwork"


def _files(path: Path) -> list[Path]:
    if path.is_dir():
        return sorted(p for p in path.rglob("*") if p.is_file())
    return [path]


def content_sha256(path: Path) -> str:
    """SHA-256 of a file, or of a folder's files (names and contents, sorted)."""
    h = hashlib.sha256()
    for f in _files(path):
        if path.is_dir():
            h.update(os.fsencode(f.relative_to(path)) + b"\0")  # fsencode: non-UTF-8 names too
        with f.open("rb") as fh:
            for block in iter(lambda: fh.read(1 << 22), b""):
                h.update(block)
    return h.hexdigest()


def content_fingerprint(path: Path) -> str:
    """SHA-256 of sampled blocks of a file or folder (see the module docstring)."""
    h = hashlib.sha256()
    edge, block, samples = 1 << 20, 1 << 16, 32
    for f in _files(path):
        size = f.stat().st_size
        h.update(os.fsencode(f.name) + f":{size}".encode())
        with f.open("rb") as fh:
            if size <= 2 * edge + samples * block:
                h.update(fh.read())
                continue
            h.update(fh.read(edge))
            for k in range(samples):
                fh.seek(edge + (size - 2 * edge - block) * k // (samples - 1))
                h.update(fh.read(block))
            fh.seek(size - edge)
            h.update(fh.read(edge))
    return h.hexdigest()


def cache_key(path: Path, options: dict[str, Any]) -> str:
    """Key of one load: resolved path, sizes and mtimes, content fingerprint and options."""
    stats = [(str(f), f.stat().st_size, f.stat().st_mtime_ns) for f in _files(path)]
    doc = {
        "path": os.fsencode(path.resolve()).hex(),
        "stats": stats,
        "content": content_fingerprint(path),
        "options": options,
        "schema": SCHEMA_VERSION,
    }
    text = json.dumps(doc, sort_keys=True, default=str)
    return hashlib.sha256(text.encode("utf-8", "surrogateescape")).hexdigest()[:32]


def cache_get(key: str) -> tuple[Log, list[str]] | None:
    """The cached Log and the warnings its first load gave, or None on a miss."""
    entry = cache_dir() / key
    if not (entry / "meta.json").is_file():
        return None
    from estwork.io.table import read_log_dir

    try:
        log, doc = read_log_dir(entry)
    except Exception:
        return None
    return log, [str(w) for w in doc.get("warnings", [])]


def cache_put(key: str, log: Log, warnings: list[str]) -> None:
    """Store a Log; a cache that cannot be written is skipped silently."""
    from estwork.io.table import write_log_dir

    root = cache_dir()
    try:
        root.mkdir(parents=True, exist_ok=True)
        write_log_dir(log, root / key, {"warnings": warnings})
    except OSError:
        return


def cache_get_json(key: str) -> dict[str, Any] | None:
    """A small cached document (``estwork info``'s stream list and summary), or None on a miss."""
    try:
        doc = json.loads((cache_dir() / f"{key}.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) else None


def cache_put_json(key: str, doc: dict[str, Any]) -> None:
    """Store a small document atomically; a cache that cannot be written is skipped silently."""
    root = cache_dir()
    try:
        root.mkdir(parents=True, exist_ok=True)
        tmp = root / f".{key}.{os.getpid()}.json.tmp"
        tmp.write_text(json.dumps(doc), encoding="utf-8")
        os.replace(tmp, root / f"{key}.json")
    except OSError:
        return
