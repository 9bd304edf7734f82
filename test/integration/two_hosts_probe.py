"""The probe of ``test_two_hosts``: run inside one host's network namespace, it records what reaches it.

Usage: ``python two_hosts_probe.py <node name> <record.jsonl> <stop file> <topic> [<topic> ...]``. It subscribes
``/diagnostics`` and the topics named (of :data:`TOPIC_TYPES`) and appends one JSON line per status
as it arrives (flushed, so the test can follow it live): ``{"kind": "status", "received": s,
"stamp": s, "name", "level", "message", "withheld", "ticks_missed", "commands_published"}``
(``received`` is ``time.time()`` here, ``stamp`` the publisher's, both s; ``withheld`` the node's
``outputs_withheld_total``; ``ticks_missed`` ik_node's ``ticks_missed_percent`` (%) and
``commands_published`` its count of leg_lengths commands, 0 for other nodes). Once the
stop file exists (or after :data:`LIFETIME` s) it appends one ``{"kind": "topics", ...}`` line
with, per topic, every arrival time (s), the count of messages holding a non-finite number, the
leg commands (``leg_lengths``: stamp, six lengths in m) and the leg colours of the markers
(``platform_markers``: stamp, six RGBA), then exits 0.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path
from typing import Any, TextIO

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.executors import ExternalShutdownException
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

#: Topics the probe can record, with their message types.
TOPIC_TYPES: dict[str, type] = {"leg_lengths": JointState, "estimated_pose": PoseStamped,
                                "platform_markers": MarkerArray}
#: The probe exits on its own after this long (s), whatever the test does.
LIFETIME = 180.0
#: Longest wait of one spin (s): how often the stop file is looked for.
SPIN_PERIOD = 0.05
#: The status value that counts outputs withheld for not being finite.
WITHHELD_KEY = "outputs_withheld_total"
#: ik_node's status value of the share of the last second's ticks that were missed (%).
TICKS_MISSED_KEY = "ticks_missed_percent"
#: ik_node's status value counting the leg_lengths commands it published.
COMMANDS_PUBLISHED_KEY = "commands_published"


def stamp_seconds(header: Any) -> float:
    return float(header.stamp.sec + header.stamp.nanosec * 1e-9)


def all_finite(values: Any) -> bool:
    return all(math.isfinite(value) for value in values)


class Recorder:
    """What reached this host: statuses written at once, the topics kept until the end."""

    def __init__(self, node: Any, record: TextIO, topics: list[str]) -> None:
        self.record = record
        self.arrivals: dict[str, list[float]] = {topic: [] for topic in topics}
        self.non_finite: dict[str, int] = dict.fromkeys(topics, 0)
        self.commands: list[list[float]] = []  # [stamp, six lengths]
        self.leg_colours: list[list[Any]] = []  # [stamp, six RGBA]
        node.create_subscription(DiagnosticArray, "/diagnostics", self.on_diagnostics, QoSProfile(depth=1000))
        for topic in topics:
            qos = qos_profile_sensor_data if topic == "estimated_pose" else QoSProfile(depth=1000)
            node.create_subscription(TOPIC_TYPES[topic], topic, getattr(self, f"on_{topic}"), qos)

    def on_diagnostics(self, array: DiagnosticArray) -> None:
        received = time.time()
        for status in array.status:
            values = {item.key: item.value for item in status.values}
            line = {"kind": "status", "received": received, "stamp": stamp_seconds(array.header),
                    "name": status.name, "level": status.level[0], "message": status.message,
                    "withheld": int(values.get(WITHHELD_KEY, "0")),
                    "ticks_missed": float(values.get(TICKS_MISSED_KEY, "0")),
                    "commands_published": int(values.get(COMMANDS_PUBLISHED_KEY, "0"))}
            self.record.write(json.dumps(line) + "\n")
        self.record.flush()

    def on_leg_lengths(self, message: JointState) -> None:
        self.arrivals["leg_lengths"].append(time.time())
        if not (all_finite(message.position) and all_finite(message.effort)):
            self.non_finite["leg_lengths"] += 1
        self.commands.append([stamp_seconds(message.header), *(float(value) for value in message.position)])

    def on_estimated_pose(self, message: PoseStamped) -> None:
        self.arrivals["estimated_pose"].append(time.time())
        p, o = message.pose.position, message.pose.orientation
        if not all_finite([p.x, p.y, p.z, o.x, o.y, o.z, o.w]):
            self.non_finite["estimated_pose"] += 1

    def on_platform_markers(self, message: MarkerArray) -> None:
        self.arrivals["platform_markers"].append(time.time())
        numbers = [value for marker in message.markers for point in marker.points for value in (point.x, point.y, point.z)]
        if not all_finite(numbers):
            self.non_finite["platform_markers"] += 1
        for marker in message.markers:
            if marker.ns == "legs":  # a line list: two colours (its two ends) per leg
                colours = [[c.r, c.g, c.b, c.a] for c in marker.colors[::2]]
                self.leg_colours.append([stamp_seconds(marker.header), colours])

    def finish(self) -> None:
        line = {"kind": "topics", "arrivals": self.arrivals, "non_finite": self.non_finite,
                "commands": self.commands, "leg_colours": self.leg_colours}
        self.record.write(json.dumps(line) + "\n")
        self.record.flush()


def main(arguments: list[str]) -> int:
    name, record_path, stop_path, topics = arguments[0], Path(arguments[1]), Path(arguments[2]), arguments[3:]
    rclpy.init()
    node = rclpy.create_node(name)
    executor = EventsExecutor()
    executor.add_node(node)
    end = time.monotonic() + LIFETIME
    with record_path.open("a") as record:
        recorder = Recorder(node, record, topics)
        try:
            while not stop_path.exists() and time.monotonic() < end:
                executor.spin_once(timeout_sec=SPIN_PERIOD)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        finally:
            recorder.finish()
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
