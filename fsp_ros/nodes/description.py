"""``platform_description``: one platform model published by the controller, followed by the others.

- :class:`DescriptionPublisher` (``ik_node``): publishes the model (std_msgs/String, the YAML of
  :class:`~fsp_ros.core.description.Description`, transient-local so a late joiner gets the last
  one) at start-up and again on every accepted change that alters it.
- :class:`DescriptionFollower` (``fk_node``, ``saturation_monitor``, ``platform_visualizer``): with
  ``platform_source`` ``topic`` (the default) it adopts each published model by setting its own
  platform parameters (one atomic change, validated as any other), so ``ros2 param get`` shows
  the model in use; with ``parameters`` it keeps its own. Either way its status reports the digest
  in use and is WARN while that differs from the published one.
"""

from __future__ import annotations

from typing import Any

from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from fsp_ros.core.description import Description, model_digest
from fsp_ros.core.errors import ConfigError
from fsp_ros.core.monitor import Level
from fsp_ros.core.platform import Platform
from fsp_ros.nodes import status_keys
from fsp_ros.nodes.messages import Rejected
from fsp_ros.nodes.node import FspNode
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

    def status(self, level: Level, message: str, values: dict[str, Any]) -> tuple[Level, str, dict[str, Any]]:
        """The node's status with the published digest and the number of publications."""
        assert self.published is not None
        return level, message, {**values, status_keys.PLATFORM_DIGEST_PUBLISHED: self.published.digest,
                                status_keys.DESCRIPTION_PUBLICATIONS: self.publications}


class DescriptionFollower:
    """Follows ``platform_description`` for ``node`` (which declares :data:`PLATFORM_SOURCE_SPEC`)."""

    def __init__(self, node: FspNode[Any]) -> None:
        self.node = node
        self.source = str(node.get_parameter(PLATFORM_SOURCE_SPEC.name).value)
        self.published: Description | None = None
        self.adoptions = 0
        node.create_subscription(String, TOPIC, self.on_description, QOS)
        node.status_filters.append(self.status)

    @property
    def digest(self) -> str:
        """Digest of the model the node uses now."""
        return model_digest(_platform_of(self.node))

    def on_description(self, message: String) -> None:
        """Keep a valid description (count an invalid one) and adopt it when following the topic."""
        try:
            description = Description.parse(message.data)
        except ConfigError as error:
            self.node.reject(TOPIC, Rejected("description", str(error)))
            return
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
        """The node's status with the digests in use and published; WARN (from OK) while they differ."""
        digest = self.digest
        values = {**values, status_keys.PLATFORM_SOURCE: self.source, status_keys.PLATFORM_DIGEST: digest,
                  status_keys.DESCRIPTION_ADOPTIONS: self.adoptions}
        if self.published is None:
            values[status_keys.DESCRIPTION_DIGEST] = "none received"
            return level, message, values
        values[status_keys.DESCRIPTION_DIGEST] = self.published.digest
        if self.published.digest != digest:
            note = f"platform model {digest[:12]} differs from the published {TOPIC} {self.published.digest[:12]}"
            if level == Level.OK:
                return Level.WARN, note, values
            return level, f"{message}; {note}", values
        return level, message, values
