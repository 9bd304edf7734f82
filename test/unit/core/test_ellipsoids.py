"""Manipulability ellipsoids and the pose the loaded platform reaches with and without compensation."""

from __future__ import annotations

import re

import numpy as np
import pytest

from fsp_ros.core.ellipsoids import compare_compensation, translational_ellipsoid
from fsp_ros.core.errors import PoseError
from fsp_ros.core.kinematics import leg_lengths, solve_inverse, statics_jacobian
from fsp_ros.core.platform import Platform
from fsp_ros.core.rotations import rpy_to_matrix


def _random_poses(platform: Platform, rng: np.random.Generator, count: int) -> np.ndarray:
    offsets = rng.uniform(-1.0, 1.0, size=(count, 6)) * np.array([0.02] * 3 + [np.deg2rad(5.0)] * 3)
    return offsets + np.array([0.0, 0.0, platform.home_height, 0.0, 0.0, 0.0])


def test_ellipsoid_axes_are_the_eigen_decomposition_of_jv_t_jv(platform: Platform, rng) -> None:
    poses = _random_poses(platform, rng, 20)
    jacobian, _, _ = statics_jacobian(platform, poses[:, :3], rpy_to_matrix(poses[:, 3:]))
    ellipsoid = translational_ellipsoid(jacobian)
    gram = np.swapaxes(jacobian[..., :3], -1, -2) @ jacobian[..., :3]
    eigenvalues = np.linalg.eigvalsh(gram)[:, ::-1]
    np.testing.assert_allclose(ellipsoid.semi_axes**2, eigenvalues, rtol=1e-12)
    rebuilt = ellipsoid.directions @ (ellipsoid.semi_axes[..., None] ** 2 * np.swapaxes(ellipsoid.directions, -1, -2))
    np.testing.assert_allclose(rebuilt, gram, atol=1e-12)
    np.testing.assert_allclose(ellipsoid.volume, 4.0 / 3.0 * np.pi * np.sqrt(np.linalg.det(gram)), rtol=1e-12)


def test_uncompensated_platform_settles_where_legs_and_stacks_add_up(platform: Platform, rng) -> None:
    targets = _random_poses(platform, rng, 8)
    states = compare_compensation(platform, targets)
    reached = states["uncompensated"].poses
    commanded = leg_lengths(platform, targets[:, :3], rpy_to_matrix(targets[:, 3:]))
    at_reached = solve_inverse(platform, reached[:, :3], rpy_to_matrix(reached[:, 3:]))
    np.testing.assert_allclose(at_reached.lengths + at_reached.compression, commanded, atol=1e-14, rtol=0)
    # First order: the pose moves by -(dℓ/dx)⁻¹ δ; the neglected terms are ~δ/ℓ ≈ 1e-7 of it.
    epsilon = 1e-7
    pose_jacobian = np.empty((len(targets), 6, 6))
    for k in range(6):
        step = np.zeros(6)
        step[k] = epsilon
        plus = leg_lengths(platform, (targets + step)[:, :3], rpy_to_matrix((targets + step)[:, 3:]))
        minus = leg_lengths(platform, (targets - step)[:, :3], rpy_to_matrix((targets - step)[:, 3:]))
        pose_jacobian[:, :, k] = (plus - minus) / (2 * epsilon)
    at_target = solve_inverse(platform, targets[:, :3], rpy_to_matrix(targets[:, 3:]))
    linear = -np.linalg.solve(pose_jacobian, at_target.compression[..., None])[..., 0]
    np.testing.assert_allclose(states["uncompensated"].pose_error, linear, rtol=0, atol=1e-3 * np.abs(linear).max())


def test_home_sag_is_the_compression_over_cos_alpha(platform: Platform) -> None:
    home = np.array([[0.0, 0.0, platform.home_height, 0.0, 0.0, 0.0]])
    error = compare_compensation(platform, home)["uncompensated"].pose_error[0]
    vectors = platform.home_position + platform.platform_hinges - platform.base_hinges
    cos_alpha = vectors[:, 2] / np.linalg.norm(vectors, axis=1)
    force = platform.weight / np.sum(cos_alpha)  # symmetric legs share the weight equally
    expected_drop = force / platform.stiffness / cos_alpha.mean()
    assert error[2] == pytest.approx(-expected_drop, rel=1e-5)
    np.testing.assert_allclose(error[[0, 1, 3, 4, 5]], 0.0, atol=1e-14)


def test_compensation_brings_the_platform_to_the_target(platform: Platform, rng) -> None:
    targets = _random_poses(platform, rng, 8)
    disturbance = np.array([10.0, -20.0, -200.0, 1.0, 0.5, -0.3])
    states = compare_compensation(platform, targets, disturbance)
    assert np.abs(states["compensated"].pose_error).max() < 1e-13
    assert np.abs(states["uncompensated"].pose_error[:, :3]).max() > 20e-9  # tens of nm of sag
    np.testing.assert_allclose(states["compensated"].ellipsoid.semi_axes,
                               states["ideal"].ellipsoid.semi_axes, rtol=1e-11)
    np.testing.assert_array_equal(states["ideal"].pose_error, 0.0)


def test_malformed_poses_are_rejected(platform: Platform) -> None:
    with pytest.raises(PoseError, match=re.escape("poses must be (N, 6) [x, y, z, roll, pitch, yaw], got (2, 5)")):
        compare_compensation(platform, np.zeros((2, 5)))
    with pytest.raises(PoseError, match="poses must be finite"):
        compare_compensation(platform, np.full((1, 6), np.nan))
