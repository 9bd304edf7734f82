"""load_simulator over DDS, on simulated time: the profile's wrench, published when it changes and
kept alive, the reached lengths, noise, and the plant's mismatch: commands paired with their
voltage, the sensor stream, its latency, the lag."""

from __future__ import annotations

import time

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from ros_harness import harness, overrides, sim_time, stamp
from rosgraph_msgs.msg import Clock
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from fsp_ros.core.hysteresis import HysteresisShape
from fsp_ros.core.kinematics import leg_lengths, solve_inverse
from fsp_ros.core.loads import LoadProfile
from fsp_ros.core.plant import Plant, PlantMismatch
from fsp_ros.core.platform import default_config_path, load_parameters_file
from fsp_ros.nodes import status_keys
from fsp_ros.nodes.load_simulator import LoadSimulator
from fsp_ros.nodes.messages import LEG_NAMES, joint_state_message, leg_array_message, stamp_seconds

POSE = np.array([0.012, -0.008, 0.281, 0.03, -0.05, 0.07])


class SimRig:
    def __init__(self, rig, **parameters) -> None:
        self.rig = rig
        self.node = rig.add(LoadSimulator(
            context=rig.context, parameter_overrides=sim_time() + overrides(diagnostics_period=0.1, **parameters)
        ))
        self.clock = rig.publisher(Clock, "/clock")
        self.commands = rig.publisher(JointState, "leg_lengths")
        self.voltages = rig.publisher(Float64MultiArray, "pzt_voltage")
        self.wrenches = rig.collect(WrenchStamped, "load_wrench", qos_profile_sensor_data)
        self.feedback = rig.collect(JointState, "leg_length_feedback", qos_profile_sensor_data)
        rig.wait_connected(self.clock, self.commands, self.voltages, "load_wrench", "leg_length_feedback")
        self.delivered: list[tuple[float, float]] = []  # (stamp, node clock when published), s
        publish = self.node.publish_feedback

        def recording(stamp_, measured, forces) -> None:
            self.delivered.append((stamp_seconds(stamp_), self.node.seconds_now()))
            publish(stamp_, measured, forces)
        self.node.publish_feedback = recording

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


def test_load_wrench_is_published_when_it_changes_and_else_kept_alive_at_hold_rate() -> None:
    """Simulated time in 10 ms steps, publish_rate 100 Hz, hold_rate 10 Hz, a 200 N step at 1.005 s:
    the steady load comes every 0.1 s from the keep-alive tick with the profile's tick paused, which
    runs again two keep-alive periods before the step; the step goes out on the first tick after it,
    and the steady load again every 0.1 s."""
    with harness() as rig:
        sim = SimRig(rig, publish_rate=100.0, hold_rate=10.0, profile__kind="step", profile__step_time=1.005)
        paused: dict[float, bool] = {}
        for seconds in np.round(0.5 + 0.01 * np.arange(101), 9):
            sim.clock.publish(Clock(clock=stamp(float(seconds))))
            assert rig.spin_until(lambda at=seconds: sim.node.seconds_now() == pytest.approx(at, abs=1e-9)), seconds
            for _ in range(4):  # the timers that came due at this instant
                rig.executor.spin_once(timeout_sec=0.002)
            paused[float(seconds)] = sim.node.paused
        rig.spin_until(lambda: False, timeout=0.2)  # the last messages arrive
        assert sim.node.node_status()[2][status_keys.PROFILE_TICK].startswith("paused")
    stamps = [stamp_seconds(w.header.stamp) for w in sim.wrenches]
    forces = [w.wrench.force.z for w in sim.wrenches]
    expected = [0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.01, 1.1, 1.2, 1.3, 1.4, 1.5]
    np.testing.assert_allclose(stamps, expected, atol=1e-9)
    assert forces == [0.0] * 6 + [-200.0] * 6
    assert sim.node.wrenches == len(expected)
    assert all(paused[t] for t in (0.55, 0.85)) and not any(paused[t] for t in (0.9, 0.95, 1.0))
    assert all(paused[t] for t in (1.01, 1.25, 1.5))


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


REALISTIC = default_config_path().parent / "realistic_plant.yaml"


def _feedback_at(sim: SimRig, seconds: float) -> JointState | None:
    return next((f for f in sim.feedback if stamp_seconds(f.header.stamp) == pytest.approx(seconds, abs=1e-9)), None)


@pytest.mark.parametrize("voltage_first", [False, True])
def test_with_hysteresis_a_command_acts_with_its_own_voltage(platform, voltage_first: bool) -> None:
    """A first pair starts the pairing; the second command acts with its voltage in either order."""
    rotation = Rotation.from_euler("xyz", POSE[3:]).as_matrix()
    solution = solve_inverse(platform, POSE[:3], rotation)
    earlier_voltages = 0.6 * solution.voltages  # a command whose voltage is far from the next one's
    with harness() as rig:
        sim = SimRig(rig, plant__hysteresis__fraction=0.12)
        wrench = sim.advance(0.5)
        sim.voltages.publish(leg_array_message(earlier_voltages))
        assert rig.spin_until(lambda: sim.node.voltages == 1)
        sim.settle(solution.commanded_lengths, 99.0)
        command = joint_state_message(stamp(100.0), solution.commanded_lengths)
        if voltage_first:
            sim.voltages.publish(leg_array_message(solution.voltages))
            assert rig.spin_until(lambda: sim.node.voltages == 2)
            sim.commands.publish(command)
        else:
            sim.commands.publish(command)
            assert rig.spin_until(lambda: sim.node.commands == 2)
            rig.spin_until(lambda: False, timeout=0.3)
            assert _feedback_at(sim, 100.0) is None  # the command waits for its voltage
            sim.voltages.publish(leg_array_message(solution.voltages))
        assert rig.spin_until(lambda: _feedback_at(sim, 100.0) is not None)
        measured = np.array(_feedback_at(sim, 100.0).position)
        assert sim.node.unpaired == 0
    plant = Plant(platform, PlantMismatch(hysteresis=HysteresisShape(0.12)))
    plant.command(solution.commanded_lengths, earlier_voltages, 0.5)
    plant.command(solution.commanded_lengths, solution.voltages, 0.5)
    np.testing.assert_allclose(measured, plant.settle(wrench).lengths[0], rtol=0, atol=1e-14)
    # the stacks' rising branch falls short of the model's n d33 V by nanometres
    shortfall = leg_lengths(platform, POSE[:3], rotation) - measured
    assert np.all(shortfall > 1e-9) and np.all(shortfall < 0.12 * platform.stroke_per_volt * platform.max_voltage)


def test_the_first_voltage_belongs_to_the_command_in_force(platform) -> None:
    rotation = Rotation.from_euler("xyz", POSE[3:]).as_matrix()
    solution = solve_inverse(platform, POSE[:3], rotation)
    with harness() as rig:
        sim = SimRig(rig, plant__hysteresis__fraction=0.12)
        sim.advance(0.5)
        ideal = np.array(sim.settle(solution.commanded_lengths, 100.0).position)  # no voltage yet: as asked
        np.testing.assert_allclose(ideal, leg_lengths(platform, POSE[:3], rotation), atol=1e-13)
        sim.voltages.publish(leg_array_message(solution.voltages))
        assert rig.spin_until(lambda: _feedback_at(sim, 0.5) is not None)  # re-settled with it, stamped now
        assert np.all(np.array(_feedback_at(sim, 0.5).position) < ideal - 1e-9)
        assert sim.node.balance == 0


def test_without_hysteresis_the_voltage_changes_nothing(platform) -> None:
    rotation = Rotation.from_euler("xyz", POSE[3:]).as_matrix()
    solution = solve_inverse(platform, POSE[:3], rotation)
    with harness() as rig:
        sim = SimRig(rig)
        sim.advance(0.5)
        sim.voltages.publish(leg_array_message(solution.voltages * 0.5))  # not the command's: no matter
        assert rig.spin_until(lambda: sim.node.voltages == 1)
        feedback = sim.settle(solution.commanded_lengths, 100.0)
        np.testing.assert_allclose(feedback.position, leg_lengths(platform, POSE[:3], rotation), atol=1e-13)
        # a voltage after its command (ik_node's order) tells the command's coarse share: the intended pose
        sim.settle(solution.commanded_lengths, 101.0)
        sim.voltages.publish(leg_array_message(solution.voltages))
        assert rig.spin_until(lambda: sim.node.voltages == 2)
        values = sim.node.node_status()[2]
        assert values[status_keys.POSITION_ERROR] < 1e-3
        np.testing.assert_array_equal(sim.node.plant.command_voltages, solution.voltages)


def test_stream_samples_carry_their_sampling_time_and_arrive_after_the_latency(platform) -> None:
    latency, step = 0.0045, 1e-3
    command = solve_inverse(platform, POSE[:3], Rotation.from_euler("xyz", POSE[3:]).as_matrix()).commanded_lengths
    with harness() as rig:
        # a keep-alive on every tick: advance() waits for the load_wrench of each instant
        sim = SimRig(rig, feedback_stream=True, feedback_rate=200.0, publish_rate=1000.0, hold_rate=1000.0,
                     plant__feedback_latency=latency, plant__step_rate=1.0 / step)
        sim.advance(0.5)
        sim.commands.publish(joint_state_message(stamp(100.0), command))
        assert rig.spin_until(lambda: sim.node.commands == 1)
        for tick in range(1, 41):
            sim.advance(0.5 + tick * step)
        stamps = [stamp_seconds(f.header.stamp) for f in sim.feedback]
    assert 100.0 not in stamps and min(stamps) >= 0.5  # a sample carries its sampling time, not the command's
    assert len(sim.delivered) >= 6
    for sampled, published in sim.delivered:
        assert latency - 1e-9 <= published - sampled < latency + step + 1e-9, (sampled, published)
    sampled_times = np.array([sampled for sampled, _ in sim.delivered[1:]])
    np.testing.assert_allclose(np.diff(sampled_times), 1.0 / 200.0, atol=1.5e-3)  # the stream's rate


def test_a_lagging_leg_shows_63_percent_of_a_step_after_one_time_constant(platform) -> None:
    tau = 0.01
    rotation = Rotation.from_euler("xyz", POSE[3:]).as_matrix()
    before = solve_inverse(platform, POSE[:3], rotation).commanded_lengths
    after = solve_inverse(platform, POSE[:3] + [0.0, 0.0, 1e-6], rotation).commanded_lengths
    with harness() as rig:
        sim = SimRig(rig, feedback_stream=True, feedback_rate=1000.0, hold_rate=1000.0, plant__actuator_time_constant=tau)
        sim.advance(0.4)
        sim.commands.publish(joint_state_message(stamp(10.0), before))
        assert rig.spin_until(lambda: sim.node.commands == 1)
        sim.advance(0.5)
        sim.commands.publish(joint_state_message(stamp(11.0), after))
        assert rig.spin_until(lambda: sim.node.commands == 2)
        sim.advance(0.5 + tau)
        assert rig.spin_until(lambda: _feedback_at(sim, 0.5 + tau) is not None)
        start = np.array(_feedback_at(sim, 0.5).position)
        later = np.array(_feedback_at(sim, 0.5 + tau).position)
    full = leg_lengths(platform, POSE[:3] + [0.0, 0.0, 1e-6], rotation) - leg_lengths(platform, POSE[:3], rotation)
    np.testing.assert_allclose(start, leg_lengths(platform, POSE[:3], rotation), atol=1e-13)  # not moved yet
    np.testing.assert_allclose((later - start) / full, 1.0 - np.exp(-1.0), rtol=1e-4)


def test_diagnostics_report_the_reached_pose_its_error_and_every_mismatch(platform) -> None:
    rotation = Rotation.from_euler("xyz", POSE[3:]).as_matrix()
    solution = solve_inverse(platform, POSE[:3], rotation)
    with harness() as rig:
        exact = SimRig(rig)
        assert exact.node.node_status()[2]["plant"] == "the model (no mismatch)"
        exact.advance(0.5)
        exact.settle(solution.commanded_lengths, 100.0)
        values = exact.node.node_status()[2]
        assert float(values[status_keys.POSITION_ERROR]) < 1e-3
    with harness() as rig:
        sim = SimRig(rig, plant__stiffness_scale=[0.92, 1.05, 0.95, 1.08, 0.94, 1.03], plant__mass_offset=10.0,
                     plant__com_offset=[0.004, 0.003, 0.0], noise_std=5e-10)
        sim.advance(0.5)
        sim.settle(solution.commanded_lengths, 100.0)
        values = sim.node.node_status()[2]
    active = ("stiffness_scale", "mass_offset_kg", "com_offset_m", "noise_std_m")
    assert {status_keys.mismatch(name) for name in active} <= set(values)
    reached = np.array([float(v) for v in values[status_keys.REACHED_POSE].split()])
    intended = np.array([float(v) for v in values[status_keys.INTENDED_POSE].split()])
    np.testing.assert_allclose(intended, POSE, atol=1e-12)  # printed to 12 digits: pm
    assert values[status_keys.POSITION_ERROR] == pytest.approx(np.linalg.norm(reached[:3] - POSE[:3]) * 1e9,
                                                                           rel=1e-3)
    assert 1.0 < values[status_keys.POSITION_ERROR] < 100.0


def test_invalid_plant_parameters_are_refused_with_a_reason() -> None:
    with harness() as rig:
        node = rig.add(LoadSimulator(context=rig.context))
        config = node.config
        for name, value, reason in [
            ("plant.actuator_time_constant", 1e-3, "feedback_stream"),
            ("plant.feedback_latency", 1e-3, "feedback_stream"),
            ("plant.stiffness_scale", [1.0] * 5, "plant.stiffness_scale"),
            ("plant.stiffness_scale", [1.0, 1.0, 1.0, -1.0, 1.0, 1.0], "plant.stiffness_scale"),
            ("plant.mass_offset", -60.0, "negative true payload"),
            ("plant.hysteresis.fraction", 0.4, "plant.hysteresis.fraction"),
            ("hold_rate", 2000.0, "must not exceed publish_rate"),
        ]:
            [result] = node.set_parameters([Parameter(name, value=value)])
            assert not result.successful and reason in result.reason, (name, result.reason)
        assert node.config is config
        too_fast = node.set_parameters_atomically([Parameter("feedback_stream", value=True), Parameter(
            "plant.feedback_latency", value=1e-3), Parameter("feedback_rate", value=2000.0)])
        assert not too_fast.successful and "must not exceed plant.step_rate" in too_fast.reason
        together = node.set_parameters_atomically([
            Parameter("feedback_stream", value=True), Parameter("plant.actuator_time_constant", value=1e-3)])
        assert together.successful and node.config.mismatch.actuator_time_constant == 1e-3
        assert node.sensor_timer is not None and node.sensor_timer.timer_period_ns == 10_000_000  # the stream's


def test_the_shipped_realistic_plant_loads_with_every_mismatch_on() -> None:
    values = {**load_parameters_file(default_config_path(), "/**/load_simulator"),
              **load_parameters_file(REALISTIC, "/**/load_simulator")}
    plant_values = {name: value for name, value in values.items() if name.startswith(("plant.", "feedback", "noise"))}
    with harness() as rig:
        node = rig.add(LoadSimulator(context=rig.context, parameter_overrides=overrides(
            **{name.replace(".", "__"): value for name, value in plant_values.items()})))
        mismatch = node.config.mismatch
        assert len(mismatch.active()) == 8 and node.config.stream
        assert node.sensor_timer is not None and node.sensor_timer.timer_period_ns == 1_000_000  # the step's
    assert all(0.9 <= scale <= 1.1 for scale in mismatch.stiffness_scale)
    assert mismatch.mass_offset == 10.0 and np.linalg.norm(mismatch.com_offset) == pytest.approx(0.005)
    assert mismatch.hysteresis.fraction == 0.12 and mismatch.actuator_time_constant == 1e-3
    assert (mismatch.noise_std, mismatch.sensor_resolution, mismatch.feedback_latency) == (5e-10, 1e-10, 1e-3)
