"""ik_node with work and tool frames over DDS (one process, real timer): a target in a tilted, offset work
frame is reached at scipy's transform of it; a relative move in the tool frame goes along the tilted tool
axis; a target past a soft limit is refused with the reason in the status; a twist stream moves the
setpoint and the dead-man stops it; a MultiDOFJointTrajectory circle is followed within 1 µm at its
stamps; a trajectory that leaves the stroke is refused whole; a frame change while moving is refused;
fk_node and platform_visualizer read the same tool frame, and motion.pivot is an alias of its origin."""

from __future__ import annotations

import math

import numpy as np
import pytest
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import PoseStamped, Transform, Twist, TwistStamped
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from ros_harness import harness, overrides, status_values, target_message
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from fsp_ros.core.errors import ConfigError
from fsp_ros.core.kinematics import leg_lengths, solve_inverse
from fsp_ros.core.markers import platform_scene
from fsp_ros.core.motion import PLANNING_MARGIN
from fsp_ros.nodes import status_keys
from fsp_ros.nodes.fk_node import FkNode
from fsp_ros.nodes.ik_node import IkNode
from fsp_ros.nodes.messages import LEG_NAMES, stamp_seconds
from fsp_ros.nodes.platform_visualizer import PlatformVisualizer

SPEED = 0.005  # m/s, motion.max_linear_velocity
ACCELERATION = 0.05  # m/s², motion.max_linear_acceleration
INF = math.inf
#: A work frame 3 mm / -2 mm off fsp_base's axis at the home height, tilted 20 mrad about x and 10 mrad about
#: y, turned 0.3 rad; a tool 40 mm above the platform origin, tilted 30 mrad about y.
WORK = [0.003, -0.002, 0.27, 0.02, 0.01, 0.3]
TOOL = [0.0, 0.0, 0.04, 0.0, 0.03, 0.0]
#: The nodes under test run in a namespace of their own: a node another test process left running in
#: the same domain (the root namespace) cannot mix its outputs into theirs.
NS = "/frames_test"


class FramesRig:
    """ik_node alone (no plant) with the probe's target, twist and trajectory publishers and collectors."""

    def __init__(self, rig, collect=("leg_lengths", "setpoint_pose", "work_pose"), **parameters) -> None:
        self.rig = rig
        values = dict(diagnostics_period=0.1, motion__max_linear_velocity=SPEED,
                      motion__max_linear_acceleration=ACCELERATION, frames__work=WORK, frames__tool=TOOL)
        self.node = rig.add(IkNode(context=rig.context, namespace=NS,
                                   parameter_overrides=overrides(**{**values, **parameters})))
        self.targets = rig.publisher(PoseStamped, f"{NS}/target_pose")
        self.twists = rig.publisher(TwistStamped, f"{NS}/target_twist")
        self.trajectories = rig.publisher(MultiDOFJointTrajectory, f"{NS}/target_trajectory")
        # each 1 kHz output collected costs the one executor's thread, which also runs the tick
        self.lengths = rig.collect(JointState, f"{NS}/leg_lengths", 2000) if "leg_lengths" in collect else []
        self.setpoints = rig.collect(PoseStamped, f"{NS}/setpoint_pose", 2000)
        self.work_poses = rig.collect(PoseStamped, f"{NS}/work_pose", 2000) if "work_pose" in collect else []
        rig.wait_connected(self.targets, self.twists, self.trajectories, *(f"{NS}/{topic}" for topic in collect))

    def move(self, pose, frame: str, timeout: float = 20.0) -> None:
        """Send a target in ``frame`` and spin until its move is over."""
        moves = self.node.controller.moves
        self.targets.publish(target_message(np.asarray(pose, dtype=np.float64), 1.0, frame))
        assert self.rig.spin_until(lambda: self.node.controller.moves > moves, timeout), (
            self.node.controller.last_refusal, dict(self.node.rejections))
        self.settle(timeout)

    def settle(self, timeout: float = 20.0) -> None:
        """Spin until the setpoint rests and the probe has its setpoint from the move's end on (a loaded
        probe may still be working through the setpoints queued before)."""
        controller = self.node.controller
        assert self.rig.spin_until(controller.at_rest, timeout)
        assert self.rig.spin_until(lambda: bool(self.setpoints) and stamp_seconds(
            self.setpoints[-1].header.stamp) >= controller.moved_until, timeout)
        if self.lengths:
            assert self.rig.spin_until(lambda: stamp_seconds(self.lengths[-1].header.stamp) >= controller.moved_until,
                                       timeout)
        if self.work_poses:
            assert self.rig.spin_until(
                lambda: stamp_seconds(self.work_poses[-1].header.stamp) >= controller.moved_until, timeout)

    def set_parameter(self, name: str, value: object):
        """The result of setting one of ik_node's parameters over its service."""
        request = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
        return self.rig.call(SetParameters, f"{NS}/ik_node/set_parameters", request).results[0]


def _pose_of(message: PoseStamped) -> tuple[np.ndarray, Rotation]:
    p, o = message.pose.position, message.pose.orientation
    return np.array([p.x, p.y, p.z]), Rotation.from_quat([o.x, o.y, o.z, o.w])


def _in_work(message: PoseStamped) -> tuple[np.ndarray, Rotation]:
    """A setpoint_pose (the tool frame in fsp_base) in the work frame, by scipy."""
    position, rotation = _pose_of(message)
    work = Rotation.from_euler("xyz", WORK[3:])
    return work.inv().apply(position - WORK[:3]), work.inv() * rotation


def test_a_work_frame_target_is_reached_and_a_tool_frame_move_goes_along_the_tilted_axis(platform) -> None:
    with harness() as rig:
        ops = FramesRig(rig)
        target = np.array([0.002, -0.001, 0.003, 0.004, -0.003, 0.01])
        ops.move(target, "fsp_work")
        # setpoint_pose is the tool frame in fsp_base: (p_W + R_W q, R_W Q), by scipy
        work = Rotation.from_euler("xyz", WORK[3:])
        turn = Rotation.from_euler("xyz", target[3:])
        position, rotation = _pose_of(ops.setpoints[-1])
        np.testing.assert_allclose(position, np.asarray(WORK[:3]) + work.apply(target[:3]), rtol=0, atol=1e-15)
        assert (rotation * (work * turn).inv()).magnitude() < 1e-12
        # work_pose is the same in the work frame, with the same stamp
        assert ops.work_poses[-1].header.frame_id == "fsp_work"
        assert ops.work_poses[-1].header.stamp == ops.setpoints[-1].header.stamp
        place, axes = _pose_of(ops.work_poses[-1])
        np.testing.assert_allclose(place, target[:3], rtol=0, atol=1e-15)
        assert (axes * turn.inv()).magnitude() < 1e-12
        # the command: the core's inverse of the platform origin under the tool
        tool = Rotation.from_euler("xyz", TOOL[3:])
        platform_rotation = rotation * tool.inv()
        origin = position - platform_rotation.apply(TOOL[:3])
        expected = np.atleast_2d(solve_inverse(platform, origin, platform_rotation.as_matrix()).commanded_lengths)[0]
        np.testing.assert_allclose(ops.lengths[-1].position, expected, rtol=0, atol=1e-14)
        # 1 mm along the tool's own z, relative to the setpoint: along the tilted axis
        before = len(ops.setpoints)
        ops.move([0.0, 0.0, 0.001, 0.0, 0.0, 0.0], "fsp_tool")
        moved = np.array([_pose_of(m)[0] for m in ops.setpoints[before - 1:]])
        axis = rotation.apply([0.0, 0.0, 1.0])
        off_axis = np.linalg.norm(np.cross(moved - position, axis), axis=1)
        print(f"fsp_tool 1 mm z: {np.linalg.norm(moved[-1] - position) * 1e6:.6f} um along an axis "
              f"{math.degrees(math.acos(axis[2])):.3f} deg from fsp_base z, at most {off_axis.max() * 1e12:.3g} pm off it")
        np.testing.assert_allclose(moved[-1] - position, 0.001 * axis, rtol=0, atol=1e-15)
        assert off_axis.max() < 1e-14
        assert (_pose_of(ops.setpoints[-1])[1] * rotation.inv()).magnitude() < 1e-12


def test_a_target_past_a_soft_limit_is_refused_with_the_reason_in_the_status_and_frames_change_at_rest_only(
        platform) -> None:
    with harness() as rig:
        ops = FramesRig(rig, limits__work_max=[INF, INF, 0.005, INF, INF, INF])
        ops.move([0.0, 0.0, 0.0, 0.0, 0.0, 0.0], "fsp_work")  # from home (outside: the tool is 40 mm up) inside
        moves = ops.node.controller.moves
        held = list(ops.lengths[-1].position)
        ops.targets.publish(target_message(np.array([0.0, 0.0, 0.005 + 1e-6, 0.0, 0.0, 0.0]), 1.0, "fsp_work"))
        assert rig.spin_until(lambda: ops.node.rejections["soft_limit"] == 1)
        status = rig.fresh_status(f"{NS}/ik_node", lambda s: status_keys.LAST_REFUSED_MOVE in status_values(s))
        values = status_values(status)
        reason = values[status_keys.LAST_REFUSED_MOVE]
        print(reason)
        assert "soft limit: z 0.005001000 m above limits.work_max 0.005000000 m" in reason
        assert values[status_keys.SOFT_LIMITS] == "active" and values[status_keys.rejected("soft_limit")] == "1"
        assert "target_pose: path refused: at the end of the move: soft limit" in values[status_keys.LAST_REJECTION]
        assert ops.node.controller.moves == moves and list(ops.lengths[-1].position) == held
        # the limit lifted with an infinity over the parameter service (what ros2 param set sends for .inf)
        result = ops.set_parameter("limits.work_max", [INF] * 6)
        assert result.successful, result.reason
        assert list(ops.node.get_parameter("limits.work_max").value) == [INF] * 6
        # a frame change while the setpoint moves is refused with the reason, the old value kept
        ops.targets.publish(target_message(np.array([0.0, 0.0, 0.008, 0.0, 0.0, 0.0]), 1.0, "fsp_work"))
        assert rig.spin_until(lambda: not ops.node.controller.at_rest())
        result = ops.set_parameter("frames.work", [0.0, 0.0, 0.27, 0.0, 0.0, 0.0])
        print(result.reason)
        assert not result.successful and "frames.work may change only while the setpoint rests" in result.reason
        assert list(ops.node.get_parameter("frames.work").value) == WORK
        ops.settle()
        result = ops.set_parameter("frames.work", [0.0, 0.0, 0.27, 0.0, 0.0, 0.0])
        assert result.successful, result.reason
        # read-only: the tool frame, shared with fk_node and platform_visualizer
        assert not ops.set_parameter("frames.tool", [0.0] * 6).successful


def test_a_twist_stream_moves_the_setpoint_and_the_dead_man_stops_it(platform) -> None:
    speed, every, seconds, timeout = 0.001, 0.05, 1.0, 0.1
    with harness() as rig:
        ops = FramesRig(rig, collect=("leg_lengths", "setpoint_pose"), twist_timeout=timeout)
        rig.spin_until(lambda: len(ops.setpoints) > 0)
        lost_before = ops.node.controller.time_lost
        sent: list[float] = []
        message = TwistStamped()
        message.header.frame_id = "fsp_tool"
        message.twist.linear.x = speed  # along the tool's x, tilted by the tool's 30 mrad about y

        def send() -> None:
            if len(sent) < round(seconds / every):
                ops.twists.publish(message)
                sent.append(ops.node.seconds_now())

        timer = rig.probe.create_timer(every, send)
        assert rig.spin_until(lambda: len(sent) == round(seconds / every) and ops.node.controller.at_rest()
                              and ops.node.seconds_now() > sent[-1] + 0.01, timeout=20.0)
        rig.probe.destroy_timer(timer)
        rig.spin_until(lambda: False, timeout=0.1)
        stamps = np.array([stamp_seconds(m.header.stamp) for m in ops.setpoints])
        positions = np.array([_pose_of(m)[0] for m in ops.setpoints])
        travelled = positions[-1] - positions[0]
        axis = Rotation.from_euler("xyz", TOOL[3:]).apply([1.0, 0.0, 0.0])
        moving = np.flatnonzero(np.any(np.abs(np.diff(positions, axis=0)) > 0.0, axis=1))
        began, stopped = stamps[moving[0] + 1], stamps[moving[-1] + 1]
        ramp = speed / (PLANNING_MARGIN * ACCELERATION)
        # each twist drives until the next one or the dead-man; on a loaded machine the probe's sends can
        # come further apart than the timeout, and the setpoint then stops and starts again
        gaps = np.diff(sent)
        expected = speed * (float(np.sum(np.minimum(gaps, timeout))) + timeout)
        restarts = int(np.sum(gaps > timeout))
        lost = ops.node.controller.time_lost - lost_before
        print(f"twist 1 mm/s in fsp_tool sent {len(sent)} times every 50 ms: moved {np.linalg.norm(travelled) * 1e6:.1f} um "
              f"(expected {expected * 1e6:.1f} um), at rest {(stopped - sent[-1]) * 1e3:.1f} ms after the last twist; "
              f"{ops.node.planner.coalesced} coalesced, {lost * 1e3:.1f} ms lost to late ticks, "
              f"{restarts} gaps beyond the dead-man")
        np.testing.assert_allclose(travelled / np.linalg.norm(travelled), axis, atol=1e-9)  # along the tool's x
        # the sends' jitter on the probe's timer and the planning leads move the ends by a few ms each; a
        # stop and a start again each take a ramp
        assert abs(np.linalg.norm(travelled) - expected) <= speed * (ramp * (1 + 2 * restarts) + 0.03 + lost)
        # the dead-man, a ramp, a lead and a loaded machine's lateness; ticks that came late leave the setpoint
        # behind the clock by the time they lost
        assert stopped - sent[-1] <= timeout + ramp + 0.3 + lost
        assert began >= sent[0]
        steps = np.max(np.abs(np.diff([m.position for m in ops.lengths], axis=0)), axis=1)
        dt = np.diff([stamp_seconds(m.header.stamp) for m in ops.lengths])
        assert np.all(steps <= platform.max_leg_velocity * np.minimum(dt, 5e-3) * (1 + 1e-9))
        assert status_values(rig.fresh_status(f"{NS}/ik_node"))[status_keys.TWISTS_RECEIVED] == str(len(sent))


def _trajectory(times, positions, velocities=None, frame="fsp_work") -> MultiDOFJointTrajectory:
    message = MultiDOFJointTrajectory()
    message.header.frame_id = frame
    message.joint_names = ["tool"]
    for index, (time, position) in enumerate(zip(times, positions, strict=True)):
        point = MultiDOFJointTrajectoryPoint()
        transform = Transform()
        transform.translation.x, transform.translation.y, transform.translation.z = (float(v) for v in position)
        transform.rotation.w = 1.0
        point.transforms = [transform]
        if velocities is not None:
            twist = Twist()
            twist.linear.x, twist.linear.y, twist.linear.z = (float(v) for v in velocities[index])
            point.velocities = [twist]
        whole = math.floor(time)
        point.time_from_start = Duration(sec=whole, nanosec=round((time - whole) * 1e9))
        message.points.append(point)
    return message


def test_a_multidof_trajectory_circle_is_followed_within_1_um_at_its_stamps() -> None:
    radius, period = 0.5e-3, 2.0
    rate = 2.0 * math.pi / period

    def circle(t):  # one turn in 2 s (0.5 Hz), from rest to rest: θ = 2π (t/T - sin(2π t/T) / (2π))
        angle = rate * t - np.sin(rate * t)
        return np.stack([radius * (np.cos(angle) - 1.0), radius * np.sin(angle), np.zeros_like(angle)], axis=-1)

    def velocity(t):
        angle, spin = rate * t - np.sin(rate * t), rate * (1.0 - np.cos(rate * t))
        return radius * spin[:, None] * np.stack([-np.sin(angle), np.cos(angle), np.zeros_like(angle)], axis=-1)

    with harness() as rig:
        ops = FramesRig(rig, collect=("setpoint_pose",))
        ops.move([0.0, 0.0, 0.0, 0.0, 0.0, 0.0], "fsp_work")  # the tool at the work frame's origin
        before, lost_before = len(ops.setpoints), ops.node.controller.time_lost
        # what each tick's setpoint lags the node clock by (a tick later than max_catch_up periods slows the
        # move instead of jumping it): recorded per tick time, which is the setpoint's stamp
        lags: dict[float, float] = {}
        tick = ops.node.controller.tick

        def recording(now: float):
            result = tick(now)
            lags[now] = ops.node.controller.time_lost - lost_before
            return result

        ops.node.controller.tick = recording
        times = np.arange(1, 101) * period / 100  # a waypoint every 20 ms
        ops.trajectories.publish(_trajectory(times, circle(times), velocity(times)))
        assert rig.spin_until(lambda: ops.node.trajectories_started == 1), (
            ops.node.controller.last_refusal, dict(ops.node.rejections))
        ops.settle()
        start = ops.node.last_trajectory_start
        messages = ops.setpoints[before:]
        stamps = np.array([stamp_seconds(m.header.stamp) for m in messages])
        places = np.array([_in_work(m)[0] for m in messages])
        lag = np.array([lags[stamp] for stamp in stamps])
        error = np.linalg.norm(places - circle(np.clip(stamps - start - lag, 0.0, period)), axis=1)
        unlagged = np.linalg.norm(places - circle(np.clip(stamps - start, 0.0, period)), axis=1)
        # the distance to the circle's curve, whenever a tick came
        curve = circle(np.linspace(0.0, period, 200001))
        off_curve = np.array([np.min(np.linalg.norm(curve - place, axis=1)) for place in places[::10]])
        lost = ops.node.controller.time_lost - lost_before
        print(f"MultiDOFJointTrajectory circle r = 0.5 mm at 0.5 Hz in fsp_work, 100 waypoints: {len(messages)} setpoints, "
              f"max error at their stamps {error.max() * 1e9:.2f} nm less the clock the move lost to late ticks "
              f"({lost * 1e3:.2f} ms; without it {unlagged.max() * 1e9:.1f} nm), "
              f"off the curve {off_curve.max() * 1e9:.2f} nm")
        assert error.max() < 1e-6
        assert off_curve.max() < 1e-6
        if lost == 0.0:
            assert unlagged.max() < 1e-6
        assert stamps[-1] - start >= period - 2e-3


def test_a_trajectory_leaving_the_stroke_is_refused_whole(platform) -> None:
    home_leg = float(np.atleast_2d(solve_inverse(platform, platform.home_position, np.eye(3)).lengths)[0, 0])
    with harness() as rig:
        ops = FramesRig(rig, leg__max_length=home_leg + 0.001, frames__work=[0.0] * 6, frames__tool=[0.0] * 6)
        rig.spin_until(lambda: len(ops.setpoints) > 0)
        held = list(ops.lengths[-1].position)
        times = np.arange(1, 31) * 0.1  # 3 mm up over 3 s, through the end of the stroke
        positions = platform.home_position + np.outer(times / times[-1], [0.0, 0.0, 0.003])
        ops.trajectories.publish(_trajectory(times, positions, frame="fsp_base"))
        assert rig.spin_until(lambda: ops.node.rejections["stroke"] == 1)
        status = rig.fresh_status(f"{NS}/ik_node", lambda s: status_keys.LAST_REFUSED_MOVE in status_values(s))
        reason = status_values(status)[status_keys.LAST_REFUSED_MOVE]
        print(reason)
        assert reason.startswith("trajectory refused before waypoint ") and "outside the stroke" in reason
        assert "target_trajectory: path refused" in status_values(status)[status_keys.LAST_REJECTION]
        assert ops.node.controller.moves == 0 and ops.node.trajectories_started == 0
        rig.spin_until(lambda: False, timeout=0.2)
        assert list(ops.lengths[-1].position) == held


def test_fk_node_and_the_visualizer_use_the_same_tilted_tool_frame_and_the_pivot_alias(platform, fk_model_file) -> None:
    pose = np.array([0.004, -0.003, 0.272, 0.01, -0.02, 0.015])  # the platform origin's pose
    rotation = Rotation.from_euler("xyz", pose[3:])
    tool_origin, tool_axes = np.asarray(TOOL[:3]), Rotation.from_euler("xyz", TOOL[3:])
    lengths = leg_lengths(platform, pose[:3], rotation.as_matrix())
    with harness() as rig:
        fk = rig.add(FkNode(context=rig.context, namespace=NS, parameter_overrides=overrides(
            method="newton", model_path=str(fk_model_file), frames__tool=TOOL)))
        visualizer = rig.add(PlatformVisualizer(context=rig.context, namespace=NS,
                                                parameter_overrides=overrides(frames__tool=TOOL)))
        feedback = rig.publisher(JointState, f"{NS}/leg_length_feedback", qos_profile_sensor_data)
        estimates = rig.collect(PoseStamped, f"{NS}/estimated_pose")
        rig.wait_connected(feedback, f"{NS}/estimated_pose")
        message = JointState(name=list(LEG_NAMES), position=[float(v) for v in lengths])
        message.header.stamp = rig.probe.get_clock().now().to_msg()
        for _ in range(50):
            feedback.publish(message)
            if rig.spin_until(lambda: len(estimates) > 0, timeout=0.5):
                break
        # the tool frame in fsp_base: (p + R p_T, R R_T), by scipy
        position, axes = _pose_of(estimates[-1])
        np.testing.assert_allclose(position, pose[:3] + rotation.apply(tool_origin), rtol=0, atol=1e-12)
        assert (axes * (rotation * tool_axes).inv()).magnitude() < 1e-10
        # the visualizer draws the platform where that tool pose puts it
        visualizer.estimate = (position, axes.as_matrix())
        drawn = {m.ns: m for m in visualizer.markers().markers}
        scene = platform_scene(platform, pose[:3], rotation.as_matrix(), None, visualizer.config.force_scale)
        points = np.array([[p.x, p.y, p.z] for p in drawn["platform_plate"].points])
        np.testing.assert_allclose(points, scene.platform_triangles.reshape(-1, 3), rtol=0, atol=1e-10)
        assert fk.config.frames.tool == tuple(TOOL)
    # motion.pivot, the former name of the tool's origin: an alias alone, refused together with frames.tool's origin
    with harness() as rig:
        node = rig.add(IkNode(context=rig.context, parameter_overrides=overrides(motion__pivot=[0.0, 0.0, 0.04])))
        np.testing.assert_array_equal(node.config.controller.pivot, [0.0, 0.0, 0.04])
        with pytest.raises(ConfigError, match=r"motion\.pivot .* and frames\.tool\[0:3\] .* are both set"):
            IkNode(context=rig.context, parameter_overrides=overrides(motion__pivot=[0.0, 0.0, 0.04], frames__tool=TOOL))


def test_malformed_twists_and_trajectories_are_counted_and_the_node_goes_on(platform) -> None:
    with harness() as rig:
        ops = FramesRig(rig, collect=("setpoint_pose",))
        twists = []
        for frame, value in (("map", 0.001), ("fsp_base", math.nan), ("fsp_tool", math.inf)):
            twist = TwistStamped()
            twist.header.frame_id = frame
            twist.twist.linear.y = value
            twists.append(twist)
        times = np.array([0.5, 0.4])  # not increasing: refused with the path, before it is checked
        backwards = _trajectory(times, np.zeros((2, 3)), frame="fsp_tool")
        empty = _trajectory([], [], frame="fsp_work")
        tilted = _trajectory([1.0], [[0.0, 0.0, 0.0]], frame="fsp_work")
        tilted.points[0].transforms[0].rotation.w = 0.5  # not a unit quaternion
        for twist in twists:
            ops.twists.publish(twist)
        for trajectory in (backwards, empty, tilted):
            ops.trajectories.publish(trajectory)
        rejections = ops.node.rejections
        assert rig.spin_until(lambda: sum(rejections.values()) == 6), dict(rejections)
        assert (rejections["frame_id"], rejections["non_finite"], rejections["trajectory"], rejections["size"],
                rejections["quaternion"]) == (1, 2, 1, 1, 1)
        assert "times_from_start must increase strictly" in ops.node.controller.last_refusal
        assert ops.node.controller.moves == 0 and ops.node.fatal_error is None
        ops.move([0.0, 0.0, 0.0, 0.0, 0.0, 0.0], "fsp_work")  # and it still moves


def test_infinite_soft_limits_from_a_parameters_file_and_a_command_line_override(tmp_path) -> None:
    overlay = tmp_path / "limits.yaml"
    overlay.write_text("/**/ik_node:\n  ros__parameters:\n    limits:\n"
                       "      work_min: [-.inf, -.inf, -0.002, -.inf, -.inf, -.inf]\n")
    with harness() as rig:
        node = rig.add(IkNode(context=rig.context, cli_args=[
            "--ros-args", "--params-file", str(overlay), "-p", "limits.work_max:=[0.005, .inf, .inf, .inf, .inf, .inf]"]))
        limits = node.config.controller.soft_limits
        assert limits.work_min == (-INF, -INF, -0.002, -INF, -INF, -INF)
        assert limits.work_max == (0.005, INF, INF, INF, INF, INF)
        assert limits.active
