"""ik_node over DDS: outputs against the core, stale wrench, every bad-input case, saturation policy."""

from __future__ import annotations

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.qos import qos_profile_sensor_data
from ros_harness import harness, level, overrides, stamp, status_values, target_message
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from fsp_ros.core.kinematics import solve_inverse
from fsp_ros.nodes.ik_node import IkNode
from fsp_ros.nodes.messages import LEG_NAMES, stamp_seconds, wrench_message

POSES = np.array([
    [0.0, 0.0, 0.270, 0.0, 0.0, 0.0],
    [0.012, -0.008, 0.281, 0.03, -0.05, 0.07],
    [-0.018, 0.015, 0.255, -0.07, 0.04, -0.02],
])
#: A pose inside the stroke close to the rotational singularity (condition number about 7e3).
NEAR_SINGULAR = np.array([0.0, 0.0, 0.300, 0.0, 0.0, 1.5664])


class IkRig:
    """ik_node with the probe's publishers and collectors."""

    def __init__(self, rig, **parameters) -> None:
        self.rig = rig
        self.node = rig.add(IkNode(context=rig.context, parameter_overrides=overrides(diagnostics_period=0.1, **parameters)))
        self.targets = rig.publisher(PoseStamped, "target_pose")
        self.wrenches = rig.publisher(WrenchStamped, "load_wrench", qos_profile_sensor_data)
        self.lengths = rig.collect(JointState, "leg_lengths")
        self.voltages = rig.collect(Float64MultiArray, "pzt_voltage")
        self.compensation = rig.collect(Float64MultiArray, "pzt_compensation")
        rig.wait_connected(self.targets, self.wrenches, "leg_lengths", "pzt_voltage", "pzt_compensation")

    def send(self, message: PoseStamped) -> None:
        self.targets.publish(message)

    def command(self, pose: np.ndarray, seconds: float) -> tuple[JointState, Float64MultiArray, Float64MultiArray]:
        """Send a target and wait for its three outputs."""
        count = len(self.lengths)
        self.send(target_message(pose, seconds))
        assert self.rig.spin_until(lambda: len(self.lengths) > count and len(self.voltages) > count
                                   and len(self.compensation) > count)
        assert stamp_seconds(self.lengths[-1].header.stamp) == pytest.approx(seconds, abs=1e-9)
        return self.lengths[-1], self.voltages[-1], self.compensation[-1]

    def set_wrench(self, wrench: np.ndarray) -> None:
        """Publish a wrench until ik_node holds it."""
        message = wrench_message(stamp(0.0), "fsp_base", wrench)
        def holds() -> bool:
            return self.node.wrench_received is not None and np.array_equal(self.node.wrench, wrench)
        for _ in range(100):
            self.wrenches.publish(message)
            if self.rig.spin_until(holds, timeout=0.2):
                return
        raise AssertionError("ik_node did not receive the wrench")


def _expected(platform, pose, disturbance=None, compensate=True):
    rotation = Rotation.from_euler("xyz", pose[3:]).as_matrix()
    return solve_inverse(platform, pose[:3], rotation, disturbance, compensate=compensate)


def test_targets_give_the_core_lengths_voltages_and_compensation(platform) -> None:
    disturbance = np.array([5.0, -3.0, -200.0, 0.2, -0.1, 0.05])
    with harness() as rig:
        ik = IkRig(rig)
        for index, pose in enumerate(POSES):
            lengths, voltages, compensation = ik.command(pose, 100.0 + index)
            expected = _expected(platform, pose)
            assert list(lengths.name) == list(LEG_NAMES)
            np.testing.assert_allclose(lengths.position, expected.commanded_lengths, rtol=0, atol=1e-15)
            np.testing.assert_allclose(lengths.effort, expected.forces, rtol=1e-12)
            np.testing.assert_allclose(voltages.data, expected.voltages, rtol=1e-12)
            np.testing.assert_allclose(compensation.data, expected.compression, rtol=1e-12)
            assert voltages.layout.dim[0].label == "leg" and voltages.layout.dim[0].size == 6
            # the command is the geometric length plus δ, and δ = n d33 V
            np.testing.assert_allclose(np.array(lengths.position) - expected.lengths, compensation.data, atol=1e-16)
            np.testing.assert_allclose(np.array(voltages.data) * platform.stroke_per_volt, compensation.data, rtol=1e-12)
        ik.set_wrench(disturbance)
        lengths, voltages, _ = ik.command(POSES[1], 200.0)
        expected = _expected(platform, POSES[1], disturbance)
        np.testing.assert_allclose(lengths.effort, expected.forces, rtol=1e-12)
        np.testing.assert_allclose(voltages.data, expected.voltages, rtol=1e-12)
        # 200 N more payload: the legs' vertical components carry it (equilibrium, independent of the core)
        units = expected.unit_vectors
        assert np.sum(np.array(lengths.effort) * units[:, 2]) == pytest.approx(platform.weight + 200.0, rel=1e-9)


def test_without_compensation_the_command_is_geometric_and_the_stacks_undriven(platform) -> None:
    with harness() as rig:
        ik = IkRig(rig, compensate=False)
        lengths, voltages, compensation = ik.command(POSES[2], 1.0)
        expected = _expected(platform, POSES[2])
        np.testing.assert_allclose(lengths.position, expected.lengths, rtol=0, atol=1e-15)
        assert list(voltages.data) == [0.0] * 6 and list(compensation.data) == [0.0] * 6
        np.testing.assert_allclose(lengths.effort, expected.forces, rtol=1e-12)


def test_stale_wrench_falls_back_to_nominal_with_a_warning(platform) -> None:
    with harness() as rig:
        ik = IkRig(rig, wrench_timeout=0.3)
        ik.set_wrench(np.array([0.0, 0.0, -200.0, 0.0, 0.0, 0.0]))
        assert rig.spin_until(lambda: ik.node.wrench_age() > 0.3)
        lengths, _, _ = ik.command(POSES[0], 5.0)
        np.testing.assert_allclose(lengths.effort, _expected(platform, POSES[0]).forces, rtol=1e-12)
        status = rig.fresh_status("/ik_node")
        assert level(status) == 1 and "stale" in status.message


def test_queued_targets_are_answered_together_and_each_correctly(platform) -> None:
    cases = [POSES[0], POSES[1], "wrong_frame", POSES[2], "outside_stroke", POSES[1], "near_singular", POSES[0]]
    with harness() as rig:
        ik = IkRig(rig)
        for index, case in enumerate(cases):  # published without spinning: they queue at ik_node
            message = target_message(case, 10.0 + index) if not isinstance(case, str) else _bad_target(case)
            message.header.stamp = stamp(10.0 + index)
            ik.send(message)
        good = [i for i, case in enumerate(cases) if not isinstance(case, str)]
        assert rig.spin_until(lambda: len(ik.lengths) == len(good) and len(ik.voltages) == len(good))
        assert ik.node.largest_batch > 1
        assert [stamp_seconds(m.header.stamp) for m in ik.lengths] == [10.0 + i for i in good]
        for message, voltages, i in zip(ik.lengths, ik.voltages, good, strict=False):
            expected = _expected(platform, cases[i])
            np.testing.assert_allclose(message.position, expected.commanded_lengths, rtol=0, atol=1e-15)
            np.testing.assert_allclose(voltages.data, expected.voltages, rtol=1e-12)
        assert ik.node.rejections == {"frame_id": 1, "stroke": 1, "singular": 1}


def test_quaternion_slightly_off_unit_is_normalised(platform) -> None:
    with harness() as rig:
        ik = IkRig(rig)
        message = target_message(POSES[1], 3.0)
        o = message.pose.orientation
        o.x, o.y, o.z, o.w = (value * (1 + 5e-4) for value in (o.x, o.y, o.z, o.w))
        ik.send(message)
        assert rig.spin_until(lambda: len(ik.lengths) == 1)
        np.testing.assert_allclose(ik.lengths[0].position, _expected(platform, POSES[1]).commanded_lengths, atol=1e-15)


def _bad_target(case: str) -> PoseStamped:
    message = target_message(POSES[1], 50.0)
    if case == "nan_position":
        message.pose.position.y = float("nan")
    elif case == "inf_orientation":
        message.pose.orientation.z = float("inf")
    elif case == "zero_quaternion":
        message.pose.orientation.x = message.pose.orientation.y = message.pose.orientation.z = 0.0
        message.pose.orientation.w = 0.0
    elif case == "far_quaternion":
        message.pose.orientation.w *= 1.2
    elif case == "wrong_frame":
        message.header.frame_id = "world"
    elif case == "outside_stroke":
        message = target_message(np.array([0.0, 0.0, 0.45, 0.0, 0.0, 0.0]), 50.0)
    elif case == "near_singular":
        message = target_message(NEAR_SINGULAR, 50.0)
    return message


@pytest.mark.parametrize(
    ("case", "category"),
    [
        ("nan_position", "non_finite"),
        ("inf_orientation", "non_finite"),
        ("zero_quaternion", "quaternion"),
        ("far_quaternion", "quaternion"),
        ("wrong_frame", "frame_id"),
        ("outside_stroke", "stroke"),
        ("near_singular", "singular"),
    ],
)
def test_bad_targets_publish_nothing_and_are_counted(case: str, category: str) -> None:
    with harness() as rig:
        ik = IkRig(rig)
        ik.send(_bad_target(case))
        ik.command(POSES[0], 60.0)  # the node keeps running; the bad target produced nothing before it
        assert len(ik.lengths) == 1 and len(ik.voltages) == 1 and len(ik.compensation) == 1
        assert ik.node.rejections == {category: 1}
        status = rig.fresh_status("/ik_node", lambda s: f"rejected: {category}" in status_values(s))
        values = status_values(status)
        assert values[f"rejected: {category}"] == "1"
        assert "target_pose" in values["last rejection"]


@pytest.mark.parametrize("case", ["nan", "wrong_frame"])
def test_bad_wrenches_are_ignored_and_the_last_good_one_kept(platform, case: str) -> None:
    good = np.array([0.0, 0.0, -100.0, 0.0, 0.0, 0.0])
    with harness() as rig:
        ik = IkRig(rig)
        ik.set_wrench(good)
        message = wrench_message(stamp(1.0), "fsp_base", np.array([0.0, 0.0, -300.0, 0.0, 0.0, 0.0]))
        if case == "nan":
            message.wrench.force.x = float("nan")
        else:
            message.header.frame_id = "fsp_platform"
        category = "non_finite" if case == "nan" else "frame_id"
        for _ in range(100):
            ik.wrenches.publish(message)
            if rig.spin_until(lambda: ik.node.rejections[category] > 0, timeout=0.2):
                break
        assert ik.node.rejections[category] > 0
        lengths, _, _ = ik.command(POSES[1], 7.0)
        np.testing.assert_allclose(lengths.effort, _expected(platform, POSES[1], good).forces, rtol=1e-12)


OVERLOAD = np.array([0.0, 0.0, -700.0, 0.0, 0.0, 0.0])  # about 210 N per leg, above F_max


def test_saturated_commands_are_rejected_by_default(platform) -> None:
    assert np.max(_expected(platform, POSES[0], OVERLOAD).forces) > platform.max_force
    with harness() as rig:
        ik = IkRig(rig)
        ik.set_wrench(OVERLOAD)
        ik.send(target_message(POSES[0], 1.0))
        ik.set_wrench(np.zeros(6))
        ik.command(POSES[0], 2.0)
        assert len(ik.lengths) == 1
        assert ik.node.rejections == {"saturation": 1}


def test_clamp_policy_publishes_clamped_commands_with_error(platform) -> None:
    expected = _expected(platform, POSES[0], OVERLOAD)
    with harness() as rig:
        ik = IkRig(rig, saturation_policy="clamp")
        ik.set_wrench(OVERLOAD)
        lengths, voltages, compensation = ik.command(POSES[0], 1.0)
        clipped = np.clip(expected.voltages, platform.min_voltage, platform.max_voltage)
        assert np.max(voltages.data) == platform.max_voltage
        np.testing.assert_allclose(voltages.data, clipped, rtol=1e-12)
        np.testing.assert_allclose(compensation.data, clipped * platform.stroke_per_volt, rtol=1e-12)
        np.testing.assert_allclose(lengths.position, expected.lengths + clipped * platform.stroke_per_volt, atol=1e-15)
        # the force is reported as it is, so the monitor sees the overload
        np.testing.assert_allclose(lengths.effort, expected.forces, rtol=1e-12)
        status = rig.fresh_status("/ik_node", lambda s: level(s) == 2)
        assert "clamped" in status.message


def test_repeated_rejections_are_counted_but_the_warning_is_throttled(capfd) -> None:
    with harness() as rig:
        ik = IkRig(rig, warn_throttle=60.0)
        bad = _bad_target("wrong_frame")
        for count in range(1, 26):
            ik.send(bad)
            assert rig.spin_until(lambda: ik.node.rejections["frame_id"] == count)
        ik.command(POSES[0], 60.0)
        assert ik.node.rejections["frame_id"] == 25
    logged = capfd.readouterr().err
    assert logged.count("ignored target_pose message") == 1
    assert "expected 'fsp_base'" in logged


def test_a_load_too_large_for_finite_forces_is_refused_as_such() -> None:
    with harness() as rig:
        ik = IkRig(rig)
        ik.set_wrench(np.full(6, 1.7e308))  # finite, but the forces it takes overflow
        ik.send(target_message(POSES[0], 70.0))
        assert rig.spin_until(lambda: sum(ik.node.rejections.values()) == 1)
        rig.spin_until(lambda: False, timeout=0.2)  # an answer would arrive meanwhile
        assert len(ik.lengths) == 0 and ik.node.rejections == {"load": 1}
        assert "load is out of range" in ik.node.last_rejection
