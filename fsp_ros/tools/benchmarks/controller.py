"""The controller's loop: one tick against a bare rclpy timer; the 1 kHz loop with the five nodes
in each layout, quiet and beside two busy CPU processes; CPU per process at rest and while moving.

In one process (rclpy's events executor, as the nodes run): a bare node whose 1 kHz timer does
nothing (the peer: rclpy's own timer cost and jitter, quiet and loaded) and ik_node holding and
moving (its tick's compute time from its own counters). The same bare node in a process of its own
with ik_node's shipped real-time settings, applied as ik_node's runner applies them: what rclpy's
timer can keep on this machine at that priority and CPU. Then the installed nodes with the shipped
parameters (ik_node's ``realtime.priority`` among them) in each layout of
:data:`~fsp_ros.tools.processes.LAYOUTS`, without and with a background load of two busy processes
that the benchmark starts and stops by PID: a 10 mm + 3 degree move from home. The commands (taken
from a queue past the executor, so the probe pays no callback per command; each tick of a move
publishes one, stamped with its tick's time) give the tick intervals while moving, the ticks missed,
and the move's duration over the duration the core planner gives for it; ik_node's status (at its
shipped period) how the move ended. CPU time of each process over the
move and over a window at rest (holding), in % of one core. Each row also gives the share of each
CPU's time the hypervisor took meanwhile (steal, from /proc/stat): on a virtual machine a thread
misses ticks while its CPU waits for the host, whatever its priority.
"""

from __future__ import annotations

import os
import subprocess
import sys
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
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from fsp_ros.core.controller_settings import ControllerSettings
from fsp_ros.core.motion import MotionLimits, plan
from fsp_ros.core.platform import default_config_path, load_parameters_file, load_platform
from fsp_ros.core.realtime import RealtimeRequest, apply_realtime
from fsp_ros.core.rotations import rpy_to_matrix, rpy_to_quaternion
from fsp_ros.learning.dataset import workspaces_from_parameters
from fsp_ros.learning.model_cache import TrainingSettings, cached_model_path, prepare_model, train
from fsp_ros.nodes import CONTROL_LOOP, status_keys
from fsp_ros.nodes.ik_node import IkNode
from fsp_ros.nodes.messages import pose_message
from fsp_ros.nodes.runner import other_threads, settle_memory
from fsp_ros.tools.processes import LAYOUTS, NodeProcesses, find_install_prefix
from fsp_ros.tools.recorded_moves import move_duration, move_intervals
from fsp_ros.tools.ros_context import probe_context

TITLE = ("Controller: one tick vs a bare rclpy timer; the 1 kHz loop and a 10 mm + 3 deg move in each layout, "
         "quiet and beside two busy processes; CPU at rest and moving")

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


def _spin_measuring_steal(executor: Executor, seconds: float) -> str:
    """:func:`_spin` for ``seconds``; the host's steal meanwhile (:data:`STEAL`)."""
    stolen = stolen_seconds()
    _spin(executor, seconds)
    return steal_percent(stolen, seconds)


def _spin_alone(bare: BareTimer, seconds: float) -> str:
    """Spin ``bare`` alone on an events executor of its context for ``seconds``, then destroy it; the
    host's steal meanwhile (:data:`STEAL`)."""
    executor = EventsExecutor(context=bare.context)
    executor.add_node(bare)
    steal = _spin_measuring_steal(executor, seconds)
    executor.remove_node(bare)
    bare.destroy_node()
    executor.shutdown()
    return steal


def _row(case: str, intervals: np.ndarray, computes: np.ndarray) -> dict[str, object]:
    missed = int(np.sum(np.maximum(np.round(intervals * RATE) - 1, 0)))
    return {
        "case": case,
        "ticks": int(intervals.size + 1),
        "ticks missed": missed,
        "ticks missed %": missed / (intervals.size + 1 + missed) * 100.0,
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
        steal = _spin_measuring_steal(executor, seconds)
        executor.remove_node(bare)
        bare.destroy_node()
        rows.append({**_row("bare rclpy node, 1 kHz timer doing nothing (peer), one process",
                            np.diff(bare.fired), np.array(bare.computes)), STEAL: steal})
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
        rows.append(_row("ik_node moving, one process", ik.tick_intervals.values(), ik.tick_computes.values()))
        ik.tick_intervals.clear()
        ik.tick_computes.clear()
        _spin(executor, seconds)
        rows.append(_row("ik_node holding, one process", ik.tick_intervals.values(), ik.tick_computes.values()))
        executor.remove_node(ik)
        ik.destroy_node()
        executor.shutdown()
    return rows


#: The benchmark's move: 10 mm along x and 3 degrees about z from home.
MOVE_POSITION = np.array([0.010, 0.0, HOME_Z])
MOVE_ANGLE = np.deg2rad(3.0)
#: ik_node's status keys that say how the move ended (arrived, or halted by a fault)
END_STATE = (status_keys.MOTION_STATE, status_keys.HALTS, status_keys.FOLLOWING_ERROR_FAULTS,
             status_keys.FOLLOWING_ERROR, status_keys.FOLLOWING_ERROR_SOURCE)
#: Commands kept waiting for the probe (a move of a few seconds at 1 kHz).
COMMAND_QUEUE = 30000
#: Background loads: label -> busy processes.
LOADS = {"quiet": 0, "2 busy CPU processes": 2}
#: ik_node's real-time settings tried beside the shipped ones: case suffix -> its ROS arguments.
VARIANTS = {"": [], ", ik_node realtime.priority 0": ["-p", "realtime.priority:=0"],
            ", ik_node on any CPU": ["-p", "realtime.cpu:=-1"],
            ", ik_node realtime.cpu_latency 0": ["-p", "realtime.cpu_latency:=0"]}
#: The background load each variant runs beside: the CPUs sleep only where they are idle.
VARIANT_LOADS = {", ik_node realtime.priority 0": "2 busy CPU processes", ", ik_node on any CPU": "2 busy CPU processes",
                 ", ik_node realtime.cpu_latency 0": "quiet"}
#: The column of the share of each CPU's time the hypervisor took (a virtual machine's CPUs may wait
#: for the host: a thread then misses ticks whatever its priority).
STEAL = "host steal % per CPU"
#: Layout -> how its rows name it.
LAYOUT_NAMES = {"processes": "4 processes + the visualizer's", "suite": "1 control_suite process",
                "split": "split: ik_node + control_suite"}


class Probe:
    """Sends targets; keeps ik_node's statuses and (with ``commands``) the commands, in a queue no
    callback serves."""

    def __init__(self, context: Context, commands: bool = True) -> None:
        self.node = Node("controller_probe", context=context)
        self.executor = EventsExecutor(context=context)
        self.executor.add_node(self.node)
        self.targets = self.node.create_publisher(PoseStamped, "target_pose", 10)
        self.reader: Node | None = None
        if commands:
            self.reader = Node("_controller_probe_commands", context=context, start_parameter_services=False)
            queue = QoSProfile(depth=COMMAND_QUEUE, reliability=ReliabilityPolicy.BEST_EFFORT)
            self.commands = self.reader.create_subscription(JointState, "leg_lengths", lambda _: None, queue)
        self.ik_status: dict[str, str] = {}
        self.last_moving: dict[str, str] = {}  # ik_node's last status while it moved
        self.moving_statuses: list[dict[str, str]] = []  # each of ik_node's statuses while it moved
        self.statuses: set[str] = set()
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self.on_diagnostics, 100)

    def on_diagnostics(self, array: DiagnosticArray) -> None:
        for status in array.status:
            self.statuses.add(status.name)
            if status.name == "/ik_node":
                self.ik_status = {item.key: item.value for item in status.values}
                if self.ik_status.get(status_keys.MOTION_STATE) == "moving":
                    self.last_moving = self.ik_status
                    self.moving_statuses.append(self.ik_status)

    def send(self, position: np.ndarray, quaternion: np.ndarray) -> None:
        self.targets.publish(pose_message(self.node.get_clock().now().to_msg(), "fsp_base", position, quaternion))

    def take_commands(self) -> list[JointState]:
        """Every command waiting, oldest first."""
        taken: list[JointState] = []
        handle = self.commands.handle
        while True:
            with handle:
                message_and_info = handle.take_message(JointState, False)
            if message_and_info is None:
                return taken
            taken.append(message_and_info[0])

    def spin_until(self, condition: Any, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.01)
        return True

    def fresh_status(self, timeout: float) -> dict[str, str]:
        """ik_node's next status."""
        self.ik_status = {}
        assert self.spin_until(lambda: bool(self.ik_status), timeout), "no status of ik_node"
        return self.ik_status

    def close(self) -> None:
        self.executor.shutdown()
        if self.reader is not None:
            self.reader.destroy_node()
        self.node.destroy_node()


def _cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process (s), from /proc."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def stolen_seconds() -> list[float]:
    """Time the hypervisor has taken from each CPU since boot (s: the steal column of /proc/stat)."""
    rows = [line.split() for line in Path("/proc/stat").read_text().splitlines() if line[:3] == "cpu" and line[3].isdigit()]
    return [int(fields[8]) / os.sysconf("SC_CLK_TCK") for fields in rows]


def steal_percent(before: list[float], seconds: float) -> str:
    """The share of each CPU's time the hypervisor took since ``before`` (:func:`stolen_seconds`), ``seconds`` ago."""
    return ", ".join(f"CPU {cpu} {(now - then) / seconds * 100.0:.1f}"
                     for cpu, (now, then) in enumerate(zip(stolen_seconds(), before, strict=True)))


def _cpu_percent(pids: dict[str, int], before: dict[str, float], seconds: float) -> dict[str, float]:
    return {name: (_cpu_seconds(pid) - before[name]) / seconds * 100.0 for name, pid in pids.items()}


def shipped_motion() -> tuple[MotionLimits, list[float]]:
    """ik_node's motion limits and pivot (m) in the shipped parameters file."""
    path = default_config_path()
    values = {**load_parameters_file(path), **load_parameters_file(path, "/**/ik_node")}
    limits = MotionLimits(**{name: float(values[f"motion.{name}"]) for name in (
        "max_linear_velocity", "max_linear_acceleration", "max_angular_velocity", "max_angular_acceleration")})
    return limits, list(values["motion.pivot"])


def planned_duration() -> float:
    """The move's duration as the core planner plans it with the shipped platform and motion limits (s)."""
    platform = load_platform(default_config_path())
    limits, pivot = shipped_motion()
    rotation = rpy_to_matrix(np.array([0.0, 0.0, MOVE_ANGLE]))
    trajectory = plan(platform, limits, pivot, platform.home_position, np.eye(3), MOVE_POSITION, rotation)
    return float(trajectory.duration)


def busy_processes(count: int) -> list[subprocess.Popen[bytes]]:
    """``count`` processes that keep one CPU each busy (stopped by :func:`stop_processes`)."""
    return [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(count)]


def stop_processes(processes: list[subprocess.Popen[bytes]]) -> None:
    """Stop the busy processes by PID."""
    for process in processes:
        process.kill()
    for process in processes:
        process.wait(timeout=10.0)


def layout_row(prefix: Path, layout: str, load: str, rest_seconds: float, model: Path, log_directory: Path,
               variant: str = "") -> dict[str, object]:
    """The nodes in ``layout`` (ik_node's ``realtime.*`` as in :data:`VARIANTS` ``variant``): a move from
    home, its ticks and duration, then the CPU at rest."""
    planned = planned_duration()
    load_average = os.getloadavg()[0]  # what else ran on this machine, before the benchmark's own load
    arguments = ["-p", "method:=hybrid", "-p", f"model_path:={model}"]
    ik_arguments = VARIANTS[variant]
    logs = log_directory / f"{layout}_{LOADS[load]}_{list(VARIANTS).index(variant)}"
    with domain_id() as domain, NodeProcesses(prefix, domain, logs) as nodes:
        pids = nodes.start_control_loop(layout, arguments, {"ik_node": ik_arguments}, visualizer=True)
        with probe_context(domain) as context:
            probe = Probe(context)
            names = {f"/{name}" for name in (*CONTROL_LOOP, "platform_visualizer")}
            assert probe.spin_until(lambda: names <= probe.statuses, 180.0), f"the nodes did not start: {nodes.log_tails()}"
            assert probe.spin_until(lambda: probe.targets.get_subscription_count() > 0, 30.0)
            home = np.array([0.0, 0.0, HOME_Z])
            probe.send(home, np.array([0.0, 0.0, 0.0, 1.0]))
            holding = probe.spin_until(lambda: probe.ik_status.get(status_keys.MOTION_STATE) == "holding", 30.0)
            assert holding, probe.ik_status
            background = busy_processes(LOADS[load])
            try:
                time.sleep(1.0)  # the load's processes running
                before = probe.fresh_status(10.0)
                probe.take_commands()  # only the move's (and the hold's after it) stay
                cpu_before = {name: _cpu_seconds(pid) for name, pid in pids.items()}
                stolen = stolen_seconds()
                began = time.monotonic()
                probe.last_moving = {}  # the home target above may have left one: only this move's count
                probe.send(MOVE_POSITION, rpy_to_quaternion(np.array([0.0, 0.0, MOVE_ANGLE])))
                assert probe.spin_until(lambda: bool(probe.last_moving), 30.0), probe.ik_status
                probe.spin_until(lambda: probe.ik_status.get(status_keys.MOTION_STATE) != "moving", planned * 20.0)
                moving_seconds = time.monotonic() - began
                steal = steal_percent(stolen, moving_seconds)
                after_move = dict(probe.ik_status)
                cpu_moving = _cpu_percent(pids, cpu_before, moving_seconds)
                time.sleep(0.5)
                commands = probe.take_commands()
                cpu_before = {name: _cpu_seconds(pid) for name, pid in pids.items()}
                time.sleep(rest_seconds)
                cpu_rest = _cpu_percent(pids, cpu_before, rest_seconds)
            finally:
                stop_processes(background)
            probe.close()
    intervals = move_intervals(commands)
    missed = float(np.sum(np.maximum(np.rint(intervals * RATE) - 1.0, 0.0)))
    duration = move_duration(commands)
    per_process = ", ".join(f"{name} {cpu_rest[name]:.0f} | {cpu_moving[name]:.0f}" for name in pids)
    return {
        "case": f"{LAYOUT_NAMES[layout]}, {load}{variant}",
        "ticks missed % (moving)": missed / max(intervals.size + missed, 1.0) * 100.0,
        "interval p50 (ms)": float(np.percentile(intervals, 50)) * 1e3,
        "interval p99 (ms)": float(np.percentile(intervals, 99)) * 1e3,
        "move / planned": duration / planned,
        "move (s)": duration,
        "planned (s)": planned,
        "CPU % at rest": sum(cpu_rest.values()),
        "CPU % moving": sum(cpu_moving.values()),
        "CPU % per process, rest | moving": per_process,
        "ik_node scheduling": before.get(status_keys.REALTIME_SCHEDULING, "not reported"),
        "ik_node after the move": ", ".join(f"{key} {after_move.get(key, '?')}" for key in END_STATE),
        "load average (1 min)": load_average,
        STEAL: steal,
    }


def fk_model(quick: bool, directory: Path) -> Path:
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


def loaded_bare_row(seconds: float, load: str) -> dict[str, object]:
    """The bare timer node beside the background load ``load``."""
    background = busy_processes(LOADS[load])
    try:
        with domain_id() as domain, probe_context(domain) as context:
            bare = BareTimer(context=context)
            steal = _spin_alone(bare, seconds)
    finally:
        stop_processes(background)
    return {**_row(f"bare rclpy node, 1 kHz timer doing nothing (peer), one process, {load}",
                   np.diff(bare.fired), np.array(bare.computes)), STEAL: steal}


def shipped_realtime() -> RealtimeRequest:
    """ik_node's ``realtime.*`` in the shipped parameters file."""
    parameters = load_parameters_file(default_config_path(), "/**/ik_node")
    return RealtimeRequest(int(parameters["realtime.priority"]), int(parameters["realtime.cpu"]),
                           int(parameters["realtime.cpu_latency"]))


def record_realtime_bare_timer(seconds: float, path: str) -> None:
    """In a process of its own: the bare timer node scheduled as ik_node's runner schedules it (its
    shipped ``realtime.*`` on the spinning thread, one priority less on the others, collections
    frozen), its firing times and compute times (s), what scheduling it got and the host's steal while it
    ran saved to ``path`` (.npz)."""
    with domain_id() as domain, probe_context(domain) as context:
        bare = BareTimer(context=context)
        outcome = apply_realtime(shipped_realtime(), helpers=other_threads())
        settle_memory()
        steal = _spin_alone(bare, seconds)
    np.savez(path, fired=np.array(bare.fired), computes=np.array(bare.computes), scheduling=outcome.summary(),
             steal=steal)


def realtime_bare_row(seconds: float, load: str) -> dict[str, object]:
    """The bare timer node with ik_node's real-time scheduling, in a process of its own, beside
    ``load``: what rclpy's timer gives on this machine with the same priority and CPU."""
    background = busy_processes(LOADS[load])
    try:
        with tempfile.TemporaryDirectory(prefix="fsp_bench_peer_") as directory:
            path = str(Path(directory) / "timer.npz")
            code = ("import sys; from fsp_ros.tools.benchmarks.controller import record_realtime_bare_timer; "
                    "record_realtime_bare_timer(float(sys.argv[1]), sys.argv[2])")
            subprocess.run([sys.executable, "-c", code, str(seconds), path], check=True, timeout=seconds + 120.0)
            with np.load(path, allow_pickle=False) as recorded:
                fired, computes = recorded["fired"], recorded["computes"]
                scheduling, steal = str(recorded["scheduling"]), str(recorded["steal"])
    finally:
        stop_processes(background)
    row = _row(f"bare rclpy node, 1 kHz timer doing nothing (peer), own process with ik_node's real-time settings, "
               f"{load}", np.diff(fired), computes)
    return {**row, "scheduling": scheduling, STEAL: steal}


def run(quick: bool) -> list[dict[str, object]]:
    seconds = 1.5 if quick else 4.0
    loaded = next(name for name, count in LOADS.items() if count)
    cases = [(layout, load) for load in LOADS for layout in LAYOUTS if not quick or load == "quiet" or layout == "split"]
    with tempfile.TemporaryDirectory(prefix="fsp_bench_") as scratch:
        directory = Path(scratch)
        model = fk_model(quick, directory)
        rows = in_process_rows(seconds)
        rows.append(loaded_bare_row(seconds, loaded))
        rows += [realtime_bare_row(seconds, load) for load in LOADS]
        for layout, load in cases:
            rows.append(layout_row(find_install_prefix(), layout, load, 2.0 if quick else 10.0, model,
                                   directory / "logs"))
        if not quick:  # what the priority, the pinning and the CPU latency each change
            for variant, load in VARIANT_LOADS.items():
                rows.append(layout_row(find_install_prefix(), "split", load, 10.0, model, directory / "logs", variant))
    return rows
