"""ROS pipeline: ik_node latency in one process, the 1 kHz target stream, the closed loop across processes.

Latency is receipt time minus the target's stamp (one machine clock), ping-pong: one target in
flight at a time. Peers in the same run: an echo node that answers a target with a JointState and
does no kinematics (the cost of rclpy and DDS alone), in the probe's process for the latency and
as a process of its own for the 1 kHz stream, and ik_node's latency as a process for the closed
loop. For the stream, ik_node's own counters (from its /diagnostics status) tell drops at the
node from drops on the way back to the probe; a sweep raises the rate until ik_node drops a
target (the highest sustained rate; the sender thread's lag tells when Python cannot send faster).
load_simulator's 1 kHz row compares the load_wrench rate the probe sees with the rate asked for; its
realistic-plant row sends 1 kHz commands with their voltages and counts what the node took in.
The processes are the installed executables (``make build``) with the shipped
parameters file; fk_node uses the hybrid method with the network cached for the shipped settings
(trained first if absent; a small one in quick mode).
"""

from __future__ import annotations

import contextlib
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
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
from fsp_ros.core.platform import default_config_path, load_parameters_file, load_platform
from fsp_ros.core.rotations import rpy_to_matrix, rpy_to_quaternion
from fsp_ros.learning.dataset import workspaces_from_parameters
from fsp_ros.learning.model_cache import TrainingSettings, cached_model_path, prepare_model, train
from fsp_ros.nodes.base import run as run_node
from fsp_ros.nodes.ik_node import IkNode
from fsp_ros.nodes.messages import joint_state_message, leg_array_message, pose_message, stamp_seconds
from fsp_ros.tools.processes import NodeProcesses, find_install_prefix, node_environment

TITLE = "ROS pipeline: ik_node latency (one process), 1 kHz streams, closed loop across processes"

#: A workspace pose (m, rad) every target uses.
TARGET = np.array([0.012, -0.008, 0.281, 0.03, -0.05, 0.07])
STREAM_RATE = 1000.0  # Hz
#: Target rates tried, in order, for ik_node's highest sustained rate (stops at the first drop).
SWEEP_RATES = (1000.0, 1500.0, 2000.0, 3000.0, 4000.0)
#: History of the probe's answer subscription: deep, so that a slow probe does not count as a drop.
ANSWER_DEPTH = 1000


class EchoNode(Node):
    """Answers every target with a JointState of zeros carrying its stamp (no kinematics)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("echo_node", **kwargs)
        self.publisher = self.create_publisher(JointState, "leg_lengths", 10)
        self.create_subscription(PoseStamped, "target_pose", self.on_target, 10)

    def on_target(self, message: PoseStamped) -> None:
        self.publisher.publish(joint_state_message(message.header.stamp, np.zeros(6), np.zeros(6)))


class Probe:
    """Publishes targets, records when answers with each stamp arrive (node clock, s)."""

    def __init__(
        self, context: Context, answer_type: type, answer_topic: str, answer_qos: QoSProfile | None = None
    ) -> None:
        self.node = Node("bench_probe", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.publisher = self.node.create_publisher(PoseStamped, "target_pose", 10)
        self.arrivals: dict[float, float] = {}
        self.echoes = 0
        self.node.create_subscription(answer_type, answer_topic, self.on_answer, answer_qos or ANSWER_DEPTH)
        self.quaternion = rpy_to_quaternion(TARGET[3:])

    def now(self) -> float:
        return self.node.get_clock().now().nanoseconds * 1e-9

    def on_answer(self, message: Any) -> None:
        self.arrivals[stamp_seconds(message.header.stamp)] = self.now()

    def send(self) -> float:
        """Publish one target stamped now; its stamp."""
        message = pose_message(self.node.get_clock().now().to_msg(), "fsp_base", TARGET[:3], self.quaternion)
        self.publisher.publish(message)
        return stamp_seconds(message.header.stamp)

    def spin_until(self, condition: Callable[[], bool], timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.001)
        return True

    def ping_pong(self, count: int, timeout: float = 5.0) -> np.ndarray:
        """Latencies (s) of ``count`` targets sent one at a time (a warm-up target first)."""
        assert self.spin_until(lambda: self.publisher.get_subscription_count() > 0, 60.0), "no subscriber"
        latencies = []
        for index in range(count + 1):
            sent = self.send()
            if not self.spin_until(lambda: sent in self.arrivals, timeout):
                # lost (best-effort hop) or the pipeline is still starting: the next target retries
                continue
            if index:
                latencies.append(self.arrivals[sent] - sent)
        return np.array(latencies)

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()


@contextlib.contextmanager
def probe_context(domain: int) -> Iterator[Context]:
    """An initialised rclpy Context on ``domain`` for the probe, shut down on exit."""
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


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
    """ik_node and the probe in one process and one executor, against the echo node."""
    rows = []
    medians: dict[str, float] = {}
    for name, factory in (("echo node, one process (peer)", EchoNode), ("ik_node, one process", IkNode)):
        with domain_id() as domain, probe_context(domain) as context:
            probe = Probe(context, JointState, "leg_lengths")
            node = factory(context=context)
            probe.executor.add_node(node)
            latencies = probe.ping_pong(count)
            probe.close()
            node.destroy_node()
        medians[name] = float(np.median(latencies))
        peer = medians["echo node, one process (peer)"] if "ik_node" in name else None
        rows.append(_latency_row(name + ": target -> leg_lengths", latencies, count, peer))
    return rows


def serve_echo() -> None:
    """Run an :class:`EchoNode` until interrupted (the 1 kHz stream's peer process).

    It is run as the nodes are (:func:`fsp_ros.nodes.base.run`, the default executor), so that the
    two differ by the node's work alone.
    """
    run_node(EchoNode)


def _stream(probe: Probe, seconds: float, rate: float = STREAM_RATE) -> tuple[int, int, float]:
    """Targets at ``rate`` (Hz) from a sender thread; (sent, answered, sender's worst lag in s)."""
    probe.ping_pong(5, timeout=60.0)  # the node is up and matched
    probe.arrivals.clear()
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
            stamps.append(probe.send())

    thread = threading.Thread(target=sender)
    thread.start()
    while thread.is_alive():
        probe.executor.spin_once(timeout_sec=0.001)
    wanted = set(stamps)
    probe.spin_until(lambda: wanted <= probe.arrivals.keys(), 5.0)
    return total, len(wanted & probe.arrivals.keys()), lag[0]


def _ik_counters(probe: Probe) -> dict[str, str]:
    """The latest /ik_node status values (targets received, commands published, rejections)."""
    latest = _node_counters(probe, "/ik_node")
    probe.spin_until(lambda: bool(latest), 5.0)
    latest.clear()
    probe.spin_until(lambda: bool(latest), 5.0)  # one published after the stream ended
    return latest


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


def stream_rows(prefix: Path, seconds: float, log_directory: Path) -> list[dict[str, object]]:
    """A 1 kHz target stream into the ik_node process and, as the peer, into an echo process."""
    rows = []
    cases: dict[str, dict[str, object] | None] = {
        "echo node process (peer)": None,
        "ik_node process, shipped parameters (events executor, target_depth 1000)": {},
        "ik_node process, single_threaded executor, target_depth 10": {
            "executor": "single_threaded", "target_depth": 10,
        },
    }
    for name, overrides in cases.items():
        with domain_id() as domain, NodeProcesses(prefix, domain, log_directory) as nodes:
            if overrides is None:
                echo = subprocess.Popen(
                    [sys.executable, "-c", "from fsp_ros.tools.benchmarks.ros_pipeline import serve_echo; serve_echo()"],
                    env=node_environment(prefix, domain), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                )
            else:
                nodes.start("ik_node", [arg for key, value in overrides.items() for arg in ("-p", f"{key}:={value}")])
            try:
                with probe_context(domain) as context:
                    probe = Probe(context, JointState, "leg_lengths")
                    sent, answered, lag = _stream(probe, seconds)
                    counters = {} if overrides is None else _ik_counters(probe)
                    probe.close()
            finally:
                if overrides is None:
                    echo.send_signal(signal.SIGINT)
                    echo.wait(timeout=30)
        row: dict[str, object] = {
            "case": f"1 kHz stream: {name}", "sent": sent, "received": answered,
            "drops": sent - answered, "sender max lag (ms)": lag * 1e3,
        }
        if counters:
            row["ik_node: received / published"] = (
                f"{counters.get('targets received', '?')} / {counters.get('commands published', '?')}"
            )
        rows.append(row)
    return rows


def rate_sweep_rows(prefix: Path, seconds: float, log_directory: Path) -> list[dict[str, object]]:
    """The highest target rate the ik_node process answers without a drop (default parameters)."""
    results: dict[float, tuple[int, int, float]] = {}
    with domain_id() as domain, NodeProcesses(prefix, domain, log_directory) as nodes:
        nodes.start("ik_node")
        with probe_context(domain) as context:
            probe = Probe(context, JointState, "leg_lengths")
            for rate in SWEEP_RATES:
                sent, answered, lag = _stream(probe, seconds, rate)
                results[rate] = (sent, answered, lag)
                if answered < sent:
                    break
            probe.close()
    clean = [rate for rate, (sent, answered, _) in results.items() if answered == sent]
    highest = max(clean) if clean else 0.0
    return [{
        "case": "ik_node process: target rate sweep",
        "highest sustained rate (Hz)": highest,
        "drops per rate tried": ", ".join(
            f"{rate:.0f} Hz: {sent - answered}" for rate, (sent, answered, _) in results.items()
        ),
        "sender max lag (ms)": max(lag for _, _, lag in results.values()) * 1e3,
    }]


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
RECEIVED = "commands received"
UNPAIRED = "commands acting without their own voltage (it was late)"
PUBLISHED = "feedback published"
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


def process_rows(prefix: Path, count: int, model_path: Path, log_directory: Path) -> list[dict[str, object]]:
    """ik_node alone as a process, then the full loop of processes, target -> estimated_pose."""
    rows = []
    with domain_id() as domain, NodeProcesses(prefix, domain, log_directory) as nodes:
        nodes.start("ik_node")
        with probe_context(domain) as context:
            probe = Probe(context, JointState, "leg_lengths")
            probe.ping_pong(3, timeout=60.0)
            ik_latencies = probe.ping_pong(count)
            probe.close()
    peer = float(np.median(ik_latencies))
    rows.append(_latency_row("ik_node process: target -> leg_lengths (peer)", ik_latencies, count, None))
    with domain_id() as domain, NodeProcesses(prefix, domain, log_directory) as nodes:
        nodes.start("ik_node")
        nodes.start("load_simulator")
        nodes.start("fk_node", ["-p", "method:=hybrid", "-p", f"model_path:={model_path}"])
        nodes.start("saturation_monitor")
        with probe_context(domain) as context:
            probe = Probe(context, PoseStamped, "estimated_pose")
            assert probe.spin_until(lambda: probe.node.count_publishers("estimated_pose") > 0, 120.0), "fk_node not up"
            probe.ping_pong(5, timeout=2.0)
            loop_latencies = probe.ping_pong(count)
            probe.close()
    rows.append(_latency_row("4 processes: target -> estimated_pose", loop_latencies, count, peer))
    return rows


def _model(quick: bool, directory: Path) -> Path:
    """The hybrid method's network: the cached one of the shipped settings, or a small one."""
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
    prefix = find_install_prefix()
    count = 200 if quick else 2000
    with tempfile.TemporaryDirectory(prefix="fsp_bench_") as scratch:
        directory = Path(scratch)
        model = _model(quick, directory)
        rows = in_process_rows(count)
        rows += stream_rows(prefix, 2.0 if quick else 10.0, directory / "logs")
        rows += rate_sweep_rows(prefix, 1.0 if quick else 3.0, directory / "logs")
        rows += simulator_rows(prefix, 2.0 if quick else 5.0, directory / "logs")
        rows += realistic_plant_rows(prefix, 2.0 if quick else 5.0, directory / "logs")
        rows += process_rows(prefix, count // 2, model, directory / "logs")
    return rows
