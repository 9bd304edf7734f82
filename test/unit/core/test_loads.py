"""Load profiles: values against closed forms, determinism of shocks, wrench moments, validation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fsp_ros.core.errors import ConfigError
from fsp_ros.core.kinematics import solve_inverse
from fsp_ros.core.loads import LoadProfile, wrench_due
from fsp_ros.core.platform import default_config_path, load_parameters_file


def test_nominal_is_zero_everywhere() -> None:
    times = np.linspace(-1.0, 10.0, 101)
    assert np.array_equal(LoadProfile().wrench(times), np.zeros((101, 6)))


def test_step_switches_at_step_time_along_the_normalised_direction() -> None:
    profile = LoadProfile(kind="step", direction=(0.0, 3.0, -4.0), step_force=200.0, step_time=1.0)
    force = profile.force(np.array([-0.5, 0.0, 0.999, 1.0, 5.0]))
    expected_after = 200.0 * np.array([0.0, 0.6, -0.8])
    assert np.array_equal(force[:3], np.zeros((3, 3)))
    np.testing.assert_allclose(force[3:], [expected_after, expected_after], rtol=1e-15)


def test_sine_matches_the_closed_form_at_scalar_times() -> None:
    profile = LoadProfile(kind="sine", sine_amplitude=150.0, sine_frequency=1.0)
    times = np.array([0.0, 0.125, 0.25, 0.6, 1.75, 3.3])
    magnitudes = profile.magnitude(times)
    for t, value in zip(times, magnitudes, strict=False):
        assert value == pytest.approx(150.0 * math.sin(2.0 * math.pi * t), abs=1e-12)
    # default direction -z: the peak adds 150 N to the weight
    assert profile.force(0.25)[2] == pytest.approx(-150.0)
    assert profile.magnitude(-0.25) == 0.0


def test_mass_change_weight_acts_down_whatever_the_direction() -> None:
    profile = LoadProfile(kind="mass_change", direction=(1.0, 0.0, 0.0), mass_change=20.0,
                          mass_change_time=2.0, gravity=9.8)
    force = profile.force(np.array([1.9, 2.0, 7.0]))
    np.testing.assert_allclose(force, [[0, 0, 0], [0, 0, -196.0], [0, 0, -196.0]], atol=1e-12)


def test_shock_is_a_pure_reproducible_function_of_time() -> None:
    profile = LoadProfile(kind="shock", shock_force=300.0, shock_interval=0.5, shock_duration=0.02, seed=7)
    times = np.linspace(0.0, 5.0, 50001)
    batch = profile.magnitude(times)
    picked = np.array([profile.magnitude(t) for t in times[::997]])
    assert np.array_equal(batch[::997], picked)
    assert np.array_equal(LoadProfile(kind="shock", seed=7).magnitude(times), batch)
    assert not np.array_equal(LoadProfile(kind="shock", seed=8).magnitude(times), batch)


def test_shock_has_one_half_sine_pulse_per_window() -> None:
    profile = LoadProfile(kind="shock", shock_force=300.0, shock_interval=0.5, shock_duration=0.02, seed=3)
    dt = 1e-5
    times = np.arange(0.0, 5.0, dt)
    values = profile.magnitude(times)
    for window in range(10):
        inside = (times >= window * 0.5) & (times < (window + 1) * 0.5)
        pulse = values[inside] > 0.0
        starts = np.flatnonzero(np.diff(pulse.astype(int)) == 1)
        assert starts.size == 1, window
        assert np.count_nonzero(pulse) * dt == pytest.approx(0.02, abs=3 * dt)
        assert 150.0 - 1e-6 <= values[inside].max() <= 300.0 + 1e-9
        # the area of a half-sine of peak P and length T is 2 P T / pi
        assert values[inside].sum() * dt == pytest.approx(2 * values[inside].max() * 0.02 / math.pi, rel=1e-3)


def test_moment_is_the_lever_arm_of_the_application_point() -> None:
    point = (0.03, -0.02, 0.05)
    profile = LoadProfile(kind="step", direction=(1.0, 0.0, -1.0), step_force=100.0, step_time=0.0,
                          application_point=point)
    rotations = Rotation.from_euler("xyz", [[0.05, -0.02, 0.1], [0.0, 0.0, 0.0]]).as_matrix()
    wrench = profile.wrench(np.array([1.0, 2.0]), rotations)
    force = 100.0 * np.array([1.0, 0.0, -1.0]) / math.sqrt(2.0)
    for i in range(2):
        arm = rotations[i] @ np.array(point)
        expected_moment = [
            arm[1] * force[2] - arm[2] * force[1],
            arm[2] * force[0] - arm[0] * force[2],
            arm[0] * force[1] - arm[1] * force[0],
        ]
        np.testing.assert_allclose(wrench[i, :3], force, rtol=1e-15)
        np.testing.assert_allclose(wrench[i, 3:], expected_moment, rtol=1e-12, atol=1e-15)


def test_step_load_is_carried_by_the_legs_in_equilibrium(platform) -> None:
    """200 N more along -z: the vertical components of the leg forces carry W + 200 N."""
    disturbance = LoadProfile(kind="step").wrench(2.0)
    solution = solve_inverse(platform, platform.home_position, np.eye(3), disturbance=disturbance)
    vertical = np.sum(solution.forces * solution.unit_vectors[:, 2])
    assert vertical == pytest.approx(platform.weight + 200.0, rel=1e-12)


@pytest.mark.parametrize(
    "changes",
    [
        {"kind": "ramp"},
        {"direction": (0.0, 0.0, 0.0)},
        {"direction": (0.0, 1.0)},
        {"sine_frequency": 0.0},
        {"shock_duration": 0.6, "shock_interval": 0.5},
        {"shock_force": -1.0},
        {"step_force": float("nan")},
        {"seed": -1},
        {"application_point": (0.0, "a", 0.0)},
    ],
)
def test_invalid_profiles_are_rejected_with_the_parameter_name(changes: dict) -> None:
    with pytest.raises(ConfigError, match="profile\\."):
        LoadProfile(**changes)


def test_profile_from_the_shipped_parameters_file() -> None:
    values = load_parameters_file(default_config_path(), "/**/load_simulator")
    profile = LoadProfile.from_parameters({**values, "profile.kind": "step"})
    assert profile.kind == "step"
    assert profile.step_force == values["profile.step_force"]
    assert profile.direction == tuple(values["profile.direction"])


# --- the publish rule: on change beyond a deadband, else a keep-alive ---------------------------------


def _publish_ticks(signal: np.ndarray, tick: float, deadband: float, hold_period: float) -> list[int]:
    """Indices of the ticks that publish ``signal`` ``(ticks, 6)`` sampled every ``tick`` s."""
    published, published_at, ticks = None, 0.0, []
    for index, wrench in enumerate(signal):
        now = index * tick
        if wrench_due(wrench, published, now - published_at, deadband, hold_period, tick):
            published, published_at = wrench, now
            ticks.append(index)
    return ticks


def test_a_change_beyond_the_deadband_in_any_component_is_due_and_one_within_it_is_not() -> None:
    last = np.array([1.0, -2.0, 3.0, 0.1, -0.2, 0.3])
    for component in range(6):
        for sign in (1.0, -1.0):
            change = np.zeros(6)
            change[component] = sign * 1.0001e-3
            assert wrench_due(last + change, last, 0.01, 1e-3, 0.1, 1e-3)
            assert not wrench_due(last + 0.999 * change, last, 0.01, 1e-3, 0.1, 1e-3)


def test_the_first_wrench_and_one_after_the_clock_went_back_are_due() -> None:
    assert wrench_due(np.zeros(6), None, 0.0, 1e-3, 0.1, 1e-3)
    assert wrench_due(np.zeros(6), np.zeros(6), -0.5, 1e-3, 0.1, 1e-3)


def test_a_constant_wrench_is_published_on_the_tick_of_each_hold_period() -> None:
    tick, hold_period = 1e-3, 0.1
    ticks = _publish_ticks(np.tile([0.0, 0.0, -490.0, 0.0, 0.0, 0.0], (1001, 1)), tick, 1e-4, hold_period)
    assert ticks == list(range(0, 1001, 100))  # 1 s at 10 Hz: ticks 0, 100, ..., 1000


def test_the_held_wrench_tracks_the_signal_within_the_deadband_and_is_never_older_than_the_hold_period() -> None:
    tick, deadband, hold_period = 1e-3, 0.05, 0.1
    rng = np.random.default_rng(3)
    steps = rng.normal(0.0, 0.02, (2000, 6)) * (rng.uniform(size=(2000, 1)) < 0.3)  # a walk that often rests
    signal = np.cumsum(steps, axis=0)
    ticks = _publish_ticks(signal, tick, deadband, hold_period)
    held = signal[np.array(ticks)[np.searchsorted(ticks, np.arange(len(signal)), side="right") - 1]]
    assert np.max(np.abs(signal - held)) <= deadband
    assert np.max(np.diff(ticks)) <= round(hold_period / tick)
    assert len(ticks) < 0.8 * len(signal)  # the rests are not published


def test_a_1_hz_sine_of_150_n_is_published_on_every_1_khz_tick() -> None:
    """With a tick on each peak the shipped sine changes by at least 150 (1 - cos(2 pi / 1000)) = 3 mN a
    tick, beyond the 0.1 mN deadband."""
    profile = LoadProfile(kind="sine")
    tick = 1e-3
    signal = profile.wrench(np.arange(1000) * tick)
    assert _publish_ticks(signal, tick, 1e-4, 0.1) == list(range(1000))


@pytest.mark.parametrize("profile", [
    LoadProfile(), LoadProfile(kind="step", step_time=1.0), LoadProfile(kind="step", step_time=-0.5),
    LoadProfile(kind="step", step_force=0.0), LoadProfile(kind="mass_change", mass_change_time=0.7),
    LoadProfile(kind="sine"), LoadProfile(kind="sine", sine_amplitude=0.0),
    LoadProfile(kind="shock", shock_interval=0.2, shock_duration=0.02, seed=5), LoadProfile(kind="shock", shock_force=0.0),
])
def test_next_change_is_where_a_fine_sampling_first_sees_the_force_change(profile: LoadProfile) -> None:
    """From each start the force stays its value until next_change and differs just after it."""
    grid = np.arange(-0.3, 3.0, 1e-5)  # 10 us samples
    values = profile.magnitude(grid)
    for start in (-0.2, 0.0, 0.3, 0.95, 1.2, 2.41, 2.5):
        begin = int(np.searchsorted(grid, start))
        differs = np.nonzero(values[begin:] != values[begin])[0]
        first_seen = grid[begin + differs[0]] if len(differs) else math.inf
        change = profile.next_change(grid[begin])
        if math.isinf(first_seen):
            assert change == math.inf or change > grid[-1] - 1e-5, (start, change)
        else:  # the change is at most one sample before the sampling sees it
            assert first_seen - 1e-5 - 1e-12 <= change <= first_seen, (start, change, first_seen)
