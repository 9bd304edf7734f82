"""A 1-D motion of constant-acceleration pieces, and the time-optimal one between two rests.

A trajectory (:mod:`fsp_ros.core.motion`) drives all six axes by one path parameter ``s`` from 0 to
1; :func:`time_optimal_profile` gives the fastest ``s(t)`` under a speed and an acceleration cap
(1/s, 1/s²) from any initial speed, and :class:`Profile` evaluates it, batched or (a control tick's
case) at one time on floats.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from functools import cached_property
from typing import TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fsp_ros.core.rotations import FloatArray

_Number = TypeVar("_Number", np.float64, np.intp)


def clip(values: NDArray[_Number], low: float, high: float) -> NDArray[_Number]:
    """``np.clip(values, low, high)`` (NaN stays NaN) at a third of its cost on the one-element arrays of a tick."""
    return np.minimum(np.maximum(values, low), high)


@dataclass(frozen=True)
class Profile:
    """A 1-D motion of constant-acceleration pieces from ``s = 0`` at speed ``initial_speed``."""

    initial_speed: float  # 1/s
    durations: FloatArray  # (K,) s
    accelerations: FloatArray  # (K,) 1/s²

    @cached_property
    def duration(self) -> float:
        """Total time (s)."""
        return float(np.sum(self.durations))

    @cached_property
    def _knots(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Start time (s), ``s`` and ``s'`` of each piece, and after the last one ``(K + 1,)``."""
        starts = np.concatenate([[0.0], np.cumsum(self.durations)])
        speeds = [self.initial_speed]
        positions = [0.0]
        for duration, acceleration in zip(self.durations, self.accelerations, strict=True):
            positions.append(positions[-1] + speeds[-1] * duration + 0.5 * acceleration * duration**2)
            speeds.append(speeds[-1] + acceleration * duration)
        return starts, np.asarray(positions, dtype=np.float64), np.asarray(speeds, dtype=np.float64)

    def evaluate(self, times: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Position ``s``, speed ``s'`` and acceleration ``s''`` at ``times`` (s; held after the end)."""
        t = clip(np.asarray(times, dtype=np.float64), 0.0, self.duration)
        if len(self.durations) == 0:
            zeros = np.zeros_like(t)
            return zeros, zeros + self.initial_speed, zeros
        starts, positions, speeds = self._knots
        piece = clip(np.searchsorted(starts, t, side="right") - 1, 0, len(self.durations) - 1)
        tau = t - starts[piece]
        a = self.accelerations[piece]
        v0 = speeds[piece]
        s = positions[piece] + v0 * tau + 0.5 * a * tau**2
        speed = v0 + a * tau
        acceleration = np.where(t < self.duration, a, 0.0)
        return s, speed, acceleration

    @cached_property
    def _knot_floats(self) -> tuple[list[float], list[float], list[float], list[float]]:
        """:attr:`_knots` and the accelerations as lists of floats, for :meth:`position_speed`."""
        starts, positions, speeds = self._knots
        return starts.tolist(), positions.tolist(), speeds.tolist(), self.accelerations.tolist()

    def position_speed(self, time: float) -> tuple[float, float]:
        """``s`` and ``s'`` at one time (s): :meth:`evaluate`'s arithmetic on floats (a control tick's case)."""
        t = min(max(time, 0.0), self.duration)
        if len(self.durations) == 0:
            return 0.0, self.initial_speed
        starts, positions, speeds, accelerations = self._knot_floats
        piece = min(max(bisect.bisect_right(starts, t) - 1, 0), len(accelerations) - 1)
        tau = t - starts[piece]
        a, v0 = accelerations[piece], speeds[piece]
        return positions[piece] + v0 * tau + 0.5 * a * (tau * tau), v0 + a * tau


def time_optimal_profile(distance: float, initial_speed: float, max_speed: float, max_acceleration: float) -> Profile:
    """Fastest profile from 0 at ``initial_speed`` to ``distance`` at rest, ``|s'| ≤ max_speed``,
    ``|s''| ≤ max_acceleration`` (any sign of distance and speed; an initial speed above the cap
    is first brought down to it)."""
    pieces: list[tuple[float, float]] = []
    u, remaining, sign = initial_speed, distance, 1.0
    for _ in range(4):  # at most: slow to the cap, stop an overshoot, then the main piece
        if remaining < 0.0 or (remaining == 0.0 and u < 0.0):
            u, remaining, sign = -u, -remaining, -sign
        if u > max_speed:
            time = (u - max_speed) / max_acceleration
            pieces.append((time, -sign * max_acceleration))
            remaining -= (u + max_speed) / 2.0 * time
            u = max_speed
            continue
        if u < 0.0:  # moving away: stop first
            time = -u / max_acceleration
            pieces.append((time, sign * max_acceleration))
            remaining -= u * time / 2.0
            u = 0.0
            continue
        stopping = u * u / (2.0 * max_acceleration)
        if stopping > remaining:  # cannot stop in time: stop, then come back
            time = u / max_acceleration
            pieces.append((time, -sign * max_acceleration))
            remaining -= stopping
            u = 0.0
            continue
        peak = math.sqrt(max_acceleration * remaining + u * u / 2.0)
        if peak <= max_speed:
            pieces += [((peak - u) / max_acceleration, sign * max_acceleration),
                       (peak / max_acceleration, -sign * max_acceleration)]
        else:
            accelerating = (max_speed - u) / max_acceleration
            decelerating = max_speed / max_acceleration
            covered = (max_speed * max_speed - u * u) / (2.0 * max_acceleration) + max_speed * decelerating / 2.0
            pieces += [(accelerating, sign * max_acceleration), ((remaining - covered) / max_speed, 0.0),
                       (decelerating, -sign * max_acceleration)]
        break
    kept = [(time, acceleration) for time, acceleration in pieces if time > 0.0]
    return Profile(
        initial_speed=initial_speed,
        durations=np.array([time for time, _ in kept], dtype=np.float64),
        accelerations=np.array([acceleration for _, acceleration in kept], dtype=np.float64),
    )
