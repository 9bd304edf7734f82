"""The controller's settings: ik_node's parameters as one validated value (SI units), and their defaults."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from fsp_ros.core.command import CommandPolicy
from fsp_ros.core.errors import ConfigError
from fsp_ros.core.frames import Frames, SoftLimits, WorkspaceLimits, resolve_tool
from fsp_ros.core.motion import MotionLimits
from fsp_ros.core.rotations import FloatArray
from fsp_ros.core.supervision import FollowingErrorLimits, OnTargetWindow

#: Choices of ``feedback_correction``.
CORRECTIONS = ("integral", "off")
#: Choices of ``load_source``.
LOAD_SOURCES = ("topic", "estimated", "nominal")
#: ik_node's flat parameters (as in the parameters YAML) :meth:`ControllerSettings.from_parameters` reads.
CONTROLLER_PARAMETERS = (
    "compensate", "saturation_policy", "max_condition_number", "motion.max_linear_velocity",
    "motion.max_linear_acceleration", "motion.max_angular_velocity", "motion.max_angular_acceleration",
    "motion.pivot", "control_rate", "feedback_correction", "correction.gain", "correction.limit",
    "feedback_timeout", "load_source", "wrench_timeout", "estimate_time_constant", "command_deadband", "hold_rate",
    "motion.max_duration", "max_catch_up", "correction.settle_time", "feedback_stamp_tolerance",
    "on_target.position_window", "on_target.orientation_window", "on_target.dwell", "on_target.timeout",
    "following_error.limit", "following_error.leg_limit", "following_error.duration",
    "frames.work", "frames.tool", "limits.work_min", "limits.work_max", "twist_timeout", "speed_scale",
)


@dataclass(frozen=True)
class ControllerSettings:
    """Validated settings of the controller (SI units). The defaults are ik_node's: its parameter
    specs take them from here."""

    policy: CommandPolicy = field(default_factory=CommandPolicy)
    limits: MotionLimits = field(default_factory=MotionLimits)
    frames: Frames = field(default_factory=Frames)  # the work frame in fsp_base, the tool frame in fsp_platform
    soft_limits: SoftLimits = field(default_factory=SoftLimits)  # of the tool frame in the work frame
    control_rate: float = 1000.0  # Hz
    correction_mode: str = "integral"  # one of CORRECTIONS
    gain: float = 50.0  # 1/s
    correction_limit: float = 2e-7  # m
    feedback_timeout: float = 0.1  # s
    load_source: str = "topic"  # one of LOAD_SOURCES
    wrench_timeout: float = 0.5  # s
    estimate_time_constant: float = 0.05  # s
    command_deadband: float = 1e-11  # m: a command is sent when a length changed by more than this
    hold_rate: float = 10.0  # Hz: an unchanged command is sent again at this rate
    max_catch_up: int = 5  # control periods a late tick may advance the setpoint by
    settle_time: float = 0.05  # s after a move's end before its feedback feeds the correction (the legs lag)
    feedback_stamp_tolerance: float = 0.05  # s a feedback stamp may lie ahead of the clock
    on_target: OnTargetWindow = field(default_factory=OnTargetWindow)
    following: FollowingErrorLimits = field(default_factory=FollowingErrorLimits)
    twist_timeout: float = 0.1  # s a twist is held before its path decelerates to rest (the dead-man)
    speed_scale: float = 1.0  # in (0, 1]: the motion limits' velocities of moves and trajectories scaled by it

    def __post_init__(self) -> None:
        if not isinstance(self.frames, Frames):
            raise ConfigError(f"frames must be Frames, got {type(self.frames).__name__}")
        if not isinstance(self.soft_limits, SoftLimits):
            raise ConfigError(f"soft_limits must be SoftLimits, got {type(self.soft_limits).__name__}")
        if not (math.isfinite(self.speed_scale) and 0.0 < self.speed_scale <= 1.0):
            raise ConfigError(f"speed_scale must be in (0, 1], got {self.speed_scale!r}")
        if not (math.isfinite(self.twist_timeout) and 0.0 <= self.twist_timeout <= self.limits.max_duration):
            raise ConfigError(f"twist_timeout must be a number of seconds in [0, motion.max_duration "
                              f"{self.limits.max_duration:g}], got {self.twist_timeout!r}")
        if self.correction_mode not in CORRECTIONS:
            raise ConfigError(f"feedback_correction must be one of {CORRECTIONS}, got {self.correction_mode!r}")
        if self.load_source not in LOAD_SOURCES:
            raise ConfigError(f"load_source must be one of {LOAD_SOURCES}, got {self.load_source!r}")
        for name in ("control_rate", "gain", "correction_limit", "feedback_timeout", "wrench_timeout", "hold_rate"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"{name} must be a finite number > 0, got {value!r}")
        if isinstance(self.max_catch_up, bool) or not (isinstance(self.max_catch_up, int) and self.max_catch_up >= 1):
            raise ConfigError(f"max_catch_up must be an integer >= 1, got {self.max_catch_up!r}")
        for name in ("estimate_time_constant", "command_deadband", "settle_time", "feedback_stamp_tolerance"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ConfigError(f"{name} must be a finite number >= 0, got {value!r}")

    @property
    def pivot(self) -> FloatArray:
        """(3,) the point of fsp_platform the controller moves (m): the tool frame's origin."""
        return self.frames.pivot

    @property
    def workspace(self) -> WorkspaceLimits:
        """The frames and soft limits every path check keeps (:func:`~fsp_ros.core.motion.check_path`)."""
        return WorkspaceLimits(self.frames, self.soft_limits)

    @classmethod
    def from_parameters(
        cls, values: Mapping[str, Any], correction_mode: str | None = None, limits: MotionLimits | None = None
    ) -> ControllerSettings:
        """The settings from ik_node's flat parameters (:data:`CONTROLLER_PARAMETERS`; the node's, or
        ``node_parameters(path, "/**/ik_node")`` of a parameters file).

        ``correction_mode`` (one of ``integral``, ``off``) replaces ``feedback_correction``; ``limits``
        replaces the ``motion.*`` limits. A missing parameter is a ConfigError naming it.
        """
        missing = [name for name in CONTROLLER_PARAMETERS if name not in values]
        if missing:
            raise ConfigError(f"ik_node parameters missing for the controller: {', '.join(missing)}")
        if limits is None:
            limits = MotionLimits(
                max_linear_velocity=float(values["motion.max_linear_velocity"]),
                max_linear_acceleration=float(values["motion.max_linear_acceleration"]),
                max_angular_velocity=float(values["motion.max_angular_velocity"]),
                max_angular_acceleration=float(values["motion.max_angular_acceleration"]),
                max_duration=float(values["motion.max_duration"]),
            )
        return cls(
            policy=CommandPolicy(compensate=bool(values["compensate"]), saturation_policy=str(values["saturation_policy"]),
                                 max_condition=float(values["max_condition_number"])),
            limits=limits,
            frames=Frames(work=values["frames.work"], tool=resolve_tool(values["frames.tool"], values["motion.pivot"])),
            soft_limits=SoftLimits(work_min=values["limits.work_min"], work_max=values["limits.work_max"]),
            twist_timeout=float(values["twist_timeout"]),
            speed_scale=float(values["speed_scale"]),
            control_rate=float(values["control_rate"]),
            correction_mode=str(values["feedback_correction"] if correction_mode is None else correction_mode),
            gain=float(values["correction.gain"]),
            correction_limit=float(values["correction.limit"]),
            feedback_timeout=float(values["feedback_timeout"]),
            load_source=str(values["load_source"]),
            wrench_timeout=float(values["wrench_timeout"]),
            estimate_time_constant=float(values["estimate_time_constant"]),
            command_deadband=float(values["command_deadband"]),
            hold_rate=float(values["hold_rate"]),
            max_catch_up=int(values["max_catch_up"]),
            settle_time=float(values["correction.settle_time"]),
            feedback_stamp_tolerance=float(values["feedback_stamp_tolerance"]),
            on_target=OnTargetWindow(
                position_window=float(values["on_target.position_window"]),
                orientation_window=float(values["on_target.orientation_window"]),
                dwell=float(values["on_target.dwell"]), timeout=float(values["on_target.timeout"]),
            ),
            following=FollowingErrorLimits(
                limit=float(values["following_error.limit"]), leg_limit=float(values["following_error.leg_limit"]),
                duration=float(values["following_error.duration"]),
            ),
        )
