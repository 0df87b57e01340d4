"""What a log format is to estwork: a :class:`Format` record and the values its functions pass.

The registry of formats is :mod:`estwork.io.formats`; each format's functions
live in the module of that format.
"""

from __future__ import annotations

import enum
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from estwork.errors import AmbiguousStreamError
from estwork.io.log import Log, LogMeta
from estwork.io.schema import empty_imu, empty_pose
from estwork.io.streaminfo import StreamInfo

__all__ = [
    "Format",
    "Option",
    "Probe",
    "ReadRequest",
    "Streams",
    "pick",
    "single_stream",
    "stream_meta",
]


class Option(enum.Enum):
    """Options a format's reader or writer takes (the rest are ignored for it).

    Attributes:
        IMU_TOPIC: Choose the IMU stream by name.
        POSE_TOPIC: Choose the pose stream by name.
        TRUTH_TOPIC: Truth may be a stream of the same log, named by the caller.
        PROGRESS: Reading can show a progress bar.
        CACHE: Decoded results are worth keeping in the Parquet cache.
        COMPRESS: The writer can compress.
        KEEPS_OFFSET: The format stores a pose time offset already applied (added to a new one).
    """

    IMU_TOPIC = "imu_topic"
    POSE_TOPIC = "pose_topic"
    TRUTH_TOPIC = "truth_topic"
    PROGRESS = "progress"
    CACHE = "cache"
    COMPRESS = "compress"
    KEEPS_OFFSET = "keeps_offset"


@dataclass(frozen=True, slots=True)
class Probe:
    """What format detection looks at, read once.

    Attributes:
        path: The input.
        is_dir: Whether it is a folder.
        head: First 4096 bytes of a file (empty for a folder).
        lines: Non-empty stripped text lines of ``head`` (empty when not UTF-8).
    """

    path: Path
    is_dir: bool
    head: bytes = b""
    lines: tuple[str, ...] = ()

    @property
    def header_names(self) -> list[str]:
        """Comma-separated names of the first text line, ``#`` stripped."""
        if not self.lines:
            return []
        return [n.strip() for n in self.lines[0].lstrip("#").strip().split(",")]

    @property
    def first_data_line(self) -> str:
        """The first text line that is not a ``#`` comment ("" when none)."""
        return next((ln for ln in self.lines if not ln.startswith("#")), "")


@dataclass(frozen=True, slots=True)
class ReadRequest:
    """The stream choices passed to a format's reader.

    Attributes:
        imu_topic: IMU topic or stream; None to find it by type.
        pose_topic: Pose topic or stream; None to find it by type.
        truth_topic: Truth topic; None to use the log's own truth when it has one,
            "" for no truth (the caller reads it from a file).
        progress: Show a progress bar while decoding.
    """

    imu_topic: str | None = None
    pose_topic: str | None = None
    truth_topic: str | None = None
    progress: bool = False


@dataclass(frozen=True, slots=True)
class Streams:
    """What a reader returns: the canonical frames before validation, and their metadata.

    Attributes:
        imu: IMU frame (empty when absent).
        pose: Pose or position frame (empty when absent).
        truth: Truth frame, or None.
        meta: Metadata (sha256 and pose time offset are filled in by the loader).
    """

    imu: pd.DataFrame
    pose: pd.DataFrame
    truth: pd.DataFrame | None
    meta: LogMeta

    @staticmethod
    def of(log: Log) -> Streams:
        """The streams of a Log as they are."""
        return Streams(log.imu, log.pose, log.truth, log.meta)


def stream_meta(
    path: Path, fmt: str, *, imu_topic: str = "", pose_topic: str = "", truth_topic: str = ""
) -> LogMeta:
    """LogMeta of a log read from ``path`` in format ``fmt`` with the streams it names."""
    return LogMeta(
        source=str(path), format=fmt, imu_topic=imu_topic, pose_topic=pose_topic, truth_topic=truth_topic
    )


def single_stream(path: Path, fmt: str, kind: str, frame: pd.DataFrame) -> Streams:
    """A file that holds one stream, named after the file.

    Args:
        path: The file.
        fmt: Its format name.
        kind: ``imu``, ``pose``, ``position`` or ``truth``.
        frame: The stream.

    Returns:
        The stream in its slot, the others empty.
    """
    if kind == "imu":
        return Streams(frame, empty_pose(), None, stream_meta(path, fmt, imu_topic=path.name))
    if kind in ("pose", "position"):
        return Streams(empty_imu(), frame, None, stream_meta(path, fmt, pose_topic=path.name))
    return Streams(empty_imu(), empty_pose(), frame, stream_meta(path, fmt, truth_topic=path.name))


def pick(kind: str, given: str | None, candidates: list[str], where: str, option: str) -> str:
    """The stream to use: the one given, else the only candidate, else "" (none).

    Raises:
        AmbiguousStreamError: Several candidates and none given.
    """
    if given is not None:
        return given
    if len(candidates) == 1:
        return candidates[0]
    if len(candidates) > 1:
        msg = f"{where} has several {kind} candidates {candidates}; choose one with {option}."
        raise AmbiguousStreamError(msg)
    return ""


@dataclass(frozen=True, slots=True)
class Format:
    """One log format.

    Attributes:
        name: Registry key, also ``Inventory.format`` (``ros1``, ``euroc`` ...).
        description: What the format is, for help texts and errors.
        detect: Whether a probed input is in this format (formats are tried in registry order).
        read: The input as canonical streams.
        options: Options the reader and writer take.
        streams: Every stream of an input, without choosing (``estwork info``); None to
            summarise what :attr:`read` returns.
        read_truth: The ground truth of an input given as ``--truth`` (None when the format
            cannot hold a trajectory); returns None when this input holds none.
        write: Writes a Log to a path (``compress`` as given); None when read-only.
    """

    name: str
    description: str
    detect: Callable[[Probe], bool]
    read: Callable[[Path, ReadRequest], Streams]
    options: frozenset[Option] = field(default_factory=frozenset)
    streams: Callable[[Path, bool], list[StreamInfo]] | None = None
    read_truth: Callable[[Path], pd.DataFrame | None] | None = None
    write: Callable[[Log, Path, bool], None] | None = None

    def takes(self, option: Option) -> bool:
        """Whether the format takes ``option``."""
        return option in self.options
