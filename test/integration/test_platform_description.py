"""platform_description over DDS: ik_node publishes the model, fk_node and the monitor follow it."""

from __future__ import annotations

import time

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from ros_harness import harness, level, overrides, stamp, status_values
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from fsp_ros.core.description import Description, model_digest
from fsp_ros.core.kinematics import solve_inverse
from fsp_ros.nodes import status_keys
from fsp_ros.nodes.description import QOS, TOPIC
from fsp_ros.nodes.fk_node import FkNode
from fsp_ros.nodes.ik_node import IkNode
from fsp_ros.nodes.messages import joint_state_message
from fsp_ros.nodes.saturation_monitor import SaturationMonitor

OK, WARN = 0, 1
FAST = {"diagnostics_period": 0.1}
#: A pose away from home: [x, y, z] m, X-Y-Z angles rad.
POSE = np.array([0.006, -0.004, 0.274, 0.02, -0.015, 0.03])


def _lengths(base_hinges: np.ndarray, platform_hinges: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Leg lengths of ``pose`` computed here with scipy, not with the package's kinematics."""
    moved = Rotation.from_euler("xyz", pose[3:]).apply(np.array(platform_hinges)) + pose[:3]
    return np.linalg.norm(moved - base_hinges, axis=1)


class Loop:
    """ik_node (publisher), fk_node and saturation_monitor (followers) in one executor."""

    def __init__(self, rig, fk_parameters=None, monitor_parameters=None) -> None:
        self.rig = rig
        self.ik = rig.add(IkNode(context=rig.context, parameter_overrides=overrides(**FAST)))
        self.fk = rig.add(FkNode(context=rig.context, parameter_overrides=overrides(
            method="newton", **FAST, **(fk_parameters or {}))))
        self.monitor = rig.add(SaturationMonitor(context=rig.context, parameter_overrides=overrides(
            **FAST, **(monitor_parameters or {}))))
        # both followers matched ik_node's publisher and got its first description
        assert rig.spin_until(lambda: all(node.description.published is not None for node in (self.fk, self.monitor)))

    def change_ik(self, **values) -> str:
        """Set ik_node parameters at run time; the digest of its new model."""
        results = self.ik.set_parameters([Parameter(name.replace("__", "."), value=v) for name, v in values.items()])
        assert all(result.successful for result in results), results
        return model_digest(self.ik.config.platform)

    def follows(self, digest: str) -> bool:
        return all(model_digest(node.config.platform) == digest for node in (self.fk, self.monitor))


def test_a_mass_change_on_ik_node_reaches_fk_node_and_the_monitor(platform) -> None:
    with harness() as rig:
        loop = Loop(rig)
        assert loop.follows(model_digest(platform))
        start = time.monotonic()
        digest = loop.change_ik(load__mass=60.0)
        assert rig.spin_until(lambda: loop.follows(digest))
        # How soon is the executor's matter (it runs the test's probe too, and a loaded machine
        # slows it): printed for the record. What must hold: each follower adopted the one
        # publication, in one parameter change.
        print(f"followed after {time.monotonic() - start:.3f} s")
        for node in (loop.fk, loop.monitor):
            assert node.get_parameter("load.mass").value == 60.0  # adopted as a parameter change
            assert node.description.adoptions == 1
            # a status published before the adoption may still be in flight: wait for one after it
            status = rig.fresh_status(node.get_fully_qualified_name(),
                                      lambda s: status_values(s)[status_keys.PLATFORM_DIGEST] == digest)
            values = status_values(status)
            assert values[status_keys.PLATFORM_DIGEST] == values[status_keys.DESCRIPTION_DIGEST] == digest
            assert "differs" not in status.message
        ik_values = status_values(rig.fresh_status("/ik_node"))
        assert ik_values[status_keys.PLATFORM_DIGEST_PUBLISHED] == digest
        assert ik_values[status_keys.DESCRIPTION_PUBLICATIONS] == "2"


def test_a_geometry_change_on_ik_node_changes_the_estimates_of_fk_node(platform) -> None:
    with harness() as rig:
        loop = Loop(rig)
        estimates = rig.collect(PoseStamped, "estimated_pose")
        feedback = rig.publisher(JointState, "leg_length_feedback", qos_profile_sensor_data)
        rig.wait_connected(feedback, "estimated_pose")
        wider = np.array(platform.platform_hinges) * np.array([1.03, 1.03, 1.0])
        lengths = _lengths(platform.base_hinges, wider, POSE)

        def estimate(seconds: float) -> np.ndarray:
            count = len(estimates)
            feedback.publish(joint_state_message(stamp(seconds), lengths))
            assert rig.spin_until(lambda: len(estimates) > count)
            position = estimates[-1].pose.position
            return np.array([position.x, position.y, position.z])

        assert np.linalg.norm(estimate(1.0) - POSE[:3]) > 1e-4  # the old model explains them otherwise
        digest = loop.change_ik(geometry__platform_hinges=wider.ravel().tolist())
        assert rig.spin_until(lambda: loop.follows(digest))
        np.testing.assert_allclose(estimate(2.0), POSE[:3], atol=1e-9)
        o = estimates[-1].pose.orientation
        assert (Rotation.from_quat([o.x, o.y, o.z, o.w]).inv() * Rotation.from_euler("xyz", POSE[3:])).magnitude() < 1e-8


def test_a_voltage_limit_change_on_ik_node_changes_the_monitor_levels(platform) -> None:
    with harness() as rig:
        loop = Loop(rig)
        # ik_node holds home from the start: its own commands, at hold_rate, are what the monitor judges
        held = solve_inverse(platform, platform.home_position, np.eye(3)).voltages.reshape(6)
        assert np.all(held < 0.9 * platform.max_voltage)

        def leg_levels() -> list[int]:
            updates = rig.diagnostic_updates
            assert rig.spin_until(lambda: rig.diagnostic_updates >= updates + 3)
            return [level(rig.fresh_status(f"/saturation_monitor: leg_{i}")) for i in range(1, 7)]

        assert leg_levels() == [OK] * 6
        # the held voltages are then 96 % of the range: WARN from 90 %
        digest = loop.change_ik(pzt__max_voltage=float(np.max(held)) / 0.96)
        assert rig.spin_until(lambda: loop.follows(digest))
        assert rig.spin_until(lambda: leg_levels() == [WARN] * 6)


def test_a_node_on_its_own_parameters_warns_while_its_model_differs(platform) -> None:
    with harness() as rig:
        loop = Loop(rig, fk_parameters={"load__mass": 55.0},
                    monitor_parameters={"load__mass": 55.0, "platform_source": "parameters"})
        published = model_digest(platform)
        own = model_digest(platform.replace(mass=55.0))
        assert rig.spin_until(lambda: model_digest(loop.fk.config.platform) == published)  # follows: adopts 50 kg
        status = rig.fresh_status("/saturation_monitor", lambda s: status_keys.DESCRIPTION_DIGEST in status_values(s)
                                  and status_values(s)[status_keys.DESCRIPTION_DIGEST] == published)
        assert level(status) == WARN
        assert f"differs from the published {TOPIC}" in status.message
        assert status_values(status)[status_keys.PLATFORM_DIGEST] == own
        assert loop.monitor.config.platform.mass == 55.0
        fk_status = rig.fresh_status("/fk_node")
        assert "differs" not in fk_status.message
        assert status_values(fk_status)[status_keys.PLATFORM_DIGEST] == published
        # once ik_node uses the monitor's model the two agree and the warning goes
        loop.change_ik(load__mass=55.0)
        status = rig.fresh_status("/saturation_monitor", lambda s: status_values(s)[status_keys.DESCRIPTION_DIGEST] == own)
        assert level(status) == OK and "differs" not in status.message


def source_impostor(rig, name: str = "ik_node", namespace: str = "/"):
    """A node of the source's name that publishes descriptions of the test's choosing."""
    import rclpy

    node = rig.add(rclpy.create_node(name, namespace=namespace, context=rig.context))
    return node, node.create_publisher(String, f"/{TOPIC}", QOS)


def alias_bomb_description(platform) -> str:
    """A description whose base hinges are 8 levels of ten aliases (10^8 numbers once expanded)."""
    levels = [f"&b{i} [{', '.join([f'*b{i - 1}'] * 10)}]" for i in range(1, 9)]
    bomb = f"[&b0 [0.1], {', '.join(levels)}, *b8]"
    lines = Description.of(platform).text.splitlines()
    return "\n".join(f"    base_hinges: {bomb}" if "base_hinges:" in line else line for line in lines) + "\n"


def test_a_description_that_does_not_parse_is_counted_and_ignored(platform) -> None:
    with harness() as rig:
        monitor = rig.add(SaturationMonitor(context=rig.context, parameter_overrides=overrides(**FAST)))
        _, publisher = source_impostor(rig)
        rig.wait_connected(publisher)
        publisher.publish(String(data="digest: 0\nplatform: {load: {mass: 3.0}}\n"))
        assert rig.spin_until(lambda: monitor.rejections["description"] == 1)
        assert "missing parameter" in monitor.last_rejection
        assert model_digest(monitor.config.platform) == model_digest(platform)


def test_an_alias_bomb_or_a_megabyte_description_is_refused_at_once_and_the_next_one_adopted(platform) -> None:
    """From the source itself: refused by the bounded YAML, counted; the follower keeps working."""
    with harness() as rig:
        monitor = rig.add(SaturationMonitor(context=rig.context, parameter_overrides=overrides(**FAST)))
        _, publisher = source_impostor(rig)
        rig.wait_connected(publisher)
        publisher.publish(String(data=alias_bomb_description(platform)))
        assert rig.spin_until(lambda: monitor.rejections["description"] == 1)
        assert "anchors (&name) are not accepted" in monitor.last_rejection
        publisher.publish(String(data="[" + ", ".join(["0.1"] * 200_000) + "]"))  # 1 MB
        assert rig.spin_until(lambda: monitor.rejections["description"] == 2)
        assert "larger than" in monitor.last_rejection
        heavier = platform.replace(mass=62.0)
        publisher.publish(String(data=Description.of(heavier).text))
        assert rig.spin_until(lambda: model_digest(monitor.config.platform) == model_digest(heavier))
        assert monitor.description.adoptions == 1


def test_a_second_publisher_is_not_followed_and_every_status_names_it(platform) -> None:
    """An intruder publishes a model of 1000 V stacks, then floods two alternating models: nothing
    is adopted, ik_node and the followers are WARN with its name; once it has gone they follow
    ik_node again."""
    import rclpy

    from fsp_ros.nodes.platform_visualizer import PlatformVisualizer

    with harness() as rig:
        loop = Loop(rig)
        visualizer = rig.add(PlatformVisualizer(context=rig.context, parameter_overrides=overrides(**FAST)))
        followers = (loop.fk, loop.monitor, visualizer)
        assert rig.spin_until(lambda: all(node.description.published is not None for node in followers))
        ik_digest = model_digest(platform)
        intruder = rclpy.create_node("intruder", context=rig.context)
        rig.add(intruder)
        publisher = intruder.create_publisher(String, TOPIC, QOS)
        rig.wait_connected(publisher)
        models = [platform.replace(max_voltage=1000.0), platform.replace(mass=80.0)]
        publisher.publish(String(data=Description.of(models[0]).text))
        for node in followers:
            status = rig.fresh_status(node.get_fully_qualified_name(), lambda s: "/intruder" in s.message)
            assert level(status) != OK and "only /ik_node is followed" in status.message  # WARN, or worse already
            assert status_values(status)[status_keys.DESCRIPTION_OTHER_PUBLISHERS] == "/intruder"
        ik_status = rig.fresh_status("/ik_node", lambda s: "/intruder" in s.message)
        assert level(ik_status) == WARN and f"another node publishes {TOPIC}" in ik_status.message
        for index in range(200):
            publisher.publish(String(data=Description.of(models[index % 2]).text))
            rig.executor.spin_once(timeout_sec=0.001)
        assert rig.spin_until(lambda: all(
            node.rejections["other_publisher"] >= 1 for node in followers))
        for node in followers:
            assert model_digest(node.config.platform) == ik_digest
            assert node.description.adoptions == 0
            assert node.get_parameter("pzt.max_voltage").value == platform.max_voltage
        intruder.destroy_publisher(publisher)
        digest = loop.change_ik(load__mass=57.0)
        assert rig.spin_until(lambda: all(model_digest(node.config.platform) == digest for node in followers))
        for node in followers:
            status = rig.fresh_status(node.get_fully_qualified_name(), lambda s: "intruder" not in s.message)
            assert "another node" not in status.message
            assert status_keys.DESCRIPTION_OTHER_PUBLISHERS not in status_values(status)
        assert "another node" not in rig.fresh_status("/ik_node").message


def test_an_impostor_of_ik_node_s_name_is_a_second_publisher(platform) -> None:
    """A second node named ik_node: the graph lists the name twice; nothing is adopted from either."""
    with harness() as rig:
        loop = Loop(rig)
        _, publisher = source_impostor(rig)
        rig.wait_connected(publisher)
        publisher.publish(String(data=Description.of(platform.replace(max_voltage=1000.0)).text))
        status = rig.fresh_status("/saturation_monitor", lambda s: "second node of that name" in s.message)
        assert level(status) == WARN and f"another node publishes {TOPIC}: /ik_node" in status.message
        loop.change_ik(load__mass=58.0)
        rig.fresh_status("/saturation_monitor", lambda s: "second node of that name" in s.message)  # still
        for node in (loop.fk, loop.monitor):
            assert model_digest(node.config.platform) == model_digest(platform)


def test_a_follower_that_starts_while_an_intruder_publishes_follows_ik_node_once_it_has_gone(platform) -> None:
    """Transient local hands the late follower both descriptions: neither is read; once the intruder
    has gone the follower subscribes afresh and gets ik_node's."""
    import rclpy

    with harness() as rig:
        ik = rig.add(IkNode(context=rig.context, parameter_overrides=overrides(load__mass=59.0, **FAST)))
        intruder = rig.add(rclpy.create_node("intruder", context=rig.context))
        publisher = intruder.create_publisher(String, TOPIC, QOS)
        publisher.publish(String(data=Description.of(platform.replace(max_voltage=1000.0)).text))
        monitor = rig.add(SaturationMonitor(context=rig.context, parameter_overrides=overrides(**FAST)))
        rig.fresh_status("/saturation_monitor", lambda s: "/intruder" in s.message)
        assert monitor.description.published is None and monitor.config.platform.max_voltage == platform.max_voltage
        intruder.destroy_publisher(publisher)
        assert rig.spin_until(lambda: model_digest(monitor.config.platform) == model_digest(ik.config.platform))
        assert monitor.config.platform.mass == 59.0


def test_platform_source_node_names_the_node_to_follow(platform) -> None:
    """An absolute name in another namespace is followed; a name that is no node name stops the start."""
    import pytest

    from fsp_ros.core.errors import ConfigError

    with harness() as rig:
        _, publisher = source_impostor(rig, "controller", "/rig")
        monitor = rig.add(SaturationMonitor(context=rig.context, parameter_overrides=overrides(
            platform_source_node="/rig/controller", **FAST)))
        heavier = platform.replace(mass=63.0)
        publisher.publish(String(data=Description.of(heavier).text))
        assert rig.spin_until(lambda: monitor.config.platform.mass == 63.0)
        status = rig.fresh_status("/saturation_monitor")
        assert status_values(status)[status_keys.PLATFORM_SOURCE_NODE] == "/rig/controller"
        for bad in ("", "1ik", "ik node", "/ik_node/", "ik_node//x"):
            with pytest.raises(ConfigError, match="platform_source_node"):
                SaturationMonitor(context=rig.context, parameter_overrides=overrides(platform_source_node=bad))
