"""``ik_node``: target pose -> commanded leg lengths with PZT compensation, drive voltages, forces.

Subscribes ``target_pose`` (geometry_msgs/PoseStamped, reliable) and ``load_wrench``
(geometry_msgs/WrenchStamped, best effort: the disturbance on top of gravity, in fsp_base axes
about the platform origin). Publishes ``leg_lengths`` (sensor_msgs/JointState, ``position`` = the
commanded length ℓ + δ in m, ``effort`` = the axial force in N, stamp copied from the target),
``pzt_voltage`` and ``pzt_compensation`` (std_msgs/Float64MultiArray, V and m, per leg).
A target that is malformed, outside the leg stroke or too close to a singularity gives no output;
one whose voltage or force would exceed a limit is dropped, or clamped and reported as ERROR when
``saturation_policy`` is ``clamp``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from fsp_ros.core.command import SATURATION_POLICIES, CommandPolicy, Refusal, judge
from fsp_ros.core.kinematics import MAX_CONDITION_NUMBER, solve_inverse
from fsp_ros.core.monitor import Level
from fsp_ros.core.platform import Platform, check_home_condition
from fsp_ros.nodes.base import FspNode, Reception, run
from fsp_ros.nodes.description import DescriptionPublisher
from fsp_ros.nodes.messages import (
    DEFAULT_QUATERNION_TOLERANCE,
    Pose,
    Rejected,
    joint_state_message,
    leg_array_message,
    parse_pose,
    parse_wrench,
)
from fsp_ros.nodes.parameters import ParameterSpec, platform_specs

#: History depth of the reliable outputs: 1 s of a 1 kHz stream for a reader that falls behind.
OUTPUT_DEPTH = 1000

SPECS = (
    *platform_specs(),
    ParameterSpec("frame_id", "fsp_base", "frame target poses and load wrenches must be given in"),
    ParameterSpec(
        "compensate", True,
        "add the PZT compression δ to the commanded lengths and drive the stacks; false commands "
        "the geometric lengths with the stacks undriven (0 V)",
    ),
    ParameterSpec(
        "saturation_policy", "reject",
        "what to do with a command whose voltage or force exceeds a limit: reject (publish nothing) "
        "or clamp (voltage clamped to [V_min, V_max], published, status ERROR)",
        choices=SATURATION_POLICIES,
    ),
    ParameterSpec(
        "wrench_timeout", 0.5,
        "age of the last load_wrench after which it is stale: nominal load is used, status WARN (s)",
        bounds=(1e-3, 3600.0),
    ),
    ParameterSpec(
        "max_condition_number", MAX_CONDITION_NUMBER,
        "targets whose statics Jacobian condition number exceeds this are too close to a "
        "singularity and rejected (dimensionless, m-based)",
        bounds=(1.0, math.inf),
    ),
    ParameterSpec(
        "target_depth", 1000,
        "history depth of the reliable target_pose subscription: targets that can wait while the "
        "node is busy (they are then answered as one batch) before the oldest is dropped",
        read_only=True, bounds=(1, 100000),
    ),
    ParameterSpec(
        "quaternion_tolerance", DEFAULT_QUATERNION_TOLERANCE,
        "largest deviation of a target quaternion's norm from 1 that is normalised; beyond it the "
        "target is rejected",
        bounds=(0.0, 0.5),
    ),
)


@dataclass(frozen=True)
class IkConfig:
    """Validated settings of the node."""

    platform: Platform
    frame_id: str
    policy: CommandPolicy
    wrench_timeout: float  # s
    quaternion_tolerance: float


class IkNode(FspNode[IkConfig]):
    """Inverse kinematics and compensation for each target pose."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("ik_node", SPECS, **kwargs)
        self.wrench = np.zeros(6)
        self.wrench_received: Reception | None = None
        self.targets = 0
        self.published = 0
        self.clamped = 0
        self._reported_clamped = 0
        self.largest_batch = 0
        outputs = QoSProfile(depth=OUTPUT_DEPTH)
        self.leg_publisher = self.create_publisher(JointState, "leg_lengths", outputs)
        self.voltage_publisher = self.create_publisher(Float64MultiArray, "pzt_voltage", outputs)
        self.compensation_publisher = self.create_publisher(Float64MultiArray, "pzt_compensation", outputs)
        self.target_subscription = self.create_subscription(
            PoseStamped, "target_pose", self.on_target, QoSProfile(depth=self.get_parameter("target_depth").value)
        )
        self.create_subscription(WrenchStamped, "load_wrench", self.on_wrench, qos_profile_sensor_data)
        self.description = DescriptionPublisher(self)

    def build_config(self, values: dict[str, Any]) -> IkConfig:
        platform = Platform.from_parameters(values)
        check_home_condition(platform, values["max_condition_number"])
        return IkConfig(
            platform=platform,
            frame_id=values["frame_id"],
            policy=CommandPolicy(
                compensate=values["compensate"],
                saturation_policy=values["saturation_policy"],
                max_condition=values["max_condition_number"],
            ),
            wrench_timeout=values["wrench_timeout"],
            quaternion_tolerance=values["quaternion_tolerance"],
        )

    def on_wrench(self, message: WrenchStamped) -> None:
        wrench = parse_wrench(message, self.config.frame_id)
        if isinstance(wrench, Rejected):
            self.reject("load_wrench", wrench)
            return
        self.wrench = wrench
        self.wrench_received = self.received_now()

    def wrench_age(self) -> float | None:
        """Seconds since the last valid load_wrench (node clock), None if there was none."""
        return self.age(self.wrench_received)

    def current_disturbance(self) -> np.ndarray:
        """The latest load wrench; zero (nominal) if none arrived or it is older than the timeout."""
        age = self.wrench_age()
        if age is None:
            return np.zeros(6)
        if age > self.config.wrench_timeout:
            self.warn_throttled(
                "load_wrench/stale",
                f"load_wrench is {age:.2f} s old (timeout {self.config.wrench_timeout} s): using nominal load",
            )
            return np.zeros(6)
        return self.wrench

    def on_target(self, message: PoseStamped) -> None:
        """Answer this target and every other one already waiting, solved as one batch."""
        batch = [message, *self.take_waiting(self.target_subscription)]
        self.targets += len(batch)
        self.largest_batch = max(self.largest_batch, len(batch))
        config = self.config
        accepted: list[tuple[PoseStamped, Pose]] = []
        for item in batch:
            pose = parse_pose(item, config.frame_id, config.quaternion_tolerance)
            if isinstance(pose, Rejected):
                self.reject("target_pose", pose)
            else:
                accepted.append((item, pose))
        if accepted:
            self.answer(accepted)

    def answer(self, accepted: list[tuple[PoseStamped, Pose]]) -> None:
        """Inverse kinematics of valid targets in one batch; publish or refuse each as judged."""
        config = self.config
        positions = np.array([pose.position for _, pose in accepted])
        rotations = np.array([pose.rotation for _, pose in accepted])
        solution = solve_inverse(
            config.platform, positions, rotations, self.current_disturbance(), compensate=config.policy.compensate
        )
        for (message, _), verdict in zip(accepted, judge(config.platform, solution, config.policy), strict=True):
            if isinstance(verdict, Refusal):
                self.reject("target_pose", Rejected(verdict.category, verdict.reason))
                continue
            if verdict.clamped:
                self.clamped += 1
                self.warn_throttled("saturation/clamp", f"clamped command published: {verdict.clamped}", error=True)
            self.published += self.publish_checked(
                (self.leg_publisher, joint_state_message(message.header.stamp, verdict.lengths, verdict.forces)),
                (self.voltage_publisher, leg_array_message(verdict.voltages)),
                (self.compensation_publisher, leg_array_message(verdict.compression)),
            )

    def node_status(self) -> tuple[Level, str, dict[str, Any]]:
        values: dict[str, Any] = {
            "targets received": self.targets,
            "commands published": self.published,
            "commands clamped (total)": self.clamped,
            "largest batch (targets queued together)": self.largest_batch,
            "compensation": "on" if self.config.policy.compensate else "off",
            "saturation_policy": self.config.policy.saturation_policy,
        }
        age = self.wrench_age()
        if age is None:
            values["load_wrench"] = "none received: nominal load"
        else:
            values["load_wrench age (s)"] = age
            values["load_wrench [Fx Fy Fz Mx My Mz]"] = " ".join(f"{v:.6g}" for v in self.wrench)
        fresh_clamps = self.clamped - self._reported_clamped
        self._reported_clamped = self.clamped
        if fresh_clamps:
            return Level.ERROR, f"{fresh_clamps} saturated command(s) clamped since the last report", values
        if age is not None and age > self.config.wrench_timeout:
            return Level.WARN, "load_wrench stale: commanding for the nominal load", values
        return Level.OK, "running", values


def main(args: list[str] | None = None) -> int:
    """Run the node until shut down; exit code 0, or 2 if the parameters are invalid."""
    return run(IkNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
