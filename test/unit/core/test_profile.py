"""The 1-D time-optimal profile against closed forms, its own derivative and its batch evaluation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fsp_ros.core.profile import Profile, time_optimal_profile


@pytest.mark.parametrize(("distance", "speed", "cap", "acceleration"),
                         [(1.0, 0.0, 2.0, 3.0), (1.0, 0.0, 0.5, 3.0), (1.0, 1.5, 1.0, 3.0), (1.0, -1.0, 2.0, 3.0),
                          (1.0, 3.0, 2.0, 3.0), (-0.5, 0.4, 2.0, 3.0)])
def test_profile_reaches_the_distance_at_rest_within_its_caps(distance, speed, cap, acceleration) -> None:
    profile = time_optimal_profile(distance, speed, cap, acceleration)
    times = np.linspace(0.0, profile.duration, 20001)
    s, u, a = profile.evaluate(times)
    assert s[0] == 0.0 and u[0] == pytest.approx(speed)
    assert s[-1] == pytest.approx(distance, abs=1e-12) and u[-1] == pytest.approx(0.0, abs=1e-12)
    assert np.max(np.abs(a)) <= acceleration * (1 + 1e-12)
    assert np.max(np.abs(u[times > abs(speed - cap) / acceleration + 1e-9])) <= cap * (1 + 1e-9)
    # speed is the derivative of position (trapezoid rule of u gives s)
    integral = np.concatenate([[0.0], np.cumsum((u[1:] + u[:-1]) / 2 * np.diff(times))])
    np.testing.assert_allclose(integral, s, atol=1e-7)


def test_profile_from_rest_takes_the_closed_form_time() -> None:
    # trapezoid: T = D/V + V/A; triangle: T = 2 sqrt(D/A)
    assert time_optimal_profile(1.0, 0.0, 0.5, 3.0).duration == pytest.approx(1.0 / 0.5 + 0.5 / 3.0)
    assert time_optimal_profile(1.0, 0.0, 5.0, 3.0).duration == pytest.approx(2 * math.sqrt(1.0 / 3.0))


def test_a_profile_at_one_time_agrees_with_its_batch_evaluation() -> None:
    profiles = [time_optimal_profile(1.0, speed, 0.8, 2.0) for speed in (0.0, 0.5, 1.5, -0.7)]
    profiles.append(Profile(0.3, np.zeros(0), np.zeros(0)))  # no pieces: only a blend moves
    for profile in profiles:
        times = np.concatenate([np.linspace(-0.2, profile.duration + 0.2, 301),
                                np.concatenate([[0.0], np.cumsum(profile.durations)])])  # the knots themselves
        positions, speeds, _ = profile.evaluate(times)
        for time, position, speed in zip(times, positions, speeds, strict=True):
            one = profile.position_speed(float(time))
            np.testing.assert_allclose(one, (position, speed), rtol=1e-15, atol=1e-18)
