"""``saturation_monitor``: per-leg OK / WARN / ERROR / STALE of drive voltage, force and stroke.

Subscribes ``pzt_voltage`` (std_msgs/Float64MultiArray, V per leg) and ``leg_lengths``
(sensor_msgs/JointState: ``position`` = commanded length in m, ``effort`` = axial force in N).
Every ``diagnostics_period`` it publishes on ``/diagnostics`` one status per leg (values with
headroom), a summary over the legs, and its own status (rejected messages). Levels are judged by
:func:`fsp_ros.core.monitor.assess`: WARN at ``warn_fraction`` of a range, ERROR beyond a limit,
STALE when an input has not arrived within ``stale_timeout`` (or the node clock jumped back since).
The platform model (its limits)
follows ``platform_description`` (``platform_source``, see :mod:`fsp_ros.nodes.description`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.clock import Clock, ClockType
from rclpy.qos import QoSProfile
from rclpy.subscription import Subscription
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from fsp_ros.core.monitor import Input, Level, MonitorReport, MonitorSettings, assess
from fsp_ros.core.platform import Platform
from fsp_ros.nodes import status_keys
from fsp_ros.nodes.description import PLATFORM_SOURCE_SPECS, DescriptionFollower
from fsp_ros.nodes.messages import Rejected, parse_joint_state, parse_leg_array
from fsp_ros.nodes.node import HARDWARE_ID, FspNode, Reception, key_values
from fsp_ros.nodes.parameters import ParameterSpec, platform_specs
from fsp_ros.nodes.runner import run

SPECS = (
    *platform_specs(),
    *PLATFORM_SOURCE_SPECS,
    ParameterSpec(
        "warn_fraction", 0.9,
        "WARN when a voltage or force reaches this fraction of its range, or a leg this close to "
        "a stroke end (0.5 < f < 1)",
        bounds=(0.5, 1.0),
    ),
    ParameterSpec(
        "stale_timeout", 1.0, "an input older than this makes the legs STALE (s)", bounds=(1e-3, 3600.0),
    ),
    ParameterSpec(
        "sample_rate", 50.0,
        "rate at which the newest pzt_voltage and leg_lengths are taken (Hz): the levels judge the latest "
        "values, so the 1 kHz commands of a moving controller cost no callback each; an input's age is "
        "known to within one period; 0: a callback for every message",
        read_only=True, bounds=(0.0, 1000.0),
    ),
    ParameterSpec(
        "diagnostics_period", 0.5, "period of the monitor's statuses on /diagnostics (s)",
        read_only=True, bounds=(0.01, 60.0),
    ),
)


@dataclass(frozen=True)
class MonitorConfig:
    """Validated settings of the node."""

    platform: Platform
    settings: MonitorSettings


class SaturationMonitor(FspNode[MonitorConfig]):
    """Judges the latest voltages, forces and commanded lengths against the platform's limits."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("saturation_monitor", SPECS, **kwargs)
        self.voltages: np.ndarray | None = None
        self.voltages_received: Reception | None = None
        self.legs: dict[str, np.ndarray] | None = None
        self.legs_received: Reception | None = None
        rate = float(self.get_parameter("sample_rate").value)
        inputs = ((Float64MultiArray, "pzt_voltage", self.on_voltage), (JointState, "leg_lengths", self.on_leg_lengths))
        self.sampled_inputs: list[tuple[Subscription, Callable[[Any], None]]] = []
        if rate > 0.0:  # each input's newest message waits in a queue of one, taken at sample_rate
            newest = QoSProfile(depth=1)
            self.sampled_inputs = [(self.create_sampled_subscription(kind, topic, newest), handler)
                                   for kind, topic, handler in inputs]
            self.create_timer(1.0 / rate, self.take_inputs, clock=Clock(clock_type=ClockType.STEADY_TIME))
        else:
            for kind, topic, handler in inputs:
                self.create_subscription(kind, topic, handler, QoSProfile(depth=10))
        self.description = DescriptionFollower(self)

    def take_inputs(self) -> None:
        """Take the newest message of each input (bad ones are counted by their handler)."""
        for subscription, handler in self.sampled_inputs:
            for message in self.take_waiting(subscription):
                handler(message)

    def build_config(self, values: dict[str, Any]) -> MonitorConfig:
        return MonitorConfig(
            platform=Platform.from_parameters(values),
            settings=MonitorSettings(values["warn_fraction"], values["stale_timeout"]),
        )

    def on_voltage(self, message: Float64MultiArray) -> None:
        voltages = parse_leg_array(message, "pzt_voltage")
        if isinstance(voltages, Rejected):
            self.reject("pzt_voltage", voltages)
            return
        self.voltages = voltages
        self.voltages_received = self.received_now()

    def on_leg_lengths(self, message: JointState) -> None:
        arrays = parse_joint_state(message, ("position", "effort"))
        if isinstance(arrays, Rejected):
            self.reject("leg_lengths", arrays)
            return
        self.legs = {"length": arrays["position"], "force": arrays["effort"]}
        self.legs_received = self.received_now()

    def assess(self) -> MonitorReport:
        """The levels of the six legs now."""
        inputs = {
            "pzt_voltage": Input(
                {} if self.voltages is None else {"voltage": self.voltages}, self.age(self.voltages_received)
            ),
            "leg_lengths": Input(self.legs or {}, self.age(self.legs_received)),
        }
        return assess(self.config.platform, inputs, self.config.settings)

    def extra_statuses(self) -> list[DiagnosticStatus]:
        report = self.assess()
        prefix = self.get_fully_qualified_name()
        statuses = [
            DiagnosticStatus(
                level=bytes([int(report.level)]), name=f"{prefix}: legs", message=report.message,
                hardware_id=HARDWARE_ID,
            )
        ]
        for leg in report.legs:
            statuses.append(DiagnosticStatus(
                level=bytes([int(leg.level)]), name=f"{prefix}: leg_{leg.leg}", message=leg.message,
                hardware_id=HARDWARE_ID, values=key_values(leg.values),
            ))
        return statuses

    def node_status(self) -> tuple[Level, str, dict[str, Any]]:
        return Level.OK, "monitoring", {
            status_keys.WARN_FRACTION: self.config.settings.warn_fraction,
            status_keys.STALE_TIMEOUT: self.config.settings.stale_timeout,
        }


def main(args: list[str] | None = None) -> int:
    """Run the node until shut down; exit code 0, or 2 if the parameters are invalid."""
    return run(SaturationMonitor, args)


if __name__ == "__main__":
    raise SystemExit(main())
