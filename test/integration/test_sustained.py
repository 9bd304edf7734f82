"""Sustained load through the closed loop, every node of the suite as a process from the colcon install.

ik_node is a fixed-rate controller: a target starts a move, each tick commands the setpoint, and
the commands carry the tick's stamp. A 1 kHz target stream for 30 s (after a short warm-up), the
nodes run as shipped: every target sent is counted as received by ik_node's own status, it starts
moves and publishes commands (at least half of its hold_rate: a loop that runs at all publishes
that), and the resident memory of each node may grow by at most 10 MB.
How well ik_node keeps its control rate meanwhile (ticks missed, tick interval p50 / p99 from its
status) and the rates of ``leg_lengths`` and ``estimated_pose`` the probe receives are recorded
(printed, and attached to the test report as properties), not asserted: the Python nodes and this
probe share two cores. Then a 10 kHz burst for 3 s: every node stays up, memory stays bounded, and
ik_node still starts a move for a target afterwards.

The probe in this process publishes from its own thread and receives with rclpy's events executor
and raw (undecoded) messages, counting arrivals only, so that it keeps up with the nodes.
"""

from __future__ import annotations

import json
import math
import threading
import time
from pathlib import Path

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.qos import QoSProfile
from ros_harness import (
    NODE_NAMES,
    NodeProcess,
    isolated_domain,
    node_arguments,
    node_processes,
    resident_memory,
    shipped_parameters_file,
    target_pose,
)
from sensor_msgs.msg import JointState

from fsp_ros.core.controller_settings import ControllerSettings
from fsp_ros.core.platform import Platform, load_parameters_file
from fsp_ros.nodes import status_keys
from fsp_ros.tools.ros_context import probe_context

RATE = ControllerSettings().control_rate  # Hz, the shipped control_rate
DURATION = 30.0  # s
WARM_UP = 3.0  # s at RATE before memory is first measured
BURST_RATE = 10_000.0  # Hz
BURST = 3.0  # s
MAX_GROWTH = 10 * 2**20  # bytes, sustained run
MAX_BURST_GROWTH = 50 * 2**20  # bytes, burst
STARTUP_TIMEOUT = 60.0
TARGET_DEPTH = 1000  # ik_node's shipped target_depth
#: Seconds to wait for an ik_node status that has counted the targets sent (one comes a second).
STATUS_TIMEOUT = 5.0
TARGETS = status_keys.TARGETS_RECEIVED
MOVES = status_keys.MOVES_STARTED
PUBLISHED = status_keys.COMMANDS_PUBLISHED
MISSED = status_keys.TICKS_MISSED_TOTAL
TICKS = status_keys.TICKS
#: ik_node status values recorded as they stand after the sustained run (its recent ticks).
TIMING = (status_keys.TICK_INTERVAL_P50, status_keys.TICK_INTERVAL_P99, status_keys.TICK_COMPUTE_P50,
          status_keys.TICK_COMPUTE_P99,
          status_keys.FEEDBACK_TO_COMMAND_P50, status_keys.FEEDBACK_TO_COMMAND_P99, status_keys.MOVES_REFUSED)


class Arrivals:
    """How many messages of one topic arrived (raw, undecoded)."""

    def __init__(self) -> None:
        self.count = 0

    def __call__(self, _: bytes) -> None:
        self.count += 1


class IkStatus:
    """ik_node's latest /diagnostics values, in order of arrival."""

    def __init__(self) -> None:
        self.latest: dict[str, str] = {}
        self.received = 0  # statuses so far

    def __call__(self, array: DiagnosticArray) -> None:
        for status in array.status:
            if status.name == "/ik_node":
                self.latest = {item.key: item.value for item in status.values}
                self.received += 1

    def next(self, timeout: float = STATUS_TIMEOUT) -> dict[str, str]:
        """The first status that arrives from now on ({} if none does within ``timeout``)."""
        seen, deadline = self.received, time.monotonic() + timeout
        while self.received == seen and time.monotonic() < deadline:
            time.sleep(0.05)
        return dict(self.latest) if self.received > seen else {}

    def counting(self, targets: int, timeout: float = STATUS_TIMEOUT) -> dict[str, str]:
        """The first status that has counted ``targets`` received, else the latest after ``timeout``."""
        deadline = time.monotonic() + timeout
        while int(self.latest.get(TARGETS, "-1")) < targets and time.monotonic() < deadline:
            time.sleep(0.05)
        return dict(self.latest)


class Streamer:
    """Publishes valid targets at a fixed rate from its own thread."""

    def __init__(self, node: rclpy.node.Node, home_height: float) -> None:
        # as deep as ik_node's target_depth: a reliable writer keeps what the reader has not acknowledged
        self.publisher = node.create_publisher(PoseStamped, "target_pose", QoSProfile(depth=TARGET_DEPTH))
        self.home_height = home_height
        self.sent = 0

    def run(self, rate: float, seconds: float) -> int:
        """Publish for ``seconds`` at ``rate``; the number of targets this run sent."""
        period = 1.0 / rate
        start = time.perf_counter()
        count = int(rate * seconds)
        for index in range(count):
            delay = start + index * period - time.perf_counter()
            if delay > 0:
                time.sleep(delay)  # late wake-ups are caught up: the schedule is absolute
            stamp = rclpy.time.Time(nanoseconds=time.time_ns()).to_msg()
            self.publisher.publish(target_pose(self.home_height, 2 * math.pi * index / 2000.0, stamp))
        self.sent += count
        return count


def memory(nodes: list[NodeProcess]) -> dict[str, int]:
    return {node.name: resident_memory(node.pid) for node in nodes}


def difference(after: dict[str, str], before: dict[str, str], key: str) -> int | None:
    """``after[key] - before[key]`` of two statuses' counters, None if either lacks it."""
    if key not in after or key not in before:
        return None
    return int(after[key]) - int(before[key])


def test_sustained_1khz_then_10khz_burst(
    tmp_path: Path, fk_model_file: Path, platform: Platform, record_property: pytest.RecordProperty
) -> None:
    with isolated_domain() as domain, probe_context(domain) as context:
        probe = rclpy.create_node("load_probe", context=context)
        executor = EventsExecutor(context=context)
        executor.add_node(probe)
        commands, estimates = Arrivals(), Arrivals()
        deep = QoSProfile(depth=10_000)
        probe.create_subscription(JointState, "leg_lengths", commands, deep, raw=True)
        probe.create_subscription(PoseStamped, "estimated_pose", estimates, deep, raw=True)
        ik = IkStatus()
        probe.create_subscription(DiagnosticArray, "/diagnostics", ik, deep)
        spinning = threading.Event()
        spinning.set()

        def spin() -> None:
            while spinning.is_set():
                executor.spin_once(timeout_sec=0.05)

        nodes = [
            NodeProcess(
                name, domain, tmp_path,
                node_arguments(name, tmp_path, **({"model_path": fk_model_file} if name == "fk_node" else {})),
            )
            for name in NODE_NAMES
        ]
        spinner = threading.Thread(target=spin, daemon=True)
        try:
            with node_processes(*nodes):
                spinner.start()
                deadline = time.monotonic() + STARTUP_TIMEOUT
                while not set(NODE_NAMES) <= set(probe.get_node_names()) and time.monotonic() < deadline:
                    time.sleep(0.1)
                streamer = Streamer(probe, platform.home_height)
                while streamer.publisher.get_subscription_count() < 1 and time.monotonic() < deadline:
                    time.sleep(0.1)
                fk = next(node for node in nodes if node.name == "fk_node")
                while "ready: method" not in fk.output() and time.monotonic() < deadline:
                    time.sleep(0.1)  # its network is loaded in the background
                warm_up = streamer.run(RATE, WARM_UP)
                before_status = ik.counting(warm_up)
                before = memory(nodes)
                commands_before, estimates_before = commands.count, estimates.count
                started = time.perf_counter()
                sustained = streamer.run(RATE, DURATION)
                elapsed = time.perf_counter() - started
                commands_received, estimates_received = commands.count - commands_before, estimates.count - estimates_before
                after_status = ik.counting(int(before_status.get(TARGETS, "0")) + sustained)
                after = memory(nodes)
                alive_after_sustained = [node.name for node in nodes if node.running()]

                burst_started = time.perf_counter()
                burst = streamer.run(BURST_RATE, BURST)
                burst_rate = burst / (time.perf_counter() - burst_started)
                time.sleep(2.0)
                after_burst = memory(nodes) if all(node.running() for node in nodes) else {}
                alive_after_burst = [node.name for node in nodes if node.running()]
                before_probe = ik.next()
                streamer.run(10.0, 0.5)  # five targets on the circle, far from where the burst left the setpoint
                after_probe = ik.counting(int(before_probe.get(TARGETS, "0")) + 5)
        finally:
            spinning.clear()
            if spinner.is_alive():
                spinner.join(timeout=5.0)
            executor.shutdown(timeout_sec=1.0)
            probe.destroy_node()

    received = difference(after_status, before_status, TARGETS)
    facts: dict[str, object] = {
        "targets sent (warm-up + sustained + burst + probe)": streamer.sent,
        "sustained targets sent": sustained,
        "sustained run (s)": elapsed,
        "ik_node: sustained targets received": received,
        "ik_node: moves started": difference(after_status, before_status, MOVES),
        "ik_node: commands published": difference(after_status, before_status, PUBLISHED),
        "ik_node: ticks": difference(after_status, before_status, TICKS),
        "ik_node: ticks missed": difference(after_status, before_status, MISSED),
        "ik_node: ticks due at control_rate": round(elapsed * RATE),
        **{f"ik_node after the run: {key}": after_status.get(key) for key in TIMING},
        "leg_lengths received by the probe (Hz)": commands_received / elapsed,
        "estimated_pose received by the probe (Hz)": estimates_received / elapsed,
        "burst targets sent": burst,
        "burst rate achieved (Hz)": burst_rate,
        "ik_node: moves started for the targets after the burst": difference(after_probe, before_probe, MOVES),
        "RSS before (MiB)": {k: v / 2**20 for k, v in before.items()},
        "RSS growth sustained (MiB)": {k: (after[k] - before[k]) / 2**20 for k in before},
        "RSS growth burst (MiB)": {k: (after_burst[k] - after[k]) / 2**20 for k in after_burst},
    }
    print(json.dumps(facts, indent=1, default=float))
    (tmp_path / "sustained.json").write_text(json.dumps(facts, indent=1, default=float))
    for key in ("ik_node: ticks missed", f"ik_node after the run: {status_keys.TICK_INTERVAL_P99}",
                "leg_lengths received by the probe (Hz)"):
        record_property(key, json.dumps(facts[key], default=float))

    problems = []
    if alive_after_sustained != list(NODE_NAMES) or alive_after_burst != list(NODE_NAMES):
        problems.append(f"nodes died: after the sustained run {alive_after_sustained}, after the burst {alive_after_burst}")
    if received != sustained:
        problems.append(f"ik_node counted {received} of the {sustained} sustained targets as received")
    if not difference(after_status, before_status, MOVES):
        problems.append("ik_node started no move during the sustained run")
    hold_rate = float(load_parameters_file(shipped_parameters_file(), "/**/ik_node")["hold_rate"])  # Hz
    # a controller that runs publishes at least at hold_rate, moving or holding: far fewer means its loop
    # hardly ran during the stream (a move that never starts publishes nothing)
    published = difference(after_status, before_status, PUBLISHED)
    if published is None or published < 0.5 * hold_rate * DURATION:
        problems.append(f"ik_node published {published} commands in {DURATION:.0f} s of targets "
                        f"(fewer than half of hold_rate {hold_rate:g} Hz)")
    if commands_received == 0:
        problems.append("the probe received no leg_lengths during the sustained run")
    for name in before:
        if after[name] - before[name] > MAX_GROWTH:
            problems.append(f"{name} grew {(after[name] - before[name]) / 2**20:.1f} MiB in {DURATION:.0f} s")
        if name in after_burst and after_burst[name] - after[name] > MAX_BURST_GROWTH:
            problems.append(f"{name} grew {(after_burst[name] - after[name]) / 2**20:.1f} MiB in the burst")
    if not difference(after_probe, before_probe, MOVES):
        problems.append("ik_node started no move for the targets sent after the burst")
    assert not problems, f"{problems}\nmeasured: {json.dumps(facts, default=float)}"
