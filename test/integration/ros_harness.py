"""Helpers for the node tests: one rclpy Context per test on its own ROS_DOMAIN_ID, waits on
conditions (never fixed sleeps), and session fixtures shared by several test modules."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from domain_coordinator import domain_id
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.srv import SetParameters
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile

from fsp_ros.core.platform import Platform, load_platform
from fsp_ros.core.rotations import rpy_to_quaternion
from fsp_ros.learning.dataset import Workspace
from fsp_ros.learning.training import train_lm

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

REPO = Path(__file__).resolve().parents[2]
#: Generous wait for anything over DDS (the test machine may be loaded).
WAIT = 30.0


@contextmanager
def ros_context() -> Iterator[tuple[Context, int]]:
    """A fresh, initialised Context on a ROS_DOMAIN_ID no other test process uses."""
    with domain_id() as domain:
        context = Context()
        rclpy.init(context=context, domain_id=domain)
        try:
            yield context, domain
        finally:
            rclpy.try_shutdown(context=context)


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
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.01)
        return True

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


@contextmanager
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


@pytest.fixture(scope="session")
def colcon_install(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``install/fsp_ros`` of a real ``colcon build`` of a copy of the sources."""
    workspace = tmp_path_factory.mktemp("nodes_ws")
    source = workspace / "src" / "fsp_ros"
    source.mkdir(parents=True)
    for name in ("package.xml", "setup.py", "setup.cfg", "resource", "fsp_ros", "config"):
        origin = REPO / name
        if origin.is_dir():
            shutil.copytree(origin, source / name, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy2(origin, source / name)
    colcon = Path(sys.executable).parent / "colcon"
    result = subprocess.run(
        [str(colcon), "build", "--event-handlers", "console_direct-"],
        cwd=workspace, capture_output=True, text=True, timeout=600,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    return workspace / "install" / "fsp_ros"
