"""ik_node's ``move_to`` action (fsp_interfaces/action/MoveTo) and ``check_pose`` service
(fsp_interfaces/srv/CheckPose), on a helper node of their own spun by a thread of their own.

rclpy's events executor, which spins the control loop, serves neither action servers nor the
coroutines they need, and a check of a long sequence of moves must not delay a tick: so a hidden
node ``_<ik_node>_operator`` (the same namespace) carries both, on a multi-threaded executor at
normal scheduling. Its threads only hand work over: a goal becomes a
:class:`~fsp_ros.core.goal.MoveGoal` that the control thread plans, accepts and judges
(ik_node's supervision timer); the goal's thread waits for
that judgement, publishes the feedback and returns the result. CheckPose runs
:meth:`~fsp_ros.core.controller.Controller.check_poses`, which only reads the controller, as the
planner's thread does.
"""

from __future__ import annotations

import contextlib
import math
import threading
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from fsp_interfaces.action import MoveTo
from fsp_interfaces.srv import CheckPose
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.action.server import ServerGoalHandle
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node

from fsp_ros.core.controller import Controller
from fsp_ros.core.errors import ConfigError
from fsp_ros.core.goal import GoalCode, GoalOutcome, GoalProgress, MoveGoal
from fsp_ros.core.rotations import matrix_to_quaternion
from fsp_ros.core.supervision import OnTargetWindow
from fsp_ros.nodes.messages import FramedPose, Rejected, pose_message

#: Threads of the operator node's executor: goals waiting for their outcome each hold one.
OPERATOR_THREADS = 4
#: Longest wait (s) of a goal's thread between two looks at its goal.
GOAL_WAIT = 0.2
#: Most poses one CheckPose request may hold (its cost is bounded like a move's).
MAX_CHECK_POSES = 100
#: A result's figure that does not apply.
NOT_APPLICABLE = -1.0


@dataclass
class GoalRecord:
    """A goal shared by its thread and the control thread: the control thread writes ``outcome`` and
    ``progress`` and sets ``updated``; the goal's thread sets ``cancel_requested``."""

    goal: MoveGoal
    outcome: GoalOutcome | None = None
    progress: GoalProgress | None = None
    cancel_requested: bool = False
    updated: threading.Event = field(default_factory=threading.Event)

    def finish(self, outcome: GoalOutcome) -> None:
        """The goal is over (the first outcome stays)."""
        if self.outcome is None:
            self.outcome = outcome
        self.updated.set()


class OperatorHost(Protocol):
    """What the operator interface needs of its ik_node."""

    controller: Controller

    @property
    def context(self) -> Any: ...
    @property
    def config(self) -> Any: ...
    def get_name(self) -> str: ...
    def get_namespace(self) -> str: ...
    def get_clock(self) -> Any: ...
    def seconds_now(self) -> float: ...
    def parse_target(self, message: Any) -> FramedPose | Rejected: ...
    def pivot_pose(self, target: FramedPose, position: Any, rotation: Any) -> tuple[Any, Any]: ...
    def start_goal(self, record: GoalRecord, target: FramedPose) -> None: ...


class OperatorInterface:
    """The ``move_to`` action and the ``check_pose`` service of an ik_node."""

    def __init__(self, ik: OperatorHost) -> None:
        self.ik = ik
        self.node = Node(
            f"_{ik.get_name()}_operator", namespace=ik.get_namespace(), context=ik.context,
            use_global_arguments=False, start_parameter_services=False,
        )
        group = ReentrantCallbackGroup()
        self.server = ActionServer(
            self.node, MoveTo, "move_to", execute_callback=self.execute, goal_callback=self.on_goal,
            cancel_callback=self.on_cancel, callback_group=group,
        )
        self.node.create_service(CheckPose, "check_pose", self.on_check_pose, callback_group=group)
        self.executor = MultiThreadedExecutor(num_threads=OPERATOR_THREADS, context=ik.context)
        self.executor.add_node(self.node)
        self.stopping = threading.Event()
        self.thread = threading.Thread(target=self._spin, name="ik_operator", daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        with contextlib.suppress(ExternalShutdownException, RuntimeError):  # the context went down: shutting down
            self.executor.spin()

    def destroy(self) -> None:
        """End the goals' waits and the executor's thread, then the helper node."""
        self.stopping.set()
        self.executor.shutdown(timeout_sec=2.0)
        self.thread.join(timeout=2.0)
        self.server.destroy()
        self.node.destroy_node()

    # -- the action ---------------------------------------------------------------------------------
    def on_goal(self, _request: MoveTo.Goal) -> GoalResponse:
        """Every goal is accepted: one that cannot move ends at once as refused, with its reason."""
        return GoalResponse.ACCEPT

    def on_cancel(self, _handle: ServerGoalHandle) -> CancelResponse:
        """A cancel is accepted: the platform decelerates within the acceleration limits, then holds."""
        return CancelResponse.ACCEPT

    def execute(self, handle: ServerGoalHandle) -> MoveTo.Result:
        """Hand the goal to the control thread, publish its feedback until it is over, return the result."""
        record = self.start(handle.request)
        while record.outcome is None and not self.stopping.is_set():
            record.updated.wait(GOAL_WAIT)
            record.updated.clear()
            if handle.is_cancel_requested:
                record.cancel_requested = True
            progress = record.progress
            if progress is not None and record.outcome is None:
                handle.publish_feedback(self.feedback_message(progress))
        outcome = record.outcome or GoalOutcome(GoalCode.ABORTED_FAULT, "ik_node is shutting down")
        if outcome.code is GoalCode.SUCCEEDED:
            handle.succeed()
        elif outcome.code is GoalCode.CANCELLED and handle.is_cancel_requested:
            handle.canceled()
        else:
            handle.abort()
        return result_message(outcome)

    def start(self, request: MoveTo.Goal) -> GoalRecord:
        """A goal checked as a target and handed to the planner, or ended at once as refused."""
        ik = self.ik
        scale = float(request.speed_scale) if request.speed_scale != 0.0 else 1.0
        target = ik.parse_target(request.target)
        defaults = ik.config.controller.on_target
        problem = target.reason if isinstance(target, Rejected) else _goal_problem(request, scale)
        # the goal's target in the pivot frame is known once its move is accepted (a relative target's
        # depends on where the move starts)
        window = defaults
        if not (isinstance(target, Rejected) or problem):
            try:
                window = OnTargetWindow(
                    position_window=float(request.position_tolerance or defaults.position_window),
                    orientation_window=float(request.orientation_tolerance or defaults.orientation_window),
                    dwell=defaults.dwell, timeout=defaults.timeout,
                )
            except ConfigError as error:  # a tolerance too small to mean anything
                problem = str(error)
        if isinstance(target, Rejected) or problem:
            record = GoalRecord(MoveGoal(np.zeros(3), np.eye(3), defaults))
            record.finish(GoalOutcome(GoalCode.REFUSED, problem))
            return record
        record = GoalRecord(MoveGoal(np.zeros(3), np.eye(3), window, scale))
        ik.start_goal(record, target)
        return record

    def feedback_message(self, progress: GoalProgress) -> MoveTo.Feedback:
        """The feedback's poses are the tool frame's in fsp_base, as setpoint_pose and estimated_pose."""
        stamp, frame = self.ik.get_clock().now().to_msg(), self.ik.config.frame_id
        tool_pose = self.ik.config.controller.frames.tool_pose_in_base
        message = MoveTo.Feedback()
        position, rotation = tool_pose(*progress.setpoint)
        message.setpoint = pose_message(stamp, frame, position, matrix_to_quaternion(rotation))
        if progress.estimate is not None:
            position, rotation = tool_pose(*progress.estimate)
            message.estimate = pose_message(stamp, frame, position, matrix_to_quaternion(rotation))
            message.estimate_valid = True
        message.distance_remaining = progress.distance_remaining
        message.angle_remaining = progress.angle_remaining
        message.time_remaining = progress.time_remaining
        message.following_error = progress.following_error
        return message

    # -- the check ----------------------------------------------------------------------------------
    def on_check_pose(self, request: CheckPose.Request, response: CheckPose.Response) -> CheckPose.Response:
        """The moves through the poses judged as a move is, nothing moved (see Controller.check_poses)."""
        ik = self.ik
        response.failing_leg, response.duration = 0, 0.0
        if not 1 <= len(request.poses) <= MAX_CHECK_POSES:
            return _check_refused(response, "input", f"give 1 to {MAX_CHECK_POSES} poses, got {len(request.poses)}")
        now = ik.seconds_now()
        # each pose in the pivot frame in fsp_base; a relative one (fsp_tool) from the one before it
        previous = ik.controller.setpoint(now)[:2]
        poses: list[tuple[np.ndarray, np.ndarray]] = []
        for index, message in enumerate([request.start, *request.poses] if request.use_start else request.poses):
            target = ik.parse_target(message)
            if isinstance(target, Rejected):
                name = "start" if request.use_start and index == 0 else f"pose {index - int(request.use_start)}"
                return _check_refused(response, "input", f"{name}: {target.reason}")
            previous = ik.pivot_pose(target, *previous)
            poses.append(previous)
        start = poses[0] if request.use_start else None
        check = ik.controller.check_poses(poses[int(request.use_start):], now, start)
        response.duration = check.duration
        if check.refusal is not None:
            refusal = check.refusal
            response.failing_pose = check.failing_pose or 0
            response.failing_time = refusal.time if math.isfinite(refusal.time) else NOT_APPLICABLE  # the end point
            response.failing_leg = 0 if refusal.leg is None else refusal.leg + 1
            return _check_refused(response, refusal.category, refusal.reason)
        response.reachable, response.reason = True, "reachable"
        end = check.end
        if end is not None:
            platform = ik.config.platform
            response.stroke_headroom = [float(v) for v in np.minimum(end.lengths - platform.min_length,
                                                                     platform.max_length - end.lengths)]
            response.voltage_headroom = [float(v) for v in np.minimum(end.voltages - platform.min_voltage,
                                                                      platform.max_voltage - end.voltages)]
        return response


def _goal_problem(request: MoveTo.Goal, scale: float) -> str:
    """Why a goal's own values are refused; "" when they are valid."""
    if not (math.isfinite(scale) and 0.0 < scale <= 1.0):
        return f"speed_scale must lie in (0, 1] (0: 1), got {request.speed_scale!r}"
    for name in ("position_tolerance", "orientation_tolerance"):
        value = float(getattr(request, name))
        if not (math.isfinite(value) and value >= 0.0):
            return f"{name} must be a finite number >= 0 (0: the node's on_target window), got {value!r}"
    return ""


def _check_refused(response: CheckPose.Response, layer: str, reason: str) -> CheckPose.Response:
    response.reachable, response.limit_layer, response.reason = False, layer, reason
    return response


def result_message(outcome: GoalOutcome) -> MoveTo.Result:
    """The MoveTo result of an outcome; -1 where a figure does not apply (a refused goal's errors, the
    settling time of a goal that did not succeed): nothing non-finite is sent."""
    message = MoveTo.Result()
    message.code = int(outcome.code)
    message.reason = outcome.reason
    for name in ("position_error", "orientation_error", "move_time", "settle_time"):
        value = float(getattr(outcome, name))
        setattr(message, name, value if math.isfinite(value) else NOT_APPLICABLE)
    return message

