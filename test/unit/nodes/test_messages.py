"""Message validation: every malformed case gives a reason, never an exception."""

from __future__ import annotations

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Point32, PolygonStamped, PoseStamped, PoseWithCovariance
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA, Float64MultiArray, MultiArrayDimension
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray

from fsp_ros.nodes.messages import (
    LEG_NAMES,
    Pose,
    Rejected,
    joint_state_message,
    leg_array_message,
    non_finite_field,
    parse_joint_state,
    parse_leg_array,
    parse_pose,
    parse_wrench,
    pose_message,
    stamp_seconds,
    wrench_message,
)


def stamp(seconds: float) -> Time:
    """A ``builtin_interfaces/Time`` of ``seconds`` (whole seconds and nanoseconds)."""
    whole = int(np.floor(seconds))
    return Time(sec=whole, nanosec=round((seconds - whole) * 1e9))


def _pose(position=(0.01, -0.02, 0.27), quaternion=(0.0, 0.0, 0.0, 1.0), frame="fsp_base") -> PoseStamped:
    return pose_message(stamp(12.5), frame, np.array(position), np.array(quaternion))


def test_pose_converts_to_position_and_rotation() -> None:
    q = Rotation.from_euler("xyz", [0.05, -0.03, 0.2]).as_quat()
    pose = parse_pose(_pose(quaternion=q), "fsp_base", 1e-3)
    assert isinstance(pose, Pose)
    np.testing.assert_allclose(pose.position, [0.01, -0.02, 0.27])
    np.testing.assert_allclose(pose.rotation, Rotation.from_quat(q).as_matrix(), atol=1e-15)


def test_quaternion_within_tolerance_is_normalised() -> None:
    q = Rotation.from_euler("xyz", [0.1, 0.0, -0.1]).as_quat() * (1.0 + 8e-4)
    pose = parse_pose(_pose(quaternion=q), "fsp_base", 1e-3)
    assert isinstance(pose, Pose)
    assert np.linalg.norm(pose.quaternion) == pytest.approx(1.0, abs=1e-15)
    np.testing.assert_allclose(pose.rotation @ pose.rotation.T, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(pose.rotation, Rotation.from_quat(q).as_matrix(), atol=1e-15)


@pytest.mark.parametrize(
    ("kwargs", "category", "text"),
    [
        (dict(quaternion=(0.0, 0.0, 0.0, 0.0)), "quaternion", "norm is 0"),
        (dict(quaternion=(0.0, 0.0, 0.0, 1.01)), "quaternion", "norm is 1.01"),
        (dict(quaternion=(0.0, 0.0, 0.0, 0.5)), "quaternion", "not within"),
        (dict(quaternion=(0.0, float("nan"), 0.0, 1.0)), "non_finite", "orientation"),
        (dict(position=(0.0, float("inf"), 0.27)), "non_finite", "position"),
        (dict(position=(float("nan"), 0.0, 0.27)), "non_finite", "position"),
        (dict(frame="world"), "frame_id", "'world'"),
    ],
)
def test_bad_poses_are_rejected_with_a_reason(kwargs, category, text) -> None:
    result = parse_pose(_pose(**kwargs), "fsp_base", 1e-3)
    assert isinstance(result, Rejected)
    assert result.category == category
    assert text in result.reason


def _joint_state(names, position, effort=()) -> JointState:
    message = JointState()
    message.name = list(names)
    message.position = [float(v) for v in position]
    message.effort = [float(v) for v in effort]
    return message


def test_joint_state_is_matched_by_name_in_any_order() -> None:
    order = [3, 0, 5, 1, 4, 2]
    values = np.array([0.281, 0.282, 0.283, 0.284, 0.285, 0.286])
    message = _joint_state([LEG_NAMES[i] for i in order], values[order], values[order] * 100)
    arrays = parse_joint_state(message, ("position", "effort"))
    assert not isinstance(arrays, Rejected)
    np.testing.assert_array_equal(arrays["position"], values)
    np.testing.assert_array_equal(arrays["effort"], values * 100)


@pytest.mark.parametrize(
    ("names", "position", "effort", "category", "text"),
    [
        (LEG_NAMES[:5], [0.28] * 5, (), "names", "missing ['leg_6']"),
        ((*LEG_NAMES, "leg_7"), [0.28] * 7, (), "names", "unexpected ['leg_7']"),
        ((*LEG_NAMES[:5], "leg_1"), [0.28] * 6, (), "names", "duplicate"),
        (LEG_NAMES, [0.28] * 5, (), "size", "position has 5 values"),
        (LEG_NAMES, [0.28] * 6, [80.0] * 3, "size", "effort has 3 values"),
        (LEG_NAMES, [0.28] * 6, (), "size", "effort has 0 values"),
        (LEG_NAMES, [0.28] * 5 + [float("nan")], [1.0] * 6, "non_finite", "position"),
        (LEG_NAMES, [0.28] * 6, [1.0] * 5 + [float("-inf")], "non_finite", "effort"),
    ],
)
def test_bad_joint_states_are_rejected(names, position, effort, category, text) -> None:
    result = parse_joint_state(_joint_state(names, position, effort), ("position", "effort"))
    assert isinstance(result, Rejected)
    assert result.category == category
    assert text in result.reason


def test_wrench_parsing() -> None:
    values = np.array([1.0, -2.0, -200.0, 0.1, 0.2, -0.3])
    message = wrench_message(stamp(1.0), "fsp_base", values)
    np.testing.assert_array_equal(parse_wrench(message, "fsp_base"), values)
    wrong_frame = parse_wrench(message, "fsp_platform")
    assert isinstance(wrong_frame, Rejected) and wrong_frame.category == "frame_id"
    message.wrench.torque.y = float("nan")
    nan = parse_wrench(message, "fsp_base")
    assert isinstance(nan, Rejected) and nan.category == "non_finite"


def test_leg_arrays() -> None:
    values = np.arange(6.0) * 10
    message = leg_array_message(values)
    assert message.layout.dim[0].label == "leg" and message.layout.dim[0].size == 6
    np.testing.assert_array_equal(parse_leg_array(message, "pzt_voltage"), values)
    bare = Float64MultiArray(data=list(values))
    np.testing.assert_array_equal(parse_leg_array(bare, "pzt_voltage"), values)
    for data in ([1.0] * 5, [1.0] * 7, []):
        result = parse_leg_array(Float64MultiArray(data=data), "pzt_voltage")
        assert isinstance(result, Rejected) and result.category == "size"
        assert f"{len(data)} values" in result.reason
    mislabelled = leg_array_message(values)
    mislabelled.layout.dim = [MultiArrayDimension(label="joint", size=6, stride=6)]
    assert isinstance(parse_leg_array(mislabelled, "pzt_voltage"), Rejected)
    nan = leg_array_message(np.array([1.0, 2.0, np.nan, 4.0, 5.0, 6.0]))
    result = parse_leg_array(nan, "pzt_voltage")
    assert isinstance(result, Rejected) and result.category == "non_finite"


def test_builders() -> None:
    message = joint_state_message(stamp(3.25), np.arange(6.0), np.ones(6))
    assert list(message.name) == list(LEG_NAMES)
    assert stamp_seconds(message.header.stamp) == 3.25
    assert list(message.effort) == [1.0] * 6
    assert list(joint_state_message(stamp(0.0), np.arange(6.0)).effort) == []
    q = Rotation.from_euler("xyz", [0.0, 0.1, 0.0]).as_quat()
    pose = pose_message(stamp(1.0), "fsp_base", np.array([1.0, 2.0, 3.0]), q)
    assert pose.header.frame_id == "fsp_base"
    assert [pose.pose.orientation.x, pose.pose.orientation.y, pose.pose.orientation.z, pose.pose.orientation.w] == list(q)


def _markers() -> MarkerArray:
    """Two markers of three points and two colours each, every number finite."""
    markers = []
    for index in range(2):
        marker = Marker(id=index)
        marker.pose.position.z = 0.27
        marker.points = [Point(x=0.01 * i, y=-0.02, z=0.3) for i in range(3)]
        marker.colors = [ColorRGBA(r=0.5, g=0.5, b=0.5, a=1.0) for _ in range(2)]
        markers.append(marker)
    return MarkerArray(markers=markers)


def _polygon() -> PolygonStamped:
    """A triangle (float32 points), every number finite."""
    message = PolygonStamped()
    message.polygon.points = [Point32(x=float(i), y=1.0, z=2.0) for i in range(3)]
    return message


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_field_finds_a_value_nested_in_sequences_once_the_layout_is_cached(bad: float) -> None:
    # the first calls on finite messages parse and cache each class's layout
    assert non_finite_field(_markers()) is None
    assert non_finite_field(_polygon()) is None
    markers = _markers()
    markers.markers[1].points[2].y = bad
    assert non_finite_field(markers) == "markers[1].points[2].y"
    markers = _markers()
    markers.markers[0].colors[1].a = bad  # float32 inside a sequence of messages inside a sequence
    assert non_finite_field(markers) == "markers[0].colors[1].a"
    markers = _markers()
    markers.markers[1].pose.orientation.w = bad  # nested messages inside a sequence
    assert non_finite_field(markers) == "markers[1].pose.orientation.w"
    polygon = _polygon()
    polygon.polygon.points[1].z = bad
    assert non_finite_field(polygon) == "polygon.points[1].z"


def test_non_finite_field_reports_the_first_field_in_declaration_order() -> None:
    markers = _markers()
    markers.markers[1].points[0].x = np.nan
    markers.markers[0].scale.x = np.inf  # marker 0 comes first, and scale before points
    markers.markers[0].points[1].z = np.nan
    assert non_finite_field(markers) == "markers[0].scale.x"


@pytest.mark.parametrize("count", [1, 64, 65, 500])  # value by value up to 64, numpy beyond
def test_non_finite_field_checks_float_arrays_of_any_length(count: int) -> None:
    finite = np.linspace(-1.0, 1.0, count)
    point = JointTrajectoryPoint(positions=finite.tolist(), velocities=[])
    trajectory = JointTrajectory(points=[point, JointTrajectoryPoint(positions=finite.tolist())])
    assert non_finite_field(trajectory) is None
    bad = finite.copy()
    bad[count - 1] = np.nan
    trajectory.points[1].velocities = bad.tolist()
    assert non_finite_field(trajectory) == "points[1].velocities"
    covariance = PoseWithCovariance()
    assert non_finite_field(covariance) is None
    covariance.covariance[35] = -np.inf  # a fixed-size float64 array (numpy on the message)
    assert non_finite_field(covariance) == "covariance"


def test_non_finite_field_on_the_published_messages() -> None:
    assert non_finite_field(joint_state_message(stamp(1.0), np.full(6, 0.27), np.zeros(6))) is None
    assert non_finite_field(joint_state_message(stamp(1.0), np.full(6, 0.27), np.array([0, 0, 0, np.nan, 0, 0]))) == "effort"
    assert non_finite_field(leg_array_message(np.array([1.0, 2, 3, 4, 5, np.inf]))) == "data"
    pose = _pose(quaternion=(0.0, 0.0, 0.0, np.nan))
    assert non_finite_field(pose) == "pose.orientation.w"
    assert non_finite_field(_pose()) is None
