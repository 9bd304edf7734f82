"""Helpers of the ROS tests: isolated DDS domains, in-process executors and node processes.

- :func:`ros_context`: one rclpy Context on a domain of its own (``domain_coordinator``), discovery
  limited to this host.
- :func:`spin_until`: spin an executor until a condition holds, with a timeout.
- :class:`~fsp_ros.tools.processes.NodeProcess` (the package's one launcher): a node started from
  the colcon install (``install/fsp_ros/lib/fsp_ros``, built by ``make build``) in its own process.
- :class:`Probe`: the test's own node talking to node processes (inputs, outputs, statuses).
- :func:`socket_summary`: what sockets a process holds, read from ``/proc``.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from domain_coordinator import domain_id
from geometry_msgs.msg import PoseStamped
from rclpy.context import Context
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.qos import QoSProfile, qos_profile_sensor_data

from fsp_ros.core.platform import default_config_path
from fsp_ros.nodes import NODE_EXECUTABLES
from fsp_ros.tools.benchmarks.ros_pipeline import probe_context as ros_context
from fsp_ros.tools.processes import NodeProcess, find_install_prefix

REPOSITORY = Path(__file__).resolve().parents[2]
INSTALL = REPOSITORY / "install"
NODE_NAMES = NODE_EXECUTABLES
#: File name of the shipped Fast DDS profile for crash recovery on one host.
LOOPBACK_PROFILE = "fastdds_loopback_udp.xml"


def loopback_profile_active() -> bool:
    """Whether this process runs with the shipped loopback profile (UDP on 127.0.0.1 only)."""
    return Path(os.environ.get("FASTRTPS_DEFAULT_PROFILES_FILE", "")).name == LOOPBACK_PROFILE


def discovery_range() -> str:
    """LOCALHOST; under the loopback profile SYSTEM_DEFAULT, as the profile keeps discovery on
    127.0.0.1 itself and LOCALHOST would make rmw_fastrtps add the shared-memory transport back."""
    return "SYSTEM_DEFAULT" if loopback_profile_active() else "LOCALHOST"


@contextlib.contextmanager
def isolated_domain() -> Iterator[int]:
    """A ROS_DOMAIN_ID no other test process uses, with localhost-only discovery in this process."""
    previous = {name: os.environ.get(name) for name in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")}
    with domain_id() as domain:
        os.environ["ROS_DOMAIN_ID"] = str(domain)
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = discovery_range()
        try:
            yield domain
        finally:
            for name, value in previous.items():
                if value is None:
                    os.environ.pop(name, None)
                else:
                    os.environ[name] = value


def spin_until(executor: Executor, condition: Callable[[], bool], timeout: float, step: float = 0.01) -> bool:
    """Spin ``executor`` until ``condition()`` is true or ``timeout`` s pass; the final condition."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            return condition()
        executor.spin_once(timeout_sec=step)
    return True


def spin_for(executor: Executor, seconds: float, step: float = 0.01) -> None:
    """Spin ``executor`` for ``seconds``."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=step)


def shipped_parameters_file() -> Path:
    """The parameters YAML of the install (what ``ros2 run ... --params-file`` would be given)."""
    return default_config_path(find_install_prefix())


def node_arguments(node: str, workdir: Path, **parameters: object) -> list[str]:
    """``--params-file`` of the install, then an overlay file with ``parameters`` for ``node``.

    An overlay file, not ``-p``: values in the shipped file's ``/**/<node>`` section are more
    specific than a ``-p`` override and would win over it.
    """
    result = ["--params-file", str(shipped_parameters_file())]
    if parameters:
        overlay = workdir / f"{node}_overrides.yaml"
        lines = [f"/**/{node}:", "  ros__parameters:"]
        lines += [
            f"    {name}: {json.dumps(str(value) if isinstance(value, Path) else value)}"
            for name, value in parameters.items()
        ]
        overlay.write_text("\n".join(lines) + "\n")
        result += ["--params-file", str(overlay)]
    return result


@contextlib.contextmanager
def node_processes(*nodes: NodeProcess) -> Iterator[tuple[NodeProcess, ...]]:
    """Start ``nodes``; on exit stop whichever still run (the processes this test started)."""
    try:
        for node in nodes:
            node.start()
        yield nodes
    finally:
        for node in nodes:
            if node.running():
                node.stop(signal.SIGINT, timeout=5.0)


def resident_memory(pid: int) -> int:
    """Resident set size of a process, bytes (``VmRSS`` of ``/proc/<pid>/status``)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) * 1024
    raise AssertionError(f"no VmRSS for process {pid}")


@dataclass(frozen=True)
class SocketEntry:
    """One socket of a process: table (tcp, udp, unix, ...), local port (inet), listening flag."""

    table: str
    port: int | None
    listening: bool
    path: str = ""


#: Tables of /proc/<pid>/net whose rows have the inode in column 9 (inet sockets).
INET_TABLES = ("tcp", "tcp6", "udp", "udp6", "udplite", "udplite6", "raw", "raw6", "icmp", "icmp6")
#: TCP state of a listening socket in /proc/net/tcp.
TCP_LISTEN = "0A"
#: Flag of a listening (accepting) unix socket in /proc/net/unix.
UNIX_ACCEPTING = 0x10000


def socket_summary(pid: int) -> list[SocketEntry]:
    """Every socket the process holds, classified through the tables of its network namespace."""
    inodes = set()
    for descriptor in Path(f"/proc/{pid}/fd").iterdir():
        with contextlib.suppress(OSError):
            target = os.readlink(descriptor)
            if target.startswith("socket:["):
                inodes.add(target[len("socket:["):-1])
    found: dict[str, SocketEntry] = {}
    net = Path(f"/proc/{pid}/net")
    for table in INET_TABLES:
        path = net / table
        if not path.exists():
            continue
        for row in path.read_text().splitlines()[1:]:
            columns = row.split()
            if len(columns) > 9 and columns[9] in inodes:
                port = int(columns[1].rsplit(":", 1)[1], 16)
                listening = table.startswith("tcp") and columns[3] == TCP_LISTEN
                found[columns[9]] = SocketEntry(table, port, listening)
    for row in (net / "unix").read_text().splitlines()[1:]:
        columns = row.split()
        if len(columns) >= 7 and columns[6] in inodes:
            accepting = bool(int(columns[3], 16) & UNIX_ACCEPTING)
            found[columns[6]] = SocketEntry("unix", None, accepting, columns[7] if len(columns) > 7 else "")
    for table in ("packet", "netlink"):
        path = net / table
        if path.exists():
            for row in path.read_text().splitlines()[1:]:
                columns = row.split()
                if columns and columns[-1] in inodes:
                    found[columns[-1]] = SocketEntry(table, None, False)
    # Unnamed unix sockets (socketpair) may be missing from the tables: count them as such.
    unlisted = [SocketEntry("unlisted", None, False) for inode in inodes if inode not in found]
    return [*found.values(), *unlisted]


#: Fast DDS also binds one UDP port per process from 7000 up, the first free one on the host
#: (shared by every domain, so its number depends on what else runs).
FAST_DDS_HOST_PORTS = range(7000, 7400)


def port_classes(entries: list[SocketEntry], domain: int) -> set[tuple[str, str]]:
    """(table, class) of each socket: inet ports as ``dds`` (the domain's RTPS ports), ``host``
    (:data:`FAST_DDS_HOST_PORTS`), ``ephemeral``, or the port number; others ``-``."""
    low, high = (int(value) for value in Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split())
    classes = set()
    for entry in entries:
        if entry.port is None:
            label = "-"
        elif 7400 + 250 * domain <= entry.port < 7400 + 250 * (domain + 1):
            label = "dds"
        elif entry.port in FAST_DDS_HOST_PORTS:
            label = "host"
        elif low <= entry.port <= high:
            label = "ephemeral"
        else:
            label = str(entry.port)
        classes.add((entry.table, label))
    return classes


def target_pose(platform_home_height: float, phase: float, stamp: Any, frame_id: str = "fsp_base") -> PoseStamped:
    """A valid target near home that moves with ``phase`` (rad): ±5 mm, ±1 deg."""
    message = PoseStamped()
    message.header.stamp = stamp
    message.header.frame_id = frame_id
    position = message.pose.position
    position.x, position.y = 0.005 * math.sin(phase), 0.005 * math.cos(phase)
    position.z = platform_home_height + 0.002 * math.sin(2 * phase)
    half_angle = 0.5 * math.radians(1.0) * math.sin(phase)
    message.pose.orientation.x = math.sin(half_angle)
    message.pose.orientation.w = math.cos(half_angle)
    return message


@dataclass
class Received:
    """Messages of one topic with their arrival times (``time.monotonic()``)."""

    times: list[float] = field(default_factory=list)
    messages: list[Any] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.times)

    def after(self, moment: float) -> list[Any]:
        """Messages (or, if not kept, arrival times) that arrived after ``moment``."""
        if len(self.messages) != len(self.times):
            return [time_ for time_ in self.times if time_ > moment]
        return [message for time_, message in zip(self.times, self.messages, strict=False) if time_ > moment]


class Probe:
    """The test's own node on the nodes' domain: publishes inputs, records outputs and statuses."""

    def __init__(self, context: Context, name: str = "probe") -> None:
        self.node = rclpy.create_node(name, context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.statuses: dict[str, list[tuple[float, DiagnosticStatus]]] = {}
        # (publisher's stamp, s of the system clock, level): when a node said it, however late the probe hears it
        self.stamped_levels: dict[str, list[tuple[float, int]]] = {}
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, QoSProfile(depth=100))

    def _on_diagnostics(self, array: DiagnosticArray) -> None:
        now = time.monotonic()
        stamp = array.header.stamp.sec + array.header.stamp.nanosec * 1e-9
        for status in array.status:
            self.statuses.setdefault(status.name, []).append((now, status))
            self.stamped_levels.setdefault(status.name, []).append((stamp, status.level[0]))

    def record(self, message_type: type, topic: str, best_effort: bool = False, keep: bool = True) -> Received:
        """Subscribe ``topic``; the returned record fills as messages arrive."""
        received = Received()
        qos = qos_profile_sensor_data if best_effort else QoSProfile(depth=1000)

        def store(message: Any) -> None:
            received.times.append(time.monotonic())
            if keep:
                received.messages.append(message)

        self.node.create_subscription(message_type, topic, store, qos)
        return received

    def levels_since(self, name: str, moment: float) -> list[tuple[float, int]]:
        """(arrival time, level) of the statuses named ``name`` that arrived after ``moment``."""
        return [(t, status.level[0]) for t, status in self.statuses.get(name, []) if t > moment]

    def spin_until(self, condition: Callable[[], bool], timeout: float) -> bool:
        return spin_until(self.executor, condition, timeout, step=0.005)

    def spin_for(self, seconds: float) -> None:
        spin_for(self.executor, seconds, step=0.005)

    def wait_for_nodes(self, names: Iterable[str], timeout: float) -> bool:
        wanted = set(names)
        return self.spin_until(lambda: wanted <= set(self.node.get_node_names()), timeout)

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
