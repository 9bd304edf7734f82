"""ik_node's operator services in one process: the hold from start-up, halt and stop during a move,
home, enable / disable, the following-error fault and clear_fault, on_target and active_target.
Distances are checked against ``v² / (2a)`` of the limits set here; commands against the core's
:func:`solve_inverse` of the poses the test chose."""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.qos import DurabilityPolicy, QoSProfile, qos_profile_sensor_data
from ros_harness import harness, level, overrides, status_values, target_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from std_srvs.srv import SetBool, Trigger

from fsp_ros.core.kinematics import leg_lengths, solve_inverse
from fsp_ros.nodes import status_keys
from fsp_ros.nodes.ik_node import IkNode
from fsp_ros.nodes.messages import joint_state_message, stamp_seconds

SPEED = 0.005  # m/s, motion.max_linear_velocity
ACCELERATION = 0.05  # m/s², motion.max_linear_acceleration
LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)


class OperatorRig:
    """ik_node alone (no plant) with the probe's target publisher and output collectors."""

    def __init__(self, rig, **parameters) -> None:
        self.rig = rig
        self.node = rig.add(IkNode(context=rig.context, parameter_overrides=overrides(
            diagnostics_period=0.1, motion__max_linear_velocity=SPEED, motion__max_linear_acceleration=ACCELERATION,
            pose_rate=0.0, **parameters)))  # a setpoint with every command: the tests judge each tick's
        self.targets = rig.publisher(PoseStamped, "target_pose")
        self.feedback = rig.publisher(JointState, "leg_length_feedback", qos_profile_sensor_data)
        self.lengths = rig.collect(JointState, "leg_lengths", 1000)
        self.setpoints = rig.collect(PoseStamped, "setpoint_pose", 1000)
        self.on_target = rig.collect(Bool, "on_target", LATCHED)
        self.active = rig.collect(PoseStamped, "active_target", LATCHED)
        rig.wait_connected(self.targets, self.feedback, "leg_lengths", "setpoint_pose")

    def trigger(self, name: str) -> Trigger.Response:
        return self.rig.call(Trigger, f"/{name}", Trigger.Request())

    def start_move(self, pose: np.ndarray) -> None:
        moves = self.node.controller.moves
        self.targets.publish(target_message(pose, 1.0))
        assert self.rig.spin_until(lambda: self.node.controller.moves > moves), (
            self.node.controller.last_refusal, dict(self.node.rejections))

    def setpoint_positions(self) -> tuple[np.ndarray, np.ndarray]:
        """Stamps (s) and positions (m) of the setpoints received."""
        times = np.array([stamp_seconds(m.header.stamp) for m in self.setpoints])
        positions = np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z] for m in self.setpoints])
        return times, positions


def _home(platform) -> np.ndarray:
    return np.array([0.0, 0.0, platform.home_height, 0.0, 0.0, 0.0])


def test_the_home_pose_is_held_and_published_from_start_up_and_on_target_is_latched(platform) -> None:
    with harness() as rig:
        ops = OperatorRig(rig, hold_rate=10.0)
        assert rig.spin_until(lambda: len(ops.lengths) >= 2 and ops.on_target)
        home = solve_inverse(platform, platform.home_position, np.eye(3))
        np.testing.assert_allclose(ops.lengths[-1].position, home.commanded_lengths[0], atol=1e-15)
        gap = stamp_seconds(ops.lengths[-1].header.stamp) - stamp_seconds(ops.lengths[-2].header.stamp)
        assert gap <= 1.0 / 10.0 + 0.05  # the hold rate, with a loaded machine's lateness
        assert ops.on_target[-1].data is False  # no feedback yet: nothing says it is there
        status = rig.fresh_status("/ik_node")
        assert status_values(status)[status_keys.MOTION_STATE] == "holding"


def test_halt_stops_within_the_stopping_distance_and_cancels_the_move(platform) -> None:
    with harness() as rig:
        ops = OperatorRig(rig)
        target = _home(platform) + [0.01, 0.0, 0.0, 0.0, 0.0, 0.0]
        ops.start_move(target)
        assert rig.spin_until(lambda: ops.node.controller.move_clock > 0.5)  # cruising
        response = ops.trigger("halt")
        called = ops.node.seconds_now()
        assert response.success and "halting" in response.message
        assert rig.spin_until(ops.node.controller.at_rest)
        rig.spin_until(lambda: False, timeout=0.1)
        times, positions = ops.setpoint_positions()
        # the last setpoint before the answer came back: the halt had arrived by then
        before = positions[times <= called][-1]
        travelled = positions[-1][0] - before[0]
        bound = SPEED**2 / (2 * ACCELERATION) + SPEED * 1e-3  # cruising at (at most) the speed limit
        print(f"halted after {travelled * 1e6:.1f} um (bound {bound * 1e6:.1f} um)")
        assert 0.0 < travelled <= bound
        assert positions[-1][0] < target[0] - 0.004  # nowhere near the old target
        steps = np.max(np.abs(np.diff([m.position for m in ops.lengths], axis=0)), axis=1)
        dt = np.diff([stamp_seconds(m.header.stamp) for m in ops.lengths])
        assert np.all(steps <= ops.node.config.platform.max_leg_velocity * np.minimum(dt, 5e-3) * (1 + 1e-9))
        np.testing.assert_allclose([ops.active[-1].pose.position.x], [positions[-1][0]], atol=1e-12)


def test_stop_holds_at_once_and_home_returns(platform) -> None:
    with harness() as rig:
        ops = OperatorRig(rig)
        ops.start_move(_home(platform) + [0.0, 0.004, 0.0, 0.0, 0.0, 0.0])
        assert rig.spin_until(lambda: ops.node.controller.move_clock > 0.3)
        assert ops.trigger("stop").success
        assert ops.node.controller.at_rest()
        held = ops.node.controller.hold_position.copy()
        assert 0.0 < held[1] < 0.004
        response = ops.trigger("home")
        assert response.success, response.message
        assert rig.spin_until(lambda: ops.node.controller.moves == 2)
        assert rig.spin_until(ops.node.controller.at_rest)
        np.testing.assert_allclose(ops.node.controller.hold_position, platform.home_position, atol=1e-15)


def test_disabled_targets_are_refused_with_the_reason_until_enabled(platform) -> None:
    with harness() as rig:
        ops = OperatorRig(rig)
        response = rig.call(SetBool, "/enable", SetBool.Request(data=False))
        assert response.success and "disabled" in response.message
        ops.targets.publish(target_message(_home(platform) + [0.001, 0.0, 0.0, 0.0, 0.0, 0.0], 1.0))
        assert rig.spin_until(lambda: ops.node.rejections["disabled"] == 1)
        assert ops.node.controller.moves == 0
        assert not ops.trigger("home").success
        assert rig.call(SetBool, "/enable", SetBool.Request(data=True)).success
        ops.start_move(_home(platform) + [0.001, 0.0, 0.0, 0.0, 0.0, 0.0])


def test_frozen_feedback_trips_the_fault_halts_and_refuses_moves_until_clear_fault(platform) -> None:
    with harness() as rig:
        # the correction off: the stuck sensor would otherwise wind it to its limit while the platform rests
        ops = OperatorRig(rig, following_error__leg_limit=2e-5, following_error__duration=0.05,
                          feedback_correction="off")
        home = leg_lengths(platform, platform.home_position[None], np.eye(3)[None])[0]
        # a sensor stuck at the home lengths, sampled now
        timer = rig.probe.create_timer(0.005, lambda: ops.feedback.publish(
            joint_state_message(rig.probe.get_clock().now().to_msg(), home)))
        ops.start_move(_home(platform) + [0.0, 0.0, 0.003, 0.0, 0.0, 0.0])
        assert rig.spin_until(lambda: bool(ops.node.controller.following.fault))
        assert rig.spin_until(ops.node.controller.at_rest)
        status = rig.fresh_status("/ik_node", lambda s: "fault" in s.message)
        assert level(status) == 2 and "following_error.leg_limit" in status.message
        assert int(status_values(status)[status_keys.FOLLOWING_ERROR_FAULTS]) == 1
        ops.targets.publish(target_message(_home(platform), 1.0))
        assert rig.spin_until(lambda: ops.node.rejections["fault"] == 1)
        rig.probe.destroy_timer(timer)
        response = ops.trigger("clear_fault")
        assert response.success and "following error" in response.message
        ops.start_move(_home(platform))
        assert rig.spin_until(ops.node.controller.at_rest)
