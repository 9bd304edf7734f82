"""Parameters: descriptors, whole-set validation of run-time changes, rejection keeps old values."""

from __future__ import annotations

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.srv import DescribeParameters, SetParametersAtomically
from rclpy.parameter import Parameter
from ros_harness import harness, overrides, target_message
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import JointState

from fsp_ros.core.errors import ConfigError
from fsp_ros.core.kinematics import solve_inverse
from fsp_ros.nodes.fk_node import FkNode
from fsp_ros.nodes.ik_node import IkNode
from fsp_ros.nodes.load_simulator import LoadSimulator
from fsp_ros.nodes.parameters import ParameterSpec, change_problem
from fsp_ros.nodes.platform_visualizer import PlatformVisualizer
from fsp_ros.nodes.saturation_monitor import SaturationMonitor

NODES = [IkNode, LoadSimulator, SaturationMonitor, FkNode, PlatformVisualizer]


def _coinciding_hinges(platform) -> list[float]:
    hinges = platform.platform_hinges.copy()
    hinges[1] = hinges[0] + 1e-6
    return hinges.ravel().tolist()


def test_a_change_is_judged_by_its_specs_first() -> None:
    specs = {"a": ParameterSpec("a", 1.0, "a (m)", bounds=(0.0, 10.0)),
             "c": ParameterSpec("c", "x", "c", choices=("x", "y")), "r": ParameterSpec("r", 1, "r", read_only=True)}
    assert change_problem(specs, {"a": 3.0, "c": "y"}) is None
    assert change_problem(specs, {"a": 11.0}) == "a must be in [0, 10], got 11.0"
    assert change_problem(specs, {"c": "z"}) == "c must be one of x, y, got 'z'"
    assert change_problem(specs, {"r": 2}) == "r is read-only (restart the node to change it)"
    assert change_problem(specs, {"unknown": 2}) is None  # rclpy refuses undeclared names itself


def test_a_change_the_configuration_refuses_keeps_the_old_values_and_is_not_applied() -> None:
    with harness() as rig:
        node = rig.add(IkNode(context=rig.context))
        applied = []
        node.config_listeners.append(applied.append)
        before = node.config
        result = node.set_parameters([Parameter("leg.min_length", value=0.5)])[0]  # above leg.max_length
        assert not result.successful and "min_length" in result.reason
        assert node.config is before and node.get_parameter("leg.min_length").value == 0.2 and applied == []
        assert node.set_parameters([Parameter("correction.gain", value=20.0)])[0].successful
        assert node.config.controller.gain == 20.0 and applied == [node.config]


@pytest.mark.parametrize("node_class", NODES)
def test_a_bad_geometry_is_rejected_and_the_old_one_kept(platform, fk_model_file, node_class) -> None:
    with harness() as rig:
        extra = {"method": "hybrid", "model_path": str(fk_model_file)} if node_class is FkNode else {}
        node = rig.add(node_class(context=rig.context, parameter_overrides=overrides(**extra)))
        before = node.get_parameter("geometry.platform_hinges").value
        [result] = node.set_parameters([Parameter("geometry.platform_hinges", value=_coinciding_hinges(platform))])
        assert not result.successful
        assert "hinges 1 and 2 coincide" in result.reason
        assert list(node.get_parameter("geometry.platform_hinges").value) == list(before)
        assert node.config.platform.digest == platform.digest


def test_changes_are_validated_together_over_the_parameter_service(platform) -> None:
    with harness() as rig:
        ik = rig.add(IkNode(context=rig.context))
        client = rig.probe.create_client(SetParametersAtomically, "/ik_node/set_parameters_atomically")
        assert rig.spin_until(client.service_is_ready)

        def call(**values):
            request = SetParametersAtomically.Request(
                parameters=[Parameter(name.replace("__", "."), value=v).to_parameter_msg() for name, v in values.items()]
            )
            future = client.call_async(request)
            assert rig.spin_until(future.done)
            return future.result().result

        alone = call(pzt__min_voltage=160.0)  # above the current V_max: invalid on its own
        assert not alone.successful and "pzt.max_voltage must exceed pzt.min_voltage" in alone.reason
        assert ik.get_parameter("pzt.min_voltage").value == platform.min_voltage
        together = call(pzt__min_voltage=160.0, pzt__max_voltage=300.0)
        assert together.successful
        assert ik.config.platform.max_voltage == 300.0 and ik.config.platform.min_voltage == 160.0


def test_an_accepted_change_takes_effect(platform) -> None:
    pose = np.array([0.01, 0.0, 0.275, 0.0, 0.02, 0.0])
    with harness() as rig:
        ik = rig.add(IkNode(context=rig.context))
        outputs = rig.collect(JointState, "leg_lengths", 1000)
        targets = rig.publisher(PoseStamped, "target_pose")
        rig.wait_connected(targets, "leg_lengths")
        targets.publish(target_message(pose, 1.0))
        # the home pose is held from the start: wait for the move to the target and its end
        assert rig.spin_until(lambda: ik.controller.moves == 1 and ik.controller.at_rest())
        # held at the target: the change applies from the next tick, without a new target
        [result] = ik.set_parameters([Parameter("load.mass", value=60.0)])
        assert result.successful
        heavier = platform.replace(mass=60.0)
        expected = solve_inverse(heavier, pose[:3], Rotation.from_euler("xyz", pose[3:]).as_matrix())
        assert rig.spin_until(lambda: bool(outputs) and np.allclose(outputs[-1].effort, expected.forces, rtol=1e-12,
                                                                     atol=0))


@pytest.mark.parametrize(
    ("node_class", "name", "value", "reason"),
    [
        (IkNode, "diagnostics_period", 5.0, "read-only"),
        (IkNode, "wrench_timeout", -1.0, "out of range"),
        (IkNode, "saturation_policy", "ignore", "one of reject, clamp"),
        (LoadSimulator, "profile.kind", "ramp", "profile.kind must be one of"),
        (LoadSimulator, "profile.shock_duration", 0.6, "shorter than profile.shock_interval"),
        (LoadSimulator, "profile.direction", [0.0, 0.0, 0.0], "non-zero"),
        (SaturationMonitor, "warn_fraction", 1.0, "warn_fraction must be in (0.5, 1)"),
        (FkNode, "model_path", "/tmp/other.npz", "read-only"),
        (FkNode, "method", "hybrid", "needs the LM network"),
        (FkNode, "method", "bp", "needs the BP network"),
    ],
)
def test_invalid_changes_are_rejected_with_a_reason(node_class, name, value, reason) -> None:
    extra = {"method": "newton"} if node_class is FkNode else {}
    with harness() as rig:
        node = rig.add(node_class(context=rig.context, parameter_overrides=overrides(**extra)))
        before = node.get_parameter(name).value
        [result] = node.set_parameters([Parameter(name, value=value)])
        assert not result.successful
        assert reason in result.reason
        assert node.get_parameter(name).value == before


def test_fk_method_changes_follow_the_network(platform, fk_model_file) -> None:
    with harness() as rig:
        fk = rig.add(FkNode(context=rig.context, parameter_overrides=overrides(model_path=str(fk_model_file))))
        assert rig.spin_until(lambda: fk.started)
        assert fk.set_parameters([Parameter("method", value="lm")])[0].successful
        moved = platform.platform_hinges.copy()
        moved[:, 2] += 1e-3
        [geometry] = fk.set_parameters([Parameter("geometry.platform_hinges", value=moved.ravel().tolist())])
        assert not geometry.successful and "trained for another geometry" in geometry.reason
        assert fk.set_parameters([Parameter("method", value="newton")])[0].successful
        assert fk.set_parameters([Parameter("geometry.platform_hinges", value=moved.ravel().tolist())])[0].successful
        assert fk.config.platform.digest != platform.digest


def test_simulator_profile_change_restarts_the_profile_clock() -> None:
    with harness() as rig:
        sim = rig.add(LoadSimulator(context=rig.context))
        assert rig.spin_until(lambda: sim.profile_time() > 0.2)
        assert sim.set_parameters([Parameter("profile.kind", value="step")])[0].successful
        assert sim.config.profile.kind == "step"
        assert sim.profile_time() < 0.2


@pytest.mark.parametrize("node_class", NODES)
def test_every_parameter_has_a_description(node_class) -> None:
    with harness() as rig:
        node = rig.add(node_class(context=rig.context, parameter_overrides=overrides(method="newton")
                                  if node_class is FkNode else []))
        client = rig.probe.create_client(DescribeParameters, f"/{node.get_name()}/describe_parameters")
        assert rig.spin_until(client.service_is_ready)
        names = [name for name in node.list_parameters([], 0).names if name != "use_sim_time"]
        future = client.call_async(DescribeParameters.Request(names=names))
        assert rig.spin_until(future.done)
        descriptors = future.result().descriptors
        assert len(descriptors) == len(names)
        for descriptor in descriptors:
            assert len(descriptor.description) > 10, descriptor.name
        by_name = {d.name: d for d in descriptors}
        if "geometry.base_hinges" in by_name:
            assert "(m)" in by_name["geometry.base_hinges"].description


def test_invalid_start_up_values_stop_the_node() -> None:
    with harness() as rig:
        with pytest.raises(ConfigError, match="saturation_policy must be one of"):
            IkNode(context=rig.context, parameter_overrides=overrides(saturation_policy="sometimes"))
        with pytest.raises(ConfigError, match="leg.max_length must exceed"):
            LoadSimulator(context=rig.context, parameter_overrides=overrides(leg__max_length=0.1))
