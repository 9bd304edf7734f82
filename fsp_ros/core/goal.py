"""A "move there and tell me when you are done" goal, judged over time (ROS-free; ik_node's ``move_to``
action serves it).

A goal is planned and accepted like any target; from then on :func:`goal_outcome` decides each
supervision period whether it is over and how: a following-error fault aborts it, a newer move
preempts it, a cancel (or halt, stop, disable) ends it once the setpoint rests, and once the setpoint
rests at its target it succeeds when the platform is on target (its own windows, the dwell) or
aborts ``timeout`` s later. :func:`goal_progress` is what its feedback carries meanwhile.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from fsp_ros.core.controller import Controller
from fsp_ros.core.rotations import FloatArray, rotation_log
from fsp_ros.core.supervision import OnTargetWindow


class GoalCode(enum.IntEnum):
    """How a goal ended (the values of the MoveTo result's constants)."""

    SUCCEEDED = 0
    REFUSED = 1
    CANCELLED = 2
    PREEMPTED = 3
    ABORTED_FOLLOWING_ERROR = 4
    ABORTED_FAULT = 5
    ABORTED_TIMEOUT = 6


@dataclass
class MoveGoal:
    """A goal's target (pivot position in m, rotation) and windows, and what became of its move."""

    position: FloatArray
    rotation: FloatArray
    window: OnTargetWindow
    speed_scale: float = 1.0
    accepted_at: float | None = None  # node clock when its move was accepted, s
    move: int | None = None  # the controller's move count then: a later move preempts the goal
    ended_by: str = ""  # a cancel, halt, stop or disable: the goal ends, cancelled, once the setpoint rests
    code_if_ended: GoalCode = GoalCode.CANCELLED


@dataclass(frozen=True)
class GoalOutcome:
    """How a goal ended: the code, why, the final error (m, rad: the estimate, or the setpoint without
    a recent one, against the target), the move's time and the settling time after it (s)."""

    code: GoalCode
    reason: str
    position_error: float = math.nan
    orientation_error: float = math.nan
    move_time: float = math.nan
    settle_time: float = math.nan


@dataclass(frozen=True)
class GoalProgress:
    """A goal's feedback: the setpoint and the latest estimate (pivot frame), what remains of the move
    (m, rad, s) and the following error of the latest error sample (m; 0 without one)."""

    setpoint: tuple[FloatArray, FloatArray]
    estimate: tuple[FloatArray, FloatArray] | None
    distance_remaining: float
    angle_remaining: float
    time_remaining: float
    following_error: float


def refused(reason: str) -> GoalOutcome:
    """The outcome of a goal whose move was refused (nothing moved)."""
    return GoalOutcome(GoalCode.REFUSED, reason)


def _errors(controller: Controller, goal: MoveGoal, now: float) -> tuple[float, float]:
    """Position (m) and orientation (rad) error against the goal's target: of the estimate when recent,
    else of the setpoint's rest pose."""
    if controller.estimate_recent(now) and controller.estimate_pose is not None:
        position, rotation = controller.estimate_pose
    else:
        position, rotation = controller.hold_position, controller.hold_rotation
    return (float(np.linalg.norm(position - goal.position)),
            float(np.linalg.norm(rotation_log(rotation @ goal.rotation.T))))


def goal_outcome(controller: Controller, goal: MoveGoal, now: float) -> GoalOutcome | None:
    """Whether an accepted goal is over at ``now`` (s), and how; None while it goes on."""
    assert goal.accepted_at is not None, "judged before its move was accepted"
    fault = controller.following.fault
    if fault:
        return _ended(controller, goal, now, GoalCode.ABORTED_FOLLOWING_ERROR, fault)
    if controller.moves != goal.move:
        return _ended(controller, goal, now, GoalCode.PREEMPTED, "a newer target, goal or trajectory took over")
    if not controller.at_rest():
        return None
    if goal.ended_by:
        return _ended(controller, goal, now, goal.code_if_ended, goal.ended_by)
    if controller.on_target():
        return _ended(controller, goal, now, GoalCode.SUCCEEDED, "on target")
    if now - controller.moved_until > goal.window.timeout:
        return _ended(controller, goal, now, GoalCode.ABORTED_TIMEOUT,
                      f"not on target {goal.window.timeout:g} s after the move ended (on_target.timeout)")
    return None


def _ended(controller: Controller, goal: MoveGoal, now: float, code: GoalCode, reason: str) -> GoalOutcome:
    position_error, orientation_error = _errors(controller, goal, now)
    started = goal.accepted_at if goal.accepted_at is not None else now
    rested = controller.moved_until if controller.at_rest() and controller.moved_until >= started else math.nan
    return GoalOutcome(code, reason, position_error, orientation_error, rested - started,
                       now - rested if code is GoalCode.SUCCEEDED else math.nan)


def goal_progress(controller: Controller, goal: MoveGoal, now: float) -> GoalProgress:
    """A goal's feedback at ``now`` (s)."""
    position, rotation, _, _ = controller.setpoint(now)
    remaining, pending = 0.0, controller.pending
    if controller.trajectory is not None:  # to its end, or to where the accepted move takes over
        until = controller.trajectory.duration if pending is None or pending.switch is None else pending.switch
        remaining += max(until - controller.move_clock, 0.0)
    if pending is not None:
        remaining += pending.trajectory.duration + (max(pending.start - now, 0.0) if pending.switch is None else 0.0)
    latest = controller.on_target_judge.latest
    return GoalProgress(
        setpoint=(position, rotation),
        estimate=controller.estimate_pose if controller.estimate_recent(now) else None,
        distance_remaining=float(np.linalg.norm(goal.position - position)),
        angle_remaining=float(np.linalg.norm(rotation_log(goal.rotation @ rotation.T))),
        time_remaining=remaining,
        following_error=0.0 if latest is None else latest.position,
    )
