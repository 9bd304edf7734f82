"""Marker geometry of the live platform, checked against the model with scipy rotations."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fsp_ros.core.markers import LEVEL_COLOURS, UNKNOWN_COLOUR, fan_triangles, frame_axes, leg_colours, platform_scene
from fsp_ros.core.monitor import Level


def _random_pose(rng) -> tuple[np.ndarray, np.ndarray]:
    position = np.array([0.0, 0.0, 0.27]) + rng.uniform(-0.02, 0.02, 3)
    rotation = Rotation.from_euler("xyz", rng.uniform(-0.08, 0.08, 3)).as_matrix()
    return position, rotation


def _polygon_area(points: np.ndarray) -> float:
    """Shoelace area of points in the xy plane, ordered by angle about their centroid."""
    offsets = points[:, :2] - points[:, :2].mean(axis=0)
    ring = offsets[np.argsort(np.arctan2(offsets[:, 1], offsets[:, 0]))]
    x, y = ring[:, 0], ring[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def test_legs_run_from_the_base_hinges_to_the_platform_hinges_at_the_pose(platform, rng) -> None:
    for _ in range(20):
        position, rotation = _random_pose(rng)
        scene = platform_scene(platform, position, rotation, None, 1e-3)
        hinges = Rotation.from_matrix(rotation).apply(np.array(platform.platform_hinges)) + position
        np.testing.assert_allclose(scene.legs[:, 0], platform.base_hinges, atol=1e-15)
        np.testing.assert_allclose(scene.legs[:, 1], hinges, atol=1e-15)
        np.testing.assert_allclose(scene.platform_hinges, hinges, atol=1e-15)


def test_force_arrows_lie_along_the_legs_with_length_proportional_to_the_force(platform, rng) -> None:
    position, rotation = _random_pose(rng)
    forces = np.array([80.0, 120.0, -30.0, 0.0, 169.0, 55.5])
    scale = 4e-4
    scene = platform_scene(platform, position, rotation, forces, scale)
    legs = scene.legs[:, 1] - scene.legs[:, 0]
    arrows = scene.force_arrows[:, 1] - scene.force_arrows[:, 0]
    np.testing.assert_allclose(scene.force_arrows[:, 0], scene.platform_hinges, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(arrows, axis=1), np.abs(forces) * scale, rtol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(np.cross(arrows, legs), axis=1), 0.0, atol=1e-15)
    # compression pushes the platform away from the base: the arrow points along the leg
    np.testing.assert_array_equal(np.sign(np.einsum("ij,ij->i", arrows, legs)), np.sign(forces))


def test_without_forces_the_arrows_have_no_length(platform) -> None:
    scene = platform_scene(platform, platform.home_position, np.eye(3), None, 1e-3)
    np.testing.assert_array_equal(scene.force_arrows[:, 0], scene.force_arrows[:, 1])


def test_plates_cover_the_hexagons_of_the_hinges(platform, rng) -> None:
    position, rotation = _random_pose(rng)
    scene = platform_scene(platform, position, rotation, None, 1e-3)

    def area(triangles: np.ndarray) -> float:
        return float(0.5 * np.linalg.norm(np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0]),
                                          axis=1).sum())

    assert area(scene.base_triangles) == pytest.approx(_polygon_area(platform.base_hinges), rel=1e-12)
    assert area(scene.platform_triangles) == pytest.approx(_polygon_area(platform.platform_hinges), rel=1e-12)
    # every corner of the moved plate is a hinge at the pose or the moved centroid
    corners = scene.platform_triangles[:, 1:].reshape(-1, 3)
    distances = np.linalg.norm(corners[:, None, :] - scene.platform_hinges[None, :, :], axis=2)
    assert np.all(distances.min(axis=1) < 1e-15)
    centre = position + rotation @ platform.platform_hinges.mean(axis=0)
    np.testing.assert_allclose(scene.platform_triangles[:, 0], np.broadcast_to(centre, (6, 3)), atol=1e-15)


def test_fan_triangles_of_a_square_in_any_order() -> None:
    square = np.array([[1.0, 1.0, 0.0], [-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [-1.0, 1.0, 0.0]])
    triangles = fan_triangles(square)
    areas = 0.5 * np.linalg.norm(np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0]), axis=1)
    np.testing.assert_allclose(areas, 1.0)  # four triangles of the 2 x 2 square, none overlapping


def test_frame_axes_are_the_columns_of_the_rotation(rng) -> None:
    position = rng.normal(size=3)
    rotation = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
    axes = frame_axes(position, rotation, 0.05)
    np.testing.assert_allclose(axes[:, 0], np.broadcast_to(position, (3, 3)))
    for k, unit in enumerate(np.eye(3)):
        np.testing.assert_allclose(axes[k, 1], position + 0.05 * Rotation.from_matrix(rotation).apply(unit), atol=1e-15)


def test_leg_colours_follow_the_levels() -> None:
    colours = leg_colours({1: Level.OK, 3: Level.WARN, 4: Level.ERROR, 6: Level.STALE})
    assert colours == [LEVEL_COLOURS[Level.OK], UNKNOWN_COLOUR, LEVEL_COLOURS[Level.WARN], LEVEL_COLOURS[Level.ERROR],
                       UNKNOWN_COLOUR, LEVEL_COLOURS[Level.STALE]]
    assert len(set(LEVEL_COLOURS.values()) | {UNKNOWN_COLOUR}) == 5
