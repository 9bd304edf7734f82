"""``ik_node``: the platform's controller, a fixed-rate loop from target poses to leg commands.

Subscribes ``target_pose`` (geometry_msgs/PoseStamped, reliable: a pose of the tool frame,
``frames.tool`` in fsp_platform, given in fsp_base (``frame_id``), in the work frame
(``frames.work_id``: ``frames.work`` in fsp_base) or relative to the setpoint in the tool frame
(``frames.tool_id``)), ``target_twist`` (geometry_msgs/TwistStamped, reliable: the velocity input,
held ``twist_timeout`` s), ``target_trajectory`` (trajectory_msgs/MultiDOFJointTrajectory, reliable:
a timed trajectory of the tool frame, checked whole before it starts), ``load_wrench`` (geometry_msgs/WrenchStamped, best
effort: the disturbance on top of gravity, fsp_base axes about the platform origin) and
``leg_length_feedback`` (sensor_msgs/JointState, best effort: measured geometric lengths, stamped
with their sampling time). A target starts a move from the current setpoint and velocity along a
limited trajectory whose whole path is checked first (:mod:`fsp_ros.core.motion`), on a planning
thread of its own (:mod:`fsp_ros.nodes.planner`), so that a stream of targets never starves the
tick: targets that arrive faster than they can be planned are coalesced to the newest and counted.
A refused path moves nothing and is counted with its reason. Every tick at ``control_rate`` runs
:class:`fsp_ros.core.controller.Controller` (the setpoint follows the clock, a late tick catching up
by at most ``max_catch_up`` periods) and publishes ``leg_lengths`` (JointState, ``position`` =
commanded length ℓ + δ + c in m, ``effort`` = axial force in N, stamped with the tick time),
``pzt_voltage`` and ``pzt_compensation`` (std_msgs/Float64MultiArray, V and m per leg) and
``setpoint_pose`` (PoseStamped, the tool frame in fsp_base) with ``work_pose`` (the same in the work
frame) when the controller sends a command: when it changed by more than ``command_deadband``, and at
``hold_rate`` while it holds (from the first tick: the home pose). While a move runs, the two poses
go out at ``pose_rate`` at most, and with the first command once the motion starts or stops. Every
path (a target's move, a twist's, a trajectory) is checked against the soft limits
``limits.work_min`` / ``limits.work_max`` of the tool frame in the work frame too.
``estimated_wrench`` (WrenchStamped, stamped with each feedback's sampling time) is the load the
feedback implies. The outputs for people and recorders (``pzt_compensation``, the poses,
``estimated_wrench``) are built only while someone subscribes.

For the operator (doc/operator.md): the services ``halt``, ``stop``, ``home``, ``clear_fault``
(std_srvs/Trigger) and ``enable`` (std_srvs/SetBool); ``estimated_pose`` taken at
``supervision_rate`` for the on-target criterion and the following-error fault; latched
``on_target`` (std_msgs/Bool) and ``active_target`` (PoseStamped); the ``move_to`` action and the
``check_pose`` service on a helper node of their own (:mod:`fsp_ros.nodes.operator`).
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from rclpy.qos import DurabilityPolicy, QoSProfile, qos_profile_sensor_data
from rclpy.timer import Timer
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64MultiArray
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import MultiDOFJointTrajectory

from fsp_ros.core.command import SATURATION_POLICIES, Refusal
from fsp_ros.core.controller import Controller, Feedback, MotionState, PlannedMove
from fsp_ros.core.controller_settings import CORRECTIONS, LOAD_SOURCES, ControllerSettings
from fsp_ros.core.errors import ConfigError
from fsp_ros.core.frames import TwistFrame
from fsp_ros.core.goal import GoalCode, GoalOutcome, goal_outcome, goal_progress, refused
from fsp_ros.core.monitor import Level
from fsp_ros.core.platform import Platform, check_home_condition
from fsp_ros.core.rotations import matrix_to_quaternion, matrix_to_rpy
from fsp_ros.core.sample_window import SampleWindow, missed_percent
from fsp_ros.core.timed_path import MAX_WAYPOINTS
from fsp_ros.nodes import status_keys
from fsp_ros.nodes.description import DescriptionPublisher
from fsp_ros.nodes.messages import (
    DEFAULT_QUATERNION_TOLERANCE,
    FramedPose,
    Pose,
    Rejected,
    joint_state_message,
    leg_array_message,
    parse_joint_state,
    parse_pose,
    parse_target,
    parse_trajectory,
    parse_twist,
    parse_wrench,
    pose_message,
    stamp_seconds,
    wrench_message,
)
from fsp_ros.nodes.node import FspNode, Reception, realtime_specs
from fsp_ros.nodes.operator import GoalRecord, OperatorInterface
from fsp_ros.nodes.parameters import PIVOT_SPEC, TOOL_SPEC, ParameterSpec, platform_specs
from fsp_ros.nodes.planner import BackgroundPlanner, MoveRequest
from fsp_ros.nodes.runner import run

#: History depth of the reliable outputs: 1 s of a 1 kHz stream for a reader that falls behind.
OUTPUT_DEPTH = 1000
#: The controller's defaults: the specs below take theirs from here.
_DEFAULT = ControllerSettings()
_DEFAULT_LIMITS = _DEFAULT.limits
#: Ticks over which the loop's timing is reported in the status.
TIMING_WINDOW = 2000
#: The GIL switch interval of the process (s): a tick waiting for the interpreter gets it from the
#: planner's thread within this time (Python's default, 5 ms, is five control periods).
SWITCH_INTERVAL = 2e-4
#: Most targets one tick takes, after its command is out (at a 1 kHz tick, a stream of up to 16 kHz is
#: taken as it comes; each costs ~0.1 ms to take, check and count).
TARGETS_PER_TICK = 16
#: Pose estimates kept for the supervision timer: the newest. Each one taken costs the executor's
#: thread ~0.12 ms (taking, converting and judging it); at fk_node's 250 Hz, all five of a 50 Hz
#: supervision tick took 0.6 ms, enough to delay the control tick behind it.
ESTIMATE_DEPTH = 1
#: Latched outputs: the newest value for a late joiner.
LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: History depth of the reliable target_twist and target_trajectory subscriptions: the newest of those
#: queued together is planned, the others are coalesced.
TWIST_DEPTH = 10
TRAJECTORY_DEPTH = 10

SPECS = (
    *platform_specs(),
    ParameterSpec("frame_id", "fsp_base", "frame target poses and load wrenches must be given in"),
    ParameterSpec(
        "compensate", _DEFAULT.policy.compensate,
        "add the PZT compression δ (and the feedback correction) to the commanded lengths and drive "
        "the stacks; false commands the geometric lengths with the stacks undriven (0 V)",
    ),
    ParameterSpec(
        "saturation_policy", _DEFAULT.policy.saturation_policy,
        "what to do with a command whose voltage or force exceeds a limit: reject (a path is refused, "
        "a tick holds the last command) or clamp (voltage clamped to [V_min, V_max], status ERROR)",
        choices=SATURATION_POLICIES,
    ),
    ParameterSpec(
        "wrench_timeout", _DEFAULT.wrench_timeout,
        "age of the last load_wrench after which it is stale: nominal load is used, status WARN (s)",
        bounds=(1e-3, 3600.0),
    ),
    ParameterSpec(
        "max_condition_number", _DEFAULT.policy.max_condition,
        "poses whose statics Jacobian condition number exceeds this are too close to a singularity: "
        "a path through one is refused (dimensionless, m-based)",
        bounds=(1.0, math.inf),
    ),
    ParameterSpec(
        "target_depth", 1000, "history depth of the reliable target_pose subscription",
        read_only=True, bounds=(1, 100000),
    ),
    ParameterSpec(
        "quaternion_tolerance", DEFAULT_QUATERNION_TOLERANCE,
        "largest deviation of a target quaternion's norm from 1 that is normalised; beyond it the "
        "target is rejected",
        bounds=(0.0, 0.5),
    ),
    ParameterSpec("control_rate", _DEFAULT.control_rate, "rate of the control loop (Hz)", read_only=True,
                  bounds=(1.0, 10000.0)),
    ParameterSpec(
        "planning_share", 0.5,
        "largest share of a core spent planning moves (on a thread of its own) under a target stream "
        "faster than planning: after each plan the planner pauses (1/share - 1) planning times, and the "
        "targets that arrive meanwhile are coalesced to the newest",
        bounds=(0.01, 1.0),
    ),
    ParameterSpec(
        "max_catch_up", _DEFAULT.max_catch_up,
        "control periods a late tick advances the setpoint by at most (the time that really passed, up "
        "to this): a move keeps its planned time under mild lateness, later ticks slow it",
        read_only=True, bounds=(1, 100),
    ),
    ParameterSpec(
        "ticks_missed_warn", 1.0,
        "the status is WARN while more than this percentage of the last second's ticks was missed (%)",
        bounds=(0.0, 100.0),
    ),
    ParameterSpec(
        "feedback_stamp_tolerance", _DEFAULT.feedback_stamp_tolerance,
        "largest time a leg_length_feedback stamp may lie ahead of the node clock (s); later stamps are "
        "rejected (a sensor clock that runs ahead would freeze the correction)",
        bounds=(0.0, 10.0),
    ),
    ParameterSpec(
        "hold_rate", _DEFAULT.hold_rate,
        "rate at which an unchanged command is published again, for late joiners (Hz); "
        "the feedback correction sees it only when it is published",
        bounds=(0.1, 10000.0),
    ),
    ParameterSpec(
        "pose_rate", 100.0,
        "while the setpoint moves, setpoint_pose and work_pose are published at most at this rate, and with "
        "the first command once the motion starts or stops (Hz); 0 publishes them with every command",
        bounds=(0.0, 10000.0),
    ),
    ParameterSpec(
        "command_deadband", _DEFAULT.command_deadband,
        "a tick publishes when a commanded length changed by more than this since the last published command (m); "
        "feedback is compared with the published commands only",
        bounds=(0.0, 1e-3),
    ),
    ParameterSpec("motion.max_linear_velocity", _DEFAULT_LIMITS.max_linear_velocity,
                  "fastest speed of the pivot point along a move (m/s)", bounds=(1e-6, 1.0)),
    ParameterSpec("motion.max_linear_acceleration", _DEFAULT_LIMITS.max_linear_acceleration,
                  "largest acceleration of the pivot point (m/s^2)", bounds=(1e-5, 100.0)),
    ParameterSpec("motion.max_angular_velocity", _DEFAULT_LIMITS.max_angular_velocity,
                  "fastest turn of the platform (rad/s)", bounds=(1e-6, 10.0)),
    ParameterSpec("motion.max_angular_acceleration", _DEFAULT_LIMITS.max_angular_acceleration,
                  "largest angular acceleration of the platform (rad/s^2)", bounds=(1e-5, 1000.0)),
    ParameterSpec("motion.max_duration", _DEFAULT_LIMITS.max_duration,
                  "longest move (s): a target whose move would take longer is refused before its path is "
                  "checked, which bounds the cost of planning whatever the limits", bounds=(0.01, 3600.0)),
    TOOL_SPEC,
    PIVOT_SPEC,
    ParameterSpec(
        "frames.work", list(_DEFAULT.frames.work),
        "the work frame in fsp_base [x, y, z, roll, pitch, yaw] (m, rad; R = Rz(yaw) Ry(pitch) Rx(roll)): targets "
        "in frames.work_id, work_pose and the soft limits are in it; a change is refused while the setpoint moves",
    ),
    ParameterSpec("frames.work_id", "fsp_work",
                  "frame_id of targets, twists and trajectories given in the work frame, and of work_pose"),
    ParameterSpec("frames.tool_id", "fsp_tool",
                  "frame_id of targets and trajectories relative to the setpoint (where the move starts) along and "
                  "about the tool frame's axes there, and of twists in the current tool frame"),
    ParameterSpec(
        "limits.work_min", list(_DEFAULT.soft_limits.work_min),
        "soft limits: lowest [x, y, z, roll, pitch, yaw] (m, rad) of the tool frame in the work frame; every path "
        "is checked to stay above them; -inf (YAML -.inf): none; a change is refused while the setpoint moves",
        infinite=True,
    ),
    ParameterSpec(
        "limits.work_max", list(_DEFAULT.soft_limits.work_max),
        "soft limits: highest [x, y, z, roll, pitch, yaw] (m, rad) of the tool frame in the work frame; every path "
        "is checked to stay below them; inf (YAML .inf): none; a change is refused while the setpoint moves",
        infinite=True,
    ),
    ParameterSpec(
        "twist_timeout", _DEFAULT.twist_timeout,
        "time a target_twist is held (s): with no newer twist its path then decelerates to rest (the dead-man)",
        bounds=(1e-3, 10.0),
    ),
    ParameterSpec(
        "speed_scale", _DEFAULT.speed_scale,
        "share (0, 1] of the motion limits' speeds the next move or trajectory uses (accelerations by its "
        "square; a trajectory's times are stretched by 1/scale); MoveTo's own speed_scale multiplies it",
        bounds=(0.0, 1.0),
    ),
    ParameterSpec(
        "feedback_correction", _DEFAULT.correction_mode,
        "integral: an integrator per leg drives the measured length to the setpoint's; off: the model alone",
        choices=CORRECTIONS,
    ),
    ParameterSpec("correction.gain", _DEFAULT.gain, "integral gain of the correction (1/s)", bounds=(1e-6, 1e6)),
    ParameterSpec(
        "correction.settle_time", _DEFAULT.settle_time,
        "after a move ends, feedback sampled within this time does not feed the correction: the legs "
        "still lag behind the setpoint (s)",
        bounds=(0.0, 10.0),
    ),
    ParameterSpec(
        "correction.limit", _DEFAULT.correction_limit,
        "largest correction of a leg (m): there it is held and the status is ERROR", bounds=(1e-12, 1e-3),
    ),
    ParameterSpec(
        "feedback_timeout", _DEFAULT.feedback_timeout,
        "age of the latest leg_length_feedback after which the correction is frozen, status WARN (s)",
        bounds=(1e-4, 3600.0),
    ),
    ParameterSpec(
        "load_source", _DEFAULT.load_source,
        "load the statics use: topic (load_wrench, as from a force sensor), estimated (from the "
        "feedback) or nominal (gravity of load.mass only)",
        choices=LOAD_SOURCES,
    ),
    ParameterSpec(
        "estimate_time_constant", _DEFAULT.estimate_time_constant,
        "low-pass time constant of the load estimate (s); 0 takes each sample",
        bounds=(0.0, 3600.0),
    ),
    ParameterSpec("on_target.position_window", _DEFAULT.on_target.position_window,
                  "on target: the estimated pivot (or, without an estimate, every measured leg) within this of "
                  "the setpoint's (m)", bounds=(1e-12, 1e-2)),
    ParameterSpec("on_target.orientation_window", _DEFAULT.on_target.orientation_window,
                  "on target: the estimated orientation within this angle of the setpoint's (rad)", bounds=(1e-12, 1.0)),
    ParameterSpec("on_target.dwell", _DEFAULT.on_target.dwell,
                  "on target once the errors stayed within both windows this long, the setpoint at rest (s)",
                  bounds=(0.0, 60.0)),
    ParameterSpec("on_target.timeout", _DEFAULT.on_target.timeout,
                  "a MoveTo goal not on target this long after its setpoint came to rest is aborted (s)",
                  bounds=(1e-3, 3600.0)),
    ParameterSpec("following_error.limit", _DEFAULT.following.limit,
                  "largest error of the estimated pivot against the setpoint in force at its stamp (m): over it "
                  "for following_error.duration halts, status ERROR, moves refused until clear_fault",
                  bounds=(1e-9, 1.0)),
    ParameterSpec("following_error.leg_limit", _DEFAULT.following.leg_limit,
                  "largest error of a measured leg against the setpoint's, used without a recent estimate (m)",
                  bounds=(1e-9, 1.0)),
    ParameterSpec("following_error.duration", _DEFAULT.following.duration,
                  "time an error must stay over its limit to trip the following-error fault (s)", bounds=(0.0, 60.0)),
    ParameterSpec("supervision_rate", 50.0,
                  "rate at which pose estimates are taken for on-target and the following error, on_target is "
                  "published and MoveTo goals get feedback (Hz)", read_only=True, bounds=(1.0, 1000.0)),
    *realtime_specs(priority=50, cpu=1),  # the control thread runs SCHED_FIFO, pinned, where allowed (doc/realtime.md)
)


@dataclass(frozen=True)
class IkConfig:
    """Validated settings of the node."""

    platform: Platform
    frame_id: str
    controller: ControllerSettings
    frames: dict[str, TwistFrame]  # the frame_ids a target may give, and the kind of frame each names
    work_id: str
    quaternion_tolerance: float
    planning_share: float  # largest share of a core spent planning
    ticks_missed_warn: float  # %, of the last second's ticks
    pose_rate: float  # Hz, of setpoint_pose and work_pose while moving; 0: with every command


class IkNode(FspNode[IkConfig]):
    """The controller: targets start checked moves, every tick commands the setpoint."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("ik_node", SPECS, **kwargs)
        self.controller = Controller(self.config.platform, self.config.controller)
        self.targets = 0
        self.valid_targets = 0  # taken to plan: the newest of them is planned, older ones are superseded
        self.twists = 0
        self.twists_scaled = 0  # accepted with a share of the twist only: the whole one would leave a limit
        self.last_twist_scale = 1.0
        self.last_twist_zero = True  # the last valid twist was zero (none yet: as if it were)
        self.trajectories = 0
        self.trajectories_started = 0
        self.last_trajectory_start: float | None = None  # node clock (s) the last accepted trajectory starts at
        self.published = 0
        self.clamped = 0
        self.ticks = 0
        self.feedbacks = 0
        self.held_refusal = ""  # why the last tick held the previous command
        self.last_feedback_problem = ""  # why the last refused leg_length_feedback was refused
        sys.setswitchinterval(SWITCH_INTERVAL)
        self.planner = BackgroundPlanner(self.seconds_now, self.config.planning_share)
        self.last_tick_time: float | None = None  # node clock, s
        self.last_poses: tuple[float, MotionState] | None = None  # node clock (s) and motion of the last poses sent
        self.tick_intervals = SampleWindow(TIMING_WINDOW)  # s between ticks
        self.tick_computes = SampleWindow(TIMING_WINDOW)  # s of work per tick
        self.feedback_to_command = SampleWindow(TIMING_WINDOW)  # s
        self.feedback_arrived: float | None = None  # node clock of feedback no command has followed yet
        self.ticks_missed = 0
        outputs = QoSProfile(depth=OUTPUT_DEPTH)
        self.leg_publisher = self.create_publisher(JointState, "leg_lengths", outputs)
        self.voltage_publisher = self.create_publisher(Float64MultiArray, "pzt_voltage", outputs)
        self.compensation_publisher = self.create_publisher(Float64MultiArray, "pzt_compensation", outputs)
        self.setpoint_publisher = self.create_publisher(PoseStamped, "setpoint_pose", outputs)
        self.work_pose_publisher = self.create_publisher(PoseStamped, "work_pose", outputs)
        self.estimate_publisher = self.create_publisher(WrenchStamped, "estimated_wrench", 10)
        self.active_target_publisher = self.create_publisher(PoseStamped, "active_target", LATCHED)
        self.on_target_publisher = self.create_publisher(Bool, "on_target", LATCHED)
        self.on_target_published: bool | None = None
        # Targets wait in a queue no callback serves: the tick takes them after its command is out, so a
        # stream of any rate puts nothing in the executor's queue ahead of the tick's timer.
        self.target_subscription = self.create_sampled_subscription(
            PoseStamped, "target_pose", QoSProfile(depth=self.get_parameter("target_depth").value))
        self.twist_subscription = self.create_subscription(
            TwistStamped, "target_twist", self.on_twist, QoSProfile(depth=TWIST_DEPTH))
        self.trajectory_subscription = self.create_subscription(
            MultiDOFJointTrajectory, "target_trajectory", self.on_trajectory, QoSProfile(depth=TRAJECTORY_DEPTH))
        self.create_subscription(WrenchStamped, "load_wrench", self.on_wrench, qos_profile_sensor_data)
        self.create_subscription(JointState, "leg_length_feedback", self.on_feedback, qos_profile_sensor_data)
        self.estimate_subscription = self.create_sampled_subscription(
            PoseStamped, "estimated_pose", QoSProfile(depth=ESTIMATE_DEPTH))
        self.create_service(Trigger, "halt", self.on_halt)
        self.create_service(Trigger, "stop", self.on_stop)
        self.create_service(Trigger, "home", self.on_home)
        self.create_service(SetBool, "enable", self.on_enable)
        self.create_service(Trigger, "clear_fault", self.on_clear_fault)
        self.supervision_timer = self.create_timer(1.0 / float(self.get_parameter("supervision_rate").value),
                                                   self.on_supervise)
        self.goals: list[GoalRecord] = []  # accepted by the controller, not over yet (control thread only)
        self.operator = OperatorInterface(self)
        self.timer: Timer = self.create_timer(1.0 / self.config.controller.control_rate, self.on_tick)
        self.wrench_received: Reception | None = None
        self.clock_epoch_seen = self.clock_epoch
        self.description = DescriptionPublisher(self)

    def build_config(self, values: dict[str, Any]) -> IkConfig:
        platform = Platform.from_parameters(values)
        check_home_condition(platform, values["max_condition_number"])
        names = {"frame_id": values["frame_id"], "frames.work_id": values["frames.work_id"],
                 "frames.tool_id": values["frames.tool_id"]}
        for name, frame in names.items():
            if not frame:
                raise ConfigError(f"{name} must be a frame name, got an empty string")
        if len(set(names.values())) != len(names):
            raise ConfigError(f"frame_id, frames.work_id and frames.tool_id must differ, got {list(names.values())}")
        controller = ControllerSettings.from_parameters(values)
        current = self.controller if hasattr(self, "controller") else None
        if current is not None and not current.at_rest():
            old = current.settings
            changed = [name for name, new, was in (
                ("frames.work", controller.frames.work, old.frames.work),
                ("limits.work_min", controller.soft_limits.work_min, old.soft_limits.work_min),
                ("limits.work_max", controller.soft_limits.work_max, old.soft_limits.work_max),
            ) if new != was]
            if changed:
                raise ConfigError(f"{', '.join(changed)} may change only while the setpoint rests: the platform is "
                                  "moving (wait for the move's end, or halt)")
        return IkConfig(
            platform=platform,
            frame_id=values["frame_id"],
            controller=controller,
            frames={values["frame_id"]: "base", values["frames.work_id"]: "work", values["frames.tool_id"]: "tool"},
            work_id=values["frames.work_id"],
            quaternion_tolerance=values["quaternion_tolerance"],
            planning_share=values["planning_share"],
            ticks_missed_warn=values["ticks_missed_warn"],
            pose_rate=values["pose_rate"],
        )

    def apply_config(self, config: IkConfig) -> None:
        super().apply_config(config)
        if hasattr(self, "controller"):
            self.controller.configure(config.platform, config.controller)
            self.planner.share = config.planning_share

    def destroy_node(self) -> None:
        """Stop the operator's and the planner's threads before the node goes."""
        operator = getattr(self, "operator", None)
        if operator is not None:
            operator.destroy()
        planner = getattr(self, "planner", None)
        if planner is not None:
            planner.stop()
        super().destroy_node()

    # -- inputs -----------------------------------------------------------------------------------
    def on_wrench(self, message: WrenchStamped) -> None:
        wrench = parse_wrench(message, self.config.frame_id)
        if isinstance(wrench, Rejected):
            self.reject("load_wrench", wrench)
            return
        self.follow_clock()
        self.wrench_received = self.received_now()
        self.controller.set_disturbance(wrench, self.seconds_now(), stamp_seconds(message.header.stamp))

    def on_feedback(self, message: JointState) -> None:
        arrays = parse_joint_state(message, ("position",))
        if isinstance(arrays, Rejected):
            self.reject("leg_length_feedback", arrays)
            return
        self.follow_clock()
        now = self.seconds_now()
        stamp = stamp_seconds(message.header.stamp)
        outcome = self.controller.on_feedback(arrays["position"], stamp, now)
        if outcome is Feedback.AHEAD:
            self.last_feedback_problem = (
                f"stamped {stamp - now:.3g} s ahead of the node clock, more than feedback_stamp_tolerance "
                f"{self.config.controller.feedback_stamp_tolerance:g} s")
            self.reject("leg_length_feedback", Rejected("stamp_ahead", self.last_feedback_problem))
            return
        if outcome is Feedback.USED:
            self.last_feedback_problem = ""
            self.feedbacks += 1
            estimate = self.controller.estimate
            # the load this feedback implies, stamped with its sampling time, for whoever reads it
            if estimate is not None and self.estimate_publisher.get_subscription_count():
                self.publish_checked(
                    (self.estimate_publisher, wrench_message(message.header.stamp, self.config.frame_id, estimate.wrench))
                )
            if self.feedback_arrived is None:
                self.feedback_arrived = now

    def take_targets(self) -> None:
        """The targets queued since the last tick, up to :data:`TARGETS_PER_TICK` (the rest wait for the
        next tick), go to :meth:`on_targets`."""
        batch = self.take_waiting(self.target_subscription, TARGETS_PER_TICK)
        if batch:
            self.on_targets(batch)

    def on_targets(self, batch: list[PoseStamped]) -> None:
        """Hand the newest valid target of ``batch`` (oldest first) to the planner, once (older valid ones
        are counted as coalesced); nothing is planned on the executor's thread."""
        self.targets += len(batch)
        newest: FramedPose | None = None
        superseded = 0
        for item in batch:
            target = self.parse_target(item)
            if isinstance(target, Rejected):
                self.reject("target_pose", target)
                continue
            self.valid_targets += 1
            superseded += newest is not None
            newest = target
        if newest is not None:
            # one hand-over a batch: each wakes the planner's thread, which then contends with this one
            # for the interpreter
            self.planner.coalesce(superseded)
            self.submit_target(newest)

    def parse_target(self, message: PoseStamped) -> FramedPose | Rejected:
        """A target pose of the tool frame, in the frame its ``frame_id`` names (target_pose, a MoveTo
        goal, CheckPose)."""
        return parse_target(message, self.config.frames, self.config.quaternion_tolerance)

    def pivot_pose(self, target: FramedPose, position: np.ndarray, rotation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The pivot-frame pose in fsp_base of a target, a relative one (fsp_tool) from the pivot-frame
        pose ``position`` (m), ``rotation``."""
        return self.config.controller.frames.pivot_pose_of_target(
            _kind(target.frame), target.pose.position, target.pose.rotation, position, rotation)

    def submit(self, request: MoveRequest) -> None:
        """Hand a request to the planner: one still waiting is replaced (counted; a goal's is preempted)."""
        self.preempt(self.planner.submit(request))

    @staticmethod
    def preempt(replaced: MoveRequest | None) -> None:
        """A request the planner coalesced into a newer one: a goal's ends preempted."""
        if replaced is not None and isinstance(replaced.origin, GoalRecord):
            replaced.origin.finish(GoalOutcome(GoalCode.PREEMPTED, "a newer target or goal arrived before it was planned"))

    def submit_move(self, pose: Pose, speed_scale: float = 1.0, origin: object = None) -> None:
        """Hand a target of the pivot frame in fsp_base to the planner."""
        self.submit(MoveRequest(partial(self.controller.plan_move, pose.position, pose.rotation,
                                        speed_scale=speed_scale), origin))

    def start_goal(self, record: GoalRecord, target: FramedPose) -> None:
        """A MoveTo goal's move goes to the planner (called on the goal's thread)."""
        self.submit_target(target, record.goal.speed_scale, record)

    def submit_target(self, target: FramedPose, speed_scale: float = 1.0, origin: object = None) -> None:
        """Hand a target of the tool frame, in the frame it names, to the planner (converted to the pivot
        frame where its move starts: :meth:`Controller.plan_target`)."""
        plan = partial(self.controller.plan_target, _kind(target.frame), target.pose.position, target.pose.rotation,
                       speed_scale=speed_scale)
        self.submit(MoveRequest(plan, origin))

    def on_twist(self, message: TwistStamped) -> None:
        """The newest valid twist of this one and those queued behind it goes to the planner; a zero twist
        while the setpoint rests after a zero one asks for nothing."""
        batch = [message, *self.take_waiting(self.twist_subscription)]
        self.twists += len(batch)
        newest = None
        for item in batch:
            twist = parse_twist(item, self.config.frames)
            if isinstance(twist, Rejected):
                self.reject("target_twist", twist)
            else:
                newest = twist
        if newest is None:
            return
        zero = not (np.any(newest.linear) or np.any(newest.angular))
        idle = zero and self.last_twist_zero and self.controller.at_rest()
        self.last_twist_zero = zero
        if idle:
            return
        plan = partial(self.controller.plan_twist, _kind(newest.frame), newest.linear, newest.angular)
        self.submit(MoveRequest(plan, "target_twist"))

    def on_trajectory(self, message: MultiDOFJointTrajectory) -> None:
        """The newest valid trajectory of this one and those queued behind it goes to the planner, which
        builds and checks it whole (:meth:`Controller.plan_trajectory`)."""
        batch = [message, *self.take_waiting(self.trajectory_subscription)]
        self.trajectories += len(batch)
        newest = None
        for item in batch:
            waypoints = parse_trajectory(item, self.config.frames, self.config.quaternion_tolerance, MAX_WAYPOINTS)
            if isinstance(waypoints, Rejected):
                self.reject("target_trajectory", waypoints)
            else:
                newest = waypoints
        if newest is None:
            return
        self.last_twist_zero = True
        plan = partial(self.controller.plan_trajectory, _kind(newest.frame), newest.times, newest.positions,
                       newest.rotations, velocities=newest.velocities, angular_velocities=newest.angular_velocities)
        self.submit(MoveRequest(plan, "target_trajectory"))

    def accept_planned(self) -> None:
        """Commit the planner's newest outcome: a move starts at its start, a refusal is counted; a plan
        that started from a move no longer in progress is planned again."""
        outcome = self.planner.take()
        if outcome is None:
            return
        request, planned = outcome
        if not self.controller.current(planned):
            self.preempt(self.planner.retry(request))
            return
        record = request.origin if isinstance(request.origin, GoalRecord) else None
        if record is not None and record.cancel_requested:
            record.finish(GoalOutcome(GoalCode.CANCELLED, "cancelled before its move started"))
            return
        refusal = self.controller.accept(planned)
        topic = request.origin if request.origin in ("target_twist", "target_trajectory") else "target_pose"
        if refusal is not None:
            self.reject("move_to" if record else str(topic), Rejected(refusal.category, f"path refused: {refusal.reason}"))
            if record is not None:
                record.finish(refused(refusal.reason))
            return
        self.controller.goal_window = None if record is None else record.goal.window
        if record is not None:
            record.goal.accepted_at, record.goal.move = self.seconds_now(), self.controller.moves
            record.goal.position, record.goal.rotation = self.controller.hold_target()
            self.goals.append(record)
        if isinstance(planned, PlannedMove) and topic == "target_twist":
            self.last_twist_scale = planned.scale
            if planned.scale < 1.0:
                self.twists_scaled += 1
                self.warn_throttled("target_twist/scaled", f"target_twist scaled to {planned.scale:.3g} of itself to "
                                    f"stay within the limits: {planned.limited_by}")
        elif isinstance(planned, PlannedMove) and topic == "target_trajectory":
            self.trajectories_started += 1
            self.last_trajectory_start = planned.start
        self.publish_active_target(*self.controller.hold_target())

    def publish_active_target(self, position: np.ndarray, rotation: np.ndarray) -> None:
        """Where the setpoint is going now, as the tool frame in fsp_base (latched, for the visualizer and
        late joiners)."""
        position, rotation = self.config.controller.frames.tool_pose_in_base(position, rotation)
        self.publish_checked((self.active_target_publisher,
                              pose_message(self.get_clock().now().to_msg(), self.config.frame_id, position,
                                           matrix_to_quaternion(rotation))))

    # -- operator services ---------------------------------------------------------------------------
    def _halted(self, halt: bool) -> str:
        """Halt (decelerate, then hold) or stop (hold now): the planner's waiting target is dropped, the
        active goal ends (cancelled) once the setpoint rests."""
        self.follow_clock()
        self.end_goals("halted by the halt service" if halt else "stopped by the stop service")
        now = self.seconds_now()
        (self.controller.halt if halt else self.controller.stop)(now)
        position, rotation = self.controller.hold_target()
        self.publish_active_target(position, rotation)
        return "halting: decelerating within the acceleration limits, then holding" if halt else "stopped: holding"

    def on_halt(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        response.success, response.message = True, self._halted(halt=True)
        return response

    def on_stop(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        response.success, response.message = True, self._halted(halt=False)
        return response

    def on_home(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        """A move to the home pose, its end judged at once (its path on the planner's thread)."""
        self.follow_clock()
        position, rotation = self.controller.home_pose()
        refusal = self.controller.judge_target(position, rotation, self.seconds_now())
        if refusal is not None:
            response.success, response.message = False, f"home refused: {refusal.reason}"
            return response
        self.submit_move(Pose(position, matrix_to_quaternion(rotation), rotation))
        response.success, response.message = True, "homing: the move's path is checked before it starts"
        return response

    def on_enable(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        """Disable: halt, then hold the command (the stacks keep their voltage), new moves refused."""
        self.follow_clock()
        if not request.data:
            self.end_goals("the controller was disabled", GoalCode.ABORTED_FAULT)
        self.controller.set_enabled(bool(request.data), self.seconds_now())
        response.success = True
        response.message = "enabled" if request.data else "disabled: halting, then holding the command"
        return response

    def on_clear_fault(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        cleared = self.controller.clear_fault()
        response.success = True
        response.message = f"cleared: {cleared}" if cleared else "no fault to clear"
        if cleared:
            self.get_logger().info(f"fault cleared: {cleared}")
        return response

    def end_goals(self, reason: str, code: GoalCode = GoalCode.CANCELLED) -> None:
        """The planner's waiting request is dropped (a goal's ends at once), the accepted goals end once
        the setpoint rests."""
        waiting = self.planner.discard()
        if waiting is not None and isinstance(waiting.origin, GoalRecord):
            waiting.origin.finish(GoalOutcome(code, reason))
        for record in self.goals:
            record.goal.ended_by, record.goal.code_if_ended = reason, code

    # -- supervision ---------------------------------------------------------------------------------
    def on_supervise(self) -> None:
        """The pose estimates that arrived feed on-target and the following error; on_target is published
        when it changes."""
        self.follow_clock()
        now = self.seconds_now()
        had_fault = bool(self.controller.following.fault)
        for message in self.take_waiting(self.estimate_subscription):
            pose = parse_pose(message, self.config.frame_id, self.config.quaternion_tolerance)
            if isinstance(pose, Rejected):
                self.reject("estimated_pose", pose)
                continue
            # the estimate is of the tool frame (fk_node's frames.tool, the same value): the pivot frame's pose
            position, rotation = self.config.controller.frames.pivot_pose_of_base_target(pose.position, pose.rotation)
            self.controller.on_estimate(position, rotation, stamp_seconds(message.header.stamp), now)
        if not had_fault and self.controller.following.fault:
            self.end_goals(self.controller.following.fault, GoalCode.ABORTED_FOLLOWING_ERROR)
            self.get_logger().error(f"halted: {self.controller.following.fault}")
        self.judge_goals(now)
        on_target = self.controller.on_target()
        if on_target != self.on_target_published and self.publish_checked(
                (self.on_target_publisher, Bool(data=on_target))):
            self.on_target_published = on_target

    def follow_clock(self) -> None:
        """After the node clock jumped back or changed source, every input and command time is from
        before: the wrench and feedback are stale, the command history is forgotten."""
        if self.clock_epoch != self.clock_epoch_seen:
            self.clock_epoch_seen = self.clock_epoch
            self.controller.expire_inputs()

    def current_disturbance(self) -> np.ndarray:
        """The disturbance the statics use now (the load_source's, nominal when stale)."""
        self.follow_clock()
        rotation = self.controller.setpoint(self.seconds_now())[1]
        return self.controller.load_in_use(rotation, self.seconds_now())

    # -- the loop ---------------------------------------------------------------------------------
    def on_tick(self) -> None:
        """One control tick: the command now, published when the controller sends it; then the targets
        that arrived since the last tick."""
        began = time.perf_counter()
        stamp = self.get_clock().now().to_msg()
        now = stamp_seconds(stamp)  # as the feedback's stamp will be read: the history matches it exactly
        if self.last_tick_time is not None:
            interval = now - self.last_tick_time
            self.tick_intervals.append(interval)
            self.ticks_missed += max(0, round(interval * self.config.controller.control_rate) - 1)
        self.last_tick_time = now
        self.follow_clock()
        self.accept_planned()
        try:
            self.tick(now, stamp)
            self.take_targets()
        finally:
            self.tick_computes.append(time.perf_counter() - began)

    def judge_goals(self, now: float) -> None:
        """Each accepted goal: over (its outcome) or its progress; a cancelled one halts the platform."""
        for record in list(self.goals):
            goal = record.goal
            if record.cancel_requested and not goal.ended_by:
                goal.ended_by = "cancelled by the client"
                if self.controller.moves == goal.move:
                    self.controller.halt(now)
            outcome = goal_outcome(self.controller, goal, now)
            if outcome is None:
                record.progress = goal_progress(self.controller, goal, now)
                record.updated.set()
                continue
            record.finish(outcome)
            self.goals.remove(record)
            if not self.goals:
                self.controller.goal_window = None

    def tick(self, now: float, stamp: Any) -> None:
        """The controller's tick at ``now`` (s) and the command it sends, published stamped ``stamp``."""
        result = self.controller.tick(now)
        self.ticks += 1
        verdict = result.verdict
        if isinstance(verdict, Refusal):
            self.held_refusal = verdict.reason
            self.warn_throttled("tick/refused", f"holding the last command: {verdict.reason}", error=True)
        else:
            self.held_refusal = ""
        command = result.sent
        if command is None:
            return
        if command.clamped:  # every clamped command published, a held one each time it is
            self.clamped += 1
            self.warn_throttled("saturation/clamp", f"clamped command published: {command.clamped}", error=True)
        outputs = [(self.leg_publisher, joint_state_message(stamp, command.lengths, command.forces)),
                   (self.voltage_publisher, leg_array_message(command.voltages))]
        # The other outputs are for people and recorders: a topic nobody subscribes to costs the tick nothing
        # (a volatile message without a reader goes nowhere; a reader that joins gets the next tick's).
        if self.compensation_publisher.get_subscription_count():
            outputs.append((self.compensation_publisher, leg_array_message(command.compression)))
        poses = [publisher for publisher in (self.setpoint_publisher, self.work_pose_publisher)
                 if publisher.get_subscription_count()] if self.poses_due(now) else []
        if poses:
            setpoint, in_work = self.tool_poses(stamp, result.position, result.rotation)
            outputs += [(publisher, setpoint if publisher is self.setpoint_publisher else in_work) for publisher in poses]
        if not self.publish_checked(*outputs):
            return
        self.published += 1
        if self.feedback_arrived is not None:
            self.feedback_to_command.append(now - self.feedback_arrived)
            self.feedback_arrived = None

    def poses_due(self, now: float) -> bool:
        """Whether this tick's command takes setpoint_pose and work_pose along: at ``pose_rate`` while the
        setpoint moves (a viewer or a recorder needs no pose per tick), with the first command once the
        motion starts or stops, and with every command while it holds (they come at ``hold_rate``)."""
        state, rate = self.controller.state, self.config.pose_rate
        last = self.last_poses
        due = (rate == 0.0 or state is not MotionState.MOVING or last is None or last[1] is not state
               or now - last[0] >= 1.0 / rate - 0.5 / self.config.controller.control_rate)
        if due:
            self.last_poses = (now, state)
        return due

    def tool_poses(self, stamp: Any, position: np.ndarray, rotation: np.ndarray) -> tuple[PoseStamped, PoseStamped]:
        """setpoint_pose and work_pose of a pivot-frame setpoint: the tool frame in fsp_base and in the work frame."""
        config = self.config
        frames = config.controller.frames
        if frames.work_is_base and not frames.tool_tilted:  # the tool's pose in either is the pivot's (the default)
            quaternion = matrix_to_quaternion(rotation)
            return (pose_message(stamp, config.frame_id, position, quaternion),
                    pose_message(stamp, config.work_id, position, quaternion))
        tool = frames.tool_pose_in_base(position, rotation)
        in_work = frames.tool_pose_in_work(position, rotation)
        return (pose_message(stamp, config.frame_id, tool[0], matrix_to_quaternion(tool[1])),
                pose_message(stamp, config.work_id, in_work.positions, matrix_to_quaternion(in_work.rotations)))

    def node_status(self) -> tuple[Level, str, dict[str, Any]]:
        self.follow_clock()
        controller, now = self.controller, self.seconds_now()
        config = self.config.controller
        rate = config.control_rate
        missed = missed_percent(self.tick_intervals.values(max(1, round(rate))), rate)  # the last second's
        values: dict[str, Any] = {
            status_keys.MOTION_STATE: controller.state.value,
            status_keys.TARGETS_RECEIVED: self.targets,
            status_keys.TARGETS_VALID: self.valid_targets,
            status_keys.MOVES_STARTED: controller.moves,
            status_keys.MOVES_REFUSED: controller.refused,
            status_keys.TARGETS_COALESCED: self.planner.coalesced,
            status_keys.TWISTS_RECEIVED: self.twists,
            status_keys.TWISTS_SCALED: self.twists_scaled,
            status_keys.LAST_TWIST_SCALE: self.last_twist_scale,
            status_keys.TRAJECTORIES_RECEIVED: self.trajectories,
            status_keys.TRAJECTORIES_STARTED: self.trajectories_started,
            status_keys.SPEED_SCALE: config.speed_scale,
            status_keys.SOFT_LIMITS: "active" if config.soft_limits.active else "none",
            status_keys.MOVE_TIME_LOST: controller.time_lost,
            status_keys.LAST_PLANNING_TIME: self.planner.planning_time,
            status_keys.TICKS: self.ticks,
            status_keys.TICKS_MISSED_TOTAL: self.ticks_missed,
            status_keys.TICKS_MISSED_PERCENT: missed,
            status_keys.COMMANDS_RATE_LIMITED: controller.rate_limited,
            **_timing(status_keys.TICK_INTERVAL_P50, status_keys.TICK_INTERVAL_P99, self.tick_intervals, 1e3),
            **_timing(status_keys.TICK_COMPUTE_P50, status_keys.TICK_COMPUTE_P99, self.tick_computes, 1e6),
            **_timing(status_keys.FEEDBACK_TO_COMMAND_P50, status_keys.FEEDBACK_TO_COMMAND_P99,
                      self.feedback_to_command, 1e3),
            status_keys.COMMANDS_PUBLISHED: self.published,
            status_keys.COMMANDS_CLAMPED_TOTAL: self.clamped,
            status_keys.TICKS_HELD: controller.tick_refusals,
            status_keys.COMPENSATION: "on" if config.policy.compensate else "off",
            status_keys.SATURATION_POLICY: config.policy.saturation_policy,
            status_keys.FEEDBACK_CORRECTION: config.correction_mode,
            status_keys.LOAD_SOURCE: config.load_source,
            status_keys.FEEDBACK_RECEIVED: self.feedbacks,
            status_keys.FEEDBACK_UNMATCHED: controller.feedback_unmatched,
        }
        if controller.last_refusal:
            values[status_keys.LAST_REFUSED_MOVE] = controller.last_refusal
        position, rotation, _, _ = controller.setpoint(now)
        in_work = config.frames.tool_pose_in_work(position, rotation)
        values[status_keys.TOOL_IN_WORK] = _legs(np.concatenate([in_work.positions, matrix_to_rpy(in_work.rotations)]))
        values[status_keys.CORRECTION] = _legs(controller.correction * 1e9)
        values[status_keys.CORRECTION_HEADROOM] = _legs((config.correction_limit - np.abs(controller.correction)) * 1e9)
        values[status_keys.LAST_FEEDBACK_ERROR] = _legs(controller.last_error * 1e9)
        feedback_age = controller.feedback_age(now)
        values[status_keys.FEEDBACK_AGE] = "none received" if feedback_age is None else feedback_age
        if controller.estimate is not None:
            values[status_keys.ESTIMATED_WRENCH] = _legs(controller.estimate.wrench)
            values[status_keys.ESTIMATED_MASS] = controller.estimate.mass
            values[status_keys.ESTIMATED_COM_OFFSET] = _legs(controller.estimate.com_offset)
        age = controller.wrench_age(now)
        if age is None:
            values[status_keys.LOAD_WRENCH] = "none received: nominal load"
        else:
            values[status_keys.LOAD_WRENCH_AGE] = age
            values[status_keys.LOAD_WRENCH] = _legs(controller.disturbance)
        command = controller.command
        values[status_keys.ON_TARGET] = controller.on_target()
        values[status_keys.ENABLED] = controller.enabled
        values[status_keys.HALTS] = controller.halts
        if controller.halted_at is not None:
            values[status_keys.LAST_HALT_TIME] = f"{controller.halted_at:.6f}"  # a stamp: every digit
        values[status_keys.FOLLOWING_ERROR_FAULTS] = controller.following.trips
        latest = controller.on_target_judge.latest
        if latest is not None:
            values[status_keys.FOLLOWING_ERROR] = latest.position
            values[status_keys.FOLLOWING_ERROR_SOURCE] = "pose estimate" if latest.leg is None else f"leg {latest.leg + 1}"
        if controller.following.fault:
            return Level.ERROR, f"fault: {controller.following.fault}; moves refused until clear_fault", values
        if self.held_refusal:
            return Level.ERROR, f"holding the last command: {self.held_refusal}", values
        if command is not None and command.clamped:
            return Level.ERROR, f"clamped command held: {command.clamped}", values
        if config.correction_mode == "integral" and np.any(controller.at_limit()):
            legs = " ".join(str(i + 1) for i in np.flatnonzero(controller.at_limit()))
            return Level.ERROR, f"correction held at its limit on leg(s) {legs}", values
        # the home pose held from the start, before any move or feedback, is not a frozen correction yet
        if controller.correction_frozen(now) and (controller.moves or controller.feedback_time is not None):
            cause = f" (the last one was refused: {self.last_feedback_problem})" if self.last_feedback_problem else ""
            return Level.WARN, f"no recent usable leg_length_feedback: correction frozen{cause}", values
        if config.load_source == "topic" and age is not None and age > config.wrench_timeout:
            return Level.WARN, "load_wrench stale: commanding for the nominal load", values
        if missed > self.config.ticks_missed_warn:
            late = (f"the control loop is late: {missed:.2g} % of the last second's ticks missed "
                    f"(above ticks_missed_warn {self.config.ticks_missed_warn:g} %)")
            return Level.WARN, late, values
        return Level.OK, controller.state.value, values


def _kind(frame: str) -> TwistFrame:
    """A frame kind as parse_target gives it ("base", "work" or "tool")."""
    if frame == "work":
        return "work"
    if frame == "tool":
        return "tool"
    return "base"


def _timing(p50: str, p99: str, samples: SampleWindow, scale: float) -> dict[str, float]:
    """p50 and p99 of the recent ``samples`` (s) times ``scale`` under the keys ``p50`` and ``p99``;
    empty without samples."""
    if not len(samples):
        return {}
    median, high = samples.percentiles(50.0, 99.0)
    return {p50: median * scale, p99: high * scale}


def _legs(values: np.ndarray) -> str:
    return " ".join(f"{v:.6g}" for v in values)


def main(args: list[str] | None = None) -> int:
    """Run the node until shut down; exit code 0, or 2 if the parameters are invalid."""
    return run(IkNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
