"""Velocity input (a twist held by a dead-man timeout) and the stop, as paths of the pivot frame.

:func:`twist_path` goes from the pivot frame's state (position, rotation, velocity ``v_0``, angular
velocity ``ω_0``, fsp_base axes) to a target twist ``(v_t, ω_t)`` and holds it for ``hold_time``
(the dead-man: the caller sends the next twist before it runs out, from the setpoint then), then
stops:

1. the target is scaled down, one factor for both parts, to :data:`~fsp_ros.core.motion.PLANNING_MARGIN`
   of the velocity limits;
2. **ramp**: both velocities change linearly to the target in one time
   ``T_1 = max(|v_t - v_0| / a, |ω_t - ω_0| / α)``, ``a`` and ``α`` that margin of the acceleration limits;
3. **hold** ``hold_time`` s at the target (none for a zero target);
4. **stop**: both decrease linearly to rest in ``T_3 = max(|v_t| / a, |ω_t| / α)``.

The velocity is piecewise linear, so the position is its exact integral, piecewise quadratic. The
rotation turns at each phase's angular velocity: exactly ``exp(ω_t τ) R`` while the twist is held and
``exp(θ(τ)) R`` with ``θ`` the integral of the angular velocity on a ramp whose angular velocity keeps
its direction (any ramp from or to rest, and any ramp between parallel twists). A ramp between
twists of different directions ends at ``exp((ω_0 + ω_t) T_1 / 2) R`` (exact to first order in the
angle turned) and its angular velocity is ``ω_0`` and ``ω_t`` at its ends, in between the linear ramp
to first order. The phases are the segments of a :class:`~fsp_ros.core.timed_path.TimedPath` with
these velocities at their ends (a cubic Hermite reproduces a quadratic exactly), so the samples'
velocities are the exact derivatives of their poses.

:func:`stopping_path` is the stop alone from any state (a halt): both velocities decrease linearly
to rest, within :data:`STOPPING_MARGIN` of the acceleration limits, so the pivot point stops
``|v_0| T / 2`` along its velocity, ``T = max(|v_0| / a, |ω_0| / α)`` (``v_0² / (2 a)`` when the linear
part takes longest).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from fsp_ros.core.errors import TrajectoryError
from fsp_ros.core.motion import PLANNING_MARGIN, MotionLimits
from fsp_ros.core.rotations import FloatArray, rotation_exp
from fsp_ros.core.timed_path import TimedPath, as_finite_array, as_rotations

#: Fraction of the acceleration limits a stop uses (closer to them than a move: it stops within 0.5 %
#: of the shortest distance the limits allow).
STOPPING_MARGIN = 0.995


def _phases(
    limits: MotionLimits,
    position: FloatArray,
    rotation: FloatArray,
    linear_velocity: FloatArray,
    angular_velocity: FloatArray,
    target_linear: FloatArray,
    target_angular: FloatArray,
    hold_time: float,
    margin: float,
) -> TimedPath:
    """Ramp to the target twist, hold it, stop: the knots of each phase that lasts, integrated exactly."""
    linear_rate = margin * limits.max_linear_acceleration
    angular_rate = margin * limits.max_angular_acceleration
    moving = bool(np.any(target_linear) or np.any(target_angular))
    ramp = max(float(np.linalg.norm(target_linear - linear_velocity)) / linear_rate,
               float(np.linalg.norm(target_angular - angular_velocity)) / angular_rate)
    stop = max(float(np.linalg.norm(target_linear)) / linear_rate, float(np.linalg.norm(target_angular)) / angular_rate)
    zero = np.zeros(3)
    phases = [(ramp, target_linear, target_angular), (hold_time if moving else 0.0, target_linear, target_angular),
              (stop, zero, zero)]
    times, positions, rotations = [0.0], [position], [rotation]
    linear, angular = [linear_velocity], [angular_velocity]
    for duration, v, w in phases:
        if duration <= 0.0:
            continue
        times.append(times[-1] + duration)
        positions.append(positions[-1] + 0.5 * duration * (linear[-1] + v))
        rotations.append(rotation_exp(0.5 * duration * (angular[-1] + w)) @ rotations[-1])
        linear.append(v)
        angular.append(w)
    if times[-1] > limits.max_duration:
        raise TrajectoryError(f"the twist's path lasts {times[-1]:.6g} s, longer than motion.max_duration "
                              f"{limits.max_duration:g} s")
    if len(times) == 1:  # at rest and asked to stay there
        linear, angular = [zero], [zero]
    return TimedPath(np.asarray(times, dtype=np.float64), np.asarray(positions, dtype=np.float64),
                     np.asarray(rotations, dtype=np.float64), np.asarray(linear, dtype=np.float64),
                     np.asarray(angular, dtype=np.float64))


def _state(position: ArrayLike, rotation: ArrayLike, linear_velocity: ArrayLike,
           angular_velocity: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    return (as_finite_array("position", position, (3,)), as_rotations("rotation", rotation),
            as_finite_array("linear_velocity", linear_velocity, (3,)),
            as_finite_array("angular_velocity", angular_velocity, (3,)))


def twist_path(
    limits: MotionLimits,
    position: ArrayLike,
    rotation: ArrayLike,
    linear_velocity: ArrayLike,
    angular_velocity: ArrayLike,
    target_linear: ArrayLike,
    target_angular: ArrayLike,
    hold_time: float,
) -> TimedPath:
    """The pivot frame's path from its state (``(3,)`` m, ``(3, 3)``, m/s, rad/s) to the target twist
    (m/s of the pivot point, rad/s, fsp_base axes; scaled to the velocity limits), held ``hold_time`` s
    (≥ 0), then to rest (see the module). A zero target from rest is a path of duration 0 at rest.
    :class:`TrajectoryError` for a malformed input or a path longer than ``limits.max_duration``."""
    p0, r0, v0, w0 = _state(position, rotation, linear_velocity, angular_velocity)
    v = as_finite_array("target_linear", target_linear, (3,))
    w = as_finite_array("target_angular", target_angular, (3,))
    if isinstance(hold_time, bool) or not isinstance(hold_time, int | float) or not (
        math.isfinite(hold_time) and 0.0 <= hold_time <= limits.max_duration
    ):
        raise TrajectoryError(f"hold_time must be a number of seconds in [0, motion.max_duration "
                              f"{limits.max_duration:g}], got {hold_time!r}")
    speed, turn = float(np.linalg.norm(v)), float(np.linalg.norm(w))
    scale = min(1.0, PLANNING_MARGIN * limits.max_linear_velocity / speed if speed > 0.0 else 1.0,
                PLANNING_MARGIN * limits.max_angular_velocity / turn if turn > 0.0 else 1.0)
    return _phases(limits, p0, r0, v0, w0, scale * v, scale * w, float(hold_time), PLANNING_MARGIN)


def stopping_path(
    limits: MotionLimits,
    position: ArrayLike,
    rotation: ArrayLike,
    linear_velocity: ArrayLike,
    angular_velocity: ArrayLike,
) -> TimedPath:
    """The halt from the pivot frame's state: both velocities down to rest along their directions, linearly,
    in ``T = max(|v| / a, |ω| / α)`` with ``a``, ``α`` :data:`STOPPING_MARGIN` of the acceleration limits;
    the pivot point stops ``|v| T / 2`` along ``v`` (a state at rest: a path of duration 0 there)."""
    p0, r0, v0, w0 = _state(position, rotation, linear_velocity, angular_velocity)
    zero = np.zeros(3)
    return _phases(limits, p0, r0, v0, w0, zero, zero, 0.0, STOPPING_MARGIN)
