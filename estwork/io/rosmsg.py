"""Bulk codec for the fixed-layout ROS messages estwork reads and writes.

Every supported message is a ``std_msgs/Header``, optionally a ``child_frame_id``
string, then a run of float64 fields.  For a given pair of string lengths the
byte layout is fixed, so a whole topic decodes with numpy views over the
concatenated payloads instead of one Python object per message.  ROS 1
serialisation is packed little-endian; CDR (ROS 2) adds a 4-byte encapsulation
header and aligns each primitive to its size, counted from after that header.

:func:`floats_from_message` does the same through rosbags' message objects; it is
the fallback for anything the bulk path does not cover (big-endian CDR, damaged
layouts) and, with the message builders in the tests, the reference the tests
compare against.  The layouts of the supported types are in :mod:`estwork.io.messages`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from estwork.errors import DataError
from estwork.io.buffer import ByteViews
from estwork.typing import BoolArray, FloatArray, IntArray

__all__ = [
    "BulkDecodeError",
    "Decoded",
    "MsgLayout",
    "decode_bulk",
    "encode_bulk",
    "floats_from_message",
]


class BulkDecodeError(DataError):
    """Payloads the bulk decoder cannot take (another layout, big-endian CDR, damage).

    Readers answer it by decoding per message through rosbags.
    """


@dataclass(frozen=True, slots=True)
class MsgLayout:
    """Where the float64 fields of one message type sit.

    Attributes:
        msgtype: ROS 2 style type name (``sensor_msgs/msg/Imu``).
        child_frame: Whether a ``child_frame_id`` string follows the header.
        fields: Attribute path of each float64, in serialisation order.
    """

    msgtype: str
    child_frame: bool
    fields: tuple[str, ...]

    @property
    def n_floats(self) -> int:
        """Number of float64 values after the strings."""
        return len(self.fields)

    def index(self, path: str) -> int:
        """Position of the float at attribute path ``path``."""
        return self.fields.index(path)


@dataclass(frozen=True, slots=True)
class Decoded:
    """One topic's messages as arrays.

    Attributes:
        layout: The message layout.
        fields: Layout indices of the decoded floats, in column order.
        t_ns: ``header.stamp`` [ns], shape (N,).
        t_recv_ns: Bag log (arrival) time [ns], shape (N,).
        floats: The decoded float64 fields, shape (N, len(fields)).
        frame_ids: Distinct ``header.frame_id`` values seen.
        child_frame_ids: Distinct ``child_frame_id`` values seen (empty tuple if none).
    """

    layout: MsgLayout
    fields: tuple[int, ...]
    t_ns: IntArray
    t_recv_ns: IntArray
    floats: FloatArray
    frame_ids: tuple[str, ...]
    child_frame_ids: tuple[str, ...]

    def select(self, paths: Sequence[str]) -> FloatArray:
        """The decoded floats at attribute ``paths`` (``pose.position.x``) as columns, shape (N, len(paths)).

        Raises:
            ValueError: A path is not in the layout or was not decoded.
        """
        idx = [self.fields.index(self.layout.index(p)) for p in paths]
        return self.floats[:, idx]

    def take(self, order: IntArray) -> Decoded:
        """The messages in the given order."""
        return Decoded(
            self.layout,
            self.fields,
            self.t_ns[order],
            self.t_recv_ns[order],
            self.floats[order],
            self.frame_ids,
            self.child_frame_ids,
        )

    @staticmethod
    def empty(layout: MsgLayout, fields: tuple[int, ...]) -> Decoded:
        """No messages."""
        return Decoded(
            layout,
            fields,
            np.empty(0, np.int64),
            np.empty(0, np.int64),
            np.empty((0, len(fields))),
            (),
            (),
        )


def _struct_dtype(layout: MsgLayout, flen: int, clen: int, *, cdr: bool) -> np.dtype[Any]:
    """Packed dtype of one message with string byte lengths ``flen``/``clen``.

    For CDR the lengths include the terminating NUL, as on the wire.
    """
    names = ["sec", "nsec", "flen", "frame"]
    formats: list[Any] = ["<i4" if cdr else "<u4", "<u4", "<u4", f"S{flen}" if flen else "V0"]
    offsets = [4, 8, 12, 16]
    pos = 16 + flen
    if not cdr:
        names = ["seq", *names]
        formats = ["<u4", *formats]
        offsets = [0, *offsets]
    if layout.child_frame:
        if cdr:
            pos += -(pos - 4) % 4
        names += ["clen", "child"]
        formats += ["<u4", f"S{clen}" if clen else "V0"]
        offsets += [pos, pos + 4]
        pos += 4 + clen
    if cdr:
        pos += -(pos - 4) % 8
    names.append("floats")
    formats.append(("<f8", (layout.n_floats,)))
    offsets.append(pos)
    size = pos + 8 * layout.n_floats
    return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": size})


def _runs(fields: Sequence[int]) -> list[tuple[int, int]]:
    """Split field indices into runs of consecutive ones: (first, count)."""
    runs: list[tuple[int, int]] = []
    for f in fields:
        if runs and runs[-1][0] + runs[-1][1] == f:
            runs[-1] = (runs[-1][0], runs[-1][1] + 1)
        else:
            runs.append((f, 1))
    return runs


def decode_bulk(
    layout: MsgLayout,
    raw: bytes | memoryview,
    starts: IntArray,
    lengths: IntArray,
    t_recv_ns: IntArray,
    *,
    cdr: bool,
    where: str,
    fields: Sequence[int] | None = None,
) -> Decoded:
    """Decode N payloads of one message type that lie in one buffer.

    Only the requested floats are gathered, straight from typed views of the
    buffer, so no per-message copy is made.

    Args:
        layout: Message layout.
        raw: Buffer holding the payloads.
        starts: Offset of each payload in ``raw``, shape (N,).
        lengths: Byte length of each payload, shape (N,).
        t_recv_ns: Log time of each message [ns], shape (N,).
        cdr: True for ROS 2 CDR, False for ROS 1.
        where: File and topic for error messages.
        fields: Layout indices of the floats to decode (all when None).

    Returns:
        The decoded arrays, in input order.

    Raises:
        BulkDecodeError: A payload's size does not match its layout (damaged bag or another
            message definition), or a CDR payload is big-endian (callers fall back to
            rosbags' deserialize then).
    """
    fields = tuple(range(layout.n_floats)) if fields is None else tuple(fields)
    n = len(starts)
    if n == 0:
        return Decoded.empty(layout, fields)
    views = ByteViews(raw)
    starts = np.asarray(starts, dtype=np.int64)
    lengths = np.asarray(lengths, dtype=np.int64)
    end = starts + lengths

    def bad(mask: BoolArray, what: str) -> BulkDecodeError:
        i = int(np.argmax(mask))
        return BulkDecodeError(
            f"{where}: message {i} ({int(lengths[i])} bytes) {what}; the bag is "
            "damaged or its message definition differs."
        )

    if (lengths < 16).any():
        raise bad(lengths < 16, "is too short for a header")
    if cdr:
        encap = views.read("u1", starts, 2)
        if not ((encap[:, 0] == 0) & (encap[:, 1] == 1)).all():
            msg = f"{where}: CDR payload is not little-endian; decode per message instead."
            raise BulkDecodeError(msg)
    flen = views.read("<u4", starts + 12).astype(np.int64)
    frame_pos = starts + 16
    pos = frame_pos + flen
    if (pos > end).any():
        raise bad(pos > end, "has a frame_id longer than itself")
    child_pos = clen = None
    if layout.child_frame:
        if cdr:
            pos = pos + (-(pos - starts - 4) % 4)
        if (pos + 4 > end).any():
            raise bad(pos + 4 > end, "ends inside its child_frame_id")
        clen = views.read("<u4", pos).astype(np.int64)
        child_pos = pos + 4
        pos = child_pos + clen
    if cdr:
        pos = pos + (-(pos - starts - 4) % 8)
    size_ok = pos + 8 * layout.n_floats == end
    if not size_ok.all():
        raise bad(~size_ok, f"does not fit the {layout.msgtype} layout")
    sec = views.read("<i4" if cdr else "<u4", starts + 4).astype(np.int64)
    nsec = views.read("<u4", starts + 8).astype(np.int64)
    t_ns = sec * 1_000_000_000 + nsec
    floats = np.empty((n, len(fields)), dtype=np.float64)
    col = 0
    for first, count in _runs(fields):
        floats[:, col : col + count] = views.read("<f8", pos + 8 * first, count).reshape(n, count)
        col += count
    frame_ids = tuple(views.strings(frame_pos, flen))
    child_ids = tuple(views.strings(child_pos, clen)) if child_pos is not None and clen is not None else ()
    return Decoded(layout, fields, t_ns, np.asarray(t_recv_ns, dtype=np.int64), floats, frame_ids, child_ids)


def encode_bulk(
    layout: MsgLayout,
    t_ns: IntArray,
    floats: FloatArray,
    *,
    frame_id: str,
    child_frame_id: str = "",
    cdr: bool,
) -> np.ndarray:
    """Serialise N messages that share their frame ids.

    Args:
        layout: Message layout.
        t_ns: ``header.stamp`` [ns], non-negative, shape (N,).
        floats: Float64 fields in layout order, shape (N, n_floats).
        frame_id: ``header.frame_id`` of every message.
        child_frame_id: ``child_frame_id`` (layouts that have one).
        cdr: True for ROS 2 CDR (little-endian), False for ROS 1.

    Returns:
        One row of bytes per message, uint8, shape (N, message_size); ``row.tobytes()``
        is what rosbags' ``serialize_ros1``/``serialize_cdr`` would produce.
    """
    t_ns = np.asarray(t_ns, dtype=np.int64)
    floats = np.asarray(floats, dtype=np.float64).reshape(len(t_ns), layout.n_floats)
    fbytes = frame_id.encode()
    cbytes = child_frame_id.encode()
    extra = 1 if cdr else 0
    fl, cl = len(fbytes) + extra, len(cbytes) + extra
    dtype = _struct_dtype(layout, fl, cl, cdr=cdr)
    rec = np.zeros(len(t_ns), dtype=dtype)
    if cdr:
        raw = rec.view(np.uint8).reshape(len(t_ns), dtype.itemsize)
        raw[:, 1] = 1  # CDR_LE encapsulation: 00 01 00 00
    else:
        rec["seq"] = np.arange(len(t_ns), dtype=np.uint64).astype(np.uint32)
    rec["sec"] = t_ns // 1_000_000_000
    rec["nsec"] = t_ns % 1_000_000_000
    rec["flen"] = fl
    if fl:
        rec["frame"] = fbytes
    if layout.child_frame:
        rec["clen"] = cl
        if cl:
            rec["child"] = cbytes
    rec["floats"] = floats
    return rec.view(np.uint8).reshape(len(t_ns), dtype.itemsize)


def _get(obj: Any, path: str) -> Any:
    for part in path.split("."):
        if part.endswith("]"):
            name, idx = part[:-1].split("[")
            obj = getattr(obj, name)[int(idx)]
        else:
            obj = getattr(obj, part)
    return obj


def floats_from_message(msg: Any, layout: MsgLayout) -> tuple[int, FloatArray, str, str]:
    """Extract stamp, floats and frame ids from a deserialised rosbags message.

    Args:
        msg: Message object from rosbags' ``deserialize``.
        layout: Its layout.

    Returns:
        ``(t_ns, floats of shape (n_floats,), frame_id, child_frame_id)``.
    """
    stamp = msg.header.stamp
    t_ns = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
    floats = np.array([float(_get(msg, p)) for p in layout.fields], dtype=np.float64)
    child = str(msg.child_frame_id) if layout.child_frame else ""
    return t_ns, floats, str(msg.header.frame_id), child
