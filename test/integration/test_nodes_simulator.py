"""load_simulator over DDS, on simulated time: the profile's wrench, the reached lengths, noise."""

from __future__ import annotations

import time

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from rclpy.qos import qos_profile_sensor_data
from ros_harness import harness, overrides, sim_time, stamp
from rosgraph_msgs.msg import Clock
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import JointState

from fsp_ros.core.kinematics import leg_lengths, solve_inverse
from fsp_ros.core.loads import LoadProfile
from fsp_ros.nodes.load_simulator import LoadSimulator
from fsp_ros.nodes.messages import LEG_NAMES, joint_state_message, stamp_seconds

POSE = np.array([0.012, -0.008, 0.281, 0.03, -0.05, 0.07])


class SimRig:
    def __init__(self, rig, **parameters) -> None:
        self.rig = rig
        self.node = rig.add(LoadSimulator(
            context=rig.context, parameter_overrides=sim_time() + overrides(diagnostics_period=0.1, **parameters)
        ))
        self.clock = rig.publisher(Clock, "/clock")
        self.commands = rig.publisher(JointState, "leg_lengths")
        self.wrenches = rig.collect(WrenchStamped, "load_wrench", qos_profile_sensor_data)
        self.feedback = rig.collect(JointState, "leg_length_feedback", qos_profile_sensor_data)
        rig.wait_connected(self.clock, self.commands, "load_wrench", "leg_length_feedback")

    def advance(self, seconds: float) -> np.ndarray:
        """Set the simulated clock and return the wrench the simulator publishes for that time."""
        def published() -> bool:
            return any(stamp_seconds(w.header.stamp) == pytest.approx(seconds, abs=1e-9) for w in self.wrenches)
        for _ in range(100):
            self.clock.publish(Clock(clock=stamp(seconds)))
            if self.rig.spin_until(published, timeout=0.2):
                w = next(w for w in self.wrenches if stamp_seconds(w.header.stamp) == pytest.approx(seconds, abs=1e-9))
                return np.array([w.wrench.force.x, w.wrench.force.y, w.wrench.force.z,
                                 w.wrench.torque.x, w.wrench.torque.y, w.wrench.torque.z])
        raise AssertionError(f"no load_wrench at t = {seconds}")

    def settle(self, command: np.ndarray, seconds: float) -> JointState:
        """Send a command stamped ``seconds`` and return its feedback."""
        def answered() -> bool:
            return any(stamp_seconds(f.header.stamp) == seconds for f in self.feedback)
        message = joint_state_message(stamp(seconds), command)
        for _ in range(50):
            self.commands.publish(message)
            if self.rig.spin_until(answered, timeout=0.5):
                return next(f for f in self.feedback if stamp_seconds(f.header.stamp) == seconds)
        raise AssertionError("no leg_length_feedback")


@pytest.mark.parametrize(
    ("kind", "times"),
    [("nominal", [0.5]), ("step", [0.5, 1.5]), ("sine", [0.125, 0.4]), ("shock", [0.3, 1.2]), ("mass_change", [2.0])],
)
def test_published_wrench_is_the_profile_at_the_simulated_time(kind: str, times: list[float]) -> None:
    with harness() as rig:
        sim = SimRig(rig, profile__kind=kind)
        profile = LoadProfile(kind=kind)
        for t in times:
            np.testing.assert_allclose(sim.advance(t), profile.wrench(t), rtol=1e-12, atol=1e-12)
        assert sim.wrenches[-1].header.frame_id == "fsp_base"


@pytest.mark.parametrize("compensate", [True, False])
def test_feedback_is_the_geometry_the_platform_reaches(platform, compensate: bool) -> None:
    rotation = Rotation.from_euler("xyz", POSE[3:]).as_matrix()
    with harness() as rig:
        sim = SimRig(rig, profile__kind="step")
        disturbance = sim.advance(1.5)
        command = solve_inverse(platform, POSE[:3], rotation, disturbance, compensate=compensate).commanded_lengths
        feedback = sim.settle(command, 1000.0)
        assert list(feedback.name) == list(LEG_NAMES)
        target_lengths = leg_lengths(platform, POSE[:3], rotation)
        error = np.array(feedback.position) - target_lengths
        if compensate:
            np.testing.assert_allclose(error, 0.0, atol=1e-13)
        else:
            # the legs lose their compression δ = f/k (tens of nm), to within the pose's small shift
            expected = -solve_inverse(platform, POSE[:3], rotation, disturbance).compression
            np.testing.assert_allclose(error, expected, rtol=1e-3)
            assert np.all(error < -30e-9)
        # effort carries the true forces: equilibrium with gravity plus the 200 N step
        forces = np.array(feedback.effort)
        units = solve_inverse(platform, POSE[:3], rotation).unit_vectors
        assert np.sum(forces * units[:, 2]) == pytest.approx(platform.weight + 200.0, rel=1e-6)


def test_feedback_noise_is_seeded(platform) -> None:
    rotation = Rotation.from_euler("xyz", POSE[3:]).as_matrix()
    command = solve_inverse(platform, POSE[:3], rotation).commanded_lengths
    exact = leg_lengths(platform, POSE[:3], rotation)
    runs = []
    for _ in range(2):
        with harness() as rig:
            sim = SimRig(rig, noise_std=1e-8, noise_seed=4)
            sim.advance(0.5)
            runs.append(np.array([sim.settle(command, 100.0 + i).position for i in range(3)]))
    np.testing.assert_array_equal(runs[0], runs[1])
    assert 1e-10 < np.max(np.abs(runs[0] - exact)) < 1e-7
    assert len({tuple(row) for row in runs[0]}) == 3


def test_bad_commands_are_rejected_and_counted(platform) -> None:
    with harness() as rig:
        sim = SimRig(rig)
        sim.advance(0.5)
        bad = joint_state_message(stamp(1.0), np.full(6, 0.28))
        bad.name = list(LEG_NAMES[:5]) + ["leg_9"]
        unreachable = joint_state_message(stamp(2.0), np.full(6, platform.max_length + 0.05))
        sim.commands.publish(bad)
        sim.commands.publish(unreachable)
        assert rig.spin_until(lambda: sim.node.rejections["names"] == 1 and sim.node.rejections["unreachable"] == 1)
        good = solve_inverse(platform, POSE[:3], Rotation.from_euler("xyz", POSE[3:]).as_matrix()).commanded_lengths
        sim.settle(good, 3.0)
        assert {stamp_seconds(f.header.stamp) for f in sim.feedback} <= {3.0, 0.5}


def test_a_load_change_moves_the_platform_under_a_held_command(platform) -> None:
    rotation = Rotation.from_euler("xyz", POSE[3:]).as_matrix()
    with harness() as rig:
        sim = SimRig(rig, profile__kind="step")
        sim.advance(0.5)
        command = solve_inverse(platform, POSE[:3], rotation).commanded_lengths
        before = np.array(sim.settle(command, 100.0).position)
        sim.advance(1.5)  # the step arrives; the same command now sags the platform
        assert rig.spin_until(lambda: any(stamp_seconds(f.header.stamp) == 1.5 for f in sim.feedback))
        after = np.array(next(f for f in sim.feedback if stamp_seconds(f.header.stamp) == 1.5).position)
        assert np.all(after < before - 5e-9)


def test_queued_commands_are_superseded_by_the_newest(platform) -> None:
    rotation = Rotation.from_euler("xyz", POSE[3:]).as_matrix()
    newest = solve_inverse(platform, POSE[:3], rotation).commanded_lengths
    older = [solve_inverse(platform, POSE[:3] + [0.0, 0.0, dz], rotation).commanded_lengths for dz in (-0.002, 0.002)]
    with harness() as rig:
        sim = SimRig(rig)
        sim.advance(0.5)
        before = len(sim.feedback)
        for seconds, command in zip((10.0, 11.0, 12.0), (*older, newest), strict=False):  # queued: nothing spins
            sim.commands.publish(joint_state_message(stamp(seconds), command))
        time.sleep(0.3)
        assert rig.spin_until(lambda: sim.node.commands == 3)
        rig.spin_until(lambda: False, timeout=0.2)  # feedback for a superseded command would arrive meanwhile
        answered = [stamp_seconds(f.header.stamp) for f in sim.feedback[before:]]
        assert answered == [12.0] and sim.node.superseded == 2
        np.testing.assert_allclose(sim.feedback[-1].position, leg_lengths(platform, POSE[:3], rotation), atol=1e-13)
