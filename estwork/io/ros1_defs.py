"""Message definitions and MD5 sums of the ROS 1 (Noetic) types estwork writes to bags.

A ROS 1 bag's connection record carries the type's full definition and its MD5 sum;
rosbags computes both from its Noetic type store, whose import (about 170 generated
classes) costs a tenth of a second.  These are its values for the types the writers use
(:func:`ros1_definition`); a test compares them with rosbags'.
"""

from __future__ import annotations

__all__ = ["ROS1_DEFINITIONS", "ros1_definition"]

ROS1_DEFINITIONS: dict[str, tuple[str, str]] = {
    "geometry_msgs/msg/PointStamped": (
        (
            "std_msgs/Header header\n"
            "geometry_msgs/Point point\n"
            "================================================================================\n"
            "MSG: std_msgs/Header\n"
            "uint32 seq\n"
            "time stamp\n"
            "string frame_id\n"
            "================================================================================\n"
            "MSG: geometry_msgs/Point\n"
            "float64 x\n"
            "float64 y\n"
            "float64 z\n"
        ),
        "c63aecb41bfdfd6b7e1fac37c7cbe7bf",
    ),
    "geometry_msgs/msg/PoseStamped": (
        (
            "std_msgs/Header header\n"
            "geometry_msgs/Pose pose\n"
            "================================================================================\n"
            "MSG: std_msgs/Header\n"
            "uint32 seq\n"
            "time stamp\n"
            "string frame_id\n"
            "================================================================================\n"
            "MSG: geometry_msgs/Pose\n"
            "geometry_msgs/Point position\n"
            "geometry_msgs/Quaternion orientation\n"
            "================================================================================\n"
            "MSG: geometry_msgs/Point\n"
            "float64 x\n"
            "float64 y\n"
            "float64 z\n"
            "================================================================================\n"
            "MSG: geometry_msgs/Quaternion\n"
            "float64 x\n"
            "float64 y\n"
            "float64 z\n"
            "float64 w\n"
        ),
        "d3812c3cbc69362b77dc0b19b345f8f5",
    ),
    "geometry_msgs/msg/PoseWithCovarianceStamped": (
        (
            "std_msgs/Header header\n"
            "geometry_msgs/PoseWithCovariance pose\n"
            "================================================================================\n"
            "MSG: std_msgs/Header\n"
            "uint32 seq\n"
            "time stamp\n"
            "string frame_id\n"
            "================================================================================\n"
            "MSG: geometry_msgs/PoseWithCovariance\n"
            "geometry_msgs/Pose pose\n"
            "float64[36] covariance\n"
            "================================================================================\n"
            "MSG: geometry_msgs/Pose\n"
            "geometry_msgs/Point position\n"
            "geometry_msgs/Quaternion orientation\n"
            "================================================================================\n"
            "MSG: geometry_msgs/Point\n"
            "float64 x\n"
            "float64 y\n"
            "float64 z\n"
            "================================================================================\n"
            "MSG: geometry_msgs/Quaternion\n"
            "float64 x\n"
            "float64 y\n"
            "float64 z\n"
            "float64 w\n"
        ),
        "953b798c0f514ff060a53a3498ce6246",
    ),
    "geometry_msgs/msg/TransformStamped": (
        (
            "std_msgs/Header header\n"
            "string child_frame_id\n"
            "geometry_msgs/Transform transform\n"
            "================================================================================\n"
            "MSG: std_msgs/Header\n"
            "uint32 seq\n"
            "time stamp\n"
            "string frame_id\n"
            "================================================================================\n"
            "MSG: geometry_msgs/Transform\n"
            "geometry_msgs/Vector3 translation\n"
            "geometry_msgs/Quaternion rotation\n"
            "================================================================================\n"
            "MSG: geometry_msgs/Vector3\n"
            "float64 x\n"
            "float64 y\n"
            "float64 z\n"
            "================================================================================\n"
            "MSG: geometry_msgs/Quaternion\n"
            "float64 x\n"
            "float64 y\n"
            "float64 z\n"
            "float64 w\n"
        ),
        "b5764a33bfeb3588febc2682852579b0",
    ),
    "geometry_msgs/msg/Vector3Stamped": (
        (
            "std_msgs/Header header\n"
            "geometry_msgs/Vector3 vector\n"
            "================================================================================\n"
            "MSG: std_msgs/Header\n"
            "uint32 seq\n"
            "time stamp\n"
            "string frame_id\n"
            "================================================================================\n"
            "MSG: geometry_msgs/Vector3\n"
            "float64 x\n"
            "float64 y\n"
            "float64 z\n"
        ),
        "7b324c7325e683bf02a9b14b01090ec7",
    ),
    "nav_msgs/msg/Odometry": (
        (
            "std_msgs/Header header\n"
            "string child_frame_id\n"
            "geometry_msgs/PoseWithCovariance pose\n"
            "geometry_msgs/TwistWithCovariance twist\n"
            "================================================================================\n"
            "MSG: std_msgs/Header\n"
            "uint32 seq\n"
            "time stamp\n"
            "string frame_id\n"
            "================================================================================\n"
            "MSG: geometry_msgs/PoseWithCovariance\n"
            "geometry_msgs/Pose pose\n"
            "float64[36] covariance\n"
            "================================================================================\n"
            "MSG: geometry_msgs/Pose\n"
            "geometry_msgs/Point position\n"
            "geometry_msgs/Quaternion orientation\n"
            "================================================================================\n"
            "MSG: geometry_msgs/Point\n"
            "float64 x\n"
            "float64 y\n"
            "float64 z\n"
            "================================================================================\n"
            "MSG: geometry_msgs/Quaternion\n"
            "float64 x\n"
            "float64 y\n"
            "float64 z\n"
            "float64 w\n"
            "================================================================================\n"
            "MSG: geometry_msgs/TwistWithCovariance\n"
            "geometry_msgs/Twist twist\n"
            "float64[36] covariance\n"
            "================================================================================\n"
            "MSG: geometry_msgs/Twist\n"
            "geometry_msgs/Vector3 linear\n"
            "geometry_msgs/Vector3 angular\n"
            "================================================================================\n"
            "MSG: geometry_msgs/Vector3\n"
            "float64 x\n"
            "float64 y\n"
            "float64 z\n"
        ),
        "cd5e73d190d741a2f92e81eda573aca7",
    ),
    "sensor_msgs/msg/Imu": (
        (
            "std_msgs/Header header\n"
            "geometry_msgs/Quaternion orientation\n"
            "float64[9] orientation_covariance\n"
            "geometry_msgs/Vector3 angular_velocity\n"
            "float64[9] angular_velocity_covariance\n"
            "geometry_msgs/Vector3 linear_acceleration\n"
            "float64[9] linear_acceleration_covariance\n"
            "================================================================================\n"
            "MSG: std_msgs/Header\n"
            "uint32 seq\n"
            "time stamp\n"
            "string frame_id\n"
            "================================================================================\n"
            "MSG: geometry_msgs/Quaternion\n"
            "float64 x\n"
            "float64 y\n"
            "float64 z\n"
            "float64 w\n"
            "================================================================================\n"
            "MSG: geometry_msgs/Vector3\n"
            "float64 x\n"
            "float64 y\n"
            "float64 z\n"
        ),
        "6a62c6daae103f4ff57a132d6f95cec2",
    ),
}
"""msgtype -> (message definition, MD5 sum), as rosbags' Noetic ``generate_msgdef`` gives them."""


def ros1_definition(msgtype: str) -> tuple[str, str] | None:
    """``(message definition, MD5 sum)`` of ``msgtype`` (``pkg/msg/Name``), None when not listed."""
    return ROS1_DEFINITIONS.get(msgtype)
