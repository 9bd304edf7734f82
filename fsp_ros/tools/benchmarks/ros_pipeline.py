"""ROS pipeline: ik_node as a controller in one process and as a process, the 1 kHz target stream, the plant's streams.

ik_node answers a target with a move that starts after planning and checking it (a planning
lead), then commands every tick; the commands carry the tick's stamp, not the target's. Its
latency is therefore target -> first command of its move: the arrival of the first ``leg_lengths``
that differs from the held command, after a target sent while ik_node holds (ping-pong, targets
1 um either side of home, so that each move ends quickly). The peer in the same run is an echo node
that answers a target at once with a JointState carrying its stamp and does no kinematics (the
cost of rclpy and DDS alone), in the probe's process and as a process of its own. For the 1 kHz
stream and the rate sweep, ik_node's own counters (its /diagnostics status) tell how many targets
it received: a target lost on the way counts as a drop; the sweep raises the rate until one is
lost (the sender thread's lag tells when Python cannot send faster). The loop's timing with all four
processes is :mod:`fsp_ros.tools.benchmarks.controller`'s.
load_simulator's 1 kHz row compares the load_wrench rate the probe sees with the rate asked for; its
realistic-plant row sends 1 kHz commands with their voltages and counts what the node took in.
The processes are the installed executables (``make build``) with the shipped parameters file.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from domain_coordinator import domain_id
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from fsp_ros.core.kinematics import solve_inverse
from fsp_ros.core.platform import default_config_path, load_platform
from fsp_ros.core.rotations import rpy_to_matrix
from fsp_ros.nodes import status_keys
from fsp_ros.nodes.ik_node import IkNode
from fsp_ros.nodes.messages import joint_state_message, leg_array_message, pose_message, stamp_seconds
from fsp_ros.nodes.runner import run as run_node
from fsp_ros.tools.processes import NodeProcesses, find_install_prefix, node_environment
from fsp_ros.tools.ros_context import probe_context

TITLE = "ROS pipeline: ik_node target -> first command (one process, as a process), target streams, the plant's streams"

#: A workspace pose (m, rad) the load_simulator rows command.
TARGET = np.array([0.012, -0.008, 0.281, 0.03, -0.05, 0.07])
STREAM_RATE = 1000.0  # Hz
#: Target rates tried after the 1 kHz stream, in order, for ik_node's highest sustained rate (stops at the first drop).
SWEEP_RATES = (1500.0, 2000.0, 3000.0, 4000.0)
#: History of the probe's answer subscription: deep, so that a slow probe does not count as a drop.
ANSWER_DEPTH = 1000
#: Ping-pong targets lie this far (m) along x either side of home: each move ends within ~10 ms.
STEP = 1e-6
#: A command that differs from the previous one by more than this on some leg (m) is part of a move.
CHANGE = 1e-10
#: Seconds without a changed command after which ik_node is taken to hold.
QUIET = 0.03
#: The stream's targets go round a circle of this radius (m) about home, one turn a second.
STREAM_RADIUS = 5e-6
#: ik_node's status counters the stream rows read.
TARGETS_RECEIVED = status_keys.TARGETS_RECEIVED
STREAM_COUNTERS = (TARGETS_RECEIVED, status_keys.MOVES_STARTED, status_keys.MOVES_REFUSED, status_keys.COMMANDS_PUBLISHED,
                   status_keys.TICKS_MISSED_TOTAL)
IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])  # quaternion x y z w


def home_position() -> np.ndarray:
    """The pivot frame's position at home (m, fsp_base) for the shipped platform."""
    return np.array([0.0, 0.0, load_platform(default_config_path()).home_height])


class EchoNode(Node):
    """Answers every target with a JointState of zeros carrying its stamp (no kinematics)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("echo_node", **kwargs)
        self.publisher = self.create_publisher(JointState, "leg_lengths", 10)
        self.create_subscription(PoseStamped, "target_pose", self.on_target, 10)

    def on_target(self, message: PoseStamped) -> None:
        self.publisher.publish(joint_state_message(message.header.stamp, np.zeros(6), np.zeros(6)))


class Probe:
    """Publishes targets; records when answers with each stamp arrive and when a command changed (node clock, s)."""

    def __init__(
        self, context: Context, answer_type: type, answer_topic: str, answer_qos: QoSProfile | None = None
    ) -> None:
        self.node = Node("bench_probe", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.publisher = self.node.create_publisher(PoseStamped, "target_pose", 10)
        self.arrivals: dict[float, float] = {}
        self.changes: list[float] = []  # arrivals of the JointStates that differ from the one before
        self.last_positions: np.ndarray | None = None
        self.node.create_subscription(answer_type, answer_topic, self.on_answer, answer_qos or ANSWER_DEPTH)
        self.home = home_position()

    def now(self) -> float:
        return self.node.get_clock().now().nanoseconds * 1e-9

    def on_answer(self, message: Any) -> None:
        now = self.now()
        self.arrivals[stamp_seconds(message.header.stamp)] = now
        if isinstance(message, JointState):
            positions = np.asarray(message.position, dtype=np.float64)
            last = self.last_positions
            if last is None or last.shape != positions.shape or float(np.max(np.abs(positions - last))) > CHANGE:
                self.changes.append(now)
            self.last_positions = positions

    def send(self, offset: np.ndarray | None = None) -> float:
        """Publish one target at home + ``offset`` (m), stamped now; its stamp."""
        position = self.home if offset is None else self.home + offset
        message = pose_message(self.node.get_clock().now().to_msg(), "fsp_base", position, IDENTITY)
        self.publisher.publish(message)
        return stamp_seconds(message.header.stamp)

    def spin_until(self, condition: Callable[[], bool], timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.001)
        return True

    def wait_for_subscriber(self) -> None:
        assert self.spin_until(lambda: self.publisher.get_subscription_count() > 0, 60.0), "no subscriber"

    def ping_pong(self, count: int, timeout: float = 5.0) -> np.ndarray:
        """Latencies (s) from a target to the answer carrying its stamp, ``count`` targets one at a
        time (a warm-up target first)."""
        self.wait_for_subscriber()
        latencies = []
        for index in range(count + 1):
            sent = self.send()
            if not self.spin_until(lambda: sent in self.arrivals, timeout):
                continue  # lost or the peer is still starting: the next target retries
            if index:
                latencies.append(self.arrivals[sent] - sent)
        return np.array(latencies)

    def move_ping_pong(self, count: int, timeout: float = 2.0) -> np.ndarray:
        """Latencies (s) from a target sent while ik_node holds to the first command of its move,
        ``count`` targets ±:data:`STEP` about home in turn (a warm-up target first)."""
        self.wait_for_subscriber()
        latencies = []
        for index in range(count + 1):
            self.spin_until(lambda: not self.changes or self.now() - self.changes[-1] > QUIET, 5.0)
            seen = len(self.changes)
            sent = self.send(np.array([STEP if index % 2 else -STEP, 0.0, 0.0]))
            if not self.spin_until(lambda: len(self.changes) > seen, timeout):
                continue  # refused or lost: counted as unanswered
            if index:
                latencies.append(self.changes[seen] - sent)
        return np.array(latencies)

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()


def _latency_row(name: str, latencies: np.ndarray, sent: int, peer: float | None) -> dict[str, object]:
    p50 = float(np.median(latencies)) if latencies.size else float("nan")
    row: dict[str, object] = {
        "case": name,
        "answered": f"{latencies.size}/{sent}",
        "p50 (ms)": p50 * 1e3,
        "p99 (ms)": float(np.percentile(latencies, 99)) * 1e3 if latencies.size else float("nan"),
        "max (ms)": float(np.max(latencies)) * 1e3 if latencies.size else float("nan"),
    }
    if peer is not None:
        row["p50 / peer"] = p50 / peer
    return row


def in_process_rows(count: int) -> list[dict[str, object]]:
    """The echo node, then ik_node, in the probe's process and executor."""
    with domain_id() as domain, probe_context(domain) as context:
        probe = Probe(context, JointState, "leg_lengths")
        echo = EchoNode(context=context)
        probe.executor.add_node(echo)
        echo_latencies = probe.ping_pong(count)
        probe.close()
        echo.destroy_node()
    with domain_id() as domain, probe_context(domain) as context:
        probe = Probe(context, JointState, "leg_lengths")
        ik = IkNode(context=context)
        probe.executor.add_node(ik)
        move_latencies = probe.move_ping_pong(count)
        planning = ik.planner.planning_time
        probe.close()
        ik.destroy_node()
    peer = float(np.median(echo_latencies))
    row = _latency_row("ik_node, one process: target -> first command of its move", move_latencies, count, peer)
    row["last planning time (ms)"] = planning * 1e3
    return [_latency_row("echo node, one process (peer): target -> leg_lengths", echo_latencies, count, None), row]


def serve_echo() -> None:
    """Run an :class:`EchoNode` until interrupted (the peer process).

    It is run as the nodes are (:func:`fsp_ros.nodes.runner.run`, the default executor), so that the
    two differ by the node's work alone.
    """
    run_node(EchoNode)


def _stream(probe: Probe, seconds: float, rate: float) -> tuple[list[float], float]:
    """Targets at ``rate`` (Hz) round a circle about home from a sender thread; (their stamps, the
    sender's worst lag in s)."""
    total = int(seconds * rate)
    stamps: list[float] = []
    lag = [0.0]

    def sender() -> None:
        start = time.perf_counter()
        for index in range(total):
            delay = start + index / rate - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            else:
                lag[0] = max(lag[0], -delay)
            phase = 2.0 * np.pi * index / rate
            stamps.append(probe.send(STREAM_RADIUS * np.array([np.cos(phase) - 1.0, np.sin(phase), 0.0])))

    thread = threading.Thread(target=sender)
    thread.start()
    while thread.is_alive():
        probe.executor.spin_once(timeout_sec=0.001)
    return stamps, lag[0]


def _node_counters(probe: Probe, name: str) -> dict[str, str]:
    """A dict the probe keeps filled with the values of node ``name``'s latest /diagnostics status."""
    latest: dict[str, str] = {}

    def on_diagnostics(array: DiagnosticArray) -> None:
        for status in array.status:
            if status.name == name:
                latest.update({item.key: item.value for item in status.values})
                latest[STATUS_TIME] = str(stamp_seconds(array.header.stamp))

    probe.node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, 10)
    return latest


def _fresh(probe: Probe, counters: dict[str, str], timeout: float = 5.0) -> dict[str, str]:
    """The next status after now (its values)."""
    counters.clear()
    assert probe.spin_until(lambda: TARGETS_RECEIVED in counters, timeout), "no ik_node status"
    return dict(counters)


@dataclass(frozen=True)
class StreamCount:
    """A stream into ik_node: what was sent and what ik_node's status counted meanwhile."""

    sent: int
    lag: float  # s, the sender's worst
    counted: dict[str, int]  # the differences of STREAM_COUNTERS
    tick_interval_p99: float  # ms, over the status's window at the end

    @property
    def drops(self) -> int:
        return self.sent - self.counted[TARGETS_RECEIVED]


def _ik_stream(probe: Probe, counters: dict[str, str], before: dict[str, str], seconds: float,
               rate: float) -> tuple[StreamCount, dict[str, str]]:
    """Targets at ``rate`` (Hz) for ``seconds`` into ik_node, counted by its status against the
    status ``before``; the count and the status after."""
    stamps, lag = _stream(probe, seconds, rate)
    expected = int(before[TARGETS_RECEIVED]) + len(stamps)
    # a status after the last target was taken in (one a second), or the latest after waiting
    probe.spin_until(lambda: int(counters.get(TARGETS_RECEIVED, "-1")) >= expected, 3.0)
    after = dict(counters)
    count = StreamCount(
        sent=len(stamps), lag=lag, counted={key: int(after[key]) - int(before[key]) for key in STREAM_COUNTERS},
        tick_interval_p99=float(after.get(status_keys.TICK_INTERVAL_P99, "nan")),
    )
    return count, after


def process_rows(prefix: Path, count: int, seconds: float, sweep_seconds: float,
                 log_directory: Path) -> list[dict[str, object]]:
    """The echo process (the peer), then the ik_node process with the shipped parameters: target ->
    first command, a 1 kHz stream and a sweep of faster ones."""
    with domain_id() as domain:
        echo = subprocess.Popen(
            [sys.executable, "-c", "from fsp_ros.tools.benchmarks.ros_pipeline import serve_echo; serve_echo()"],
            env=node_environment(prefix, domain), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )
        try:
            with probe_context(domain) as context:
                probe = Probe(context, JointState, "leg_lengths")
                probe.ping_pong(3, timeout=60.0)
                echo_latencies = probe.ping_pong(count)
                probe.arrivals.clear()
                stamps, echo_lag = _stream(probe, seconds, STREAM_RATE)
                probe.spin_until(lambda: set(stamps) <= probe.arrivals.keys(), 3.0)
                echoed = len(set(stamps) & probe.arrivals.keys())
                probe.close()
        finally:
            echo.send_signal(signal.SIGINT)
            echo.wait(timeout=30)
    with domain_id() as domain, NodeProcesses(prefix, domain, log_directory) as nodes:
        nodes.start("ik_node")
        with probe_context(domain) as context:
            probe = Probe(context, JointState, "leg_lengths")
            counters = _node_counters(probe, "/ik_node")
            probe.move_ping_pong(3, timeout=60.0)
            move_latencies = probe.move_ping_pong(count)
            sweep: dict[float, StreamCount] = {}
            status = _fresh(probe, counters)
            for rate in (STREAM_RATE, *SWEEP_RATES):
                sweep[rate], status = _ik_stream(probe, counters, status, seconds if rate == STREAM_RATE else sweep_seconds,
                                                 rate)
                if sweep[rate].drops:
                    break  # (a status that may miss a late target: the sweep ends)
            probe.close()
    stream = sweep[STREAM_RATE]
    clean = [rate for rate, counted in sweep.items() if not counted.drops]
    return [
        _latency_row("echo node process (peer): target -> leg_lengths", echo_latencies, count, None),
        _latency_row("ik_node process: target -> first command of its move", move_latencies, count,
                     float(np.median(echo_latencies))),
        {"case": "1 kHz stream: echo node process (peer)", "sent": len(stamps), "received": echoed,
         "drops": len(stamps) - echoed, "sender max lag (ms)": echo_lag * 1e3},
        {"case": "1 kHz stream: ik_node process, shipped parameters (its status)", "sent": stream.sent,
         "received": stream.counted[TARGETS_RECEIVED], "drops": stream.drops, "sender max lag (ms)": stream.lag * 1e3,
         **{key: stream.counted[key] for key in STREAM_COUNTERS[1:]},
         status_keys.TICK_INTERVAL_P99: stream.tick_interval_p99},
        {"case": "ik_node process: target rate sweep (its status)",
         "highest sustained rate (Hz)": max(clean) if clean else 0.0,
         "drops per rate tried": ", ".join(f"{rate:.0f} Hz: {counted.drops}" for rate, counted in sweep.items()),
         "sender max lag (ms)": max(counted.lag for counted in sweep.values()) * 1e3},
    ]


def simulator_rows(prefix: Path, seconds: float, log_directory: Path) -> list[dict[str, object]]:
    """load_simulator publishing at 1 kHz under the sine profile with a command held."""
    with domain_id() as domain, NodeProcesses(prefix, domain, log_directory) as nodes:
        nodes.start("load_simulator", ["-p", "publish_rate:=1000.0", "-p", "profile.kind:=sine"])
        with probe_context(domain) as context:
            probe = Probe(context, JointState, "leg_length_feedback", qos_profile_sensor_data)
            arrivals: list[float] = []
            probe.node.create_subscription(
                WrenchStamped, "load_wrench", lambda _: arrivals.append(time.monotonic()), qos_profile_sensor_data
            )
            commands = probe.node.create_publisher(JointState, "leg_lengths", 10)
            platform = load_platform(default_config_path())
            command = solve_inverse(platform, TARGET[:3], rpy_to_matrix(TARGET[3:])).commanded_lengths
            assert probe.spin_until(lambda: len(arrivals) > 10 and commands.get_subscription_count() > 0, 60.0)
            commands.publish(joint_state_message(probe.node.get_clock().now().to_msg(), command))
            probe.arrivals.clear()
            begin = time.monotonic()
            arrivals.clear()
            while time.monotonic() - begin < seconds:
                probe.executor.spin_once(timeout_sec=0.001)
            elapsed = time.monotonic() - begin
            feedback = len(probe.arrivals)
            probe.close()
    rate = len(arrivals) / elapsed
    return [{
        "case": "load_simulator at publish_rate 1 kHz, sine, command held",
        "received": len(arrivals), "rate (Hz)": rate, "rate / requested": rate / 1000.0,
        "feedback re-published (Hz)": feedback / elapsed,
    }]


#: load_simulator's /diagnostics counters the realistic-plant row reads.
RECEIVED = status_keys.COMMANDS_RECEIVED
UNPAIRED = status_keys.COMMANDS_UNPAIRED
PUBLISHED = status_keys.FEEDBACK_PUBLISHED
#: Key under which :func:`_node_counters` keeps the status's stamp (s).
STATUS_TIME = "status stamp (s)"


def realistic_plant_rows(prefix: Path, seconds: float, log_directory: Path) -> list[dict[str, object]]:
    """load_simulator with config/realistic_plant.yaml under 1 kHz commands, each with its pzt_voltage.

    The commands follow a 5 um circle (every one differs); the sensor streams at 1 kHz with a 1 ms
    latency. The node's counters say whether it took every command in with its own voltage.
    """
    realistic = default_config_path(prefix).with_name("realistic_plant.yaml")
    platform = load_platform(default_config_path())
    count = int(seconds * STREAM_RATE)
    phase = 2.0 * np.pi * np.arange(count) / STREAM_RATE
    positions = np.tile(TARGET[:3], (count, 1))
    positions[:, 0] += 5e-6 * np.cos(phase)
    positions[:, 1] += 5e-6 * np.sin(phase)
    solution = solve_inverse(platform, positions, rpy_to_matrix(np.tile(TARGET[3:], (count, 1))))
    with domain_id() as domain, NodeProcesses(prefix, domain, log_directory) as nodes:
        nodes.start("load_simulator", ["--params-file", str(realistic)])
        with probe_context(domain) as context:
            probe = Probe(context, JointState, "leg_length_feedback", qos_profile_sensor_data)
            commands = probe.node.create_publisher(JointState, "leg_lengths", ANSWER_DEPTH)
            voltages = probe.node.create_publisher(Float64MultiArray, "pzt_voltage", ANSWER_DEPTH)
            counters = _node_counters(probe, "/load_simulator")
            assert probe.spin_until(
                lambda: commands.get_subscription_count() > 0 and voltages.get_subscription_count() > 0, 60.0
            ), "load_simulator did not subscribe"
            lag = [0.0]

            def sender() -> None:
                start = time.perf_counter()
                for index in range(count):
                    delay = start + index / STREAM_RATE - time.perf_counter()
                    if delay > 0:
                        time.sleep(delay)
                    else:
                        lag[0] = max(lag[0], -delay)
                    stamp = probe.node.get_clock().now().to_msg()
                    commands.publish(joint_state_message(stamp, solution.commanded_lengths[index]))
                    voltages.publish(leg_array_message(solution.voltages[index]))

            for _ in range(100):  # the stream runs once a command holds; the first may be lost in discovery
                commands.publish(joint_state_message(probe.node.get_clock().now().to_msg(), solution.commanded_lengths[0]))
                voltages.publish(leg_array_message(solution.voltages[0]))
                if probe.spin_until(lambda: len(probe.arrivals) > 10, 0.5):
                    break
            counters.clear()
            probe.spin_until(lambda: bool(counters), 5.0)
            before = {key: float(counters[key]) for key in (RECEIVED, UNPAIRED, PUBLISHED, STATUS_TIME)}
            thread = threading.Thread(target=sender)
            probe.arrivals.clear()
            begin = time.monotonic()
            thread.start()
            while thread.is_alive():
                probe.executor.spin_once(timeout_sec=0.001)
            elapsed = time.monotonic() - begin
            samples = len(probe.arrivals)
            counters.clear()
            probe.spin_until(lambda: bool(counters), 5.0)
            # the node's own rate, between its statuses before and after the commands (streaming throughout)
            span = float(counters[STATUS_TIME]) - before[STATUS_TIME]
            published = (float(counters[PUBLISHED]) - before[PUBLISHED]) / span
            counters.clear()
            probe.spin_until(lambda: bool(counters), 5.0)  # one published after the commands ended
            probe.close()
    received = int(float(counters[RECEIVED]) - before[RECEIVED])
    return [{
        "case": "load_simulator process, config/realistic_plant.yaml, 1 kHz commands + pzt_voltage",
        "sent": count,
        "received": received,
        "drops": count - received,
        "sender max lag (ms)": lag[0] * 1e3,
        "feedback stream received (Hz)": samples / elapsed,
        "feedback published by the node (Hz)": published,
        "commands without their own voltage": int(float(counters[UNPAIRED]) - before[UNPAIRED]),
    }]


def run(quick: bool) -> list[dict[str, object]]:
    count = 30 if quick else 500
    with tempfile.TemporaryDirectory(prefix="fsp_bench_") as scratch:
        logs = Path(scratch) / "logs"
        prefix = find_install_prefix()
        rows = in_process_rows(count)
        rows += process_rows(prefix, count, 1.0 if quick else 10.0, 0.5 if quick else 3.0, logs)
        rows += simulator_rows(prefix, 1.0 if quick else 5.0, logs)
        rows += realistic_plant_rows(prefix, 1.0 if quick else 5.0, logs)
    return rows
