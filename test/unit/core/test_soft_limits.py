"""Soft limits of the tool frame in a work frame, in check_path: a path ending 1 µm outside is refused
naming the axis, 1 µm inside passes, infinite limits change nothing, and the refusal is where the path
crosses (recomputed with scipy); the first failing time wins between the soft limit and the judge."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fsp_ros.core.command import CommandPolicy
from fsp_ros.core.frames import Frames, SoftLimits, WorkspaceLimits, first_violation
from fsp_ros.core.kinematics import leg_lengths
from fsp_ros.core.motion import CHECK_INTERVAL, MotionLimits, check_path, plan

LIMITS = MotionLimits()
INF = math.inf
#: A work frame 2 mm off fsp_base's z axis at the home height, tilted 20 mrad about x; a tool 40 mm above
#: the platform origin, tilted 10 mrad about y.
WORK = (0.002, 0.0, 0.27, 0.02, 0.0, 0.0)
TOOL = (0.0, 0.0, 0.04, 0.0, 0.01, 0.0)
FRAMES = Frames(work=WORK, tool=TOOL)
PERIOD = 1e-3


def _tool_in_work(positions, rotations):
    """The tool frame's [x, y, z] and X-Y-Z angles in the work frame of pivot-frame poses, by scipy."""
    work_axes = Rotation.from_euler("xyz", WORK[3:])
    places = work_axes.inv().apply(positions - np.asarray(WORK[:3]))
    angles = (work_axes.inv() * Rotation.from_matrix(rotations) * Rotation.from_euler("xyz", TOOL[3:])).as_euler("xyz")
    return np.concatenate([places, angles], axis=1)


@pytest.fixture(scope="module")
def move(platform):
    """A 6 mm move up the tool's z, turning 10 mrad in yaw, from the tool at the work frame's origin."""
    start = FRAMES.pivot_pose_of_work_target([0.0, 0.0, 0.0], np.eye(3))
    end = FRAMES.pivot_pose_of_work_target([0.0, 0.001, 0.006], Rotation.from_euler("z", 0.01).as_matrix())
    return plan(platform, LIMITS, FRAMES.pivot, *start, *end)


def _check(platform, trajectory, limits=None):
    workspace = None if limits is None else WorkspaceLimits(FRAMES, limits)
    return check_path(platform, trajectory, FRAMES.pivot, CommandPolicy(), None, None, PERIOD, workspace)


def test_the_move_is_a_valid_path_without_limits(platform, move) -> None:
    assert _check(platform, move) is None
    end = _tool_in_work(move.target_position[None], move.target_rotation[None])[0]
    np.testing.assert_allclose(end, [0.0, 0.001, 0.006, 0.0, 0.0, 0.01], atol=1e-15)


@pytest.mark.parametrize(("axis", "bound", "end"), [(2, "work_max", 0.006), (1, "work_max", 0.001),
                                                    (5, "work_max", 0.01), (2, "work_min", 0.006)])
def test_a_path_ending_1_um_outside_is_refused_and_1_um_inside_passes(platform, move, axis, bound, end) -> None:
    name = ("x", "y", "z", "roll", "pitch", "yaw")[axis]
    if bound == "work_max":
        outside, inside = [INF] * 6, [INF] * 6
        outside[axis], inside[axis] = end - 1e-6, end + 1e-6
        refusal = _check(platform, move, SoftLimits(work_max=outside))
        assert _check(platform, move, SoftLimits(work_max=inside)) is None
        side = "above"
    else:  # a floor above the start: refused at once
        outside = [-INF] * 6
        outside[axis] = 1e-6
        refusal = _check(platform, move, SoftLimits(work_min=outside))
        assert _check(platform, move, SoftLimits(work_min=[-INF] * 2 + [-1e-6] + [-INF] * 3)) is None
        side = "below"
    assert refusal is not None and refusal.category == "soft_limit" and refusal.leg is None
    assert f"soft limit: {name} " in refusal.reason and f"{side} limits.{bound}" in refusal.reason
    assert "along the move" in refusal.reason
    print(refusal.reason)
    # the refusal is where the path crosses the bound (scipy's tool pose on a 0.1 ms grid)
    times = np.linspace(0.0, move.duration, int(move.duration / 1e-4) + 1)
    samples = move.sample(times)
    values = _tool_in_work(samples.positions, samples.rotations)[:, axis]
    crossed = values > outside[axis] if side == "above" else values < outside[axis]
    crossing = times[np.argmax(crossed)]
    assert crossing - 1e-4 <= refusal.time <= crossing + PERIOD
    sample = move.sample([refusal.time])
    at = _tool_in_work(sample.positions, sample.rotations)[0, axis]
    assert (at > outside[axis]) if side == "above" else (at < outside[axis])


def test_a_limit_crossed_mid_move_is_refused_there(platform, move) -> None:
    ceiling = [INF] * 6
    ceiling[2] = 0.003  # half way up
    refusal = _check(platform, move, SoftLimits(work_max=ceiling))
    assert refusal is not None and refusal.category == "soft_limit"
    times = np.linspace(0.0, move.duration, 20001)
    samples = move.sample(times)
    z = _tool_in_work(samples.positions, samples.rotations)[:, 2]
    crossing = float(np.interp(0.003, z, times))  # z rises monotonically
    assert 0.2 * move.duration < crossing < 0.8 * move.duration
    assert crossing <= refusal.time <= crossing + PERIOD
    assert "z 0.003" in refusal.reason and "above limits.work_max 0.003000000 m" in refusal.reason
    assert f"at t = {refusal.time:.3f} s of {move.duration:.3f} s along the move" in refusal.reason


def test_infinite_limits_never_refuse_and_change_no_verdict(platform, move) -> None:
    assert _check(platform, move, SoftLimits()) is None
    # a path the judge refuses gets the same refusal with a workspace that has no finite limit
    start, end = np.array([-0.01868408, -0.01434303, 0.2561503]), np.array([-0.00644407, -0.0090989, 0.25181968])
    line = start + np.linspace(0.0, 1.0, 2001)[:, None] * (end - start)
    lengths = leg_lengths(platform, line, np.broadcast_to(np.eye(3), (len(line), 3, 3)))
    short = platform.replace(min_length=(min(lengths[0].min(), lengths[-1].min()) + lengths.min()) / 2)
    trajectory = plan(short, LIMITS, np.zeros(3), start, np.eye(3), end, np.eye(3))
    plain = check_path(short, trajectory, np.zeros(3), CommandPolicy(), None, None, PERIOD)
    assert plain is not None and plain.category == "stroke"
    unlimited = WorkspaceLimits(Frames(work=WORK), SoftLimits())
    assert check_path(short, trajectory, np.zeros(3), CommandPolicy(), None, None, PERIOD, unlimited) == plain
    # the first failing time wins: a bound crossed before the stroke is left, then one crossed after it
    x = trajectory.sample(np.linspace(0.0, trajectory.duration, 4001)).positions[:, 0]
    times = np.linspace(0.0, trajectory.duration, 4001)
    early = float(np.interp(plain.time / 2, times, x))
    late = float(np.interp((plain.time + trajectory.duration) / 2, times, x))
    identity = Frames()
    first = check_path(short, trajectory, np.zeros(3), CommandPolicy(), None, None, PERIOD,
                       WorkspaceLimits(identity, SoftLimits(work_max=(early, INF, INF, INF, INF, INF))))
    assert first is not None and first.category == "soft_limit" and first.time < plain.time
    assert first.time == pytest.approx(plain.time / 2, abs=PERIOD + CHECK_INTERVAL)
    second = check_path(short, trajectory, np.zeros(3), CommandPolicy(), None, None, PERIOD,
                        WorkspaceLimits(identity, SoftLimits(work_max=(late, INF, INF, INF, INF, INF))))
    assert second == plain


def test_first_violation_names_the_first_pose_and_axis() -> None:
    times = np.array([0.0, 0.5, 1.0])
    positions = np.array([[0.0, 0.0, 0.0], [0.0, -0.002, 0.0], [0.003, -0.002, 0.0]])
    rotations = np.broadcast_to(np.eye(3), (3, 3, 3))
    limits = SoftLimits(work_min=(-INF, -0.001, -INF, -INF, -INF, -INF), work_max=(0.002, INF, INF, INF, INF, INF),
                        name="workspace")
    refusal = first_violation(Frames(), limits, times, positions, rotations, duration=2.0)
    assert refusal is not None and refusal.time == 0.5
    assert refusal.reason == ("soft limit: y -0.002000000 m below workspace.work_min -0.001000000 m (by 0.001 m) "
                              "at t = 0.500 s of 2.000 s along the move")
    assert first_violation(Frames(), limits, times[:1], positions[:1], rotations[:1]) is None
    tilted = Rotation.from_euler("x", -0.02).as_matrix()
    roll = first_violation(Frames(), SoftLimits(work_min=(-INF, -INF, -INF, -0.01, -INF, -INF)), times[:1],
                           positions[:1], tilted[None])
    assert roll is not None and roll.reason.startswith(
        "soft limit: roll -0.020000000 rad below limits.work_min -0.010000000 rad")
