"""A lean ROS 1 (v2.0) bag index: connections, chunks and per-message offsets as arrays.

rosbags' reader builds one Python object per message while opening a bag; for
hour-long bags that dominates both the load time and the memory.  This reader
reads the same index records into numpy arrays (12 bytes a message) and hands
chunk buffers to the bulk decoder.  rosbags stays the reference and the
fallback for anything unusual.

Decompressed chunks are kept for the rest of the process, up to
:data:`CHUNK_MEMO_BYTES`, keyed by a digest of their compressed bytes: a bag read
twice in one command (``estwork info``: the stream list, then the selected streams)
is decompressed once.
"""

from __future__ import annotations

import bz2
import hashlib
import struct
from collections import OrderedDict
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import numpy as np

from estwork.errors import DataError

__all__ = ["CHUNK_MEMO_BYTES", "Ros1Bag", "Ros1Chunk", "Ros1Connection"]

CHUNK_MEMO_BYTES = 32 << 20
"""Most decompressed chunk bytes kept per process (the least recently used go first)."""

_MAGIC = b"#ROSBAG V2.0\n"
_OP_MSGDATA, _OP_BAGHEADER, _OP_INDEX, _OP_CHUNK, _OP_CHUNKINFO, _OP_CONNECTION = 2, 3, 4, 5, 6, 7
_INDEX_DTYPE = np.dtype([("sec", "<u4"), ("nsec", "<u4"), ("offset", "<u4")])


@dataclass(frozen=True, slots=True)
class Ros1Connection:
    """A connection record.

    Attributes:
        id: Connection id.
        topic: Topic name.
        msgtype: ROS 2 style type name (``sensor_msgs/msg/Imu``).
    """

    id: int
    topic: str
    msgtype: str


@dataclass(frozen=True, slots=True)
class Ros1Chunk:
    """A chunk and the index of the messages in it.

    Attributes:
        data_pos: File offset of the chunk's (possibly compressed) data.
        data_size: Size of that data [bytes].
        compression: ``none``, ``bz2`` or ``lz4``.
        index: Per connection id, (time, offset) of each message, dtype sec/nsec/offset.
    """

    data_pos: int
    data_size: int
    compression: str
    index: dict[int, np.ndarray]


class _ChunkMemo:
    """Decompressed chunks by (compression, digest of the compressed bytes), least recently used first."""

    def __init__(self, max_bytes: int) -> None:
        self.max_bytes = max_bytes
        self._chunks: OrderedDict[tuple[str, bytes], bytes] = OrderedDict()
        self._bytes = 0

    @staticmethod
    def key(compression: str, data: bytes) -> tuple[str, bytes]:
        return compression, hashlib.blake2b(data, digest_size=16).digest()

    def get(self, key: tuple[str, bytes]) -> bytes | None:
        out = self._chunks.get(key)
        if out is not None:
            self._chunks.move_to_end(key)
        return out

    def put(self, key: tuple[str, bytes], chunk: bytes) -> None:
        if len(chunk) > self.max_bytes or key in self._chunks:
            return
        self._chunks[key] = chunk
        self._bytes += len(chunk)
        while self._bytes > self.max_bytes:
            _, old = self._chunks.popitem(last=False)
            self._bytes -= len(old)


_MEMO = _ChunkMemo(CHUNK_MEMO_BYTES)


def _msgtype(name: str) -> str:
    pkg, _, rest = name.partition("/")
    return f"{pkg}/msg/{rest}" if "/msg/" not in name else name


class Ros1Bag:
    """An opened ROS 1 bag's index (the file stays open while in use).

    Raises:
        DataError: The file is not a v2.0 bag, is unindexed or truncated, or its
            index is damaged.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self.where = str(path)
        self.bio: BinaryIO = path.open("rb")
        try:
            self.connections, self.chunks = self._read_index()
        except (struct.error, UnicodeDecodeError, ValueError, KeyError) as err:
            self.bio.close()
            msg = (
                f"Cannot read bag {self.where!r}: its index is damaged ({err}). Re-record it or "
                "run `rosbag reindex` on it."
            )
            raise DataError(msg) from None
        except DataError:
            self.bio.close()
            raise

    def close(self) -> None:
        """Close the file."""
        self.bio.close()

    def __enter__(self) -> Ros1Bag:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ index

    def _header(self) -> dict[str, bytes]:
        raw = self.bio.read(4)
        if len(raw) < 4:
            msg = "unexpected end of file"
            raise ValueError(msg)
        (size,) = struct.unpack("<I", raw)
        data = self.bio.read(size)
        if len(data) < size:
            msg = "unexpected end of file in a record header"
            raise ValueError(msg)
        fields: dict[str, bytes] = {}
        pos = 0
        while pos < size:
            (flen,) = struct.unpack_from("<I", data, pos)
            name, _, value = data[pos + 4 : pos + 4 + flen].partition(b"=")
            fields[name.decode()] = value
            pos += 4 + flen
        return fields

    def _data(self) -> bytes:
        (size,) = struct.unpack("<I", self.bio.read(4))
        data = self.bio.read(size)
        if len(data) < size:
            msg = "unexpected end of file in record data"
            raise ValueError(msg)
        return data

    def _read_index(self) -> tuple[dict[int, Ros1Connection], list[Ros1Chunk]]:
        size = self.path.stat().st_size
        if self.bio.read(len(_MAGIC)) != _MAGIC:
            msg = f"{self.where!r} is not a ROS 1 v2.0 bag (wrong magic line)."
            raise DataError(msg)
        head = self._header()
        if head.get("op") != bytes([_OP_BAGHEADER]):
            msg = "first record is not a bag header"
            raise ValueError(msg)
        index_pos = struct.unpack("<Q", head["index_pos"])[0]
        conn_count = struct.unpack("<I", head["conn_count"])[0]
        chunk_count = struct.unpack("<I", head["chunk_count"])[0]
        if index_pos == 0 or index_pos >= size:
            msg = (
                f"Bag {self.where!r} has no index (index position {index_pos}, file size {size}): "
                "the recording was interrupted or the file is truncated. Run `rosbag reindex` "
                "on a copy, or re-record."
            )
            raise DataError(msg)
        self.bio.seek(index_pos)
        connections: dict[int, Ros1Connection] = {}
        for _ in range(conn_count):
            h = self._header()
            d = self._data()
            cid = struct.unpack("<I", h["conn"])[0]
            fields = _fields(d)
            connections[cid] = Ros1Connection(cid, h["topic"].decode(), _msgtype(fields["type"]))
        chunk_pos: list[tuple[int, int]] = []
        for _ in range(chunk_count):
            h = self._header()
            d = self._data()
            pos = struct.unpack("<Q", h["chunk_pos"])[0]
            count = struct.unpack("<I", h["count"])[0]
            chunk_pos.append((pos, count))
            del d
        chunks = []
        for pos, n_conns in chunk_pos:
            self.bio.seek(pos)
            h = self._header()
            if h.get("op") != bytes([_OP_CHUNK]):
                msg = f"no chunk record at offset {pos}"
                raise ValueError(msg)
            (data_size,) = struct.unpack("<I", self.bio.read(4))
            data_pos = self.bio.tell()
            self.bio.seek(data_size, 1)
            index: dict[int, np.ndarray] = {}
            for _ in range(n_conns):
                ih = self._header()
                cid = struct.unpack("<I", ih["conn"])[0]
                raw = self._data()
                index[cid] = np.frombuffer(raw, dtype=_INDEX_DTYPE)
            chunks.append(Ros1Chunk(data_pos, data_size, h["compression"].decode(), index))
        if chunks and chunks[-1].data_pos + chunks[-1].data_size > size:
            msg = f"Bag {self.where!r} is truncated: its last chunk runs past the end of the file."
            raise DataError(msg)
        return connections, chunks

    # ------------------------------------------------------------------ data

    def counts(self) -> dict[int, int]:
        """Messages per connection id."""
        out = dict.fromkeys(self.connections, 0)
        for chunk in self.chunks:
            for cid, idx in chunk.index.items():
                out[cid] = out.get(cid, 0) + len(idx)
        return out

    def chunk_data(self, chunk: Ros1Chunk) -> bytes:
        """The decompressed bytes of a chunk."""
        self.bio.seek(chunk.data_pos)
        data = self.bio.read(chunk.data_size)
        if chunk.compression == "none":
            return data
        key = _MEMO.key(chunk.compression, data)
        out = _MEMO.get(key)
        if out is None:
            out = self._decompress(chunk.compression, data)
            _MEMO.put(key, out)
        return out

    def _decompress(self, compression: str, data: bytes) -> bytes:
        if compression not in ("bz2", "lz4"):
            msg = f"Bag {self.where!r} uses chunk compression {compression!r}, which is not supported."
            raise DataError(msg)
        try:
            if compression == "bz2":
                return bz2.decompress(data)
            from lz4.frame import decompress

            return bytes(decompress(data))
        except (OSError, ValueError, EOFError, RuntimeError) as err:  # what bz2 and lz4 raise
            msg = (
                f"Bag {self.where!r} has a damaged {compression} chunk ({err}); the file is corrupt: "
                "copy it again from its source"
            )
            raise DataError(msg) from None

    def iter_chunks(self, conn_ids: Sequence[int]) -> Iterator[tuple[bytes, dict[int, np.ndarray]]]:
        """Decompressed chunks holding any of ``conn_ids``, with their index entries."""
        wanted = set(conn_ids)
        for chunk in self.chunks:
            found = {cid: idx for cid, idx in chunk.index.items() if cid in wanted and len(idx)}
            if found:
                yield self.chunk_data(chunk), found


def _fields(data: bytes) -> dict[str, str]:
    out: dict[str, str] = {}
    pos = 0
    while pos < len(data):
        (flen,) = struct.unpack_from("<I", data, pos)
        name, _, value = data[pos + 4 : pos + 4 + flen].partition(b"=")
        out[name.decode()] = value.decode("utf-8", "replace")
        pos += 4 + flen
    return out
