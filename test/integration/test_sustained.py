"""Sustained load through the closed loop, the four nodes as processes from the colcon install.

A 1 kHz target stream for 60 s (after a short warm-up), the nodes run as shipped: no drops at
``ik_node`` (every sustained target is answered on ``leg_lengths`` with its stamp, and the node's
own "commands published" equals its "targets received"), and the resident memory of each node may
grow by at most 10 MB. Latency percentiles of target -> ``leg_lengths`` and target ->
``estimated_pose`` are recorded (printed, and attached to the test report as properties), not
asserted: the four Python nodes and this probe share two cores. Then a 10 kHz burst for 5 s:
every node stays up, memory stays bounded, and the loop answers a target afterwards.

The probe in this process publishes from its own thread and receives with rclpy's events executor
and raw (undecoded) messages, reading only the stamp, so that it keeps up with the nodes.
"""

from __future__ import annotations

import json
import math
import struct
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.qos import QoSProfile
from ros_helpers import (
    NODE_NAMES,
    NodeProcess,
    isolated_domain,
    node_arguments,
    node_processes,
    resident_memory,
    ros_context,
    target_pose,
)
from sensor_msgs.msg import JointState

from fsp_ros.core.platform import Platform

RATE = 1000.0  # Hz
DURATION = 60.0  # s
WARM_UP = 3.0  # s at RATE before memory is first measured
BURST_RATE = 10_000.0  # Hz
BURST = 5.0  # s
MAX_GROWTH = 10 * 2**20  # bytes, sustained run
MAX_BURST_GROWTH = 50 * 2**20  # bytes, burst
STARTUP_TIMEOUT = 60.0


def stamp_of_raw(data: bytes) -> int:
    """Header stamp (ns) of a serialised message that starts with std_msgs/Header (CDR)."""
    little = data[1] & 1
    sec, nanosec = struct.unpack_from("<iI" if little else ">iI", data, 4)
    return sec * 1_000_000_000 + nanosec


class Arrivals:
    """Stamps and arrival times (ns, system clock) of one topic."""

    def __init__(self) -> None:
        self.stamps: list[int] = []
        self.arrived: list[int] = []

    def __call__(self, data: bytes) -> None:
        self.arrived.append(time.time_ns())
        self.stamps.append(stamp_of_raw(data))

    def latencies_ms(self, sent: set[int]) -> np.ndarray:
        return np.array([(a - s) * 1e-6 for s, a in zip(self.stamps, self.arrived, strict=False) if s in sent])


class Streamer:
    """Publishes valid targets at a fixed rate from its own thread; stamps are send times (ns)."""

    def __init__(self, node: rclpy.node.Node, home_height: float) -> None:
        self.publisher = node.create_publisher(PoseStamped, "target_pose", QoSProfile(depth=10))
        self.home_height = home_height
        self.sent: list[int] = []

    def run(self, rate: float, seconds: float) -> list[int]:
        """Publish for ``seconds`` at ``rate``; returns this run's stamps."""
        period = 1.0 / rate
        start = time.perf_counter()
        count = int(rate * seconds)
        stamps = []
        for index in range(count):
            delay = start + index * period - time.perf_counter()
            if delay > 0:
                time.sleep(delay)  # late wake-ups are caught up: the schedule is absolute
            now = time.time_ns()
            stamp = rclpy.time.Time(nanoseconds=now).to_msg()
            self.publisher.publish(target_pose(self.home_height, 2 * math.pi * index / 2000.0, stamp))
            stamps.append(now)
        self.sent.extend(stamps)
        return stamps


def percentiles(values: np.ndarray) -> dict[str, float]:
    if values.size == 0:
        return {"count": 0}
    p50, p90, p99 = np.percentile(values, [50, 90, 99])
    return {"count": int(values.size), "p50_ms": p50, "p90_ms": p90, "p99_ms": p99, "max_ms": float(values.max())}


def memory(nodes: list[NodeProcess]) -> dict[str, int]:
    return {node.name: resident_memory(node.pid) for node in nodes}


def test_sustained_1khz_then_10khz_burst(
    tmp_path: Path, fk_model_file: Path, platform: Platform, record_property: pytest.RecordProperty
) -> None:
    with isolated_domain() as domain, ros_context(domain) as context:
        probe = rclpy.create_node("load_probe", context=context)
        executor = EventsExecutor(context=context)
        executor.add_node(probe)
        commands, estimates = Arrivals(), Arrivals()
        deep = QoSProfile(depth=10_000)
        probe.create_subscription(JointState, "leg_lengths", commands, deep, raw=True)
        probe.create_subscription(PoseStamped, "estimated_pose", estimates, deep, raw=True)
        statuses: dict[str, object] = {}
        probe.create_subscription(
            DiagnosticArray, "/diagnostics",
            lambda array: statuses.update({status.name: status for status in array.status}), deep,
        )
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
                streamer.run(RATE, WARM_UP)
                before = memory(nodes)
                sustained = streamer.run(RATE, DURATION)
                time.sleep(1.0)  # the last commands arrive
                after = memory(nodes)
                alive_after_sustained = [node.name for node in nodes if node.running()]

                burst_started = time.perf_counter()
                burst = streamer.run(BURST_RATE, BURST)
                burst_rate = len(burst) / (time.perf_counter() - burst_started)
                time.sleep(2.0)
                after_burst = memory(nodes) if all(node.running() for node in nodes) else {}
                alive_after_burst = [node.name for node in nodes if node.running()]
                probe_target = streamer.run(10.0, 1.0)
                time.sleep(1.0)
                ik_status = statuses.get("/ik_node")
        finally:
            spinning.clear()
            if spinner.is_alive():
                spinner.join(timeout=5.0)
            executor.shutdown(timeout_sec=1.0)
            probe.destroy_node()

    sent_sustained = set(sustained)
    answered = set(commands.stamps)
    command_latency = percentiles(commands.latencies_ms(sent_sustained))
    loop_latency = percentiles(estimates.latencies_ms(sent_sustained))
    ik_values = {item.key: item.value for item in ik_status.values} if ik_status is not None else {}
    facts = {
        "targets sent (warm-up + sustained + burst + probe)": len(streamer.sent),
        "sustained targets sent": len(sustained),
        "sustained targets answered (leg_lengths)": len(sent_sustained & answered),
        "sustained delivery (answered / sent)": len(sent_sustained & answered) / max(len(sustained), 1),
        "burst targets sent": len(burst),
        "burst rate achieved (Hz)": burst_rate,
        "burst targets answered": len(set(burst) & answered),
        "ik_node targets received": ik_values.get("targets received"),
        "ik_node commands published": ik_values.get("commands published"),
        "target -> leg_lengths": command_latency,
        "target -> estimated_pose": loop_latency,
        "RSS before (MiB)": {k: v / 2**20 for k, v in before.items()},
        "RSS growth sustained (MiB)": {k: (after[k] - before[k]) / 2**20 for k in before},
        "RSS growth burst (MiB)": {k: (after_burst[k] - after[k]) / 2**20 for k in after_burst},
    }
    print(json.dumps(facts, indent=1, default=float))
    (tmp_path / "sustained.json").write_text(json.dumps(facts, indent=1, default=float))
    for key in ("target -> leg_lengths", "target -> estimated_pose"):
        record_property(key, json.dumps(facts[key], default=float))

    problems = []
    if alive_after_sustained != list(NODE_NAMES) or alive_after_burst != list(NODE_NAMES):
        problems.append(f"nodes died: after the sustained run {alive_after_sustained}, after the burst {alive_after_burst}")
    received, published = facts["ik_node targets received"], facts["ik_node commands published"]
    if len(sent_sustained & answered) != len(sustained):
        problems.append(f"ik_node answered {len(sent_sustained & answered)} of {len(sustained)} sustained targets")
    if received is None or int(received) == 0:
        problems.append("ik_node reported no targets received on /diagnostics")
    elif int(published) != int(received):
        problems.append(f"ik_node received {received} valid targets but published {published} commands")
    for name in before:
        if after[name] - before[name] > MAX_GROWTH:
            problems.append(f"{name} grew {(after[name] - before[name]) / 2**20:.1f} MiB in {DURATION:.0f} s")
        if name in after_burst and after_burst[name] - after[name] > MAX_BURST_GROWTH:
            problems.append(f"{name} grew {(after_burst[name] - after[name]) / 2**20:.1f} MiB in the burst")
    if not set(probe_target) & answered:
        problems.append("the loop did not answer a target after the burst")
    assert not problems, f"{problems}\nmeasured: {json.dumps(facts, default=float)}"
