"""The closed-loop hold (controller against the mismatched plant), checked against the statics computed
here independently: leg vectors by hand, ``Jᵀ f = -w`` by lstsq, the reached pose by a finite-difference
Newton step on the leg lengths."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fsp_ros.core.controller_settings import ControllerSettings
from fsp_ros.core.motion import MotionLimits
from fsp_ros.core.plant import PlantMismatch
from fsp_ros.core.platform import default_config_path, load_parameters_file, node_parameters
from fsp_ros.core.simulation import (
    HoldScenario,
    compare_corrections,
    plant_comparison,
    pose_errors,
    settling_time,
    simulate_hold,
)

#: A fast move to the target keeps the runs short; the hold after it is what is judged.
FAST = MotionLimits(max_linear_velocity=0.05, max_linear_acceleration=2.0, max_angular_velocity=0.5,
                    max_angular_acceleration=20.0)
SCALE = (0.85, 1.12, 0.9, 1.15, 0.88, 1.06)  # true stack stiffness over the model's, per leg
NOISE = 0.5e-9  # m


@pytest.fixture(scope="module")
def settings():
    return ControllerSettings.from_parameters(node_parameters(default_config_path(), "/**/ik_node"), limits=FAST)


def _target(platform, scenario: HoldScenario) -> tuple[np.ndarray, np.ndarray]:
    """The platform origin's target position and rotation (the shipped pivot is the origin)."""
    offset = np.asarray(scenario.target_offset)
    rotation = Rotation.from_euler("xyz", offset[3:]).as_matrix()
    return platform.home_position + offset[:3], rotation


def _legs(platform, position: np.ndarray, rotation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Geometric lengths (6,) and the statics Jacobian (6, 6) rows [u_iᵀ, ((R b_i) × u_i)ᵀ]."""
    arms = platform.platform_hinges @ rotation.T
    vectors = position + arms - platform.base_hinges
    lengths = np.linalg.norm(vectors, axis=1)
    units = vectors / lengths[:, None]
    return lengths, np.hstack([units, np.cross(arms, units)])


def _forces(platform, position: np.ndarray, rotation: np.ndarray, extra_mass: float = 0.0) -> np.ndarray:
    """Axial forces from Jᵀ f = -w_gravity of the configured payload (plus ``extra_mass`` kg) at its centre of mass."""
    _, jacobian = _legs(platform, position, rotation)
    weight = np.array([0.0, 0.0, -(platform.mass + extra_mass) * platform.gravity])
    wrench = np.concatenate([weight, np.cross(rotation @ platform.com, weight)])
    return np.linalg.lstsq(jacobian.T, -wrench, rcond=None)[0]


def _pose_for_lengths(platform, position: np.ndarray, rotation: np.ndarray, lengths: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The pose change [Δp, rotation vector] (6,) about (position, rotation) whose legs have ``lengths``:
    one Newton step with a central-difference Jacobian (the change is nanometres: second order is 1e-17 m)."""
    def legs_at(change: np.ndarray) -> np.ndarray:
        turned = Rotation.from_rotvec(change[3:]).as_matrix() @ rotation
        return _legs(platform, position + change[:3], turned)[0]

    step = 1e-6
    jacobian = np.column_stack([(legs_at(step * e) - legs_at(-step * e)) / (2 * step) for e in np.eye(6)])
    change = np.linalg.solve(jacobian, lengths - legs_at(np.zeros(6)))
    return change, position + change[:3], Rotation.from_rotvec(change[3:]).as_matrix() @ rotation


def test_an_exact_plant_is_held_to_round_off_in_both_modes(platform, settings) -> None:
    # every change of the command acts (no deadband): nothing but round-off is left for the correction
    results = compare_corrections(platform, PlantMismatch(), replace(settings, command_deadband=0.0), HoldScenario())
    for result in results.values():
        assert result.failed_samples == 0 and result.refused_ticks == 0 and result.unmatched_feedback == 0
        assert result.position_max < 1e-14  # a float64 length of 0.3 m rounds at 6e-17 m
        assert result.orientation_max < 1e-13
        assert np.max(np.abs(result.correction)) < 1e-14


def test_model_only_under_a_stiffness_mismatch_misses_as_the_statics_say(platform, settings) -> None:
    scenario = HoldScenario()
    model_only = replace(settings, correction_mode="off")
    result = simulate_hold(platform, PlantMismatch(stiffness_scale=SCALE), model_only, scenario)
    position, rotation = _target(platform, scenario)
    target_lengths, _ = _legs(platform, position, rotation)
    forces = _forces(platform, position, rotation)
    commanded = target_lengths + forces / platform.stiffness
    np.testing.assert_allclose(result.commanded_lengths, commanded, rtol=0, atol=1e-15)
    # the model commands ℓ + f / k; the true stacks give f / (s_i k) back: the legs end f/k (1 - 1/s_i) long,
    # with f taken again where they end (the forces turn by 1e-7 with the platform: 4e-15 m of 40 nm)
    stiffness = platform.stiffness * np.asarray(SCALE)
    expected = commanded - forces / stiffness
    for _ in range(2):
        change, reached_position, reached_rotation = _pose_for_lengths(platform, position, rotation, expected)
        expected = commanded - _forces(platform, reached_position, reached_rotation) / stiffness
    assert np.max(np.abs(expected - target_lengths)) > 3e-9  # a miss the test can see
    np.testing.assert_allclose(result.reached_lengths, expected, rtol=0, atol=5e-16)
    assert result.position_rms == pytest.approx(np.linalg.norm(change[:3]), rel=1e-5)
    assert result.orientation_rms == pytest.approx(np.linalg.norm(change[3:]), rel=1e-5)
    # model-only: the same miss at every sample of the hold
    assert result.position_max == pytest.approx(result.position_rms, rel=1e-9)


def test_the_correction_brings_the_error_to_the_sensor_noise(platform, settings) -> None:
    extra_mass = 10.0  # kg the model does not know of
    mismatch = PlantMismatch(stiffness_scale=SCALE, mass_offset=extra_mass, noise_std=NOISE)
    results = compare_corrections(platform, mismatch, settings)
    off, integral = results["off"], results["integral"]
    assert off.position_rms > 5e-9  # the model alone misses by nanometres
    assert integral.position_rms < off.position_rms / 20.0
    # what is left is the noise the integrator passes on: of its order, not below it by far, not above
    assert 0.05 * NOISE < integral.position_rms < NOISE
    assert integral.position_max < 4 * NOISE
    # the correction has learnt what the model misses: f_true / (s_i k) - f_model / k per leg, to the noise
    position, rotation = _target(platform, HoldScenario())
    needed = (_forces(platform, position, rotation, extra_mass) / (platform.stiffness * np.asarray(SCALE))
              - _forces(platform, position, rotation) / platform.stiffness)
    assert np.max(np.abs(needed)) > 10e-9
    np.testing.assert_allclose(integral.correction, needed, rtol=0, atol=NOISE)


def test_under_ik_nodes_deadband_the_hold_settles_to_round_off_with_hold_rate_commands_only(platform, settings) -> None:
    """The plant gets only what the controller sends, and the correction learns from that alone: with a
    deadband far above round-off the payload error is still corrected to round-off, and then the only
    commands are the hold rate's re-sends (no cycle about the deadband)."""
    deadband = 1e-10
    held = replace(settings, command_deadband=deadband)
    for mismatch in (PlantMismatch(), PlantMismatch(mass_offset=10.0), PlantMismatch(stiffness_scale=SCALE)):
        short = simulate_hold(platform, mismatch, held, HoldScenario(duration=0.6, window=0.1))
        long = simulate_hold(platform, mismatch, held, HoldScenario(duration=0.9, window=0.3))
        assert long.position_max < 1e-14 and long.orientation_max < 1e-13
        # the same run 0.3 s longer: three more commands, those of the hold rate
        assert long.commands - short.commands == round(0.3 * held.hold_rate)
        np.testing.assert_allclose(long.correction, short.correction, rtol=0, atol=1e-16)  # round-off of 0.27 m: 5.6e-17 m
    # the payload error is far above the deadband: there was something to learn
    model_only = replace(held, correction_mode="off")
    uncorrected = simulate_hold(platform, PlantMismatch(mass_offset=10.0), model_only, HoldScenario())
    assert uncorrected.position_rms > 50 * deadband


def test_a_seed_repeats_the_run_and_another_changes_it(platform, settings) -> None:
    mismatch = PlantMismatch(stiffness_scale=SCALE, noise_std=NOISE)
    first = simulate_hold(platform, mismatch, settings, HoldScenario(seed=7, duration=0.25))
    again = simulate_hold(platform, mismatch, settings, HoldScenario(seed=7, duration=0.25))
    other = simulate_hold(platform, mismatch, settings, HoldScenario(seed=8, duration=0.25))
    np.testing.assert_array_equal(first.position_errors, again.position_errors)
    np.testing.assert_array_equal(first.correction, again.correction)
    assert not np.array_equal(first.position_errors, other.position_errors)


def test_the_samples_follow_the_sensor_rate(platform, settings) -> None:
    result = simulate_hold(platform, PlantMismatch(), settings, HoldScenario(duration=0.2, window=0.05, sensor_rate=250.0))
    np.testing.assert_allclose(np.diff(result.times), 1 / 250.0, rtol=1e-9)
    assert len(result.times) == 51  # t = 0 ... 0.2 s, the first sample after the first tick


def test_pose_errors_are_distances_and_rotation_angles(rng) -> None:
    target = np.array([0.01, -0.02, 0.27, 0.1, -0.2, 0.3])
    reached = target + rng.normal(0.0, 1e-3, (20, 6))
    reached[3] = np.nan
    positions, angles = pose_errors(reached, target)
    np.testing.assert_allclose(positions[[0, 5]], np.linalg.norm(reached[[0, 5], :3] - target[:3], axis=1), rtol=1e-14)
    keep = np.arange(20) != 3
    relative = Rotation.from_euler("xyz", target[3:]).inv() * Rotation.from_euler("xyz", reached[keep, 3:])
    np.testing.assert_allclose(angles[keep], relative.magnitude(), rtol=1e-9)
    assert np.isnan(positions[3]) and np.isnan(angles[3])


def test_settling_time_is_the_start_of_the_last_stretch_within_the_band() -> None:
    times = np.arange(6) * 0.1
    assert settling_time(times, np.array([5.0, 0.5, 2.0, 0.5, 0.2, 0.1]), 1.0) == pytest.approx(0.3)
    assert math.isnan(settling_time(times, np.array([0.1, 0.1, 0.1, 0.1, 0.1, 2.0]), 1.0))
    assert math.isnan(settling_time(times, np.array([0.1, 0.1, np.nan, 0.1, 0.1, np.nan]), 1.0))
    assert settling_time(times, np.full(6, 0.1), 1.0) == 0.0


def test_a_refused_target_is_an_error(platform, settings) -> None:
    with pytest.raises(ValueError, match="refused"):
        simulate_hold(platform, PlantMismatch(), settings, HoldScenario(target_offset=(0.0, 0.0, 0.2, 0.0, 0.0, 0.0)))


def test_the_demo_comparison_runs_the_shipped_realistic_plant(platform) -> None:
    config = default_config_path()
    plant = load_parameters_file(config, "/**/load_simulator")
    plant.update(load_parameters_file(config.parent / "realistic_plant.yaml", "/**/load_simulator"))
    runs = plant_comparison(platform, node_parameters(config, "/**/ik_node"), plant,
                            HoldScenario(duration=0.3, window=0.05), limits=FAST)
    assert set(runs) == {"exact", "model_only", "corrected"}
    np.testing.assert_allclose(np.diff(runs["corrected"].times), 1.0 / plant["feedback_rate"], rtol=1e-9)
    assert runs["exact"].position_max < 1e-14
    assert runs["model_only"].position_rms > 1e-9
    assert runs["corrected"].position_rms < runs["model_only"].position_rms / 10.0
