"""The mark estwork leaves in every bag it writes, and the test ``--force`` relies on.

A bag file carries no ``.estwork.json`` (it is one file), so estwork signs what it writes
inside the formats' own fields: every ROS 1 connection gets ``callerid`` :data:`CALLERID`
(the publishing node, a field ``rosbag record`` fills with the real node's name), and a
ROS 2 bag (sqlite3 folder or MCAP file) gets the rosbag2 metadata ``custom_data``
``{CUSTOM_KEY: CUSTOM_VALUE}``.  :func:`written_by_estwork` reads the mark back, so that
``--force`` replaces a bag estwork wrote and refuses a recording that merely has a format
estwork could write.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["CALLERID", "CUSTOM_KEY", "CUSTOM_VALUE", "written_by_estwork"]

CALLERID = "/estwork"
"""``callerid`` of every ROS 1 connection estwork writes."""
CUSTOM_KEY = "writer"
"""rosbag2 ``custom_data`` key of a ROS 2 bag estwork writes."""
CUSTOM_VALUE = "estwork"
"""Its value."""

_ROS1_MAGIC = b"#ROSBAG V2.0"
_MCAP_MAGIC = b"\x89MCAP"
_MCAP_TAIL_BYTES = 1 << 20  # the summary section, where the rosbag2 metadata record is


def _ros1_signed(path: Path) -> bool:
    from rosbags.rosbag1 import Reader

    try:
        with Reader(path) as reader:
            conns = list(reader.connections)
    except Exception:  # any reader failure: not a bag estwork can vouch for
        return False
    return bool(conns) and all(getattr(c.ext, "callerid", None) == CALLERID for c in conns)


def _yaml_signed(text: str) -> bool:
    """Whether rosbag2 metadata YAML has ``custom_data`` holding ``CUSTOM_KEY: CUSTOM_VALUE``.

    The metadata is the block rosbags writes (``metadata.yaml`` of a folder, or the same
    mapping inside an MCAP metadata record): ``custom_data:`` followed by its indented
    ``key: value`` lines; read as lines, so no YAML library is needed for one key.
    """
    lines = text.splitlines()
    for i, line in enumerate(lines):
        if line.strip() != "custom_data:":
            continue
        indent = len(line) - len(line.lstrip())
        for entry in lines[i + 1 :]:
            if not entry.strip():
                continue
            if len(entry) - len(entry.lstrip()) <= indent:
                break
            key, _, value = entry.strip().partition(":")
            if key.strip() == CUSTOM_KEY and value.strip().strip("'\"") == CUSTOM_VALUE:
                return True
    return False


def _mcap_signed(path: Path) -> bool:
    """The rosbag2 metadata record's ``serialized_metadata`` value (u32 length, then YAML), read back."""
    size = path.stat().st_size
    with path.open("rb") as fh:
        fh.seek(max(0, size - _MCAP_TAIL_BYTES))
        tail = fh.read()
    key = b"serialized_metadata"
    at = tail.rfind(key)
    if at < 0 or at + len(key) + 4 > len(tail):
        return False
    start = at + len(key) + 4
    length = int.from_bytes(tail[start - 4 : start], "little")
    return _yaml_signed(tail[start : start + length].decode("utf-8", errors="replace"))


def written_by_estwork(path: Path) -> bool:
    """Whether ``path`` is a bag (ROS 1 file, MCAP file, ROS 2 folder) that carries estwork's mark."""
    try:
        if path.is_dir():
            meta = path / "metadata.yaml"
            return meta.is_file() and _yaml_signed(meta.read_text(encoding="utf-8", errors="replace"))
        if not path.is_file():
            return False
        with path.open("rb") as fh:
            head = fh.read(16)
        if head.startswith(_ROS1_MAGIC):
            return _ros1_signed(path)
        if head.startswith(_MCAP_MAGIC):
            return _mcap_signed(path)
    except OSError:
        return False
    return False
