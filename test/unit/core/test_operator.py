"""The operator's commands in the core controller: the home pose held from the start, halt within the
stopping distance, stop, disable, the following-error fault and its clearing, on target after the
dwell, a speed scale. Distances are checked against the closed form ``v² / (2a)`` of the limits the
test sets, commands against :func:`solve_inverse` of poses the test computes."""

from __future__ import annotations

import numpy as np
import pytest

from fsp_ros.core.controller import Controller, MotionState
from fsp_ros.core.controller_settings import ControllerSettings
from fsp_ros.core.kinematics import solve_inverse
from fsp_ros.core.motion import MotionLimits
from fsp_ros.core.supervision import FollowingErrorLimits, OnTargetWindow

PERIOD = 1e-3  # s
LIMITS = MotionLimits(max_linear_velocity=0.005, max_linear_acceleration=0.05)


def _controller(platform, **changes) -> Controller:
    return Controller(platform, ControllerSettings(correction_mode="off", limits=LIMITS, **changes))


def _tick_until(controller: Controller, start: float, condition, seconds: float = 10.0, feedback=None) -> float:
    """Tick every period from ``start`` until ``condition()``; the time then. ``feedback(now)`` gives
    measured lengths fed after each tick (None: none)."""
    now = start
    while not condition():
        now += PERIOD
        assert now < start + seconds, "condition not reached in time"
        controller.tick(now)
        if feedback is not None:
            controller.on_feedback(feedback(now), now, now)
    return now


def _exact(controller: Controller):
    """Feedback of a plant that reaches every command exactly: the geometric lengths in force."""
    return lambda now: controller.command.geometric_lengths


def test_the_home_pose_is_held_and_sent_from_the_first_tick(platform) -> None:
    controller = _controller(platform)
    result = controller.tick(0.0)
    assert result.sent is not None and controller.state is MotionState.HOLDING
    home = solve_inverse(platform, platform.home_position, np.eye(3))
    np.testing.assert_allclose(result.sent.lengths, home.commanded_lengths[0], atol=1e-15)


def test_halt_stops_within_the_stopping_distance_of_where_it_was_called(platform) -> None:
    controller = _controller(platform)
    start = platform.home_position
    assert controller.request(start + [0.01, 0.0, 0.0], np.eye(3), 0.0) is None
    positions, lengths = [], []

    def record(now: float) -> None:
        result = controller.tick(now)
        positions.append(result.position.copy())
        lengths.append(controller.command.lengths.copy())  # the command in force

    now = 0.0
    while now < 1.5:  # cruising at 5 mm/s after 0.1 s of acceleration
        now += PERIOD
        record(now)
    called_at = controller.setpoint(now)[0]
    speed = float(np.linalg.norm(controller.setpoint(now)[2]))
    assert speed == pytest.approx(LIMITS.max_linear_velocity, rel=0.02)
    controller.halt(now)
    while not controller.at_rest():
        now += PERIOD
        record(now)
    travelled = float(np.linalg.norm(controller.hold_position - called_at))
    bound = speed**2 / (2 * LIMITS.max_linear_acceleration) + speed * PERIOD
    print(f"halt at {speed * 1e3:.3f} mm/s: stopped after {travelled * 1e6:.1f} um, bound {bound * 1e6:.1f} um")
    assert 0.9 * (bound - speed * PERIOD) <= travelled <= bound
    direction = np.diff(np.array(positions), axis=0)
    assert np.all(direction[:, 0] >= -1e-15)  # never back: straight on to rest
    steps = np.max(np.abs(np.diff(np.array(lengths), axis=0)), axis=1)
    assert np.max(steps) <= platform.max_leg_velocity * PERIOD * (1 + 1e-9)
    velocity = np.diff(np.array(positions)[:, 0]) / PERIOD
    assert np.max(np.abs(np.diff(velocity)) / PERIOD) <= LIMITS.max_linear_acceleration * 1.05
    assert controller.state is MotionState.HOLDING


def test_a_plan_made_before_a_halt_is_refused_and_a_new_target_moves(platform) -> None:
    controller = _controller(platform)
    controller.tick(0.0)
    target = platform.home_position + [0.0, 0.002, 0.0]
    planned = controller.plan_move(target, np.eye(3), 0.0)
    controller.halt(0.0)
    refusal = controller.accept(planned)
    assert refusal is not None and refusal.category == "halted"
    assert controller.request(target, np.eye(3), 0.001) is None


def test_stop_holds_the_last_ticks_setpoint(platform) -> None:
    controller = _controller(platform)
    assert controller.request(platform.home_position + [0.005, 0.0, 0.0], np.eye(3), 0.0) is None
    now = _tick_until(controller, 0.0, lambda: controller.move_clock > 0.3)
    held = controller.setpoint(now)[0].copy()
    controller.stop(now)
    assert controller.at_rest() and controller.state is MotionState.HOLDING
    for _ in range(20):
        now += PERIOD
        np.testing.assert_array_equal(controller.tick(now).position, held)


def test_disabled_refuses_moves_until_enabled(platform) -> None:
    controller = _controller(platform)
    controller.tick(0.0)
    controller.set_enabled(False, 0.0)
    refusal = controller.request(platform.home_position + [0.001, 0.0, 0.0], np.eye(3), 0.001)
    assert refusal is not None and refusal.category == "disabled" and controller.pending is None
    controller.set_enabled(True, 0.002)
    assert controller.request(platform.home_position + [0.001, 0.0, 0.0], np.eye(3), 0.002) is None


def test_frozen_feedback_trips_the_following_error_halts_and_refuses_until_cleared(platform) -> None:
    limits = FollowingErrorLimits(limit=1e-4, leg_limit=2e-5, duration=0.05)
    controller = _controller(platform, following=limits)
    controller.tick(0.0)
    frozen = controller.command.geometric_lengths.copy()  # the sensor stops at the home lengths
    assert controller.request(platform.home_position + [0.0, 0.0, 0.003], np.eye(3), 0.0) is None
    over_since = []

    def feedback(now: float):
        if np.max(np.abs(controller.command.geometric_lengths - frozen)) > limits.leg_limit and not over_since:
            over_since.append(now)
        return frozen

    tripped_at = _tick_until(controller, 0.0, lambda: bool(controller.following.fault), feedback=feedback)
    # trips one duration after the error first exceeded the limit (a sample every period)
    assert tripped_at - over_since[0] == pytest.approx(limits.duration, abs=2 * PERIOD)
    assert "leg" in controller.following.fault and "following_error.leg_limit" in controller.following.fault
    _tick_until(controller, tripped_at, controller.at_rest)  # halted: decelerated to rest
    refusal = controller.request(platform.home_position, np.eye(3), tripped_at + 1.0)
    assert refusal is not None and refusal.category == "fault" and "clear_fault" in refusal.reason
    assert controller.clear_fault() and not controller.following.fault
    assert controller.request(platform.home_position, np.eye(3), tripped_at + 1.0) is None


def test_on_target_after_the_dwell_at_rest_never_while_moving(platform) -> None:
    window = OnTargetWindow(position_window=1e-9, orientation_window=1e-8, dwell=0.02, timeout=1.0)
    controller = _controller(platform, on_target=window)
    controller.tick(0.0)
    assert controller.request(platform.home_position + [0.001, 0.0, 0.0], np.eye(3), 0.0) is None
    seen_moving = []

    def feedback(now: float):
        seen_moving.append(controller.on_target() and not controller.at_rest())
        return controller.command.geometric_lengths

    rested = _tick_until(controller, 0.0, controller.at_rest, feedback=feedback)
    on_target = _tick_until(controller, rested, controller.on_target, feedback=feedback)
    assert not any(seen_moving)
    assert window.dwell - PERIOD <= on_target - rested <= window.dwell + 3 * PERIOD
    # an estimate off by more than the window takes it away (estimates take over from the leg errors)
    setpoint = controller.hold_position
    assert controller.on_estimate(setpoint + [2e-9, 0.0, 0.0], np.eye(3), on_target, on_target)
    assert not controller.on_target()


def test_a_speed_scale_stretches_the_move_in_time(platform) -> None:
    durations = []
    for scale in (1.0, 0.5):
        controller = _controller(platform)
        planned = controller.plan_move(platform.home_position + [0.002, 0.001, 0.0], np.eye(3), 0.0, speed_scale=scale)
        durations.append(planned.trajectory.duration)
    assert durations[1] / durations[0] == pytest.approx(2.0, rel=0.01)
