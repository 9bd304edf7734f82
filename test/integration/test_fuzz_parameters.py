"""Parameter fuzzing: random invalid values and types for every declared parameter of every node.

Each change must be refused with a reason, and the node must keep its previous, valid state: the
same parameter values and the same working configuration object. Most changes go through
``Node.set_parameters`` (the path the parameter services use); a sample goes through the real
``set_parameters`` service over DDS from another node.

What counts as invalid is decided here, from the parameter's declared type, range, choices and
read-only flag and from the platform model's documented rules (positive PZT constants, legs inside
the stroke at home, V_min < V_max, distinct hinges, ...), not by asking the node.
"""

from __future__ import annotations

import array
import math
import zlib
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from ros_harness import isolated_domain, spin_until

from fsp_ros.tools.ros_context import probe_context

#: Random invalid values drawn per parameter (on top of the fixed cases).
RANDOM_PER_PARAMETER = 12
#: Parameters changed through the DDS service per node, one invalid value each.
SERVICE_SAMPLE = 12


def random_string(rng: np.random.Generator) -> str:
    alphabet = list("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-./ äß€")
    return "".join(rng.choice(alphabet, size=int(rng.integers(0, 24))))


def numeric_text(text: str) -> bool:
    """Whether ``text`` is a finite decimal number (a double parameter takes such text as the number)."""
    try:
        return math.isfinite(float(text)) and "_" not in text
    except ValueError:
        return False


def wrong_types(value: Any, rng: np.random.Generator) -> list[Any]:
    """Values of every other parameter type than ``value``'s (numeric text is no wrong type for a double)."""
    text = random_string(rng) or "x"
    if isinstance(value, float) and numeric_text(text):
        text += "x"
    candidates: list[Any] = [
        True, int(rng.integers(-10**6, 10**6)), float(rng.normal()), text,
        [True, False], [int(v) for v in rng.integers(-9, 9, size=3)], rng.normal(size=4).tolist(),
        ["a", random_string(rng) + "x"],
    ]
    kind = Parameter.Type.from_parameter_value(value)
    return [c for c in candidates if Parameter.Type.from_parameter_value(c) != kind]


def positive_breakers(rng: np.random.Generator) -> list[float]:
    return [0.0, -0.0, -float(rng.exponential()), -float(10.0 ** rng.uniform(-300, 300))]


#: Values the documented rules reject, per parameter name (the shipped configuration as context).
SEMANTIC: dict[str, Callable[[np.random.Generator, Any], list[Any]]] = {
    "geometry.home_height": lambda rng, v: [*positive_breakers(rng), 0.05, float(rng.uniform(0.4, 10.0))],
    "leg.min_length": lambda rng, v: [*positive_breakers(rng), float(rng.uniform(0.2873, 0.38)), 0.5],
    "leg.max_length": lambda rng, v: [float(rng.uniform(0.0, 0.287)), -1.0],
    "load.mass": lambda rng, v: [-float(rng.exponential(50.0)), -1e-9],
    "load.gravity": lambda rng, v: positive_breakers(rng),
    "pzt.elastic_modulus": lambda rng, v: positive_breakers(rng),
    "pzt.area": lambda rng, v: positive_breakers(rng),
    "pzt.thickness": lambda rng, v: positive_breakers(rng),
    "pzt.d33": lambda rng, v: positive_breakers(rng),
    "pzt.layers": lambda rng, v: [0, -int(rng.integers(1, 10**9))],
    "pzt.max_voltage": lambda rng, v: [0.0, -float(rng.exponential(100.0))],
    "pzt.min_voltage": lambda rng, v: [150.0, 150.0 + float(rng.exponential(100.0))],
    "geometry.base_hinges": lambda rng, v: hinge_breakers(rng, v),  # noqa: PLW0108 (defined below)
    "geometry.platform_hinges": lambda rng, v: hinge_breakers(rng, v),  # noqa: PLW0108 (defined below)
    "load.com": lambda rng, v: [[0.0, 0.0], [0.0] * 4, [math.nan, 0.0, 0.0]],
    "profile.direction": lambda rng, v: [[0.0, 0.0, 0.0], [1e-12, 0.0, 0.0], [0.0, 1.0], [math.inf, 0.0, 0.0]],
    "profile.application_point": lambda rng, v: [[0.0] * 2, [0.0] * 4, [0.0, math.nan, 0.0]],
    "profile.sine_frequency": lambda rng, v: positive_breakers(rng),
    "profile.shock_interval": lambda rng, v: [*positive_breakers(rng), 0.01],  # below the duration
    "profile.shock_duration": lambda rng, v: [*positive_breakers(rng), 0.5, 1.0],  # not below the interval
    "profile.shock_force": lambda rng, v: [-float(rng.exponential(100.0))],
    "profile.seed": lambda rng, v: [-int(rng.integers(1, 10**6))],
    "method": lambda rng, v: ["bp"],  # fk_node started with the LM network: BP needs a restart
    # soft limits: an empty range on an axis (a floor at +inf, a ceiling at -inf)
    "limits.work_min": lambda rng, v: [[math.inf] * 6, [-math.inf] * 5 + [math.inf]],
    "limits.work_max": lambda rng, v: [[-math.inf] * 6, [math.inf] * 2 + [-math.inf] + [math.inf] * 3],
    "frames.work_id": lambda rng, v: ["", "fsp_base", "fsp_tool"],  # empty, or another frame's name
    "frames.tool_id": lambda rng, v: ["", "fsp_base", "fsp_work"],
    "speed_scale": lambda rng, v: [0.0],  # (0, 1]
}


def hinge_breakers(rng: np.random.Generator, value: list[float]) -> list[list[float]]:
    hinges = np.array(value).reshape(6, 3)
    coincide = hinges.copy()
    coincide[1] = coincide[0] + rng.uniform(-1e-5, 1e-5, size=3)
    sizes = [int(n) for n in rng.choice([1, 3, 17, 19, 36], size=2, replace=False)]
    with_nan = hinges.ravel().copy()
    with_nan[int(rng.integers(18))] = math.nan
    return [
        coincide.ravel().tolist(),
        np.zeros(18).tolist(),
        (hinges * 10.0).ravel().tolist(),  # legs far outside the stroke at home
        *[rng.normal(scale=0.1, size=size).tolist() for size in sizes],
        with_nan.tolist(),
    ]


def invalid_values(name: str, value: Any, descriptor: ParameterDescriptor, rng: np.random.Generator) -> list[Any]:
    """Values of parameter ``name`` (now ``value``) that must be refused."""
    if descriptor.read_only:
        return [value, *wrong_types(value, rng)[:2]]
    values = wrong_types(value, rng)
    if isinstance(value, float):
        values += [math.nan, math.inf, -math.inf]
        for bounds in descriptor.floating_point_range:
            values.append(bounds.from_value - float(rng.exponential()) * max(abs(bounds.from_value), 1.0))
            if math.isfinite(bounds.to_value):
                values.append(bounds.to_value + float(rng.exponential()) * max(abs(bounds.to_value), 1.0))
    if isinstance(value, int) and not isinstance(value, bool):
        for bounds in descriptor.integer_range:
            values.append(bounds.from_value - int(rng.integers(1, 1000)))
            values.append(bounds.to_value + int(rng.integers(1, 1000)))
    if isinstance(value, str) and descriptor.additional_constraints.startswith("one of:"):
        choices = [c.strip() for c in descriptor.additional_constraints[len("one of:"):].split(",")]
        values += [s for s in (random_string(rng), "", value.upper() + "x", f" {value}") if s not in choices]
    if isinstance(value, list) and value and isinstance(value[0], float):
        values += [[*value, 0.0], value[:-1], [math.nan] * len(value)]
        if "infinities are accepted" not in descriptor.additional_constraints:
            values.append([*value[:-1], math.inf])
    values += SEMANTIC.get(name, lambda rng, v: [])(rng, value)
    return values


def declared(node: Node) -> dict[str, Parameter]:
    """Every declared parameter of ``node`` by full name."""
    return node.get_parameters_by_prefix("")


def snapshot(node: Node) -> dict[str, Any]:
    """Every declared parameter's value (arrays as lists)."""
    return {
        name: (list(parameter.value) if isinstance(parameter.value, (list, tuple, np.ndarray)) else parameter.value)
        for name, parameter in declared(node).items()
    }


def node_factories(fk_model_file) -> dict[str, Callable[..., Node]]:
    from fsp_ros.nodes.fk_node import FkNode
    from fsp_ros.nodes.ik_node import IkNode
    from fsp_ros.nodes.load_simulator import LoadSimulator
    from fsp_ros.nodes.saturation_monitor import SaturationMonitor

    return {
        "ik_node": IkNode,
        "fk_node": lambda **kw: FkNode(
            parameter_overrides=[Parameter("model_path", value=str(fk_model_file))], **kw
        ),
        "load_simulator": LoadSimulator,
        "saturation_monitor": SaturationMonitor,
    }


#: A valid change per node: proves the mechanism accepts what it should (then it is undone).
VALID_CHANGE = {
    "ik_node": ("wrench_timeout", 0.25),
    "fk_node": ("max_iterations", 12),
    "load_simulator": ("profile.step_force", 123.0),
    "saturation_monitor": ("warn_fraction", 0.8),
}


@pytest.mark.parametrize("node_name", ["ik_node", "fk_node", "load_simulator", "saturation_monitor"])
def test_every_parameter_refuses_invalid_values(node_name: str, fk_model_file) -> None:
    rng = np.random.default_rng(zlib.crc32(node_name.encode()))
    with isolated_domain() as domain, probe_context(domain) as context:
        node = node_factories(fk_model_file)[node_name](context=context)
        try:
            if node_name == "fk_node":  # its network is loaded from the first spin on: a method change is judged then
                executor = SingleThreadedExecutor(context=context)
                executor.add_node(node)
                assert spin_until(executor, lambda: node.started, 60.0), "fk_node's network was not loaded"
                executor.remove_node(node)
            before, config = snapshot(node), node.config
            refused = 0
            for name in sorted(declared(node)):
                descriptor = node.describe_parameter(name)
                candidates = invalid_values(name, before[name], descriptor, rng)
                assert candidates, name
                for _ in range(RANDOM_PER_PARAMETER):
                    candidates.append(candidates[int(rng.integers(len(candidates)))])
                for value in candidates:
                    result = node.set_parameters([Parameter(name, value=value)])[0]
                    assert not result.successful, f"{node_name}: {name} = {value!r} was accepted"
                    assert result.reason.strip(), f"{node_name}: {name} = {value!r} refused without a reason"
                    assert snapshot(node) == before, f"{node_name}: {name} = {value!r} changed the parameters"
                    assert node.config is config, f"{node_name}: {name} = {value!r} changed the configuration"
                    refused += 1
            # A set of changes with one bad value is refused as a whole.
            good_name, good_value = VALID_CHANGE[node_name]
            results = node.set_parameters_atomically(
                [Parameter(good_name, value=good_value), Parameter("warn_throttle", value=math.nan)]
            )
            assert not results.successful and results.reason
            assert snapshot(node) == before and node.config is config
            # The mechanism does accept a valid change.
            assert node.set_parameters([Parameter(good_name, value=good_value)])[0].successful
            assert node.get_parameter(good_name).value == good_value and node.config is not config
            assert node.set_parameters([Parameter(good_name, value=before[good_name])])[0].successful
            assert refused > 10 * len(declared(node))
        finally:
            node.destroy_node()


@pytest.mark.parametrize("node_name", ["ik_node", "load_simulator"])
def test_invalid_values_over_the_parameter_service_are_refused(node_name: str, fk_model_file) -> None:
    rng = np.random.default_rng(zlib.crc32(node_name.encode()) + 1)
    with isolated_domain() as domain, probe_context(domain) as context:
        node = node_factories(fk_model_file)[node_name](context=context)
        caller = rclpy.create_node("parameter_fuzzer", context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        executor.add_node(caller)
        try:
            client = AsyncParameterClient(caller, node.get_name())
            assert spin_until(executor, client.services_are_ready, 30.0), "parameter services not up"
            before, config = snapshot(node), node.config
            names = [str(n) for n in rng.choice(sorted(declared(node)), size=SERVICE_SAMPLE, replace=False)]
            for name in names:
                candidates = invalid_values(name, before[name], node.describe_parameter(name), rng)
                value = candidates[int(rng.integers(len(candidates)))]
                future = client.set_parameters([Parameter(name, value=value)])
                assert spin_until(executor, future.done, 30.0), f"no reply for {name}"
                (result,) = future.result().results
                assert not result.successful and result.reason.strip(), f"{name} = {value!r}"
            assert snapshot(node) == before and node.config is config
        finally:
            executor.shutdown(timeout_sec=1.0)
            caller.destroy_node()
            node.destroy_node()


# --- parameter sets that validate one by one but make the model degenerate --------------------------


def is_normal(value: float) -> bool:
    return math.isfinite(value) and abs(value) >= 2.2250738585072014e-308


def extreme(rng: np.random.Generator) -> float:
    """A positive double from anywhere in the range, subnormals included."""
    return float(10.0 ** rng.uniform(-322.0, 308.0))


def test_accepted_pzt_and_load_values_give_a_finite_command_at_home(platform) -> None:
    """Individually valid PZT and load values over the whole double range: a set the platform accepts
    gives finite forces, compression, voltages and commands at home (also clamped); a set whose
    k = E A / t, n d33 or m g is zero, subnormal or infinite (computed here) is refused."""
    from fsp_ros.core.command import Command, CommandPolicy, judge
    from fsp_ros.core.errors import ConfigError
    from fsp_ros.core.kinematics import solve_inverse

    rng = np.random.default_rng(15)
    accepted = refused = 0
    for _ in range(600):
        changes: dict[str, Any] = {}
        for name in ("elastic_modulus", "area", "thickness", "d33", "mass", "gravity"):
            if rng.random() < 0.5:
                changes[name] = extreme(rng)
        if rng.random() < 0.3:
            changes["layers"] = int(10.0 ** rng.uniform(0, 18))
        values = {name: changes.get(name, getattr(platform, name)) for name in (
            "elastic_modulus", "area", "thickness", "d33", "mass", "gravity", "layers")}
        stiffness = values["elastic_modulus"] * values["area"] / values["thickness"]
        stroke_per_volt = values["layers"] * values["d33"]
        weight = values["mass"] * values["gravity"]
        degenerate = not (is_normal(stiffness) and is_normal(stroke_per_volt) and is_normal(weight))
        try:
            candidate = platform.replace(**changes)
        except ConfigError as error:
            assert str(error), changes
            refused += 1
            continue
        assert not degenerate, f"accepted although k = {stiffness}, n d33 = {stroke_per_volt}, m g = {weight}"
        accepted += 1
        solution = solve_inverse(candidate, candidate.home_position, np.eye(3))
        for quantity in (solution.forces, solution.compression, solution.voltages, solution.commanded_lengths):
            assert np.all(np.isfinite(quantity)), changes
        for verdict in judge(candidate, solution, CommandPolicy(saturation_policy="clamp")):
            if isinstance(verdict, Command):
                for quantity in (verdict.lengths, verdict.forces, verdict.compression, verdict.voltages):
                    assert np.all(np.isfinite(quantity)), changes
    assert accepted > 50 and refused > 50, (accepted, refused)


DEGENERATE_SETS = {
    "stiffness underflows to 0": {"pzt.elastic_modulus": 1e-200, "pzt.area": 1e-200},
    "stiffness overflows": {"pzt.elastic_modulus": 1e300, "pzt.area": 1e300},
    "stroke per volt overflows": {"pzt.d33": 1e300, "pzt.layers": 10**10},
    "stroke per volt subnormal": {"pzt.d33": 1e-310},
    "weight underflows to 0": {"load.mass": 1e-200, "load.gravity": 1e-200},
    "weight overflows": {"load.mass": 1e3, "load.gravity": 1e306},
}


@pytest.mark.parametrize("label", sorted(DEGENERATE_SETS))
def test_ik_node_refuses_a_degenerate_model_under_clamp(label: str) -> None:
    from fsp_ros.nodes.ik_node import IkNode

    changes = DEGENERATE_SETS[label]
    with isolated_domain() as domain, probe_context(domain) as context:
        node = IkNode(context=context, parameter_overrides=[Parameter("saturation_policy", value="clamp")])
        try:
            before, config = snapshot(node), node.config
            result = node.set_parameters_atomically([Parameter(name, value=value) for name, value in changes.items()])
            assert not result.successful, f"{label}: {changes} accepted"
            assert any(word in result.reason for word in ("stiffness", "stroke per volt", "weight")), result.reason
            assert snapshot(node) == before and node.config is config
        finally:
            node.destroy_node()


def home_condition(platform) -> float:
    """Condition number of the statics Jacobian at home, from the hinges (rows [u, b x u])."""
    legs = platform.home_position + platform.platform_hinges - platform.base_hinges
    units = legs / np.linalg.norm(legs, axis=1, keepdims=True)
    jacobian = np.hstack([units, np.cross(platform.platform_hinges, units)])
    singular = np.linalg.svd(jacobian, compute_uv=False)
    return float(singular[0] / singular[-1])


def test_a_geometry_beyond_max_condition_number_at_home_is_refused(platform) -> None:
    from fsp_ros.core.errors import ConfigError
    from fsp_ros.nodes.ik_node import IkNode

    kappa = home_condition(platform)
    with isolated_domain() as domain, probe_context(domain) as context:
        # At start-up: a limit below the home pose's condition number.
        with pytest.raises(ConfigError, match="max_condition_number"):
            IkNode(context=context, parameter_overrides=[Parameter("max_condition_number", value=0.9 * kappa)])
        node = IkNode(context=context)
        try:
            before = snapshot(node)
            result = node.set_parameters([Parameter("max_condition_number", value=0.9 * kappa)])[0]
            assert not result.successful and "max_condition_number" in result.reason, result.reason
            # A geometry that passes the platform's own checks but is worse than the node's limit:
            # the platform hinges drawn towards one point (the legs nearly meet).
            squeezed = platform.platform_hinges * 0.02
            candidate = platform.replace(platform_hinges=squeezed, min_length=0.01, max_length=1.0)
            assert before["max_condition_number"] < home_condition(candidate) < 1e6
            result = node.set_parameters_atomically([
                Parameter("geometry.platform_hinges", value=squeezed.ravel().tolist()),
                Parameter("leg.min_length", value=0.01), Parameter("leg.max_length", value=1.0),
            ])
            assert not result.successful and "max_condition_number" in result.reason, result.reason
            assert snapshot(node) == before
            assert node.set_parameters([Parameter("max_condition_number", value=1.1 * kappa)])[0].successful
        finally:
            node.destroy_node()


# --- parameters files: duplicate keys --------------------------------------------------------------


@pytest.mark.parametrize("where", ["top", "nested", "section"])
def test_duplicate_keys_in_a_parameters_file_are_refused(tmp_path, where: str) -> None:
    from fsp_ros.core.errors import ConfigError
    from fsp_ros.core.platform import load_parameters_file

    body = {
        "top": "/**:\n  ros__parameters:\n    load:\n      mass: 50.0\n    load:\n      mass: 5000.0\n",
        "nested": "/**:\n  ros__parameters:\n    load:\n      mass: 50.0\n      mass: 5000.0\n",
        "section": "/**:\n  ros__parameters:\n    a: 1\n/**:\n  ros__parameters:\n    a: 2\n",
    }[where]
    path = tmp_path / "params.yaml"
    path.write_text(body)
    with pytest.raises(ConfigError, match="duplicate key"):
        load_parameters_file(path)


# --- numeric text for doubles (ros2 param dump -> ros2 param load, ros2/rclpy issue 1672) ----------


def test_numeric_text_for_a_double_is_kept_as_the_double(platform) -> None:
    from fsp_ros.nodes.ik_node import IkNode

    with isolated_domain() as domain, probe_context(domain) as context:
        node = IkNode(context=context)
        try:
            assert "numeric text" in node.describe_parameter("pzt.area").additional_constraints
            for text, number in (("4e-05", 4e-05), ("3.5E-5", 3.5e-05), (" 5e-05", 5e-05)):
                result = node.set_parameters([Parameter("pzt.area", value=text)])[0]
                assert result.successful, result.reason
                parameter = node.get_parameter("pzt.area")
                assert parameter.type_ == Parameter.Type.DOUBLE and parameter.value == number
                assert node.config.platform.area == number
            for text in ("4e-05x", "nan", "inf", "1_0", "0x10", ""):
                assert not node.set_parameters([Parameter("pzt.area", value=text)])[0].successful, text
            hinges = platform.base_hinges.ravel().tolist()
            as_text = "[" + ", ".join(repr(v) for v in hinges) + "]"
            # The same at start-up: a quoted number in a parameters file reaches the node as text.
            started = IkNode(context=context, parameter_overrides=[Parameter("pzt.d33", value="6e-10")])
            try:
                assert started.get_parameter("pzt.d33").value == 6e-10 and started.config.platform.d33 == 6e-10
            finally:
                started.destroy_node()
            assert node.set_parameters([Parameter("geometry.base_hinges", value=as_text)])[0].successful
            assert list(node.get_parameter("geometry.base_hinges").value) == hinges
        finally:
            node.destroy_node()


def test_dump_then_load_with_rclpy_s_loader_round_trips(tmp_path, platform) -> None:
    """What ``ros2 param dump`` writes and ``ros2 param load`` sends (rclpy's own loader), over the
    parameter service of a running node; and the shipped file the same way."""
    import yaml
    from rclpy.parameter import parameter_dict_from_yaml_file

    from fsp_ros.core.platform import default_config_path
    from fsp_ros.nodes.ik_node import IkNode

    with isolated_domain() as domain, probe_context(domain) as context:
        node = IkNode(context=context)
        caller = rclpy.create_node("param_loader", context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        executor.add_node(caller)
        try:
            client = AsyncParameterClient(caller, node.get_name())
            assert spin_until(executor, client.services_are_ready, 30.0)
            before = snapshot(node)
            dump = tmp_path / "dump.yaml"
            dump.write_text(yaml.dump({"/ik_node": {"ros__parameters": before}}))
            for path, section in ((dump, "/ik_node"), (default_config_path(), "/**")):
                loaded = parameter_dict_from_yaml_file(str(path), target_nodes=[section])
                if path == dump:  # the control: rclpy's loader does turn pzt.area into text
                    assert loaded["pzt.area"].value.type == Parameter.Type.STRING.value
                writable = [
                    Parameter.from_parameter_msg(message) for name, message in loaded.items()
                    if name in before and not node.describe_parameter(name).read_only
                ]
                assert len(writable) >= 15
                future = client.set_parameters(writable)
                assert spin_until(executor, future.done, 30.0)
                results = future.result().results
                failed = [(p.name, r.reason) for p, r in zip(writable, results, strict=True) if not r.successful]
                assert not failed, failed
                after = {name: list(v) if isinstance(v, array.array) else v for name, v in snapshot(node).items()}
                assert after == before
                for name, value in before.items():
                    assert Parameter.Type.from_parameter_value(node.get_parameter(name).value) == \
                        Parameter.Type.from_parameter_value(value), name
        finally:
            executor.shutdown(timeout_sec=1.0)
            caller.destroy_node()
            node.destroy_node()
