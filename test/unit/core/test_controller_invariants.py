"""What the controller guarantees whatever its inputs do: bounded planning, no command step beyond the
leg-velocity limit (refused ticks, parameter and geometry changes), feedback stamped ahead of the clock
refused, and a correction that forgets a burst of bad feedback.

Every reference is computed here: the statics from :func:`solve_inverse` of the pose the test chose,
the plant's lengths from the compression ``f / k`` of a payload the test adds.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fsp_ros.core.command import Command
from fsp_ros.core.controller import Controller, Feedback, MotionState
from fsp_ros.core.controller_settings import ControllerSettings
from fsp_ros.core.kinematics import solve_inverse
from fsp_ros.core.motion import MotionLimits

PERIOD = 1e-3  # s, ControllerSettings' default control rate


def _run(controller: Controller, start: float, seconds: float, before_tick=None) -> list[tuple[float, Command]]:
    """Tick every control period from ``start``; the commands sent, with their times."""
    sent = []
    for k in range(round(seconds / PERIOD)):
        now = start + k * PERIOD
        if before_tick is not None:
            before_tick(now)
        result = controller.tick(now)
        if result is not None and result.sent is not None:
            sent.append((now, result.sent))
    return sent


def _assert_within_speed(platform, sent: list[tuple[float, Command]], max_catch_up: int = 5) -> float:
    """No leg steps faster than leg.max_velocity between two sent commands; the largest step (m)."""
    times = np.array([t for t, _ in sent])
    lengths = np.array([c.lengths for _, c in sent])
    steps = np.max(np.abs(np.diff(lengths, axis=0)), axis=1)
    allowed = platform.max_leg_velocity * np.minimum(np.diff(times), max_catch_up * PERIOD)
    assert np.all(steps <= allowed * (1 + 1e-9)), f"step {np.max(steps / allowed):.3g} x the limit"
    return float(np.max(steps))


def test_a_move_too_slow_to_plan_is_refused_by_its_duration_not_sampled(platform) -> None:
    crawling = MotionLimits(max_linear_velocity=1e-9, max_angular_velocity=1e-9)
    controller = Controller(platform, ControllerSettings(limits=crawling))
    refusal = controller.request(platform.home_position + [0.010, 0.0, 0.0], np.eye(3), 0.0)
    assert refusal is not None and refusal.category == "duration"
    assert "longer than motion.max_duration 300 s" in refusal.reason
    assert controller.pending is None and controller.refused == 1


def test_refused_ticks_under_a_saturating_load_hold_the_move_and_never_jump_it(platform) -> None:
    controller = Controller(platform, ControllerSettings(correction_mode="off"))
    target = platform.home_position + [0.004, 0.0, 0.0]
    assert controller.request(target, np.eye(3), 0.0) is None
    planned = controller.pending.start + controller.pending.trajectory.duration
    crushing = np.array([0.0, 0.0, -2000.0, 0.0, 0.0, 0.0])  # N: beyond F_max on every leg
    ended = []

    def load(now: float) -> None:
        controller.set_disturbance(crushing if 0.3 <= now < 0.6 else np.zeros(6), now)
        if controller.state is MotionState.HOLDING and not ended:
            ended.append(now)

    sent = _run(controller, 0.0, 2.0, load)
    assert 290 <= controller.tick_refusals <= 310  # the 0.3 s of the load, tick by tick
    _assert_within_speed(platform, sent)
    # the move's clock stood still while refused: it ends 0.3 s later than planned, at the target
    assert ended and planned + 0.3 - 2 * PERIOD <= ended[0] <= planned + 0.3 + 2 * PERIOD
    np.testing.assert_allclose(sent[-1][1].lengths, solve_inverse(platform, target, np.eye(3)).commanded_lengths,
                               atol=1e-15)


@pytest.mark.parametrize("change", ["hinges", "deadband", "gain"])
def test_a_run_time_change_under_a_held_command_is_ramped_within_the_speed_limit(platform, change) -> None:
    settings = ControllerSettings(correction_mode="off")
    controller = Controller(platform, settings)
    assert controller.request(platform.home_position + [0.001, 0.0, 0.0], np.eye(3), 0.0) is None
    sent = _run(controller, 0.0, 0.6)
    assert controller.state is MotionState.HOLDING
    if change == "hinges":
        controller.configure(platform.replace(platform_hinges=platform.platform_hinges * 1.003), settings)
    elif change == "deadband":
        controller.configure(platform, dataclasses.replace(settings, command_deadband=1e-3))
    else:
        controller.configure(platform, dataclasses.replace(settings, correction_mode="integral", gain=1e6))
    sent += _run(controller, 0.6, 0.3)
    _assert_within_speed(controller.platform, sent)


def test_one_feedback_stamped_far_ahead_is_refused_and_the_correction_goes_on(platform) -> None:
    settings = ControllerSettings()
    controller = Controller(platform, settings)
    target = platform.home_position + [0.0005, 0.0, 0.0]
    assert controller.request(target, np.eye(3), 0.0) is None
    extra = solve_inverse(platform, target, np.eye(3), [0.0, 0.0, -30 * 9.8, 0.0, 0.0, 0.0]).forces  # 30 kg more
    model = solve_inverse(platform, target, np.eye(3)).forces
    outcomes = []

    def feedback(now: float) -> None:
        command = controller.command
        if command is None:
            return
        measured = command.lengths - extra / platform.stiffness  # the true payload compresses the stacks
        if round(now / PERIOD) == 700:
            outcomes.append(controller.on_feedback(measured, now + 1000.0, now))
        outcomes.append(controller.on_feedback(measured, now, now))

    _run(controller, 0.0, 2.0, feedback)
    assert outcomes.count(Feedback.AHEAD) == 1 and controller.feedback_ahead == 1
    assert outcomes[-200:] == [Feedback.USED] * 200  # every later sample is used
    needed = (extra - model) / platform.stiffness  # what the model misses of the payload, m per leg
    np.testing.assert_allclose(controller.correction, needed, rtol=0, atol=1e-11)


@pytest.mark.parametrize("burst", ["bias", "noise"])
def test_the_correction_forgets_a_burst_of_bad_feedback(platform, burst) -> None:
    """1 s of feedback 0.1 mm off (a bias on every leg, or noise), then sane feedback of the model's
    plant (which needs no correction): the correction leaves its limit and returns to zero.

    A bias holds every leg at the limit, so the command does not change and every sample of the
    burst is integrated under that one command; with an unbounded mean the sane samples after it
    would take 500 s to outweigh the burst (1000 samples of 1e-4 m against 2e-7 m each)."""
    settings = ControllerSettings(correction_limit=2e-7)
    controller = Controller(platform, settings)
    target = platform.home_position + [0.0005, 0.0, 0.0]
    assert controller.request(target, np.eye(3), 0.0) is None
    rng = np.random.default_rng(5)
    recovered_at = []
    at_limit = []

    def feedback(now: float) -> None:
        command = controller.command
        if command is None:
            return
        bad = 0.8 <= now < 1.8
        offset = (np.full(6, 1e-4) if burst == "bias" else rng.normal(0.0, 1e-4, 6)) if bad else 0.0
        exact = command.lengths - command.forces / platform.stiffness  # the model's plant: ℓ + c reached
        controller.on_feedback(exact - offset, now, now)
        if bad:
            at_limit.append(bool(np.all(controller.at_limit())))
        elif now >= 1.8 and not recovered_at and np.max(np.abs(controller.correction)) < 1e-12:
            recovered_at.append(now)

    _run(controller, 0.0, 3.0, feedback)
    if burst == "bias":
        assert all(at_limit[50:])  # the burst held every leg at the limit
    assert recovered_at, f"correction still {controller.correction} after the burst"
    # one step's memory: ln(1e-4 / 2e-7) / 0.049 ~ 130 samples to leave the limit, then gain 50/s at
    # 1 kHz (alpha 0.05) takes 200 nm below 1 pm in ln(2e5) / 0.05 ~ 244 samples
    assert recovered_at[0] - 1.8 < 1.0


def test_legs_that_lag_behind_a_move_do_not_wind_the_correction_up(platform) -> None:
    """A 10 ms actuator lag: the legs trail the setpoint at the end of the move. Fed to the
    integrator at once, that trail winds the correction up until ticks saturate and are refused;
    waiting correction.settle_time (50 ms, five time constants) lets the legs arrive first."""
    from fsp_ros.core.plant import PlantMismatch
    from fsp_ros.core.simulation import HoldScenario, simulate_hold

    lagging = PlantMismatch(actuator_time_constant=0.01)
    scenario = HoldScenario(duration=1.0)
    eager = simulate_hold(platform, lagging, ControllerSettings(settle_time=0.0), scenario)
    patient = simulate_hold(platform, lagging, ControllerSettings(), scenario)
    assert eager.refused_ticks > 0  # the wound-up correction saturated commands
    assert patient.refused_ticks == 0
    assert np.max(np.abs(patient.correction)) < 1e-12 and patient.position_rms < 1e-14
