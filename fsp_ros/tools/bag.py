"""Record every topic of a run as a ROS 2 MCAP bag (``ros2 bag info/play`` and Foxglove open it).

:class:`BagRecorder` works as ``ros2 bag record --all`` does: a node discovers the topics every
:data:`DISCOVERY_PERIOD` s, subscribes each new one with its publishers' reliability and durability,
and takes the messages serialized (CDR, as the publisher's type support wrote them) straight into
an MCAP file (profile ``ros2``, message encoding ``cdr``). Each type's schema is its ``ros2msg``
definition: the ``.msg`` file of the installed package (``share/<package>/msg/<Type>.msg`` under
``AMENT_PREFIX_PATH`` or this interpreter's prefix, where the ROS wheels put it), followed by the
definitions of the types it uses, each after a line of ``=`` and ``MSG: <package>/<Type>``. Each
channel carries, as rosbag2 writes them, the QoS profiles its publishers offered
(``offered_qos_profiles``, YAML), which ``ros2 bag play`` offers again.

The writer is the ``mcap`` package (the format's reference Python library, pure Python).
"""

from __future__ import annotations

import importlib
import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import yaml
from mcap.writer import CompressionType, Writer
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from fsp_ros.core.errors import FspError

#: Seconds between two looks for new topics.
DISCOVERY_PERIOD = 0.25
#: History depth of the recording subscriptions.
DEPTH = 1000
#: Built-in field types of the ROS 2 interface language (no schema of their own).
PRIMITIVES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32", "uint32",
    "int64", "uint64", "string", "wstring",
})
#: The separator rosbag2 writes between the definitions of a schema.
SEPARATOR = "=" * 80


def share_prefixes() -> list[Path]:
    """Prefixes searched for ``share/<package>``: ``AMENT_PREFIX_PATH``, then this interpreter's prefix."""
    entries = [Path(entry) for entry in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if entry]
    return list(dict.fromkeys([*entries, Path(sys.prefix)]))


def message_file(package: str, name: str, prefixes: list[Path] | None = None) -> Path:
    """The installed ``.msg`` file of ``package/msg/name``; raises :class:`FspError` if there is none."""
    searched = prefixes if prefixes is not None else share_prefixes()
    for prefix in searched:
        path = prefix / "share" / package / "msg" / f"{name}.msg"
        if path.is_file():
            return path
    raise FspError(f"no definition of {package}/msg/{name} under {', '.join(map(str, searched))}")


def field_types(text: str, package: str) -> list[tuple[str, str]]:
    """(package, name) of the non-primitive field types of a ``.msg`` text, in order."""
    found: list[tuple[str, str]] = []
    for line in text.splitlines():
        words = line.split("#", 1)[0].split()
        if len(words) < 2 or "=" in words[1]:
            continue  # blank, comment or constant (constants are primitive)
        base = words[0].split("[", 1)[0].split("<=", 1)[0]
        if base in PRIMITIVES:
            continue
        parts = base.split("/")
        if len(parts) == 1:
            found.append(("std_msgs", "Header") if base == "Header" else (package, base))
        else:
            found.append((parts[0], parts[-1]))
    return found


def message_definition(type_name: str, prefixes: list[Path] | None = None) -> str:
    """The ``ros2msg`` schema text of ``package/msg/Type``: its definition and its dependencies'."""
    package, _, name = type_name.split("/")
    top = message_file(package, name, prefixes).read_text(encoding="utf-8")
    sections: list[str] = []
    seen: set[tuple[str, str]] = set()

    def visit(text: str, owner: str) -> None:
        for dependency in field_types(text, owner):
            if dependency in seen:
                continue
            seen.add(dependency)
            body = message_file(*dependency, prefixes).read_text(encoding="utf-8")
            sections.append(f"{SEPARATOR}\nMSG: {dependency[0]}/{dependency[1]}\n{body}")
            visit(body, dependency[0])

    visit(top, package)
    return "\n".join([top, *sections])


def _duration(nanoseconds: int) -> dict[str, int]:
    seconds, remainder = divmod(int(nanoseconds), 10**9)
    return {"sec": seconds, "nsec": remainder}


def offered_qos_profiles(publishers: Sequence[Any]) -> str:
    """The publishers' QoS profiles (rclpy ``TopicEndpointInfo``) as rosbag2's YAML list."""
    profiles = [
        {
            "history": info.qos_profile.history.name.lower(),
            "depth": int(info.qos_profile.depth),
            "reliability": info.qos_profile.reliability.name.lower(),
            "durability": info.qos_profile.durability.name.lower(),
            "deadline": _duration(info.qos_profile.deadline.nanoseconds),
            "lifespan": _duration(info.qos_profile.lifespan.nanoseconds),
            "liveliness": info.qos_profile.liveliness.name.lower(),
            "liveliness_lease_duration": _duration(info.qos_profile.liveliness_lease_duration.nanoseconds),
            "avoid_ros_namespace_conventions": bool(info.qos_profile.avoid_ros_namespace_conventions),
        }
        for info in publishers
    ]
    return yaml.safe_dump(profiles, sort_keys=False)


def message_class(type_name: str) -> Any:
    """The Python class of ``package/msg/Type``."""
    package, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


@dataclass
class RecordedTopic:
    """One topic of the bag: its type, MCAP channel and message count."""

    type_name: str
    channel: int
    messages: int = 0
    subscription: Any = field(default=None, repr=False)


class BagRecorder:
    """Records every topic ``node`` can see into the MCAP file ``path`` until :meth:`close`."""

    def __init__(self, node: Node, path: str | Path) -> None:
        self.node = node
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.stream: IO[bytes] = open(self.path, "wb")  # noqa: SIM115 - closed by close()
        self.writer = Writer(self.stream, compression=CompressionType.ZSTD)
        self.writer.start(profile="ros2", library="fsp_ros")
        self.schemas: dict[str, int] = {}
        self.topics: dict[str, RecordedTopic] = {}
        self.unrecordable: dict[str, str] = {}  # topic -> why
        self.timer = node.create_timer(DISCOVERY_PERIOD, self.discover)
        self.discover()

    def discover(self) -> None:
        """Subscribe the topics that appeared since the last look."""
        for topic, types in self.node.get_topic_names_and_types():
            if topic in self.topics or topic in self.unrecordable:
                continue
            publishers = self.node.get_publishers_info_by_topic(topic)
            if not publishers:
                continue  # only subscribed so far: nothing to record yet
            if len(types) != 1:
                self.unrecordable[topic] = f"several types: {', '.join(types)}"
                continue
            try:
                self.subscribe(topic, types[0], publishers)
            except (FspError, ImportError, AttributeError) as error:
                self.unrecordable[topic] = str(error)
                self.node.get_logger().warning(f"not recording {topic}: {error}")

    def subscribe(self, topic: str, type_name: str, publishers: list[Any]) -> None:
        schema = self.schemas.get(type_name)
        if schema is None:
            schema = self.writer.register_schema(
                name=type_name, encoding="ros2msg", data=message_definition(type_name).encode("utf-8")
            )
            self.schemas[type_name] = schema
        reliable = all(info.qos_profile.reliability == ReliabilityPolicy.RELIABLE for info in publishers)
        latched = all(info.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for info in publishers)
        qos = QoSProfile(
            depth=DEPTH,
            reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
        )
        channel = self.writer.register_channel(
            topic=topic, message_encoding="cdr", schema_id=schema,
            metadata={"offered_qos_profiles": offered_qos_profiles(publishers)},
        )
        recorded = RecordedTopic(type_name, channel)
        self.topics[topic] = recorded

        def write(data: bytes) -> None:
            now = self.node.get_clock().now().nanoseconds
            self.writer.add_message(channel, log_time=now, data=data, publish_time=now, sequence=recorded.messages)
            recorded.messages += 1

        recorded.subscription = self.node.create_subscription(message_class(type_name), topic, write, qos, raw=True)

    def close(self) -> dict[str, int]:
        """Stop recording and finish the file; the message count of each topic."""
        self.node.destroy_timer(self.timer)
        for recorded in self.topics.values():
            self.node.destroy_subscription(recorded.subscription)
        self.writer.finish()
        self.stream.close()
        return {topic: recorded.messages for topic, recorded in self.topics.items()}
