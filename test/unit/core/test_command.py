"""The judge of commands, against statics and Hooke's law computed here with plain numpy."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fsp_ros.core.command import Command, CommandPolicy, Refusal, judge
from fsp_ros.core.errors import ConfigError
from fsp_ros.core.kinematics import axial_forces, solve_inverse
from fsp_ros.core.platform import Platform

POSE = np.array([0.004, -0.003, 0.272, 0.01, -0.02, 0.03])


def independent(platform: Platform, pose: np.ndarray, force: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Geometric lengths and axial forces of one pose under gravity plus ``force`` at the origin."""
    rotation = Rotation.from_euler("xyz", pose[3:]).as_matrix()
    arms = platform.platform_hinges @ rotation.T
    legs = pose[:3] + arms - platform.base_hinges
    lengths = np.linalg.norm(legs, axis=1)
    units = legs / lengths[:, None]
    jacobian = np.hstack([units, np.cross(arms, units)])
    weight = np.array([0.0, 0.0, -platform.mass * platform.gravity])
    wrench = np.r_[weight + force, np.cross(rotation @ platform.com, weight)]
    return lengths, np.linalg.solve(jacobian.T, -wrench)


def verdict(platform: Platform, pose: np.ndarray, force: np.ndarray, policy: CommandPolicy, correction=None):
    rotation = Rotation.from_euler("xyz", pose[3:]).as_matrix()
    solution = solve_inverse(platform, pose[None, :3], rotation[None], np.r_[force, 0.0, 0.0, 0.0])
    (result,) = judge(platform, solution, policy, correction)
    return result


def test_a_command_is_length_plus_compression_and_its_voltage(platform: Platform) -> None:
    force = np.array([3.0, -2.0, -150.0])
    lengths, forces = independent(platform, POSE, force)
    result = verdict(platform, POSE, force, CommandPolicy())
    assert isinstance(result, Command) and result.clamped == ""
    stiffness = platform.elastic_modulus * platform.area / platform.thickness
    np.testing.assert_allclose(result.forces, forces, rtol=1e-10)
    np.testing.assert_allclose(result.lengths, lengths + forces / stiffness, rtol=0, atol=1e-15)
    np.testing.assert_allclose(result.voltages, forces / stiffness / (platform.layers * platform.d33), rtol=1e-10)


def test_a_correction_adds_to_the_pzt_share_and_can_saturate_it(platform: Platform) -> None:
    correction = np.array([1e-8, -2e-8, 0.0, 3e-8, 0.0, -1e-8])
    plain = verdict(platform, POSE, np.zeros(3), CommandPolicy())
    corrected = verdict(platform, POSE, np.zeros(3), CommandPolicy(), correction)
    assert isinstance(plain, Command) and isinstance(corrected, Command)
    np.testing.assert_allclose(corrected.lengths - plain.lengths, correction, rtol=0, atol=1e-16)
    extra_voltage = corrected.voltages - plain.voltages
    np.testing.assert_allclose(extra_voltage * platform.d33 * platform.layers, correction, atol=1e-20)
    too_much = np.zeros(6)
    too_much[2] = platform.max_voltage * platform.stroke_per_volt  # on top of δ: beyond V_max
    refused = verdict(platform, POSE, np.zeros(3), CommandPolicy(), too_much)
    assert isinstance(refused, Refusal) and refused.category == "saturation" and refused.leg == 2


def test_clamp_sends_the_highest_voltage_and_the_length_that_follows(platform: Platform) -> None:
    force = np.array([0.0, 0.0, -2000.0])
    lengths, forces = independent(platform, POSE, force)
    refused = verdict(platform, POSE, force, CommandPolicy())
    assert isinstance(refused, Refusal) and refused.category == "saturation" and "169.65 N" in refused.reason
    clamped = verdict(platform, POSE, force, CommandPolicy(saturation_policy="clamp"))
    assert isinstance(clamped, Command) and clamped.clamped == refused.reason.removeprefix("saturated: ")
    expected_voltage = np.clip(forces / platform.stiffness / platform.stroke_per_volt, 0.0, platform.max_voltage)
    np.testing.assert_allclose(clamped.voltages, expected_voltage, rtol=1e-10)
    np.testing.assert_allclose(clamped.lengths, lengths + expected_voltage * platform.stroke_per_volt, atol=1e-15)


def test_uncompensated_commands_are_geometric_and_undriven(platform: Platform) -> None:
    lengths, _ = independent(platform, POSE, np.zeros(3))
    result = verdict(platform, POSE, np.zeros(3), CommandPolicy(compensate=False), np.full(6, 1e-8))
    assert isinstance(result, Command)
    np.testing.assert_allclose(result.lengths, lengths, rtol=0, atol=1e-15)
    assert np.all(result.voltages == 0.0) and np.all(result.compression == 0.0)


def test_the_singularity_rule_uses_the_condition_number(platform: Platform) -> None:
    near_singular = np.array([0.0, 0.0, 0.300, 0.0, 0.0, 1.5664])
    rotation = Rotation.from_euler("xyz", near_singular[3:]).as_matrix()
    solution = solve_inverse(platform, near_singular[None, :3], rotation[None])
    kappa = np.linalg.cond(solution.jacobian[0])
    assert 1e3 < kappa < 1e5
    (strict,) = judge(platform, solution, CommandPolicy())
    assert isinstance(strict, Refusal) and strict.category == "singular" and f"{kappa:.4g}" in strict.reason
    (lenient,) = judge(platform, solution, CommandPolicy(max_condition=10 * kappa))
    assert not (isinstance(lenient, Refusal) and lenient.category == "singular")  # it saturates instead


def test_outside_the_stroke_names_the_leg_and_an_absurd_load_is_blamed_on_the_load(platform: Platform) -> None:
    high = verdict(platform, np.array([0.0, 0.0, 0.5, 0.0, 0.0, 0.0]), np.zeros(3), CommandPolicy())
    assert isinstance(high, Refusal) and high.category == "stroke" and high.leg is not None
    absurd = verdict(platform, platform.home_pose, np.array([0.0, 0.0, -1e308]), CommandPolicy())
    assert isinstance(absurd, Refusal) and absurd.category == "load" and len(absurd.reason) < 200
    overflow = verdict(platform, platform.home_pose, np.array([1.7e308, 1.7e308, -1.7e308]), CommandPolicy())
    assert isinstance(overflow, Refusal) and overflow.category == "load"


def test_an_exactly_singular_pose_does_not_spoil_its_batch() -> None:
    jacobians = np.stack([np.eye(6), np.zeros((6, 6)), 2.0 * np.eye(6)])
    forces = axial_forces(jacobians, np.ones(6))
    np.testing.assert_allclose(forces[0], -np.ones(6))
    assert np.all(np.isnan(forces[1]))
    np.testing.assert_allclose(forces[2], -0.5 * np.ones(6))


def test_an_unknown_policy_is_refused() -> None:
    with pytest.raises(ConfigError, match="saturation_policy"):
        CommandPolicy(saturation_policy="sometimes")
