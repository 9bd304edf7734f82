"""Prandtl-Ishlinskii stack hysteresis: loop width, rate independence, the model when disabled."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from fsp_ros.core.errors import ConfigError
from fsp_ros.core.hysteresis import HysteresisShape, StackHysteresis

STROKE_PER_VOLT = 5.0e-10  # m/V, the shipped n d33
V_MIN, V_MAX = 0.0, 150.0


def _stack(fraction: float, operators: int = 10, span: float = 0.25, v_min: float = V_MIN) -> StackHysteresis:
    return StackHysteresis(HysteresisShape(fraction, operators, span), STROKE_PER_VOLT, v_min, V_MAX, legs=1)


def _drive(stack: StackHysteresis, voltages: np.ndarray) -> np.ndarray:
    return np.array([stack.extension(np.array([volt]))[0] for volt in voltages])


def _cycle(stack: StackHysteresis, v_min: float = V_MIN, points: int = 601) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rising and falling branch of one v_min -> V_MAX -> v_min cycle at the same voltages."""
    volts = np.linspace(v_min, V_MAX, points)
    rising = _drive(stack, volts)
    falling = _drive(stack, volts[::-1])[::-1]
    return volts, rising, falling


def test_disabled_gives_exactly_the_model_extension() -> None:
    stack = _stack(0.0)
    volts = np.random.default_rng(3).uniform(V_MIN, V_MAX, size=200)
    np.testing.assert_array_equal(_drive(stack, volts), STROKE_PER_VOLT * volts)
    _, rising, falling = _cycle(_stack(0.0))
    assert np.max(np.abs(falling - rising)) == 0.0


@pytest.mark.parametrize(
    ("fraction", "operators", "span"), [(0.12, 10, 0.25), (0.05, 1, 0.2), (0.2, 37, 0.25), (0.08, 5, 0.1)]
)
@pytest.mark.parametrize("v_min", [0.0, -30.0])
def test_widest_gap_of_a_full_cycle_is_the_configured_fraction_of_the_free_stroke(
    fraction: float, operators: int, span: float, v_min: float
) -> None:
    stack = _stack(fraction, operators, span, v_min)
    volts, rising, falling = _cycle(stack, v_min)
    gap = falling - rising
    free_stroke = STROKE_PER_VOLT * (V_MAX - v_min)
    assert np.max(gap) / free_stroke == pytest.approx(fraction, rel=1e-9)
    assert np.all(gap >= -1e-20)  # the falling branch is never below the rising one
    middle = len(volts) // 2  # the widest gap is at mid-voltage (a plateau around it for small spans)
    assert volts[middle] == pytest.approx((V_MAX + v_min) / 2.0)
    assert gap[middle] == pytest.approx(np.max(gap), rel=1e-12)
    # a second cycle keeps the width (the loop is the same from rest and in steady cycling)
    _, rising_again, falling_again = _cycle(stack, v_min)
    assert np.max(falling_again - rising_again) / free_stroke == pytest.approx(fraction, rel=1e-9)


def test_one_operator_follows_the_play_closed_form() -> None:
    """N = 1: threshold r = ρ ΔV, weight w = h / (2ρ); e = n d33 ((1 - w) V + w z), z the play output."""
    fraction, span = 0.1, 0.25
    r, w = span * (V_MAX - V_MIN), fraction / (2 * span)
    stack = _stack(fraction, 1, span)
    up = np.linspace(0.0, V_MAX, 301)
    down = up[::-1]
    np.testing.assert_allclose(_drive(stack, up), STROKE_PER_VOLT * ((1 - w) * up + w * np.maximum(0.0, up - r)),
                               rtol=0, atol=1e-20)
    np.testing.assert_allclose(_drive(stack, down),
                               STROKE_PER_VOLT * ((1 - w) * down + w * np.minimum(V_MAX - r, down + r)), rtol=0, atol=1e-20)


def test_the_model_line_is_the_centre_of_the_steady_loop() -> None:
    stack = _stack(0.12)
    _cycle(stack)  # leave the rest state
    volts, rising, falling = _cycle(stack)
    middle = np.abs(volts - V_MAX / 2) <= 1e-9
    np.testing.assert_allclose((rising + falling)[middle] / 2, STROKE_PER_VOLT * volts[middle], rtol=1e-12)


def test_rate_independent_output_at_the_turning_points_whatever_the_sampling() -> None:
    turning = np.array([0.0, 120.0, 40.0, 100.0, 10.0, 150.0, 75.0, 0.0])
    coarse = _drive(_stack(0.12), turning)
    fine_path = np.concatenate([np.linspace(a, b, 997, endpoint=False) for a, b in itertools.pairwise(turning)])
    fine_path = np.append(fine_path, turning[-1])
    fine = _drive(_stack(0.12), fine_path)
    at_turns = np.append(np.arange(len(turning) - 1) * 997, len(fine_path) - 1)
    np.testing.assert_allclose(fine[at_turns], coarse, rtol=0, atol=1e-21)
    assert np.max(np.abs(coarse - STROKE_PER_VOLT * turning)) > 1e-9  # there is hysteresis to keep


def test_rising_branches_never_fall_and_too_wide_loops_are_refused() -> None:
    stack = _stack(0.275)  # the widest 10 operators over a quarter of the range allow
    volts = np.linspace(0.0, V_MAX, 500)
    assert np.all(np.diff(_drive(stack, volts)) >= -1e-21)
    with pytest.raises(ConfigError, match="plant.hysteresis.fraction"):
        HysteresisShape(0.3, 10, 0.25)
    with pytest.raises(ConfigError, match="plant.hysteresis.threshold_span"):
        HysteresisShape(0.1, 10, 0.3)
    with pytest.raises(ConfigError, match="plant.hysteresis.operators"):
        HysteresisShape(0.1, 0, 0.25)
