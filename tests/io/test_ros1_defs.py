"""The ROS 1 definitions estwork writes without a type store are rosbags' own."""

from __future__ import annotations

import pytest
from rosbags.typesys import Stores, get_typestore

from estwork.io.bag_write import EXTRINSIC_TYPE, IMU_TYPE, TRUTH_TYPE, VECTOR_TYPE
from estwork.io.ros1_defs import ROS1_DEFINITIONS, ros1_definition

POSE_TYPES = (
    "geometry_msgs/msg/PoseStamped",
    "geometry_msgs/msg/PointStamped",
    "geometry_msgs/msg/PoseWithCovarianceStamped",
)


def test_every_written_type_is_listed() -> None:
    assert set(ROS1_DEFINITIONS) == {IMU_TYPE, TRUTH_TYPE, VECTOR_TYPE, EXTRINSIC_TYPE, *POSE_TYPES}
    assert ros1_definition("std_msgs/msg/String") is None


@pytest.mark.parametrize("msgtype", sorted(ROS1_DEFINITIONS))
def test_definitions_and_md5_sums_equal_the_noetic_type_store(msgtype: str) -> None:
    assert ros1_definition(msgtype) == get_typestore(Stores.ROS1_NOETIC).generate_msgdef(msgtype)
