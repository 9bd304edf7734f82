"""Time that goes backwards: under ``use_sim_time`` a ``/clock`` that jumps back makes every input
received before the jump stale, in ik_node (the load wrench), fk_node (feedback) and
saturation_monitor (voltages and legs), also once the clock has run forward past the old stamps
again; load_simulator starts its simulation over at the jump (the profile from its origin, the
plant's lag and sensor stream from the new time). Each node runs in this process with a driver node
that publishes ``/clock``.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import WrenchStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from ros_harness import isolated_domain, spin_until
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from fsp_ros.core.kinematics import leg_lengths
from fsp_ros.core.loads import LoadProfile
from fsp_ros.core.monitor import Level
from fsp_ros.core.platform import Platform
from fsp_ros.nodes.messages import joint_state_message, leg_array_message, stamp_seconds, wrench_message
from fsp_ros.tools.ros_context import probe_context

TIMEOUT = 10.0


class SimClock:
    """A node under test on simulated time, with the driver that sets its clock."""

    def __init__(self, context: Any, node: Node) -> None:
        self.node = node
        self.driver = rclpy.create_node("clock_driver", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(node)
        self.executor.add_node(self.driver)
        self.clock = self.driver.create_publisher(Clock, "/clock", QoSProfile(depth=10))
        assert spin_until(self.executor, lambda: self.clock.get_subscription_count() > 0, TIMEOUT)

    def set(self, seconds: float) -> None:
        """Publish ``seconds`` on /clock and spin until the node's clock shows it."""
        message = Clock()
        message.clock.sec, message.clock.nanosec = int(seconds), round((seconds % 1.0) * 1e9)
        self.clock.publish(message)
        assert spin_until(self.executor, lambda: abs(self.node.seconds_now() - seconds) < 1e-6, TIMEOUT), seconds

    def publisher(self, message_type: type, topic: str, best_effort: bool = False) -> Any:
        publisher = self.driver.create_publisher(
            message_type, topic, qos_profile_sensor_data if best_effort else QoSProfile(depth=10)
        )
        assert spin_until(self.executor, lambda: publisher.get_subscription_count() > 0, TIMEOUT)
        return publisher

    def spin_until(self, condition: Callable[[], bool]) -> None:
        assert spin_until(self.executor, condition, TIMEOUT)


@contextlib.contextmanager
def on_sim_time(factory: Callable[..., Node], **overrides: Any) -> Iterator[SimClock]:
    with isolated_domain() as domain, probe_context(domain) as context:
        parameters = [Parameter("use_sim_time", value=True)]
        parameters += [Parameter(name, value=value) for name, value in overrides.items()]
        node = factory(context=context, parameter_overrides=parameters)
        rig = SimClock(context, node)
        try:
            yield rig
        finally:
            rig.executor.shutdown(timeout_sec=1.0)
            rig.driver.destroy_node()
            node.destroy_node()


def test_ik_node_drops_a_wrench_from_before_the_clock_jumped_back() -> None:
    from fsp_ros.nodes.ik_node import IkNode

    with on_sim_time(IkNode, wrench_timeout=0.5) as rig:
        node = rig.node
        rig.set(100.0)
        load = np.array([0.0, 0.0, -200.0, 0.0, 0.0, 0.0])
        wrenches = rig.publisher(WrenchStamped, "load_wrench", best_effort=True)
        wrenches.publish(wrench_message(rig.node.get_clock().now().to_msg(), "fsp_base", load))
        rig.spin_until(lambda: node.wrench_received is not None)
        rig.set(100.2)
        np.testing.assert_array_equal(node.current_disturbance(), load)  # the control: fresh
        assert node.node_status()[0] == Level.OK
        rig.set(97.0)  # 3 s back: every age would be negative
        np.testing.assert_array_equal(node.current_disturbance(), np.zeros(6))
        assert node.node_status()[0] == Level.WARN
        rig.set(100.1)  # past the wrench's stamp again: still from before the jump
        np.testing.assert_array_equal(node.current_disturbance(), np.zeros(6))
        assert node.node_status()[0] == Level.WARN


def test_fk_node_is_stale_after_the_clock_jumped_back(platform: Platform) -> None:
    from fsp_ros.nodes.fk_node import FkNode

    with on_sim_time(FkNode, method="newton", stale_timeout=1.0) as rig:
        node = rig.node
        rig.set(100.0)
        feedback = rig.publisher(JointState, "leg_length_feedback", best_effort=True)
        lengths = leg_lengths(platform, platform.home_position, np.eye(3))
        feedback.publish(joint_state_message(node.get_clock().now().to_msg(), lengths))
        rig.spin_until(lambda: node.published == 1)
        rig.set(100.3)
        assert node.node_status()[0] == Level.OK  # the control
        rig.set(40.0)
        level, message, _ = node.node_status()
        assert level == Level.STALE, message
        rig.set(100.1)
        assert node.node_status()[0] == Level.STALE


def test_saturation_monitor_is_stale_after_the_clock_jumped_back(platform: Platform) -> None:
    from fsp_ros.nodes.saturation_monitor import SaturationMonitor

    with on_sim_time(SaturationMonitor, stale_timeout=1.0) as rig:
        node = rig.node
        rig.set(100.0)
        voltages = rig.publisher(Float64MultiArray, "pzt_voltage")
        legs = rig.publisher(JointState, "leg_lengths")
        lengths = leg_lengths(platform, platform.home_position, np.eye(3))
        voltages.publish(leg_array_message(np.full(6, 75.0)))
        legs.publish(joint_state_message(node.get_clock().now().to_msg(), lengths, np.full(6, 80.0)))
        rig.spin_until(lambda: node.voltages is not None and node.legs is not None)
        rig.set(100.2)
        assert node.assess().level == Level.OK  # the control
        rig.set(99.0)
        assert node.assess().level == Level.STALE
        rig.set(100.1)
        report = node.assess()
        assert report.level == Level.STALE and all(leg.level == Level.STALE for leg in report.legs)


@pytest.mark.parametrize("seconds", [0.0, 5.0])
def test_age_of_an_input_from_the_future_is_stale(seconds: float) -> None:
    """A reception mark ahead of the clock (a negative age) counts as stale, never as fresh."""
    from fsp_ros.nodes.node import Reception
    from fsp_ros.nodes.saturation_monitor import SaturationMonitor

    with on_sim_time(SaturationMonitor) as rig:
        rig.set(10.0)
        node = rig.node
        assert node.age(Reception(10.0 - seconds, node.clock_epoch)) == pytest.approx(seconds)
        assert node.age(Reception(10.0 + 1.0, node.clock_epoch)) == float("inf")
        assert node.age(None) is None



def _stamped_at(rig: SimClock, messages: list[Any], seconds: float) -> Any:
    """Set the clock to ``seconds``; the message of ``messages`` stamped at that instant."""
    def stamped() -> list[Any]:
        return [m for m in messages if abs(stamp_seconds(m.header.stamp) - seconds) < 1e-9]
    rig.set(seconds)
    rig.spin_until(lambda: bool(stamped()))
    return stamped()[0]


def _load_simulator_on_sim_time(**overrides: Any) -> Any:
    from fsp_ros.nodes.load_simulator import LoadSimulator

    return on_sim_time(LoadSimulator, **overrides)


def test_load_simulator_starts_the_profile_over_after_the_clock_jumped_back() -> None:
    """A 200 N step at profile time 1 s, the clock back from 100 s to 40 s: the step is gone until 41 s
    (without the restart the profile time would be 40 s and the step in force)."""
    profile = LoadProfile(kind="step", step_time=1.0, step_force=200.0)
    with _load_simulator_on_sim_time(**{"profile.kind": "step", "profile.step_time": 1.0,
                                        "profile.step_force": 200.0, "hold_rate": 1000.0}) as rig:
        node = rig.node
        wrenches: list[WrenchStamped] = []
        rig.driver.create_subscription(WrenchStamped, "load_wrench", wrenches.append, qos_profile_sensor_data)
        rig.spin_until(lambda: node.wrench_publisher.get_subscription_count() > 0)

        def force(seconds: float) -> np.ndarray:
            f = _stamped_at(rig, wrenches, seconds).wrench.force
            return np.array([f.x, f.y, f.z])

        np.testing.assert_array_equal(force(100.0), profile.force(100.0))  # the control: the step, 100 s in
        rig.set(40.0)  # 60 s back
        np.testing.assert_array_equal(force(40.5), np.zeros(3))  # the profile started over: before its step
        assert node.profile_time() == pytest.approx(0.5, abs=1e-9) and node.clock_restarts == 1
        np.testing.assert_array_equal(force(41.2), profile.force(1.2))


def test_load_simulator_lag_and_stream_go_on_from_the_jump_after_the_clock_jumped_back(platform: Platform) -> None:
    """A leg lag of 10 ms, a 1 um step commanded at 100 s, the clock back from 100.005 s to 40 s: the
    stream samples at the new times and the legs go on from where they were at the jump, 1 - e^-1.5 of
    the step 10 ms later (without the restart the stream would wait for 100 s and the legs with it)."""
    tau = 0.01
    before = leg_lengths(platform, platform.home_position, np.eye(3))
    after = leg_lengths(platform, platform.home_position + np.array([0.0, 0.0, 1e-6]), np.eye(3))
    with _load_simulator_on_sim_time(feedback_stream=True, feedback_rate=1000.0,
                                     **{"plant.actuator_time_constant": tau}) as rig:
        node = rig.node
        feedback: list[JointState] = []
        rig.driver.create_subscription(JointState, "leg_length_feedback", feedback.append, qos_profile_sensor_data)
        commands = rig.publisher(JointState, "leg_lengths")
        rig.spin_until(lambda: node.feedback_publisher.get_subscription_count() > 0)

        def lengths(seconds: float) -> np.ndarray:
            return np.array(_stamped_at(rig, feedback, seconds).position)

        for count, (seconds, command) in enumerate([(99.0, before), (100.0, after)], start=1):
            rig.set(seconds)
            commands.publish(joint_state_message(node.get_clock().now().to_msg(), command))
            rig.spin_until(lambda count=count: node.commands == count)
            if count == 1:
                settled_before = lengths(99.5)
        half = lengths(100.005)
        rig.set(40.0)
        later = lengths(40.01)
        settled_after = lengths(40.5)
    step = settled_after - settled_before
    np.testing.assert_allclose((half - settled_before) / step, 1.0 - np.exp(-0.5), rtol=1e-4)  # the control
    np.testing.assert_allclose((later - settled_before) / step, 1.0 - np.exp(-1.5), rtol=1e-4)
