"""The shipped parameters files against the nodes' declared parameters: one source for every default.

Each node's section of config/fsp_params.yaml names every parameter the node declares (besides the
shared platform model of the ``/**`` section) with exactly the declared default, so the file a user
copies and the defaults a node starts with cannot drift apart; config/realistic_plant.yaml only names
parameters load_simulator declares, each accepted by its spec.
"""

from __future__ import annotations

import importlib

import pytest

from fsp_ros.core.platform import SHARED_SECTION, default_config_path, load_parameters_file
from fsp_ros.nodes import NODES
from fsp_ros.nodes.node import node_specs
from fsp_ros.nodes.parameters import ParameterSpec

SHIPPED = default_config_path()


def declared(node: str) -> dict[str, ParameterSpec]:
    """The parameters ``node`` declares, by name."""
    module = importlib.import_module(f"fsp_ros.nodes.{node}")
    return {spec.name: spec for spec in node_specs(module.SPECS)}


def own_section(path, node: str) -> dict[str, object]:
    """The values of ``node``'s own section of a parameters file (flat dotted names)."""
    return load_parameters_file(path, f"/**/{node}")


@pytest.mark.parametrize("node", list(NODES))
def test_each_node_section_names_every_declared_parameter_with_its_default(node: str) -> None:
    specs = declared(node)
    shared = load_parameters_file(SHIPPED, SHARED_SECTION)
    section = own_section(SHIPPED, node)
    unknown = sorted(set(section) - set(specs))
    assert not unknown, f"{node}'s section sets parameters it does not declare: {unknown}"
    missing = sorted(name for name in specs if name not in section and name not in shared)
    assert not missing, f"{node}'s section lacks declared parameters: {missing}"
    for name, value in section.items():
        default = specs[name].default
        assert value == default and type(value) is type(default), (
            f"{node}: {name} is {value!r} in {SHIPPED.name}, declared default {default!r}")


def test_the_shared_section_is_the_model_the_nodes_declare() -> None:
    shared = load_parameters_file(SHIPPED, SHARED_SECTION)
    for node in NODES:
        specs = declared(node)
        for name, value in shared.items():
            if name in specs:
                assert specs[name].default == value, (node, name)


def test_the_realistic_plant_file_sets_only_what_load_simulator_declares_and_accepts() -> None:
    path = SHIPPED.with_name("realistic_plant.yaml")
    specs = declared("load_simulator")
    values = own_section(path, "load_simulator")
    assert values, "realistic_plant.yaml sets nothing for load_simulator"
    for name, value in values.items():
        assert name in specs, f"realistic_plant.yaml sets {name}, which load_simulator does not declare"
        assert specs[name].check(value) is None, specs[name].check(value)
