"""``platform_description``: one platform model published by the controller, followed by the others.

- :class:`DescriptionPublisher` (``ik_node``): publishes the model (std_msgs/String, the YAML of
  :class:`~fsp_ros.core.description.Description`, transient-local so a late joiner gets the last
  one) at start-up and again on every accepted change that alters it.
- :class:`DescriptionFollower` (``fk_node``, ``saturation_monitor``, ``platform_visualizer``): with
  ``platform_source`` ``topic`` (the default) it adopts each published model by setting its own
  platform parameters (one atomic change, validated as any other), so ``ros2 param get`` shows
  the model in use; with ``parameters`` it keeps its own. Either way its status reports the digest
  in use and is WARN while that differs from the published one.

Only the node ``platform_source_node`` (default ``ik_node`` in the follower's namespace) is followed.
rclpy does not say which publisher sent a message, so the follower reads the ROS graph instead: a
description counts only if, when it arrives and again at least :data:`SETTLE` seconds later, the
topic has exactly one publisher and it is that node. While any other publisher (or one whose node
is not yet known) is in the graph nothing is read or adopted, and the status is WARN with its
name; once it has gone the follower subscribes afresh, so that the source's last description
(transient local) is delivered again. ``ik_node`` warns about a second publisher as well.
"""

from __future__ import annotations

import re
import time
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from fsp_ros.core.description import Description, model_digest
from fsp_ros.core.errors import ConfigError
from fsp_ros.core.monitor import Level
from fsp_ros.core.platform import Platform
from fsp_ros.nodes import status_keys
from fsp_ros.nodes.messages import Rejected, bounded
from fsp_ros.nodes.node import MAX_TEXT, FspNode
from fsp_ros.nodes.parameters import ParameterSpec

TOPIC = "platform_description"
#: Reliable, transient-local, the last description kept (as robot_description is published).
QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
PLATFORM_SOURCES = ("topic", "parameters")
PLATFORM_SOURCE_SPEC = ParameterSpec(
    "platform_source", "topic",
    f"where the platform model comes from: topic (follow {TOPIC}, published by ik_node) or parameters "
    "(this node's own platform parameters)",
    read_only=True, choices=PLATFORM_SOURCES,
)
PLATFORM_SOURCE_NODE_SPEC = ParameterSpec(
    "platform_source_node", "ik_node",
    f"the node whose {TOPIC} is followed: a name relative to this node's namespace (ik_node) or "
    f"absolute (/robot/ik_node); while any other node also publishes {TOPIC}, nothing is adopted "
    "and the status is WARN",
    read_only=True,
)
#: The parameters of every follower.
PLATFORM_SOURCE_SPECS = (PLATFORM_SOURCE_SPEC, PLATFORM_SOURCE_NODE_SPEC)
#: Period of the follower's look at the publishers of the topic in the ROS graph (s).
GRAPH_PERIOD = 0.05
#: Least time between a description's arrival and its adoption, the graph showing only the source
#: at both (s): longer than discovery takes to list a publisher whose first message arrived with it.
SETTLE = 0.1
#: A node name, relative or absolute: tokens of letters, digits and underscores, not starting with a digit.
_NODE_NAME = re.compile(r"/?(?:[A-Za-z_][A-Za-z0-9_]*/)*[A-Za-z_][A-Za-z0-9_]*")


def source_node_name(name: str, namespace: str) -> str:
    """The fully qualified name of ``platform_source_node`` ``name`` for a node in ``namespace``;
    :class:`ConfigError` for a name that is no node name."""
    if not _NODE_NAME.fullmatch(name):
        raise ConfigError(f"{PLATFORM_SOURCE_NODE_SPEC.name} must be a node name such as ik_node or /robot/ik_node, "
                          f"got {bounded(repr(name), 80)}")
    return name if name.startswith("/") else f"{namespace.rstrip('/')}/{name}"


def publisher_names(node: FspNode[Any], topic: str) -> list[str | None]:
    """Fully qualified node name of every publisher of ``topic`` in the graph; None for one whose
    node is not known (yet)."""
    names: list[str | None] = []
    for endpoint in node.get_publishers_info_by_topic(topic):
        known = not endpoint.node_name.startswith("_NODE_") and not endpoint.node_namespace.startswith("_NODE_")
        names.append(f"{endpoint.node_namespace.rstrip('/')}/{endpoint.node_name}" if known else None)
    return names


def others_than(names: list[str | None], source: str) -> list[str | None]:
    """``names`` without one ``source``: the other publishers (a second one of the source's name among them)."""
    others = list(names)
    if source in others:
        others.remove(source)
    return others


def listed(names: list[str | None]) -> str:
    """Names of publishers for a status: each once, with a count when it publishes more than once."""
    shown = [name or "a node not yet known" for name in names]
    text = ", ".join(f"{name} (x{shown.count(name)})" if shown.count(name) > 1 else name
                     for name in dict.fromkeys(shown))
    return bounded(text, MAX_TEXT // 2)


def _platform_of(node: FspNode[Any]) -> Platform:
    platform: Platform = node.config.platform
    return platform


class DescriptionPublisher:
    """Publishes the platform model of ``node.config.platform`` whenever it changes."""

    def __init__(self, node: FspNode[Any]) -> None:
        self.node = node
        self.publisher = node.create_publisher(String, TOPIC, QOS)
        self.published: Description | None = None
        self.publications = 0
        node.config_listeners.append(lambda config: self.publish(config.platform))
        node.status_filters.append(self.status)
        self.publish(_platform_of(node))

    def publish(self, platform: Platform) -> None:
        """Publish ``platform`` unless it is the model already published."""
        if self.published is not None and self.published.digest == model_digest(platform):
            return
        self.published = Description.of(platform)
        self.publisher.publish(String(data=self.published.text))
        self.publications += 1
        self.node.get_logger().info(f"{TOPIC} published: model digest {self.published.digest[:12]}")

    def others(self) -> list[str | None]:
        """The publishers of the topic besides this one (one of this node's name beyond the first counts)."""
        if self.node.count_publishers(self.publisher.topic_name) <= 1:  # this one alone: no names to look up
            return []
        return others_than(publisher_names(self.node, self.publisher.topic_name), self.node.get_fully_qualified_name())

    def status(self, level: Level, message: str, values: dict[str, Any]) -> tuple[Level, str, dict[str, Any]]:
        """The node's status with the published digest and the number of publications; WARN (from
        OK) while another node publishes the topic too."""
        assert self.published is not None
        values = {**values, status_keys.PLATFORM_DIGEST_PUBLISHED: self.published.digest,
                  status_keys.DESCRIPTION_PUBLICATIONS: self.publications}
        others = self.others()
        if not others:
            return level, message, values
        values[status_keys.DESCRIPTION_OTHER_PUBLISHERS] = listed(others)
        note = f"another node publishes {TOPIC}: {listed(others)} (followers ignore the topic while it does)"
        if level == Level.OK:
            return Level.WARN, note, values
        return level, f"{message}; {note}", values


class DescriptionFollower:
    """Follows ``platform_description`` for ``node`` (which declares :data:`PLATFORM_SOURCE_SPECS`)."""

    def __init__(self, node: FspNode[Any]) -> None:
        self.node = node
        self.source = str(node.get_parameter(PLATFORM_SOURCE_SPEC.name).value)
        self.source_node = source_node_name(str(node.get_parameter(PLATFORM_SOURCE_NODE_SPEC.name).value),
                                            node.get_namespace())
        self.published: Description | None = None  # the last description of the source node
        self.adoptions = 0
        self.pending: tuple[Description, float] | None = None  # received from a clean graph, monotonic time (s)
        self.publishers: list[str | None] = []  # the graph at the last look
        self.resubscribe = False  # a description was not read because of another publisher
        self.subscription = node.create_subscription(String, TOPIC, self.on_description, QOS)
        self.topic = self.subscription.topic_name
        # steady time: the graph is looked at also while a simulated clock stands still
        node.create_timer(GRAPH_PERIOD, self.review, clock=Clock(clock_type=ClockType.STEADY_TIME))
        node.status_filters.append(self.status)

    @property
    def digest(self) -> str:
        """Digest of the model the node uses now."""
        return model_digest(_platform_of(self.node))

    @property
    def clean(self) -> bool:
        """Whether the graph, at the last look, had exactly one publisher of the topic: the source."""
        return self.publishers == [self.source_node]

    @property
    def others(self) -> list[str | None]:
        """The publishers at the last look besides the source node (a second one of its name counts)."""
        return others_than(self.publishers, self.source_node)

    def on_description(self, message: String) -> None:
        """Keep a valid description of the source node for :meth:`review` to adopt (count an invalid
        one, or one sent while another node publishes the topic, and do not read it)."""
        self.publishers = publisher_names(self.node, self.topic)
        if not self.clean:
            self.pending = None
            self.resubscribe = True
            if self.others and None not in self.others:
                self.node.reject(TOPIC, Rejected(
                    "other_publisher",
                    f"{listed(self.others)} also publishes {TOPIC}: only {self.source_node} is followed",
                ))
            return
        try:
            description = Description.parse(message.data)
        except ConfigError as error:
            self.node.reject(TOPIC, Rejected("description", str(error)))
            return
        self.pending = (description, time.monotonic())
        self.review()

    def review(self) -> None:
        """Look at the graph; adopt the pending description once :data:`SETTLE` has passed with only
        the source publishing, drop it if another publisher appeared, and subscribe afresh once one
        that kept a description from being read has gone."""
        self.publishers = publisher_names(self.node, self.topic)
        if not self.clean:
            if self.pending is not None:
                self.pending = None
                self.resubscribe = True
            return
        if self.resubscribe:
            self.resubscribe = False
            self.node.destroy_subscription(self.subscription)
            self.subscription = self.node.create_subscription(String, TOPIC, self.on_description, QOS)
            return
        if self.pending is None or time.monotonic() - self.pending[1] < SETTLE:
            return
        description, _ = self.pending
        self.pending = None
        self.published = description
        if self.source == "topic" and description.digest != self.digest:
            self.adopt(description)

    def adopt(self, description: Description) -> None:
        """Set the node's platform parameters that differ from the published model (one validated change)."""
        current = self.node.parameter_values()
        parameters = [
            Parameter(name, value=value)
            for name, value in description.platform.to_parameters().items() if current.get(name) != value
        ]
        result = self.node.set_parameters_atomically(parameters)
        if result.successful:
            self.adoptions += 1
            self.node.get_logger().info(f"adopted {TOPIC}: model digest {description.digest[:12]}")
        else:
            self.node.warn_throttled(f"{TOPIC}/adopt", f"cannot adopt {TOPIC} {description.digest[:12]}: {result.reason}")

    def status(self, level: Level, message: str, values: dict[str, Any]) -> tuple[Level, str, dict[str, Any]]:
        """The node's status with the digests in use and published; WARN (from OK) while they differ
        or while another node publishes the topic."""
        digest = self.digest
        values = {**values, status_keys.PLATFORM_SOURCE: self.source, status_keys.PLATFORM_SOURCE_NODE: self.source_node,
                  status_keys.PLATFORM_DIGEST: digest, status_keys.DESCRIPTION_ADOPTIONS: self.adoptions}
        notes = []
        others = self.others
        if others:
            values[status_keys.DESCRIPTION_OTHER_PUBLISHERS] = listed(others)
            twin = " (a second node of that name)" if self.source_node in others else ""
            notes.append(f"another node publishes {TOPIC}: {listed(others)}{twin} (only {self.source_node} is "
                         "followed; nothing is adopted while it publishes)")
        if self.published is None:
            values[status_keys.DESCRIPTION_DIGEST] = "none received"
        else:
            values[status_keys.DESCRIPTION_DIGEST] = self.published.digest
            if self.published.digest != digest:
                notes.append(f"platform model {digest[:12]} differs from the published {TOPIC} {self.published.digest[:12]}")
        if not notes:
            return level, message, values
        note = "; ".join(notes)
        if level == Level.OK:
            return Level.WARN, note, values
        return level, f"{message}; {note}", values
