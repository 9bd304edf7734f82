"""The leg-length controller: setpoint along a checked trajectory, model compensation, feedback
correction and load estimation, one tick at a time (ROS-free; ik_node runs it on a timer).

Per tick at time ``t`` (s, the node clock) for the setpoint ``(p_s, R_s)`` of the pivot frame:

- geometric lengths ``ℓ_s`` and forces ``f`` under the load in use (``load_source``: the
  ``load_wrench`` topic, the estimate below, or nominal gravity), model compression ``δ_m = f / k``;
- the command ``L = ℓ_s + δ_m + c`` and voltage ``V = (δ_m + c) / (n d33)``, judged by
  :func:`~fsp_ros.core.command.judge` with the per-leg correction ``c``;
- whether it is sent: when a commanded length differs by more than ``command_deadband`` from the
  command in force, or ``1 / hold_rate`` has passed since the last one was sent (a refused tick
  sends the held command again at that rate). The tick's :attr:`TickResult.sent` says what to send.

Each sent command is kept in a :class:`CommandHistory`, so that feedback stamped ``t_f`` is compared
with what was in force at the plant then (a command computed but not sent never reached it). For
measured lengths ``ℓ_m`` at ``t_f``:

- correction (``integral``): per leg, ``c ← c(t_f) + (the mean of the errors ℓ_s(t_f) - ℓ_m taken under
  that command, weighted by min(gain · Δt, 1) and at most one full step)``, from the correction
  that command applied, bounded by ``correction_limit``, held while the setpoint moves and for
  ``settle_time`` after, frozen without feedback for ``feedback_timeout``; the law and its reasons
  are written once in doc/design.md ("The feedback correction");
- load estimate: ``f̂ = k (L(t_f) - ℓ_m)``, external wrench ``ŵ = -Jᵀ f̂`` (gravity included,
  fsp_base axes, about the platform origin), low-passed with ``estimate_time_constant``; its mass
  ``-ŵ_z / g`` and the horizontal centre-of-mass offset from the moments.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from fsp_ros.core.command import Command, Refusal, judge
from fsp_ros.core.command_history import CommandHistory
from fsp_ros.core.controller_settings import ControllerSettings
from fsp_ros.core.errors import ConfigError, TrajectoryError
from fsp_ros.core.frames import TwistFrame, WorkspaceLimits, pose_violation
from fsp_ros.core.kinematics import gravity_wrench, solve_inverse
from fsp_ros.core.load_estimate import LoadEstimate, estimate_load, load_of_wrench
from fsp_ros.core.motion import MotionLimits, Path, PathRefusal, check_path, origin_poses, plan
from fsp_ros.core.platform import Platform
from fsp_ros.core.rotations import FloatArray, rotation_log
from fsp_ros.core.supervision import ErrorSample, FollowingErrorMonitor, OnTargetJudge, OnTargetWindow
from fsp_ros.core.timed_path import MAX_WAYPOINTS, as_finite_array, as_rotations, check_motion_limits, timed_path
from fsp_ros.core.twist_path import stopping_path, twist_path

#: load_wrench samples kept to look up the load at a feedback stamp.
DISTURBANCE_LOG_LENGTH = 64
#: s, the round-off of tick times allowed when the hold period is due (ticks at k / control_rate).
HOLD_TOLERANCE = 1e-9
#: Bisection steps for the largest share of a twist whose path passes the check (1/64 of the twist).
TWIST_BISECTION_STEPS = 6

#: The pivot frame's state: position (m), rotation, linear (m/s) and angular velocity (rad/s), fsp_base.
State = tuple[FloatArray, FloatArray, FloatArray, FloatArray]


class Feedback(enum.Enum):
    """What became of a feedback sample."""

    USED = "used"
    UNMATCHED = "unmatched"  # no command in force at its stamp, or out of order / repeated
    AHEAD = "ahead"  # stamped further ahead of the clock than feedback_stamp_tolerance: refused


class MotionState(enum.Enum):
    """What the setpoint does."""

    MOVING = "moving"
    HOLDING = "holding"
    REFUSED = "refused"  # holding (or still moving) after the last target was refused


@dataclass(frozen=True)
class TickResult:
    """What one tick gives: the setpoint, its command or why the last one is held, and what to send."""

    position: FloatArray  # (3,) setpoint of the pivot point, m
    rotation: FloatArray  # (3, 3)
    verdict: Command | Refusal
    sent: Command | None  # the command to send now (the verdict, or the held one again); None: send nothing


@dataclass(frozen=True)
class PlannedMove:
    """A checked move ready to start: from ``base`` (the move it leaves at its clock ``switch``; None
    and None from rest) at the node clock ``start`` (s), planned at the controller's ``revision``."""

    trajectory: Path
    base: Path | None
    switch: float | None
    start: float
    revision: int = 0
    scale: float = 1.0  # the share of a twist its path keeps (1: the whole twist)
    limited_by: str = ""  # why a twist was scaled down: the refusal of the whole twist


@dataclass(frozen=True)
class PoseCheck:
    """A check of moves through poses (nothing moved): the first refusal and the index of its pose, the
    duration of the moves up to it (s), and the command at the end when all pass."""

    refusal: PathRefusal | None
    failing_pose: int | None
    duration: float
    end: Command | None


@dataclass(frozen=True)
class _Entry:
    """What the history keeps of a command besides its time and lengths (m; Jacobian (6, 6); N / N·m)."""

    correction: FloatArray  # the correction it applies (less than c when clamped)
    jacobian: FloatArray
    disturbance: FloatArray  # the disturbance its model compression was computed for
    position: FloatArray  # (3,) the setpoint it commands: pivot position, m
    rotation: FloatArray  # (3, 3)


@dataclass(frozen=True)
class _Computed:
    """A tick's setpoint and verdict, with its history entry if it is a command."""

    position: FloatArray
    rotation: FloatArray
    verdict: Command | Refusal
    entry: _Entry | None


class Controller:
    """Setpoint, correction and load estimate of the platform; the command of each tick."""

    def __init__(self, platform: Platform, settings: ControllerSettings) -> None:
        self.platform = platform
        self.settings = settings
        self.state = MotionState.HOLDING  # the home pose from the start
        self.trajectory: Path | None = None
        self.pending: PlannedMove | None = None  # an accepted move not yet started
        self.move_clock = 0.0  # s along the current move
        self.last_tick: float | None = None  # s
        self.hold_position = platform.home_position + settings.pivot  # the pivot at home
        self.hold_rotation = np.eye(3)
        self.correction = np.zeros(6)
        self.history = CommandHistory()
        self.command: Command | None = None  # the command in force: the last one sent
        self._in_force: _Entry | None = None  # its history entry
        self.sent_at = -math.inf  # s, when a command was last sent
        self.disturbance = np.zeros(6)  # latest load_wrench (topic), N / N·m
        self.disturbance_log: list[tuple[float, FloatArray]] = []  # (valid from, wrench), oldest first
        self.disturbance_time: float | None = None
        self.estimate: LoadEstimate | None = None
        self.feedback_time: float | None = None  # node clock of the latest feedback, s
        self.feedback_stamp: float | None = None  # its stamp, s
        self.last_error = np.full(6, np.nan)  # ℓ_s(t_f) - ℓ_m of the latest feedback, m
        # the samples integrated under the command in force at the latest feedback: its send time, Σ α_i, Σ α_i e_i (m)
        self._integrated: tuple[float, float, FloatArray] | None = None
        self._held: tuple[tuple[int, int, bytes, bytes], _Computed] | None = None  # the held verdict and its inputs
        self.moved_until = -math.inf  # s, when the last move ended (the legs may still lag behind it)
        self.moves = 0
        self.refused = 0
        self.rate_limited = 0  # commands brought within leg.max_velocity of the one in force
        self.feedback_ahead = 0
        self.last_refusal = ""
        self.tick_refusals = 0
        self.feedback_unmatched = 0
        self.enabled = True  # disabled: no new moves, the command held
        self.revision = 0  # raised by halt, stop, disable and a change of frames: moves planned before are refused
        self.revision_reason = ""  # why the revision was last raised (the refusal of a move planned before)
        self.time_lost = 0.0  # s the moves fell behind the node clock by: late ticks beyond max_catch_up, refused ticks
        self.halts = 0
        self.halted_at: float | None = None  # node clock of the last halt, s
        self.following = FollowingErrorMonitor()
        self.on_target_judge = OnTargetJudge()
        self.estimate_time: float | None = None  # node clock of the latest pose estimate, s
        self.estimate_pose: tuple[FloatArray, FloatArray] | None = None  # its pivot position (m) and rotation
        self.goal_window: OnTargetWindow | None = None  # a goal's own windows, in place of settings.on_target
        self.estimates_unmatched = 0

    # -- inputs -----------------------------------------------------------------------------------
    def configure(self, platform: Platform, settings: ControllerSettings) -> None:
        """New parameters: they apply from the next tick (the move in progress goes on). New frames or soft
        limits refuse the moves planned before them (their targets and checks were of the old ones)."""
        old = self.settings
        self.platform, self.settings = platform, settings
        if settings.frames != old.frames or settings.soft_limits != old.soft_limits:
            self._new_revision("planned before the frames or soft limits changed: send it again")

    def _new_revision(self, reason: str) -> None:
        self.revision += 1
        self.revision_reason = reason

    def set_disturbance(self, wrench: ArrayLike, now: float, stamp: float | None = None) -> None:
        """The latest ``load_wrench`` (the disturbance on top of gravity), received at ``now`` and
        valid from ``stamp`` (s, its header; default ``now``)."""
        self.disturbance = np.asarray(wrench, dtype=np.float64)
        self.disturbance_time = now
        self.disturbance_log.append((now if stamp is None else stamp, self.disturbance))
        del self.disturbance_log[:-DISTURBANCE_LOG_LENGTH]

    def disturbance_at(self, stamp: float) -> FloatArray:
        """The load_wrench valid at ``stamp`` (the newest stamped at or before it; else the oldest kept)."""
        for valid_from, wrench in reversed(self.disturbance_log):
            if valid_from <= stamp:
                return wrench
        return self.disturbance_log[0][1] if self.disturbance_log else np.zeros(6)

    def expire_inputs(self) -> None:
        """The clock jumped: the wrench and the feedback received so far are stale, the command history
        (times of the old clock) is forgotten and the next tick sends its command, the move's clock
        restarts its tick count."""
        if self.disturbance_time is not None:
            self.disturbance_time = -math.inf
        if self.feedback_time is not None:
            self.feedback_time = -math.inf
        self.disturbance_log.clear()
        self.history = CommandHistory()
        self.sent_at = -math.inf
        self._integrated = None
        self.feedback_stamp = None
        self.last_tick = None
        self._held = None

    def wrench_age(self, now: float) -> float | None:
        """Seconds since the last load_wrench, None if none arrived."""
        return None if self.disturbance_time is None else now - self.disturbance_time

    def load_in_use(self, rotation: FloatArray, now: float) -> FloatArray:
        """The disturbance (on top of the model's gravity) the statics use now."""
        source = self.settings.load_source
        if source == "topic":
            age = self.wrench_age(now)
            return self.disturbance if age is not None and age <= self.settings.wrench_timeout else np.zeros(6)
        if source == "estimated" and self.estimate is not None:
            return np.asarray(self.estimate.wrench - gravity_wrench(self.platform, rotation), dtype=np.float64)
        return np.zeros(6)

    def load_at(self, stamp: float, now: float) -> FloatArray:
        """The disturbance the plant was under at ``stamp`` as far as the load source tells."""
        if self.settings.load_source != "topic":
            return self.load_in_use(self.setpoint(stamp)[1], now)
        age = self.wrench_age(now)
        return self.disturbance_at(stamp) if age is not None and age <= self.settings.wrench_timeout else np.zeros(6)

    def _state(self, clock: float) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Pivot position, rotation, linear and angular velocity at ``clock`` s along the current move."""
        return _state_of(self.trajectory, clock, self.hold_position, self.hold_rotation)

    def _clock_at(self, when: float) -> float:
        """The move's clock at ``when`` (s) if no tick is missed until then."""
        return self.move_clock + (0.0 if self.last_tick is None else max(0.0, when - self.last_tick))

    def setpoint(self, when: float) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Pivot position, rotation, linear and angular velocity of the setpoint expected at ``when``."""
        return self._state(self._clock_at(when))

    def request(self, position: ArrayLike, rotation: ArrayLike, now: float, lead: float = 0.0) -> PathRefusal | None:
        """Start a move of the pivot frame to a target ``lead`` s after ``now``: :meth:`plan_move`, then
        :meth:`accept` (what ik_node does on two threads, in one call)."""
        return self.accept(self.plan_move(position, rotation, now, lead))

    def plan_move(
        self, position: ArrayLike, rotation: ArrayLike, now: float, lead: float = 0.0, speed_scale: float = 1.0
    ) -> PlannedMove | PathRefusal:
        """The move of the pivot frame to a target starting ``lead`` s after ``now`` (longer than planning
        and checking take), from the setpoint and its velocity then, without a jump; or why not.
        ``speed_scale`` in (0, 1] scales the motion limits' velocities (accelerations by its square: the
        same path in time stretched by 1 / scale); the legs' speed limit stays the platform's.

        The target is judged first, then the move's duration (``motion.max_duration``), then the whole
        path (under the load and correction in use). Nothing changes: the controller's state is only
        read, so it may run off the tick's thread (:meth:`accept` then commits it on the tick's). A move
        that replaces one accepted but not started keeps its start (never earlier than ``now``): a
        stream of targets faster than the lead would otherwise put the start off for ever.
        """
        target = np.asarray(position, dtype=np.float64), np.asarray(rotation, dtype=np.float64)
        blocked = self.blocked()
        if blocked is not None:
            return blocked
        start, base, switch, state = self._start(now, lead)
        move = self._checked_move(state, target, now, speed_scale)
        return move if isinstance(move, PathRefusal) else PlannedMove(move, base, switch, start, self.revision)

    def _start(self, now: float, lead: float) -> tuple[float, Path | None, float | None, State]:
        """Where a new move starts: its node-clock start (``lead`` s after ``now``, or the start of the move
        accepted but not started that it replaces, never before ``now``), the move it leaves and the clock
        along it at the switch (None and None from rest), and the pivot frame's state there."""
        pending, base = self.pending, self.trajectory
        start = now + lead if pending is None else max(now, min(now + lead, pending.start))
        switch = None if base is None else min(self._clock_at(start), base.duration)
        state = _state_of(base, 0.0 if switch is None else switch, self.hold_position, self.hold_rotation)
        return start, base, switch, state

    def plan_target(self, frame: TwistFrame, position: ArrayLike, rotation: ArrayLike, now: float, lead: float = 0.0,
                    speed_scale: float = 1.0) -> PlannedMove | PathRefusal:
        """:meth:`plan_move` to a target of the *tool* frame given in ``frame``: absolute in fsp_base
        ("base") or in the work frame ("work"), or relative to the setpoint where the move starts, along
        and about the tool's axes there ("tool")."""
        blocked = self.blocked()
        if blocked is not None:
            return blocked
        start, base, switch, state = self._start(now, lead)
        try:
            target = self.settings.frames.pivot_pose_of_target(
                frame, as_finite_array("position", position, (3,)), as_rotations("rotation", rotation), state[0], state[1])
        except (ConfigError, TrajectoryError) as error:
            return PathRefusal(0.0, "target", None, str(error))
        move = self._checked_move(state, target, now, speed_scale)
        return move if isinstance(move, PathRefusal) else PlannedMove(move, base, switch, start, self.revision)

    def plan_trajectory(
        self, frame: TwistFrame, times_from_start: ArrayLike, positions: ArrayLike, rotations: ArrayLike, now: float,
        lead: float = 0.0, velocities: ArrayLike | None = None, angular_velocities: ArrayLike | None = None,
        speed_scale: float = 1.0,
    ) -> PlannedMove | PathRefusal:
        """A timed trajectory of the tool frame through waypoints (times in s from the start, positions (N, 3)
        m, rotations (N, 3, 3), optional velocities (N, 3) m/s and rad/s, all in ``frame``; for "tool"
        relative to the setpoint and the tool's axes where it starts), from the setpoint's state ``lead`` s
        after ``now`` (:func:`~fsp_ros.core.timed_path.timed_path`), or why not.

        ``speed_scale`` (times ``speed_scale`` of the settings) stretches its times by 1 / scale (the
        velocities shrink by the scale). Checked as a whole before it starts: its waypoints, then the motion
        limits (:func:`~fsp_ros.core.timed_path.check_motion_limits`, every control period), then the path
        (:func:`~fsp_ros.core.motion.check_path`: leg rates, soft limits, the judge). A refusal names the
        first failing time and the waypoint it comes before.
        """
        blocked = self.blocked()
        if blocked is not None:
            return blocked
        settings = self.settings
        start, base, switch, state = self._start(now, lead)
        p, r, v, w = state
        try:
            scale = self._speed_scale(speed_scale)
            count = _count(times_from_start)
            times = as_finite_array("times_from_start", times_from_start, (), count) / scale
            targets = settings.frames.pivot_pose_of_target(
                frame, as_finite_array("positions", positions, (3,), count),
                as_rotations("rotations", rotations, count), p, r)
            axes = settings.frames.axes_of(frame, r)
            given = [None if values is None else as_finite_array(name, values, (3,), count) @ axes.T * scale
                     for name, values in (("velocities", velocities), ("angular_velocities", angular_velocities))]
            path = timed_path(settings.limits, p, r, v, w, times, *targets, given[0], given[1])
        except (ConfigError, TrajectoryError) as error:
            return PathRefusal(0.0, "trajectory", None, f"trajectory refused: {error}")
        refusal = check_motion_limits(path, settings.limits, 1.0 / settings.control_rate) or self._check(path, now)
        if refusal is not None:
            waypoint = int(np.searchsorted(times, refusal.time, side="left"))
            where = (f"before waypoint {waypoint} (from 0) of {len(times)}" if waypoint < len(times)
                     else f"after the last waypoint, {len(times) - 1} (from 0)")
            return dataclasses.replace(refusal, reason=f"trajectory refused {where}: {refusal.reason}")
        return PlannedMove(path, base, switch, start, self.revision)

    def plan_twist(self, frame: TwistFrame, linear: ArrayLike, angular: ArrayLike, now: float,
                   lead: float = 0.0) -> PlannedMove | PathRefusal:
        """The velocity input: the pivot point's velocity (m/s) and the angular velocity (rad/s) given in
        ``frame`` ("tool": the tool's axes where the path starts), from the setpoint's state ``lead`` s after
        ``now``, held ``twist_timeout`` s and then decelerated to rest
        (:func:`~fsp_ros.core.twist_path.twist_path`, within the motion limits).

        Its path is checked as a move's (:meth:`_check`). When the whole twist is refused, the largest share
        of it whose path passes is found by bisection (:data:`TWIST_BISECTION_STEPS`), so a twist toward a
        soft limit or the end of the stroke slows down and stops inside; :attr:`PlannedMove.scale` is the
        share kept and :attr:`PlannedMove.limited_by` the refusal of the whole. Refused only when even a
        stop from the state at the start is (the move in progress, whose stop was checked, then goes on).
        """
        blocked = self.blocked()
        if blocked is not None:
            return blocked
        settings = self.settings
        start, base, switch, (p, r, v, w) = self._start(now, lead)
        try:
            target = settings.frames.twist_in_base(
                frame, as_finite_array("linear", linear, (3,)), as_finite_array("angular", angular, (3,)), r)
        except (ConfigError, TrajectoryError) as error:
            return PathRefusal(0.0, "twist", None, f"twist refused: {error}")

        def attempt(share: float) -> tuple[Path, PathRefusal | None] | PathRefusal:
            try:
                path = twist_path(settings.limits, p, r, v, w, share * target[0], share * target[1],
                                  settings.twist_timeout)
            except TrajectoryError as error:
                return PathRefusal(0.0, "twist", None, f"twist refused: {error}")
            return path, self._check(path, now)

        whole = attempt(1.0)
        if isinstance(whole, PathRefusal):
            return whole
        if whole[1] is None:
            return PlannedMove(whole[0], base, switch, start, self.revision)
        refusal = whole[1]
        moving = bool(np.any(target[0]) or np.any(target[1]))
        stop = attempt(0.0) if moving else whole
        if isinstance(stop, PathRefusal):
            return stop
        if stop[1] is not None:
            return dataclasses.replace(stop[1], reason=f"twist refused, even a stop from the setpoint: {stop[1].reason}")
        low, high, best = 0.0, 1.0, stop[0]
        for _ in range(TWIST_BISECTION_STEPS):
            middle = 0.5 * (low + high)
            tried = attempt(middle)
            if not isinstance(tried, PathRefusal) and tried[1] is None:
                low, best = middle, tried[0]
            else:
                high = middle
        return PlannedMove(best, base, switch, start, self.revision, low, refusal.reason)

    def _speed_scale(self, speed_scale: float) -> float:
        """The scale of the motion limits' velocities: ``speed_scale`` times the settings' (both in (0, 1])."""
        if not (math.isfinite(speed_scale) and 0.0 < speed_scale <= 1.0):
            raise ConfigError(f"speed_scale must be in (0, 1], got {speed_scale!r}")
        return speed_scale * self.settings.speed_scale

    def _scaled_limits(self, speed_scale: float) -> MotionLimits:
        """The motion limits for a move at ``speed_scale`` (:meth:`_speed_scale`): velocities times the
        scale, accelerations times its square (the same path in time stretched by 1 / scale)."""
        limits, scale = self.settings.limits, self._speed_scale(speed_scale)
        return limits if scale == 1.0 else dataclasses.replace(
            limits, max_linear_velocity=limits.max_linear_velocity * scale,
            max_angular_velocity=limits.max_angular_velocity * scale,
            max_linear_acceleration=limits.max_linear_acceleration * scale**2,
            max_angular_acceleration=limits.max_angular_acceleration * scale**2,
        )

    def _check(self, path: Path, now: float) -> PathRefusal | None:
        """The whole-path check of a move (:func:`~fsp_ros.core.motion.check_path`): leg rates, the soft
        limits and the judge under the load and correction in use.

        A path that starts outside a soft limit (the limits changed, or the home pose lies outside them) may
        come back in: on that axis it may not go further out than where it starts (its end point is judged
        against the limits themselves, :meth:`_end_verdict`).
        """
        settings = self.settings
        start = path.sample(0.0)
        workspace = settings.workspace
        if settings.soft_limits.active:
            values = settings.frames.tool_pose_in_work(start.positions[0], start.rotations[0]).values
            widened = settings.soft_limits.widened_to(values)
            if widened is not settings.soft_limits:
                workspace = WorkspaceLimits(settings.frames, widened)
        return check_path(
            self.platform, path, settings.pivot, settings.policy, self.load_in_use(start.rotations[0], now),
            self.correction if settings.correction_mode == "integral" else None, 1.0 / settings.control_rate,
            workspace,
        )

    def check_poses(self, poses: Sequence[tuple[ArrayLike, ArrayLike]], now: float,
                    start: tuple[ArrayLike, ArrayLike] | None = None, speed_scale: float = 1.0) -> PoseCheck:
        """The moves through ``poses`` (pivot position in m, rotation), each from the previous at rest, the
        first from ``start`` at rest or else from the setpoint and its velocity at ``now``: judged as
        :meth:`plan_move` judges a move (one judge), nothing moved or counted."""
        blocked = self.blocked()
        if blocked is not None:
            return PoseCheck(blocked, 0, 0.0, None)
        zero = np.zeros(3)
        state = self.setpoint(now) if start is None else (
            np.asarray(start[0], dtype=np.float64), np.asarray(start[1], dtype=np.float64), zero, zero)
        duration = 0.0
        for index, (position, rotation) in enumerate(poses):
            target = np.asarray(position, dtype=np.float64), np.asarray(rotation, dtype=np.float64)
            move = self._checked_move(state, target, now, speed_scale)
            if isinstance(move, PathRefusal):
                return PoseCheck(move, index, duration, None)
            duration += move.duration
            state = (*target, zero, zero)
        end = self._end_verdict(state[0], state[1], now)
        return PoseCheck(None, None, duration, end if isinstance(end, Command) else None)

    def _checked_move(self, state: tuple[FloatArray, FloatArray, FloatArray, FloatArray],
                      target: tuple[FloatArray, FloatArray], now: float, speed_scale: float) -> Path | PathRefusal:
        """The move from ``state`` (pivot position, rotation, linear and angular velocity) to ``target``,
        or why not: the end point judged first, then the move's duration (``motion.max_duration``), then
        the whole path under the load and correction in use."""
        end = self._end_verdict(*target, now)
        if isinstance(end, Refusal):
            return PathRefusal(math.inf, end.category, end.leg, f"at the end of the move: {end.reason}")
        settings = self.settings
        try:
            limits = self._scaled_limits(speed_scale)
        except ConfigError as error:
            return PathRefusal(0.0, "speed_scale", None, str(error))
        p, r, v, w = state
        trajectory = plan(self.platform, limits, settings.pivot, p, r, *target, v, w, 1.0 / settings.control_rate)
        if trajectory.duration > settings.limits.max_duration:
            return PathRefusal(0.0, "duration", None,
                               f"the move would take {trajectory.duration:.3g} s, longer than motion.max_duration "
                               f"{settings.limits.max_duration:g} s")
        refusal = self._check(trajectory, now)
        return trajectory if refusal is None else refusal

    def current(self, planned: PlannedMove | PathRefusal) -> bool:
        """Whether ``planned`` still starts from the move in progress (else it must be planned again)."""
        return isinstance(planned, PathRefusal) or planned.base is self.trajectory

    def accept(self, planned: PlannedMove | PathRefusal) -> PathRefusal | None:
        """Commit what :meth:`plan_move` gave: a refusal is counted and changes nothing else (the move
        in progress goes on); a move is pending until its start. ``planned`` must be :meth:`current`."""
        if isinstance(planned, PathRefusal):
            return self._refuse(planned)
        if planned.revision != self.revision:  # planned before a halt, stop, disable, fault or new frames
            return self._refuse(self.blocked() or PathRefusal(
                0.0, "halted", None, self.revision_reason or "planned before a halt or stop took over: send it again"))
        self.pending = planned
        self.state = MotionState.MOVING  # accepted: it moves from its start
        self.moves += 1
        self.on_target_judge.reset()
        return None

    def blocked(self) -> PathRefusal | None:
        """Why no move may start now (disabled, or a following-error fault not cleared); None if one may."""
        if self.following.fault:
            return PathRefusal(0.0, "fault", None, f"fault: {self.following.fault}; call clear_fault to move again")
        if not self.enabled:
            return PathRefusal(0.0, "disabled", None, "disabled: enable the controller to move")
        return None

    # -- operator commands -------------------------------------------------------------------------
    def halt(self, now: float) -> None:
        """Decelerate along the setpoint's current velocity within the acceleration limits, then hold
        (a move accepted but not started is dropped; moves planned before are refused)."""
        self._new_revision("planned before a halt or stop took over: send the target again")
        self.halts += 1
        self.halted_at = now
        self.pending = None
        if self.trajectory is None:
            self._rest()
            return
        switch = min(self._clock_at(now), self.trajectory.duration)
        p, r, v, w = self._state(switch)
        stop = stopping_path(self.settings.limits, p, r, v, w)
        self.pending = PlannedMove(stop, self.trajectory, switch, now, self.revision)

    def stop(self, now: float) -> None:
        """Hold the last tick's setpoint from now on (the commands still step no faster than
        ``leg.max_velocity``); nothing accepted or planned before moves."""
        self._new_revision("planned before a halt or stop took over: send the target again")
        self.pending = None
        if self.trajectory is not None:
            self.hold_position, self.hold_rotation, _, _ = self._state(self.move_clock)
            self.trajectory = None
            self.moved_until = now
        self._rest()

    def _rest(self) -> None:
        """Nothing moves or is accepted any more: a moving state holds."""
        if self.state is MotionState.MOVING:
            self.state = MotionState.HOLDING

    def set_enabled(self, enabled: bool, now: float) -> None:
        """Disabling halts the platform and refuses new moves (the command is held, the stacks keep their
        voltage); enabling lets moves start again."""
        if not enabled and self.enabled:
            self.halt(now)
        self.enabled = enabled

    def clear_fault(self) -> str:
        """Clear the following-error fault (the monitor starts afresh); the reason cleared, "" if none."""
        cleared = self.following.fault
        self.following.clear()
        return cleared

    def judge_target(self, position: ArrayLike, rotation: ArrayLike, now: float) -> PathRefusal | None:
        """Whether a move to the pose may start and its end point passes the judge (its path unchecked)."""
        blocked = self.blocked()
        if blocked is not None:
            return blocked
        end = self._end_verdict(np.asarray(position, dtype=np.float64), np.asarray(rotation, dtype=np.float64), now)
        if isinstance(end, Refusal):
            return PathRefusal(math.inf, end.category, end.leg, f"at the end of the move: {end.reason}")
        return None

    def hold_target(self) -> tuple[FloatArray, FloatArray]:
        """Where the setpoint comes to rest: the end of the move accepted last, or the pose held."""
        for path in (None if self.pending is None else self.pending.trajectory, self.trajectory):
            if path is not None:
                return path.target_position, path.target_rotation
        return self.hold_position, self.hold_rotation

    def home_pose(self) -> tuple[FloatArray, FloatArray]:
        """The pivot frame's pose at home: position (m) and rotation."""
        return np.asarray(self.platform.home_position + self.settings.pivot, dtype=np.float64), np.eye(3)

    def at_rest(self) -> bool:
        """The setpoint rests: no move in progress or accepted."""
        return self.trajectory is None and self.pending is None

    def on_target(self) -> bool:
        """The setpoint rests and the errors stayed within the on-target windows for the dwell."""
        return self.at_rest() and self.on_target_judge.on_target(self.on_target_window())

    def on_target_window(self) -> OnTargetWindow:
        """The windows in use: the active goal's, else ``on_target.*``."""
        return self.settings.on_target if self.goal_window is None else self.goal_window

    def _supervise(self, sample: ErrorSample, now: float) -> None:
        """An error sample goes to the on-target judge and the following-error monitor; a trip halts."""
        self.on_target_judge.update(sample, self.on_target_window(), self.at_rest() and sample.stamp >= self.moved_until)
        if self.following.update(sample, self.settings.following):
            self.halt(now)

    def on_estimate(self, position: ArrayLike, rotation: ArrayLike, stamp: float, now: float) -> bool:
        """A pose estimate of the pivot frame (m, rotation) at ``stamp`` (s), received at ``now``: its
        error against the setpoint in force then feeds on-target and the following error. False when
        no command was in force at its stamp."""
        slot = self.history.in_force(stamp)
        if slot is None or stamp > now + self.settings.feedback_stamp_tolerance:
            self.estimates_unmatched += 1
            return False
        error = float(np.linalg.norm(np.asarray(position, dtype=np.float64) - self.history.positions[slot]))
        turn = rotation_log(np.asarray(rotation, dtype=np.float64) @ self.history.rotations[slot].T)
        self.estimate_time = now
        self.estimate_pose = (np.asarray(position, dtype=np.float64), np.asarray(rotation, dtype=np.float64))
        self._supervise(ErrorSample(stamp, error, float(np.linalg.norm(turn))), now)
        return True

    def estimate_recent(self, now: float) -> bool:
        """A pose estimate arrived within ``feedback_timeout``: on-target and the following error use it
        instead of the leg errors."""
        return self.estimate_time is not None and now - self.estimate_time <= self.settings.feedback_timeout

    def _end_verdict(self, position: FloatArray, rotation: FloatArray, now: float) -> Command | Refusal:
        """The judge's verdict on a pose of the pivot frame under the load and correction in use, the soft
        limits first (a move's end point is judged first: one that fails refuses the move without planning it)."""
        settings = self.settings
        outside = pose_violation(settings.frames, settings.soft_limits, position, rotation)
        if outside is not None:
            return Refusal("soft_limit", outside)
        origin = origin_poses(position[None], rotation[None], settings.pivot)[0]
        solution = solve_inverse(self.platform, origin, rotation, self.load_in_use(rotation, now),
                                 compensate=settings.policy.compensate)
        return judge(self.platform, solution, settings.policy,
                     self.correction if settings.correction_mode == "integral" else None)[0]

    def _refuse(self, refusal: PathRefusal) -> PathRefusal:
        self.refused += 1
        self.last_refusal = refusal.reason
        if self.state is not MotionState.MOVING:
            self.state = MotionState.REFUSED
        return refusal

    def _advance(self, now: float) -> None:
        """The move's clock follows the node clock, a late tick catching up by at most ``max_catch_up``
        control periods (later than that, the move slows down instead of jumping); the switch to an
        accepted move, and the end of a move."""
        period = 1.0 / self.settings.control_rate
        elapsed = period if self.last_tick is None else max(now - self.last_tick, 0.0)
        advance = min(elapsed, self.settings.max_catch_up * period)
        self.last_tick = now
        if self.trajectory is not None:
            self.move_clock += advance
            self.time_lost += elapsed - advance
        if self.pending is not None:
            pending = self.pending
            if pending.switch is None and now >= pending.start:  # from rest, at its start (as late ticks catch up)
                self.trajectory, self.move_clock, self.pending = pending.trajectory, min(now - pending.start, advance), None
                self.time_lost += now - pending.start - self.move_clock
                self.state = MotionState.MOVING
            elif pending.switch is not None and self.trajectory is not None and self.move_clock >= pending.switch:
                # the old move's state at the switch is where the new one starts
                self.trajectory, self.move_clock, self.pending = pending.trajectory, self.move_clock - pending.switch, None
                self.state = MotionState.MOVING
        if self.trajectory is not None and self.move_clock >= self.trajectory.duration:
            self.hold_position, self.hold_rotation = self.trajectory.target_position, self.trajectory.target_rotation
            self.trajectory = None
            self.moved_until = now
            if self.state is MotionState.MOVING:
                self.state = MotionState.HOLDING

    def on_feedback(self, measured: ArrayLike, stamp: float, now: float) -> Feedback:
        """Measured geometric lengths (m) sampled at ``stamp`` (s), received at ``now`` (s); what became of them.

        A stamp further ahead of ``now`` than ``feedback_stamp_tolerance`` is refused: taken, it would
        make every later sample look out of order and freeze the correction.
        """
        if stamp > now + self.settings.feedback_stamp_tolerance:
            self.feedback_ahead += 1
            return Feedback.AHEAD
        slot = self.history.in_force(stamp)
        if slot is None:
            self.feedback_unmatched += 1
            return Feedback.UNMATCHED
        lengths = np.asarray(measured, dtype=np.float64)
        settings = self.settings
        interval = settings.feedback_timeout if self.feedback_stamp is None else stamp - self.feedback_stamp
        if interval <= 0.0 and self.feedback_stamp is not None:
            self.feedback_unmatched += 1  # out of order or repeated
            return Feedback.UNMATCHED
        self.feedback_stamp, self.feedback_time = stamp, now
        history = self.history
        error = history.geometric[slot] - lengths
        self.last_error = error
        if not self.estimate_recent(now):
            leg = int(np.argmax(np.abs(error)))
            self._supervise(ErrorSample(stamp, float(abs(error[leg])), 0.0, leg), now)
        # While the setpoint moves, the error is mostly the legs' lag behind it, which the next
        # samples take back: integrating it winds the correction up (to the voltage limit with a
        # realistic lag), so the correction in force is held until the move ends.
        settled = self.state is not MotionState.MOVING and stamp >= self.moved_until + settings.settle_time
        if settings.correction_mode == "integral" and settled:
            # what the model explains of the error, the load that changed since that command, the
            # next command adds anyway: the integrator gets only what the model cannot explain
            jacobian = history.jacobians[slot]
            change = self.load_at(stamp, now) - history.disturbances[slot]
            explained = np.linalg.solve(jacobian.T, -change) / self.platform.stiffness if np.any(change) else 0.0
            step = min(settings.gain * min(interval, settings.feedback_timeout), 1.0)
            # the samples taken under this command add up, to once their mean error at most: a command
            # held within the deadband still gets all of the error it leaves, and no more; past one
            # full step the mean forgets older samples, so a burst of bad feedback fades within a few
            sent_at = float(history.times[slot])
            steps, integrated = 0.0, np.zeros(6)
            if self._integrated is not None and self._integrated[0] == sent_at:
                _, steps, integrated = self._integrated
            steps, integrated = steps + step, integrated + step * (error - explained)
            if steps > 1.0:  # a bounded memory: beyond one full step the older samples fade (a moving mean)
                steps, integrated = 1.0, integrated / steps
            self._integrated = (sent_at, steps, integrated)
            # from the correction really applied then (a clamped command applied less): no windup
            updated = history.corrections[slot] + integrated / max(steps, 1.0)
            self.correction = np.clip(updated, -settings.correction_limit, settings.correction_limit)
        raw = estimate_load(self.platform, history.jacobians[slot], history.commanded[slot], lengths)
        if self.estimate is None or settings.estimate_time_constant == 0.0:
            wrench = raw.wrench
        else:
            weight = 1.0 - math.exp(-interval / settings.estimate_time_constant)
            wrench = self.estimate.wrench + weight * (raw.wrench - self.estimate.wrench)
        self.estimate = load_of_wrench(self.platform, np.asarray(wrench, dtype=np.float64))
        return Feedback.USED

    def feedback_age(self, now: float) -> float | None:
        """Seconds since the latest feedback arrived (node clock), None if none did."""
        return None if self.feedback_time is None else now - self.feedback_time

    def correction_frozen(self, now: float) -> bool:
        """True while the correction is on but feedback is missing or older than the timeout."""
        age = self.feedback_age(now)
        return self.settings.correction_mode == "integral" and (age is None or age > self.settings.feedback_timeout)

    def at_limit(self) -> FloatArray:
        """Per leg: the correction sits at ``correction_limit`` (held there)."""
        return np.asarray(np.abs(self.correction) >= self.settings.correction_limit, dtype=np.bool_)

    # -- the tick ---------------------------------------------------------------------------------
    def tick(self, now: float) -> TickResult:
        """The command at ``now`` and whether it is sent (from the start: the home pose is held).

        A refused tick holds the command in force and the move's clock where it was, so the setpoint
        does not run away from the platform; a command that would step a leg faster than
        ``leg.max_velocity`` since the one in force (after refused ticks, a parameter or load change)
        is brought toward it along the way, at that speed.
        """
        clock = (self.trajectory, self.move_clock)
        self._advance(now)
        computed = self._compute(now)
        verdict = computed.verdict
        if isinstance(verdict, Refusal):
            self.tick_refusals += 1
            if self.trajectory is clock[0]:
                self.time_lost += self.move_clock - clock[1]
                self.move_clock = clock[1]
            candidate, entry = self.command, self._in_force  # the held command, sent again at hold_rate
        else:
            candidate, entry = self._within_speed(verdict, computed.entry, now)
        sent = candidate if candidate is not None and self._due(candidate, now) else None
        if sent is not None and entry is not None:
            self._send(sent, entry, now)
        return TickResult(computed.position, computed.rotation, verdict, sent)

    def _within_speed(self, command: Command, entry: _Entry | None, now: float) -> tuple[Command, _Entry | None]:
        """``command``, or the point on the way to it from the command in force that no leg reaches
        faster than ``leg.max_velocity`` over the time since that one was sent (at most ``max_catch_up``
        control periods): every quantity of the two commands blended in the same proportion."""
        held, held_entry = self.command, self._in_force
        if held is None or held_entry is None or entry is None:
            return command, entry
        settings = self.settings
        interval = min(now - self.sent_at, settings.max_catch_up / settings.control_rate)
        step = float(np.max(np.abs(command.lengths - held.lengths)))
        allowed = self.platform.max_leg_velocity * max(interval, 0.0)
        if step <= allowed:
            return command, entry
        self.rate_limited += 1
        share = allowed / step

        def blend(old: FloatArray, new: FloatArray) -> FloatArray:
            return np.asarray(old + share * (new - old), dtype=np.float64)

        blended = dataclasses.replace(
            command, clamped=command.clamped or held.clamped, lengths=blend(held.lengths, command.lengths),
            geometric_lengths=blend(held.geometric_lengths, command.geometric_lengths),
            forces=blend(held.forces, command.forces), compression=blend(held.compression, command.compression),
            voltages=blend(held.voltages, command.voltages),
        )
        return blended, dataclasses.replace(entry, correction=blend(held_entry.correction, entry.correction))

    def _due(self, command: Command, now: float) -> bool:
        """Send ``command`` at ``now``: a length differs from the command in force by more than the
        deadband, or the hold period has passed since the last one was sent."""
        settings = self.settings
        if self.command is None or now - self.sent_at >= 1.0 / settings.hold_rate - HOLD_TOLERANCE:
            return True
        return float(np.max(np.abs(command.lengths - self.command.lengths))) > settings.command_deadband

    def _send(self, command: Command, entry: _Entry, now: float) -> None:
        """``command`` is sent at ``now``: it is in force from then on. A command already in force is
        not recorded again (the history's newest entry is it), unless the history was forgotten."""
        if command is not self.command or self.history.count == 0:
            self.history.append(now, command.geometric_lengths, command.lengths, entry.correction, entry.jacobian,
                                entry.disturbance, entry.position, entry.rotation)
        self.command, self._in_force, self.sent_at = command, entry, now

    def _compute(self, now: float) -> _Computed:
        """The setpoint and verdict of this tick; the held one while holding with nothing new (load,
        correction, parameters)."""
        position, rotation, _, _ = self._state(self.move_clock)
        settings = self.settings
        disturbance = self.load_in_use(rotation, now)
        key = (id(self.platform), id(settings), disturbance.tobytes(), self.correction.tobytes())
        if self.trajectory is None and self._held is not None and self._held[0] == key:
            return self._held[1]
        origin = origin_poses(position[None], rotation[None], settings.pivot)[0]
        solution = solve_inverse(self.platform, origin, rotation, disturbance, compensate=settings.policy.compensate)
        correction = self.correction if settings.correction_mode == "integral" else None
        verdict = judge(self.platform, solution, settings.policy, correction)[0]
        entry = None
        if isinstance(verdict, Command):
            applied = (verdict.compression - np.atleast_2d(solution.compression)[0] if settings.policy.compensate
                       else np.zeros(6))
            entry = _Entry(np.asarray(applied, dtype=np.float64), solution.jacobian.reshape(-1, 6, 6)[0],
                           disturbance, position, rotation)
        computed = _Computed(position, rotation, verdict, entry)
        self._held = (key, computed) if self.trajectory is None else None
        return computed


def _count(times: object) -> int:
    """How many waypoints ``times`` gives (at most :data:`~fsp_ros.core.timed_path.MAX_WAYPOINTS`), looked at
    before anything is converted; :class:`TrajectoryError` otherwise."""
    try:
        count = len(times)  # type: ignore[arg-type]
    except TypeError:
        raise TrajectoryError(f"times_from_start must be a sequence of times (s), got {type(times).__name__}") from None
    if isinstance(times, str | bytes) or count == 0:
        raise TrajectoryError("a trajectory needs at least one waypoint (times_from_start)")
    if count > MAX_WAYPOINTS:
        raise TrajectoryError(f"a trajectory takes at most {MAX_WAYPOINTS} waypoints, got {count}")
    return count


def _state_of(trajectory: Path | None, clock: float, hold_position: FloatArray,
              hold_rotation: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Pivot position (m), rotation, linear (m/s) and angular velocity (rad/s) at ``clock`` s along
    ``trajectory``; the hold pose at rest without one."""
    if trajectory is None:
        return hold_position, hold_rotation, np.zeros(3), np.zeros(3)
    samples = trajectory.sample(clock)
    return samples.positions[0], samples.rotations[0], samples.linear_velocities[0], samples.angular_velocities[0]

