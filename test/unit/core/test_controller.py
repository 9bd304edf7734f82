"""The controller against a core-level plant: command history, the correction (convergence,
limit, freeze, tied to the feedback interval), what a tick sends (deadband, hold rate) and that
feedback is matched with what was sent, the load estimate against the statics, and the settings
from ik_node's parameters."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fsp_ros.core.command import Command, Refusal
from fsp_ros.core.command_history import CommandHistory
from fsp_ros.core.controller import Controller, MotionState
from fsp_ros.core.controller_settings import CONTROLLER_PARAMETERS, ControllerSettings
from fsp_ros.core.errors import ConfigError
from fsp_ros.core.kinematics import solve_inverse
from fsp_ros.core.load_estimate import estimate_load
from fsp_ros.core.motion import MotionLimits
from fsp_ros.core.plant import reach
from fsp_ros.core.platform import default_config_path, node_parameters

TARGET = np.array([0.002, -0.001, 0.272])
TARGET_ROTATION = Rotation.from_euler("xyz", [0.01, 0.0, 0.02]).as_matrix()
NOISE = 1e-9  # m


def _settings(**changes) -> ControllerSettings:
    """ik_node's defaults with ``changes``."""
    return ControllerSettings(**changes)


def _run(controller, plant, seconds, feedback_period=0.01, latency=0.003, noise=NOISE, start=0.0, seed=0):
    """Tick at 1 kHz; the plant settles at the command in force (the last one sent) when it is sampled,
    feedback arrives late and noisy."""
    rng = np.random.default_rng(seed)
    pending, pose, errors = [], None, []
    ticks = round(seconds * 1000)
    for k in range(ticks):
        now = start + k * 1e-3
        controller.tick(now)
        if k % round(feedback_period * 1000) == 0:
            command = controller.command
            state = reach(plant, command.lengths, None, initial=pose)
            pose = state.poses[0]
            pending.append((now + latency, state.lengths[0] + rng.normal(0.0, noise, 6), now))
            errors.append(state.lengths[0] - command.geometric_lengths)
        while pending and pending[0][0] <= now:
            _, measured, stamp = pending.pop(0)
            controller.on_feedback(measured, stamp, now)
    return np.array(errors)


def _mismatched(platform):
    return platform.replace(elastic_modulus=platform.elastic_modulus * 0.8, mass=platform.mass + 3.0,
                            com=np.array([0.004, -0.002, 0.01]))


def test_history_gives_the_command_in_force_at_a_stamp() -> None:
    history = CommandHistory(capacity=8)
    for k in range(20):
        history.append(float(k), np.full(6, k), np.full(6, k + 0.5), np.zeros(6), np.eye(6), np.zeros(6), np.zeros(3),
                       np.eye(3))
    assert history.in_force(19.7) is not None and history.commanded[history.in_force(19.7)][0] == 19.5
    assert history.commanded[history.in_force(15.0)][0] == 15.5
    assert history.commanded[history.in_force(12.999)][0] == 12.5
    assert history.in_force(11.5) is None  # older than the 8 kept


def test_the_correction_holds_a_mismatched_plant_to_the_noise_and_off_misses(platform) -> None:
    plant = _mismatched(platform)
    misses = {}
    for mode in ("integral", "off"):
        controller = Controller(platform, _settings(correction_mode=mode))
        assert controller.request(TARGET, TARGET_ROTATION, 0.0) is None
        errors = _run(controller, plant, 1.5)
        misses[mode] = np.max(np.abs(errors[-30:]))
    assert misses["integral"] < 3 * NOISE * 1.5  # within the noise (max of 180 draws of 1 nm)
    assert misses["off"] > 10e-9  # the model alone misses by tens of nanometres
    print(f"mismatched plant: integral {misses['integral'] * 1e9:.2f} nm, off {misses['off'] * 1e9:.1f} nm")


def test_an_exact_model_needs_no_correction(platform) -> None:
    controller = Controller(platform, _settings())
    controller.request(TARGET, TARGET_ROTATION, 0.0)
    errors = _run(controller, platform, 0.5, noise=0.0)
    assert np.max(np.abs(errors)) < 1e-12
    assert np.max(np.abs(controller.correction)) < 1e-12


def test_the_step_per_sample_is_tied_to_the_feedback_interval(platform) -> None:
    # gain 500/s with feedback every 10 ms: g Δt = 5 would diverge; the step is capped at 1
    controller = Controller(platform, _settings(gain=500.0))
    controller.request(TARGET, TARGET_ROTATION, 0.0)
    errors = _run(controller, _mismatched(platform), 1.0, feedback_period=0.01, latency=0.0, noise=0.0)
    assert np.max(np.abs(errors[-10:])) < 1e-12


def test_the_correction_is_held_at_its_limit(platform) -> None:
    controller = Controller(platform, _settings(correction_limit=5e-9))
    controller.request(TARGET, TARGET_ROTATION, 0.0)
    _run(controller, _mismatched(platform), 1.0, noise=0.0)
    assert np.max(np.abs(controller.correction)) == pytest.approx(5e-9)
    assert np.any(controller.at_limit())


def test_without_feedback_the_correction_is_frozen(platform) -> None:
    controller = Controller(platform, _settings())
    controller.request(TARGET, TARGET_ROTATION, 0.0)
    _run(controller, _mismatched(platform), 0.5, noise=0.0)
    held = controller.correction.copy()
    assert not controller.correction_frozen(0.5)
    for k in range(300):  # no feedback: ticks keep commanding with the held correction
        result = controller.tick(0.5 + k * 1e-3)
    assert controller.correction_frozen(0.8)
    np.testing.assert_array_equal(controller.correction, held)
    np.testing.assert_allclose(result.verdict.compression - solve_inverse(
        platform, TARGET, TARGET_ROTATION).compression, held, atol=1e-18)


def test_the_load_estimate_is_the_statics_of_the_measured_compression(platform) -> None:
    payload = platform.replace(mass=platform.mass + 5.0, com=np.array([0.006, -0.003, 0.02]))
    controller = Controller(platform, _settings(correction_mode="off", estimate_time_constant=0.0))
    controller.request(TARGET, TARGET_ROTATION, 0.0)
    _run(controller, payload, 1.5, noise=0.0)
    estimate = controller.estimate
    assert estimate.mass == pytest.approx(payload.mass, rel=1e-6)
    # the horizontal CoM offset of the true payload, in fsp_base axes
    np.testing.assert_allclose(estimate.com_offset, (TARGET_ROTATION @ payload.com)[:2], atol=1e-6)
    # equilibrium: the legs' forces balance the estimated wrench
    true = solve_inverse(payload, TARGET, TARGET_ROTATION)
    np.testing.assert_allclose(estimate.wrench, true.external_wrench, rtol=1e-5, atol=1e-4)


def test_estimate_load_inverts_the_statics(platform) -> None:
    solution = solve_inverse(platform, TARGET, TARGET_ROTATION, np.array([3.0, -2.0, -40.0, 0.5, 0.2, -0.1]))
    estimate = estimate_load(platform, solution.jacobian, solution.lengths + solution.compression, solution.lengths)
    # float64 rounding of L - ℓ (1e-17 m of 4e-8 m) is the only difference
    np.testing.assert_allclose(estimate.wrench, solution.external_wrench, rtol=1e-9, atol=1e-6)


def test_a_refused_target_leaves_the_move_going(platform) -> None:
    controller = Controller(platform, _settings())
    assert controller.request(TARGET, TARGET_ROTATION, 0.0) is None
    for k in range(200):
        controller.tick(k * 1e-3)
    far = platform.home_position + [0.0, 0.0, 0.2]  # outside the stroke
    refusal = controller.request(far, np.eye(3), 0.2)
    assert refusal is not None and refusal.category == "stroke"
    assert controller.state is MotionState.MOVING and controller.refused == 1
    np.testing.assert_allclose(controller.trajectory.target_position, TARGET)


def test_late_ticks_catch_up_within_their_bound_and_a_new_target_mid_move_needs_no_jump(platform) -> None:
    settings = _settings(correction_mode="off")
    controller = Controller(platform, settings)
    assert controller.request(platform.home_position + [0.008, 0.0, 0.0], np.eye(3), 0.0, lead=0.005) is None
    rng = np.random.default_rng(3)
    now, times, commands, requested = 0.0, [], [], False
    while controller.state is not MotionState.HOLDING or not requested:
        now += 1e-3 if rng.random() < 0.9 else 0.025  # one tick in ten comes 25 ms late
        result = controller.tick(now)
        if result is not None and result.sent is not None:
            times.append(now)
            commands.append(result.sent.lengths)
        if not requested and now > 0.8:
            assert controller.request(platform.home_position + [0.0, 0.006, 0.003], TARGET_ROTATION, now, lead=0.01) is None
            requested = True
    steps = np.max(np.abs(np.diff(np.array(commands), axis=0)), axis=1)
    allowed = platform.max_leg_velocity * np.minimum(np.diff(times), settings.max_catch_up * 1e-3)
    assert np.all(steps <= allowed * 1.01), np.max(steps / allowed)
    assert np.max(steps) > platform.max_leg_velocity * 1e-3 * 1.5  # a late tick did catch up
    np.testing.assert_allclose(commands[-1], solve_inverse(platform, platform.home_position + [0.0, 0.006, 0.003],
                                                           TARGET_ROTATION).commanded_lengths, atol=1e-15)


@pytest.mark.parametrize(("late_by", "slower_by"), [(3e-3, 0.0), (12e-3, 8e-3)])
def test_a_move_keeps_its_planned_time_under_lateness_the_catch_up_covers(platform, late_by, slower_by) -> None:
    """Every tenth tick late by ``late_by`` s: within max_catch_up (5 ms) the move ends on time; beyond
    it the move is longer by what each late interval exceeds 5 periods by (``slower_by`` each)."""
    controller = Controller(platform, _settings(correction_mode="off"))
    assert controller.request(platform.home_position + [0.002, 0.0, 0.0], np.eye(3), 0.0, lead=0.005) is None
    planned = 0.005 + controller.pending.trajectory.duration
    now, tick, lost = 0.0, 0, 0.0
    while controller.state is not MotionState.HOLDING:
        tick += 1
        late = tick % 10 == 0
        now += 1e-3 + (late_by if late else 0.0)
        if late and controller.state is MotionState.MOVING:
            lost += slower_by
        controller.tick(now)
    assert planned + lost - 1e-3 <= now <= planned + lost + late_by + 1e-3


def test_a_stream_of_targets_faster_than_the_lead_still_moves(platform) -> None:
    controller = Controller(platform, _settings(correction_mode="off"))
    lead, started = 0.005, None
    for k in range(200):  # a new target every 1 ms tick, each 10 nm further along x
        now = k * 1e-3
        target = TARGET + np.array([1e-8 * k, 0.0, 0.0])
        assert controller.request(target, TARGET_ROTATION, now, lead) is None
        controller.tick(now + 5e-4)
        if started is None and controller.state is MotionState.MOVING:
            started = now
    assert started is not None and started <= lead + 1e-3, f"the first move started at {started}"
    position, _, _, _ = controller.setpoint(0.2)
    assert np.linalg.norm(position - TARGET) > 1e-7  # the setpoint went towards the stream's targets


def test_the_correction_is_held_while_the_setpoint_moves_and_the_legs_settle(platform) -> None:
    controller = Controller(platform, _settings())
    assert controller.request(TARGET + np.array([0.002, 0.0, 0.0]), TARGET_ROTATION, 0.0) is None
    now, lagging = 0.0, None
    for k in range(50):  # 50 ms into a 2 mm move: the legs lag 1 µm behind the setpoint
        now = k * 1e-3
        result = controller.tick(now)
        assert result is not None and controller.state is MotionState.MOVING
        lagging = result.verdict.geometric_lengths - 1e-6
        controller.on_feedback(lagging, now, now)
    assert np.all(controller.correction == 0.0)
    while controller.state is MotionState.MOVING:
        now += 1e-3
        result = controller.tick(now)
    controller.on_feedback(result.verdict.geometric_lengths - 1e-9, now, now)  # holding: 1 nm short
    assert np.all(controller.correction == 0.0)  # within correction.settle_time of the move's end: the legs lag
    now += controller.settings.settle_time
    result = controller.tick(now)
    controller.on_feedback(result.verdict.geometric_lengths - 1e-9, now, now)  # settled: 1 nm short
    assert np.all(controller.correction > 0.0) and np.all(controller.correction <= 1.001e-9)


def _hold(controller: Controller, scale: np.ndarray, seconds: float, start: float, latency: int = 1):
    """Tick at 1 kHz from ``start`` (s) against legs whose stacks are ``scale`` times the model's stiffness,
    sampled every tick and fed back ``latency`` ticks late: ``ℓ_m = L - f / (s k)`` of the command sent
    last, f the model's statics at the target (computed here; the hold's forces). Returns the sent
    commands as (time, command) and the feedback as (stamp, measured)."""
    forces = solve_inverse(controller.platform, TARGET, TARGET_ROTATION).forces
    sent: list[tuple[float, Command]] = []
    feedback: list[tuple[float, np.ndarray]] = []
    in_force = controller.command  # the command at the plant when the hold starts
    for k in range(round(seconds * 1000)):
        now = start + k * 1e-3
        if k >= latency:
            stamp, measured = feedback[k - latency]
            controller.on_feedback(measured, stamp, now)
        result = controller.tick(now)
        if result.sent is not None:
            in_force = result.sent
            sent.append((now, in_force))
        feedback.append((now, in_force.lengths - forces / (scale * controller.platform.stiffness)))
    return sent, feedback


def _history(controller: Controller) -> tuple[np.ndarray, np.ndarray]:
    """Times (s) and commanded lengths (m) the history keeps, oldest first."""
    history = controller.history
    order = np.arange(max(0, history.count - history.capacity), history.count) % history.capacity
    return history.times[order], history.commanded[order]


def _distinct(sent: list[tuple[float, Command]]) -> list[tuple[float, Command]]:
    """The sends of a new command (a re-send of the one in force is not a new one)."""
    return [(time, command) for i, (time, command) in enumerate(sent) if i == 0 or command is not sent[i - 1][1]]


def test_a_command_is_sent_beyond_the_deadband_or_at_the_hold_rate_and_only_sent_ones_are_kept(platform) -> None:
    deadband = 1e-10
    controller = Controller(platform, _settings(command_deadband=deadband, hold_rate=10.0))
    controller.request(TARGET, TARGET_ROTATION, 0.0)
    sent, now, result = [], 0.0, None
    while controller.state is not MotionState.HOLDING:
        now += 1e-3
        result = controller.tick(now)
        if result is not None and result.sent is not None:
            sent.append((now, result.sent))
    held, start, last_sent = result.verdict, now, sent[-1][0]
    for k in range(1, 301):  # 0.3 s holding, nothing new: the same command again every 0.1 s
        now = start + k * 1e-3
        result = controller.tick(now)
        assert result.verdict is held and result.sent in (None, held)
        if result.sent is not None:
            sent.append((now, result.sent))
    resent = [time - last_sent for time, _ in sent if time > start]
    np.testing.assert_allclose(resent, [0.1, 0.2, 0.3][:len(resent)], atol=1e-9)
    assert len(resent) >= 2
    # a correction whose command change is within the deadband is not sent (before the hold period); beyond it, at once
    # (the change counts from the command in force, not from the last tick's)
    for total, expect_sent in ((0.5 * deadband, False), (1.5 * deadband, True)):
        controller.correction = held.compression - solve_inverse(platform, TARGET, TARGET_ROTATION).compression + total
        now += 1e-3
        result = controller.tick(now)
        assert result.verdict.lengths - held.lengths == pytest.approx(np.full(6, total), rel=1e-3)
        assert (result.sent is result.verdict) is expect_sent
        if result.sent is not None:
            sent.append((now, result.sent))
    # the history holds the commands sent, each once: not the re-sends of the one in force, not the unsent one
    times, commanded = _history(controller)
    distinct = _distinct(sent)
    np.testing.assert_array_equal(times, [time for time, _ in distinct])
    np.testing.assert_array_equal(commanded, [command.lengths for _, command in distinct])
    assert controller.command is sent[-1][1]


def test_holding_under_a_deadband_the_sent_commands_settle_and_feedback_meets_the_sent_one(platform) -> None:
    """A deadband far above round-off: the correction must still reach what the plant needs, then the
    only commands are the hold rate's re-sends of one command, and the correction stops changing."""
    deadband, hold_rate = 1e-10, 10.0
    scale = np.array([0.85, 1.12, 0.9, 1.15, 0.88, 1.06])  # true stack stiffness over the model's
    controller = Controller(platform, _settings(command_deadband=deadband, hold_rate=hold_rate))
    controller.request(TARGET, TARGET_ROTATION, 0.0)
    sent, feedback = _hold(controller, scale, 2.5, 0.0)  # the move (the correction is held while it moves), then the hold
    assert controller.state is MotionState.HOLDING
    # what the plant needs: ℓ_m = ℓ_s, i.e. L - f / (s k) = ℓ + f / k + c, so c = f / (s k) - f / k
    forces = solve_inverse(platform, TARGET, TARGET_ROTATION).forces
    needed = forces / (scale * platform.stiffness) - forces / platform.stiffness
    assert np.min(np.abs(needed)) > 10 * deadband  # far more than the deadband to learn
    np.testing.assert_allclose(controller.correction, needed, rtol=0, atol=1e-15)
    settled = [(time, command) for time, command in sent if time >= 1.5]
    assert len(settled) >= 7
    intervals = np.diff([time for time, _ in settled])
    np.testing.assert_allclose(intervals, 1.0 / hold_rate, atol=1e-9)  # only the hold rate's re-sends
    steps = [np.max(np.abs(b.lengths - a.lengths)) for (_, a), (_, b) in itertools.pairwise(settled)]
    assert max(steps) < deadband
    correction = controller.correction.copy()
    more, _ = _hold(controller, scale, 0.3, 2.5)
    np.testing.assert_allclose(controller.correction, correction, rtol=0, atol=1e-16)  # it stops changing (round-off)
    # the last feedback was compared with the command sent when it was sampled (the history's, not the latest tick's)
    stamp, measured = feedback[-3]
    in_force = [command for time, command in sent if time <= stamp][-1]
    np.testing.assert_allclose(controller.last_error, in_force.geometric_lengths - measured, rtol=0, atol=1e-18)
    assert all(np.max(np.abs(command.lengths - in_force.lengths)) < deadband for _, command in more)


def test_from_parameters_reads_ik_nodes_parameters_and_names_a_missing_one() -> None:
    parameters = node_parameters(default_config_path(), "/**/ik_node")
    assert all(name in parameters for name in CONTROLLER_PARAMETERS)
    settings = ControllerSettings.from_parameters(parameters)
    assert settings.command_deadband == parameters["command_deadband"] and settings.hold_rate == parameters["hold_rate"]
    assert settings.gain == parameters["correction.gain"] and settings.correction_mode == parameters["feedback_correction"]
    assert settings.limits.max_linear_velocity == parameters["motion.max_linear_velocity"]
    np.testing.assert_array_equal(settings.pivot, parameters["motion.pivot"])
    fast = MotionLimits(max_linear_velocity=0.05)
    replaced = ControllerSettings.from_parameters(parameters, correction_mode="off", limits=fast)
    assert replaced.correction_mode == "off" and replaced.limits is fast
    with pytest.raises(ConfigError, match=r"motion\.pivot must be \[x, y, z\]"):
        ControllerSettings.from_parameters({**parameters, "motion.pivot": [0.0, 0.0]})
    with pytest.raises(ConfigError, match="command_deadband"):
        ControllerSettings.from_parameters({**parameters, "command_deadband": -1e-9})
    del parameters["correction.gain"]
    with pytest.raises(ConfigError, match="correction.gain"):
        ControllerSettings.from_parameters(parameters)


def test_a_refused_tick_sends_the_held_command_again_at_the_hold_rate_and_records_nothing_new(platform) -> None:
    controller = Controller(platform, _settings(correction_mode="off"))
    controller.request(TARGET, TARGET_ROTATION, 0.0)
    now = 0.0
    while controller.state is not MotionState.HOLDING:
        now += 1e-3
        controller.tick(now)
    held, count = controller.command, controller.history.count
    controller.set_disturbance([0.0, 0.0, -1e5, 0.0, 0.0, 0.0], now)  # 100 kN: beyond the force limit
    sent = []
    for k in range(1, 251):
        result = controller.tick(now + k * 1e-3)
        assert isinstance(result.verdict, Refusal)
        if result.sent is not None:
            sent.append((k * 1e-3, result.sent))
    assert [command for _, command in sent] == [held] * len(sent) and len(sent) >= 2
    np.testing.assert_allclose(np.diff([time for time, _ in sent]), 0.1, atol=1e-9)
    assert controller.history.count == count and controller.command is held
