"""Message definitions and MD5 sums of the ROS 1 (Noetic) types estwork writes to bags.

A ROS 1 bag's connection record carries the type's full definition and its MD5 sum;
rosbags computes both from its Noetic type store, whose import (about 170 generated
classes) costs a tenth of a second.  Here each type's own fields are written once
(:data:`_FIELDS`) and a full definition is composed as ROS 1 composes it: the type's fields,
then every nested type in depth-first order of first use, each after a line of 80 ``=``
and ``MSG: pkg/Name``.  The MD5 sums are rosbags' values for the types the writers use
(:func:`ros1_definition`); a test compares definitions and sums with rosbags'.
"""

from __future__ import annotations

__all__ = ["ROS1_DEFINITIONS", "ros1_definition"]

_FIELDS: dict[str, str] = {
    "std_msgs/Header": "uint32 seq\ntime stamp\nstring frame_id\n",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Quaternion": "float64 x\nfloat64 y\nfloat64 z\nfloat64 w\n",
    "geometry_msgs/Pose": "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
    "geometry_msgs/Transform": "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n",
    "geometry_msgs/Twist": "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n",
    "geometry_msgs/PoseWithCovariance": "geometry_msgs/Pose pose\nfloat64[36] covariance\n",
    "geometry_msgs/TwistWithCovariance": "geometry_msgs/Twist twist\nfloat64[36] covariance\n",
    "geometry_msgs/PointStamped": "std_msgs/Header header\ngeometry_msgs/Point point\n",
    "geometry_msgs/PoseStamped": "std_msgs/Header header\ngeometry_msgs/Pose pose\n",
    "geometry_msgs/PoseWithCovarianceStamped": (
        "std_msgs/Header header\ngeometry_msgs/PoseWithCovariance pose\n"
    ),
    "geometry_msgs/TransformStamped": (
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n"
    ),
    "geometry_msgs/Vector3Stamped": "std_msgs/Header header\ngeometry_msgs/Vector3 vector\n",
    "nav_msgs/Odometry": (
        "std_msgs/Header header\nstring child_frame_id\n"
        "geometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n"
    ),
    "sensor_msgs/Imu": (
        "std_msgs/Header header\n"
        "geometry_msgs/Quaternion orientation\nfloat64[9] orientation_covariance\n"
        "geometry_msgs/Vector3 angular_velocity\nfloat64[9] angular_velocity_covariance\n"
        "geometry_msgs/Vector3 linear_acceleration\nfloat64[9] linear_acceleration_covariance\n"
    ),
}
"""``pkg/Name`` -> the type's own field lines."""

_MD5: dict[str, str] = {
    "geometry_msgs/msg/PointStamped": "c63aecb41bfdfd6b7e1fac37c7cbe7bf",
    "geometry_msgs/msg/PoseStamped": "d3812c3cbc69362b77dc0b19b345f8f5",
    "geometry_msgs/msg/PoseWithCovarianceStamped": "953b798c0f514ff060a53a3498ce6246",
    "geometry_msgs/msg/TransformStamped": "b5764a33bfeb3588febc2682852579b0",
    "geometry_msgs/msg/Vector3Stamped": "7b324c7325e683bf02a9b14b01090ec7",
    "nav_msgs/msg/Odometry": "cd5e73d190d741a2f92e81eda573aca7",
    "sensor_msgs/msg/Imu": "6a62c6daae103f4ff57a132d6f95cec2",
}
"""The written msgtypes -> their MD5 sums."""


def _nested(name: str) -> list[str]:
    """The types ``name`` uses, depth first in order of first use, each once."""
    seen: list[str] = []
    for line in _FIELDS[name].splitlines():
        field_type = line.split()[0].split("[")[0]
        if "/" in field_type:
            for t in (field_type, *_nested(field_type)):
                if t not in seen:
                    seen.append(t)
    return seen


def _full_definition(msgtype: str) -> str:
    """The ROS 1 full message definition of ``msgtype`` (``pkg/msg/Name``)."""
    name = msgtype.replace("/msg/", "/")
    return _FIELDS[name] + "".join(f"{'=' * 80}\nMSG: {t}\n{_FIELDS[t]}" for t in _nested(name))


ROS1_DEFINITIONS: dict[str, tuple[str, str]] = {t: (_full_definition(t), md5) for t, md5 in _MD5.items()}
"""msgtype -> (message definition, MD5 sum), as rosbags' Noetic ``generate_msgdef`` gives them."""


def ros1_definition(msgtype: str) -> tuple[str, str] | None:
    """``(message definition, MD5 sum)`` of ``msgtype`` (``pkg/msg/Name``), None when not listed."""
    return ROS1_DEFINITIONS.get(msgtype)
