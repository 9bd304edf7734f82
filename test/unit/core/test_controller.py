"""The controller against a core-level plant: command history, the correction (convergence,
limit, freeze, tied to the feedback interval), and the load estimate against the statics."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fsp_ros.core.command import CommandPolicy
from fsp_ros.core.controller import CommandHistory, Controller, ControllerSettings, MotionState, estimate_load
from fsp_ros.core.kinematics import solve_inverse
from fsp_ros.core.motion import MotionLimits
from fsp_ros.core.plant import reach

TARGET = np.array([0.002, -0.001, 0.272])
TARGET_ROTATION = Rotation.from_euler("xyz", [0.01, 0.0, 0.02]).as_matrix()
NOISE = 1e-9  # m


def _settings(**changes) -> ControllerSettings:
    values = dict(policy=CommandPolicy(), limits=MotionLimits(), pivot=np.zeros(3), control_rate=1000.0,
                  correction="integral", gain=50.0, correction_limit=2e-7, feedback_timeout=0.1, load_source="topic",
                  wrench_timeout=0.5, estimate_time_constant=0.05)
    values.update(changes)
    return ControllerSettings(**values)


def _run(controller, plant, seconds, feedback_period=0.01, latency=0.003, noise=NOISE, start=0.0, seed=0):
    """Tick at 1 kHz; the plant settles at each command it samples, feedback arrives late and noisy."""
    rng = np.random.default_rng(seed)
    pending, pose, errors = [], None, []
    ticks = round(seconds * 1000)
    for k in range(ticks):
        now = start + k * 1e-3
        result = controller.tick(now)
        if k % round(feedback_period * 1000) == 0:
            state = reach(plant, result.verdict.lengths, None, initial=pose)
            pose = state.poses[0]
            pending.append((now + latency, state.lengths[0] + rng.normal(0.0, noise, 6), now))
            errors.append(state.lengths[0] - result.verdict.geometric_lengths)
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
        history.append(float(k), np.full(6, k), np.full(6, k + 0.5), np.zeros(6), np.eye(6), np.zeros(6))
    assert history.in_force(19.7) is not None and history.commanded[history.in_force(19.7)][0] == 19.5
    assert history.commanded[history.in_force(15.0)][0] == 15.5
    assert history.commanded[history.in_force(12.999)][0] == 12.5
    assert history.in_force(11.5) is None  # older than the 8 kept


def test_the_correction_holds_a_mismatched_plant_to_the_noise_and_off_misses(platform) -> None:
    plant = _mismatched(platform)
    misses = {}
    for mode in ("integral", "off"):
        controller = Controller(platform, _settings(correction=mode))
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
    controller = Controller(platform, _settings(correction="off", estimate_time_constant=0.0))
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


def test_late_ticks_slow_the_move_and_a_new_target_mid_move_needs_no_jump(platform) -> None:
    controller = Controller(platform, _settings(correction="off"))
    assert controller.request(platform.home_position + [0.008, 0.0, 0.0], np.eye(3), 0.0, lead=0.005) is None
    rng = np.random.default_rng(3)
    now, commands, requested = 0.0, [], False
    while controller.state is not MotionState.HOLDING or not requested:
        now += 1e-3 if rng.random() < 0.9 else 0.025  # one tick in ten comes 25 ms late
        result = controller.tick(now)
        if result is not None:
            commands.append(result.verdict.lengths)
        if not requested and now > 0.8:
            assert controller.request(platform.home_position + [0.0, 0.006, 0.003], TARGET_ROTATION, now, lead=0.01) is None
            requested = True
    steps = np.max(np.abs(np.diff(np.array(commands), axis=0)), axis=1)
    assert np.max(steps) <= platform.max_leg_velocity * 1e-3 * 1.01
    np.testing.assert_allclose(commands[-1], solve_inverse(platform, platform.home_position + [0.0, 0.006, 0.003],
                                                           TARGET_ROTATION).commanded_lengths, atol=1e-15)
