"""Timed trajectories of the pivot frame through waypoints: piecewise cubic Hermite, C¹.

A :class:`TimedPath` starts at a state of the pivot frame (position ``p_0``, rotation ``R_0``,
velocity ``v_0``, angular velocity ``ω_0``, fsp_base axes) at ``t_0 = 0`` and passes through
waypoints ``(t_k, p_k, R_k)`` at their times, with velocities ``v_k``, ``ω_k`` there (given, or
chosen as below); after the last one it rests there. Each segment ``[t_k, t_{k+1}]`` of length
``h`` is, with ``u = (t - t_k) / h``:

- **position**: the cubic Hermite of its end positions and velocities,
  ``p = H00(u) p_k + H10(u) h v_k + H01(u) p_{k+1} + H11(u) h v_{k+1}`` (computed as
  ``p_k + H01 (p_{k+1} - p_k) + ...``, ``H00 + H01 = 1``, so a coordinate that stays put stays exactly);
- **rotation**: ``R = exp(φ(t)) R_k`` with ``φ`` the cubic Hermite of the rotation vector relative to
  the segment's start rotation: ``φ(t_k) = 0``, ``φ(t_{k+1}) = Φ = log(R_{k+1} R_kᵀ)`` (fsp_base axes),
  ``φ'(t_k) = ω_k`` and ``φ'(t_{k+1}) = J(Φ)⁻¹ ω_{k+1}``. ``J`` is the left Jacobian of the rotation
  exponential, ``J(φ) = I + (1 - cos θ)/θ² [φ]× + (θ - sin θ)/θ³ [φ]×²`` (θ = |φ|): the angular velocity
  of ``exp(φ) R_k`` is exactly ``ω = J(φ) φ'``, which :meth:`TimedPath.sample` returns, and its
  derivative, the angular acceleration ``J(φ) φ'' + (dJ/dt) φ'``, exactly too.

So positions, rotations, velocities and angular velocities are continuous at every waypoint (C¹),
and the velocities are the exact derivatives of the sampled poses.

**Velocities not given** (``velocities=None`` or ``angular_velocities=None``) are chosen by
*three-point (parabolic) differences*: at an inner waypoint the derivative at ``t_k`` of the
parabola through the waypoint and its two neighbours (the start state counting as the neighbour
before the first waypoint), ``v_k = (h_{k-1} Δ_k + h_k Δ_{k-1}) / (h_{k-1} + h_k)`` with ``Δ`` the
segments' mean velocities (for rotations, ``Δ`` the rotation vector of each segment over its length)
— Catmull-Rom's tangents for evenly spaced waypoints, second-order accurate for any spacing; and
zero at the last waypoint, where the path comes to rest (a given last velocity must be zero too).

:func:`check_motion_limits` checks a timed path against the pivot frame's motion limits; the leg
rates and the judge are :func:`~fsp_ros.core.motion.check_path`'s. Every input is validated
(:class:`~fsp_ros.core.errors.TrajectoryError`) at a cost bounded by :data:`MAX_WAYPOINTS`.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fsp_ros.core.errors import TrajectoryError, echo, length_of
from fsp_ros.core.kinematics import cross
from fsp_ros.core.motion import MAX_CHECK_SAMPLES, MotionLimits, PathRefusal, Samples
from fsp_ros.core.profile import clip
from fsp_ros.core.rotations import FloatArray, rotation_exp

#: Most waypoints a timed path takes (its cost, and its validation's, are bounded by it).
MAX_WAYPOINTS = 10000
#: Largest rotation (rad) between two consecutive waypoints (the segments' logarithms stay far from π).
MAX_SEGMENT_TURN = math.pi / 2
#: A waypoint's rotation may be this far (max |RᵀR - I|) from a rotation; it is then made exactly one.
ROTATION_TOLERANCE = 1e-6
#: Below this angle (rad) the coefficients of ``J`` and ``dJ/dt`` are taken from their Taylor series.
_SERIES_ANGLE = 0.1


def _jacobian_coefficients(angles: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """For angles θ ``(N,)``: ``a = (1 - cos θ)/θ²``, ``b = (θ - sin θ)/θ³`` (``J = I + a K + b K²``) and
    ``c = a'(θ)/θ``, ``d = b'(θ)/θ`` (their rates: ``da/dt = c (φ·φ')``, ``db/dt = d (φ·φ')``)."""
    small = angles < _SERIES_ANGLE
    t = np.where(small, 1.0, angles)
    t2 = angles * angles
    cos, sin = np.cos(t), np.sin(t)
    a = np.where(small, 1.0 / 2 - t2 / 24 + t2 * t2 / 720 - t2**3 / 40320, (1.0 - cos) / t**2)
    b = np.where(small, 1.0 / 6 - t2 / 120 + t2 * t2 / 5040 - t2**3 / 362880, (t - sin) / t**3)
    c = np.where(small, -1.0 / 12 + t2 / 180 - t2 * t2 / 6720 + t2**3 / 453600,
                 (t * sin + 2.0 * cos - 2.0) / t**4)
    d = np.where(small, -1.0 / 60 + t2 / 1260 - t2 * t2 / 60480 + t2**3 / 4989600,
                 (1.0 - cos) / t**4 - 3.0 * (t - sin) / t**5)
    return a, b, c, d


def angular_velocity_of(phi: FloatArray, rate: FloatArray) -> FloatArray:
    """Angular velocities ``(N, 3)`` of ``exp(φ(t)) R`` (``R`` fixed), ``ω = J(φ) φ'``, for ``φ``, ``φ'`` ``(N, 3)``."""
    a, b, _, _ = _jacobian_coefficients(np.linalg.norm(phi, axis=-1))
    turned = cross(phi, rate)
    return np.asarray(rate + a[:, None] * turned + b[:, None] * cross(phi, turned), dtype=np.float64)


def angular_acceleration_of(phi: FloatArray, rate: FloatArray, acceleration: FloatArray) -> FloatArray:
    """Angular accelerations ``(N, 3)`` of ``exp(φ(t)) R``: ``J(φ) φ'' + (dJ/dt) φ'``, exactly."""
    a, b, c, d = _jacobian_coefficients(np.linalg.norm(phi, axis=-1))
    along = np.einsum("ni,ni->n", phi, rate)[:, None]
    turned = cross(phi, rate)
    pushed = cross(phi, acceleration)
    return np.asarray(
        acceleration + a[:, None] * pushed + b[:, None] * cross(phi, pushed)
        + along * (c[:, None] * turned + d[:, None] * cross(phi, turned)) + b[:, None] * cross(rate, turned),
        dtype=np.float64,
    )


def relative_rotation_vectors(begin: FloatArray, end: FloatArray) -> FloatArray:
    """``log(end_k begin_kᵀ)`` ``(N, 3)`` (rad, fsp_base axes) of rotations ``(N, 3, 3)``, batched: the angle
    by ``atan2`` (well conditioned from 0 to π), the axis from the antisymmetric part (accurate below π,
    which the segments of a timed path stay far from)."""
    m = end @ np.swapaxes(begin, -1, -2)
    axis_sin = 0.5 * np.stack([m[:, 2, 1] - m[:, 1, 2], m[:, 0, 2] - m[:, 2, 0], m[:, 1, 0] - m[:, 0, 1]], axis=-1)
    sine = np.linalg.norm(axis_sin, axis=-1)
    angle = np.arctan2(sine, 0.5 * (np.trace(m, axis1=-2, axis2=-1) - 1.0))
    small = angle < _SERIES_ANGLE
    safe = np.where(small, 1.0, sine)
    ratio = np.where(small, 1.0 + angle**2 / 6 + 7 * angle**4 / 360 + 31 * angle**6 / 15120, angle / safe)
    return np.asarray(axis_sin * ratio[:, None], dtype=np.float64)


def _jacobian_matrices(phi: FloatArray) -> FloatArray:
    """``J(φ)`` ``(N, 3, 3)`` for rotation vectors ``(N, 3)``."""
    eye = np.broadcast_to(np.eye(3), (len(phi), 3, 3))
    return np.stack([angular_velocity_of(phi, np.broadcast_to(eye[:, :, j], phi.shape)) for j in range(3)], axis=-1)


@dataclass(frozen=True)
class _State:
    """The pivot frame at times on given segments, with its accelerations when asked for."""

    positions: FloatArray
    rotations: FloatArray
    linear_velocities: FloatArray
    angular_velocities: FloatArray
    linear_accelerations: FloatArray | None
    angular_accelerations: FloatArray | None


def _coefficients_one(angle: float) -> tuple[float, float]:
    """:func:`_jacobian_coefficients`' ``a``, ``b`` of one angle, on floats."""
    if angle < _SERIES_ANGLE:
        t2 = angle * angle
        return (1.0 / 2 - t2 / 24 + t2 * t2 / 720 - t2 * t2 * t2 / 40320,
                1.0 / 6 - t2 / 120 + t2 * t2 / 5040 - t2 * t2 * t2 / 362880)
    return (1.0 - math.cos(angle)) / (angle * angle), (angle - math.sin(angle)) / (angle * angle * angle)


def _cross_one(a: tuple[float, float, float], b: tuple[float, float, float]) -> tuple[float, float, float]:
    return a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]


@dataclass(frozen=True, eq=False)
class TimedPath:
    """A C¹ path through knots ``(K + 1,)``: the start state at 0, then the waypoints (see the module).

    Build it with :func:`timed_path`, which validates the waypoints and chooses missing velocities.
    """

    knot_times: FloatArray  # (K + 1,) s, 0 first, strictly increasing
    positions: FloatArray  # (K + 1, 3) m
    rotations: FloatArray  # (K + 1, 3, 3)
    linear_velocities: FloatArray  # (K + 1, 3) m/s; zero at the last knot when K > 0
    angular_velocities: FloatArray  # (K + 1, 3) rad/s; zero at the last knot when K > 0

    @cached_property
    def duration(self) -> float:
        """Time until the setpoint rests at the last waypoint (s)."""
        return float(self.knot_times[-1])

    @property
    def target_position(self) -> FloatArray:
        return np.array(self.positions[-1], dtype=np.float64)

    @property
    def target_rotation(self) -> FloatArray:
        return np.array(self.rotations[-1], dtype=np.float64)

    @cached_property
    def _segments(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Per segment ``(K,)``: its length (s), ``Φ`` ``(K, 3)`` and ``φ'`` at its end ``(K, 3)``."""
        lengths = np.diff(self.knot_times)
        turns = relative_rotation_vectors(self.rotations[:-1], self.rotations[1:])
        if len(turns) == 0:
            return lengths, turns, turns.copy()
        rates = np.linalg.solve(_jacobian_matrices(turns), self.angular_velocities[1:, :, None])[..., 0]
        return lengths, turns, np.asarray(rates, dtype=np.float64)

    def sample(self, times: ArrayLike) -> Samples:
        """The pivot frame at ``times`` (s since the start; the start state before it, at rest at the last
        waypoint after the end), batched. One time (a control tick's case) takes :meth:`_sample_one`, the
        same formulas on floats."""
        t = np.atleast_1d(np.asarray(times, dtype=np.float64))
        if t.shape == (1,) and len(self.knot_times) > 1:
            return self._sample_one(t)
        state = self._state(t, self._segment_of(t), accelerations=False)
        return Samples(t, state.positions, state.rotations, state.linear_velocities, state.angular_velocities)

    def accelerations(self, times: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Linear (m/s²) and angular (rad/s²) accelerations ``(N, 3)`` of the pivot frame at ``times``
        (at a waypoint's time, on the segment after it; zero from the end on)."""
        t = np.atleast_1d(np.asarray(times, dtype=np.float64))
        state = self._state(t, self._segment_of(t), accelerations=True)
        assert state.linear_accelerations is not None and state.angular_accelerations is not None
        return state.linear_accelerations, state.angular_accelerations

    def knot_accelerations(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """At each segment's end, on that segment (the left limit): times ``(K,)``, linear and angular
        accelerations ``(K, 3)``. With the right limits (:meth:`accelerations` at the knots) they bound the
        linear acceleration exactly (it is affine on each segment)."""
        count = len(self.knot_times) - 1
        if count == 0:
            return np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3))
        ends = self.knot_times[1:]
        state = self._state(ends, np.arange(count), accelerations=True, ended=np.zeros(count, dtype=bool))
        assert state.linear_accelerations is not None and state.angular_accelerations is not None
        return ends, state.linear_accelerations, state.angular_accelerations

    def _segment_of(self, t: FloatArray) -> NDArray[np.intp]:
        count = len(self.knot_times) - 1
        return np.asarray(clip(np.searchsorted(self.knot_times, t, side="right") - 1, 0, max(count - 1, 0)))

    def _state(self, t: FloatArray, segment: NDArray[np.intp], accelerations: bool,
               ended: NDArray[np.bool_] | None = None) -> _State:
        """The state at times ``t`` on segments ``segment`` (the start state's if there is none); the
        accelerations, if asked for, are zero where ``ended`` (default: from the end on)."""
        n = len(t)
        if len(self.knot_times) == 1:  # no waypoint: the start state, at rest
            zeros = np.zeros((n, 3))
            return _State(np.broadcast_to(self.positions[0], (n, 3)).copy(),
                          np.broadcast_to(self.rotations[0], (n, 3, 3)).copy(),
                          zeros, zeros.copy(), zeros.copy(), zeros.copy())
        lengths, turns, end_rates = self._segments
        k = segment
        h = lengths[k][:, None]
        u = clip((t[:, None] - self.knot_times[k][:, None]) / h, 0.0, 1.0)
        u2, u3 = u * u, u * u * u
        h10, h01, h11 = u3 - 2 * u2 + u, 3 * u2 - 2 * u3, u3 - u2
        d00, d10, d11 = 6 * u2 - 6 * u, 3 * u2 - 4 * u + 1, 3 * u2 - 2 * u  # d01 = -d00
        p_a, p_b = self.positions[k], self.positions[k + 1]
        v_a, v_b = self.linear_velocities[k], self.linear_velocities[k + 1]
        phi_end, w_a, r_b = turns[k], self.angular_velocities[k], end_rates[k]
        positions = p_a + h01 * (p_b - p_a) + h * (h10 * v_a + h11 * v_b)  # H00 + H01 = 1
        linear = d00 * (p_a - p_b) / h + d10 * v_a + d11 * v_b
        phi = h01 * phi_end + h * (h10 * w_a + h11 * r_b)
        rate = -d00 * phi_end / h + d10 * w_a + d11 * r_b
        rotations = np.asarray(rotation_exp(phi) @ self.rotations[k], dtype=np.float64)
        angular = angular_velocity_of(phi, rate)
        if not accelerations:
            return _State(np.asarray(positions, dtype=np.float64), rotations, np.asarray(linear, dtype=np.float64),
                          angular, None, None)
        moving = (t < self.duration if ended is None else ~ended)[:, None]
        s00, s10, s11 = 12 * u - 6, 6 * u - 4, 6 * u - 2  # s01 = -s00
        linear_acceleration = np.where(moving, s00 * (p_a - p_b) / h**2 + (s10 * v_a + s11 * v_b) / h, 0.0)
        curvature = -s00 * phi_end / h**2 + (s10 * w_a + s11 * r_b) / h
        angular_acceleration = np.where(moving, angular_acceleration_of(phi, rate, curvature), 0.0)
        return _State(np.asarray(positions, dtype=np.float64), rotations, np.asarray(linear, dtype=np.float64),
                      angular, np.asarray(linear_acceleration, dtype=np.float64), angular_acceleration)

    @cached_property
    def _floats(self) -> tuple[list[float], list[list[float]], list[list[float]], list[list[float]],
                               list[list[float]], list[list[float]], list[float]]:
        """Knot times, positions, velocities, angular velocities, segment turns and end rates as lists of
        floats, and the segment lengths, for :meth:`_sample_one`."""
        lengths, turns, end_rates = self._segments
        return (self.knot_times.tolist(), self.positions.tolist(), self.linear_velocities.tolist(),
                self.angular_velocities.tolist(), turns.tolist(), end_rates.tolist(), lengths.tolist())

    def _sample_one(self, t: FloatArray) -> Samples:
        """:meth:`sample` at the one time ``t`` ``(1,)``: the batch's formulas on floats and 3-vectors."""
        knots, points, speeds, spins, turns, ends, lengths = self._floats
        k = min(max(bisect.bisect_right(knots, float(t[0])) - 1, 0), len(lengths) - 1)
        h = lengths[k]
        u = min(max((float(t[0]) - knots[k]) / h, 0.0), 1.0)
        u2, u3 = u * u, u * u * u
        h10, h01, h11 = u3 - 2 * u2 + u, 3 * u2 - 2 * u3, u3 - u2
        d00, d10, d11 = 6 * u2 - 6 * u, 3 * u2 - 4 * u + 1, 3 * u2 - 2 * u
        p_a, p_b, v_a, v_b = points[k], points[k + 1], speeds[k], speeds[k + 1]
        phi_end, w_a, r_b = turns[k], spins[k], ends[k]
        position = [p_a[i] + h01 * (p_b[i] - p_a[i]) + h * (h10 * v_a[i] + h11 * v_b[i]) for i in range(3)]
        linear = [d00 * (p_a[i] - p_b[i]) / h + d10 * v_a[i] + d11 * v_b[i] for i in range(3)]
        phi = (h01 * phi_end[0] + h * (h10 * w_a[0] + h11 * r_b[0]), h01 * phi_end[1] + h * (h10 * w_a[1] + h11 * r_b[1]),
               h01 * phi_end[2] + h * (h10 * w_a[2] + h11 * r_b[2]))
        rate = (-d00 * phi_end[0] / h + d10 * w_a[0] + d11 * r_b[0], -d00 * phi_end[1] / h + d10 * w_a[1] + d11 * r_b[1],
                -d00 * phi_end[2] / h + d10 * w_a[2] + d11 * r_b[2])
        angle = math.sqrt(phi[0] * phi[0] + phi[1] * phi[1] + phi[2] * phi[2])
        a, b = _coefficients_one(angle)
        turned = _cross_one(phi, rate)
        twice = _cross_one(phi, turned)
        angular = [rate[i] + a * turned[i] + b * twice[i] for i in range(3)]
        # Rodrigues, exp(φ) = I + sin θ/θ K + (1 - cos θ)/θ² K² (K = [φ]×), then times R_k
        if angle < 1e-8:
            first, second = 1.0 - angle * angle / 6.0, 0.5 - angle * angle / 24.0
        else:
            first, second = math.sin(angle) / angle, a
        x, y, z = phi
        xx, yy, zz, xy, xz, yz = x * x, y * y, z * z, x * y, x * z, y * z
        turn = ((1.0 - second * (yy + zz), -first * z + second * xy, first * y + second * xz),
                (first * z + second * xy, 1.0 - second * (xx + zz), -first * x + second * yz),
                (-first * y + second * xz, first * x + second * yz, 1.0 - second * (xx + yy)))
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = self._rotation_floats[k]
        rotation = [[row[0] * r00 + row[1] * r10 + row[2] * r20, row[0] * r01 + row[1] * r11 + row[2] * r21,
                     row[0] * r02 + row[1] * r12 + row[2] * r22] for row in turn]
        return Samples(t, np.array([position]), np.array([rotation]), np.array([linear]), np.array([angular]))

    @cached_property
    def _rotation_floats(self) -> list[list[list[float]]]:
        return self.rotations.tolist()  # type: ignore[no-any-return]


# -- building and validating ------------------------------------------------------------------------------
def as_finite_array(name: str, value: object, tail: tuple[int, ...], count: int | None = None) -> FloatArray:
    """``value`` as a finite float array of shape ``(count,) + tail`` (``tail`` alone when count is None);
    :class:`TrajectoryError` otherwise. The length is looked at before anything is converted."""
    expected = tail if count is None else (count, *tail)
    length = length_of(value)
    if count is not None and length is not None and length != count:
        raise TrajectoryError(f"{name} must have {count} items (one per waypoint), got {length}")
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError, OverflowError) as error:
        raise TrajectoryError(f"{name} must be numbers of shape {expected}, got {echo(value)}: {error}") from None
    if array.shape != expected:
        raise TrajectoryError(f"{name} must have shape {expected}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        bad = np.argwhere(~np.isfinite(array))[0].tolist()
        raise TrajectoryError(f"{name} must be finite; item {bad} is {float(array[tuple(bad)])!r}")
    return array


def as_rotations(name: str, value: object, count: int | None = None) -> FloatArray:
    """Rotation matrices (made exactly orthonormal, their nearest rotations) within :data:`ROTATION_TOLERANCE`
    of one; :class:`TrajectoryError` otherwise."""
    matrices = as_finite_array(name, value, (3, 3), count)
    batch = matrices.reshape(-1, 3, 3)
    error = np.max(np.abs(np.swapaxes(batch, -1, -2) @ batch - np.eye(3)), axis=(1, 2))
    determinant = np.linalg.det(batch)
    bad = np.flatnonzero((error > ROTATION_TOLERANCE) | (determinant <= 0.0))
    if len(bad):
        index = int(bad[0])
        where = f" item {index}" if count is not None else ""
        raise TrajectoryError(f"{name}{where} is not a rotation matrix: max |RᵀR - I| = {error[index]:.3g} "
                              f"(tolerance {ROTATION_TOLERANCE:g}), det {determinant[index]:.6g}")
    left, _, right = np.linalg.svd(batch)
    return np.asarray((left @ right).reshape(matrices.shape), dtype=np.float64)


def _parabolic(times: FloatArray, values: FloatArray, start_rate: FloatArray) -> FloatArray:
    """Rates at the knots ``(K + 1, 3)`` from the segments' mean rates ``values`` ``(K, 3)``: the start's
    given, the three-point parabolic difference inside, zero at the last knot."""
    lengths = np.diff(times)[:, None]
    rates = np.zeros((len(times), 3))
    rates[0] = start_rate
    if len(lengths) > 1:
        before, after = lengths[:-1], lengths[1:]
        rates[1:-1] = (before * values[1:] + after * values[:-1]) / (before + after)
    return rates


def timed_path(
    limits: MotionLimits,
    position: ArrayLike,
    rotation: ArrayLike,
    linear_velocity: ArrayLike,
    angular_velocity: ArrayLike,
    times_from_start: ArrayLike,
    positions: ArrayLike,
    rotations: ArrayLike,
    velocities: ArrayLike | None = None,
    angular_velocities: ArrayLike | None = None,
) -> TimedPath:
    """The timed path from the pivot frame's state (``(3,)`` m, ``(3, 3)``, m/s, rad/s, fsp_base) through
    waypoints at ``times_from_start`` ``(N,)`` (s, > 0, strictly increasing, the last at most
    ``limits.max_duration``): positions ``(N, 3)``, rotations ``(N, 3, 3)``, optionally velocities and
    angular velocities ``(N, 3)`` (the last zero; chosen by three-point differences when not given).

    :class:`TrajectoryError` names what is wrong: shapes, non-finite values, times, more than
    :data:`MAX_WAYPOINTS` waypoints, a duration beyond the limit, a rotation that is not one, a
    segment turning more than :data:`MAX_SEGMENT_TURN`, a last velocity that is not zero.
    """
    count = length_of(times_from_start)
    if isinstance(times_from_start, str | bytes) or count is None:
        raise TrajectoryError(f"times_from_start must be a sequence of times (s), got {echo(times_from_start)}")
    if count == 0:
        raise TrajectoryError("a timed path needs at least one waypoint")
    if count > MAX_WAYPOINTS:
        raise TrajectoryError(f"a timed path takes at most {MAX_WAYPOINTS} waypoints, got {count}")
    times = as_finite_array("times_from_start", times_from_start, (), count)
    if times[0] <= 0.0:
        raise TrajectoryError(f"times_from_start must be > 0 (the start state is at 0), the first is {float(times[0])!r} s")
    steps = np.diff(times)
    if np.any(steps <= 0.0):
        index = int(np.flatnonzero(steps <= 0.0)[0]) + 1
        raise TrajectoryError(f"times_from_start must increase strictly: waypoint {index} (from 0) at "
                              f"{float(times[index])!r} s follows {float(times[index - 1])!r} s")
    if times[-1] > limits.max_duration:
        raise TrajectoryError(f"the timed path lasts {times[-1]:.6g} s, longer than motion.max_duration "
                              f"{limits.max_duration:g} s")
    knots = np.concatenate([[0.0], times])
    start = as_finite_array("position", position, (3,))
    start_rotation = as_rotations("rotation", rotation)
    start_linear = as_finite_array("linear_velocity", linear_velocity, (3,))
    start_angular = as_finite_array("angular_velocity", angular_velocity, (3,))
    points = np.concatenate([start[None], as_finite_array("positions", positions, (3,), count)])
    turns = np.concatenate([start_rotation[None], as_rotations("rotations", rotations, count)])
    logs = relative_rotation_vectors(turns[:-1], turns[1:])
    angles = np.linalg.norm(logs, axis=1)
    if np.any(angles > MAX_SEGMENT_TURN):
        index = int(np.flatnonzero(angles > MAX_SEGMENT_TURN)[0])
        raise TrajectoryError(f"waypoint {index} (from 0) turns {angles[index]:.4g} rad from the one before, more than "
                              f"{MAX_SEGMENT_TURN:.4g} rad: add waypoints in between")
    lengths = np.diff(knots)[:, None]
    if velocities is None:
        linear = _parabolic(knots, np.diff(points, axis=0) / lengths, start_linear)
    else:
        linear = np.concatenate([start_linear[None], as_finite_array("velocities", velocities, (3,), count)])
    if angular_velocities is None:
        angular = _parabolic(knots, logs / lengths, start_angular)
    else:
        given = as_finite_array("angular_velocities", angular_velocities, (3,), count)
        angular = np.concatenate([start_angular[None], given])
    for name, values in (("velocities", linear), ("angular_velocities", angular)):
        if np.any(values[-1] != 0.0):
            raise TrajectoryError(f"{name} at the last waypoint must be zero (the path rests there), "
                                  f"got {values[-1].tolist()}")
        if not np.all(np.isfinite(values)):
            raise TrajectoryError(f"the waypoints' {name} are not finite (waypoints too close in time)")
    return TimedPath(knots, points, turns, linear, angular)


def check_motion_limits(path: TimedPath, limits: MotionLimits, interval: float) -> PathRefusal | None:
    """The first time a timed path exceeds a motion limit of the pivot frame (its linear or angular
    velocity or acceleration, ``motion.max_*``), as a refusal of category ``motion_limit``; None within.

    Sampled every ``interval`` s (at most :data:`~fsp_ros.core.motion.MAX_CHECK_SAMPLES` samples) and at
    every waypoint from both sides, where the linear acceleration (affine on each segment) peaks.
    """
    if not (math.isfinite(interval) and interval > 0.0):
        raise TrajectoryError(f"the check interval must be a finite number > 0 (s), got {interval!r}")
    duration = path.duration
    count = int(min(MAX_CHECK_SAMPLES, max(2, math.ceil(duration / interval) + 1)))
    grid = np.unique(np.concatenate([np.linspace(0.0, duration, count), path.knot_times]))
    samples = path.sample(grid)
    linear_acceleration, angular_acceleration = path.accelerations(grid)
    ends, end_linear, end_angular = path.knot_accelerations()
    checks = (
        ("linear velocity", "max_linear_velocity", "m/s", grid, samples.linear_velocities),
        ("angular velocity", "max_angular_velocity", "rad/s", grid, samples.angular_velocities),
        ("linear acceleration", "max_linear_acceleration", "m/s²", grid, linear_acceleration),
        ("angular acceleration", "max_angular_acceleration", "rad/s²", grid, angular_acceleration),
        ("linear acceleration", "max_linear_acceleration", "m/s²", ends, end_linear),
        ("angular acceleration", "max_angular_acceleration", "rad/s²", ends, end_angular),
    )
    first: tuple[float, int, str, str, str, float] | None = None
    for order, (what, name, unit, times, vectors) in enumerate(checks):
        sizes = np.linalg.norm(vectors, axis=1)
        over = np.flatnonzero(sizes > getattr(limits, name))
        if len(over) and (first is None or times[over[0]] < first[0]):
            first = (float(times[over[0]]), order, what, name, unit, float(sizes[over[0]]))
    if first is None:
        return None
    time, _, what, name, unit, size = first
    return PathRefusal(
        time, "motion_limit", None,
        f"at t = {time:.3f} s of {duration:.3f} s along the move: the pivot's {what} would be {size:.4g} {unit}, "
        f"limit motion.{name} {getattr(limits, name):g} {unit}",
    )
