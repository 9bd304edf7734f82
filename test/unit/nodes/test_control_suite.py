"""control_suite's command line: which nodes it runs, in which order (no ROS graph needed)."""

from __future__ import annotations

import pytest

from fsp_ros.nodes import CONTROL_LOOP, NODES
from fsp_ros.nodes.control_suite import SUITE_NODES, chosen_nodes


def test_the_suite_can_run_every_node_and_defaults_to_the_control_loop() -> None:
    assert set(SUITE_NODES) == set(NODES)
    assert chosen_nodes([]) == CONTROL_LOOP
    assert chosen_nodes(["--ros-args", "-p", "ik_node"]) == CONTROL_LOOP  # after --ros-args: ROS's


def test_named_nodes_start_in_the_suite_order_whatever_the_command_line_order() -> None:
    assert chosen_nodes(["platform_visualizer", "fk_node", "ik_node", "--ros-args"]) == (
        "ik_node", "fk_node", "platform_visualizer")
    for name in NODES:
        assert SUITE_NODES[name].__module__ == NODES[name].split(":")[0]  # the same class as the executable


@pytest.mark.parametrize(("arguments", "problem"), [
    (["planner"], "unknown node 'planner'"),
    (["ik_node", "ik_node"], "named twice"),
    (["-p"], "unknown node '-p'"),
])
def test_a_bad_list_says_why(arguments: list[str], problem: str) -> None:
    verdict = chosen_nodes(arguments)
    assert isinstance(verdict, str) and problem in verdict
