"""Rotation conversions and rotation vectors against scipy.spatial.transform.Rotation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fsp_ros.core import rotations


@pytest.fixture
def random_rotations(rng: np.random.Generator) -> Rotation:
    return Rotation.random(500, random_state=rng)


def test_quaternion_to_matrix_matches_scipy(random_rotations: Rotation) -> None:
    quaternions = random_rotations.as_quat()  # scipy uses (x, y, z, w) as ROS does
    np.testing.assert_allclose(
        rotations.quaternion_to_matrix(quaternions), random_rotations.as_matrix(), atol=1e-14
    )


def test_matrix_to_quaternion_matches_scipy_up_to_sign(random_rotations: Rotation) -> None:
    ours = rotations.matrix_to_quaternion(random_rotations.as_matrix())
    theirs = random_rotations.as_quat()
    theirs = np.where(theirs[:, 3:4] < 0, -theirs, theirs)
    np.testing.assert_allclose(ours, theirs, atol=1e-13)
    assert np.all(ours[:, 3] >= 0)


def test_matrix_to_quaternion_near_half_turns() -> None:
    # w ≈ 0 exercises the branches that build from the x, y or z component.
    half_turns = Rotation.from_rotvec(np.pi * np.eye(3) * (1 - 1e-9))
    recovered = rotations.quaternion_to_matrix(rotations.matrix_to_quaternion(half_turns.as_matrix()))
    np.testing.assert_allclose(recovered, half_turns.as_matrix(), atol=1e-12)


def test_matrix_to_quaternion_of_one_matrix_agrees_with_the_batch_and_scipy(random_rotations: Rotation) -> None:
    # half turns about x, y and z pick the rows built from x, y and z; the random ones mostly w
    half_turns = Rotation.from_rotvec(np.pi * np.eye(3) * (1 - 1e-9))
    matrices = np.concatenate([random_rotations.as_matrix(), half_turns.as_matrix(), np.eye(3)[None]])
    batch = rotations.matrix_to_quaternion(matrices)
    one_by_one = np.array([rotations.matrix_to_quaternion(matrix) for matrix in matrices])
    assert one_by_one.shape == batch.shape == (len(matrices), 4)
    np.testing.assert_allclose(one_by_one, batch, rtol=0.0, atol=1e-15)
    theirs = Rotation.from_matrix(matrices).as_quat()
    np.testing.assert_allclose(one_by_one, np.where(theirs[:, 3:4] < 0, -theirs, theirs), atol=1e-13)
    chosen = {int(np.argmax(np.abs(q))) for q in one_by_one}
    assert chosen == {0, 1, 2, 3}  # every one of the four rows was used
    # not rotations: the same arithmetic still gives the same numbers (NaN where the batch has NaN)
    for matrix in ([[np.nan] * 3] * 3, [[np.inf, 0, 0], [0, 1, 0], [0, 0, 1]], [[2.0, 0.1, 0], [0, 1, 0], [0, 0, 0.5]]):
        with np.errstate(invalid="ignore"):
            np.testing.assert_array_equal(rotations.matrix_to_quaternion(matrix),
                                          rotations.matrix_to_quaternion(np.array([matrix]))[0])


def test_rpy_is_fixed_axis_xyz(rng: np.random.Generator) -> None:
    angles = rng.uniform([-np.pi, -np.pi / 2, -np.pi], [np.pi, np.pi / 2, np.pi], size=(500, 3))
    expected = Rotation.from_euler("xyz", angles).as_matrix()  # lower case: extrinsic
    np.testing.assert_allclose(rotations.rpy_to_matrix(angles), expected, atol=1e-14)
    np.testing.assert_allclose(rotations.matrix_to_rpy(expected), angles, atol=1e-10)


def test_rpy_quaternion_round_trip(rng: np.random.Generator) -> None:
    angles = rng.uniform(-0.5, 0.5, size=(200, 3))
    np.testing.assert_allclose(
        rotations.quaternion_to_rpy(rotations.rpy_to_quaternion(angles)), angles, atol=1e-13
    )


def test_rpy_rate_matrix_gives_angular_velocity(rng: np.random.Generator) -> None:
    angles = rng.uniform(-0.3, 0.3, size=3)
    rates = rng.normal(size=3)
    step = 1e-7
    r_plus = rotations.rpy_to_matrix(angles + step * rates)
    r_minus = rotations.rpy_to_matrix(angles - step * rates)
    # ω× = Ṙ Rᵀ, by central differences
    skew = (r_plus - r_minus) / (2 * step) @ rotations.rpy_to_matrix(angles).T
    omega = np.array([skew[2, 1], skew[0, 2], skew[1, 0]])
    np.testing.assert_allclose(rotations.rpy_rate_matrix(angles) @ rates, omega, atol=1e-7)


def test_zyz_matches_scipy_intrinsic(rng: np.random.Generator) -> None:
    angles = np.column_stack(
        [rng.uniform(-np.pi, np.pi, 500), rng.uniform(0.01, np.pi - 0.01, 500), rng.uniform(-np.pi, np.pi, 500)]
    )
    expected = Rotation.from_euler("ZYZ", angles).as_matrix()  # upper case: intrinsic
    np.testing.assert_allclose(rotations.zyz_to_matrix(angles), expected, atol=1e-14)
    result = rotations.matrix_to_zyz(expected)
    assert not result.gimbal_lock.any()
    np.testing.assert_allclose(result.angles, angles, atol=1e-9)


@pytest.mark.parametrize("nutation", [0.0, np.pi])
def test_zyz_reports_gimbal_lock_and_still_round_trips(nutation: float) -> None:
    matrix = Rotation.from_euler("ZYZ", [0.4, nutation, 0.3]).as_matrix()
    result = rotations.matrix_to_zyz(matrix)
    assert bool(result.gimbal_lock)
    assert result.angles[2] == 0.0
    np.testing.assert_allclose(rotations.zyz_to_matrix(result.angles), matrix, atol=1e-12)


def test_home_pose_is_zyz_gimbal_lock() -> None:
    assert bool(rotations.matrix_to_zyz(np.eye(3)).gimbal_lock)


def test_single_and_batched_shapes() -> None:
    assert rotations.rpy_to_matrix([0.1, 0.2, 0.3]).shape == (3, 3)
    assert rotations.rpy_to_matrix(np.zeros((4, 5, 3))).shape == (4, 5, 3, 3)
    assert rotations.matrix_to_quaternion(np.eye(3)).shape == (4,)


def test_rotation_exp_and_log_match_scipy(rng) -> None:
    vectors = rng.normal(size=(50, 3)) * rng.uniform(0.0, 3.0, size=(50, 1))
    np.testing.assert_allclose(rotations.rotation_exp(vectors), Rotation.from_rotvec(vectors).as_matrix(), atol=1e-13)
    for vector in vectors:
        matrix = Rotation.from_rotvec(vector).as_matrix()
        np.testing.assert_allclose(rotations.rotation_log(matrix), Rotation.from_matrix(matrix).as_rotvec(), atol=1e-9)


def test_skew_and_rotations_about_match_cross_products_and_scipy(rng) -> None:
    vectors, others = rng.normal(size=(20, 3)), rng.normal(size=(20, 3))
    crossed = np.einsum("nij,nj->ni", rotations.skew(vectors), others)
    np.testing.assert_allclose(crossed, np.cross(vectors, others), atol=1e-15)
    np.testing.assert_array_equal(rotations.skew(vectors[0]), rotations.skew(vectors)[0])
    scales = np.array([0.0, 0.25, -0.7, 1.0, 2.5])
    for vector in (*vectors[:5], np.zeros(3)):
        expected = Rotation.from_rotvec(scales[:, None] * vector).as_matrix()
        np.testing.assert_allclose(rotations.rotations_about(vector, scales), expected, atol=1e-14)
