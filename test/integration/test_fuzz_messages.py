"""Message fuzzing: at least 10,000 generated messages on every subscribed topic of every node.

Each node runs in this process on a real ``SingleThreadedExecutor`` (one Context and DDS domain per
test); the messages are published over DDS by a driver node and the node's outputs recorded by a
recorder node on the same executor. Generated values include NaN, ±Inf, ±1e308, subnormals and
signed zeros; arrays of the wrong length; duplicated, unknown, missing and empty joint names; wrong
or empty frames; zero and non-unit quaternions; wrong array layouts.

Pass criteria, checked message by message:
- no callback raises (an exception would leave ``spin_once``) and the node stays in the executor;
- every message the topic contract calls malformed (judged here from the message alone) is
  rejected and gives no output; every other message gives an output or exactly one counted
  rejection, and the count in ``/diagnostics`` (status_keys.REJECTED_TOTAL) equals the node's own;
- every published value is finite; commands are inside stroke, voltage and force limits, except
  with ``saturation_policy: clamp``, where a published saturated command must raise ERROR.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest
import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Transform, TwistStamped, WrenchStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from ros_harness import isolated_domain, spin_until
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from fsp_ros.core.kinematics import leg_lengths, solve_inverse
from fsp_ros.core.platform import Platform, load_platform
from fsp_ros.core.rotations import quaternion_to_matrix, rpy_to_matrix, rpy_to_quaternion
from fsp_ros.core.timed_path import MAX_WAYPOINTS
from fsp_ros.nodes import status_keys
from fsp_ros.tools.ros_context import probe_context

#: Messages per subscribed topic.
MESSAGES_PER_TOPIC = 10_000
#: Messages published before the executor must have delivered them all (below every depth).
BATCH = 4
#: Longest wait for one batch to be delivered (s).
DELIVERY_TIMEOUT = 10.0
FRAME = "fsp_base"
LEGS = [f"leg_{i}" for i in range(1, 7)]
#: Quaternion norm tolerance of ik_node (the default); generated norms stay clear of its edge.
QUATERNION_TOLERANCE = 1e-3

NON_FINITE = (math.nan, -math.nan, math.inf, -math.inf)
FINITE_NASTY = (
    1e308, -1e308, 1.7976931348623157e308, 5e-324, -5e-324, 2.2250738585072014e-308, 1e-310,
    0.0, -0.0, 1e20, -1e20, 1e-20, 3.0, -7.5,
)
BAD_FRAMES = ["", " ", "base", "fsp_platform", "fsp_base ", "/fsp_base", "FSP_BASE", "fsp_bäse", "x" * 300]
BAD_NAME_LISTS: list[list[str]] = [
    [], LEGS[:5], LEGS + ["leg_7"], LEGS[:5] + ["leg_1"], LEGS[:5] + ["leg_7"], LEGS[:5] + [""],
    [name.upper() for name in LEGS], LEGS + LEGS, ["leg_1"] * 6, [f"joint_{i}" for i in range(6)],
]


def stamp_of(index: int) -> Time:
    """Messages are numbered by their stamp (the nodes copy it to their outputs)."""
    return Time(sec=index, nanosec=0)


def finite(*values: Any) -> bool:
    return bool(np.all(np.isfinite(np.asarray(values, dtype=np.float64))))


class Generator:
    """Random messages: a plausible message, then 0-3 mutations drawn from the nasty cases."""

    def __init__(self, platform: Platform, seed: int, clean: float = 1 / 3, finite_share: float = 0.5) -> None:
        self.platform = platform
        self.rng = np.random.default_rng(seed)
        self.clean = clean  # share of messages left unmutated
        # Share of nasty values that are finite (huge, subnormal, zero, ...): those pass parsing
        # and make a solver work hard, the others are turned away at once.
        self.finite_share = finite_share

    def mutations(self) -> int:
        return 0 if self.rng.random() < self.clean else int(self.rng.choice([1, 1, 2, 3]))

    def nasty(self) -> float:
        pool = FINITE_NASTY if self.rng.random() < self.finite_share else NON_FINITE
        return float(self.rng.choice(pool))

    def frame(self, valid: str = FRAME) -> str:
        return valid if self.rng.random() < 0.9 else str(self.rng.choice(BAD_FRAMES))

    def pose(self) -> np.ndarray:
        """A pose about home: mostly within ±40 mm / ±12 deg, sometimes far outside the stroke."""
        span = np.array([0.04] * 3 + [0.21] * 3) * (1.0 if self.rng.random() < 0.9 else 6.0)
        pose = np.array([0.0, 0.0, self.platform.home_height, 0.0, 0.0, 0.0])
        return pose + self.rng.uniform(-span, span)

    def values(self, plausible: np.ndarray) -> list[float]:
        """``plausible`` with some entries made nasty, sometimes resized."""
        values = [float(v) for v in plausible]
        for _ in range(self.mutations()):
            choice = self.rng.random()
            if choice < 0.7 and values:
                values[int(self.rng.integers(len(values)))] = self.nasty()
            elif choice < 0.85:
                size = int(self.rng.choice([0, 1, 5, 7, 12, 100]))
                values = (values * 20)[:size] if values else [self.nasty()] * size
            elif self.rng.random() < self.finite_share:
                values = [float(v) * float(self.rng.choice([-1.0, 1e3, 1e-3])) for v in values]
        return values

    def target(self, index: int) -> PoseStamped:
        message = PoseStamped()
        message.header.stamp = stamp_of(index)
        message.header.frame_id = self.frame()
        pose = self.pose()
        position = pose[:3].tolist()
        quaternion = rpy_to_quaternion(pose[3:]).tolist()
        for _ in range(self.mutations()):
            choice = self.rng.random()
            if choice < 0.35:
                position[int(self.rng.integers(3))] = self.nasty()
            elif choice < 0.6:
                quaternion[int(self.rng.integers(4))] = self.nasty()
            elif choice < 0.7:
                quaternion = [0.0, 0.0, 0.0, 0.0]
            elif choice < 0.85:
                # Norms clear of the tolerance edge on both sides, or a sign flip (same rotation).
                scale = float(self.rng.choice([0.0, 1e-300, 0.5, 1 - 5e-3, 1 + 2e-4, 1 + 5e-3, 2.0, -1.0]))
                quaternion = [q * scale for q in quaternion]
            else:
                message.header.frame_id = str(self.rng.choice(BAD_FRAMES))
        message.pose.position.x, message.pose.position.y, message.pose.position.z = position
        orientation = message.pose.orientation
        orientation.x, orientation.y, orientation.z, orientation.w = quaternion
        return message

    def wrench(self, index: int) -> WrenchStamped:
        message = WrenchStamped()
        message.header.stamp = stamp_of(index)
        message.header.frame_id = self.frame()
        scale = np.array([50.0, 50.0, 150.0, 5.0, 5.0, 5.0]) * (1.0 if self.rng.random() < 0.8 else 30.0)
        values = self.rng.normal(scale=scale).tolist()
        for _ in range(self.mutations()):
            values[int(self.rng.integers(6))] = self.nasty()
        force, torque = message.wrench.force, message.wrench.torque
        force.x, force.y, force.z, torque.x, torque.y, torque.z = values
        return message

    def names(self) -> list[str]:
        if self.rng.random() < 0.85:
            return [LEGS[i] for i in self.rng.permutation(6)]
        return list(BAD_NAME_LISTS[int(self.rng.integers(len(BAD_NAME_LISTS)))])

    def joint_state(self, index: int, lengths: np.ndarray, efforts: np.ndarray | None) -> JointState:
        message = JointState()
        message.header.stamp = stamp_of(index)
        message.header.frame_id = "" if self.rng.random() < 0.8 else str(self.rng.choice(BAD_FRAMES))
        message.name = self.names()
        order = [LEGS.index(name) if name in LEGS else 0 for name in message.name]
        message.position = self.values(lengths[order] if order else np.zeros(0))
        if efforts is not None:
            message.effort = self.values(efforts[order] if order else np.zeros(0))
        if self.rng.random() < 0.3:
            message.velocity = [self.nasty() for _ in range(int(self.rng.integers(0, 8)))]
        return message

    def command(self, index: int, with_effort: bool) -> JointState:
        """leg_lengths: commanded lengths (and forces) of a random pose under a random load."""
        pose = self.pose()
        solution = solve_inverse(
            self.platform, pose[:3], rpy_to_matrix(pose[3:]), self.rng.normal(scale=[30, 30, 80, 3, 3, 3])
        )
        return self.joint_state(index, solution.commanded_lengths, solution.forces if with_effort else None)

    def feedback(self, index: int) -> JointState:
        """leg_length_feedback: geometric lengths of a random pose, sometimes slightly inconsistent."""
        pose = self.pose()
        lengths = leg_lengths(self.platform, pose[:3], rpy_to_matrix(pose[3:]))
        if self.rng.random() < 0.1:
            lengths = lengths + self.rng.normal(scale=0.01, size=6)
        return self.joint_state(index, lengths, None)

    def leg_array(self) -> Float64MultiArray:
        message = Float64MultiArray()
        message.data = self.values(self.rng.uniform(-20.0, 200.0, size=6))
        choice = self.rng.random()
        if choice < 0.5:
            message.layout.dim = [MultiArrayDimension(label="leg", size=6, stride=6)]
        elif choice < 0.6:
            label = str(self.rng.choice(["", "legs", "x"]))
            size = int(self.rng.choice([0, 5, 6, 7]))
            message.layout.dim = [MultiArrayDimension(label=label, size=size, stride=size)]
        elif choice < 0.65:
            message.layout.dim = [MultiArrayDimension(label="leg", size=6, stride=6)] * 2
        return message


# --- what the topic contract calls malformed ---------------------------------------------------------


def malformed_pose(message: PoseStamped) -> bool:
    p, q = message.pose.position, message.pose.orientation
    values = [p.x, p.y, p.z, q.x, q.y, q.z, q.w]
    if message.header.frame_id != FRAME or not finite(*values):
        return True
    with np.errstate(over="ignore"):
        norm = float(np.sqrt(np.sum(np.square([q.x, q.y, q.z, q.w]))))
    return not abs(norm - 1.0) <= QUATERNION_TOLERANCE


def malformed_wrench(message: WrenchStamped) -> bool:
    f, t = message.wrench.force, message.wrench.torque
    return message.header.frame_id != FRAME or not finite(f.x, f.y, f.z, t.x, t.y, t.z)


def malformed_joint_state(message: JointState, fields: tuple[str, ...]) -> bool:
    if sorted(message.name) != LEGS:
        return True
    return any(len(getattr(message, name)) != 6 or not finite(*getattr(message, name)) for name in fields)


def malformed_leg_array(message: Float64MultiArray) -> bool:
    dims = [(dim.label, dim.size) for dim in message.layout.dim]
    return len(message.data) != 6 or not finite(*message.data) or dims not in ([], [("leg", 6)])


# --- the rig ------------------------------------------------------------------------------------------


def input_subscription(node: Any, topic: str) -> Any:
    """The node's subscription of ``topic``: one its executor serves, or one it samples itself."""
    sampled = node._sampler.subscriptions if node._sampler is not None else []
    return next(sub for sub in [*node.subscriptions, *sampled] if sub.topic_name.lstrip("/") == topic)


@dataclass
class Delivery:
    """Per-topic record of what a node's callback was given and what it did with it."""

    received: int = 0
    rejected: int = 0
    used: int = 0
    malformed: int = 0
    failures: list[str] = field(default_factory=list)


class Rig:
    """A node under test, a driver publishing fuzz, a recorder of outputs, one executor."""

    def __init__(self, context: Any, node: Node, outputs: dict[str, type]) -> None:
        self.node = node
        self.executor = SingleThreadedExecutor(context=context)
        self.driver = rclpy.create_node("fuzz_driver", context=context)
        self.recorder = rclpy.create_node("fuzz_recorder", context=context)
        for member in (node, self.driver, self.recorder):
            self.executor.add_node(member)
        self.outputs: dict[str, list[Any]] = {topic: [] for topic in outputs}
        # Best effort matches reliable and best-effort writers alike; in one process nothing is lost.
        deep = QoSProfile(depth=100_000)
        deep.reliability = ReliabilityPolicy.BEST_EFFORT
        for topic, message_type in outputs.items():
            self.recorder.create_subscription(message_type, topic, self.outputs[topic].append, deep)
        self.diagnostics: list[DiagnosticArray] = []
        self.recorder.create_subscription(DiagnosticArray, "/diagnostics", self.diagnostics.append, deep)
        self.deliveries: dict[str, Delivery] = {}
        self.publishers: dict[str, Any] = {}
        self.sampled: set[Any] = set()  # watched subscriptions the node takes from itself

    def watch(self, topic: str, malformed: Callable[[Any], bool], used: Callable[[], Any],
              batch_handler: str = "") -> Delivery:
        """Wrap the node's callback of ``topic`` (or, for a topic the node samples, its method
        ``batch_handler`` that takes a list of them): judge each message and what the node did with it.

        ``used()`` is a count of outputs (int) or a token that changes when the node takes the
        message in (the object holding the latest value).
        """
        subscription = input_subscription(self.node, topic)
        node = self.node
        # The nodes take queued messages past the callback to handle them as a batch; the judge
        # needs one message per call, so each fuzzed message is handled on its own here (a sampled
        # topic's messages are taken as the node takes them, then handed over one by one).
        taken = self.sampled
        if batch_handler:
            taken.add(subscription)
        take = type(node).take_waiting
        node.take_waiting = lambda waiting, limit=0: take(node, waiting, limit) if waiting in taken else []
        delivery = self.deliveries.setdefault(topic, Delivery())
        if batch_handler:
            handle_batch = getattr(node, batch_handler)

            def original(message: Any) -> None:
                handle_batch([message])
        else:
            original = subscription.callback

        def judged(message: Any) -> None:
            rejected_before, used_before = sum(node.rejections.values()), used()
            bad = malformed(message)
            original(message)
            rejected = sum(node.rejections.values()) - rejected_before
            used_after = used()
            outputs = used_after - used_before if isinstance(used_after, int) else int(used_after is not used_before)
            delivery.received += 1
            delivery.rejected += rejected
            delivery.used += outputs
            delivery.malformed += bad
            if (bad and (rejected != 1 or outputs)) or rejected + outputs != 1:
                delivery.failures.append(
                    f"{topic} message {message!r}: malformed={bad}, rejections +{rejected}, outputs +{outputs}"
                )

        if batch_handler:
            def judged_batch(batch: list[Any]) -> None:
                for message in batch:
                    judged(message)

            setattr(node, batch_handler, judged_batch)
        else:
            subscription.callback = judged
        publisher_qos = QoSProfile(depth=BATCH * 2)
        publisher_qos.reliability = subscription.qos_profile.reliability
        self.publishers[topic] = self.driver.create_publisher(subscription.msg_type, topic, publisher_qos)
        return delivery

    def wait_matched(self) -> None:
        assert spin_until(
            self.executor,
            lambda: all(pub.get_subscription_count() >= 1 for pub in self.publishers.values()),
            DELIVERY_TIMEOUT,
        ), "fuzz publishers did not match the node's subscriptions"

    def drive(self, topic: str, messages: Iterator[Any]) -> None:
        """Publish ``messages`` in batches; each batch must be delivered before the next."""
        delivery, publisher = self.deliveries[topic], self.publishers[topic]
        batch: list[Any] = []
        for message in messages:
            batch.append(message)
            if len(batch) == BATCH:
                self._send(delivery, publisher, batch)
                batch = []
        if batch:
            self._send(delivery, publisher, batch)

    def _send(self, delivery: Delivery, publisher: Any, batch: list[Any]) -> None:
        expected = delivery.received + len(batch)
        for message in batch:
            publisher.publish(message)
        delivered = spin_until(self.executor, lambda: delivery.received >= expected, DELIVERY_TIMEOUT)
        assert delivered, f"{publisher.topic_name}: {expected - delivery.received} message(s) not delivered"
        assert self.node in self.executor.get_nodes()

    def settle(self, seconds: float = 0.3) -> None:
        """Spin a little so the recorder has every output."""
        spin_until(self.executor, lambda: False, seconds)

    def node_statuses(self) -> list[Any]:
        name = self.node.get_fully_qualified_name()
        return [status for array in self.diagnostics for status in array.status if status.name == name]

    def reported_rejections(self) -> int:
        """'rejected (total)' of the node's latest status on /diagnostics, after a fresh publish."""
        self.diagnostics.clear()
        assert spin_until(self.executor, lambda: bool(self.node_statuses()), DELIVERY_TIMEOUT)
        values = {item.key: item.value for item in self.node_statuses()[-1].values}
        return int(values[status_keys.REJECTED_TOTAL])

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        for member in (self.node, self.driver, self.recorder):
            member.destroy_node()


def check_deliveries(rig: Rig, topics: list[str]) -> None:
    for topic in topics:
        delivery = rig.deliveries[topic]
        assert delivery.received >= MESSAGES_PER_TOPIC
        assert not delivery.failures, "\n".join(delivery.failures[:5])
        # The fuzz reaches both sides of the node: plenty of rejections and plenty of use.
        assert delivery.malformed > MESSAGES_PER_TOPIC // 10, topic
        assert delivery.received - delivery.malformed > MESSAGES_PER_TOPIC // 10, topic
    assert rig.reported_rejections() == sum(rig.node.rejections.values())


def check_diagnostics_finite(rig: Rig) -> None:
    """Every numeric value on /diagnostics is finite (reasons in text are not values)."""
    for array in rig.diagnostics:
        for status in array.status:
            assert 0 <= status.level[0] <= 3
            for item in status.values:
                if item.key.startswith("last_"):
                    continue  # describes the last rejected input or solve, e.g. its infinite residual
                for word in item.value.split():
                    assert word.lower().strip("[],") not in ("nan", "inf", "-inf"), (status.name, item)


@pytest.fixture
def shipped() -> Platform:
    return load_platform()


@contextlib.contextmanager
def make_rig(factory: Callable[..., Node], outputs: dict[str, type], **overrides: Any) -> Iterator[Rig]:
    """The node made by ``factory`` with parameter overrides, in a rig on a fresh context and domain."""
    with isolated_domain() as domain, probe_context(domain) as context:
        parameters = [Parameter(name, value=value) for name, value in overrides.items()]
        node = factory(context=context, parameter_overrides=parameters)
        rig = Rig(context, node, outputs)
        try:
            yield rig
        finally:
            rig.close()


# --- ik_node ----------------------------------------------------------------------------------------


def check_ik_outputs(rig: Rig, platform: Platform, clamp: bool) -> int:
    """Check every published command; returns how many were saturated (outside a limit)."""
    commands = rig.outputs["leg_lengths"]
    voltages = rig.outputs["pzt_voltage"]
    compensation = rig.outputs["pzt_compensation"]
    assert len(commands) == len(voltages) == len(compensation) == rig.node.published
    saturated = 0
    for command, voltage, delta in zip(commands, voltages, compensation, strict=False):
        lengths, forces = np.array(command.position), np.array(command.effort)
        volts, compression = np.array(voltage.data), np.array(delta.data)
        assert sorted(command.name) == LEGS and command.name == LEGS
        assert lengths.shape == forces.shape == volts.shape == compression.shape == (6,)
        assert finite(lengths, forces, volts, compression), command
        assert np.all((lengths >= platform.min_length) & (lengths <= platform.max_length)), command
        assert np.all((volts >= platform.min_voltage) & (volts <= platform.max_voltage)), voltage
        np.testing.assert_allclose(compression, volts * platform.stroke_per_volt, rtol=1e-12, atol=1e-20)
        over = np.any(forces > platform.max_force) or np.any(forces < platform.min_force)
        if over:
            assert clamp, f"saturated command published under the reject policy: {command}"
            saturated += 1
    return saturated


def test_ik_node_survives_fuzzed_targets_and_wrenches(shipped: Platform) -> None:
    from fsp_ros.nodes.ik_node import IkNode

    outputs = {"leg_lengths": JointState, "pzt_voltage": Float64MultiArray, "pzt_compensation": Float64MultiArray}
    with make_rig(IkNode, outputs, diagnostics_period=0.2, warn_throttle=3600.0) as rig:
        node = rig.node
        # a valid target is taken for the planner (which starts its move or refuses its path off the
        # executor's thread): the ticks publish the commands
        rig.watch("target_pose", malformed_pose, lambda: node.valid_targets, batch_handler="on_targets")
        rig.watch("load_wrench", malformed_wrench, lambda: node.controller.disturbance)
        rig.wait_matched()
        fuzz = Generator(shipped, seed=1)
        half = MESSAGES_PER_TOPIC // 2
        index = 0
        for _phase, policy in enumerate(("reject", "clamp")):
            if policy == "clamp":
                result = node.set_parameters([Parameter("saturation_policy", value="clamp")])[0]
                assert result.successful, result.reason
                node.timer.reset()
            for _ in range(half // 50):
                # Interleave: a few wrenches (the load the next targets are solved for), then targets.
                rig.drive("load_wrench", (fuzz.wrench(index + k) for k in range(50)))
                rig.drive("target_pose", (fuzz.target(index + k) for k in range(50)))
                index += 50
            node.timer.cancel()  # the loop streams commands: stop it so every output can be counted
            rig.settle()
            if policy == "reject":
                assert check_ik_outputs(rig, shipped, clamp=False) == 0
                assert node.clamped == 0
        saturated = check_ik_outputs(rig, shipped, clamp=True)
        assert node.clamped >= saturated > 0
        levels = [status.level[0] for status in rig.node_statuses()]
        assert 2 in levels, "clamped commands were published without an ERROR status"
        check_deliveries(rig, ["target_pose", "load_wrench"])
        check_diagnostics_finite(rig)


# --- load_simulator, fk_node, saturation_monitor -------------------------------------------------------


def check_joint_state_outputs(messages: list[JointState], with_effort: bool) -> None:
    for message in messages:
        assert message.name == LEGS
        assert len(message.position) == 6 and finite(message.position), message
        if with_effort:
            assert len(message.effort) == 6 and finite(message.effort), message


def check_wrench_outputs(messages: list[WrenchStamped]) -> None:
    assert messages, "no load_wrench published"
    for message in messages:
        f, t = message.wrench.force, message.wrench.torque
        assert message.header.frame_id == FRAME and finite(f.x, f.y, f.z, t.x, t.y, t.z), message


def in_leg_order(message: JointState, field_name: str = "position") -> np.ndarray:
    values = dict(zip(message.name, getattr(message, field_name), strict=False))
    return np.array([values[name] for name in LEGS])


def test_load_simulator_survives_fuzzed_commands(shipped: Platform) -> None:
    from fsp_ros.nodes.load_simulator import LoadSimulator

    outputs = {"leg_length_feedback": JointState, "load_wrench": WrenchStamped}
    with make_rig(LoadSimulator, outputs, diagnostics_period=0.2, warn_throttle=3600.0) as rig:
        node = rig.node
        delivery = rig.watch("leg_lengths", lambda m: malformed_joint_state(m, ("position",)), lambda: node.feedbacks)
        rig.wait_matched()
        # Few usable commands and little finite garbage: each costs the plant several forward solves.
        fuzz = Generator(shipped, seed=2, clean=0.1, finite_share=0.03)
        rig.drive("leg_lengths", (fuzz.command(index, with_effort=bool(index % 2)) for index in range(MESSAGES_PER_TOPIC)))
        rig.settle()
        feedback = rig.outputs["leg_length_feedback"]
        assert len(feedback) == node.feedbacks == delivery.used
        check_joint_state_outputs(feedback, with_effort=True)
        check_wrench_outputs(rig.outputs["load_wrench"])
        check_deliveries(rig, ["leg_lengths"])
        check_diagnostics_finite(rig)


def test_fk_node_survives_fuzzed_feedback(shipped: Platform, fk_model_file) -> None:
    from fsp_ros.nodes.fk_node import FkNode

    outputs = {"estimated_pose": PoseStamped}
    with make_rig(
        FkNode, outputs, model_path=str(fk_model_file), diagnostics_period=0.2, warn_throttle=3600.0,
        publish_rate=0.0,  # every feedback through the callback the rig judges
    ) as rig:
        node = rig.node
        sent: dict[int, JointState] = {}
        delivery = rig.watch(
            "leg_length_feedback", lambda m: malformed_joint_state(m, ("position",)), lambda: node.published
        )
        rig.wait_matched()
        fuzz = Generator(shipped, seed=3, finite_share=0.05)

        def messages() -> Iterator[JointState]:
            for index in range(MESSAGES_PER_TOPIC):
                sent[index] = fuzz.feedback(index)
                yield sent[index]

        rig.drive("leg_length_feedback", messages())
        rig.settle()
        poses = rig.outputs["estimated_pose"]
        assert len(poses) == node.published == delivery.used
        for pose in poses:
            p, q = pose.pose.position, pose.pose.orientation
            assert pose.header.frame_id == FRAME and finite(p.x, p.y, p.z, q.x, q.y, q.z, q.w), pose
            quaternion = np.array([q.x, q.y, q.z, q.w])
            assert abs(np.linalg.norm(quaternion) - 1.0) < 1e-12
            # A published estimate reproduces the lengths it was computed from.
            measured = in_leg_order(sent[pose.header.stamp.sec])
            reached = leg_lengths(shipped, np.array([p.x, p.y, p.z]), quaternion_to_matrix(quaternion))
            assert np.abs(reached - measured).max() < 1e-9, pose
        check_deliveries(rig, ["leg_length_feedback"])
        check_diagnostics_finite(rig)


def test_saturation_monitor_survives_fuzzed_voltages_and_legs(shipped: Platform) -> None:
    from fsp_ros.nodes.saturation_monitor import SaturationMonitor

    with make_rig(SaturationMonitor, {}, diagnostics_period=0.05, warn_throttle=3600.0,
                  sample_rate=0.0) as rig:  # every message through the callback the rig judges
        node = rig.node
        rig.watch("pzt_voltage", malformed_leg_array, lambda: node.voltages)
        rig.watch("leg_lengths", lambda m: malformed_joint_state(m, ("position", "effort")), lambda: node.legs)
        rig.wait_matched()
        fuzz = Generator(shipped, seed=4)
        for start in range(0, MESSAGES_PER_TOPIC, 100):
            rig.drive("pzt_voltage", (fuzz.leg_array() for _ in range(100)))
            rig.drive("leg_lengths", (fuzz.command(start + k, with_effort=True) for k in range(100)))
        rig.settle()
        name = node.get_fully_qualified_name()
        leg_statuses = [
            status for array in rig.diagnostics for status in array.status if status.name.startswith(f"{name}: leg_")
        ]
        assert len(leg_statuses) >= 6
        check_deliveries(rig, ["pzt_voltage", "leg_lengths"])
        check_diagnostics_finite(rig)

def test_ik_node_clamps_after_a_rejection_without_raising(shipped: Platform) -> None:
    # Found by the fuzzing above: a warning, then the clamp's error message, from one node.
    from fsp_ros.nodes.ik_node import IkNode

    with isolated_domain() as domain, probe_context(domain) as context:
        node = IkNode(context=context, parameter_overrides=[
            Parameter("saturation_policy", value="clamp"), Parameter("warn_throttle", value=0.0),
        ])
        try:
            wrong_frame = PoseStamped()
            wrong_frame.header.frame_id = "base"
            wrong_frame.pose.orientation.w = 1.0
            node.on_targets([wrong_frame])
            assert sum(node.rejections.values()) == 1
            saturating = PoseStamped()
            saturating.header.frame_id = FRAME
            saturating.pose.position.z = shipped.home_height
            saturating.pose.orientation.w = 1.0
            # far beyond F_max per leg
            node.controller.set_disturbance(np.array([0.0, 0.0, -1500.0, 0.0, 0.0, 0.0]), node.seconds_now())
            node.on_targets([saturating])
            deadline = time.monotonic() + 5.0
            while node.published == 0 and time.monotonic() < deadline:
                node.on_tick()  # the move starts after its planning lead
            assert node.clamped == 1 and node.published == 1
        finally:
            node.destroy_node()


# --- inputs sized to hurt, text without a bound, the last check before publishing ---------------------


class CountingSequence:
    """A sequence of ``size`` copies of ``item`` that counts how many elements were read."""

    def __init__(self, size: int, item: Any) -> None:
        self.size, self.item, self.reads = size, item, 0

    def __len__(self) -> int:
        return self.size

    def __getitem__(self, index: Any) -> Any:
        self.reads += 1
        if isinstance(index, int) and not -self.size <= index < self.size:
            raise IndexError(index)
        return self.item

    def __iter__(self) -> Iterator[Any]:
        for _ in range(self.size):
            self.reads += 1
            yield self.item


def test_a_wrong_size_is_refused_before_any_element_is_read() -> None:
    from types import SimpleNamespace

    from fsp_ros.nodes.messages import Rejected, parse_joint_state, parse_leg_array

    names = CountingSequence(40_000, "leg_1")
    message = SimpleNamespace(name=names, position=CountingSequence(40_000, 0.3), effort=[])
    verdict = parse_joint_state(message, ("position",))
    assert isinstance(verdict, Rejected) and verdict.category == "names", verdict
    assert names.reads == 0 and message.position.reads == 0
    assert "40000" in verdict.reason and len(verdict.reason) < 100

    positions = CountingSequence(400_000, 0.3)
    message = SimpleNamespace(name=list(LEGS), position=positions)
    verdict = parse_joint_state(message, ("position",))
    assert isinstance(verdict, Rejected) and verdict.category == "size" and positions.reads == 0, verdict

    data = CountingSequence(1_000_000, 1.0)
    array = SimpleNamespace(data=data, layout=SimpleNamespace(dim=[]))
    verdict = parse_leg_array(array, "pzt_voltage")
    assert isinstance(verdict, Rejected) and data.reads == 0, verdict


def huge_inputs(platform: Platform) -> dict[str, list[Any]]:
    """Per topic, messages of a few hundred kB to 10 MB that must be refused."""
    many_names = JointState(name=[f"leg_{i % 7}" for i in range(40_000)], position=[0.3] * 40_000)
    duplicated = JointState(name=[*LEGS[:5], "x" * 1_000_000], position=[0.3] * 6, effort=[1.0] * 6)
    pose = PoseStamped()
    pose.header.frame_id = "f" * 10_000_000
    pose.pose.orientation.w = 1.0
    wrench = WrenchStamped()
    wrench.header.frame_id = "w" * 10_000_000
    layout = Float64MultiArray(data=[1.0] * 6)
    layout.layout.dim = [MultiArrayDimension(label="l" * 1_000_000, size=6, stride=6)] * 3
    twist = TwistStamped()
    twist.header.frame_id = "t" * 10_000_000
    named = MultiDOFJointTrajectory(joint_names=["j" * 1_000_000, "k"])
    named.header.frame_id = "fsp_base"
    point = MultiDOFJointTrajectoryPoint(transforms=[Transform()])
    many_points = MultiDOFJointTrajectory(joint_names=["tool"], points=[point] * (MAX_WAYPOINTS + 1))
    many_points.header.frame_id = "fsp_base"
    return {
        "joint_state": [many_names, duplicated],
        "target_pose": [pose],
        "load_wrench": [wrench],
        "pzt_voltage": [layout, Float64MultiArray(data=[1.0] * 100_000)],
        "target_twist": [twist],
        "target_trajectory": [named, many_points],
    }


#: Longest text the nodes may keep or publish about a rejected message (characters).
TEXT_LIMIT = 400


@pytest.mark.parametrize("node_name", ["ik_node", "fk_node", "load_simulator", "saturation_monitor"])
def test_huge_messages_are_refused_with_bounded_text(node_name: str, shipped: Platform, fk_model_file) -> None:
    from fsp_ros.nodes.fk_node import FkNode
    from fsp_ros.nodes.ik_node import IkNode
    from fsp_ros.nodes.load_simulator import LoadSimulator
    from fsp_ros.nodes.saturation_monitor import SaturationMonitor

    factory, topics = {
        "ik_node": (IkNode, {"target_pose": PoseStamped, "load_wrench": WrenchStamped, "target_twist": TwistStamped,
                             "target_trajectory": MultiDOFJointTrajectory}),
        "fk_node": (FkNode, {"leg_length_feedback": JointState}),
        "load_simulator": (LoadSimulator, {"leg_lengths": JointState}),
        "saturation_monitor": (SaturationMonitor, {"leg_lengths": JointState, "pzt_voltage": Float64MultiArray}),
    }[node_name]
    overrides = {"diagnostics_period": 0.05, "warn_throttle": 0.0}
    if node_name == "fk_node":
        overrides.update(model_path=str(fk_model_file), publish_rate=0.0)  # the callback's subscription
    if node_name == "saturation_monitor":
        overrides.update(sample_rate=0.0)  # the callbacks' subscriptions
    inputs = huge_inputs(shipped)
    with make_rig(factory, {}, **overrides) as rig:
        node = rig.node
        expected = 0
        publishers = {}
        for topic, message_type in topics.items():
            qos = QoSProfile(depth=10)
            subscription = input_subscription(node, topic)
            qos.reliability = subscription.qos_profile.reliability
            publishers[topic] = rig.driver.create_publisher(message_type, topic, qos)
        assert spin_until(rig.executor, lambda: all(p.get_subscription_count() for p in publishers.values()), 10.0)
        for topic, publisher in publishers.items():
            kind = "joint_state" if topics[topic] is JointState else topic
            for message in inputs[kind]:
                publisher.publish(message)
                expected += 1
                assert spin_until(rig.executor, lambda: sum(node.rejections.values()) >= expected, 20.0), topic
                assert len(node.last_rejection) <= TEXT_LIMIT, node.last_rejection[:500]
        assert sum(node.rejections.values()) == expected
        rig.diagnostics.clear()
        assert spin_until(rig.executor, lambda: len(rig.diagnostics) >= 3, 10.0)
        for array in rig.diagnostics:
            for status in array.status:
                assert len(status.message) <= TEXT_LIMIT, status.message[:500]
                for item in status.values:
                    assert len(item.key) + len(item.value) <= TEXT_LIMIT, (item.key, item.value[:500])


def test_a_non_finite_output_is_withheld_counted_and_reported_as_error(shipped: Platform) -> None:
    """The last check before publishing (the judge refuses every non-finite command itself, so the
    check is driven directly): a set of messages with one NaN anywhere is not published at all,
    is counted, and the node's status is ERROR from then on."""
    from fsp_ros.nodes.ik_node import IkNode
    from fsp_ros.nodes.messages import joint_state_message, leg_array_message, pose_message

    outputs = {"probe_legs": JointState, "probe_voltage": Float64MultiArray, "probe_pose": PoseStamped}
    with make_rig(IkNode, outputs, diagnostics_period=0.05) as rig:
        node = rig.node
        legs = node.create_publisher(JointState, "probe_legs", 10)
        voltage = node.create_publisher(Float64MultiArray, "probe_voltage", 10)
        pose = node.create_publisher(PoseStamped, "probe_pose", 10)
        assert spin_until(rig.executor, lambda: all(p.get_subscription_count() for p in (legs, voltage, pose)), 10.0)
        stamp = node.get_clock().now().to_msg()
        good_legs = joint_state_message(stamp, np.full(6, 0.3), np.full(6, 80.0))
        assert node.publish_checked((legs, good_legs), (voltage, leg_array_message(np.full(6, 75.0))))  # the control
        bad = [
            ((legs, joint_state_message(stamp, np.full(6, 0.3), np.r_[80.0, 80.0, math.nan, 80.0, 80.0, 80.0])),
             (voltage, leg_array_message(np.full(6, 75.0)))),
            ((legs, good_legs), (voltage, leg_array_message(np.r_[75.0, math.inf, 75.0, 75.0, 75.0, 75.0]))),
            ((pose, pose_message(stamp, FRAME, np.array([0.0, -math.inf, 0.27]), np.array([0.0, 0.0, 0.0, 1.0]))),),
        ]
        for pairs in bad:
            assert not node.publish_checked(*pairs)
        rig.settle()
        assert len(rig.outputs["probe_legs"]) == len(rig.outputs["probe_voltage"]) == 1
        assert not rig.outputs["probe_pose"]
        assert node.withheld == 3
        rig.diagnostics.clear()
        assert spin_until(rig.executor, lambda: len(rig.node_statuses()) >= 2, 10.0)
        status = rig.node_statuses()[-1]
        assert status.level[0] == 2 and "not finite" in status.message and "probe_pose" in status.message, status
        values = {item.key: item.value for item in status.values}
        assert values[status_keys.OUTPUTS_WITHHELD_TOTAL] == "3"
