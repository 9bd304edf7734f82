"""Targets, twists and trajectories in the three frames: each frame_id maps to its kind, every malformed
message gives a reason (never an exception); the soft limits' infinities arrive as doubles from each
way a parameter is given (YAML's ``.inf``, and the text ``inf`` that ``ros2 param load`` makes of it)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Transform, Twist, TwistStamped
from rclpy.parameter import get_parameter_value
from scipy.spatial.transform import Rotation
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from fsp_ros.core.timed_path import MAX_WAYPOINTS
from fsp_ros.nodes.ik_node import SPECS
from fsp_ros.nodes.messages import FramedPose, Rejected, parse_target, parse_trajectory, parse_twist, pose_message
from fsp_ros.nodes.parameters import coerced_value

FRAMES = {"fsp_base": "base", "fsp_work": "work", "fsp_tool": "tool"}
SPEC = {spec.name: spec for spec in SPECS}


def _twist(frame="fsp_tool", values=(0.001, 0.0, 0.0, 0.0, 0.0, 0.01)) -> TwistStamped:
    message = TwistStamped()
    message.header.frame_id = frame
    t = message.twist
    t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z = values
    return message


def _trajectory(count=3, frame="fsp_work", velocities=True, joints=("tool",)) -> MultiDOFJointTrajectory:
    message = MultiDOFJointTrajectory()
    message.header.frame_id = frame
    message.joint_names = list(joints)
    for index in range(count):
        point = MultiDOFJointTrajectoryPoint()
        transform = Transform()
        transform.translation.x = 0.001 * index
        qx, qy, qz, qw = Rotation.from_euler("z", 0.01 * index).as_quat()
        transform.rotation.x, transform.rotation.y, transform.rotation.z, transform.rotation.w = qx, qy, qz, qw
        point.transforms = [transform]
        if velocities:
            twist = Twist()
            twist.linear.x = 0.001 if index < count - 1 else 0.0
            point.velocities = [twist]
        point.time_from_start = Duration(sec=index, nanosec=500_000_000)
        message.points.append(point)
    return message


@pytest.mark.parametrize(("frame", "kind"), list(FRAMES.items()))
def test_a_target_in_each_frame_gives_its_kind(frame, kind) -> None:
    message = pose_message(Time(), frame, np.array([0.001, 0.0, 0.27]), np.array([0.0, 0.0, 0.0, 1.0]))
    target = parse_target(message, FRAMES, 1e-3)
    assert isinstance(target, FramedPose) and target.frame == kind
    np.testing.assert_array_equal(target.pose.position, [0.001, 0.0, 0.27])


def test_a_target_in_another_frame_is_rejected_naming_the_accepted_ones() -> None:
    message = pose_message(Time(), "map", np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]))
    rejected = parse_target(message, FRAMES, 1e-3)
    assert isinstance(rejected, Rejected) and rejected.category == "frame_id"
    assert "'map'" in rejected.reason and "'fsp_work'" in rejected.reason


def test_twists_parse_and_bad_ones_are_rejected() -> None:
    twist = parse_twist(_twist(), FRAMES)
    assert not isinstance(twist, Rejected) and twist.frame == "tool"
    np.testing.assert_array_equal(twist.linear, [0.001, 0.0, 0.0])
    np.testing.assert_array_equal(twist.angular, [0.0, 0.0, 0.01])
    assert parse_twist(_twist("odom"), FRAMES).category == "frame_id"
    bad = parse_twist(_twist(values=(0.0, math.nan, 0.0, 0.0, 0.0, 0.0)), FRAMES)
    assert bad.category == "non_finite" and "twist is not finite" in bad.reason


def test_a_trajectory_parses_to_times_poses_and_velocities() -> None:
    waypoints = parse_trajectory(_trajectory(), FRAMES, 1e-3, MAX_WAYPOINTS)
    assert not isinstance(waypoints, Rejected) and waypoints.frame == "work"
    np.testing.assert_allclose(waypoints.times, [0.5, 1.5, 2.5], rtol=0, atol=1e-15)
    np.testing.assert_allclose(waypoints.positions[:, 0], [0.0, 0.001, 0.002], atol=0)
    np.testing.assert_allclose(waypoints.rotations[2], Rotation.from_euler("z", 0.02).as_matrix(), atol=1e-15)
    np.testing.assert_array_equal(waypoints.velocities[:, 0], [0.001, 0.001, 0.0])
    assert np.all(waypoints.angular_velocities == 0.0)
    without = parse_trajectory(_trajectory(velocities=False), FRAMES, 1e-3, MAX_WAYPOINTS)
    assert without.velocities is None and without.angular_velocities is None


def _drop_a_velocity(message):
    message.points[1].velocities = []
    return message


def _two_transforms(message):
    message.points[2].transforms = [Transform(), Transform()]
    return message


def _bad_quaternion(message):
    message.points[1].transforms[0].rotation.w = 2.0
    return message


def _nan_velocity(message):
    message.points[0].velocities[0].angular.y = math.inf
    return message


@pytest.mark.parametrize(("change", "category", "text"), [
    (lambda m: _trajectory(frame="map"), "frame_id", "frame_id is 'map'"),
    (lambda m: _trajectory(joints=()), "joints", "0 joint names, expected 1"),
    (lambda m: _trajectory(joints=("a", "b")), "joints", "2 joint names"),
    (lambda m: _trajectory(count=0), "size", "no points"),
    (_drop_a_velocity, "size", "point 1 has 0 velocities"),
    (_two_transforms, "size", "point 2 has 2 transforms"),
    (_bad_quaternion, "quaternion", "point 1: quaternion norm"),
    (_nan_velocity, "non_finite", "point 0: velocity is not finite"),
])
def test_bad_trajectories_are_rejected_with_a_reason(change, category, text) -> None:
    rejected = parse_trajectory(change(_trajectory()), FRAMES, 1e-3, MAX_WAYPOINTS)
    assert isinstance(rejected, Rejected) and rejected.category == category, rejected
    assert text in rejected.reason, rejected.reason


def test_too_many_points_are_rejected_from_the_count() -> None:
    rejected = parse_trajectory(_trajectory(count=5), FRAMES, 1e-3, 4)
    assert rejected.category == "size" and "5 points, at most 4" in rejected.reason


@pytest.mark.parametrize("name", ["limits.work_min", "limits.work_max"])
def test_soft_limit_infinities_arrive_as_doubles_however_they_are_given(name) -> None:
    spec = SPEC[name]
    assert spec.infinite and all(math.isinf(value) for value in spec.default)
    # a parameters file, -p and ros2 param set: YAML reads .inf as a double
    assert yaml.safe_load("[-.inf, 0.01, .inf, -.inf, .inf, 0.0]") == [-math.inf, 0.01, math.inf, -math.inf, math.inf, 0.0]
    # ros2 param load: rclpy re-reads str() of the list, which writes inf, as YAML: the infinities become
    # strings, so a list of them only is a string array and a mixed one a single string
    loaded = get_parameter_value(str(spec.default))
    assert list(loaded.string_array_value) == [str(value) for value in spec.default]
    assert coerced_value(spec, list(loaded.string_array_value)) == spec.default
    mixed = [-math.inf, 0.01, math.inf, -math.inf, math.inf, 0.0]
    loaded = get_parameter_value(str(mixed))
    assert loaded.string_value == "[-inf, 0.01, inf, -inf, inf, 0.0]"
    assert coerced_value(spec, loaded.string_value) == mixed
    assert coerced_value(spec, "[-.inf, 0.01, .inf, -.inf, .inf, 0.0]") == mixed


def test_other_doubles_still_refuse_infinite_text() -> None:
    assert coerced_value(SPEC["frames.work"], ["inf", "0.0", "0.0", "0.0", "0.0", "0.0"]) is None
    assert coerced_value(SPEC["speed_scale"], "inf") is None
