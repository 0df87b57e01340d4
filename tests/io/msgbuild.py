"""rosbags message objects from layout-ordered floats: the reference the bulk encoder is tested against."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from estwork.io.rosmsg import MsgLayout
from estwork.typing import FloatArray

__all__ = ["message_from_floats"]


def message_from_floats(
    typestore: Any,
    layout: MsgLayout,
    t_ns: int,
    floats: FloatArray,
    *,
    frame_id: str,
    child_frame_id: str = "",
    seq: int = 0,
) -> Any:
    """Build a rosbags message object (the reference for :func:`encode_bulk`).

    Args:
        typestore: rosbags typestore (ROS 1 or ROS 2).
        layout: Message layout.
        t_ns: Stamp [ns].
        floats: Values in layout order, shape (n_floats,).
        frame_id: ``header.frame_id``.
        child_frame_id: ``child_frame_id`` for layouts that have one.
        seq: ROS 1 header sequence number.

    Returns:
        The message object.
    """
    types = typestore.types
    header_cls = types["std_msgs/msg/Header"]
    time = types["builtin_interfaces/msg/Time"](sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)
    fields = {f.name for f in dataclasses.fields(header_cls)}
    header = (
        header_cls(seq=seq, stamp=time, frame_id=frame_id)
        if "seq" in fields
        else header_cls(stamp=time, frame_id=frame_id)
    )
    values = dict(zip(layout.fields, (float(v) for v in floats), strict=False))
    return _build(types, layout.msgtype, "", values, header, child_frame_id)


def _build(types: Any, msgtype: str, prefix: str, values: dict[str, float], header: Any, child: str) -> Any:
    cls = types[msgtype]
    kwargs: dict[str, Any] = {}
    for fdef in dataclasses.fields(cls):
        name = fdef.name
        if name.startswith("__"):
            continue
        path = f"{prefix}{name}"
        if name == "header" and not prefix:
            kwargs[name] = header
        elif name == "child_frame_id" and not prefix:
            kwargs[name] = child
        elif path in values:
            kwargs[name] = values[path]
        elif f"{path}[0]" in values:
            n = sum(1 for k in values if k.startswith(f"{path}["))
            kwargs[name] = np.array([values[f"{path}[{i}]"] for i in range(n)], dtype=np.float64)
        else:
            sub = fdef.type if isinstance(fdef.type, str) else str(fdef.type)
            kwargs[name] = _build(types, _type_name(cls, name, sub), f"{path}.", values, header, child)
    return cls(**kwargs)


def _type_name(cls: Any, field: str, annotation: str) -> str:
    """ROS type name of a nested field from rosbags' generated annotations."""
    name = annotation.split("[", maxsplit=1)[0].strip("'\"")
    if "__" in name:
        pkg, _, rest = name.partition("__msg__")
        return f"{pkg}/msg/{rest}"
    msg = f"Cannot resolve type of {cls.__name__}.{field} ({annotation})"
    raise TypeError(msg)
