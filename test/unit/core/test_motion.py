"""Trajectories: limits on samples (finite differences), re-planning
without a velocity jump, the pivot, and the whole-path check."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fsp_ros.core.command import CommandPolicy
from fsp_ros.core.kinematics import leg_lengths
from fsp_ros.core.motion import MotionLimits, check_path, leg_rates, plan

LIMITS = MotionLimits()
ZERO = np.zeros(3)


def _finite_difference_limits(samples, platform, pivot=ZERO):
    step = np.diff(samples.times)[:, None]
    origin = samples.positions - samples.rotations @ pivot
    lengths = leg_lengths(platform, origin, samples.rotations)
    return {
        "linear speed": np.max(np.linalg.norm(np.diff(samples.positions, axis=0) / step, axis=1)),
        "linear acceleration": np.max(np.linalg.norm(np.diff(samples.linear_velocities, axis=0) / step, axis=1)),
        "angular acceleration": np.max(np.linalg.norm(np.diff(samples.angular_velocities, axis=0) / step, axis=1)),
        "leg rate": np.max(np.abs(np.diff(lengths, axis=0)) / step),
    }


def _agree_to_round_off(one, batch) -> None:
    """Equal to 1e-15 of the largest component (a component that cancels is not compared relatively)."""
    np.testing.assert_allclose(one, batch, rtol=0.0, atol=1e-15 * max(float(np.max(np.abs(batch))), 1e-300))


def test_a_10_mm_3_degree_move_takes_what_the_limits_imply_and_keeps_them(platform) -> None:
    start = platform.home_position
    target, rotation = start + [0.010, 0.0, 0.0], Rotation.from_euler("z", 3, degrees=True).as_matrix()
    trajectory = plan(platform, LIMITS, ZERO, start, np.eye(3), target, rotation)
    angle = math.radians(3)
    lower_bound = max(0.010 / LIMITS.max_linear_velocity + LIMITS.max_linear_velocity / LIMITS.max_linear_acceleration,
                      angle / LIMITS.max_angular_velocity)
    assert trajectory.duration >= lower_bound
    assert trajectory.duration < 1.2 * lower_bound  # and not much slower than needed
    samples = trajectory.sample(np.linspace(0.0, trajectory.duration, 20001))
    np.testing.assert_allclose(samples.positions[-1], target, atol=1e-15)
    np.testing.assert_allclose(samples.rotations[-1], rotation, atol=1e-14)
    peaks = _finite_difference_limits(samples, platform)
    assert peaks["linear speed"] <= LIMITS.max_linear_velocity
    assert peaks["linear acceleration"] <= LIMITS.max_linear_acceleration * 1.001
    assert peaks["leg rate"] <= platform.max_leg_velocity
    # straight line: every sample lies on the segment
    offsets = samples.positions - start
    np.testing.assert_allclose(np.cross(offsets, target - start), 0.0, atol=1e-18)
    # one profile for all axes: the rotation angle is the same fraction of the way as the position
    fraction = offsets[:, 0] / 0.010
    turned = Rotation.from_matrix(samples.rotations).as_rotvec()[:, 2] / angle
    np.testing.assert_allclose(turned, fraction, atol=1e-9)


def test_the_leg_velocity_limit_slows_a_move_down(platform) -> None:
    slow_legs = platform.replace(max_leg_velocity=0.001)
    start, target = platform.home_position, platform.home_position + [0.0, 0.0, 0.010]
    fast = plan(platform, LIMITS, ZERO, start, np.eye(3), target, np.eye(3))
    slow = plan(slow_legs, LIMITS, ZERO, start, np.eye(3), target, np.eye(3))
    assert slow.duration > 2 * fast.duration
    peaks = _finite_difference_limits(slow.sample(np.linspace(0.0, slow.duration, 20001)), slow_legs)
    assert 0.9 * slow_legs.max_leg_velocity <= peaks["leg rate"] <= slow_legs.max_leg_velocity


# the blend's limits checked on 501 samples, or on one per control period (1 ms) as the controller does
@pytest.mark.parametrize("interval", [None, 1e-3])
@pytest.mark.parametrize("when", [0.05, 0.6, 1.5])
def test_replanning_mid_move_keeps_the_velocity_continuous_and_the_limits(platform, when, interval) -> None:
    start = platform.home_position
    first = plan(platform, LIMITS, ZERO, start, np.eye(3), start + [0.010, 0.0, 0.0],
                 Rotation.from_euler("z", 3, degrees=True).as_matrix())
    now = first.sample([when])
    target = start + [0.0, 0.008, 0.004]
    second = plan(platform, LIMITS, ZERO, now.positions[0], now.rotations[0], target, np.eye(3),
                  now.linear_velocities[0], now.angular_velocities[0], interval)
    samples = second.sample(np.linspace(0.0, second.duration, 40001))
    np.testing.assert_allclose(samples.positions[0], now.positions[0], atol=1e-18)
    np.testing.assert_allclose(samples.linear_velocities[0], now.linear_velocities[0], atol=1e-15)
    np.testing.assert_allclose(samples.angular_velocities[0], now.angular_velocities[0], atol=1e-15)
    # the analytic velocity is the derivative of the sampled position right after the switch
    step = samples.times[1] - samples.times[0]
    early = (samples.positions[1] - samples.positions[0]) / step
    np.testing.assert_allclose(early, now.linear_velocities[0], rtol=0, atol=LIMITS.max_linear_acceleration * step)
    np.testing.assert_allclose(samples.positions[-1], target, atol=1e-15)
    np.testing.assert_allclose(samples.rotations[-1], np.eye(3), atol=1e-14)
    peaks = _finite_difference_limits(samples, platform)
    assert peaks["linear speed"] <= LIMITS.max_linear_velocity * 1.001
    assert peaks["linear acceleration"] <= LIMITS.max_linear_acceleration * 1.01
    assert peaks["angular acceleration"] <= LIMITS.max_angular_acceleration * 1.01
    assert peaks["leg rate"] <= platform.max_leg_velocity * 1.001


@pytest.mark.parametrize("interval", [None, 1e-3])
def test_a_target_that_turns_the_motion_a_little_is_stopped_at_with_nearly_the_whole_deceleration(
        platform, interval) -> None:
    """Moving at 1.57 mm/s (a streamed circle's speed) to a target 5° off the motion, 15 % beyond the
    distance the full deceleration needs (v²/2a): the setpoint stops on it without passing it. With the
    limits shared half and half between profile and blend it would need twice that distance."""
    speed = 0.00157  # m/s
    start, heading = platform.home_position, np.array([1.0, 0.0, 0.0])
    distance = 1.15 * speed**2 / (2.0 * LIMITS.max_linear_acceleration)
    direction = Rotation.from_euler("z", 5, degrees=True).apply(heading)
    target = start + distance * direction
    move = plan(platform, LIMITS, ZERO, start, np.eye(3), target, np.eye(3), speed * heading, ZERO, interval)
    samples = move.sample(np.linspace(0.0, move.duration, 40001))
    progress = (samples.positions - start) @ direction
    assert progress.max() <= distance * (1.0 + 1e-12), (progress.max(), distance)
    np.testing.assert_allclose(samples.positions[-1], target, atol=1e-15)
    peaks = _finite_difference_limits(samples, platform)
    assert peaks["linear speed"] <= LIMITS.max_linear_velocity
    assert peaks["linear acceleration"] <= LIMITS.max_linear_acceleration * 1.001


def _replanned(platform, pivot=ZERO):
    """A move planned 0.6 s into a 10 mm + 3° move, toward another target turned the other way: it
    carries a blend on both axes and a rotation."""
    start = platform.home_position
    first = plan(platform, LIMITS, pivot, start, np.eye(3), start + [0.010, 0.0, 0.0],
                 Rotation.from_euler("z", 3, degrees=True).as_matrix())
    now = first.sample([0.6])
    move = plan(platform, LIMITS, pivot, now.positions[0], now.rotations[0], start + [0.0, 0.008, 0.004],
                Rotation.from_euler("x", -2, degrees=True).as_matrix(), now.linear_velocities[0],
                now.angular_velocities[0])
    assert move.blend_time > 0.0 and np.any(move.rotation_vector) and np.any(move.blend_angular)
    return move


@pytest.mark.parametrize("pivot", [ZERO, np.array([0.01, -0.02, 0.05])])
def test_leg_rates_are_the_time_derivative_of_the_leg_lengths(platform, pivot) -> None:
    """On a replanned move (a blend, a rotation), against central differences of the leg lengths."""
    move = _replanned(platform, pivot)
    times, step = np.linspace(0.01, move.duration - 0.01, 41), 1e-5
    rates = leg_rates(platform, move.sample(times), pivot)
    ahead, behind = move.sample(times + step), move.sample(times - step)
    lengths = [leg_lengths(platform, s.positions - s.rotations @ pivot, s.rotations) for s in (ahead, behind)]
    expected = (lengths[0] - lengths[1]) / (2.0 * step)
    np.testing.assert_allclose(rates, expected, rtol=0.0, atol=1e-6 * float(np.max(np.abs(expected))))


def test_a_trajectory_sampled_one_tick_at_a_time_agrees_with_its_batch_and_closed_forms(platform) -> None:
    # a replanned move carries a blend: both axes (path and blend) and the profile's knots are cached
    move = _replanned(platform)
    times = np.linspace(-0.1, move.duration + 0.1, 157)
    batch = move.sample(times)
    for index, time in enumerate(times):
        one = move.sample(time)
        for field in ("positions", "rotations", "linear_velocities", "angular_velocities"):
            _agree_to_round_off(getattr(one, field)[0], getattr(batch, field)[index])
    # independently: the rotation is exp(h ω⊥) exp(s θ) R0 (scipy), the position p0 + s Δp + h v⊥
    s, _, _ = move.profile.evaluate(times)
    inside = np.clip(times, 0.0, move.blend_time) / move.blend_time
    h = np.where(times < move.blend_time, times * (1.0 - inside) ** 2, 0.0)
    blend = Rotation.from_rotvec(h[:, None] * move.blend_angular)
    path = Rotation.from_rotvec(s[:, None] * move.rotation_vector)
    expected = (blend * path * Rotation.from_matrix(move.start_rotation)).as_matrix()
    np.testing.assert_allclose(batch.rotations, expected, atol=1e-14)
    np.testing.assert_allclose(batch.positions, move.start_position + s[:, None] * move.displacement
                               + h[:, None] * move.blend_linear, atol=1e-15)
    # the profile's cached knots: s is continuous across the pieces and reaches 1 at the end
    knots = np.concatenate([[0.0], np.cumsum(move.profile.durations)])
    before, _, _ = move.profile.evaluate(knots - 1e-12)
    after, _, _ = move.profile.evaluate(knots + 1e-12)
    np.testing.assert_allclose(before, after, atol=1e-10)
    assert move.profile.evaluate([move.profile.duration])[0][0] == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("target", [(0.004, 0.0, 0.0), (0.0, 0.0, 0.0)])  # a straight move, a turn in place
def test_a_move_from_rest_sampled_one_time_at_a_time_agrees_with_its_batch(platform, target) -> None:
    start = platform.home_position
    turn = np.eye(3) if any(target) else Rotation.from_euler("y", 2, degrees=True).as_matrix()
    move = plan(platform, LIMITS, ZERO, start, np.eye(3), start + np.asarray(target), turn)
    assert move.blend_time == 0.0
    times = np.linspace(-0.05, move.duration + 0.05, 97)
    batch = move.sample(times)
    for index, time in enumerate(times):
        one = move.sample([time])
        assert one.positions.shape == (1, 3) and one.rotations.shape == (1, 3, 3)
        for field in ("positions", "rotations", "linear_velocities", "angular_velocities"):
            _agree_to_round_off(getattr(one, field)[0], getattr(batch, field)[index])


def test_rotations_turn_about_the_pivot(platform) -> None:
    pivot = np.array([0.0, 0.0, 0.05])  # 50 mm above the platform origin
    start = platform.home_position + pivot
    rotation = Rotation.from_euler("x", 2, degrees=True).as_matrix()
    trajectory = plan(platform, LIMITS, pivot, start, np.eye(3), start, rotation)
    samples = trajectory.sample(np.linspace(0.0, trajectory.duration, 501))
    np.testing.assert_allclose(samples.positions, np.broadcast_to(start, samples.positions.shape), atol=1e-18)
    origins = samples.positions - samples.rotations @ pivot
    # the platform origin moves on a circle of radius |pivot| about the pivot point
    np.testing.assert_allclose(np.linalg.norm(origins - start, axis=1), 0.05, rtol=1e-12)
    assert np.ptp(origins[:, 1]) > 1e-3


#: Two poses of the nominal workspace whose straight line dips below both ends' shortest leg.
DIP_START = np.array([-0.01868408, -0.01434303, 0.2561503])
DIP_END = np.array([-0.00644407, -0.0090989, 0.25181968])


def test_a_path_that_leaves_the_stroke_between_valid_end_points_is_refused(platform) -> None:
    line = DIP_START + np.linspace(0.0, 1.0, 2001)[:, None] * (DIP_END - DIP_START)
    lengths = leg_lengths(platform, line, np.broadcast_to(np.eye(3), (len(line), 3, 3)))
    ends, inside = min(lengths[0].min(), lengths[-1].min()), lengths.min()
    assert ends - inside > 2e-5
    short_stroke = platform.replace(min_length=(ends + inside) / 2)  # both end points are inside the stroke
    trajectory = plan(short_stroke, LIMITS, ZERO, DIP_START, np.eye(3), DIP_END, np.eye(3))
    refusal = check_path(short_stroke, trajectory, ZERO, CommandPolicy(), None, None, 1e-3)
    assert refusal is not None and refusal.category == "stroke"
    assert 0.0 < refusal.time < trajectory.duration
    assert f"leg {refusal.leg + 1}" in refusal.reason and "along the move" in refusal.reason
    # the leg named really is below the stroke at that time (recomputed from the geometry)
    at = trajectory.sample([refusal.time])
    compensated = leg_lengths(short_stroke, at.positions, at.rotations)[0, refusal.leg] + 60e-9
    assert compensated < short_stroke.min_length


def test_a_path_through_a_singularity_is_refused(platform) -> None:
    start = platform.home_position + [0.0, 0.0, 0.030]
    rotations = [Rotation.from_euler("z", angle, degrees=True).as_matrix() for angle in (80.0, 100.0)]
    light = platform.replace(mass=1.0)  # uncompensated, 1 kg: only the singularity can refuse
    trajectory = plan(light, LIMITS, ZERO, start, rotations[0], start, rotations[1])
    refusal = check_path(light, trajectory, ZERO, CommandPolicy(compensate=False), None, None, 1e-3)
    assert refusal is not None and refusal.category == "singular", refusal
    at = trajectory.sample([refusal.time])
    yaw = Rotation.from_matrix(at.rotations[0]).as_euler("xyz", degrees=True)[2]
    assert 80.0 < yaw < 90.0  # refused on the way, before the singular yaw of 90 degrees
    assert 0.0 < refusal.time < trajectory.duration
