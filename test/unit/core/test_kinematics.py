"""Inverse kinematics, statics and compensation checked against independent computations."""

from __future__ import annotations

import re

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fsp_ros.core.errors import PoseError
from fsp_ros.core.kinematics import (
    check_limits,
    condition_number,
    leg_lengths,
    manipulability,
    solve_inverse,
    statics_jacobian,
)
from fsp_ros.core.platform import Platform, hinges_from_radii

#: Paper (DESIGN §4) mean leg figures under a vertical load at home.
PAPER_NOMINAL = {"compression": 38.5e-9, "voltage": 77.1}
PAPER_STEP = {"compression": 54.3e-9, "voltage": 108.5, "force": 122.8}
PAPER_SINE = {"compression": 50.3e-9, "voltage": 100.7, "force": 113.9}
#: The documented off-centre example pose (README, Table 3).
EXAMPLE_POSITION = np.array([0.0136, 0.0030, 0.270])


def random_poses(rng: np.random.Generator, count: int, span: float = 0.02, angle: float = 0.09):
    positions = np.array([0.0, 0.0, 0.270]) + rng.uniform(-span, span, size=(count, 3))
    rotations = Rotation.from_euler("xyz", rng.uniform(-angle, angle, size=(count, 3))).as_matrix()
    return positions, rotations


def test_lengths_are_hinge_distances(platform: Platform, rng: np.random.Generator) -> None:
    positions, rotations = random_poses(rng, 50)
    lengths = leg_lengths(platform, positions, rotations)
    for n in range(50):
        for i in range(6):
            top = positions[n] + rotations[n] @ platform.platform_hinges[i]
            assert lengths[n, i] == pytest.approx(np.linalg.norm(top - platform.base_hinges[i]), abs=1e-15)


def test_equilibrium_holds(platform: Platform, rng: np.random.Generator) -> None:
    positions, rotations = random_poses(rng, 300)
    disturbance = rng.normal(scale=[50, 50, 100, 5, 5, 5], size=(300, 6))
    solution = solve_inverse(platform, positions, rotations, disturbance=disturbance)
    # Rebuild the leg wrench from first principles: force f_i u_i at the platform hinge R b_i.
    units = solution.unit_vectors
    arms = np.einsum("nij,kj->nki", rotations, platform.platform_hinges)
    leg_force = np.einsum("nk,nki->ni", solution.forces, units)
    leg_moment = np.einsum("nk,nki->ni", solution.forces, np.cross(arms, units))
    weight = np.array([0.0, 0.0, -platform.mass * platform.gravity])
    gravity_moment = np.cross(rotations @ platform.com, weight)
    total_force = leg_force + weight + disturbance[:, :3]
    total_moment = leg_moment + gravity_moment + disturbance[:, 3:]
    scale = np.abs(solution.forces).max()
    assert np.abs(total_force).max() <= 1e-9 * scale
    assert np.abs(total_moment).max() <= 1e-9 * scale


def test_equilibrium_with_offset_centre_of_mass(platform: Platform, rng: np.random.Generator) -> None:
    offset = platform.replace(com=np.array([0.01, -0.02, 0.05]))
    positions, rotations = random_poses(rng, 100)
    solution = solve_inverse(offset, positions, rotations)
    jt_f = np.einsum("nki,nk->ni", solution.jacobian, solution.forces)
    np.testing.assert_allclose(jt_f, -solution.external_wrench, atol=1e-9 * np.abs(solution.forces).max())
    weight = np.array([0.0, 0.0, -offset.weight])
    np.testing.assert_allclose(solution.external_wrench[:, 3:], np.cross(rotations @ offset.com, weight), atol=1e-12)


def test_jacobian_matches_finite_differences(platform: Platform, rng: np.random.Generator) -> None:
    positions, rotations = random_poses(rng, 20)
    step = 1e-7
    jacobian, _, _ = statics_jacobian(platform, positions, rotations)
    for n in range(20):
        numeric = np.empty((6, 6))
        for k in range(3):  # translation of the platform origin
            dp = np.zeros(3)
            dp[k] = step
            numeric[:, k] = (
                leg_lengths(platform, positions[n] + dp, rotations[n])
                - leg_lengths(platform, positions[n] - dp, rotations[n])
            ) / (2 * step)
        for k in range(3):  # small rotation about base axis k, applied on the left
            turn = Rotation.from_rotvec(step * np.eye(3)[k]).as_matrix()
            numeric[:, 3 + k] = (
                leg_lengths(platform, positions[n], turn @ rotations[n])
                - leg_lengths(platform, positions[n], turn.T @ rotations[n])
            ) / (2 * step)
        np.testing.assert_allclose(jacobian[n], numeric, atol=1e-8)


def test_compensation_chain(platform: Platform, rng: np.random.Generator) -> None:
    positions, rotations = random_poses(rng, 100)
    solution = solve_inverse(platform, positions, rotations)
    compression = solution.forces * platform.thickness / (platform.elastic_modulus * platform.area)
    np.testing.assert_allclose(solution.compression, compression, rtol=1e-12)
    np.testing.assert_allclose(solution.voltages, compression / (platform.layers * platform.d33), rtol=1e-12)
    np.testing.assert_allclose(solution.commanded_lengths, solution.lengths + compression, rtol=0, atol=1e-18)
    plain = solve_inverse(platform, positions, rotations, compensate=False)
    np.testing.assert_array_equal(plain.commanded_lengths, plain.lengths)


def test_symmetric_pose_gives_symmetric_legs() -> None:
    base, top = hinges_from_radii(0.15, 0.10, np.deg2rad(8.0), np.deg2rad(11.75))
    exact = _platform_with(base, top)
    home = solve_inverse(exact, [0.0, 0.0, 0.265], np.eye(3))
    for values in (home.lengths, home.forces, home.voltages):
        np.testing.assert_allclose(values, values[0], rtol=1e-12)
    # A yaw keeps the three-fold symmetry only: odd legs alike, even legs alike.
    turned = solve_inverse(exact, [0.0, 0.0, 0.265], Rotation.from_euler("z", 0.03).as_matrix())
    for values in (turned.lengths, turned.forces):
        np.testing.assert_allclose(values[::2], values[0], rtol=1e-12)
        np.testing.assert_allclose(values[1::2], values[1], rtol=1e-12)
    assert abs(turned.lengths[0] - turned.lengths[1]) > 1e-4
    # A tilt about y mirrors the platform in the x-z plane: leg pairs (1, 2), (3, 6), (4, 5).
    tilt = solve_inverse(exact, [0.0, 0.0, 0.27], Rotation.from_euler("y", 0.05).as_matrix())
    for i, j in ((0, 1), (2, 5), (3, 4)):
        assert tilt.lengths[i] == pytest.approx(tilt.lengths[j], rel=1e-12)
        assert tilt.forces[i] == pytest.approx(tilt.forces[j], rel=1e-9)


def _platform_with(base: np.ndarray, top: np.ndarray) -> Platform:
    from fsp_ros.core.platform import load_platform

    return load_platform().replace(base_hinges=base, platform_hinges=top)


def test_forces_are_linear_in_load(platform: Platform, rng: np.random.Generator) -> None:
    positions, rotations = random_poses(rng, 50)
    base = solve_inverse(platform, positions, rotations)
    extra = rng.normal(scale=30.0, size=(50, 6))
    for factor in (1.0, 2.5, -1.0):
        loaded = solve_inverse(platform, positions, rotations, disturbance=factor * extra)
        unit = solve_inverse(platform.replace(mass=0.0), positions, rotations, disturbance=extra)
        np.testing.assert_allclose(loaded.forces, base.forces + factor * unit.forces, atol=1e-10)
    doubled = solve_inverse(platform.replace(mass=2 * platform.mass), positions, rotations)
    np.testing.assert_allclose(doubled.forces, 2 * base.forces, rtol=1e-12)


def test_single_pose_equals_batch_row(platform: Platform, rng: np.random.Generator) -> None:
    positions, rotations = random_poses(rng, 5)
    batch = solve_inverse(platform, positions, rotations)
    single = solve_inverse(platform, positions[3], rotations[3])
    assert single.forces.shape == (6,)
    np.testing.assert_allclose(single.forces, batch.forces[3], rtol=1e-13)


def test_one_disturbance_for_a_batch_equals_it_given_per_pose(platform: Platform, rng: np.random.Generator) -> None:
    positions, rotations = random_poses(rng, 7)
    load = rng.normal(scale=20.0, size=6)
    shared = solve_inverse(platform, positions, rotations, disturbance=load)
    per_pose = solve_inverse(platform, positions, rotations, disturbance=np.tile(load, (7, 1)))
    np.testing.assert_array_equal(shared.forces, per_pose.forces)
    for index in (0, 6):
        single = solve_inverse(platform, positions[index], rotations[index], disturbance=load)
        np.testing.assert_allclose(single.forces, shared.forces[index], rtol=1e-13)
        # equilibrium of the one pose: Jᵀ f = -(gravity + load)
        np.testing.assert_allclose(single.jacobian.T @ single.forces, -single.external_wrench, atol=1e-9)


def test_bad_shapes_are_pose_errors(platform: Platform) -> None:
    mismatch = "positions must be (..., 3) and rotations (..., 3, 3) with matching batch shape, got (4, 2) and (4, 3, 3)"
    with pytest.raises(PoseError, match=re.escape(mismatch)):
        solve_inverse(platform, np.zeros((4, 2)), np.tile(np.eye(3), (4, 1, 1)))
    with pytest.raises(PoseError, match=re.escape("disturbance must be (..., 6) [Fx, Fy, Fz, Mx, My, Mz], got (5,)")):
        solve_inverse(platform, np.zeros(3) + [0, 0, 0.27], np.eye(3), disturbance=np.zeros(5))


def _mean_at_home(platform: Platform, extra_down: float) -> dict[str, float]:
    solution = solve_inverse(platform, platform.home_position, np.eye(3), disturbance=[0, 0, -extra_down, 0, 0, 0])
    return {
        "compression": solution.compression.mean(),
        "voltage": solution.voltages.mean(),
        "force": solution.forces.mean(),
    }


@pytest.mark.parametrize(
    ("extra_down", "paper"), [(0.0, PAPER_NOMINAL), (200.0, PAPER_STEP), (150.0, PAPER_SINE)]
)
def test_default_configuration_meets_paper_relations(
    platform: Platform, extra_down: float, paper: dict[str, float]
) -> None:
    ours = _mean_at_home(platform, extra_down)
    for key, value in paper.items():
        assert ours[key] == pytest.approx(value, rel=0.03), key


def test_paper_nominal_force_contradicts_its_own_load(platform: Platform) -> None:
    # Six legs carrying 490 N vertically need at least W/6 each; the paper's 81.2 N is below that.
    ours = _mean_at_home(platform, 0.0)
    assert platform.weight / 6 > 81.2
    legs = platform.home_position - platform.base_hinges + platform.platform_hinges
    cos_alpha = legs[:, 2] / np.linalg.norm(legs, axis=1)
    assert ours["force"] == pytest.approx(platform.weight / (6 * cos_alpha.mean()), rel=1e-9)


def test_example_pose_compensation_range(platform: Platform) -> None:
    solution = solve_inverse(platform, EXAMPLE_POSITION, np.eye(3))
    assert solution.compression.min() == pytest.approx(27.9e-9, rel=0.01)
    assert solution.compression.max() == pytest.approx(47.4e-9, rel=0.01)


def test_limits_report_headroom_without_clipping(platform: Platform) -> None:
    heavy = solve_inverse(platform, platform.home_position, np.eye(3), disturbance=[0, 0, -2000.0, 0, 0, 0])
    limits = check_limits(platform, heavy)
    assert not limits.within_voltage.any() and not limits.within_force.any()
    assert limits.within_stroke.all()
    np.testing.assert_allclose(limits.force_high, 169.65 - heavy.forces)
    assert heavy.voltages.max() > platform.max_voltage  # reported, not clipped
    lifted = solve_inverse(platform, platform.home_position, np.eye(3), disturbance=[0, 0, 900.0, 0, 0, 0])
    assert not check_limits(platform, lifted).within_voltage.any()  # tension: below V_min
    far = solve_inverse(platform, [0.0, 0.0, 0.40], np.eye(3))
    assert not check_limits(platform, far).within_stroke.any()


def test_manipulability_and_condition_number(platform: Platform, rng: np.random.Generator) -> None:
    positions, rotations = random_poses(rng, 30)
    jacobian, _, _ = statics_jacobian(platform, positions, rotations)
    singular_values = np.linalg.svd(jacobian, compute_uv=False)
    np.testing.assert_allclose(manipulability(jacobian), np.prod(singular_values, axis=1), rtol=1e-10)
    np.testing.assert_allclose(
        manipulability(jacobian), np.sqrt(np.linalg.det(jacobian @ np.swapaxes(jacobian, 1, 2))), rtol=1e-8
    )
    np.testing.assert_allclose(condition_number(jacobian), np.linalg.cond(jacobian), rtol=1e-10)
    assert condition_number(np.zeros((6, 6))) == np.inf
    # highest manipulability at the centre of the x-y plane at 270 mm
    grid = np.array([[x, y, 0.27] for x in (-0.02, 0.0, 0.02) for y in (-0.02, 0.0, 0.02)])
    values = manipulability(statics_jacobian(platform, grid, np.tile(np.eye(3), (9, 1, 1)))[0])
    assert np.argmax(values) == 4
