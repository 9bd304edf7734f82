"""The controller's loop: one tick against a bare rclpy timer; 1 kHz with the four nodes as four
processes and as one control_suite process; CPU at rest.

In one process (rclpy's events executor, as the nodes run): a bare node whose 1 kHz timer does
nothing (the peer: rclpy's own timer cost and jitter) and ik_node holding and moving (its tick's
compute time from its own counters). Then the four installed nodes with the shipped parameters,
in each layout of :data:`~fsp_ros.tools.processes.LAYOUTS`, one after the other: a target starts a
move; ik_node's status, read while it moves, gives the ticks missed, the tick interval p50 / p99,
the tick's compute time and feedback -> next command; the probe gives target -> first command. At
rest (holding, nominal load) each process's CPU time over a window, in % of one core.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from domain_coordinator import domain_id
from geometry_msgs.msg import PoseStamped
from rclpy.context import Context
from rclpy.executors import Executor
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState

from fsp_ros.core.controller_settings import ControllerSettings
from fsp_ros.core.platform import default_config_path, load_parameters_file, load_platform
from fsp_ros.core.rotations import rpy_to_quaternion
from fsp_ros.learning.dataset import workspaces_from_parameters
from fsp_ros.learning.model_cache import TrainingSettings, cached_model_path, prepare_model, train
from fsp_ros.nodes import CONTROL_LOOP, status_keys
from fsp_ros.nodes.ik_node import IkNode
from fsp_ros.nodes.messages import pose_message
from fsp_ros.tools.processes import LAYOUTS, NodeProcesses, find_install_prefix
from fsp_ros.tools.ros_context import probe_context

TITLE = "Controller: one tick vs a bare rclpy timer, the 1 kHz loop as four processes vs one suite process, CPU at rest"

RATE = ControllerSettings().control_rate  # Hz, the shipped control_rate
HOME_Z = 0.270  # m


def _target(distance: float) -> tuple[np.ndarray, np.ndarray]:
    """A target ``distance`` m along x from home, turned 1 degree about z (position, quaternion)."""
    return np.array([distance, 0.0, HOME_Z]), rpy_to_quaternion(np.array([0.0, 0.0, np.deg2rad(1.0)]))


class BareTimer(Node):
    """A node whose timer at :data:`RATE` only records when it fired (s, perf_counter)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("bare_timer", **kwargs)
        self.fired: list[float] = []
        self.computes: list[float] = []
        self.create_timer(1.0 / RATE, self.on_tick)

    def on_tick(self) -> None:
        began = time.perf_counter()
        self.fired.append(began)
        self.computes.append(time.perf_counter() - began)


def _spin(executor: Executor, seconds: float) -> None:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.01)


def _row(case: str, intervals: np.ndarray, computes: np.ndarray) -> dict[str, object]:
    missed = int(np.sum(np.maximum(np.round(intervals * RATE) - 1, 0)))
    return {
        "case": case,
        "ticks": int(intervals.size + 1),
        "ticks missed": missed,
        "interval p50 (ms)": float(np.percentile(intervals, 50)) * 1e3,
        "interval p99 (ms)": float(np.percentile(intervals, 99)) * 1e3,
        status_keys.TICK_COMPUTE_P50: float(np.percentile(computes, 50)) * 1e6,
        status_keys.TICK_COMPUTE_P99: float(np.percentile(computes, 99)) * 1e6,
    }


def in_process_rows(seconds: float) -> list[dict[str, object]]:
    """The bare timer node, then ik_node moving and holding, each alone in one process."""
    rows = []
    with domain_id() as domain, probe_context(domain) as context:
        executor = EventsExecutor(context=context)
        bare = BareTimer(context=context)
        executor.add_node(bare)
        _spin(executor, seconds)
        executor.remove_node(bare)
        bare.destroy_node()
        rows.append(_row("bare rclpy node, 1 kHz timer doing nothing (peer), one process",
                         np.diff(bare.fired), np.array(bare.computes)))
        ik = IkNode(context=context)
        executor.add_node(ik)
        publisher = ik.create_publisher(PoseStamped, "target_pose", 10)
        position, quaternion = _target(0.005 * seconds)  # a move that lasts about ``seconds``
        _spin(executor, 0.2)
        publisher.publish(pose_message(ik.get_clock().now().to_msg(), "fsp_base", position, quaternion))
        deadline = time.monotonic() + 60.0
        while ik.controller.state.value != "moving" and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
        ik.tick_intervals.clear()
        ik.tick_computes.clear()
        while ik.controller.state.value == "moving" and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
        rows.append(_row("ik_node moving, one process", np.array(ik.tick_intervals), np.array(ik.tick_computes)))
        ik.tick_intervals.clear()
        ik.tick_computes.clear()
        _spin(executor, seconds)
        rows.append(_row("ik_node holding, one process", np.array(ik.tick_intervals), np.array(ik.tick_computes)))
        executor.remove_node(ik)
        ik.destroy_node()
        executor.shutdown()
    return rows


class Probe:
    """Sends targets; records commands and ik_node's latest status values while it moves."""

    def __init__(self, context: Context) -> None:
        self.node = Node("controller_probe", context=context)
        self.executor = EventsExecutor(context=context)
        self.executor.add_node(self.node)
        self.targets = self.node.create_publisher(PoseStamped, "target_pose", 10)
        self.first_command: float | None = None
        self.moving_status: dict[str, str] = {}
        self.statuses: set[str] = set()
        self.node.create_subscription(JointState, "leg_lengths", self.on_command, 1000)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self.on_diagnostics, 100)

    def on_command(self, _: JointState) -> None:
        if self.first_command is None:
            self.first_command = time.perf_counter()

    def on_diagnostics(self, array: DiagnosticArray) -> None:
        for status in array.status:
            self.statuses.add(status.name)
            values = {item.key: item.value for item in status.values}
            if status.name == "/ik_node" and values.get(status_keys.MOTION_STATE) == "moving":
                self.moving_status = values

    def spin_until(self, condition: Any, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.01)
        return True

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


def _cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process (s), from /proc."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def process_rows(prefix: Path, layout: str, move_seconds: float, rest_seconds: float, model: Path,
                 log_directory: Path) -> list[dict[str, object]]:
    """The four nodes in ``layout``: the loop while moving, then the CPU at rest."""
    with domain_id() as domain, NodeProcesses(prefix, domain, log_directory / layout) as nodes:
        nodes.start_control_loop(layout, ["-p", "method:=hybrid", "-p", f"model_path:={model}"])
        with probe_context(domain) as context:
            probe = Probe(context)
            names = {f"/{name}" for name in CONTROL_LOOP}
            assert probe.spin_until(lambda: names <= probe.statuses, 120.0), "the nodes did not start"
            assert probe.spin_until(lambda: probe.targets.get_subscription_count() > 0, 30.0)
            position, quaternion = _target(0.005 * move_seconds)
            sent = time.perf_counter()
            probe.targets.publish(pose_message(probe.node.get_clock().now().to_msg(), "fsp_base", position, quaternion))
            probe.spin_until(lambda: probe.first_command is not None, 30.0)
            probe.spin_until(lambda: False, move_seconds * 3.0)  # the move, however slowed by missed ticks
            moving = dict(probe.moving_status)
            first = probe.first_command
            probe.close()
        pids = {name: node.pid for name, node in nodes.nodes.items()}
        time.sleep(1.0)  # holding now
        before = {name: _cpu_seconds(pid) for name, pid in pids.items()}
        time.sleep(rest_seconds)
        cpu = {name: (_cpu_seconds(pid) - before[name]) / rest_seconds * 100.0 for name, pid in pids.items()}
    what = "4 processes" if layout == "processes" else "1 control_suite process"
    row: dict[str, object] = {"case": f"{what}, moving at 1 kHz (ik_node's status while it moves)"}
    for key in (status_keys.TICKS, status_keys.TICKS_MISSED_TOTAL, status_keys.TICK_INTERVAL_P50,
                status_keys.TICK_INTERVAL_P99, status_keys.TICK_COMPUTE_P50, status_keys.TICK_COMPUTE_P99,
                status_keys.FEEDBACK_TO_COMMAND_P50, status_keys.FEEDBACK_TO_COMMAND_P99):
        row[key] = float(moving[key]) if key in moving else float("nan")
    row["target -> first command (ms)"] = float("nan") if first is None else (first - sent) * 1e3
    rest: dict[str, object] = {"case": f"{what} at rest (holding, nominal load), CPU over {rest_seconds:g} s"}
    if layout == "processes":
        rest.update({f"{name} (% of a core)": value for name, value in cpu.items()})
    rest["suite (% of a core)"] = sum(cpu.values())
    return [row, rest]


def _model(quick: bool, directory: Path) -> Path:
    """fk_node's hybrid network: the cached one of the shipped settings, or a small one in quick mode."""
    platform = load_platform(default_config_path())
    workspace = workspaces_from_parameters(load_parameters_file(default_config_path()))["nominal"]
    settings = TrainingSettings(samples=300, hidden=12, epochs=40) if quick else TrainingSettings()
    if quick:
        path = directory / "fk_quick.npz"
        train(platform, workspace, settings)[0].save(path)
        return path
    prepare_model(platform, workspace, settings)
    return cached_model_path(platform, workspace, settings)


def run(quick: bool) -> list[dict[str, object]]:
    seconds = 1.5 if quick else 4.0
    with tempfile.TemporaryDirectory(prefix="fsp_bench_") as scratch:
        directory = Path(scratch)
        model = _model(quick, directory)
        rows = in_process_rows(seconds)
        for layout in LAYOUTS:
            rows += process_rows(find_install_prefix(), layout, seconds, 3.0 if quick else 10.0, model, directory / "logs")
    return rows
