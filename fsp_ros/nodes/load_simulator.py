"""``load_simulator``: the external load on the platform and the leg lengths it really reaches.

Publishes ``load_wrench`` (geometry_msgs/WrenchStamped, best effort) at ``publish_rate``: the
disturbance of the configured load profile on top of gravity, in fsp_base axes about the platform
origin. For every command on ``leg_lengths`` (sensor_msgs/JointState, ``position`` = commanded
lengths) it finds the pose the platform settles at under the true load (commanded length minus
the PZT compression there) and publishes ``leg_length_feedback`` (JointState, best effort):
``position`` = the geometric leg lengths reached plus optional sensor noise (m), ``effort`` = the
true axial forces (N), stamp copied from the command. Commands that queued up while it was busy
are superseded by the newest: the platform goes straight there. When the load changes while the
command holds, the feedback is published again (stamped with the current time) on a tick, at most
at ``feedback_rate``.
The profile clock restarts whenever a profile parameter changes.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import WrenchStamped
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from rclpy.timer import Timer
from sensor_msgs.msg import JointState

from fsp_ros.core.loads import PARAMETER_PREFIX, PROFILE_KINDS, LoadProfile
from fsp_ros.core.monitor import Level
from fsp_ros.core.plant import PlantState, feedback_lengths, reach
from fsp_ros.core.platform import Platform
from fsp_ros.core.rotations import rpy_to_matrix
from fsp_ros.nodes.base import FspNode, run
from fsp_ros.nodes.messages import Rejected, joint_state_message, parse_joint_state, wrench_message
from fsp_ros.nodes.parameters import ParameterSpec, platform_specs

_DEFAULT_PROFILE = LoadProfile()
_PROFILE_DESCRIPTIONS = {
    "kind": "load profile: nominal (gravity only), step, sine, shock or mass_change",
    "direction": "axis of the disturbance force in fsp_base [x, y, z] (normalised; -z adds to gravity)",
    "step_force": "force of the step profile along the direction (N)",
    "step_time": "profile time of the step (s)",
    "sine_amplitude": "amplitude of the sine profile along the direction (N)",
    "sine_frequency": "frequency of the sine profile (Hz)",
    "shock_force": "largest peak of a shock impulse along the direction (N)",
    "shock_interval": "one shock impulse per window of this length, at a random offset (s)",
    "shock_duration": "length of one half-sine shock impulse (s)",
    "seed": "seed of the random shock impulses",
    "mass_change": "payload mass added at mass_change_time, its weight along -z (kg)",
    "mass_change_time": "profile time of the mass change (s)",
    "application_point": "where the disturbance force acts, in fsp_platform [x, y, z] (m)",
}
_PROFILE_CHOICES = {"kind": PROFILE_KINDS}


def _profile_default(name: str) -> Any:
    value = getattr(_DEFAULT_PROFILE, name)
    return list(value) if isinstance(value, tuple) else value


SPECS = (
    *platform_specs(),
    ParameterSpec("frame_id", "fsp_base", "frame of the published load wrench"),
    ParameterSpec("publish_rate", 100.0, "rate of load_wrench (Hz)", bounds=(0.1, 10000.0)),
    ParameterSpec(
        "feedback_rate", 100.0,
        "highest rate at which the reached lengths are published again while a command holds and "
        "the load changes (Hz); every new command is answered at once",
        bounds=(0.1, 10000.0),
    ),
    ParameterSpec(
        "noise_std", 0.0, "standard deviation of the Gaussian leg-length sensor noise (m)",
        bounds=(0.0, 1e-3),
    ),
    ParameterSpec("noise_seed", 0, "seed of the sensor noise", bounds=(0, 2**31 - 1)),
    *(
        ParameterSpec(
            PARAMETER_PREFIX + item.name, _profile_default(item.name), _PROFILE_DESCRIPTIONS[item.name],
            choices=_PROFILE_CHOICES.get(item.name),
        )
        for item in fields(LoadProfile)
        if item.name in _PROFILE_DESCRIPTIONS
    ),
)


@dataclass(frozen=True)
class SimulatorConfig:
    """Validated settings of the node."""

    platform: Platform
    profile: LoadProfile
    frame_id: str
    publish_rate: float  # Hz
    feedback_rate: float  # Hz
    noise_std: float  # m
    noise_seed: int


class LoadSimulator(FspNode[SimulatorConfig]):
    """Load profile publisher and the platform plant."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("load_simulator", SPECS, **kwargs)
        self.profile_origin = self.seconds_now()
        self.rng = np.random.default_rng(self.config.noise_seed)
        self.command: np.ndarray | None = None
        self.reached: PlantState | None = None
        self.reached_wrench: np.ndarray | None = None
        self.resettled_at = -np.inf  # node clock of the last feedback published by the timer, s
        self.commands = 0
        self.superseded = 0
        self.feedbacks = 0
        self.wrench_publisher = self.create_publisher(WrenchStamped, "load_wrench", qos_profile_sensor_data)
        self.feedback_publisher = self.create_publisher(
            JointState, "leg_length_feedback", qos_profile_sensor_data
        )
        self.command_subscription = self.create_subscription(
            JointState, "leg_lengths", self.on_command, QoSProfile(depth=10)
        )
        self.timer: Timer = self.create_timer(1.0 / self.config.publish_rate, self.on_tick)

    def build_config(self, values: dict[str, Any]) -> SimulatorConfig:
        platform = Platform.from_parameters(values)
        profile_values = {**values, PARAMETER_PREFIX + "gravity": platform.gravity}
        return SimulatorConfig(
            platform=platform,
            profile=LoadProfile.from_parameters(profile_values),
            frame_id=values["frame_id"],
            publish_rate=values["publish_rate"],
            feedback_rate=values["feedback_rate"],
            noise_std=values["noise_std"],
            noise_seed=values["noise_seed"],
        )

    def apply_config(self, config: SimulatorConfig) -> None:
        old = self.config
        super().apply_config(config)
        if config.profile != old.profile:
            self.profile_origin = self.seconds_now()
            self.get_logger().info(f"load profile {config.profile.kind} (profile clock restarted)")
        if config.noise_seed != old.noise_seed:
            self.rng = np.random.default_rng(config.noise_seed)
        if config.publish_rate != old.publish_rate:
            self.timer.cancel()
            self.destroy_timer(self.timer)
            self.timer = self.create_timer(1.0 / config.publish_rate, self.on_tick)

    def profile_time(self) -> float:
        """Seconds since the profile started (node clock)."""
        return self.seconds_now() - self.profile_origin

    def true_wrench(self) -> np.ndarray:
        """The disturbance now, turned with the platform's last reached orientation."""
        rotation = None if self.reached is None else rpy_to_matrix(self.reached.poses[0, 3:])
        return self.config.profile.wrench(self.profile_time(), rotation)

    def on_tick(self) -> None:
        wrench = self.true_wrench()
        now = self.get_clock().now()
        stamp = now.to_msg()
        self.publish_checked((self.wrench_publisher, wrench_message(stamp, self.config.frame_id, wrench)))
        seconds = now.nanoseconds * 1e-9
        due = seconds - self.resettled_at >= 1.0 / self.config.feedback_rate
        held = self.reached_wrench is not None and np.array_equal(wrench, self.reached_wrench)
        if self.command is not None and due and not held:
            self.resettled_at = seconds
            self.settle(self.command, wrench, stamp)

    def on_command(self, message: JointState) -> None:
        """Settle at the newest valid command of this one and those queued behind it.

        The platform goes straight to the newest command: older ones still queued are checked and
        counted as superseded, not simulated.
        """
        newest: tuple[JointState, np.ndarray] | None = None
        for item in [message, *self.take_waiting(self.command_subscription)]:
            arrays = parse_joint_state(item, ("position",))
            if isinstance(arrays, Rejected):
                self.reject("leg_lengths", arrays)
                continue
            self.commands += 1
            if newest is not None:
                self.superseded += 1
            newest = (item, arrays["position"])
        if newest is None:
            return
        command_message, self.command = newest
        self.settle(self.command, self.true_wrench(), command_message.header.stamp)

    def settle(self, command: np.ndarray, wrench: np.ndarray, stamp: Time) -> None:
        """Find the reached pose under ``wrench`` and publish the leg-length feedback."""
        last = self.reached
        state = reach(self.config.platform, command, wrench, initial=None if last is None else last.poses[0])
        self.reached_wrench = wrench
        if not state.converged[0]:
            self.reject("leg_lengths", Rejected("unreachable", f"command not reachable: {state.reasons[0]}"))
            return
        self.reached = state
        measured = feedback_lengths(state, self.config.noise_std, self.rng)[0]
        self.feedbacks += self.publish_checked(
            (self.feedback_publisher, joint_state_message(stamp, measured, state.forces[0]))
        )

    def node_status(self) -> tuple[Level, str, dict[str, Any]]:
        wrench = self.true_wrench()
        values: dict[str, Any] = {
            "profile": self.config.profile.kind,
            "profile time (s)": self.profile_time(),
            "disturbance [Fx Fy Fz Mx My Mz]": " ".join(f"{v:.6g}" for v in wrench),
            "commands received": self.commands,
            "commands superseded (a newer one was queued)": self.superseded,
            "feedback published": self.feedbacks,
            "noise std (m)": self.config.noise_std,
        }
        if self.reached is not None:
            values["reached pose [x y z roll pitch yaw]"] = " ".join(f"{v:.9g}" for v in self.reached.poses[0])
            values["max compression (nm)"] = float(np.max(self.reached.compression)) * 1e9
        return Level.OK, f"profile {self.config.profile.kind}", values


def main(args: list[str] | None = None) -> int:
    """Run the node until shut down; exit code 0, or 2 if the parameters are invalid."""
    return run(LoadSimulator, args)


if __name__ == "__main__":
    raise SystemExit(main())
