"""A streamed circle (:mod:`fsp_ros.tools.streamed_circle`: 0.5 mm, 0.5 Hz, a target every 10 ms on
``target_pose``): how far the setpoint runs behind it, against the bound the motion limits set.

Side by side in one run: the core controller alone (no ROS; each target planned at once from the
setpoint's state with ik_node's shortest planning lead), the peer; then ik_node in the shipped layout
(its own process, the other nodes in one control_suite process, the shipped parameters), quiet and
beside two busy CPU processes the benchmark starts and stops by PID. For ik_node, ``setpoint_pose``
(at its ``pose_rate`` while moving, each stamped with its command's tick) is compared with the circle
at its stamps. Every row gives the bound ``v (T + lead) + v² / 2a`` at the shortest lead, the mean
lag and its ratio to the bound, the delay that fits the setpoints best to the circle and how close
they come once delayed, the planning times (ik_node's from its status) and the targets coalesced;
for ik_node also the ticks it missed meanwhile (its status's share of the last second's) and the
host's steal.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
from domain_coordinator import domain_id
from geometry_msgs.msg import PoseStamped

from fsp_ros.core.controller import Controller
from fsp_ros.core.controller_settings import ControllerSettings
from fsp_ros.core.motion import MotionLimits
from fsp_ros.core.platform import default_config_path, load_platform
from fsp_ros.nodes import CONTROL_LOOP, status_keys
from fsp_ros.nodes.messages import stamp_seconds
from fsp_ros.nodes.planner import MIN_PLANNING_LEAD
from fsp_ros.tools import streamed_circle
from fsp_ros.tools.benchmarks.controller import (
    HOME_Z,
    LOADS,
    STEAL,
    Probe,
    busy_processes,
    fk_model,
    shipped_motion,
    steal_percent,
    stolen_seconds,
    stop_processes,
)
from fsp_ros.tools.processes import SHIPPED_LAYOUT, NodeProcesses, find_install_prefix
from fsp_ros.tools.ros_context import probe_context

TITLE = ("Streamed circle (0.5 mm, 0.5 Hz, targets at 100 Hz): the setpoint's lag, the core controller "
         "against ik_node in the shipped layout, beside the motion limits' bound")

HOME = np.array([0.0, 0.0, HOME_Z])
IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])  # xyzw
#: ik_node's parameters in each ik_node row besides the shipped ones: what planning_share changes
VARIANTS = {"": [], ", ik_node planning_share 0.8": ["-p", "planning_share:=0.8"]}


def _row(case: str, limits: MotionLimits, lag: streamed_circle.Lag, planning: np.ndarray) -> dict[str, object]:
    bound = streamed_circle.follower_bound(limits, MIN_PLANNING_LEAD)
    return {
        "case": case,
        "mean lag (um)": lag.mean * 1e6,
        "lag / bound": lag.mean / bound,
        "bound (um)": bound * 1e6,
        "best delay (ms)": lag.delay * 1e3,
        "within once delayed (um)": lag.residual * 1e6,
        "planning p50 | max (ms)": f"{np.median(planning) * 1e3:.2f} | {np.max(planning) * 1e3:.2f}",
    }


def core_row(seconds: float) -> dict[str, object]:
    """The core controller (shipped settings and platform) following the circle alone."""
    limits, _ = shipped_motion()
    controller = Controller(load_platform(default_config_path()), ControllerSettings(limits=limits))
    start = controller.setpoint(0.0)[0]
    times, positions, planning = streamed_circle.follow_in_core(controller, seconds, MIN_PLANNING_LEAD)
    lag = streamed_circle.lag(start, times, positions)
    return {**_row("core controller alone (peer), no ROS", limits, lag, planning), "targets coalesced": 0}


def ik_node_row(prefix: Path, load: str, seconds: float, model: Path, logs: Path, variant: str = "") -> dict[str, object]:
    """ik_node in the shipped layout (its parameters changed as :data:`VARIANTS` ``variant`` says)
    following the circle beside ``load``."""
    limits, _ = shipped_motion()
    setpoints: list[tuple[float, np.ndarray]] = []

    def on_setpoint(message: PoseStamped) -> None:
        p = message.pose.position
        setpoints.append((stamp_seconds(message.header.stamp), np.array([p.x, p.y, p.z])))

    directory = logs / f"stream_{LOADS[load]}_{list(VARIANTS).index(variant)}"
    with domain_id() as domain, NodeProcesses(prefix, domain, directory) as nodes:
        nodes.start_control_loop(SHIPPED_LAYOUT, ["-p", "method:=hybrid", "-p", f"model_path:={model}"],
                                 {"ik_node": VARIANTS[variant]})
        with probe_context(domain) as context:
            probe = Probe(context, commands=False)  # a 1 kHz reader would cost ik_node's tick
            probe.node.create_subscription(PoseStamped, "setpoint_pose", on_setpoint, 10000)

            def seconds_now() -> float:
                return float(probe.node.get_clock().now().nanoseconds) * 1e-9

            expected = {f"/{name}" for name in CONTROL_LOOP}
            assert probe.spin_until(lambda: expected <= probe.statuses and probe.targets.get_subscription_count() > 0,
                                    180.0), f"the nodes did not start: {nodes.log_tails()}"
            probe.send(HOME, IDENTITY)
            assert probe.spin_until(lambda: probe.ik_status.get(status_keys.MOTION_STATE) == "holding", 30.0), (
                probe.ik_status)
            background = busy_processes(LOADS[load])
            try:
                time.sleep(1.0)  # the load's processes running
                coalesced_before = int(probe.fresh_status(10.0)[status_keys.TARGETS_COALESCED])
                probe.moving_statuses.clear()
                stolen = stolen_seconds()
                began = seconds_now()

                def send() -> None:
                    probe.send(streamed_circle.circle(HOME, np.array(seconds_now() - began)), IDENTITY)

                timer = probe.node.create_timer(1.0 / streamed_circle.STREAM_RATE, send)
                probe.spin_until(lambda: seconds_now() > began + seconds, seconds + 30.0)
                probe.node.destroy_timer(timer)
                steal = steal_percent(stolen, seconds)
                probe.spin_until(lambda: bool(setpoints) and setpoints[-1][0] > began + seconds, 10.0)
                after = probe.fresh_status(10.0)
            finally:
                stop_processes(background)
            probe.close()
    # ik_node's last planning time in each status while moving and after (s), its ticks missed over the
    # last second in each status while moving (%)
    planning = [float(status[status_keys.LAST_PLANNING_TIME]) for status in (*probe.moving_statuses, after)]
    missed = [float(status[status_keys.TICKS_MISSED_PERCENT]) for status in probe.moving_statuses]
    times = np.array([stamp for stamp, _ in setpoints]) - began
    positions = np.array([position for _, position in setpoints])
    keep = (times >= 0.0) & (times <= seconds)
    lag = streamed_circle.lag(HOME, times[keep], positions[keep])
    row = _row(f"ik_node, shipped layout and parameters{variant}, {load}", limits, lag, np.array(planning))
    return {**row, "targets coalesced": int(after[status_keys.TARGETS_COALESCED]) - coalesced_before,
            "ticks missed % p50 | max (status)": (f"{np.median(missed):.2f} | {np.max(missed):.2f}" if missed
                                                  else "no status while moving"), STEAL: steal}


def run(quick: bool) -> list[dict[str, object]]:
    seconds = 2.5 if quick else 6.0
    rows = [core_row(seconds)]
    with tempfile.TemporaryDirectory(prefix="fsp_bench_stream_") as scratch:
        directory = Path(scratch)
        model = fk_model(quick, directory)
        for load in LOADS if not quick else ("quiet",):
            for variant in VARIANTS if not quick else ("",):
                rows.append(ik_node_row(find_install_prefix(), load, seconds, model, directory / "logs", variant))
    return rows
