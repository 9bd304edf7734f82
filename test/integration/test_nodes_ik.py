"""ik_node as the controller over DDS: moves along limited trajectories, held commands, refused
paths, bad input, the feedback correction and the load estimate (one process, real timer)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.qos import qos_profile_sensor_data
from ros_harness import harness, level, overrides, stamp, status_values, target_message
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from fsp_ros.core.kinematics import leg_lengths, solve_inverse
from fsp_ros.nodes import status_keys
from fsp_ros.nodes.ik_node import IkNode
from fsp_ros.nodes.messages import LEG_NAMES, joint_state_message, stamp_seconds, wrench_message

TARGET = np.array([0.002, -0.001, 0.271, 0.004, -0.003, 0.006])
#: Two poses whose straight line dips below both ends' shortest leg (see test/unit/core/test_motion.py).
DIP_START = np.array([-0.01868408, -0.01434303, 0.2561503, 0.0, 0.0, 0.0])
DIP_END = np.array([-0.00644407, -0.0090989, 0.25181968, 0.0, 0.0, 0.0])


class IkRig:
    """ik_node with the probe's publishers and collectors."""

    def __init__(self, rig, **parameters) -> None:
        self.rig = rig
        self.node = rig.add(IkNode(context=rig.context, parameter_overrides=overrides(diagnostics_period=0.1, **parameters)))
        self.targets = rig.publisher(PoseStamped, "target_pose")
        self.wrenches = rig.publisher(WrenchStamped, "load_wrench", qos_profile_sensor_data)
        self.feedback = rig.publisher(JointState, "leg_length_feedback", qos_profile_sensor_data)
        self.wrench_timer = None
        self.lengths = rig.collect(JointState, "leg_lengths", 1000)
        self.voltages = rig.collect(Float64MultiArray, "pzt_voltage", 1000)
        self.compensation = rig.collect(Float64MultiArray, "pzt_compensation", 1000)
        self.setpoints = rig.collect(PoseStamped, "setpoint_pose", 1000)
        rig.wait_connected(self.targets, self.wrenches, self.feedback, "leg_lengths", "pzt_voltage",
                           "pzt_compensation", "setpoint_pose")

    def send(self, message: PoseStamped) -> None:
        self.targets.publish(message)

    def set_wrench(self, wrench: np.ndarray) -> None:
        """Publish a load wrench until ik_node holds it, then on at 20 Hz, as a force sensor would."""
        message = wrench_message(stamp(0.0), "fsp_base", wrench)
        if self.wrench_timer is not None:
            self.rig.probe.destroy_timer(self.wrench_timer)
        self.wrench_timer = self.rig.probe.create_timer(0.05, lambda: self.wrenches.publish(message))
        for _ in range(100):
            self.wrenches.publish(message)
            if self.rig.spin_until(lambda: np.array_equal(self.node.controller.disturbance, wrench), timeout=0.2):
                return
        raise AssertionError("ik_node did not receive the wrench")

    def move(self, pose: np.ndarray, timeout: float = 20.0) -> None:
        """Send a target and spin until the move is over and the node holds."""
        moves = self.node.controller.moves
        self.targets.publish(target_message(pose, 1.0))
        assert self.rig.spin_until(lambda: self.node.controller.moves > moves, timeout)
        assert self.rig.spin_until(self.node.controller.at_rest, timeout)
        self.rig.spin_until(lambda: False, timeout=0.05)  # the last commands reach the probe


def _solution(platform, pose, disturbance=None):
    return solve_inverse(platform, pose[:3], Rotation.from_euler("xyz", pose[3:]).as_matrix(), disturbance)


def test_a_target_starts_a_limited_move_that_ends_on_the_core_command(platform) -> None:
    with harness() as rig:
        ik = IkRig(rig)
        ik.move(TARGET)
        final, expected = ik.lengths[-1], _solution(platform, TARGET)
        assert list(final.name) == list(LEG_NAMES)
        np.testing.assert_allclose(final.position, expected.commanded_lengths, rtol=0, atol=1e-15)
        np.testing.assert_allclose(final.effort, expected.forces, rtol=1e-9)
        np.testing.assert_allclose(ik.voltages[-1].data, expected.voltages, rtol=1e-9)
        np.testing.assert_allclose(np.array(ik.voltages[-1].data) * platform.stroke_per_volt, ik.compensation[-1].data,
                                   rtol=1e-12)
        # the move: from home, each command within one tick's leg travel of the last
        commands = np.array([message.position for message in ik.lengths])
        home = solve_inverse(platform, platform.home_position, np.eye(3)).commanded_lengths
        np.testing.assert_allclose(commands[0], home, atol=platform.max_leg_velocity / 1000.0 * 1.01)
        times = np.array([stamp_seconds(message.header.stamp) for message in ik.lengths])
        steps = np.abs(np.diff(commands, axis=0)) / np.maximum(np.round(np.diff(times) * 1000.0), 1.0)[:, None]
        assert np.max(steps) <= platform.max_leg_velocity / 1000.0 * 1.01
        # the time the position limits imply for the 2.24 mm (triangle or trapezoid profile)
        distance = np.linalg.norm(TARGET[:3] - platform.home_position)
        speed, acceleration = 0.005, 0.05
        least = 2 * math.sqrt(distance / acceleration) if distance < speed**2 / acceleration else \
            distance / speed + speed / acceleration
        arrived = times[np.all(np.abs(commands - commands[-1]) <= 1e-11, axis=1)][0]
        assert arrived - times[0] >= least * 0.98  # less the first tick's delay after the target
        p = ik.setpoints[-1].pose.position
        np.testing.assert_allclose([p.x, p.y, p.z], TARGET[:3], atol=1e-15)


@pytest.mark.parametrize("pose_rate", [100.0, 0.0])
def test_setpoint_pose_comes_at_pose_rate_while_moving_each_with_its_command(platform, pose_rate) -> None:
    with harness() as rig:
        ik = IkRig(rig, pose_rate=pose_rate)
        before_lengths, before_setpoints = len(ik.lengths), len(ik.setpoints)
        ik.move(TARGET)
        commands = {stamp_seconds(m.header.stamp): np.array(m.position) for m in ik.lengths[before_lengths:]}
        setpoints = ik.setpoints[before_setpoints:]
        stamps = np.array([stamp_seconds(m.header.stamp) for m in setpoints])
        # each setpoint goes out with a command, and the IK of its pose (scipy's rotation) is that command,
        # or, after a late tick whose step the leg speed limit shortened, within one tick's leg travel of it
        for message, when in zip(setpoints, stamps, strict=True):
            p, q = message.pose.position, message.pose.orientation
            rotation = Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()
            lengths = solve_inverse(platform, np.array([p.x, p.y, p.z]), rotation).commanded_lengths
            np.testing.assert_allclose(lengths, commands[when], rtol=0, atol=platform.max_leg_velocity * 1e-3)
        moving = len(commands) - 1  # the commands of the move, the hold before it aside
        if pose_rate:
            # never closer than 1/rate less half a period, but for the one that comes with the stop
            assert np.min(np.diff(stamps)[:-1]) >= 1.0 / pose_rate - 0.5e-3 - 1e-9
            assert len(setpoints) >= 0.5 * moving * pose_rate / 1000.0  # and they keep coming while it moves
        else:
            assert len(setpoints) == len(commands)
        p = setpoints[-1].pose.position  # the first command at rest takes the final pose along
        np.testing.assert_allclose([p.x, p.y, p.z], TARGET[:3], atol=1e-15)
        print(f"pose_rate {pose_rate:g}: {len(setpoints)} setpoints with {len(commands)} commands")


def test_an_unchanged_command_is_published_at_the_hold_rate_and_is_not_stale() -> None:
    with harness() as rig:
        ik = IkRig(rig, hold_rate=20.0)
        ik.move(TARGET)
        count = len(ik.lengths)
        rig.spin_until(lambda: False, timeout=1.0)
        assert 10 <= len(ik.lengths) - count <= 30  # about 20 in one second
        assert np.array_equal(ik.lengths[-1].position, ik.lengths[count - 1].position)


def test_a_new_load_wrench_takes_effect_on_the_next_tick_without_a_new_target(platform) -> None:
    disturbance = np.array([0.0, 0.0, -200.0, 0.0, 0.0, 0.0])
    with harness() as rig:
        ik = IkRig(rig)
        ik.move(TARGET)
        expected = _solution(platform, TARGET, disturbance).commanded_lengths
        for _ in range(100):
            ik.wrenches.publish(wrench_message(stamp(0.0), "fsp_base", disturbance))
            if rig.spin_until(lambda: np.allclose(ik.lengths[-1].position, expected, rtol=0, atol=1e-15), timeout=0.1):
                break
        np.testing.assert_allclose(ik.lengths[-1].position, expected, rtol=0, atol=1e-15)
        # 200 N more payload: the legs' vertical components carry it (equilibrium)
        units = _solution(platform, TARGET).unit_vectors
        assert np.sum(np.array(ik.lengths[-1].effort) * units[:, 2]) == pytest.approx(platform.weight + 200.0, rel=1e-6)


def test_a_path_that_leaves_the_stroke_is_refused_and_nothing_moves(platform) -> None:
    line = DIP_START[:3] + np.linspace(0.0, 1.0, 2001)[:, None] * (DIP_END[:3] - DIP_START[:3])
    lengths = leg_lengths(platform, line, np.broadcast_to(np.eye(3), (len(line), 3, 3)))
    minimum = (min(lengths[0].min(), lengths[-1].min()) + lengths.min()) / 2  # the end points are inside
    with harness() as rig:
        ik = IkRig(rig, leg__min_length=minimum)
        ik.move(DIP_START)
        held = np.array(ik.lengths[-1].position)
        ik.targets.publish(target_message(DIP_END, 2.0))
        assert rig.spin_until(lambda: ik.node.controller.refused == 1)
        rig.spin_until(lambda: False, timeout=0.3)
        assert all(np.array_equal(message.position, held) for message in ik.lengths[-3:])
        assert ik.node.rejections == {"stroke": 1}
        status = rig.fresh_status("/ik_node", lambda s: status_keys.LAST_REFUSED_MOVE in status_values(s))
        reason = status_values(status)[status_keys.LAST_REFUSED_MOVE]
        assert "along the move" in reason and "outside the stroke" in reason and "leg " in reason
        assert status_values(status)[status_keys.MOVES_REFUSED] == "1"


@pytest.mark.parametrize(("case", "category"), [("nan", "non_finite"), ("frame", "frame_id"), ("quaternion", "quaternion")])
def test_bad_targets_move_nothing_and_are_counted(platform, case: str, category: str) -> None:
    message = target_message(TARGET, 1.0)
    if case == "nan":
        message.pose.position.y = float("nan")
    elif case == "frame":
        message.header.frame_id = "world"
    else:
        message.pose.orientation.w *= 1.2
    with harness() as rig:
        ik = IkRig(rig)
        ik.targets.publish(message)
        assert rig.spin_until(lambda: ik.node.rejections[category] == 1)
        rig.spin_until(lambda: False, timeout=0.2)
        # the home pose held from the start, and nothing else
        home = _solution(platform, np.array([0.0, 0.0, platform.home_height, 0.0, 0.0, 0.0]))
        assert ik.lengths and ik.node.controller.moves == 0
        for message in ik.lengths:
            np.testing.assert_allclose(message.position, home.commanded_lengths[0], atol=1e-15)
        status = rig.fresh_status("/ik_node", lambda s: status_keys.rejected(category) in status_values(s))
        assert "target_pose" in status_values(status)[status_keys.LAST_REJECTION]


def test_feedback_drives_the_measured_length_to_the_setpoint_and_the_load_is_estimated(platform) -> None:
    """A probe plant whose stacks compress 20 % more than the model's: the correction makes up the rest."""
    with harness() as rig:
        ik = IkRig(rig, correction__gain=100.0)
        ik.move(TARGET)
        model = _solution(platform, TARGET)
        corrections = []
        for _ in range(300):  # 3 s of feedback at ~100 Hz
            command = ik.lengths[-1]
            measured = np.array(command.position) - 1.2 * model.compression
            message = joint_state_message(command.header.stamp, measured)
            ik.feedback.publish(message)
            rig.spin_until(lambda: False, timeout=0.01)
            corrections.append(ik.node.controller.correction.copy())
        # the steady state: measured = ℓ_s, so the correction is the extra 20 % of compression
        np.testing.assert_allclose(corrections[-1], 0.2 * model.compression, rtol=1e-3)
        np.testing.assert_allclose(ik.compensation[-1].data, 1.2 * model.compression, rtol=1e-3)
        estimate = ik.node.controller.estimate
        assert estimate.mass == pytest.approx(1.2 * platform.mass, rel=1e-3)
        status = rig.fresh_status("/ik_node", lambda s: status_keys.ESTIMATED_MASS in status_values(s))
        assert float(status_values(status)[status_keys.ESTIMATED_MASS]) == pytest.approx(60.0, rel=1e-3)
        # then no feedback: the correction is frozen and the status says so
        frozen = ik.node.controller.correction.copy()
        status = rig.fresh_status("/ik_node", lambda s: level(s) == 1)
        assert "correction frozen" in status.message
        np.testing.assert_array_equal(ik.node.controller.correction, frozen)
