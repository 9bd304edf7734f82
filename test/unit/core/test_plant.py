"""The plant: commanded lengths minus PZT compression at the reached pose, checked by equilibrium."""

from __future__ import annotations

import numpy as np
import pytest

from fsp_ros.core.kinematics import leg_lengths, solve_inverse
from fsp_ros.core.loads import LoadProfile
from fsp_ros.core.plant import feedback_lengths, reach
from fsp_ros.core.rotations import rpy_to_matrix

POSES = np.array([
    [0.0, 0.0, 0.270, 0.0, 0.0, 0.0],
    [0.012, -0.008, 0.281, 0.03, -0.05, 0.07],
    [-0.018, 0.015, 0.255, -0.07, 0.04, -0.02],
])


def _disturbances() -> dict[str, np.ndarray]:
    return {
        "nominal": LoadProfile().wrench(0.0),
        "step": LoadProfile(kind="step").wrench(2.0),
        "sine": LoadProfile(kind="sine").wrench(0.3),
    }


@pytest.mark.parametrize("load", ["nominal", "step", "sine"])
def test_compensated_commands_reach_the_target(platform, load: str) -> None:
    disturbance = _disturbances()[load]
    command = solve_inverse(platform, POSES[:, :3], rpy_to_matrix(POSES[:, 3:]), disturbance).commanded_lengths
    state = reach(platform, command, disturbance)
    assert np.all(state.converged)
    np.testing.assert_allclose(state.poses, POSES, atol=1e-12, rtol=0)
    np.testing.assert_allclose(state.lengths, leg_lengths(platform, POSES[:, :3], rpy_to_matrix(POSES[:, 3:])),
                               atol=1e-12, rtol=0)


def test_reached_pose_satisfies_the_elastic_equilibrium(platform) -> None:
    """Uncompensated: ℓ(x) + f(x)/k = L, with f from Jᵀf = -w solved independently by lstsq."""
    disturbance = LoadProfile(kind="step").wrench(2.0)
    command = leg_lengths(platform, POSES[:, :3], rpy_to_matrix(POSES[:, 3:]))
    state = reach(platform, command, disturbance)
    assert np.all(state.converged)
    rotations = rpy_to_matrix(state.poses[:, 3:])
    for i in range(len(POSES)):
        vectors = state.poses[i, :3] + platform.platform_hinges @ rotations[i].T - platform.base_hinges
        lengths = np.linalg.norm(vectors, axis=1)
        units = vectors / lengths[:, None]
        arms = platform.platform_hinges @ rotations[i].T
        jacobian = np.hstack([units, np.cross(arms, units)])
        gravity = np.array([0, 0, -platform.weight, *np.cross(rotations[i] @ platform.com, [0, 0, -platform.weight])])
        forces = np.linalg.lstsq(jacobian.T, -(gravity + disturbance), rcond=None)[0]
        np.testing.assert_allclose(lengths + forces / platform.stiffness, command[i], atol=1e-13, rtol=0)


def test_gravity_sags_the_uncompensated_home_pose_by_the_stack_compression(platform) -> None:
    """At home every leg carries W / (6 cos α): the platform drops by δ / cos α straight down."""
    home = np.array([0.0, 0.0, platform.home_height, 0.0, 0.0, 0.0])
    command = leg_lengths(platform, home[:3], np.eye(3))
    state = reach(platform, command)
    cos_alpha = platform.home_height / np.linalg.norm(
        platform.home_position + platform.platform_hinges[0] - platform.base_hinges[0]
    )
    compression = platform.weight / (6.0 * cos_alpha) / platform.stiffness
    drop = home[2] - state.poses[0, 2]
    assert drop == pytest.approx(compression / cos_alpha, rel=1e-4)
    assert 30e-9 < drop < 60e-9
    np.testing.assert_allclose(state.poses[0, :2], 0.0, atol=1e-13)


def test_batch_equals_one_at_a_time(platform) -> None:
    disturbance = LoadProfile(kind="sine").wrench(0.25)
    command = leg_lengths(platform, POSES[:, :3], rpy_to_matrix(POSES[:, 3:]))
    batch = reach(platform, command, disturbance)
    for i in range(len(POSES)):
        single = reach(platform, command[i], disturbance)
        np.testing.assert_allclose(single.poses[0], batch.poses[i], atol=1e-14, rtol=0)


def test_warm_start_gives_the_same_pose(platform) -> None:
    command = leg_lengths(platform, POSES[1, :3], rpy_to_matrix(POSES[1, 3:]))
    cold = reach(platform, command)
    warm = reach(platform, command, initial=POSES[1] + 1e-4)
    np.testing.assert_allclose(warm.poses, cold.poses, atol=1e-13, rtol=0)


def test_commands_outside_the_stroke_do_not_converge(platform) -> None:
    command = np.full(6, platform.max_length + 0.01)
    state = reach(platform, command)
    assert not state.converged[0]
    assert "stroke" in state.reasons[0]


def test_feedback_noise_is_seeded_and_has_the_requested_spread(platform) -> None:
    state = reach(platform, leg_lengths(platform, POSES[:, :3], rpy_to_matrix(POSES[:, 3:])))
    exact = feedback_lengths(state)
    assert np.array_equal(exact, state.lengths)
    noisy_a = feedback_lengths(state, 1e-7, np.random.default_rng(5))
    noisy_b = feedback_lengths(state, 1e-7, np.random.default_rng(5))
    assert np.array_equal(noisy_a, noisy_b)
    many = np.concatenate([feedback_lengths(state, 1e-7, np.random.default_rng(seed)) - exact for seed in range(300)])
    assert np.std(many) == pytest.approx(1e-7, rel=0.05)
    assert abs(np.mean(many)) < 1e-8


def test_a_good_compression_guess_gives_the_same_state(platform) -> None:
    disturbance = LoadProfile(kind="step").wrench(2.0)
    command = leg_lengths(platform, POSES[:, :3], rpy_to_matrix(POSES[:, 3:]))
    cold = reach(platform, command, disturbance)
    warm = reach(platform, command, disturbance, initial=cold.poses, compression=cold.compression * 1.01)
    assert np.all(warm.converged)
    # both satisfy ℓ + δ = L to ~1e-14 m; the pose Jacobian (κ ~ 30) spreads that a little
    np.testing.assert_allclose(warm.poses, cold.poses, atol=5e-13, rtol=0)
    np.testing.assert_allclose(warm.lengths + warm.compression, command, atol=1e-13, rtol=0)


def test_the_equilibrium_iteration_uses_the_forward_pose_jacobian_and_the_statics_forces(platform) -> None:
    """The Jacobian reach steps with is forward's dℓ/dx (and finite differences); its forces those of Jᵀf = -w."""
    from fsp_ros.core.forward import pose_jacobian
    from fsp_ros.core.plant import _loaded_legs

    disturbance = LoadProfile(kind="sine").wrench(0.3)
    lengths, jacobian, forces = _loaded_legs(platform, POSES, disturbance)
    np.testing.assert_allclose(jacobian, pose_jacobian(platform, POSES), rtol=0, atol=1e-14)
    np.testing.assert_allclose(lengths, leg_lengths(platform, POSES[:, :3], rpy_to_matrix(POSES[:, 3:])), atol=1e-15)
    statics = solve_inverse(platform, POSES[:, :3], rpy_to_matrix(POSES[:, 3:]), disturbance)
    np.testing.assert_allclose(forces, statics.forces, rtol=1e-12)
    step = 1e-7
    for axis in range(6):
        shifted = POSES.copy()
        shifted[:, axis] += step
        backward = POSES.copy()
        backward[:, axis] -= step
        difference = (leg_lengths(platform, shifted[:, :3], rpy_to_matrix(shifted[:, 3:]))
                      - leg_lengths(platform, backward[:, :3], rpy_to_matrix(backward[:, 3:]))) / (2 * step)
        np.testing.assert_allclose(jacobian[:, :, axis], difference, rtol=0, atol=1e-7)
    single = _loaded_legs(platform, POSES[:1], disturbance)  # the one-pose path agrees with the batch
    np.testing.assert_allclose(single[2], forces[:1], rtol=1e-12)


def test_per_leg_stiffness_compresses_each_leg_by_its_own_k(platform) -> None:
    scale = np.array([0.9, 1.1, 1.0, 0.95, 1.05, 1.2])
    command = leg_lengths(platform, POSES[1, :3], rpy_to_matrix(POSES[1, 3:]))
    state = reach(platform, command, stiffness=platform.stiffness * scale)
    assert state.converged[0]
    np.testing.assert_allclose(state.compression[0], state.forces[0] / (platform.stiffness * scale), rtol=1e-15)
    np.testing.assert_allclose(state.lengths[0] + state.compression[0], command, rtol=0, atol=1e-13)
