"""The streamed circle's geometry, lag and bound (:mod:`fsp_ros.tools.streamed_circle`), and the core
controller following the circle within that bound (no ROS)."""

from __future__ import annotations

import numpy as np

from fsp_ros.core.controller import Controller
from fsp_ros.core.controller_settings import ControllerSettings
from fsp_ros.core.motion import MotionLimits
from fsp_ros.tools import streamed_circle


def test_the_circle_has_its_radius_speed_and_start() -> None:
    start = np.array([0.001, -0.002, 0.27])
    times = np.linspace(0.0, 2.0, 2001)
    points = streamed_circle.circle(start, times)
    centre = start - [streamed_circle.RADIUS, 0.0, 0.0]
    np.testing.assert_allclose(np.linalg.norm(points - centre, axis=1), streamed_circle.RADIUS, rtol=1e-12)
    np.testing.assert_allclose(points[0], start, atol=1e-15)
    np.testing.assert_allclose(points[-1], start, atol=1e-15)  # once round in 2 s
    finite_speed = np.linalg.norm(np.diff(points, axis=0), axis=1) / np.diff(times)
    np.testing.assert_allclose(finite_speed, streamed_circle.speed(), rtol=1e-5)


def test_the_lag_of_a_delayed_copy_is_its_delay() -> None:
    start = np.array([0.0, 0.0, 0.27])
    times = np.arange(0.0, 3.0, 1e-3)
    lag = streamed_circle.lag(start, times, streamed_circle.circle(start, times - 0.023))
    assert abs(lag.delay - 0.023) < 1e-9 and lag.residual < 1e-12
    chord = 2.0 * streamed_circle.RADIUS * np.sin(np.pi * streamed_circle.FREQUENCY * 0.023)
    np.testing.assert_allclose(lag.mean, chord, rtol=1e-9)


def test_a_streamed_circle_is_followed_at_a_bounded_delay(platform) -> None:
    """A 0.5 mm circle at 0.5 Hz streamed as targets at 100 Hz (each planned from the setpoint's state,
    5 ms planning lead): after the first second the setpoint runs the circle a fixed delay behind.
    What the limits allow a follower that never passes a target it was given: until a target's move
    starts, 10 ms + 5 ms after the one before it, the setpoint must still be able to stop at the one
    before; so it runs at least v (10 + 5 ms) + v²/2a behind the stream (23.6 + 24.6 = 48.2 µm at
    1.57 mm/s and 0.05 m/s²). The planner keeps within a few per cent of that."""
    controller = Controller(platform, ControllerSettings(correction_mode="off"))
    home = np.array([0.0, 0.0, platform.home_height])
    times, positions, planning = streamed_circle.follow_in_core(controller, 4.0, 0.005)
    assert planning.size == 400 and np.all(planning > 0.0)
    judged = times >= 1.0
    # the lag computed here, independently of the tool's: the distance to the stream at each tick
    phase = 2.0 * np.pi * 0.5 * times[judged]
    stream = home + 0.0005 * np.stack([np.cos(phase) - 1.0, np.sin(phase), np.zeros_like(phase)], axis=1)
    distance = np.linalg.norm(positions[judged] - stream, axis=1)
    lag = streamed_circle.lag(home, times, positions)
    print(f"streamed circle: {distance.mean() * 1e6:.1f} µm behind the stream on average, "
          f"{lag.delay * 1e3:.0f} ms delay, then within {lag.residual * 1e6:.2f} µm of the circle")
    np.testing.assert_allclose(lag.mean, distance.mean(), rtol=1e-12)
    speed = 2.0 * np.pi * 0.5 * 0.0005
    bound = speed * (0.010 + 0.005) + speed**2 / (2.0 * MotionLimits().max_linear_acceleration)  # a stop-capable follower's
    np.testing.assert_allclose(streamed_circle.follower_bound(MotionLimits(), 0.005), bound, rtol=1e-12)
    assert 0.9 * bound < distance.mean() < 1.05 * bound, (distance.mean(), bound)
    assert lag.residual < 5e-6 and lag.delay < 0.06, lag
