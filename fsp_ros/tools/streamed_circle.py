"""A circle streamed as targets: 0.5 mm in radius, once round in 2 s, a target every 10 ms.

The geometry, the lag of a follower's setpoints behind the stream, and the bound the motion limits
set for a follower that never passes a target it was given: until a target's move starts (one
stream period plus the planning lead after the one before), the setpoint must still be able to stop
at the one before, so it runs at least ``v (T + lead) + v² / 2a`` behind. Used by the core's test
and the stream benchmark alike.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from fsp_ros.core.controller import Controller
from fsp_ros.core.motion import MotionLimits
from fsp_ros.core.rotations import FloatArray

RADIUS = 0.0005  # m
FREQUENCY = 0.5  # Hz, once round in 2 s
STREAM_RATE = 100.0  # Hz, targets sent
SETTLING = 1.0  # s from the stream's start before the lag is judged
#: Delays tried (s) for the best fit of the setpoints to the circle run late.
DELAYS = np.arange(0.0, 0.2, 0.001)


def circle(start: FloatArray, times: FloatArray) -> FloatArray:
    """The circle's points ``(N, 3)`` (m) at ``times`` (s since the stream started): in the x-y plane
    through ``start``, starting there and running counter-clockwise about a centre on its -x side."""
    phase = 2.0 * np.pi * FREQUENCY * np.asarray(times, dtype=np.float64)[..., None]
    offsets = np.concatenate([np.cos(phase) - 1.0, np.sin(phase), np.zeros_like(phase)], axis=-1)
    return np.asarray(start + RADIUS * offsets, dtype=np.float64)


def speed() -> float:
    """The circle's speed (m/s)."""
    return 2.0 * np.pi * FREQUENCY * RADIUS


def follower_bound(limits: MotionLimits, lead: float) -> float:
    """How far (m) a follower that never passes a target it was given runs behind the stream at least,
    with a planning lead of ``lead`` s: ``v (T + lead) + v² / 2a``."""
    v = speed()
    return v * (1.0 / STREAM_RATE + lead) + v * v / (2.0 * limits.max_linear_acceleration)


@dataclass(frozen=True)
class Lag:
    """How a follower's setpoints trail the stream: on average (m) at their own times, and the delay
    (s) that fits them best to the circle, with the largest distance left once delayed (m)."""

    mean: float
    delay: float
    residual: float


def lag(start: FloatArray, times: FloatArray, positions: FloatArray) -> Lag:
    """The :class:`Lag` of setpoint positions ``(N, 3)`` at ``times`` (s since the stream started)
    behind the circle from ``start``, judged from :data:`SETTLING` on."""
    t = np.asarray(times, dtype=np.float64)
    judged = t >= SETTLING
    if not np.any(judged):
        return Lag(math.nan, math.nan, math.nan)
    reached = np.asarray(positions, dtype=np.float64)[judged]
    distance = np.linalg.norm(reached - circle(start, t[judged]), axis=1)
    residuals = [float(np.linalg.norm(reached - circle(start, t[judged] - delay), axis=1).max()) for delay in DELAYS]
    best = int(np.argmin(residuals))
    return Lag(float(distance.mean()), float(DELAYS[best]), residuals[best])


def follow_in_core(controller: Controller, seconds: float, lead: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The controller alone (no ROS) following the circle from its setpoint: every stream period a
    target planned from the setpoint's state ``lead`` s ahead, a tick every control period. Returns the
    tick times (s since the stream started), the setpoint positions ``(N, 3)`` (m) and how long each
    target took to plan and check (s, wall time); raises if a target is refused."""
    start = controller.setpoint(0.0)[0]
    period = 1.0 / controller.settings.control_rate
    every = round(controller.settings.control_rate / STREAM_RATE)
    times = np.arange(0.0, seconds, period)
    positions = np.empty((times.size, 3))
    planning = []
    for k, now in enumerate(times):
        if k % every == 0:
            began = time.perf_counter()
            refusal = controller.request(circle(start, np.array(now)), np.eye(3), now, lead)
            planning.append(time.perf_counter() - began)
            if refusal is not None:
                raise RuntimeError(f"a circle target was refused: {refusal.reason}")
        controller.tick(now)
        positions[k] = controller.setpoint(now)[0]
    return times, positions, np.array(planning)
