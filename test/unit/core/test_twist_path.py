"""The velocity input and the halt against closed forms: distances of constant-acceleration ramps, the
limits on finite differences, the scaling to the velocity limits, rest at the end, and stops within
v² / (2 a) along the velocity."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fsp_ros.core.command import CommandPolicy
from fsp_ros.core.errors import TrajectoryError
from fsp_ros.core.motion import PLANNING_MARGIN, MotionLimits, check_path, plan
from fsp_ros.core.timed_path import check_motion_limits
from fsp_ros.core.twist_path import STOPPING_MARGIN, stopping_path, twist_path

LIMITS = MotionLimits()
ZERO = np.zeros(3)
A = PLANNING_MARGIN * LIMITS.max_linear_acceleration  # what a twist's ramps use
ALPHA = PLANNING_MARGIN * LIMITS.max_angular_acceleration


def _finite_differences(path, count=40001):
    """Speeds and accelerations of the sampled poses and velocities (forward differences)."""
    times = np.linspace(0.0, path.duration, count)
    samples = path.sample(times)
    step = np.diff(times)[:, None]
    return samples, {
        "linear acceleration": np.linalg.norm(np.diff(samples.linear_velocities, axis=0) / step, axis=1),
        "angular acceleration": np.linalg.norm(np.diff(samples.angular_velocities, axis=0) / step, axis=1),
        "linear speed": np.linalg.norm(np.diff(samples.positions, axis=0) / step, axis=1),
    }


def test_1_mm_per_s_for_2_s_from_rest_moves_2_mm_plus_the_ramps(platform) -> None:
    start = platform.home_position
    path = twist_path(LIMITS, start, np.eye(3), ZERO, ZERO, [0.001, 0.0, 0.0], ZERO, 2.0)
    ramp = 0.001 / A  # up and down at the same acceleration: v (ramp / 2 + hold + ramp / 2)
    assert path.duration == pytest.approx(2.0 + 2 * ramp, rel=1e-14)
    np.testing.assert_allclose(path.target_position, start + [0.001 * (2.0 + ramp), 0.0, 0.0], rtol=0, atol=1e-16)
    # the closed form of the ramp, cruise and stop at every time
    times = np.linspace(0.0, path.duration + 0.1, 4001)
    samples = path.sample(times)
    t = np.clip(times, 0.0, path.duration)
    down = np.clip(t - ramp - 2.0, 0.0, ramp)
    speed = A * np.minimum(t, ramp) - A * down
    distance = (0.5 * A * np.minimum(t, ramp) ** 2 + 0.001 * np.clip(t - ramp, 0.0, 2.0)
                + 0.001 * down - 0.5 * A * down**2)
    np.testing.assert_allclose(samples.linear_velocities[:, 0], speed, rtol=0, atol=1e-15)
    np.testing.assert_allclose(samples.positions[:, 0] - start[0], distance, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(samples.positions[:, 1:], np.broadcast_to(start[1:], (len(times), 2)))
    samples, peaks = _finite_differences(path)
    assert np.max(peaks["linear acceleration"]) <= LIMITS.max_linear_acceleration
    assert np.max(peaks["linear acceleration"]) > 0.98 * LIMITS.max_linear_acceleration
    assert np.max(peaks["linear speed"]) <= 0.001 * (1 + 1e-9)
    np.testing.assert_array_equal(samples.linear_velocities[-1], ZERO)
    assert not np.any(samples.angular_velocities)
    np.testing.assert_array_equal(samples.rotations[-1], np.eye(3))
    assert check_motion_limits(path, LIMITS, 1e-3) is None
    assert check_path(platform, path, ZERO, CommandPolicy(), None, None, 1e-3) is None


def test_a_turn_and_a_move_ramp_together_and_turn_by_the_integral(platform) -> None:
    axis = np.array([1.0, -2.0, 2.0]) / 3.0
    angular = 0.02 * axis  # rad/s
    path = twist_path(LIMITS, platform.home_position, np.eye(3), ZERO, ZERO, [0.0, 0.0, 0.0005], angular, 0.5)
    ramp = max(0.0005 / A, 0.02 / ALPHA)  # one ramp time for both
    assert path.duration == pytest.approx(0.5 + 2 * ramp, rel=1e-14)
    expected = Rotation.from_rotvec(axis * 0.02 * (0.5 + ramp)).as_matrix()
    np.testing.assert_allclose(path.target_rotation, expected, rtol=0, atol=4e-16)
    np.testing.assert_allclose(path.target_position, platform.home_position + [0.0, 0.0, 0.0005 * (0.5 + ramp)],
                               rtol=0, atol=1e-16)
    samples, peaks = _finite_differences(path)
    assert np.max(peaks["angular acceleration"]) <= LIMITS.max_angular_acceleration
    # the angular velocity is that of the sampled rotations, along the one axis
    h = 1e-7
    later = path.sample(samples.times[:-1] + h)
    turning = (later.rotations @ np.swapaxes(samples.rotations[:-1], -1, -2) - np.eye(3)) / h
    omega = 0.5 * np.stack([turning[:, 2, 1] - turning[:, 1, 2], turning[:, 0, 2] - turning[:, 2, 0],
                            turning[:, 1, 0] - turning[:, 0, 1]], axis=-1)
    np.testing.assert_allclose(samples.angular_velocities[:-1], omega, rtol=0, atol=1e-7)
    np.testing.assert_allclose(np.cross(samples.angular_velocities, axis), 0.0, atol=1e-16)


def test_a_too_fast_twist_is_scaled_to_the_velocity_limits_as_one() -> None:
    linear, angular = np.array([0.02, 0.0, 0.0]), np.array([0.0, 0.1, 0.0])  # 4 and 2 times the limits
    path = twist_path(LIMITS, ZERO, np.eye(3), ZERO, ZERO, linear, angular, 1.0)
    scale = PLANNING_MARGIN * min(LIMITS.max_linear_velocity / 0.02, LIMITS.max_angular_velocity / 0.1)
    held = path.sample([path.duration / 2])
    np.testing.assert_allclose(held.linear_velocities[0], scale * linear, rtol=1e-15)
    np.testing.assert_allclose(held.angular_velocities[0], scale * angular, rtol=1e-15)
    assert np.linalg.norm(held.linear_velocities[0]) <= LIMITS.max_linear_velocity
    _, peaks = _finite_differences(path)
    assert np.max(peaks["linear speed"]) <= LIMITS.max_linear_velocity
    assert check_motion_limits(path, LIMITS, 1e-3) is None


def test_a_twist_from_a_moving_state_starts_at_its_velocity_and_a_zero_one_stops() -> None:
    v0, w0 = np.array([0.002, -0.001, 0.0]), np.array([0.0, 0.0, 0.01])
    target = np.array([-0.001, 0.0, 0.0005])
    path = twist_path(LIMITS, ZERO, np.eye(3), v0, w0, target, ZERO, 0.3)
    start = path.sample([0.0])
    np.testing.assert_array_equal(start.linear_velocities[0], v0)
    np.testing.assert_array_equal(start.angular_velocities[0], w0)
    ramp = max(np.linalg.norm(target - v0) / A, np.linalg.norm(w0) / ALPHA)
    assert path.duration == pytest.approx(ramp + 0.3 + np.linalg.norm(target) / A, rel=1e-14)
    np.testing.assert_allclose(path.sample([ramp + 0.1]).linear_velocities[0], target, rtol=0, atol=1e-17)
    _, peaks = _finite_differences(path)
    assert np.max(peaks["linear acceleration"]) <= LIMITS.max_linear_acceleration
    # a zero twist while moving: the stop alone, the hold dropped
    stop = twist_path(LIMITS, ZERO, np.eye(3), v0, w0, ZERO, ZERO, 5.0)
    assert stop.duration == pytest.approx(max(np.linalg.norm(v0) / A, 0.01 / ALPHA), rel=1e-14)
    # and from rest: a path of duration 0, at rest wherever it is sampled
    rest = twist_path(LIMITS, [0.0, 0.0, 0.27], np.eye(3), ZERO, ZERO, ZERO, ZERO, 0.5)
    assert rest.duration == 0.0
    samples = rest.sample([0.0, 1.0])
    np.testing.assert_array_equal(samples.positions, [[0.0, 0.0, 0.27]] * 2)
    assert not np.any(samples.linear_velocities) and not np.any(samples.angular_velocities)
    np.testing.assert_array_equal(rest.target_rotation, np.eye(3))


def test_a_ramp_between_twists_of_different_directions_keeps_its_end_velocities() -> None:
    w0, target = np.array([0.01, 0.0, 0.0]), np.array([0.0, 0.02, 0.0])
    path = twist_path(LIMITS, ZERO, np.eye(3), ZERO, w0, ZERO, target, 0.2)
    ramp = np.linalg.norm(target - w0) / ALPHA
    np.testing.assert_allclose(path.sample([0.0]).angular_velocities[0], w0, rtol=0, atol=1e-18)
    np.testing.assert_allclose(path.sample([ramp]).angular_velocities[0], target, rtol=0, atol=1e-17)
    # in between the linear ramp to first order in the angle turned (|ω| ramp / 2 ~ 0.1 mrad)
    inside = np.linspace(0.0, ramp, 101)
    linear_ramp = w0 + (inside / ramp)[:, None] * (target - w0)
    deviation = np.max(np.abs(path.sample(inside).angular_velocities - linear_ramp))
    assert deviation < 0.02 * 0.02 * ramp
    _, peaks = _finite_differences(path)
    assert np.max(peaks["angular acceleration"]) <= LIMITS.max_angular_acceleration * 1.01


@pytest.mark.parametrize(("hold", "target", "message"), [
    (-0.1, ZERO, "hold_time must be"), (math.nan, ZERO, "hold_time must be"), (1e4, ZERO, "hold_time must be"),
    (True, ZERO, "hold_time must be"), (0.5, [0.0, math.inf, 0.0], "target_linear must be finite"),
    (0.5, [0.0, 0.0], r"target_linear must have shape \(3,\)"),
])
def test_invalid_twists_are_refused(hold, target, message) -> None:
    with pytest.raises(TrajectoryError, match=message):
        twist_path(LIMITS, ZERO, np.eye(3), ZERO, ZERO, target, ZERO, hold)


@pytest.mark.parametrize(("velocity", "angular"), [
    ((0.003, -0.002, 0.001), (0.0, 0.002, -0.001)),  # the linear part takes longest
    ((0.0, 0.0, 0.0004), (0.03, -0.02, 0.01)),  # the angular part takes longest
])
def test_the_halt_stops_within_the_shortest_distance_along_the_velocity(velocity, angular) -> None:
    v, w = np.array(velocity), np.array(angular)
    rotation = Rotation.from_euler("xyz", [0.01, -0.02, 0.03]).as_matrix()
    start = np.array([0.001, 0.0, 0.27])
    path = stopping_path(LIMITS, start, rotation, v, w)
    shortest = float(v @ v) / (2 * LIMITS.max_linear_acceleration)
    turn = float(w @ w) / (2 * LIMITS.max_angular_acceleration)
    moved = path.target_position - start
    turned = Rotation.from_matrix(path.target_rotation @ rotation.T).as_rotvec()
    unit = np.linalg.norm
    # straight along the velocity (to the round-off of positions near 0.27 m), about the angular velocity
    np.testing.assert_allclose(np.cross(moved / unit(moved), v / unit(v)), 0.0, atol=1e-11)
    np.testing.assert_allclose(np.cross(turned / unit(turned), w / unit(w)), 0.0, atol=1e-11)
    assert moved @ v > 0.0 and turned @ w > 0.0
    time = max(np.linalg.norm(v) / LIMITS.max_linear_acceleration, np.linalg.norm(w) / LIMITS.max_angular_acceleration)
    assert path.duration == pytest.approx(time / STOPPING_MARGIN, rel=1e-14)
    if np.linalg.norm(v) / LIMITS.max_linear_acceleration >= np.linalg.norm(w) / LIMITS.max_angular_acceleration:
        assert shortest <= np.linalg.norm(moved) <= 1.01 * shortest
    else:
        assert turn <= np.linalg.norm(turned) <= 1.01 * turn
    # closed forms: |v| T / 2 and |ω| T / 2
    assert np.linalg.norm(moved) == pytest.approx(np.linalg.norm(v) * path.duration / 2, rel=1e-12)
    assert np.linalg.norm(turned) == pytest.approx(np.linalg.norm(w) * path.duration / 2, rel=1e-9)
    samples, peaks = _finite_differences(path)
    assert np.max(peaks["linear acceleration"]) <= LIMITS.max_linear_acceleration
    assert np.max(peaks["angular acceleration"]) <= LIMITS.max_angular_acceleration
    np.testing.assert_array_equal(samples.linear_velocities[-1], ZERO)
    np.testing.assert_allclose(samples.angular_velocities[-1], ZERO, atol=1e-18)
    assert check_motion_limits(path, LIMITS, 1e-4) is None


def test_a_halt_mid_move_is_a_valid_path(platform) -> None:
    start = platform.home_position
    move = plan(platform, LIMITS, ZERO, start, np.eye(3), start + [0.010, 0.004, 0.0],
                Rotation.from_euler("z", 3, degrees=True).as_matrix())
    now = move.sample([0.6])
    halt = stopping_path(LIMITS, now.positions[0], now.rotations[0], now.linear_velocities[0],
                         now.angular_velocities[0])
    assert np.linalg.norm(now.linear_velocities[0]) > 0.004
    np.testing.assert_allclose(halt.sample([0.0]).linear_velocities[0], now.linear_velocities[0], atol=0.0)
    assert check_path(platform, halt, ZERO, CommandPolicy(), None, None, 1e-3) is None
    shortest = float(now.linear_velocities[0] @ now.linear_velocities[0]) / (2 * LIMITS.max_linear_acceleration)
    assert np.linalg.norm(halt.target_position - now.positions[0]) <= 1.01 * shortest
    at_rest = stopping_path(LIMITS, start, np.eye(3), ZERO, ZERO)
    assert at_rest.duration == 0.0
