"""platform_visualizer over DDS: markers at the estimated pose of the model it follows, legs in the
monitor's colours, force arrows and frames; geometry checked against the model with scipy."""

from __future__ import annotations

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from rclpy.qos import DurabilityPolicy, QoSProfile
from ros_harness import harness, overrides, stamp, status_values, target_message
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from visualization_msgs.msg import Marker, MarkerArray

from fsp_ros.core.description import Description
from fsp_ros.core.markers import LEVEL_COLOURS, UNKNOWN_COLOUR
from fsp_ros.core.monitor import Level
from fsp_ros.nodes import status_keys
from fsp_ros.nodes.description import QOS, TOPIC
from fsp_ros.nodes.messages import joint_state_message, leg_array_message
from fsp_ros.nodes.platform_visualizer import PlatformVisualizer
from fsp_ros.nodes.saturation_monitor import SaturationMonitor

ESTIMATE = np.array([0.008, -0.006, 0.276, 0.03, -0.02, 0.05])
TARGET = np.array([-0.004, 0.002, 0.268, 0.0, 0.01, -0.02])


def _points(marker: Marker) -> np.ndarray:
    return np.array([[p.x, p.y, p.z] for p in marker.points])


def _rgba(colour) -> tuple[float, ...]:
    return tuple(round(value, 6) for value in (colour.r, colour.g, colour.b, colour.a))


def _moved(hinges: np.ndarray, pose: np.ndarray) -> np.ndarray:
    return Rotation.from_euler("xyz", pose[3:]).apply(np.array(hinges)) + pose[:3]


class VisualizerRig:
    def __init__(self, rig, **parameters) -> None:
        self.rig = rig
        self.node = rig.add(PlatformVisualizer(context=rig.context, parameter_overrides=overrides(**parameters)))
        self.arrays = rig.collect(MarkerArray, "platform_markers")
        self.estimates = rig.publisher(PoseStamped, "estimated_pose")
        # ik_node's latched active_target (the visualizer never subscribes target_pose)
        self.targets = rig.publisher(PoseStamped, "active_target",
                                     QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.legs = rig.publisher(JointState, "leg_lengths")
        rig.wait_connected(self.estimates, self.targets, self.legs, "platform_markers")

    def latest(self, condition=lambda markers: True) -> dict[str, Marker]:
        """The markers (by namespace) of the first array from now on that satisfies ``condition``."""
        count = len(self.arrays)

        def found() -> bool:
            return len(self.arrays) > count and condition(self._by_namespace(self.arrays[-1]))

        assert self.rig.spin_until(found), [m.ns for m in self.arrays[-1].markers] if self.arrays else "no markers"
        return self._by_namespace(self.arrays[-1])

    @staticmethod
    def _by_namespace(array: MarkerArray) -> dict[str, Marker]:
        assert array.markers[0].action == Marker.DELETEALL
        markers = {}
        for marker in array.markers[1:]:
            markers[marker.ns if marker.ns != "forces" else f"forces/{marker.id}"] = marker
            assert marker.header.frame_id == "fsp_base"
        return markers


def test_legs_end_at_the_hinges_of_the_estimated_pose(platform) -> None:
    with harness() as rig:
        viz = VisualizerRig(rig)
        home = viz.latest()
        np.testing.assert_allclose(_points(home["legs"])[1::2], platform.platform_hinges + [0, 0, platform.home_height],
                                   atol=1e-12)
        viz.estimates.publish(target_message(ESTIMATE, 1.0))
        markers = viz.latest(lambda m: "estimate" in m)
        legs = _points(markers["legs"])
        assert markers["legs"].type == Marker.LINE_LIST and len(legs) == 12
        np.testing.assert_allclose(legs[0::2], platform.base_hinges, atol=1e-12)
        np.testing.assert_allclose(legs[1::2], _moved(platform.platform_hinges, ESTIMATE), atol=1e-12)
        hinges = _points(markers["hinges"])
        np.testing.assert_allclose(hinges[6:], _moved(platform.platform_hinges, ESTIMATE), atol=1e-12)
        # the plates' corners are the hinges (and their centres)
        plate = _points(markers["platform_plate"]).reshape(-1, 3, 3)
        np.testing.assert_allclose(plate[:, 0], np.broadcast_to(_moved(platform.platform_hinges, ESTIMATE).mean(axis=0),
                                                                (6, 3)), atol=1e-12)
        assert {tuple(np.round(p, 12)) for p in plate[:, 1]} == {tuple(np.round(p, 12)) for p in legs[1::2]}
        base = _points(markers["base_plate"]).reshape(-1, 3, 3)
        assert {tuple(np.round(p, 12)) for p in base[:, 1]} == {tuple(np.round(p, 12)) for p in platform.base_hinges}
        # the estimate's frame: origin at the pose, axes along the rotated unit vectors
        axes = _points(markers["estimate"]).reshape(3, 2, 3)
        rotation = Rotation.from_euler("xyz", ESTIMATE[3:])
        for k in range(3):
            np.testing.assert_allclose(axes[k, 0], ESTIMATE[:3], atol=1e-12)
            np.testing.assert_allclose(axes[k, 1], ESTIMATE[:3] + 0.05 * rotation.apply(np.eye(3)[k]), atol=1e-12)
        assert "target" not in markers and "setpoint" not in markers


def test_target_frame_and_force_arrows(platform) -> None:
    with harness() as rig:
        viz = VisualizerRig(rig, force_scale=1e-3)
        viz.estimates.publish(target_message(ESTIMATE, 1.0))
        viz.targets.publish(target_message(TARGET, 1.0))
        forces = np.array([80.0, 95.0, 70.0, 110.0, 60.0, 85.0])
        viz.legs.publish(joint_state_message(stamp(1.0), np.full(6, 0.29), forces))
        markers = viz.latest(lambda m: "target" in m and "estimate" in m and "forces/6" in m)
        np.testing.assert_allclose(_points(markers["target"]).reshape(3, 2, 3)[:, 0], np.broadcast_to(TARGET[:3], (3, 3)),
                                   atol=1e-12)
        ends = _moved(platform.platform_hinges, ESTIMATE)
        for leg in range(6):
            arrow = markers[f"forces/{leg + 1}"]
            assert arrow.type == Marker.ARROW
            start, end = _points(arrow)
            np.testing.assert_allclose(start, ends[leg], atol=1e-12)
            direction = (ends[leg] - platform.base_hinges[leg]) / np.linalg.norm(ends[leg] - platform.base_hinges[leg])
            np.testing.assert_allclose(end - start, direction * forces[leg] * 1e-3, atol=1e-12)


def test_legs_take_the_colours_of_the_monitor_levels(platform) -> None:
    with harness() as rig:
        viz = VisualizerRig(rig)
        monitor = rig.add(SaturationMonitor(context=rig.context, parameter_overrides=overrides(
            diagnostics_period=0.1, stale_timeout=60.0)))  # inputs sent once stay fresh
        assert viz.node.config.monitor_node == "/saturation_monitor"
        voltages = rig.publisher(Float64MultiArray, "pzt_voltage")
        rig.wait_connected(voltages)
        # leg 2 at 96 % of V_max (WARN), leg 5 beyond it (ERROR), the others at half
        levels = np.full(6, 0.5 * platform.max_voltage)
        levels[1], levels[4] = 0.96 * platform.max_voltage, 1.05 * platform.max_voltage
        voltages.publish(leg_array_message(levels))
        viz.legs.publish(joint_state_message(stamp(1.0), np.full(6, 0.29), np.full(6, 60.0)))
        expected = [LEVEL_COLOURS[level] for level in (Level.OK, Level.WARN, Level.OK, Level.OK, Level.ERROR, Level.OK)]
        expected_rgba = [tuple(round(value, 6) for value in rgba) for rgba in expected]

        def coloured(markers) -> bool:
            return [_rgba(c) for c in markers["legs"].colors[0::2]] == expected_rgba

        markers = viz.latest(coloured)
        assert [_rgba(c) for c in markers["legs"].colors[1::2]] == expected_rgba  # both ends of each leg
        assert monitor.assess().legs[1].level == Level.WARN
        # without the monitor's statuses for longer than stale_timeout the legs turn STALE (grey)
        rig.nodes.remove(monitor)
        rig.executor.remove_node(monitor)
        monitor.destroy_node()
        stale = tuple(round(value, 6) for value in LEVEL_COLOURS[Level.STALE])
        viz.latest(lambda m: all(_rgba(c) == stale for c in m["legs"].colors))


def test_statuses_of_another_monitor_or_none_leave_the_legs_unknown(platform) -> None:
    with harness() as rig:
        viz = VisualizerRig(rig)
        statuses = rig.publisher(DiagnosticArray, "/diagnostics")
        rig.wait_connected(statuses)
        other = DiagnosticArray(status=[
            DiagnosticStatus(level=bytes([2]), name=f"/elsewhere/saturation_monitor: leg_{i}") for i in range(1, 7)])
        statuses.publish(other)
        assert rig.spin_until(lambda: "/elsewhere/saturation_monitor: leg_6" in rig.diagnostics)
        unknown = tuple(round(value, 6) for value in UNKNOWN_COLOUR)
        markers = viz.latest()
        assert all(_rgba(c) == unknown for c in markers["legs"].colors)
        assert status_values(rig.fresh_status("/platform_visualizer"))[status_keys.LEG_LEVELS_AGE] == "none received"


def test_the_markers_follow_a_published_model(platform) -> None:
    with harness() as rig:
        viz = VisualizerRig(rig)
        wider = platform.replace(platform_hinges=np.array(platform.platform_hinges) * [1.05, 1.05, 1.0], mass=70.0)
        source = rig.add(rclpy.create_node("ik_node", context=rig.context))  # the only publisher followed
        publisher = source.create_publisher(String, TOPIC, QOS)
        rig.wait_connected(publisher)
        publisher.publish(String(data=Description.of(wider).text))
        viz.estimates.publish(target_message(ESTIMATE, 1.0))

        def on_wider(markers) -> bool:
            return "estimate" in markers and np.allclose(
                _points(markers["legs"])[1::2], _moved(wider.platform_hinges, ESTIMATE), atol=1e-12)

        viz.latest(on_wider)
        assert viz.node.get_parameter("load.mass").value == 70.0
