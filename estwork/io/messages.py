"""The ROS message types estwork reads and writes: one spec each.

A :class:`MessageSpec` names a type in ROS 1 and ROS 2, says what role its
topics play, gives its float layout by attribute path and maps the decoded
floats to named columns (``px``, ``qw``, ``wx`` ...).  Readers and writers ask
a spec for columns by name; nothing outside this module knows where a field
sits in a message.  Adding a fixed-layout type is one entry in :data:`SPECS`.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from estwork.conventions import QUAT_COLUMNS
from estwork.io.rosmsg import Decoded, MsgLayout
from estwork.io.schema import POSE_VAR_COLUMNS
from estwork.typing import FloatArray

__all__ = [
    "LAYOUTS",
    "SPECS",
    "MessageRole",
    "MessageSpec",
    "TopicRole",
    "is_extrinsic_topic",
    "is_truth_topic",
    "spec_for",
    "topic_role",
]

_XYZ = ("x", "y", "z")
_XYZW = ("x", "y", "z", "w")
_COV6_DIAG = (0, 7, 14, 21, 28, 35)
"""Indices of the diagonal of a row-major 6x6 covariance."""


class MessageRole(enum.Enum):
    """What a message type carries.

    Attributes:
        IMU: Gyro, specific force and optionally orientation (``sensor_msgs/Imu``).
        POSE: Position and orientation of a frame (pose, transform, odometry).
        POSITION: Position only (``PointStamped``).
        VECTOR: A stamped 3-vector (truth velocity or biases, by topic name).
    """

    IMU = "imu"
    POSE = "pose"
    POSITION = "position"
    VECTOR = "vector"


class TopicRole(enum.Enum):
    """What a topic of a bag is used for (message role plus topic naming conventions)."""

    IMU = "imu"
    POSE = "pose"
    POSITION = "position"
    TRUTH = "truth"
    TRUTH_VELOCITY = "truth.velocity"
    TRUTH_BIAS_ACCEL = "truth.bias_accel"
    TRUTH_BIAS_GYRO = "truth.bias_gyro"
    EXTRINSIC = "extrinsic"
    OTHER = "other"


def _vec(prefix: str, names: Sequence[str]) -> tuple[str, ...]:
    return tuple(f"{prefix}.{n}" for n in names)


def _arr(prefix: str, n: int) -> tuple[str, ...]:
    return tuple(f"{prefix}[{i}]" for i in range(n))


def _named(columns: Sequence[str], paths: Sequence[str]) -> tuple[tuple[str, str], ...]:
    return tuple(zip(columns, paths, strict=True))


@dataclass(frozen=True, slots=True)
class MessageSpec:
    """One fixed-layout message type.

    Attributes:
        layout: Float layout (ROS 2 style name, child frame, attribute path of each float64).
        role: What the type carries.
        columns: ``(column, attribute path)`` of every float the readers use, in decoding order.
            Column names are the canonical ones (``px py pz qx qy qz qw``, ``wx wy wz ax ay az``,
            ``var_*``) where the field maps to one, else named for the field
            (``orientation_cov0``, ``vx_b`` for a body-frame twist, ``x y z`` of a vector).
        empty_orientation_cov0: Value of ``orientation_covariance[0]`` that marks "no
            orientation" when writing (REP 145), for types with that field.
    """

    layout: MsgLayout
    role: MessageRole
    columns: tuple[tuple[str, str], ...]
    empty_orientation_cov0: float | None = None

    @property
    def name(self) -> str:
        """ROS 2 type name (``sensor_msgs/msg/Imu``)."""
        return self.layout.msgtype

    @property
    def ros1_name(self) -> str:
        """ROS 1 type name (``sensor_msgs/Imu``)."""
        return self.layout.msgtype.replace("/msg/", "/")

    @property
    def column_names(self) -> tuple[str, ...]:
        """Names of the decoded columns, in decoding order."""
        return tuple(c for c, _ in self.columns)

    @property
    def fields(self) -> tuple[int, ...]:
        """Layout indices of the decoded floats, in decoding order."""
        return tuple(self.layout.index(path) for _, path in self.columns)

    def has(self, *names: str) -> bool:
        """Whether every column in ``names`` is decoded for this type."""
        have = self.column_names
        return all(n in have for n in names)

    def values(self, decoded: Decoded, names: Sequence[str]) -> FloatArray:
        """Named columns of decoded messages of this type.

        Args:
            decoded: Messages decoded with :attr:`fields`.
            names: Column names.

        Returns:
            The values, shape (N, len(names)).

        Raises:
            KeyError: A name is not a column of this type.
        """
        paths = dict(self.columns)
        wanted = [paths[n] for n in names]
        idx = [decoded.fields.index(decoded.layout.index(p)) for p in wanted]
        if idx == list(range(idx[0], idx[0] + len(idx))):  # a run of columns: a view, no copy
            return decoded.floats[:, idx[0] : idx[0] + len(idx)]
        return decoded.select(wanted)

    def layout_floats(self, values: Mapping[str, FloatArray], n: int) -> FloatArray:
        """Floats in layout order from named columns, zero where none is given.

        Args:
            values: Column name to its values, each shape (n,).
            n: Number of messages.

        Returns:
            Float64 fields in layout order, shape (n, layout.n_floats).

        Raises:
            KeyError: A name is not a column of this type.
        """
        paths = dict(self.columns)
        out = np.zeros((n, self.layout.n_floats), dtype=np.float64)
        if self.empty_orientation_cov0 is not None:
            out[:, self.layout.index(paths["orientation_cov0"])] = self.empty_orientation_cov0
        for name, column in values.items():
            out[:, self.layout.index(paths[name])] = column
        return out


_POSE_COLUMNS = ("px", "py", "pz", *QUAT_COLUMNS)

SPECS: dict[str, MessageSpec] = {
    spec.name: spec
    for spec in (
        MessageSpec(
            MsgLayout(
                "sensor_msgs/msg/Imu",
                child_frame=False,
                fields=(
                    *_vec("orientation", _XYZW),
                    *_arr("orientation_covariance", 9),
                    *_vec("angular_velocity", _XYZ),
                    *_arr("angular_velocity_covariance", 9),
                    *_vec("linear_acceleration", _XYZ),
                    *_arr("linear_acceleration_covariance", 9),
                ),
            ),
            MessageRole.IMU,
            _named(
                (
                    *("wx", "wy", "wz", "ax", "ay", "az", "qx", "qy", "qz", "qw", "orientation_cov0"),
                    *("var_wx", "var_wy", "var_wz", "var_ax", "var_ay", "var_az"),
                ),
                (
                    *_vec("angular_velocity", _XYZ),
                    *_vec("linear_acceleration", _XYZ),
                    *_vec("orientation", _XYZW),
                    "orientation_covariance[0]",
                    *(f"angular_velocity_covariance[{k}]" for k in (0, 4, 8)),
                    *(f"linear_acceleration_covariance[{k}]" for k in (0, 4, 8)),
                ),
            ),
            empty_orientation_cov0=-1.0,
        ),
        MessageSpec(
            MsgLayout(
                "geometry_msgs/msg/PoseStamped",
                child_frame=False,
                fields=(*_vec("pose.position", _XYZ), *_vec("pose.orientation", _XYZW)),
            ),
            MessageRole.POSE,
            _named(_POSE_COLUMNS, (*_vec("pose.position", _XYZ), *_vec("pose.orientation", _XYZW))),
        ),
        MessageSpec(
            MsgLayout(
                "geometry_msgs/msg/PoseWithCovarianceStamped",
                child_frame=False,
                fields=(
                    *_vec("pose.pose.position", _XYZ),
                    *_vec("pose.pose.orientation", _XYZW),
                    *_arr("pose.covariance", 36),
                ),
            ),
            MessageRole.POSE,
            _named(
                (*_POSE_COLUMNS, *POSE_VAR_COLUMNS),
                (
                    *_vec("pose.pose.position", _XYZ),
                    *_vec("pose.pose.orientation", _XYZW),
                    *(f"pose.covariance[{k}]" for k in _COV6_DIAG),
                ),
            ),
        ),
        MessageSpec(
            MsgLayout(
                "geometry_msgs/msg/TransformStamped",
                child_frame=True,
                fields=(*_vec("transform.translation", _XYZ), *_vec("transform.rotation", _XYZW)),
            ),
            MessageRole.POSE,
            _named(_POSE_COLUMNS, (*_vec("transform.translation", _XYZ), *_vec("transform.rotation", _XYZW))),
        ),
        MessageSpec(
            MsgLayout("geometry_msgs/msg/PointStamped", child_frame=False, fields=_vec("point", _XYZ)),
            MessageRole.POSITION,
            _named(("px", "py", "pz"), _vec("point", _XYZ)),
        ),
        MessageSpec(
            MsgLayout("geometry_msgs/msg/Vector3Stamped", child_frame=False, fields=_vec("vector", _XYZ)),
            MessageRole.VECTOR,
            _named(_XYZ, _vec("vector", _XYZ)),
        ),
        MessageSpec(
            MsgLayout(
                "nav_msgs/msg/Odometry",
                child_frame=True,
                fields=(
                    *_vec("pose.pose.position", _XYZ),
                    *_vec("pose.pose.orientation", _XYZW),
                    *_arr("pose.covariance", 36),
                    *_vec("twist.twist.linear", _XYZ),
                    *_vec("twist.twist.angular", _XYZ),
                    *_arr("twist.covariance", 36),
                ),
            ),
            MessageRole.POSE,
            _named(
                (*_POSE_COLUMNS, *POSE_VAR_COLUMNS, "vx_b", "vy_b", "vz_b", "wx", "wy", "wz"),
                (
                    *_vec("pose.pose.position", _XYZ),
                    *_vec("pose.pose.orientation", _XYZW),
                    *(f"pose.covariance[{k}]" for k in _COV6_DIAG),
                    *_vec("twist.twist.linear", _XYZ),
                    *_vec("twist.twist.angular", _XYZ),
                ),
            ),
        ),
    )
}
"""Every supported message type by ROS 2 name."""

LAYOUTS: dict[str, MsgLayout] = {name: spec.layout for name, spec in SPECS.items()}
"""The float layout of each supported type (for the codec's callers and the tests)."""

_BY_ROS1_NAME = {spec.ros1_name: spec for spec in SPECS.values()}


def spec_for(msgtype: str) -> MessageSpec | None:
    """The spec of a type given by its ROS 2 or ROS 1 name, None when unsupported."""
    return SPECS.get(msgtype) or _BY_ROS1_NAME.get(msgtype)


def is_extrinsic_topic(topic: str) -> bool:
    """Whether a topic carries the pose sensor's extrinsic (``…/extrinsic``)."""
    return topic.rstrip("/").endswith("/extrinsic")


def is_truth_topic(topic: str) -> bool:
    """Whether a topic name marks ground truth (``truth`` or ``groundtruth`` in it)."""
    name = topic.lower().replace("_", "").replace("-", "")
    return "truth" in name


_TRUTH_VECTORS = {
    "velocity": TopicRole.TRUTH_VELOCITY,
    "bias_accel": TopicRole.TRUTH_BIAS_ACCEL,
    "bias_gyro": TopicRole.TRUTH_BIAS_GYRO,
}


def topic_role(topic: str, msgtype: str) -> TopicRole:
    """What a topic is used for, from its message type and name.

    ``Vector3Stamped`` topics ``<truth>/velocity``, ``<truth>/bias_accel`` and
    ``<truth>/bias_gyro`` belong to a truth topic; a ``TransformStamped`` on
    ``<pose>/extrinsic`` is the sensor extrinsic; pose types on a topic whose name
    says truth are ground truth.
    """
    spec = spec_for(msgtype)
    if spec is None:
        return TopicRole.OTHER
    parent, _, leaf = topic.rpartition("/")
    if spec.role is MessageRole.VECTOR:
        return _TRUTH_VECTORS.get(leaf, TopicRole.OTHER) if is_truth_topic(parent) else TopicRole.OTHER
    if spec.name == "geometry_msgs/msg/TransformStamped" and is_extrinsic_topic(topic):
        return TopicRole.EXTRINSIC
    if spec.role is MessageRole.IMU:
        return TopicRole.IMU
    if is_truth_topic(topic):
        return TopicRole.TRUTH
    return TopicRole.POSITION if spec.role is MessageRole.POSITION else TopicRole.POSE
