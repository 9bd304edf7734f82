"""The plant when it is not the model: stiffness, payload, hysteresis, lag, sensor, latency.

Each effect is checked against a closed form or an equilibrium computed here independently
(``Jᵀ f = -w`` by lstsq with the true payload, compression ``f_i / (s_i k)``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fsp_ros.core.errors import ConfigError
from fsp_ros.core.hysteresis import HysteresisShape
from fsp_ros.core.kinematics import leg_lengths, solve_inverse
from fsp_ros.core.loads import LoadProfile
from fsp_ros.core.plant import DelayLine, Plant, PlantMismatch, pose_error, reach
from fsp_ros.core.platform import Platform
from fsp_ros.core.rotations import rpy_to_matrix

POSE = np.array([0.012, -0.008, 0.281, 0.03, -0.05, 0.07])
SCALE = (0.93, 1.06, 0.95, 1.08, 0.97, 1.04)


def _lengths(platform: Platform, pose: np.ndarray) -> np.ndarray:
    return leg_lengths(platform, pose[:3], rpy_to_matrix(pose[3:]))


def _equilibrium_lengths(platform: Platform, pose: np.ndarray, mass: float, com: np.ndarray,
                         stiffness: np.ndarray, disturbance: np.ndarray) -> np.ndarray:
    """ℓ(x) + f/k_i at ``pose``, with f from Jᵀf = -(gravity of mass at com + disturbance) by lstsq."""
    rotation = rpy_to_matrix(pose[3:])
    arms = platform.platform_hinges @ rotation.T
    vectors = pose[:3] + arms - platform.base_hinges
    lengths = np.linalg.norm(vectors, axis=1)
    units = vectors / lengths[:, None]
    jacobian = np.hstack([units, np.cross(arms, units)])
    weight = np.array([0.0, 0.0, -mass * platform.gravity])
    gravity = np.concatenate([weight, np.cross(rotation @ com, weight)])
    forces = np.linalg.lstsq(jacobian.T, -(gravity + disturbance), rcond=None)[0]
    return lengths + forces / stiffness


def test_the_default_plant_is_the_model_exactly(platform) -> None:
    disturbance = LoadProfile(kind="step").wrench(2.0)
    solution = solve_inverse(platform, POSE[:3], rpy_to_matrix(POSE[3:]), disturbance)
    for voltages in (None, solution.voltages):
        plant = Plant(platform, PlantMismatch())
        plant.command(solution.commanded_lengths, voltages, 0.0)
        state = plant.settle(disturbance)
        expected = reach(platform, solution.commanded_lengths, disturbance, initial=POSE)
        np.testing.assert_array_equal(plant.free_lengths(), solution.commanded_lengths)
        np.testing.assert_allclose(state.lengths, expected.lengths, rtol=0, atol=1e-15)
        np.testing.assert_allclose(state.poses, [POSE], rtol=0, atol=1e-12)


def test_stiffness_and_payload_offsets_change_the_reached_lengths_as_the_statics_say(platform) -> None:
    mismatch = PlantMismatch(stiffness_scale=SCALE, mass_offset=10.0, com_offset=(0.005, -0.002, 0.003))
    disturbance = LoadProfile(kind="sine").wrench(0.3)
    command = solve_inverse(platform, POSE[:3], rpy_to_matrix(POSE[3:]), disturbance).commanded_lengths
    plant = Plant(platform, mismatch)
    plant.command(command, None, 0.0)
    state = plant.settle(disturbance)
    assert state.converged[0]
    true_com = platform.com + np.array(mismatch.com_offset)
    true_stiffness = platform.stiffness * np.array(SCALE)
    balanced = _equilibrium_lengths(platform, state.poses[0], platform.mass + 10.0, true_com, true_stiffness, disturbance)
    np.testing.assert_allclose(balanced, command, rtol=0, atol=1e-13)
    # the model's compensation is now wrong by tens of nanometres at most, and not by nothing
    error = state.lengths[0] - _lengths(platform, POSE)
    assert 1e-9 < np.max(np.abs(error)) < 50e-9


def test_added_mass_at_home_sags_by_its_compression_over_cos_alpha(platform) -> None:
    """At home every leg carries Δm g / (6 cos α) more: the platform drops a further δ / cos α."""
    home = np.array([0.0, 0.0, platform.home_height, 0.0, 0.0, 0.0])
    command = solve_inverse(platform, home[:3], np.eye(3)).commanded_lengths
    plant = Plant(platform, PlantMismatch(mass_offset=10.0))
    plant.command(command, None, 0.0)
    drop = home[2] - plant.settle(np.zeros(6)).poses[0, 2]
    cos_alpha = platform.home_height / _lengths(platform, home)[0]
    extra = 10.0 * platform.gravity / (6.0 * cos_alpha) / platform.stiffness
    assert drop == pytest.approx(extra / cos_alpha, rel=1e-4)


def test_a_stiffer_leg_compresses_less_by_its_scale(platform) -> None:
    """Uniform scale s at home: every compression is f / (s k), so the sag is the model's over s."""
    home = np.array([0.0, 0.0, platform.home_height, 0.0, 0.0, 0.0])
    command = _lengths(platform, home)
    sags = {}
    for scale in (1.0, 1.25):
        plant = Plant(platform, PlantMismatch(stiffness_scale=(scale,) * 6))
        plant.command(command, None, 0.0)
        sags[scale] = home[2] - plant.settle(np.zeros(6)).poses[0, 2]
    assert sags[1.25] == pytest.approx(sags[1.0] / 1.25, rel=1e-6)


def test_hysteresis_replaces_the_asked_extension_by_the_stack_s(platform) -> None:
    """First command from rest: e = n d33 ((1 - N w) V + w Σ max(0, V - r_j)), the rising branch."""
    shape = HysteresisShape(0.12, 10, 0.25)
    solution = solve_inverse(platform, POSE[:3], rpy_to_matrix(POSE[3:]))
    voltages = solution.voltages
    plant = Plant(platform, PlantMismatch(hysteresis=shape))
    plant.command(solution.commanded_lengths, voltages, 0.0)
    thresholds = np.arange(1, 11) * 0.25 * platform.max_voltage / 10
    weight = 0.12 / (0.25 * 11)
    plays = np.maximum(0.0, voltages[:, None] - thresholds).sum(axis=1)
    extension = platform.stroke_per_volt * ((1 - 10 * weight) * voltages + weight * plays)
    expected = solution.commanded_lengths - platform.stroke_per_volt * voltages + extension
    np.testing.assert_allclose(plant.free_lengths(), expected, rtol=0, atol=1e-16)
    assert np.all(extension < platform.stroke_per_volt * voltages)  # the rising branch lags the model
    # without a voltage the stack is assumed to deliver what was asked
    blind = Plant(platform, PlantMismatch(hysteresis=shape))
    blind.command(solution.commanded_lengths, None, 0.0)
    np.testing.assert_array_equal(blind.free_lengths(), solution.commanded_lengths)


@pytest.mark.parametrize("with_voltage", [False, True])
def test_first_order_lag_reaches_63_percent_at_one_time_constant(platform, with_voltage: bool) -> None:
    tau = 1e-3
    before = solve_inverse(platform, POSE[:3], rpy_to_matrix(POSE[3:]))
    after = solve_inverse(platform, POSE[:3] + [2e-6, 0.0, -1e-6], rpy_to_matrix(POSE[3:]))
    plant = Plant(platform, PlantMismatch(actuator_time_constant=tau))
    plant.command(before.commanded_lengths, before.voltages if with_voltage else None, 0.0)
    np.testing.assert_array_equal(plant.free_lengths(), before.commanded_lengths)  # the legs start at the first command
    plant.command(after.commanded_lengths, after.voltages if with_voltage else None, 0.01)
    step = after.commanded_lengths - before.commanded_lengths
    for elapsed in (0.0, 0.5 * tau, tau, 3.0 * tau):
        plant.advance(0.01 + elapsed)
        moved = plant.free_lengths() - before.commanded_lengths
        np.testing.assert_allclose(moved, (1.0 - math.exp(-elapsed / tau)) * step, rtol=1e-9, atol=1e-18)
    plant.advance(0.01 + tau)  # an earlier instant changes nothing
    np.testing.assert_allclose(plant.free_lengths() - before.commanded_lengths, (1 - math.exp(-3)) * step, rtol=1e-9)


def test_after_its_clock_restarts_earlier_the_lag_goes_on_from_where_the_legs_are(platform) -> None:
    """The node clock jumped back from 10.0005 s to 2 s: the legs neither freeze until 10.0005 s
    comes again nor jump; they follow on with the same time constant."""
    tau = 1e-3
    before = solve_inverse(platform, POSE[:3], rpy_to_matrix(POSE[3:]))
    after = solve_inverse(platform, POSE[:3] + [0.0, 1e-6, 0.0], rpy_to_matrix(POSE[3:]))
    plant = Plant(platform, PlantMismatch(actuator_time_constant=tau))
    plant.command(before.commanded_lengths, None, 9.0)
    plant.command(after.commanded_lengths, None, 10.0)
    plant.advance(10.0 + 0.5 * tau)
    step = after.commanded_lengths - before.commanded_lengths
    plant.restart_clock(2.0)
    np.testing.assert_allclose(plant.free_lengths() - before.commanded_lengths, (1 - math.exp(-0.5)) * step, rtol=1e-9)
    plant.advance(2.0 + tau)  # 1.5 tau since the command in all
    np.testing.assert_allclose(plant.free_lengths() - before.commanded_lengths, (1 - math.exp(-1.5)) * step, rtol=1e-9)


def test_a_cleared_delay_line_releases_nothing() -> None:
    delay: DelayLine[int] = DelayLine(1e-3)
    delay.push(5.0, 1)
    delay.clear()
    assert delay.due(100.0) == []


def test_the_lag_is_exact_whatever_the_step(platform) -> None:
    """One advance over 2τ or two hundred small ones: the same legs, hysteresis included."""
    mismatch = PlantMismatch(actuator_time_constant=1e-3, hysteresis=HysteresisShape(0.12))
    start = solve_inverse(platform, POSE[:3], rpy_to_matrix(POSE[3:]))
    goal = solve_inverse(platform, POSE[:3] + [0.0, 0.0, 1e-6], rpy_to_matrix(POSE[3:]), [0, 0, -150.0, 0, 0, 0])
    plants = [Plant(platform, mismatch), Plant(platform, mismatch)]
    for plant in plants:
        plant.command(start.commanded_lengths, start.voltages, 0.0)
        plant.command(goal.commanded_lengths, goal.voltages, 1.0)
    plants[0].advance(1.002)
    for instant in np.linspace(1.0, 1.002, 201)[1:]:
        plants[1].advance(float(instant))
    # to the round-off of a 0.3 m length; the hysteresis saw the same voltages
    np.testing.assert_allclose(plants[0].free_lengths(), plants[1].free_lengths(), rtol=0, atol=1e-15)
    np.testing.assert_allclose(plants[0].drive_voltages(), plants[1].drive_voltages(), rtol=1e-13)


def test_sensor_quantises_to_its_resolution_after_the_noise(platform) -> None:
    plant = Plant(platform, PlantMismatch(sensor_resolution=1e-10))
    plant.command(_lengths(platform, POSE) + 3.3e-11, None, 0.0)
    state = plant.settle(np.zeros(6))
    measured = plant.measure(state, np.random.default_rng(0))
    steps = measured / 1e-10
    np.testing.assert_allclose(steps, np.round(steps), rtol=0, atol=1e-5)
    assert np.all(np.abs(measured - state.lengths[0]) <= 0.5e-10 + 1e-16)
    noisy = Plant(platform, PlantMismatch(sensor_resolution=1e-10, noise_std=5e-10))
    readings = [noisy.measure(state, np.random.default_rng(seed)) for seed in (4, 4, 5)]
    np.testing.assert_array_equal(readings[0], readings[1])
    assert not np.array_equal(readings[0], readings[2])
    spread = np.concatenate([noisy.measure(state, np.random.default_rng(seed)) - state.lengths[0] for seed in range(300)])
    # uniform rounding adds q²/12 to the variance
    assert np.std(spread) == pytest.approx(math.sqrt(5e-10**2 + 1e-10**2 / 12), rel=0.06)


@pytest.mark.parametrize(("latency", "step_rate", "sample_rate"), [(1e-3, 1000.0, 1000.0), (2.5e-3, 4000.0, 300.0)])
def test_latency_delays_each_sample_by_the_configured_time_within_one_step(
    latency: float, step_rate: float, sample_rate: float
) -> None:
    delay: DelayLine[int] = DelayLine(latency)
    step = 1.0 / step_rate
    samples = {index: 0.0123 + index / sample_rate for index in range(40)}
    released: dict[int, float] = {}
    for tick in range(int(0.2 * step_rate)):
        now = tick * step
        for index, sampled_at in samples.items():
            if sampled_at <= now and sampled_at > now - step:
                delay.push(sampled_at, index)
        for sampled_at, index in delay.due(now):
            assert sampled_at == samples[index]
            released[index] = now
    assert sorted(released) == list(samples)
    for index, sampled_at in samples.items():
        waited = released[index] - sampled_at
        assert latency - 1e-12 <= waited < latency + step + 1e-12


def test_intended_pose_is_the_setpoint_and_the_error_shows_the_mismatch(platform) -> None:
    solution = solve_inverse(platform, POSE[:3], rpy_to_matrix(POSE[3:]))
    plant = Plant(platform, PlantMismatch(stiffness_scale=SCALE, mass_offset=10.0))
    for voltages in (solution.voltages, None):
        plant.command(solution.commanded_lengths, voltages, 0.0)
        np.testing.assert_allclose(plant.intended_pose(np.zeros(6)), POSE, rtol=0, atol=1e-12)
    reached = plant.settle(np.zeros(6)).poses[0]
    position, angle = pose_error(reached, POSE)
    assert position == pytest.approx(np.linalg.norm(reached[:3] - POSE[:3]))
    assert 1e-9 < position < 100e-9 and 0.0 < angle < 1e-6
    relative = Rotation.from_euler("xyz", POSE[3:]).inv() * Rotation.from_euler("xyz", reached[3:])
    assert angle == pytest.approx(relative.magnitude(), rel=1e-6)


@pytest.mark.parametrize(
    ("changes", "name"),
    [
        ({"stiffness_scale": (1.0,) * 5}, "plant.stiffness_scale"),
        ({"stiffness_scale": (1.0, 1.0, 1.0, 1.0, 1.0, 0.0)}, "plant.stiffness_scale"),
        ({"stiffness_scale": (1.0, 1.0, math.nan, 1.0, 1.0, 1.0)}, "plant.stiffness_scale"),
        ({"com_offset": (0.0, math.inf, 0.0)}, "plant.com_offset"),
        ({"mass_offset": math.nan}, "plant.mass_offset"),
        ({"actuator_time_constant": -1e-3}, "plant.actuator_time_constant"),
        ({"feedback_latency": math.inf}, "plant.feedback_latency"),
        ({"sensor_resolution": -1.0}, "plant.sensor_resolution"),
        ({"noise_std": -1.0}, "noise_std"),
    ],
)
def test_invalid_mismatches_are_refused_with_the_parameter_name(changes: dict, name: str) -> None:
    with pytest.raises(ConfigError, match=name.replace(".", r"\.")):
        PlantMismatch(**changes)


def test_active_lists_every_mismatch_and_nothing_by_default() -> None:
    assert PlantMismatch().active() == {}
    assert not PlantMismatch().dynamic
    every = PlantMismatch(SCALE, 10.0, (0.005, 0.0, 0.0), HysteresisShape(0.12), 1e-3, 1e-3, 5e-10, 1e-10)
    assert len(every.active()) == 8 and every.dynamic


def test_under_a_noisy_sensor_the_equilibrium_is_solved_to_a_thousandth_of_the_noise(platform) -> None:
    command = solve_inverse(platform, POSE[:3], rpy_to_matrix(POSE[3:])).commanded_lengths
    exact = Plant(platform, PlantMismatch())
    blurred = Plant(platform, PlantMismatch(noise_std=5e-10, sensor_resolution=1e-10))
    for plant in (exact, blurred):
        plant.command(command, None, 0.0)
        plant.settle(np.zeros(6))
        plant.command(command + 3e-8, None, 0.001)  # a step that the linear prediction almost solves
    coarse, fine = blurred.settle(np.zeros(6)), exact.settle(np.zeros(6))
    assert coarse.residual[0] <= 5e-13 and fine.residual[0] <= 4e-16
    np.testing.assert_allclose(coarse.lengths, fine.lengths, rtol=0, atol=1e-12)
