"""Timed paths through waypoints: through the waypoints at their times, C¹, velocities and accelerations
against finite differences of the sampled poses, a circle followed between its waypoints, the motion
limits' first failing time against closed forms, the path check, and the validation errors."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fsp_ros.core.command import CommandPolicy
from fsp_ros.core.errors import TrajectoryError
from fsp_ros.core.kinematics import leg_lengths
from fsp_ros.core.motion import MotionLimits, check_path, peak_usage
from fsp_ros.core.timed_path import MAX_WAYPOINTS, check_motion_limits, timed_path

LIMITS = MotionLimits()
ZERO = np.zeros(3)


def _skew_part(matrices):
    """The vector of the antisymmetric part of ``(N, 3, 3)`` matrices."""
    return 0.5 * np.stack([matrices[:, 2, 1] - matrices[:, 1, 2], matrices[:, 0, 2] - matrices[:, 2, 0],
                           matrices[:, 1, 0] - matrices[:, 0, 1]], axis=-1)


@pytest.fixture(scope="module")
def wander(platform):
    """Five waypoints around home, turning a few tens of mrad, from a moving start, velocities chosen."""
    rng = np.random.default_rng(7)
    times = np.array([0.4, 0.9, 1.3, 2.0, 2.6])
    positions = platform.home_position + rng.uniform(-0.002, 0.002, (5, 3))
    rotations = Rotation.from_rotvec(rng.uniform(-0.03, 0.03, (5, 3))).as_matrix()
    start_rotation = Rotation.from_rotvec([0.01, -0.02, 0.015]).as_matrix()
    path = timed_path(LIMITS, platform.home_position, start_rotation, [0.002, 0.0, -0.001], [0.0, 0.01, 0.005],
                      times, positions, rotations)
    return path, times, positions, rotations


def test_a_timed_path_passes_through_its_waypoints_at_their_times_and_rests_after(platform, wander) -> None:
    path, times, positions, rotations = wander
    at = path.sample(times)
    np.testing.assert_allclose(at.positions, positions, atol=1e-16)
    np.testing.assert_allclose(at.rotations, rotations, atol=1e-15)
    start = path.sample([0.0])
    np.testing.assert_allclose(start.positions[0], platform.home_position, atol=1e-16)
    np.testing.assert_allclose(start.linear_velocities[0], [0.002, 0.0, -0.001], atol=1e-17)
    np.testing.assert_allclose(start.angular_velocities[0], [0.0, 0.01, 0.005], atol=1e-16)
    assert path.duration == 2.6
    np.testing.assert_array_equal(path.target_position, positions[-1])
    np.testing.assert_allclose(path.target_rotation, rotations[-1], atol=1e-15)
    after = path.sample([2.6, 3.0, 100.0])
    np.testing.assert_allclose(after.positions, np.broadcast_to(positions[-1], (3, 3)), atol=1e-16)
    np.testing.assert_array_equal(after.linear_velocities, 0.0)
    np.testing.assert_allclose(after.angular_velocities, 0.0, atol=1e-18)
    linear, angular = path.accelerations([3.0])
    assert not np.any(linear) and not np.any(angular)


def test_a_timed_path_is_c1_at_its_waypoints(wander) -> None:
    path, times, _, _ = wander
    epsilon = 1e-9
    left, right = path.sample(times[:-1] - epsilon), path.sample(times[:-1] + epsilon)
    # across a waypoint a C¹ path's pose changes by its velocity times 2 ε, its velocity by its acceleration
    # times 2 ε (a jump would be a finite step)
    linear, angular = path.accelerations(np.concatenate([times[:-1] - epsilon, times[:-1] + epsilon]))
    np.testing.assert_allclose(left.linear_velocities, right.linear_velocities, rtol=0,
                               atol=2 * epsilon * np.max(np.abs(linear)))
    np.testing.assert_allclose(left.angular_velocities, right.angular_velocities, rtol=0,
                               atol=2 * epsilon * np.max(np.abs(angular)))
    np.testing.assert_allclose(left.positions, right.positions, rtol=0,
                               atol=2 * epsilon * np.max(np.abs(left.linear_velocities)))
    np.testing.assert_allclose(left.rotations, right.rotations, rtol=0,
                               atol=2 * epsilon * np.max(np.linalg.norm(left.angular_velocities, axis=1)))
    assert np.max(np.abs(linear)) > 1e-3 and np.max(np.abs(angular)) > 1e-2  # the accelerations do jump


def test_sampled_velocities_are_the_finite_differences_of_the_sampled_poses(wander) -> None:
    path, times, _, _ = wander
    knots = np.concatenate([[0.0], times])
    grid = np.linspace(0.001, 2.599, 1999)
    grid = grid[np.min(np.abs(grid[:, None] - knots[None]), axis=1) > 1e-4]  # one segment per difference
    step = 1e-5  # central differences: truncation ~ step² × jerk / 6, round-off ~ 1e-16 |p| / step
    here, ahead, behind = path.sample(grid), path.sample(grid + step), path.sample(grid - step)
    linear = (ahead.positions - behind.positions) / (2 * step)
    np.testing.assert_allclose(here.linear_velocities, linear, rtol=0, atol=1e-10)
    # ω from (R(t + h) R(t)ᵀ - I) / h's antisymmetric part: to first order in h (error ~ h |ω'| / 2)
    h = 1e-7
    forward = path.sample(grid + h)
    omega = _skew_part((forward.rotations @ np.swapaxes(here.rotations, -1, -2) - np.eye(3)) / h)
    np.testing.assert_allclose(here.angular_velocities, omega, rtol=0, atol=2e-7)
    assert np.max(np.linalg.norm(here.angular_velocities, axis=1)) > 0.02  # it does turn
    # accelerations, of the sampled velocities
    linear_acceleration, angular_acceleration = path.accelerations(grid)
    np.testing.assert_allclose(linear_acceleration, (ahead.linear_velocities - behind.linear_velocities) / (2 * step),
                               rtol=0, atol=1e-9)
    np.testing.assert_allclose(angular_acceleration,
                               (ahead.angular_velocities - behind.angular_velocities) / (2 * step), rtol=0, atol=1e-8)


def test_a_timed_path_sampled_one_time_at_a_time_agrees_with_its_batch(wander) -> None:
    path, times, _, _ = wander
    grid = np.concatenate([np.linspace(-0.1, 2.8, 131), times, [0.0]])
    batch = path.sample(grid)
    for index, when in enumerate(grid):
        one = path.sample(when)
        assert one.positions.shape == (1, 3) and one.rotations.shape == (1, 3, 3)
        for field in ("positions", "rotations", "linear_velocities", "angular_velocities"):
            expected = getattr(batch, field)[index]
            np.testing.assert_allclose(getattr(one, field)[0], expected, rtol=0,
                                       atol=4e-16 * max(float(np.max(np.abs(expected))), 1e-300))


def test_a_circle_is_followed_within_a_micrometre_between_its_waypoints(platform) -> None:
    radius, frequency, per_period, periods = 0.5e-3, 0.5, 100, 2
    rate = 2 * math.pi * frequency
    centre = platform.home_position
    wobble = 0.005  # rad: the platform also rocks about x, in phase with the circle

    def circle(t):
        t = np.asarray(t)
        return centre + radius * np.stack([np.cos(rate * t), np.sin(rate * t), np.zeros_like(t)], axis=-1)

    def rocking(t):
        return Rotation.from_rotvec(wobble * np.sin(rate * np.asarray(t))[..., None] * [1.0, 0.0, 0.0])

    times = np.arange(1, per_period * periods + 1) / (per_period * frequency)
    path = timed_path(LIMITS, circle(0.0), np.eye(3), [0.0, radius * rate, 0.0], [wobble * rate, 0.0, 0.0],
                      times, circle(times), rocking(times).as_matrix())
    # between the waypoints, up to the last segment (where the path comes to rest)
    grid = np.linspace(0.0, times[-2], 40001)
    samples = path.sample(grid)
    error = float(np.max(np.linalg.norm(samples.positions - circle(grid), axis=1)))
    turn = float(np.max((Rotation.from_matrix(samples.rotations) * rocking(grid).inv()).magnitude()))
    speed = float(np.max(np.linalg.norm(samples.linear_velocities - radius * rate * np.stack(
        [-np.sin(rate * grid), np.cos(rate * grid), np.zeros_like(grid)], axis=-1), axis=1)))
    print(f"circle r = 0.5 mm at 0.5 Hz, 100 waypoints per period: max position error {error * 1e9:.3f} nm, "
          f"rotation error {turn * 1e9:.3f} nrad, velocity error {speed * 1e9:.3f} nm/s")
    assert error < 1e-6
    assert turn < 1e-6
    # the circle keeps the limits, but stopping dead in the last 20 ms does not: refused where the stop begins
    refusal = check_motion_limits(path, LIMITS, 1e-3)
    assert refusal is not None and refusal.time == times[-2] and "linear acceleration" in refusal.reason


def test_check_motion_limits_names_the_first_failing_time_and_limit() -> None:
    # from rest to rest in T: p = d (3u² - 2u³), v = 6 d (u - u²) / T, a = 6 d (1 - 2u) / T²
    d, interval = 0.004, 1e-3
    fast = timed_path(LIMITS, ZERO, np.eye(3), ZERO, ZERO, [1.0], [[d, 0.0, 0.0]], [np.eye(3)])
    refusal = check_motion_limits(fast, LIMITS, interval)
    u = (1 - math.sqrt(1 - 4 * LIMITS.max_linear_velocity / (6 * d))) / 2  # where v reaches the limit
    assert refusal is not None and refusal.category == "motion_limit" and refusal.leg is None
    assert u <= refusal.time <= u + interval
    assert "linear velocity" in refusal.reason and "motion.max_linear_velocity 0.005 m/s" in refusal.reason
    print(refusal.reason)
    # twice as fast: the acceleration 6 d / T² = 0.096 m/s² is over its limit at once
    faster = timed_path(LIMITS, ZERO, np.eye(3), ZERO, ZERO, [0.5], [[d, 0.0, 0.0]], [np.eye(3)])
    refusal = check_motion_limits(faster, LIMITS, interval)
    assert refusal is not None and refusal.time == 0.0
    assert "linear acceleration would be 0.096 m/s²" in refusal.reason
    # a turn: ω peaks at 1.5 θ / T = 0.06 rad/s > 0.05, α at 6 θ / T² = 0.24 rad/s² < 0.5
    theta, duration = 0.04, 1.0
    turn = timed_path(LIMITS, ZERO, np.eye(3), ZERO, ZERO, [duration], [ZERO],
                      [Rotation.from_rotvec([0.0, 0.0, theta]).as_matrix()])
    refusal = check_motion_limits(turn, LIMITS, interval)
    u = (1 - math.sqrt(1 - 4 * LIMITS.max_angular_velocity / (6 * theta))) / 2
    assert refusal is not None and "angular velocity" in refusal.reason
    assert u * duration <= refusal.time <= u * duration + interval
    slow = timed_path(LIMITS, ZERO, np.eye(3), ZERO, ZERO, [2.0], [[d, 0.0, 0.0]], [np.eye(3)])
    assert check_motion_limits(slow, LIMITS, interval) is None
    with pytest.raises(TrajectoryError, match="check interval"):
        check_motion_limits(slow, LIMITS, 0.0)


def test_the_path_check_judges_a_timed_path(platform) -> None:
    home = platform.home_position
    path = timed_path(LIMITS, home, np.eye(3), ZERO, ZERO, [1.0, 2.0],
                      [home + [0.002, 0.0, 0.0], home + [0.002, 0.002, 0.001]],
                      Rotation.from_euler("z", [[0.01], [0.02]]).as_matrix())
    assert check_path(platform, path, ZERO, CommandPolicy(), None, None, 1e-3) is None
    assert peak_usage(platform, LIMITS, ZERO, path) < 1.0
    lengths = leg_lengths(platform, path.sample(np.linspace(0.0, 2.0, 201)).positions,
                          path.sample(np.linspace(0.0, 2.0, 201)).rotations)
    short = platform.replace(max_length=float(np.max(lengths)) - 1e-5)
    refusal = check_path(short, path, ZERO, CommandPolicy(), None, None, 1e-3)
    assert refusal is not None and refusal.category == "stroke" and 0.0 < refusal.time <= 2.0


@pytest.mark.parametrize(("change", "message"), [
    ({"times_from_start": [0.0, 1.0]}, r"must be > 0"),
    ({"times_from_start": [0.5, 0.5]}, r"increase strictly: waypoint 1 \(from 0\) at 0\.5 s follows 0\.5 s"),
    ({"times_from_start": [0.5, math.nan]}, r"times_from_start must be finite"),
    ({"times_from_start": [0.5, 400.0]}, r"longer than motion\.max_duration 300 s"),
    ({"times_from_start": 1.0}, r"must be a sequence of times"),
    ({"times_from_start": [0.5]}, r"positions must have 1 items"),
    ({"positions": [[0.0, 0.0], [0.0, 0.0]]}, r"positions must have shape \(2, 3\)"),
    ({"positions": [[0.0, 0.0, math.inf], [0.0, 0.0, 0.0]]}, r"positions must be finite; item \[0, 2\] is inf"),
    ({"positions": "abc"}, r"positions must have 2 items"),
    ({"rotations": [np.eye(3), 2 * np.eye(3)]}, r"rotations item 1 is not a rotation matrix"),
    ({"rotations": [np.eye(3), -np.eye(3)]}, r"rotations item 1 is not a rotation matrix"),
    ({"rotations": [np.eye(3), Rotation.from_rotvec([2.0, 0.0, 0.0]).as_matrix()]}, r"waypoint 1 \(from 0\) turns 2 rad"),
    ({"velocities": [[0.0] * 3, [0.001, 0.0, 0.0]]}, r"velocities at the last waypoint must be zero"),
    ({"angular_velocities": [[0.0] * 3]}, r"angular_velocities must have 2 items"),
    ({"rotation": np.ones((3, 3))}, r"rotation is not a rotation matrix"),
    ({"linear_velocity": [0.0, math.nan, 0.0]}, r"linear_velocity must be finite"),
    ({"times_from_start": []}, r"at least one waypoint"),
])
def test_invalid_waypoints_are_refused_naming_what_is_wrong(change, message) -> None:
    arguments = {"position": ZERO, "rotation": np.eye(3), "linear_velocity": ZERO, "angular_velocity": ZERO,
                 "times_from_start": [0.5, 1.0], "positions": np.zeros((2, 3)), "rotations": [np.eye(3)] * 2}
    arguments.update(change)
    with pytest.raises(TrajectoryError, match=message):
        timed_path(LIMITS, **arguments)


def test_too_many_waypoints_are_refused_before_anything_is_computed() -> None:
    many = MAX_WAYPOINTS + 1
    begun = time.perf_counter()
    with pytest.raises(TrajectoryError, match=f"at most {MAX_WAYPOINTS} waypoints, got {many}"):
        timed_path(LIMITS, ZERO, np.eye(3), ZERO, ZERO, np.arange(1, many + 1) * 1e-3, np.zeros((10**6, 3)),
                   np.zeros((10**6, 3, 3)))
    assert time.perf_counter() - begun < 0.1
    # the most it takes builds and samples in bounded time
    times = np.arange(1, MAX_WAYPOINTS + 1) * 0.01
    path = timed_path(LIMITS, ZERO, np.eye(3), ZERO, ZERO, times, np.zeros((MAX_WAYPOINTS, 3)),
                      np.broadcast_to(np.eye(3), (MAX_WAYPOINTS, 3, 3)))
    assert path.duration == pytest.approx(100.0) and check_motion_limits(path, LIMITS, 1e-3) is None
