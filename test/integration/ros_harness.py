"""Helpers of the ROS tests: isolated DDS domains, in-process executors and node processes.

- :func:`ros_context`: one rclpy Context on a ROS_DOMAIN_ID of its own (``domain_coordinator``);
  :func:`isolated_domain` with :func:`~fsp_ros.tools.ros_context.probe_context` does the same and
  also sets the domain in this process's environment. Discovery is limited to this host.
- :func:`spin_until`: spin an executor until a condition holds, with a timeout (never fixed sleeps).
- :class:`Harness`: the nodes under test and a probe node in this process, spun by one executor.
- :class:`~fsp_ros.tools.processes.NodeProcess` (the package's one launcher): a node started from
  the colcon install (``install/fsp_ros/lib/fsp_ros``, built by ``make build``) in its own process.
- :class:`Probe`: the test's own node talking to node processes (inputs, outputs, statuses).
- :func:`socket_summary`: what sockets a process holds, read from ``/proc``.

The fixtures shared by several test modules are in this folder's ``conftest.py``.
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

import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from domain_coordinator import domain_id
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.srv import SetParameters
from rclpy.context import Context
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, qos_profile_sensor_data

from fsp_ros.core.platform import default_config_path
from fsp_ros.core.rotations import rpy_to_quaternion
from fsp_ros.nodes import NODE_EXECUTABLES
from fsp_ros.tools.processes import NodeProcess, find_install_prefix
from fsp_ros.tools.ros_context import probe_context

REPOSITORY = Path(__file__).resolve().parents[2]
INSTALL = REPOSITORY / "install"
NODE_NAMES = NODE_EXECUTABLES
#: File name of the shipped Fast DDS profile for crash recovery on one host.
LOOPBACK_PROFILE = "fastdds_loopback_udp.xml"
#: Generous wait for anything over DDS (the test machine may be loaded).
WAIT = 30.0


def loopback_profile_active() -> bool:
    """Whether this process runs with the shipped loopback profile (UDP on 127.0.0.1 only)."""
    return Path(os.environ.get("FASTRTPS_DEFAULT_PROFILES_FILE", "")).name == LOOPBACK_PROFILE


def discovery_range() -> str:
    """LOCALHOST; under the loopback profile SYSTEM_DEFAULT, as the profile keeps discovery on
    127.0.0.1 itself and LOCALHOST would make rmw_fastrtps add the shared-memory transport back."""
    return "SYSTEM_DEFAULT" if loopback_profile_active() else "LOCALHOST"


# Every context of this process, and every node process it starts, discovers this host only.
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = discovery_range()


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


@contextlib.contextmanager
def ros_context() -> Iterator[tuple[Context, int]]:
    """A fresh, initialised Context on a ROS_DOMAIN_ID no other test process uses, and that domain."""
    with domain_id() as domain, probe_context(domain) as context:
        yield context, domain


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


def stamp(seconds: float) -> Time:
    """A ``builtin_interfaces/Time`` of ``seconds``."""
    whole = int(np.floor(seconds))
    return Time(sec=whole, nanosec=round((seconds - whole) * 1e9))


def target_message(pose: np.ndarray, seconds: float, frame_id: str = "fsp_base") -> PoseStamped:
    """A PoseStamped of ``[x, y, z, roll, pitch, yaw]`` stamped ``seconds``."""
    message = PoseStamped()
    message.header.stamp = stamp(seconds)
    message.header.frame_id = frame_id
    message.pose.position.x, message.pose.position.y, message.pose.position.z = (float(v) for v in pose[:3])
    qx, qy, qz, qw = (float(v) for v in rpy_to_quaternion(pose[3:]))
    o = message.pose.orientation
    o.x, o.y, o.z, o.w = qx, qy, qz, qw
    return message


def sim_time() -> list[Parameter]:
    """Parameter override that makes a node follow /clock."""
    return [Parameter("use_sim_time", value=True)]


def overrides(**values: Any) -> list[Parameter]:
    """Parameter overrides from keyword arguments (``__`` in a name stands for ``.``)."""
    return [Parameter(name.replace("__", "."), value=value) for name, value in values.items()]


class Harness:
    """The nodes under test and a probe node, spun by one executor."""

    def __init__(self, context: Context) -> None:
        self.context = context
        self.executor = SingleThreadedExecutor(context=context)
        self.probe = rclpy.create_node("probe", context=context)
        self.executor.add_node(self.probe)
        self.nodes: list[Node] = []
        self.subscriptions: dict[str, Any] = {}
        self.diagnostics: dict[str, DiagnosticStatus] = {}
        self.diagnostic_stamps: dict[str, float] = {}  # s, the stamp of the array of each status in diagnostics
        self.diagnostic_updates = 0
        self.collect(DiagnosticArray, "/diagnostics", callback=self._on_diagnostics)

    def add(self, node: Node) -> Node:
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def collect(
        self, message_type: type, topic: str, qos: QoSProfile | int = 10,
        callback: Callable[[Any], None] | None = None,
    ) -> list[Any]:
        """Subscribe the probe; the returned list fills with the messages received."""
        received: list[Any] = []
        self.subscriptions[topic] = self.probe.create_subscription(
            message_type, topic, callback or received.append, qos
        )
        return received

    def publisher(self, message_type: type, topic: str, qos: QoSProfile | int = 10) -> Any:
        return self.probe.create_publisher(message_type, topic, qos)

    def call(self, service_type: type, name: str, request: Any, timeout: float = WAIT) -> Any:
        """Call the service ``name`` from the probe and spin until it answers; the response."""
        client = self.probe.create_client(service_type, name)
        try:
            assert self.spin_until(client.service_is_ready, timeout), f"{name} not served"
            future = client.call_async(request)
            assert self.spin_until(future.done, timeout), f"{name} did not answer"
            return future.result()
        finally:
            self.probe.destroy_client(client)

    def now(self) -> float:
        """The probe's clock (s)."""
        return self.probe.get_clock().now().nanoseconds * 1e-9

    def set_parameter(self, node: str, name: str, value: object) -> float:
        """Set a parameter of node ``/node`` (in any process) over its service; the probe's clock
        when it was accepted (s)."""
        client = self.probe.create_client(SetParameters, f"/{node}/set_parameters")
        assert self.spin_until(client.service_is_ready)
        future = client.call_async(SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()]))
        assert self.spin_until(future.done)
        result = future.result().results[0]
        assert result.successful, result.reason
        return self.now()

    def spin_until(self, condition: Callable[[], bool], timeout: float = WAIT) -> bool:
        """Spin until ``condition()`` holds; False on timeout."""
        return spin_until(self.executor, condition, timeout)

    def wait_connected(self, *endpoints: Any, timeout: float = WAIT) -> None:
        """Wait until every probe publisher has a subscriber and every probe subscription (given
        by topic name) a publisher."""
        def count(endpoint: Any) -> int:
            if isinstance(endpoint, str):
                return self.subscriptions[endpoint].get_publisher_count()
            return endpoint.get_subscription_count()

        assert self.spin_until(lambda: all(count(e) > 0 for e in endpoints), timeout), "DDS endpoints did not match"

    def _on_diagnostics(self, array: DiagnosticArray) -> None:
        self.diagnostic_updates += 1
        stamp = array.header.stamp.sec + array.header.stamp.nanosec * 1e-9
        for status in array.status:
            self.diagnostics[status.name] = status
            self.diagnostic_stamps[status.name] = stamp

    def fresh_status(self, name: str, condition: Callable[[DiagnosticStatus], bool] = lambda _: True,
                     timeout: float = WAIT) -> DiagnosticStatus:
        """The first status ``name`` published from now on that satisfies ``condition``: judged by its
        stamp, as one published earlier may still be queued (on a loaded machine it often is)."""
        since = self.now()
        self.diagnostics.pop(name, None)
        found = self.spin_until(lambda: name in self.diagnostics and self.diagnostic_stamps[name] >= since
                                and condition(self.diagnostics[name]), timeout)
        assert found, f"no status {name!r} satisfying the condition; last: {self.diagnostics.get(name)}"
        return self.diagnostics[name]

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        for node in self.nodes:
            node.destroy_node()
        self.probe.destroy_node()


@contextlib.contextmanager
def harness() -> Iterator[Harness]:
    """A Harness on a fresh context and domain."""
    with ros_context() as (context, _):
        rig = Harness(context)
        try:
            yield rig
        finally:
            rig.close()


def status_values(status: DiagnosticStatus) -> dict[str, str]:
    return {item.key: item.value for item in status.values}


def level(status: DiagnosticStatus) -> int:
    return status.level[0] if isinstance(status.level, bytes) else int(status.level)


def shipped_parameters_file() -> Path:
    """The parameters YAML of the install (what ``ros2 run ... --params-file`` would be given)."""
    return default_config_path(find_install_prefix())


def node_arguments(node: str, workdir: Path, **parameters: object) -> list[str]:
    """``--params-file`` of the install, then an overlay file with ``parameters`` for ``node``.

    An overlay file, not ``-p``: values in the shipped file's ``/**/<node>`` section are more
    specific than a ``-p`` override and would win over it.
    """
    return overlaid_arguments(shipped_parameters_file(), node, workdir, parameters)


def overlaid_arguments(parameters_file: Path, node: str, workdir: Path, parameters: dict[str, object]) -> list[str]:
    """``--params-file parameters_file``, then an overlay file with ``parameters`` for ``node``
    (see :func:`node_arguments`; this one for an install other than the source tree's)."""
    result = ["--params-file", str(parameters_file)]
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
