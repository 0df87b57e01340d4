"""Reading ROS 1 and ROS 2 bags (sqlite3, mcap, bare .mcap) into the canonical streams.

Writing is :mod:`estwork.io.bag_write`.

ROS 1 bags are indexed by :mod:`estwork.io.ros1`, ROS 2 bags and MCAP files by
rosbags' ``AnyReader``; :mod:`estwork.io.bag_raw` reads the payload bytes in bulk,
:mod:`estwork.io.rosmsg` decodes them and :mod:`estwork.io.messages` says which
floats are which column.  rosbags' per-message ``deserialize`` is the fallback,
and each fall back is logged (logger ``estwork.io``, debug level) with its reason.
"""

from __future__ import annotations

import logging
import shutil
import struct
import tempfile
import warnings
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from estwork.conventions import QUAT_COLUMNS, rotate_batch
from estwork.errors import DataError, DataWarning, one_line
from estwork.io.bag_raw import RawBatch, ros1_batches, ros2_batches
from estwork.io.derive import differentiate
from estwork.io.messages import SPECS, MessageRole, MessageSpec
from estwork.io.ros1 import Ros1Bag
from estwork.io.rosmsg import BulkDecodeError, Decoded, decode_bulk, floats_from_message
from estwork.io.schema import IMU_VAR_COLUMNS, POSE_VAR_COLUMNS, frame_from_block, make_frame
from estwork.typing import FloatArray, IntArray

__all__ = [
    "BagSource",
    "TopicData",
    "open_bag",
    "read_topics",
    "to_imu_frame",
    "to_pose_frame",
    "to_truth_frame",
]

_LOG = logging.getLogger("estwork.io")


@dataclass(frozen=True, slots=True)
class TopicData:
    """One decoded topic.

    Attributes:
        topic: Topic name.
        msgtype: ROS 2 style type name.
        decoded: Stamps, arrival times, floats and frame ids, sorted by arrival.
    """

    topic: str
    msgtype: str
    decoded: Decoded


class BagSource:
    """An open bag: its topics and a bulk reader of their payloads.

    ROS 1 bags are indexed by :class:`~estwork.io.ros1.Ros1Bag`; ROS 2 bags and
    MCAP files by rosbags' ``AnyReader``.  ``AnyReader`` (rosbags' own
    ``deserialize``) also serves the per-message fallback.

    Attributes:
        path: The bag.
        cdr: Whether payloads are CDR (ROS 2) rather than ROS 1 serialised.
        topics: Message type of each topic.
        counts: Message count of each topic.
        mixed: Topics whose connections carry more than one message type, with those types.
    """

    def __init__(self, path: Path, *, ros1: bool) -> None:
        self.path = path
        self.where = str(path)
        self.cdr = not ros1
        self._ros1: Ros1Bag | None = None
        self._reader: Any = None
        self._alias: Path | None = None  # see :meth:`_open`
        if ros1:
            self._ros1 = Ros1Bag(path)
            counts = self._ros1.counts()
            self.topics: dict[str, str] = {}
            self.counts: dict[str, int] = {}
            self._conn_ids: dict[str, list[int]] = {}
            types: dict[str, set[str]] = {}
            for cid, conn in self._ros1.connections.items():
                self.topics[conn.topic] = conn.msgtype
                types.setdefault(conn.topic, set()).add(conn.msgtype)
                self.counts[conn.topic] = self.counts.get(conn.topic, 0) + counts.get(cid, 0)
                self._conn_ids.setdefault(conn.topic, []).append(cid)
        else:
            self._reader = self._open()
            types = {t: {c.msgtype for c in i.connections} for t, i in self._reader.topics.items()}
            self.topics = {t: i.msgtype or min(types[t]) for t, i in self._reader.topics.items()}
            self.counts = {t: i.msgcount for t, i in self._reader.topics.items()}
        self.mixed = {t: sorted(names) for t, names in types.items() if len(names) > 1}

    def close(self) -> None:
        """Close the bag."""
        if self._ros1 is not None:
            self._ros1.close()
        if self._reader is not None:
            self._reader.close()
        if self._alias is not None:
            shutil.rmtree(self._alias.parent, ignore_errors=True)
            self._alias = None

    def _open(self) -> Any:
        """rosbags' ``AnyReader`` on the bag.

        ``AnyReader`` takes any path named ``*.bag`` for a ROS 1 bag; a ROS 2 bag folder so
        named (``estwork sample flight.bag --format ros2`` writes one) is read through a
        symbolic link without the suffix, in a temporary folder of its own (the input is
        never touched).
        """
        path = self.path
        if path.is_dir() and path.suffix == ".bag":
            if self._alias is None:
                self._alias = Path(tempfile.mkdtemp(prefix="estwork-bag-")) / "bag"
                self._alias.symlink_to(path.resolve(), target_is_directory=True)
            path = self._alias
        return _open_anyreader(path, shown=self.path)

    def batches(self, topics: Sequence[str]) -> Iterator[RawBatch]:
        """Raw payloads of ``topics``, chunk by chunk."""
        if self._ros1 is not None:
            topic_of = {cid: t for t in topics for cid in self._conn_ids[t]}
            yield from ros1_batches(self._ros1, topic_of)
        else:
            conns = [c for t in topics for c in self._reader.topics[t].connections]
            yield from ros2_batches(self._reader, conns)

    def deserialized(self, topic: str) -> Iterator[tuple[int, Any]]:
        """``(log time, message object)`` of a topic through rosbags' ``deserialize``."""
        reader = self._reader
        if reader is None:
            reader = self._reader = self._open()
        for conn, log_ns, raw in reader.messages(connections=reader.topics[topic].connections):
            yield log_ns, reader.deserialize(raw, conn.msgtype)


def _open_anyreader(path: Path, *, shown: Path) -> Any:
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.rosbag1 import ReaderError as Reader1Error
    from rosbags.rosbag2 import ReaderError as Reader2Error
    from rosbags.typesys import Stores, get_typestore

    reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
    try:
        reader.open()
    except (
        AnyReaderError,
        Reader1Error,
        Reader2Error,
        OSError,
        ValueError,
        EOFError,
        struct.error,
    ) as err:  # rosbags reports damage as its own errors or as the struct/decoding error met
        detail = one_line(str(err)) or type(err).__name__
        msg = (
            f"Cannot read bag {str(shown)!r}: {detail}. The file may be truncated or damaged "
            "(an interrupted recording); re-record it."
        )
        raise DataError(msg) from None
    return reader


@contextmanager
def open_bag(path: Path, *, ros1: bool) -> Iterator[BagSource]:
    """Open a bag for reading.

    Args:
        path: ROS 1 ``.bag`` (``ros1=True``), ROS 2 bag folder, or bare ``.mcap``/``.db3``.
        ros1: Whether the content is a ROS 1 bag.

    Yields:
        The open :class:`BagSource`.

    Raises:
        DataError: The bag is damaged, truncated or not a bag.
    """
    source = BagSource(path, ros1=ros1)
    try:
        yield source
    finally:
        source.close()


def _decode_fallback(source: BagSource, topic: str, spec: MessageSpec) -> Decoded:
    """Per-message rosbags ``deserialize`` for payloads the bulk path cannot take."""
    from rosbags.highlevel import AnyReaderError
    from rosbags.serde import SerdeError
    from rosbags.typesys import TypesysError

    layout = spec.layout
    fields = spec.fields
    t_ns: list[int] = []
    t_recv: list[int] = []
    rows: list[FloatArray] = []
    frames: dict[str, None] = {}
    childs: dict[str, None] = {}
    try:
        for log_ns, obj in source.deserialized(topic):
            stamp, floats, frame, child = floats_from_message(obj, layout)
            t_ns.append(stamp)
            t_recv.append(log_ns)
            rows.append(floats[list(fields)])
            frames[frame] = None
            if layout.child_frame:
                childs[child] = None
    except (AnyReaderError, SerdeError, TypesysError, struct.error, ValueError, IndexError) as err:
        # rosbags' deserializers index and unpack the raw bytes: damage surfaces as these
        msg = (
            f"{source.where}: cannot decode topic {topic!r}: {err or type(err).__name__}. The bag is damaged."
        )
        raise DataError(msg) from None
    return Decoded(
        layout,
        fields,
        np.asarray(t_ns, dtype=np.int64),
        np.asarray(t_recv, dtype=np.int64),
        np.asarray(rows, dtype=np.float64).reshape(-1, len(fields)),
        tuple(frames),
        tuple(childs),
    )


def read_topics(
    source: BagSource,
    topics: Sequence[str],
    *,
    tick: Callable[[int], None] | None = None,
) -> dict[str, TopicData]:
    """Decode whole topics of an open bag in one pass over its chunks.

    Args:
        source: Open bag.
        topics: Topics to decode; each must have a supported type.
        tick: Progress callback, called with message counts.

    Returns:
        Decoded data by topic, each sorted by arrival (log) time.

    Raises:
        DataError: A topic is missing, has an unsupported type or several types, or the bag is
            damaged.
    """
    where = source.where
    for topic in topics:
        if topic not in source.topics:
            msg = f"Topic {topic!r} not in {where}; it has {sorted(source.topics)}."
            raise DataError(msg)
        if topic in source.mixed:
            msg = (
                f"Topic {topic!r} in {where} carries {len(source.mixed[topic])} message types "
                f"({', '.join(source.mixed[topic])}); estwork reads one type per topic: record each "
                "type on a topic of its own."
            )
            raise DataError(msg)
        msgtype = source.topics[topic]
        if msgtype not in SPECS:
            msg = (
                f"Topic {topic!r} in {where} is {msgtype}, which estwork cannot read; supported "
                f"types are {sorted(SPECS)}."
            )
            raise DataError(msg)
    acc = {t: _Accumulator(SPECS[source.topics[t]], source.counts.get(t, 0)) for t in topics}
    fallback: set[str] = set()
    for batch in source.batches(topics):
        if tick is not None:
            tick(len(batch.starts))
        if batch.topic in fallback:
            continue
        spec = SPECS[source.topics[batch.topic]]
        try:
            acc[batch.topic].add(
                decode_bulk(
                    spec.layout,
                    batch.raw,
                    batch.starts,
                    batch.lengths,
                    batch.t_recv_ns,
                    cdr=source.cdr,
                    where=f"{where} topic {batch.topic!r}",
                    fields=spec.fields,
                )
            )
        except BulkDecodeError as err:
            _LOG.debug("%s: topic %r falls back to rosbags' deserialize: %s", where, batch.topic, err)
            fallback.add(batch.topic)
    result = {}
    for topic in topics:
        spec = SPECS[source.topics[topic]]
        dec = _decode_fallback(source, topic, spec) if topic in fallback else acc.pop(topic).result()
        if len(dec.t_recv_ns) > 1 and (np.diff(dec.t_recv_ns) < 0).any():
            dec = dec.take(np.argsort(dec.t_recv_ns, kind="stable"))
        result[topic] = TopicData(topic, source.topics[topic], dec)
    return result


class _Accumulator:
    """Decoded batches of one topic gathered into arrays sized from the bag's index."""

    def __init__(self, spec: MessageSpec, expected: int) -> None:
        self.layout = spec.layout
        self.fields = spec.fields
        self.t_ns = np.empty(expected, dtype=np.int64)
        self.t_recv_ns = np.empty(expected, dtype=np.int64)
        self.floats = np.empty((expected, len(self.fields)), dtype=np.float64)
        self.n = 0
        self.frame_ids: dict[str, None] = {}
        self.child_ids: dict[str, None] = {}

    def add(self, dec: Decoded) -> None:
        m = len(dec.t_ns)
        if self.n + m > len(self.t_ns):
            grow = max(self.n + m, 2 * len(self.t_ns))
            self.t_ns = np.resize(self.t_ns, grow)
            self.t_recv_ns = np.resize(self.t_recv_ns, grow)
            self.floats = np.resize(self.floats, (grow, len(self.fields)))
        self.t_ns[self.n : self.n + m] = dec.t_ns
        self.t_recv_ns[self.n : self.n + m] = dec.t_recv_ns
        self.floats[self.n : self.n + m] = dec.floats
        self.n += m
        self.frame_ids.update(dict.fromkeys(dec.frame_ids))
        self.child_ids.update(dict.fromkeys(dec.child_frame_ids))

    def result(self) -> Decoded:
        n = self.n
        return Decoded(
            self.layout,
            self.fields,
            self.t_ns[:n],
            self.t_recv_ns[:n],
            self.floats[:n],
            tuple(self.frame_ids),
            tuple(self.child_ids),
        )


def _stamp_sorted(td: TopicData, where: str) -> Decoded:
    """The topic sorted by stamp, warning when the arrival order differed."""
    dec = td.decoded
    if len(dec.t_ns) < 2 or not (np.diff(dec.t_ns) < 0).any():
        return dec
    back = np.flatnonzero(np.diff(dec.t_ns) < 0)
    first = int(back[0]) + 1
    warnings.warn(
        f"{where} topic {td.topic!r}: {len(back)} message(s) arrive with a stamp older than "
        f"the one before, first message {first} (t_ns {int(dec.t_ns[first])}); the stream "
        "is sorted by stamp (t_recv_ns keeps the arrival order).",
        DataWarning,
        stacklevel=3,
    )
    return dec.take(np.argsort(dec.t_ns, kind="stable"))


def _spec(td: TopicData) -> MessageSpec:
    return SPECS[td.msgtype]


def to_imu_frame(td: TopicData, where: str) -> pd.DataFrame:
    """``sensor_msgs/Imu`` data as the canonical IMU frame.

    The orientation columns are kept when every message reports one
    (``orientation_covariance[0] != -1`` and a non-zero quaternion, REP 145).
    """
    d = _stamp_sorted(td, where)
    spec = _spec(td)
    q = spec.values(d, QUAT_COLUMNS)
    has_q = (spec.values(d, ("orientation_cov0",))[:, 0] != -1.0) & np.any(q, axis=1)
    names = ["wx", "wy", "wz", "ax", "ay", "az"]
    if len(q) and has_q.all():
        names += QUAT_COLUMNS
    if 0 < has_q.sum() < len(q):
        warnings.warn(
            f"{where} topic {td.topic!r}: only {int(has_q.sum())} of {len(q)} messages report an "
            "orientation; the IMU orientation is dropped.",
            DataWarning,
            stacklevel=2,
        )
    if spec.has(*IMU_VAR_COLUMNS):
        names += _imu_variances(spec, d, f"{where} topic {td.topic!r}")
    return frame_from_block(d.t_ns, d.t_recv_ns, spec.values(d, names), names)


def _imu_variances(spec: MessageSpec, d: Decoded, where: str) -> list[str]:
    """The ``var_*`` columns of the IMU covariances every message gives (REP 145).

    A covariance whose element 0 is −1 is "not given"; one that is all zeros on the
    diagonal is "unknown"; either on any message drops that sensor's variances.

    Raises:
        DataError: A given variance is negative or not finite.
    """
    out: list[str] = []
    for group, what in (
        (IMU_VAR_COLUMNS[:3], "angular_velocity"),
        (IMU_VAR_COLUMNS[3:], "linear_acceleration"),
    ):
        var = spec.values(d, group)
        if not len(var):
            continue
        given = (var[:, 0] != -1.0) & np.any(var != 0.0, axis=1)
        if not given.all():
            continue
        bad = ~np.isfinite(var) | (var < 0)
        if bad.any():
            row = int(np.argmax(bad.any(axis=1)))
            msg = (
                f"{where}: {what}_covariance has a negative or non-finite variance "
                f"{var[row].tolist()} (message {row}); fix the log or ignore it with --config"
            )
            raise DataError(msg)
        out.extend(group)
    return out


def _columns(spec: MessageSpec, d: Decoded, names: tuple[str, ...]) -> dict[str, FloatArray]:
    block = spec.values(d, names)
    return {name: block[:, i] for i, name in enumerate(names)}


def to_pose_frame(td: TopicData, where: str) -> pd.DataFrame:
    """A pose-type topic as the canonical pose frame.

    Quaternions that are all zero on every message (drivers that do not fill the
    orientation) make the stream position-only, with a warning.  The diagonal of
    a pose covariance becomes ``var_*`` columns unless it is zero throughout.
    """
    d = _stamp_sorted(td, where)
    spec = _spec(td)
    cols: dict[str, IntArray | FloatArray] = {"t_recv_ns": d.t_recv_ns}
    cols |= _columns(spec, d, ("px", "py", "pz"))
    if spec.has(*QUAT_COLUMNS):
        q = spec.values(d, QUAT_COLUMNS)
        if len(q) and not np.any(q):
            warnings.warn(
                f"{where} topic {td.topic!r}: every orientation is (0, 0, 0, 0); the stream is "
                "read as position only.",
                DataWarning,
                stacklevel=2,
            )
        else:
            cols |= _columns(spec, d, QUAT_COLUMNS)
    if spec.has(*POSE_VAR_COLUMNS):
        diag = spec.values(d, POSE_VAR_COLUMNS)
        if np.any(diag):
            cols |= _columns(spec, d, POSE_VAR_COLUMNS)
    return make_frame(d.t_ns, cols)


def to_truth_frame(td: TopicData, where: str, biases: dict[str, TopicData] | None = None) -> pd.DataFrame:
    """A pose or odometry topic as the canonical truth frame.

    ``nav_msgs/Odometry`` twists are in the child (body) frame (REP 105) and are
    rotated into the world; poses without a twist get their velocity by
    differentiating position (``np.gradient`` over the stamps).  ``biases`` maps
    ``accel``/``gyro``/``velocity`` to ``Vector3Stamped`` topics with the same
    stamps; a world-frame ``velocity`` topic replaces the rotated twist.
    """
    spec = _spec(td)
    if spec.role is not MessageRole.POSE:
        msg = f"{where} topic {td.topic!r} is a {td.msgtype.rsplit('/', 1)[-1]}; truth needs an orientation."
        raise DataError(msg)
    d = _stamp_sorted(td, where)
    p = spec.values(d, ("px", "py", "pz"))
    q = spec.values(d, QUAT_COLUMNS)
    given = _bias_columns(d, td, where, biases)
    twist = spec.has("vx_b", "vy_b", "vz_b", "wx", "wy", "wz")
    if "vx" in given:  # a world-frame velocity topic: no twist to rotate (spares SciPy's import)
        v_w = np.column_stack([given.pop(f"v{axis}") for axis in "xyz"])
    elif twist:
        v_b = spec.values(d, ("vx_b", "vy_b", "vz_b"))
        v_w = rotate_batch(q, v_b) if len(q) else np.empty((0, 3))
    else:
        v_w = differentiate(d.t_ns, p)
    cols: dict[str, FloatArray] = {}
    for i, axis in enumerate("xyz"):
        cols[f"p{axis}"] = p[:, i]
    for i, axis in enumerate("xyz"):
        cols[f"v{axis}"] = v_w[:, i]
    for i, name in enumerate(QUAT_COLUMNS):
        cols[name] = q[:, i]
    if twist:
        w_b = spec.values(d, ("wx", "wy", "wz"))
        for i, axis in enumerate("xyz"):
            cols[f"w{axis}"] = w_b[:, i]
    cols.update(given)
    return make_frame(d.t_ns, cols)


def _bias_columns(
    d: Decoded, td: TopicData, where: str, biases: dict[str, TopicData] | None
) -> dict[str, FloatArray]:
    """The truth columns of the ``Vector3Stamped`` topics beside a truth topic.

    Args:
        d: The truth topic, decoded and sorted by stamp.
        td: The truth topic.
        where: The log, for warnings.
        biases: ``velocity`` (world frame), ``accel`` and ``gyro`` topics, or None.

    Returns:
        ``vx, vy, vz``, ``bax, bay, baz`` and ``bgx, bgy, bgz`` [SI], shape (N,) each, for the
        topics that share the truth topic's stamps; the others are warned about and left out.
    """
    cols: dict[str, FloatArray] = {}
    for key, prefix in (("velocity", "v"), ("accel", "ba"), ("gyro", "bg")):
        if biases and key in biases:
            b = _stamp_sorted(biases[key], where)
            if not np.array_equal(b.t_ns, d.t_ns):
                warnings.warn(
                    f"{where}: bias topic {biases[key].topic!r} does not share the stamps of "
                    f"{td.topic!r}; the biases are not read.",
                    DataWarning,
                    stacklevel=3,
                )
                continue
            bv = _spec(biases[key]).values(b, ("x", "y", "z"))
            for i, axis in enumerate("xyz"):
                cols[f"{prefix}{axis}"] = bv[:, i]
    return cols
