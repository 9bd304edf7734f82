"""Limited trajectories of the pivot frame: straight line + shortest rotation, one time-scaled profile.

A move goes from the current setpoint ``(p0, R0)`` to a target ``(p1, R1)`` of the *pivot frame*
(the frame at ``pivot`` in fsp_platform, axes of fsp_platform): position along the straight line
``p0 + s Δp`` and orientation along the shortest rotation ``exp(s θ) R0`` (``θ`` the rotation vector
of ``R1 R0ᵀ``, fsp_base axes). One path parameter ``s(t)`` drives all six axes so they arrive
together; its profile is time-optimal with constant-acceleration pieces under the caps the limits
give it (linear and angular velocity and acceleration, and the fastest leg, whose rate is
``s' · dℓ/ds``).

A move that starts while the setpoint moves keeps the velocity continuous: the part of the
current velocity along the new path is the profile's initial speed; the rest decays as a blend
``v⊥ h(t)``, ``h(t) = t (1 - t/τ)²`` (``h(0) = 0``, ``h'(0) = 1``, zero after ``τ``), with ``τ``
long enough for the acceleration limits. Limits are shared between the profile and the blend, and
:func:`check_path` verifies the result on samples before anything moves.

Any motion of the pivot frame that can be sampled is a :class:`Path` (a :class:`Trajectory`, a timed
path of waypoints in :mod:`~fsp_ros.core.timed_path`, a twist or a stop in
:mod:`~fsp_ros.core.twist_path`); :func:`check_path` and :func:`peak_usage` judge any of them, and
:func:`check_path` also keeps a path inside the soft limits of a work frame when given a
:class:`PoseLimits` (:class:`~fsp_ros.core.frames.WorkspaceLimits`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike

from fsp_ros.core.command import CommandPolicy, Refusal, judge
from fsp_ros.core.errors import ConfigError
from fsp_ros.core.kinematics import cross, leg_lengths, solve_inverse, statics_jacobian
from fsp_ros.core.platform import Platform
from fsp_ros.core.profile import Profile, clip, time_optimal_profile
from fsp_ros.core.rotations import FloatArray, RotationAxis, rotation_exp, rotation_log, rotations_about

#: Path samples used to find the fastest leg's ``max |dℓ/ds|`` when planning.
PLANNING_SAMPLES = 201
#: Fraction of each limit the planner aims for (the rest absorbs sampling and rounding).
PLANNING_MARGIN = 0.99
#: Largest number of leg-rate samples, and of judged poses, :func:`check_path` takes (a move longer than
#: ``MotionLimits.max_duration`` is refused before it is checked, so the cost stays bounded).
MAX_CHECK_SAMPLES = 100000
#: Interval (s) of the poses :func:`check_path` judges between the end points and the legs' extrema.
CHECK_INTERVAL = 0.01
#: Largest share of the acceleration limits a decaying blend takes from the profile.
MAX_BLEND_ACCELERATION_SHARE = 0.5
#: Fractions of the speed caps tried, fastest first, for a profile that runs with a blend.
BLEND_SPEED_ROOMS = (1.0, 0.85, 0.7, 0.55, 0.4, 0.25, 0.1)
#: Largest number of samples :func:`peak_usage` takes along a trajectory (all of them without a sample
#: interval).
USAGE_SAMPLES = 501


@dataclass(frozen=True)
class MotionLimits:
    """Limits of a move of the pivot frame (m/s, m/s², rad/s, rad/s², and its longest duration in s);
    each leg's speed limit is the platform's."""

    max_linear_velocity: float = 0.005
    max_linear_acceleration: float = 0.05
    max_angular_velocity: float = 0.05
    max_angular_acceleration: float = 0.5
    max_duration: float = 300.0  # s: a longer move is refused before it is checked

    def __post_init__(self) -> None:
        for name in ("max_linear_velocity", "max_linear_acceleration", "max_angular_velocity",
                     "max_angular_acceleration", "max_duration"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"{name} must be a finite number > 0, got {value!r}")


@dataclass(frozen=True)
class Samples:
    """The pivot frame along a trajectory at ``times`` (SI units, fsp_base axes)."""

    times: FloatArray  # (N,) s since the move started
    positions: FloatArray  # (N, 3) pivot point, m
    rotations: FloatArray  # (N, 3, 3)
    linear_velocities: FloatArray  # (N, 3) of the pivot point, m/s
    angular_velocities: FloatArray  # (N, 3) rad/s


class Path(Protocol):
    """A motion of the pivot frame the controller can follow: sampled at any times (s since its
    start; before it, its start; after ``duration``, at rest at the target)."""

    @property
    def duration(self) -> float:
        """Time until the setpoint rests at the target (s)."""
        ...

    @property
    def target_position(self) -> FloatArray:
        """(3,) where the pivot point rests at the end, m (fsp_base)."""
        ...

    @property
    def target_rotation(self) -> FloatArray:
        """(3, 3) the pivot frame's rotation at the end."""
        ...

    def sample(self, times: ArrayLike) -> Samples:
        """The pivot frame at ``times`` (a scalar or ``(N,)``), batched: always ``(N, ...)`` arrays."""
        ...


@dataclass(frozen=True)
class Trajectory:
    """A move of the pivot frame: straight line and shortest rotation under ``profile``, plus a blend."""

    start_position: FloatArray  # (3,) m
    start_rotation: FloatArray  # (3, 3)
    displacement: FloatArray  # (3,) Δp, m
    rotation_vector: FloatArray  # (3,) θ, rad (fsp_base axes)
    profile: Profile  # s from 0 to 1
    blend_linear: FloatArray  # (3,) v⊥ of the pivot point, m/s
    blend_angular: FloatArray  # (3,) ω⊥, rad/s
    blend_time: float  # τ, s

    @cached_property
    def duration(self) -> float:
        """Time until the setpoint rests at the target (s)."""
        return max(self.profile.duration, self.blend_time)

    @cached_property
    def _path_axis(self) -> RotationAxis:
        return RotationAxis.of(self.rotation_vector)

    @cached_property
    def _blend_axis(self) -> RotationAxis:
        return RotationAxis.of(self.blend_angular)

    @property
    def target_position(self) -> FloatArray:
        return np.asarray(self.start_position + self.displacement, dtype=np.float64)

    @property
    def target_rotation(self) -> FloatArray:
        return np.asarray(rotation_exp(self.rotation_vector) @ self.start_rotation, dtype=np.float64)

    def sample(self, times: ArrayLike) -> Samples:
        """The pivot frame at ``times`` (s since the start; held at the target after the end).

        One time (the controller's tick) takes :meth:`_sample_one`: the same formulas on floats
        and 3-vectors, without the batch's per-array overhead.
        """
        t = np.atleast_1d(np.asarray(times, dtype=np.float64))
        if t.shape == (1,):
            return self._sample_one(t)
        s, speed, _ = self.profile.evaluate(t)
        if self.blend_time > 0.0:
            inside = clip(t, 0.0, self.blend_time) / self.blend_time
            h = np.where(t < self.blend_time, t * (1.0 - inside) ** 2, 0.0)
            h_rate = np.where(t < self.blend_time, (1.0 - inside) * (1.0 - 3.0 * inside), 0.0)
        else:
            h = h_rate = np.zeros_like(t)
        path_rotation = self._path_axis.rotations(s) @ self.start_rotation
        positions = self.start_position + s[:, None] * self.displacement + h[:, None] * self.blend_linear
        linear = speed[:, None] * self.displacement + h_rate[:, None] * self.blend_linear
        if self.blend_time > 0.0:
            blend_rotation = self._blend_axis.rotations(h)
            turned = np.einsum("nij,j->ni", blend_rotation, self.rotation_vector)
            angular = h_rate[:, None] * self.blend_angular + turned * speed[:, None]
            rotations = blend_rotation @ path_rotation
        else:
            angular, rotations = speed[:, None] * self.rotation_vector, path_rotation
        return Samples(
            times=t,
            positions=np.asarray(positions, dtype=np.float64),
            rotations=np.asarray(rotations, dtype=np.float64),
            linear_velocities=np.asarray(linear, dtype=np.float64),
            angular_velocities=np.asarray(angular, dtype=np.float64),
        )

    def _sample_one(self, t: FloatArray) -> Samples:
        """:meth:`sample` at the one time ``t`` ``(1,)``, term by term as the batch computes it."""
        time = float(t[0])
        s, speed = self.profile.position_speed(time)
        blend_time = self.blend_time
        h = h_rate = 0.0
        if blend_time > 0.0 and time < blend_time:
            inside = max(time, 0.0) / blend_time
            h, h_rate = time * ((1.0 - inside) * (1.0 - inside)), (1.0 - inside) * (1.0 - 3.0 * inside)
        path_rotation = self._path_axis.rotation(s) @ self.start_rotation
        position = self.start_position + s * self.displacement + h * self.blend_linear
        linear = speed * self.displacement + h_rate * self.blend_linear
        if blend_time > 0.0:
            blend_rotation = self._blend_axis.rotation(h)
            turned = np.einsum("ij,j->i", blend_rotation, self.rotation_vector)  # as the batch sums it
            angular = h_rate * self.blend_angular + turned * speed
            rotation = blend_rotation @ path_rotation
        else:
            angular, rotation = speed * self.rotation_vector, path_rotation
        return Samples(times=t, positions=position[None], rotations=rotation[None],
                       linear_velocities=linear[None], angular_velocities=angular[None])


def origin_poses(positions: FloatArray, rotations: FloatArray, pivot: FloatArray) -> FloatArray:
    """Platform-origin positions ``(N, 3)`` of pivot-frame poses: ``p = p_pivot - R pivot`` (m)."""
    return np.asarray(positions - rotations @ pivot, dtype=np.float64)


def pivot_positions(positions: FloatArray, rotations: FloatArray, pivot: FloatArray) -> FloatArray:
    """Pivot positions ``(N, 3)`` of platform-origin poses: ``p_pivot = p + R pivot`` (m)."""
    return np.asarray(positions + rotations @ pivot, dtype=np.float64)


def plan(
    platform: Platform,
    limits: MotionLimits,
    pivot: ArrayLike,
    start_position: ArrayLike,
    start_rotation: ArrayLike,
    target_position: ArrayLike,
    target_rotation: ArrayLike,
    linear_velocity: ArrayLike = (0.0, 0.0, 0.0),
    angular_velocity: ArrayLike = (0.0, 0.0, 0.0),
    sample_interval: float | None = None,
) -> Trajectory:
    """The move of the pivot frame from a setpoint moving at the given velocity to a target at rest; a
    blend's limits are checked as :func:`peak_usage` samples them (``sample_interval``: the control period, s)."""
    p0 = np.asarray(start_position, dtype=np.float64)
    r0 = np.asarray(start_rotation, dtype=np.float64)
    arm = np.asarray(pivot, dtype=np.float64)
    displacement = np.asarray(target_position, dtype=np.float64) - p0
    theta = rotation_log(np.asarray(target_rotation, dtype=np.float64) @ r0.T)
    v0 = np.asarray(linear_velocity, dtype=np.float64)
    w0 = np.asarray(angular_velocity, dtype=np.float64)
    # the part of the velocity along the path, in the metric that weighs each axis by its limit
    weights_linear, weights_angular = 1.0 / limits.max_linear_velocity**2, 1.0 / limits.max_angular_velocity**2
    norm = weights_linear * float(displacement @ displacement) + weights_angular * float(theta @ theta)
    along = 0.0 if norm == 0.0 else (weights_linear * float(displacement @ v0) + weights_angular * float(theta @ w0)) / norm
    blend_linear, blend_angular = v0 - along * displacement, w0 - along * theta
    blending = bool(np.any(blend_linear) or np.any(blend_angular))
    blend_share = _blend_acceleration_share(v0, w0, blend_linear, blend_angular) if blending else 0.0
    # the blend's |h''| peaks at 4/τ: τ keeps it within its share of each acceleration limit
    blend_time = 4.0 * max(
        float(np.linalg.norm(blend_linear)) / (limits.max_linear_acceleration * blend_share),
        float(np.linalg.norm(blend_angular)) / (limits.max_angular_acceleration * blend_share),
    ) if blending else 0.0
    # the leg rate along the path is s' dℓ/ds; dℓ/ds from the path's leg lengths
    grid = np.linspace(0.0, 1.0, PLANNING_SAMPLES)
    rotations = rotations_about(theta, grid) @ r0
    positions = p0 + grid[:, None] * displacement
    lengths = leg_lengths(platform, origin_poses(positions, rotations, arm), rotations)
    slope = float(np.max(np.abs(np.gradient(lengths, grid, axis=0)))) / PLANNING_MARGIN
    caps_speed = [math.inf]
    caps_acceleration = [math.inf]
    linear, angular = float(np.linalg.norm(displacement)), float(np.linalg.norm(theta))
    if linear > 0.0:
        caps_speed.append(limits.max_linear_velocity / linear)
        caps_acceleration.append(limits.max_linear_acceleration / linear)
    if angular > 0.0:
        caps_speed.append(limits.max_angular_velocity / angular)
        caps_acceleration.append(limits.max_angular_acceleration / angular)
    if slope > 0.0:
        caps_speed.append(platform.max_leg_velocity / slope)

    def build(speed_room: float) -> Trajectory:
        if len(caps_acceleration) == 1:  # no displacement: only the blend moves
            profile = Profile(0.0, np.zeros(0), np.zeros(0))
        else:
            profile = time_optimal_profile(
                1.0, along, PLANNING_MARGIN * speed_room * min(caps_speed),
                PLANNING_MARGIN * (1.0 - blend_share) * min(caps_acceleration),
            )
        return Trajectory(p0, r0, displacement, theta, profile, blend_linear, blend_angular, blend_time)

    if not blending:
        return build(1.0)
    # while the blend decays, profile and blend add up: the fastest cruise at which their sum keeps
    # every limit (checked on samples)
    for speed_room in BLEND_SPEED_ROOMS:
        trajectory = build(speed_room)
        if peak_usage(platform, limits, arm, trajectory, sample_interval) <= 1.0:
            break
    return trajectory


def _blend_acceleration_share(linear_velocity: FloatArray, angular_velocity: FloatArray,
                              blend_linear: FloatArray, blend_angular: FloatArray) -> float:
    """The share of the acceleration limits a blend gets: the fraction of the velocity that leaves the
    new path, at most :data:`MAX_BLEND_ACCELERATION_SHARE`.

    A target that turns the motion a little (a stream's next point) leaves the profile nearly all of
    the acceleration, so the setpoint can stop late and follow closely; the blend then lasts
    ``τ ≤ 4 |v| / a``, as long as a full stop from ``v`` at a quarter of the limit. A sharp turn
    shares the limits half and half."""
    share = 0.0
    for blend, velocity in ((blend_linear, linear_velocity), (blend_angular, angular_velocity)):
        leaving, whole = float(np.linalg.norm(blend)), float(np.linalg.norm(velocity))
        if leaving > 0.0:  # a blend with no velocity of its axis (the other axis's along-path part) takes the most
            share = max(share, leaving / whole if leaving < whole else 1.0)
    return min(MAX_BLEND_ACCELERATION_SHARE, share)


def peak_usage(platform: Platform, limits: MotionLimits, pivot: FloatArray, trajectory: Path,
               sample_interval: float | None = None) -> float:
    """Largest fraction of a limit a trajectory uses: pivot speed and acceleration, leg rate, on
    :data:`USAGE_SAMPLES` samples; with a ``sample_interval`` (s, the control period), on no more samples
    than one per interval, as the commands see the move (a short move costs that much less)."""
    count = USAGE_SAMPLES if sample_interval is None else int(
        min(USAGE_SAMPLES, max(2, math.ceil(trajectory.duration / sample_interval) + 1)))
    times = np.linspace(0.0, trajectory.duration, count)
    samples = trajectory.sample(times)
    step = np.diff(times)[:, None]
    linear_acceleration = np.linalg.norm(np.diff(samples.linear_velocities, axis=0) / step, axis=1)
    angular_acceleration = np.linalg.norm(np.diff(samples.angular_velocities, axis=0) / step, axis=1)
    rates = np.abs(leg_rates(platform, samples, pivot))
    return float(max(
        np.max(np.linalg.norm(samples.linear_velocities, axis=1)) / limits.max_linear_velocity,
        np.max(np.linalg.norm(samples.angular_velocities, axis=1)) / limits.max_angular_velocity,
        np.max(linear_acceleration) / limits.max_linear_acceleration,
        np.max(angular_acceleration) / limits.max_angular_acceleration,
        np.max(rates) / platform.max_leg_velocity,
    ))


@dataclass(frozen=True)
class PathRefusal:
    """Why a move is refused: the first failing sample (time along the move, leg, limit)."""

    time: float  # s along the move
    category: str  # a judge refusal category, "leg_velocity", "soft_limit" (frames) or "motion_limit" (timed_path)
    leg: int | None  # 0-based
    reason: str


def leg_rates(platform: Platform, samples: Samples, pivot: FloatArray) -> FloatArray:
    """Rates of the geometric leg lengths ``(N, 6)`` (m/s) along samples: ``u_i · (v_o + ω × R b_i)``,
    the statics Jacobian times the platform origin's twist ``[v_o; ω]``."""
    arm = samples.rotations @ pivot
    jacobian, _, _ = statics_jacobian(platform, samples.positions - arm, samples.rotations)
    twist = np.empty((len(samples.times), 6))
    twist[:, :3] = samples.linear_velocities - cross(samples.angular_velocities, arm)
    twist[:, 3:] = samples.angular_velocities
    return np.asarray(np.einsum("nkj,nj->nk", jacobian, twist), dtype=np.float64)


class PoseLimits(Protocol):
    """Limits on the poses of a path besides the judge's (the soft limits of a work frame:
    :class:`~fsp_ros.core.frames.WorkspaceLimits`)."""

    def first_violation(self, times: FloatArray, positions: FloatArray, rotations: FloatArray,
                        duration: float | None = None) -> PathRefusal | None:
        """The first of the pivot-frame poses ``(N, 3)``, ``(N, 3, 3)`` at ``times`` ``(N,)`` (s, increasing,
        along a move of ``duration`` s) outside the limits, or None."""
        ...


def check_path(
    platform: Platform,
    trajectory: Path,
    pivot: ArrayLike,
    policy: CommandPolicy,
    disturbance: ArrayLike | None,
    correction: ArrayLike | None,
    sample_interval: float,
    workspace: PoseLimits | None = None,
) -> PathRefusal | None:
    """Judge a move before it starts: every leg's rate, the soft limits, and the command at enough poses.

    The leg rates are checked against ``platform.max_leg_velocity`` every ``sample_interval`` s
    (the control period). Commands are judged by :func:`judge` at the end points, every
    :data:`CHECK_INTERVAL` s, and wherever a leg's rate changes sign (its length's extremum,
    located between two rate samples), so that no leg's extremum is missed.

    With a ``workspace``, its limits (the soft limits of the tool frame in the work frame) are
    checked on the same poses: those of the leg-rate samples and those judged. A leg too fast is
    refused first, as without a workspace; among the poses, the earliest that fails wins, the soft
    limit before the judge at the same time. Without a workspace, or with one that has no finite
    limit, the outcome is that of the leg rates and the judge alone.
    """
    arm = np.asarray(pivot, dtype=np.float64)
    duration = trajectory.duration
    count = int(min(MAX_CHECK_SAMPLES, max(2, math.ceil(duration / sample_interval) + 1)))
    dense = trajectory.sample(np.linspace(0.0, duration, count))
    rates = leg_rates(platform, dense, arm)
    over = np.abs(rates) > platform.max_leg_velocity
    if np.any(over):
        index, leg = (int(i) for i in np.argwhere(over)[0])
        time = float(dense.times[index])
        return PathRefusal(
            time, "leg_velocity", leg,
            f"at t = {time:.3f} s of {duration:.3f} s along the move: leg {leg + 1} would move at "
            f"{abs(rates[index, leg]):.4g} m/s, limit leg.max_velocity {platform.max_leg_velocity:g} m/s",
        )
    # where a rate changes sign, the zero crossing by linear interpolation between the samples
    before, after = rates[:-1], rates[1:]
    turning = np.argwhere(before * after < 0.0)
    extrema = [
        dense.times[i] + (dense.times[i + 1] - dense.times[i]) * before[i, leg] / (before[i, leg] - after[i, leg])
        for i, leg in turning
    ]
    coarse = np.linspace(0.0, duration, int(min(MAX_CHECK_SAMPLES, max(2, math.ceil(duration / CHECK_INTERVAL) + 1))))
    times = np.unique(np.concatenate([coarse, np.asarray(extrema, dtype=np.float64)]))
    samples = trajectory.sample(times)
    outside: PathRefusal | None = None
    if workspace is not None:
        found = [refusal for refusal in (
            workspace.first_violation(dense.times, dense.positions, dense.rotations, duration),
            workspace.first_violation(times, samples.positions, samples.rotations, duration),
        ) if refusal is not None]
        outside = min(found, key=lambda refusal: refusal.time) if found else None
    if outside is not None:  # only the poses before it can fail first
        keep = times < outside.time
        times = times[keep]
        samples = Samples(times, samples.positions[keep], samples.rotations[keep],
                          samples.linear_velocities[keep], samples.angular_velocities[keep])
        if len(times) == 0:
            return outside
    origins = origin_poses(samples.positions, samples.rotations, arm)
    solution = solve_inverse(platform, origins, samples.rotations, disturbance, compensate=policy.compensate)
    for time, verdict in zip(times, judge(platform, solution, policy, correction), strict=True):
        if isinstance(verdict, Refusal):
            return PathRefusal(float(time), verdict.category, verdict.leg,
                               f"at t = {time:.3f} s of {duration:.3f} s along the move: {verdict.reason}")
    return outside
