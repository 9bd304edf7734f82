"""The controller with work and tool frames, soft limits, the velocity input and timed trajectories (ROS-free):
a work-frame target is reached at the frame transform of the target (scipy's rotations), a relative
tool-frame move goes along the tilted tool axis, a target just outside a soft limit is refused naming
it and nothing moves, a twist toward a limit stops inside it, a twist stream moves by its speed times
its time and the dead-man stops it, a circle given as a timed trajectory is followed within 1 µm, a
trajectory that leaves the stroke is refused whole."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fsp_ros.core.controller import Controller, MotionState
from fsp_ros.core.controller_settings import ControllerSettings
from fsp_ros.core.frames import Frames, SoftLimits
from fsp_ros.core.kinematics import solve_inverse
from fsp_ros.core.motion import PLANNING_MARGIN, MotionLimits, origin_poses

PERIOD = 1e-3  # s, the shipped control period
LIMITS = MotionLimits(max_linear_velocity=0.005, max_linear_acceleration=0.05)
INF = math.inf
#: A work frame 3 mm / -2 mm off fsp_base's axis at the home height, tilted 20 mrad about x and 10 mrad about y
#: and turned 0.3 rad; a tool 40 mm above the platform origin, tilted 30 mrad about y.
WORK = (0.003, -0.002, 0.27, 0.02, 0.01, 0.3)
TOOL = (0.0, 0.0, 0.04, 0.0, 0.03, 0.0)
FRAMES = Frames(work=WORK, tool=TOOL)


def _controller(platform, frames=FRAMES, limits=None, **changes) -> Controller:
    settings = ControllerSettings(correction_mode="off", limits=LIMITS, frames=frames,
                                  soft_limits=limits or SoftLimits(), **changes)
    controller = Controller(platform, settings)
    controller.tick(0.0)
    return controller


def _tick_until_rest(controller: Controller, now: float, seconds: float = 20.0, record=None) -> float:
    """Tick every period from ``now`` until the setpoint rests; the time then. ``record(now, result)`` sees
    each tick."""
    end = now + seconds
    while not controller.at_rest():
        now += PERIOD
        assert now < end, "still moving"
        result = controller.tick(now)
        if record is not None:
            record(now, result)
    return now


def _tool_in_work(position, rotation):
    """scipy's tool frame in the work frame of a pivot-frame pose: (position, Rotation)."""
    work = Rotation.from_euler("xyz", WORK[3:])
    tool = Rotation.from_euler("xyz", TOOL[3:])
    return work.inv().apply(np.asarray(position) - WORK[:3]), work.inv() * Rotation.from_matrix(rotation) * tool


def test_a_work_frame_target_is_reached_at_the_frame_transform_of_the_target(platform) -> None:
    controller = _controller(platform)
    q, turn = np.array([0.002, -0.001, 0.003]), Rotation.from_euler("xyz", [0.004, -0.003, 0.01])
    assert controller.accept(controller.plan_target("work", q, turn.as_matrix(), 0.0)) is None
    _tick_until_rest(controller, 0.0)
    # the tool frame at (q, turn) in the work frame: (p_W + R_W q, R_W turn) in fsp_base, by scipy
    work = Rotation.from_euler("xyz", WORK[3:])
    expected_position = np.asarray(WORK[:3]) + work.apply(q)
    expected_tool = work * turn
    reached_tool = Rotation.from_matrix(controller.hold_rotation) * Rotation.from_euler("xyz", TOOL[3:])
    position_error = float(np.linalg.norm(controller.hold_position - expected_position))
    angle_error = float((reached_tool * expected_tool.inv()).magnitude())
    print(f"work-frame target reached within {position_error * 1e9:.3g} nm and {angle_error * 1e9:.3g} nrad")
    assert position_error < 1e-12 and angle_error < 1e-12
    # the command is the core's inverse of the platform origin under it
    origin = origin_poses(controller.hold_position[None], controller.hold_rotation[None], FRAMES.pivot)[0]
    expected = np.atleast_2d(solve_inverse(platform, origin, controller.hold_rotation).commanded_lengths)[0]
    np.testing.assert_allclose(controller.command.lengths, expected, rtol=0, atol=1e-15)
    # and the tool in the work frame is the target, as work_pose gives it
    place, axes = _tool_in_work(controller.hold_position, controller.hold_rotation)
    np.testing.assert_allclose(place, q, atol=1e-15)
    assert (axes * turn.inv()).magnitude() < 1e-12


def test_a_relative_tool_move_of_1_mm_along_z_goes_along_the_tilted_tool_axis(platform) -> None:
    controller = _controller(platform)
    assert controller.accept(controller.plan_target("work", [0.0, 0.0, 0.0], Rotation.from_euler(
        "x", 0.01).as_matrix(), 0.0)) is None
    now = _tick_until_rest(controller, 0.0)
    start_position, start_rotation = controller.hold_position.copy(), controller.hold_rotation.copy()
    positions = []
    assert controller.accept(controller.plan_target("tool", [0.0, 0.0, 0.001], np.eye(3), now)) is None
    _tick_until_rest(controller, now, record=lambda _, result: positions.append(result.position.copy()))
    # the tool's z axis in fsp_base: the platform's rotation times the tool's tilt, by scipy
    axis = (Rotation.from_matrix(start_rotation) * Rotation.from_euler("xyz", TOOL[3:])).apply([0.0, 0.0, 1.0])
    travel = controller.hold_position - start_position
    off_axis = np.linalg.norm(np.cross(np.array(positions) - start_position, axis), axis=1)
    print(f"tool z move: {np.linalg.norm(travel) * 1e6:.6f} um along the tilted axis "
          f"({math.degrees(math.acos(axis[2])):.3f} deg from fsp_base z), at most {np.max(off_axis) * 1e12:.3g} pm off it")
    np.testing.assert_allclose(travel, 0.001 * axis, rtol=0, atol=1e-15)
    assert np.max(off_axis) < 1e-15  # the whole way, not only at the end
    np.testing.assert_allclose(controller.hold_rotation, start_rotation, atol=1e-15)
    assert abs(axis[2] - 1.0) > 1e-4  # the axis really is tilted


def test_a_target_1_um_outside_a_soft_limit_is_refused_naming_it_and_nothing_moves(platform) -> None:
    limits = SoftLimits(work_max=(INF, INF, 0.005, INF, INF, INF))
    controller = _controller(platform, limits=limits)
    held = controller.command
    refusal = controller.accept(controller.plan_target("work", [0.0, 0.0, 0.005 + 1e-6], np.eye(3), PERIOD))
    assert refusal is not None and refusal.category == "soft_limit" and refusal.leg is None
    assert "soft limit: z 0.005001000 m above limits.work_max 0.005000000 m" in refusal.reason
    assert refusal.reason.startswith("at the end of the move")
    print(refusal.reason)
    assert controller.moves == 0 and controller.refused == 1 and controller.state is MotionState.REFUSED
    now = PERIOD
    for _ in range(100):
        now += PERIOD
        result = controller.tick(now)
        assert result.sent is None or np.array_equal(result.sent.lengths, held.lengths)
    # the same check in the CheckPose check and the end judge; 1 µm inside is accepted
    position, rotation = FRAMES.pivot_pose_of_work_target([0.0, 0.0, 0.005 + 1e-6], np.eye(3))
    check = controller.check_poses([(position, rotation)], now)
    assert check.refusal is not None and check.refusal.category == "soft_limit" and check.failing_pose == 0
    assert controller.judge_target(position, rotation, now).category == "soft_limit"
    assert controller.accept(controller.plan_target("work", [0.0, 0.0, 0.005 - 1e-6], np.eye(3), now)) is None


def _stream_twists(controller: Controller, linear, seconds: float, every: float, start: float = 0.0,
                   frame: str = "base", lead: float = 0.005, settle: float = 1.0):
    """Send the twist every ``every`` s for ``seconds`` (each planned ``lead`` s ahead), ticking every period,
    then tick until the setpoint rests; (tick times, pivot positions, commanded lengths, scales, last send)."""
    times, positions, lengths, scales = [], [], [], []
    now, next_send, last_send = start, start, start
    while True:
        now = round(now + PERIOD, 9)
        if now < start + seconds - 1e-9 and now >= next_send - 1e-9:
            planned = controller.plan_twist(frame, linear, [0.0, 0.0, 0.0], now, lead)
            refusal = controller.accept(planned)
            assert refusal is None, refusal
            scales.append(planned.scale)
            next_send, last_send = next_send + every, now
        result = controller.tick(now)
        times.append(now)
        positions.append(result.position.copy())
        lengths.append(controller.command.lengths.copy())
        if now > start + seconds and controller.at_rest():
            break
        assert now < start + seconds + settle, "the dead-man did not stop the twist"
    return np.array(times), np.array(positions), np.array(lengths), np.array(scales), last_send


def test_a_twist_stream_moves_by_its_speed_times_its_time_and_the_dead_man_stops_it(platform) -> None:
    controller = _controller(platform, frames=Frames(), twist_timeout=0.1)
    speed, seconds, every = 0.001, 2.0, 0.05
    times, positions, lengths, scales, last = _stream_twists(controller, [speed, 0.0, 0.0], seconds, every)
    travelled = positions[-1] - positions[0]
    ramp = speed / (PLANNING_MARGIN * LIMITS.max_linear_acceleration)  # s, from rest to the twist and back
    # each twist is held twist_timeout s past its start: from the first to the last one, plus that hold
    expected = speed * (last - times[0] + 0.1)
    stopped = times[np.flatnonzero(np.any(np.abs(np.diff(positions, axis=0)) > 0.0, axis=1))[-1] + 1]
    print(f"twist 1 mm/s sent every 50 ms for 2 s: moved {travelled[0] * 1e3:.6f} mm (expected {expected * 1e3:.6f} mm "
          f"± {speed * ramp * 1e6:.1f} um of ramps), at rest {(stopped - last) * 1e3:.1f} ms after the last twist")
    assert abs(travelled[0] - expected) <= speed * ramp
    np.testing.assert_allclose(travelled[1:], 0.0, atol=1e-15)
    assert np.all(scales == 1.0)
    # the dead-man: at rest within the lead, the hold and the stop after the last twist
    assert stopped - last <= 0.005 + 0.1 + ramp + 2 * PERIOD
    steps = np.max(np.abs(np.diff(lengths, axis=0)), axis=1)
    assert np.max(steps) <= platform.max_leg_velocity * PERIOD * (1 + 1e-9)


@pytest.mark.parametrize("frame", ["base", "work"])
def test_a_twist_toward_a_soft_limit_slows_and_stops_inside_it(platform, frame) -> None:
    bound = 0.0005  # m: x of the tool in the work frame at most 0.5 mm
    limits = SoftLimits(work_max=(bound, INF, INF, INF, INF, INF))
    controller = _controller(platform, limits=limits, twist_timeout=0.1)
    # from the work frame's origin, 2 mm/s along the work frame's x (given in it, or turned into fsp_base)
    assert controller.accept(controller.plan_target("work", [0.0, 0.0, 0.0], np.eye(3), 0.0)) is None
    start = _tick_until_rest(controller, 0.0)
    direction = np.array([1.0, 0.0, 0.0]) if frame == "work" else FRAMES.work_rotation @ [1.0, 0.0, 0.0]
    times, positions, lengths, scales, _ = _stream_twists(
        controller, 0.002 * direction, 1.5, 0.01, start=start, frame=frame)
    rotations = np.broadcast_to(np.eye(3), (len(positions), 3, 3))
    x = FRAMES.tool_pose_in_work(positions, rotations).positions[:, 0]
    print(f"twist 2 mm/s toward x <= 0.5 mm ({frame}): stopped at {x[-1] * 1e6:.3f} um, at most {x.max() * 1e6:.3f} um, "
          f"{np.count_nonzero(scales < 1.0)} of {len(scales)} twists scaled, the last to {scales[-1]:.3g}")
    assert np.all(x <= bound)  # never beyond
    assert bound - x[-1] < 2e-5  # and close: within 20 µm
    assert np.count_nonzero(scales < 1.0) > 0 and scales[-1] < 0.1
    dt = np.diff(times)
    steps = np.max(np.abs(np.diff(lengths, axis=0)), axis=1)
    assert np.all(steps <= platform.max_leg_velocity * dt * (1 + 1e-9))


def test_a_twist_whose_leg_rate_would_exceed_the_limit_is_scaled_and_a_zero_one_stops(platform) -> None:
    controller = _controller(platform, frames=Frames(), limits=None)
    controller.settings = ControllerSettings(
        correction_mode="off", limits=MotionLimits(max_linear_velocity=0.05, max_linear_acceleration=0.5))
    planned = controller.plan_twist("base", [0.0, 0.0, 0.04], [0.0, 0.0, 0.0], PERIOD)
    assert planned.scale < 1.0 and "leg.max_velocity" in planned.limited_by
    print(f"a 40 mm/s twist up: scaled to {planned.scale:.4g} ({planned.limited_by})")
    assert controller.accept(planned) is None
    now = PERIOD
    for _ in range(50):
        now += PERIOD
        controller.tick(now)
    speed = float(np.linalg.norm(controller.setpoint(now)[2]))
    assert speed > 0.0
    stop = controller.plan_twist("base", [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], now)
    assert controller.accept(stop) is None and stop.scale == 1.0
    _tick_until_rest(controller, now)
    assert stop.trajectory.duration <= speed / (PLANNING_MARGIN * 0.5) + 1e-9


def _eased_circle(radius: float, period: float, centre, start_angle: float = 0.0):
    """A circle in the xy plane about ``centre``, one turn in ``period`` s from rest to rest: the angle
    θ(t) = 2π (t/T - sin(2π t/T) / (2π)), so 0.5 Hz on average for T = 2 s; positions and velocities."""
    rate = 2.0 * math.pi / period

    def angle(t):
        return start_angle + rate * t - np.sin(rate * t)

    def position(t):
        t = np.asarray(t, dtype=np.float64)
        a = angle(t)
        return np.asarray(centre) + radius * np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=-1)

    def velocity(t):
        t = np.asarray(t, dtype=np.float64)
        a, da = angle(t), rate * (1.0 - np.cos(rate * t))
        return radius * da[..., None] * np.stack([-np.sin(a), np.cos(a), np.zeros_like(a)], axis=-1)

    return position, velocity


@pytest.mark.parametrize("given_velocities", [True, False])
def test_a_circle_as_a_timed_trajectory_is_followed_within_1_um(platform, given_velocities) -> None:
    controller = _controller(platform)
    # the tool at the work frame's origin; the circle of 0.5 mm in the work frame's xy plane through it
    assert controller.accept(controller.plan_target("work", [0.0, 0.0, 0.0], np.eye(3), 0.0)) is None
    now = _tick_until_rest(controller, 0.0)
    radius, period = 0.5e-3, 2.0
    circle, velocity = _eased_circle(radius, period, [-radius, 0.0, 0.0])
    times = np.arange(1, 101) * period / 100  # a waypoint every 20 ms
    rotations = np.broadcast_to(np.eye(3), (len(times), 3, 3))
    planned = controller.plan_trajectory(
        "work", times, circle(times), rotations, now,
        velocities=velocity(times) if given_velocities else None,
        angular_velocities=np.zeros((len(times), 3)) if given_velocities else None)
    assert controller.accept(planned) is None, planned
    start = planned.start
    stamps, places = [], []

    def record(when, result):
        stamps.append(when)
        places.append(FRAMES.tool_pose_in_work(result.position, result.rotation).positions)

    _tick_until_rest(controller, now, record=record)
    stamps, places = np.array(stamps), np.array(places)
    error = np.linalg.norm(places - circle(np.clip(stamps - start, 0.0, period)), axis=1)
    print(f"0.5 mm circle at 0.5 Hz, a waypoint every 20 ms, velocities {'given' if given_velocities else 'chosen'}: "
          f"max setpoint error {np.max(error) * 1e9:.3f} nm over {len(stamps)} ticks")
    assert np.max(error) < 1e-6
    assert controller.moves == 2 and controller.time_lost == 0.0


def test_a_trajectory_crossing_the_stroke_is_refused_whole_and_nothing_moves(platform) -> None:
    home_leg = float(np.atleast_2d(solve_inverse(platform, platform.home_position, np.eye(3)).lengths)[0, 0])
    short = platform.replace(max_length=home_leg + 0.001)  # 1 mm of stroke above home
    controller = _controller(short, frames=Frames())
    held = controller.command
    times = np.arange(1, 31) * 0.1  # 3 mm up over 3 s, through the end of the stroke
    positions = short.home_position + np.outer(times / times[-1], [0.0, 0.0, 0.003])
    planned = controller.plan_trajectory("base", times, positions, np.broadcast_to(np.eye(3), (30, 3, 3)), PERIOD)
    refusal = controller.accept(planned)
    assert refusal is not None and refusal.category == "stroke"
    assert refusal.reason.startswith("trajectory refused before waypoint ") and "outside the stroke" in refusal.reason
    print(refusal.reason)
    assert 0.0 < refusal.time < times[-1]
    assert controller.moves == 0 and controller.refused == 1
    now = PERIOD
    for _ in range(100):
        now += PERIOD
        result = controller.tick(now)
        assert result.sent is None or np.array_equal(result.sent.lengths, held.lengths)


def test_speed_scale_stretches_a_trajectory_and_slows_a_move(platform) -> None:
    controller = _controller(platform, frames=Frames(), speed_scale=0.5)
    times = np.array([1.0, 2.0])
    positions = platform.home_position + np.array([[0.001, 0.0, 0.0], [0.002, 0.0, 0.0]])
    planned = controller.plan_trajectory("base", times, positions, np.broadcast_to(np.eye(3), (2, 3, 3)), 0.0)
    assert planned.trajectory.duration == pytest.approx(4.0, abs=1e-12)
    fast = _controller(platform, frames=Frames())
    target = platform.home_position + [0.004, 0.0, 0.0]
    ratio = (controller.plan_move(target, np.eye(3), 0.0).trajectory.duration
             / fast.plan_move(target, np.eye(3), 0.0).trajectory.duration)
    assert ratio == pytest.approx(2.0, rel=1e-9)
    assert controller.plan_move(target, np.eye(3), 0.0, speed_scale=0.0).category == "speed_scale"


def test_a_move_planned_before_the_frames_changed_is_refused_with_the_reason(platform) -> None:
    controller = _controller(platform)
    planned = controller.plan_target("work", [0.0, 0.0, 0.001], np.eye(3), 0.0)
    controller.configure(platform, ControllerSettings(correction_mode="off", limits=LIMITS,
                                                      frames=Frames(work=(0.0,) * 6, tool=TOOL)))
    refusal = controller.accept(planned)
    assert refusal is not None and "frames or soft limits changed" in refusal.reason
    # other settings keep what was planned
    controller = _controller(platform)
    planned = controller.plan_target("work", [0.0, 0.0, 0.001], np.eye(3), 0.0)
    controller.configure(platform, ControllerSettings(correction_mode="off", limits=LIMITS, frames=FRAMES, hold_rate=20.0))
    assert controller.accept(planned) is None


def test_malformed_trajectories_and_twists_are_refused_with_the_reason(platform) -> None:
    controller = _controller(platform)
    eye = np.eye(3)
    for times, positions, rotations, message in (
        ([], np.zeros((0, 3)), np.zeros((0, 3, 3)), "at least one waypoint"),
        ([1.0, 0.5], np.zeros((2, 3)), [eye, eye], "must increase strictly"),
        ([1.0], [[0.0, 0.0, math.nan]], [eye], "positions must be finite"),
        ([1.0], [[0.0, 0.0]], [eye], r"positions must have shape \(1, 3\)"),
        ([1.0], [[0.0, 0.0, 0.0]], [2 * eye], "not a rotation matrix"),
        ([1000.0], [[0.0, 0.0, 0.0]], [eye], "longer than motion.max_duration"),
    ):
        refusal = controller.plan_trajectory("work", times, positions, rotations, 0.0)
        assert refusal.category == "trajectory" and refusal.reason.startswith("trajectory refused: "), refusal
        assert __import__("re").search(message, refusal.reason), refusal.reason
    refusal = controller.plan_twist("tool", [0.0, math.inf, 0.0], [0.0, 0.0, 0.0], 0.0)
    assert refusal.category == "twist" and "linear must be finite" in refusal.reason
    refusal = controller.plan_target("sideways", [0.0, 0.0, 0.0], eye, 0.0)
    assert refusal.category == "target" and "must be one of" in refusal.reason
