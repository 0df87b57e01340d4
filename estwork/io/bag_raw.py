"""Raw message payloads of selected topics, in bulk, from ROS 1 and ROS 2 bags.

rosbags yields one ``(connection, time, bytes)`` tuple per message.  Here the
same bytes are read a chunk at a time and returned, per chunk, as the chunk
buffer plus the offsets and lengths of the wanted payloads, so that
:mod:`estwork.io.rosmsg` can decode them with numpy:

- ROS 1: :class:`estwork.io.ros1.Ros1Bag`'s array index;
- ROS 2 MCAP: each chunk decompressed once and its records scanned;
- ROS 2 sqlite3: one query per topic, fetched in blocks.

Per-message compressed ROS 2 bags and unchunked MCAP go through rosbags' own
``messages()``.  The ROS 2 paths read rosbags' storage objects, which is why
rosbags is pinned to 0.11.
"""

from __future__ import annotations

import logging
import struct
import zlib
from collections import defaultdict
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from itertools import islice
from typing import Any

import numpy as np

from estwork.errors import DataError
from estwork.io.buffer import ByteViews
from estwork.io.ros1 import Ros1Bag
from estwork.typing import IntArray

__all__ = ["RawBatch", "ros1_batches", "ros2_batches"]

_LOG = logging.getLogger("estwork.io")

BLOCK_MESSAGES = 50_000
"""Messages per block on the paths that are not chunk-based."""


@dataclass(frozen=True, slots=True)
class RawBatch:
    """Payloads of one topic found in one chunk or block.

    Attributes:
        topic: Topic name.
        raw: Bytes that hold the payloads.
        starts: Offset of each payload in ``raw``, shape (N,).
        lengths: Length of each payload [bytes], shape (N,).
        t_recv_ns: Log time of each message [ns], shape (N,).
    """

    topic: str
    raw: bytes
    starts: IntArray
    lengths: IntArray
    t_recv_ns: IntArray


def _joined(topic: str, times: Sequence[int], payloads: Sequence[bytes]) -> RawBatch:
    lengths = np.fromiter((len(p) for p in payloads), dtype=np.int64, count=len(payloads))
    starts = np.zeros(len(payloads), dtype=np.int64)
    np.cumsum(lengths[:-1], out=starts[1:])
    return RawBatch(topic, b"".join(payloads), starts, lengths, np.asarray(times, dtype=np.int64))


# --------------------------------------------------------------------------- ROS 1

_OP_MSGDATA = b"op=\x02"
_OP_MSGDATA_U32 = int.from_bytes(_OP_MSGDATA, "little")


def ros1_batches(bag: Ros1Bag, topic_of: dict[int, str]) -> Iterator[RawBatch]:
    """Payloads of connections ``topic_of`` (id → topic), chunk by chunk."""
    for raw, found in bag.iter_chunks(list(topic_of)):
        for cid, idx in found.items():
            t_ns = idx["sec"].astype(np.int64) * 1_000_000_000 + idx["nsec"].astype(np.int64)
            yield _ros1_locate(raw, topic_of[cid], t_ns, idx["offset"].astype(np.int64), bag.where)


def _ros1_locate(raw: bytes, topic: str, t_ns: IntArray, offsets: IntArray, where: str) -> RawBatch:
    """Payload offsets of the records at ``offsets`` in one decompressed chunk."""
    size = len(raw)
    if (offsets + 8 > size).any():
        msg = f"{where}: the index of topic {topic!r} points past the end of a chunk; the bag is damaged."
        raise DataError(msg)
    views = ByteViews(raw)
    hlen = views.read("<u4", offsets).astype(np.int64)
    # A record is message data when its header holds the field op=0x02; an index entry may
    # point at connection records that precede the message, which are walked over below.
    is_msg = np.zeros(len(offsets), dtype=bool)
    for hl in np.unique(hlen).tolist():
        sel = np.flatnonzero(hlen == hl)
        if hl >= 64 or hl < 4 or int(offsets[sel].max()) + 4 + hl > size:
            continue
        head = views.read("u1", offsets[sel] + 4, hl).astype(np.uint32)
        window = head[:, :-3] | (head[:, 1:-2] << 8) | (head[:, 2:-1] << 16) | (head[:, 3:] << 24)
        is_msg[sel] = (window == _OP_MSGDATA_U32).any(axis=1)
    if not is_msg.all():
        offsets = offsets.copy()
        for i in np.flatnonzero(~is_msg).tolist():
            offsets[i], hlen[i] = _ros1_skip_to_message(raw, int(offsets[i]), topic, where)
    data_len_pos = offsets + 4 + hlen
    if (data_len_pos + 4 > size).any():
        msg = f"{where}: a message of topic {topic!r} runs past the end of its chunk; the bag is damaged."
        raise DataError(msg)
    lengths = views.read("<u4", data_len_pos).astype(np.int64)
    starts = data_len_pos + 4
    if (starts + lengths > size).any():
        msg = f"{where}: a message of topic {topic!r} runs past the end of its chunk; the bag is damaged."
        raise DataError(msg)
    return RawBatch(topic, raw, starts, lengths, t_ns)


def _ros1_skip_to_message(raw: bytes, pos: int, topic: str, where: str) -> tuple[int, int]:
    """Walk from ``pos`` over connection records to the next message record."""
    size = len(raw)
    while pos + 4 <= size:
        (hl,) = struct.unpack_from("<I", raw, pos)
        if _OP_MSGDATA in raw[pos + 4 : pos + 4 + hl]:
            return pos, hl
        if pos + 8 + hl > size:
            break
        (dl,) = struct.unpack_from("<I", raw, pos + 4 + hl)
        pos += 8 + hl + dl
    msg = f"{where}: no message record where the index of topic {topic!r} points; the bag is damaged."
    raise DataError(msg)


# --------------------------------------------------------------------------- ROS 2

_MCAP_HEAD = struct.Struct("<BQ")
_MCAP_MSG = struct.Struct("<HIQ")
_MCAP_OP_MESSAGE = 0x05
_MCAP_OP_MESSAGE_INDEX = 0x07
_MCAP_MSG_PREFIX = 9 + 22
"""Bytes of a message record before its payload: opcode, length, channel, sequence, two times."""
_MCAP_INDEX_ENTRY = np.dtype([("log_time", "<u8"), ("offset", "<u8")])


def _mcap(storage: Any, topic_of: dict[int, str]) -> Iterator[RawBatch]:
    """ROS 2 MCAP: decompress each chunk once and find its messages through the message index.

    Chunks without a usable message index (it is optional in MCAP) are scanned
    record by record.
    """
    from rosbags.rosbag2.storage_mcap import decompress

    bio = storage.bio
    wanted = set(topic_of)
    for chunk in storage.chunks:
        if chunk.channel_count and not any(chunk.channel_count.get(c, 0) for c in wanted):
            continue
        _ = bio.seek(chunk.chunk_start_offset + 9 + 24)
        (crc,) = struct.unpack("<I", bio.read(4))
        _ = bio.seek(chunk.chunk_start_offset + 9 + 40 + len(chunk.compression))
        raw = decompress(bio.read(chunk.compressed_size), chunk.compression, chunk.uncompressed_size, crc)
        if crc and zlib.crc32(raw) != crc:  # a CRC of 0 means "not computed" (MCAP spec)
            msg = (
                f"{storage.path}: the MCAP chunk at byte {chunk.chunk_start_offset} fails its CRC check; "
                "the file is damaged: re-record or re-copy it"
            )
            raise DataError(msg)
        index = _mcap_message_index(bio, chunk, wanted)
        found = _mcap_indexed(raw, index) if index is not None else None
        if found is None:
            _LOG.debug(
                "%s: MCAP chunk at offset %d has no usable message index; scanning its records",
                storage.path,
                chunk.chunk_start_offset,
            )
            found = _mcap_scan(raw, wanted, f"{storage.path} (chunk at byte {chunk.chunk_start_offset})")
        for channel, (starts, lengths, times) in found.items():
            yield RawBatch(topic_of[channel], raw, starts, lengths, times)


def _mcap_message_index(bio: Any, chunk: Any, wanted: set[int]) -> dict[int, IntArray] | None:
    """Record offsets (into the decompressed chunk) of the wanted channels, from the message index.

    Returns:
        Sorted offsets per channel, or None when the chunk has no index or it is inconsistent.
    """
    offsets: dict[int, int] = chunk.message_index_offsets
    if not offsets:
        return None
    start = chunk.chunk_start_offset + chunk.chunk_length
    _ = bio.seek(start)
    data = bio.read(chunk.message_index_length)
    out: dict[int, IntArray] = {}
    for channel, file_pos in offsets.items():
        if channel not in wanted:
            continue
        rel = file_pos - start
        if rel < 0 or rel + 15 > len(data):
            return None
        op, _length = _MCAP_HEAD.unpack_from(data, rel)
        ch, nbytes = struct.unpack_from("<HI", data, rel + 9)
        if op != _MCAP_OP_MESSAGE_INDEX or ch != channel or nbytes % 16 or rel + 15 + nbytes > len(data):
            return None
        entries = np.frombuffer(data, dtype=_MCAP_INDEX_ENTRY, count=nbytes // 16, offset=rel + 15)
        out[channel] = np.sort(entries["offset"].astype(np.int64))
    return out


def _mcap_indexed(
    raw: bytes, index: dict[int, IntArray]
) -> dict[int, tuple[IntArray, IntArray, IntArray]] | None:
    """Payload positions, lengths and log times at the indexed record offsets, checked in bulk.

    Returns:
        ``(starts, lengths, t_recv_ns)`` per channel in chunk order, or None when some
        offset does not point at a message record of its channel.
    """
    views = ByteViews(raw)
    size = len(raw)
    found: dict[int, tuple[IntArray, IntArray, IntArray]] = {}
    for channel, offsets in index.items():
        if not len(offsets):
            continue
        if offsets[0] < 0 or offsets[-1] + _MCAP_MSG_PREFIX > size:
            return None
        op = views.read("u1", offsets)
        length = views.read("<u8", offsets + 1).astype(np.int64)
        ch = views.read("<u2", offsets + 9)
        ok = (op == _MCAP_OP_MESSAGE) & (ch == channel) & (length >= 22) & (offsets + 9 + length <= size)
        if not ok.all():
            return None
        t_recv_ns = views.read("<u8", offsets + 15).astype(np.int64)
        found[channel] = (offsets + _MCAP_MSG_PREFIX, length - 22, t_recv_ns)
    return found


def _mcap_scan(
    raw: bytes, wanted: set[int], where: str
) -> dict[int, tuple[IntArray, IntArray, IntArray]]:
    """Payload positions, lengths and log times of the wanted channels, record by record.

    Args:
        raw: The decompressed chunk.
        wanted: Channel ids to collect.
        where: File and chunk, for the message of a damaged chunk.
    """
    lists: dict[int, tuple[list[int], list[int], list[int]]] = defaultdict(lambda: ([], [], []))
    pos, size = 0, len(raw)
    head, body = _MCAP_HEAD.unpack_from, _MCAP_MSG.unpack_from
    while pos + 9 <= size:
        op, length = head(raw, pos)
        if op == _MCAP_OP_MESSAGE:
            channel, _seq, log_time = body(raw, pos + 9)
            if channel in wanted:
                starts, lengths, times = lists[channel]
                starts.append(pos + _MCAP_MSG_PREFIX)
                lengths.append(length - 22)
                times.append(log_time)
        pos += 9 + length
    if pos != size:
        msg = f"{where}: an MCAP chunk ends inside a record; the file is damaged: re-record or re-copy it"
        raise DataError(msg)
    return {
        channel: (
            np.asarray(starts, dtype=np.int64),
            np.asarray(lengths, dtype=np.int64),
            np.asarray(times, dtype=np.int64),
        )
        for channel, (starts, lengths, times) in lists.items()
    }


def _sqlite(storage: Any, topic_of: dict[int, str]) -> Iterator[RawBatch]:
    """ROS 2 sqlite3: one ordered query per topic, in blocks."""
    for cid, topic in topic_of.items():
        cur = storage.dbconn.execute(
            "SELECT timestamp, data FROM messages WHERE topic_id = ? ORDER BY timestamp", (cid,)
        )
        rows = iter(cur)
        while block := list(islice(rows, BLOCK_MESSAGES)):
            yield _joined(topic, [r[0] for r in block], [bytes(r[1]) for r in block])


def _generic(reader: Any, connections: Sequence[Any]) -> Iterator[RawBatch]:
    """Fallback through rosbags' ``messages()``, in blocks per topic."""
    pending: dict[str, tuple[list[int], list[bytes]]] = defaultdict(lambda: ([], []))
    for conn, t_ns, raw in reader.messages(connections=connections):
        times, payloads = pending[conn.topic]
        times.append(t_ns)
        payloads.append(bytes(raw))
        if len(times) >= BLOCK_MESSAGES:
            yield _joined(conn.topic, times, payloads)
            pending[conn.topic] = ([], [])
    for topic, (times, payloads) in pending.items():
        if times:
            yield _joined(topic, times, payloads)


def ros2_batches(reader: Any, connections: Sequence[Any]) -> Iterator[RawBatch]:
    """Payloads of ``connections`` from an open ROS 2 ``AnyReader``."""
    from rosbags.rosbag2.storage_mcap import McapReader
    from rosbags.rosbag2.storage_sqlite3 import Sqlite3Reader

    by_owner: dict[int, tuple[Any, list[Any]]] = {}
    for conn in connections:
        by_owner.setdefault(id(conn.owner), (conn.owner, []))[1].append(conn)
    for owner, conns in by_owner.values():
        storages = list(getattr(owner, "storages", [owner]))
        metadata = getattr(owner, "metadata", None)
        per_message = getattr(metadata, "compression_mode", None) == "message"
        fast = not per_message and all(
            (isinstance(s, McapReader) and s.chunks) or isinstance(s, Sqlite3Reader) for s in storages
        )
        if not fast:
            yield from _generic(reader, conns)
            continue
        wanted = {(c.topic, c.msgtype) for c in conns}
        for storage in storages:
            topic_of = {c.id: c.topic for c in storage.connections if (c.topic, c.msgtype) in wanted}
            if topic_of and isinstance(storage, McapReader):
                yield from _mcap(storage, topic_of)
            elif topic_of:
                yield from _sqlite(storage, topic_of)
