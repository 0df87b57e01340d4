"""Typed reads at arbitrary byte positions of one buffer, in bulk, without per-item Python work."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.lib.stride_tricks import as_strided

from estwork.typing import IntArray

__all__ = ["ByteViews"]


class ByteViews:
    """Gathers of fixed-size values from a byte buffer at many (unaligned) positions.

    A read of ``count`` values of ``dtype`` at N positions copies N windows of
    ``count * itemsize`` bytes through one overlapping strided view of the
    buffer (row ``i`` is ``raw[i : i + width]``) and reinterprets them: one
    numpy gather, whatever the alignment of each position.

    Attributes:
        raw: The buffer.
        size: Its length [bytes].
    """

    def __init__(self, raw: bytes | memoryview) -> None:
        self.raw = raw
        self.size = len(raw)
        self._bytes = np.frombuffer(raw, dtype=np.uint8)
        self._windows: dict[int, np.ndarray[Any, np.dtype[np.uint8]]] = {}

    def _window(self, width: int) -> np.ndarray[Any, np.dtype[np.uint8]]:
        if width not in self._windows:
            rows = max(self.size - width + 1, 0)
            self._windows[width] = as_strided(
                self._bytes, shape=(rows, width), strides=(1, 1), writeable=False
            )
        return self._windows[width]

    def read(self, dtype: str, pos: IntArray, count: int = 1) -> np.ndarray[Any, Any]:
        """Values of ``dtype`` at byte positions ``pos`` (and the ``count - 1`` after each).

        Args:
            dtype: numpy type string with explicit byte order (``<f8``, ``<u4``, ``u1``).
            pos: Byte offset of the first value of each row, shape (N,).
            count: Consecutive values per row.

        Returns:
            Shape (N,) for ``count == 1``, else (N, count).

        Raises:
            IndexError: A position lies too close to the end of the buffer.
        """
        dt = np.dtype(dtype)
        width = dt.itemsize * count
        rows = self._window(width)[np.asarray(pos, dtype=np.int64)]
        values = rows.view(dt).reshape(len(rows), count)
        return values[:, 0] if count == 1 else values

    def strings(self, pos: IntArray, length: IntArray) -> list[str]:
        """Distinct strings ``raw[pos : pos + length]`` (NULs stripped), first-seen order.

        Args:
            pos: Byte offset of each string, shape (N,).
            length: Byte length of each string, shape (N,).

        Returns:
            The distinct decoded strings (UTF-8, undecodable bytes replaced).
        """
        seen: dict[bytes, None] = {}
        for n in np.unique(length).tolist():
            sel = np.flatnonzero(length == n)
            if n == 0:
                seen[b""] = None
                continue
            rows = self.read("u1", pos[sel], n)
            for row in np.unique(rows.view(f"V{n}").reshape(-1)):
                seen[bytes(row)] = None
        return list(dict.fromkeys(b.rstrip(b"\0").decode("utf-8", "replace") for b in seen))
