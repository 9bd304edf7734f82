"""``platform_visualizer``: the live platform as RViz / Foxglove markers.

Publishes ``platform_markers`` (visualization_msgs/MarkerArray in ``frame_id``, default
``fsp_base``; each array starts with a DELETEALL) at ``marker_rate``: the base and platform plates
and hinges, the six legs coloured by the saturation monitor's level of each leg (from its
``<monitor>: leg_i`` statuses on ``/diagnostics``; grey when STALE or older than
``stale_timeout``, blue before any), the platform at the estimated pose (``estimated_pose``; home
until one arrives), the target ik_node moves to (``active_target``, latched: only the controller
subscribes to ``target_pose``) and the ``setpoint_pose`` frame, and an arrow per leg of its
axial force (``leg_lengths`` effort, ``force_scale`` m per N). These inputs are subscribed best
effort (reliable and best-effort publishers both match; ``active_target`` reliable and transient
local) with a queue of one that no callback serves: each drawing takes the newest of each, so a
1 kHz input costs nothing in between. The platform model follows
``platform_description`` (see :mod:`fsp_ros.nodes.description`); the geometry is
:mod:`fsp_ros.core.markers`. The poses received are of the tool frame (``frames.tool``, shared with
ik_node and fk_node; ``motion.pivot`` is an alias of its origin).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point, PoseStamped, Vector3
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from fsp_ros.core.frames import Frames, resolve_tool
from fsp_ros.core.markers import frame_axes, leg_colours, platform_scene
from fsp_ros.core.monitor import Level
from fsp_ros.core.motion import origin_poses
from fsp_ros.core.platform import Platform
from fsp_ros.core.rotations import FloatArray
from fsp_ros.nodes import status_keys
from fsp_ros.nodes.description import PLATFORM_SOURCE_SPECS, DescriptionFollower
from fsp_ros.nodes.messages import DEFAULT_QUATERNION_TOLERANCE, Rejected, parse_joint_state, parse_pose
from fsp_ros.nodes.node import FspNode, Reception
from fsp_ros.nodes.parameters import PIVOT_SPEC, TOOL_SPEC, ParameterSpec, platform_specs
from fsp_ros.nodes.runner import run

#: Marker namespaces, in the order they are published.
NAMESPACES = ("base_plate", "platform_plate", "hinges", "legs", "forces", "estimate", "target", "setpoint")
#: Colours (RGBA) of the parts that do not change.
BASE_COLOUR = (0.35, 0.35, 0.4, 0.8)
PLATFORM_COLOUR = (0.75, 0.75, 0.8, 0.8)
HINGE_COLOUR = (0.1, 0.1, 0.1, 1.0)
FORCE_COLOUR = (0.9, 0.3, 0.9, 1.0)
#: Colour of the leg line list as a whole (each vertex carries its own leg's colour).
LEGS_COLOUR = (1.0, 1.0, 1.0, 1.0)
AXIS_COLOURS = ((1.0, 0.0, 0.0, 1.0), (0.0, 1.0, 0.0, 1.0), (0.0, 0.0, 1.0, 1.0))
#: Widths (m): leg and axis lines, hinge spheres, force-arrow shaft.
LEG_WIDTH = 0.004
AXIS_WIDTH = 0.002
HINGE_DIAMETER = 0.008
ARROW_SHAFT = 0.003

#: Level numbers a DiagnosticStatus may carry.
LEVEL_VALUES = frozenset(level.value for level in Level)

SPECS = (
    *platform_specs(),
    *PLATFORM_SOURCE_SPECS,
    TOOL_SPEC,
    PIVOT_SPEC,
    ParameterSpec("frame_id", "fsp_base", "frame of the markers and of the poses they show", read_only=True),
    ParameterSpec("marker_rate", 30.0, "rate of platform_markers (Hz)", read_only=True, bounds=(0.1, 1000.0)),
    ParameterSpec("force_scale", 5e-4, "length of a force arrow per newton of axial force (m/N)", bounds=(0.0, 1.0)),
    ParameterSpec("axis_length", 0.05, "length of the axes of the drawn frames (m)", bounds=(1e-4, 10.0)),
    ParameterSpec(
        "monitor_node", "saturation_monitor",
        "node whose per-leg statuses colour the legs: a name relative to this node's namespace, or absolute (/ns/name)",
    ),
    ParameterSpec(
        "stale_timeout", 2.0, "leg levels older than this are shown as STALE (s)", bounds=(1e-3, 3600.0),
    ),
)


@dataclass(frozen=True)
class VisualizerConfig:
    """Validated settings of the node."""

    platform: Platform
    frame_id: str
    force_scale: float  # m/N
    axis_length: float  # m
    monitor_node: str
    stale_timeout: float  # s
    frames: Frames  # its tool frame: the poses received are of the tool frame


def leg_levels(array: DiagnosticArray, monitor: str) -> dict[int, Level]:
    """Levels of the legs that ``array`` holds statuses ``<monitor>: leg_i`` for (i = 1..6)."""
    prefix = f"{monitor}: leg_"
    levels: dict[int, Level] = {}
    for status in array.status:
        if status.name.startswith(prefix) and status.name[len(prefix):].isdigit():
            leg = int(status.name[len(prefix):])
            raw = status.level[0] if isinstance(status.level, bytes) else int(status.level)
            if 1 <= leg <= 6 and raw in LEVEL_VALUES:
                levels[leg] = Level(raw)
    return levels


def _point(xyz: FloatArray) -> Point:
    return Point(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2]))


def _colour(rgba: tuple[float, float, float, float]) -> ColorRGBA:
    return ColorRGBA(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])


class PlatformVisualizer(FspNode[VisualizerConfig]):
    """Draws the platform at its estimated pose, with the monitor's levels and the leg forces."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("platform_visualizer", SPECS, **kwargs)
        self.estimate: tuple[FloatArray, FloatArray] | None = None  # position, rotation
        self.target: tuple[FloatArray, FloatArray] | None = None
        self.setpoint: tuple[FloatArray, FloatArray] | None = None
        self.forces: FloatArray | None = None
        self.levels: dict[int, Level] = {}
        self.levels_received: Reception | None = None
        self.published = 0
        # Each input's newest message waits in a queue of one, taken when the markers are drawn: the
        # 1 kHz topics of a moving controller cost this node nothing between two drawings.
        newest = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.sampled_inputs: list[tuple[Subscription, Callable[[Any], None]]] = [
            (self.create_sampled_subscription(message_type, topic, newest), handler)
            for message_type, topic, handler in (
                (PoseStamped, "estimated_pose", self.on_estimate),
                (PoseStamped, "setpoint_pose", self.on_setpoint),
                (JointState, "leg_lengths", self.on_leg_lengths),
            )
        ]
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.sampled_inputs.append(
            (self.create_sampled_subscription(PoseStamped, "active_target", latched), self.on_target))
        self.create_subscription(DiagnosticArray, "/diagnostics", self.on_diagnostics, QoSProfile(depth=50))
        self.publisher = self.create_publisher(MarkerArray, "platform_markers", 10)
        self.description = DescriptionFollower(self)
        self.create_timer(1.0 / float(self.get_parameter("marker_rate").value), self.publish_markers)

    def build_config(self, values: dict[str, Any]) -> VisualizerConfig:
        monitor = values["monitor_node"]
        if not monitor.startswith("/"):
            namespace = self.get_namespace().rstrip("/")
            monitor = f"{namespace}/{monitor}"
        return VisualizerConfig(
            Platform.from_parameters(values), values["frame_id"], values["force_scale"], values["axis_length"],
            monitor, values["stale_timeout"], Frames(tool=resolve_tool(values["frames.tool"], values["motion.pivot"])),
        )

    # -- input ------------------------------------------------------------------------------------
    def _pose(self, topic: str, message: PoseStamped) -> tuple[FloatArray, FloatArray] | None:
        pose = parse_pose(message, self.config.frame_id, DEFAULT_QUATERNION_TOLERANCE)
        if isinstance(pose, Rejected):
            self.reject(topic, pose)
            return None
        return pose.position, pose.rotation

    def on_estimate(self, message: PoseStamped) -> None:
        self.estimate = self._pose("estimated_pose", message) or self.estimate

    def on_target(self, message: PoseStamped) -> None:
        self.target = self._pose("active_target", message) or self.target

    def on_setpoint(self, message: PoseStamped) -> None:
        self.setpoint = self._pose("setpoint_pose", message) or self.setpoint

    def on_leg_lengths(self, message: JointState) -> None:
        arrays = parse_joint_state(message, ("effort",))
        if isinstance(arrays, Rejected):
            self.reject("leg_lengths", arrays)
            return
        self.forces = arrays["effort"]

    def on_diagnostics(self, message: DiagnosticArray) -> None:
        levels = leg_levels(message, self.config.monitor_node)
        if levels:
            self.levels = levels
            self.levels_received = self.received_now()

    def current_levels(self) -> dict[int, Level]:
        """The monitor's leg levels; all STALE when the last ones are older than ``stale_timeout``."""
        age = self.age(self.levels_received)
        if age is None:
            return {}
        if age > self.config.stale_timeout:
            return dict.fromkeys(range(1, 7), Level.STALE)
        return self.levels

    # -- output -----------------------------------------------------------------------------------
    def markers(self) -> MarkerArray:
        """The markers of the current state."""
        config = self.config
        platform = config.platform
        if self.estimate is None:
            position, rotation = platform.home_position, np.eye(3)
        else:
            pivot, rotation = config.frames.pivot_pose_of_base_target(*self.estimate)
            position = origin_poses(pivot[None], rotation[None], config.frames.pivot)[0]
        scene = platform_scene(platform, position, rotation, self.forces, config.force_scale)
        stamp = self.get_clock().now().to_msg()
        # First clear what the last array drew, so parts that went away (a force arrow) disappear.
        markers: list[Marker] = [Marker(action=Marker.DELETEALL)]

        def marker(namespace: str, kind: int, points: FloatArray, colour: tuple[float, float, float, float],
                   scale: tuple[float, float, float], index: int = 0) -> Marker:
            item = Marker(ns=namespace, id=index, type=kind, action=Marker.ADD, lifetime=Duration())
            item.header.frame_id = config.frame_id
            item.header.stamp = stamp
            item.pose.orientation.w = 1.0
            item.scale = Vector3(x=scale[0], y=scale[1], z=scale[2])
            item.color = _colour(colour)
            item.points = [_point(xyz) for xyz in points.reshape(-1, 3)]
            markers.append(item)
            return item

        marker("base_plate", Marker.TRIANGLE_LIST, scene.base_triangles, BASE_COLOUR, (1.0, 1.0, 1.0))
        marker("platform_plate", Marker.TRIANGLE_LIST, scene.platform_triangles, PLATFORM_COLOUR, (1.0, 1.0, 1.0))
        hinges = np.vstack([scene.base_hinges, scene.platform_hinges])
        marker("hinges", Marker.SPHERE_LIST, hinges, HINGE_COLOUR, (HINGE_DIAMETER,) * 3)
        legs = marker("legs", Marker.LINE_LIST, scene.legs, LEGS_COLOUR, (LEG_WIDTH, 0.0, 0.0))
        legs.colors = [_colour(rgba) for rgba in leg_colours(self.current_levels()) for _ in range(2)]
        if self.forces is not None:
            for leg in range(6):
                arrow = scene.force_arrows[leg]
                if np.linalg.norm(arrow[1] - arrow[0]) > 0.0:
                    marker("forces", Marker.ARROW, arrow, FORCE_COLOUR,
                           (ARROW_SHAFT, 2 * ARROW_SHAFT, 3 * ARROW_SHAFT), index=leg + 1)
        for namespace, pose in (("estimate", self.estimate), ("target", self.target), ("setpoint", self.setpoint)):
            if pose is not None:
                axes = marker(namespace, Marker.LINE_LIST, frame_axes(*pose, config.axis_length), AXIS_COLOURS[0],
                              (AXIS_WIDTH, 0.0, 0.0))
                axes.colors = [_colour(rgba) for rgba in AXIS_COLOURS for _ in range(2)]
        return MarkerArray(markers=markers)

    def take_inputs(self) -> None:
        """Take the newest message of each sampled input (bad ones are counted by their handler)."""
        for subscription, handler in self.sampled_inputs:
            for message in self.take_waiting(subscription):
                handler(message)

    def publish_markers(self) -> None:
        self.take_inputs()
        self.published += self.publish_checked((self.publisher, self.markers()))

    def node_status(self) -> tuple[Level, str, dict[str, Any]]:
        age = self.age(self.levels_received)
        values: dict[str, Any] = {
            status_keys.MARKER_ARRAYS_PUBLISHED: self.published,
            status_keys.ESTIMATED_POSE: "received" if self.estimate is not None else "none yet: drawn at home",
            status_keys.LEG_LEVELS_AGE: "none received" if age is None else age,
        }
        return Level.OK, "publishing platform_markers", values


def main(args: list[str] | None = None) -> int:
    """Run the node until shut down; exit code 0, or 2 if the parameters are invalid."""
    return run(PlatformVisualizer, args)


if __name__ == "__main__":
    raise SystemExit(main())
