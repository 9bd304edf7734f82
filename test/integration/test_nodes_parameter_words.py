"""Choice parameters typed as users type them: through rclpy's own loader (``ros2 param dump`` ->
``ros2 param load``), ``ros2 param set``, ``-p`` and ``--params-file`` as rcl parses them, and a
node process."""

from __future__ import annotations

import signal
import time
from pathlib import Path

import pytest
import rclpy
import yaml
from rclpy.context import Context
from rclpy.parameter import Parameter, parameter_dict_from_yaml_file
from ros_harness import isolated_domain

from fsp_ros.nodes.ik_node import IkNode
from fsp_ros.nodes.load_simulator import LoadSimulator
from fsp_ros.nodes.saturation_monitor import SaturationMonitor
from fsp_ros.tools.processes import NodeProcess
from fsp_ros.tools.ros_context import probe_context

#: Nodes whose choice parameters are tried here (fk_node's methods but newton need a network).
NODES = {"ik_node": IkNode, "load_simulator": LoadSimulator, "saturation_monitor": SaturationMonitor}


def choices_of(node) -> list[tuple[str, str, bool]]:
    """(name, choice, read-only) of every choice of every choice parameter of ``node``."""
    return [
        (spec.name, choice, spec.read_only)
        for spec in node._specs.values() if spec.choices is not None for choice in spec.choices
    ]


def loaded(path: Path, section: str) -> dict[str, Parameter]:
    """What ``ros2 param load`` sends: rclpy's loader, each value as a Parameter."""
    return {name: Parameter.from_parameter_msg(message)
            for name, message in parameter_dict_from_yaml_file(str(path), target_nodes=[section]).items()}


@pytest.mark.parametrize("node_name", sorted(NODES))
def test_every_choice_round_trips_through_rclpy_s_loader(tmp_path, node_name: str) -> None:
    """Each choice as ``ros2 param dump`` writes it (quoted where YAML needs it) and as a user writes
    it (unquoted), loaded by rclpy's loader: set at run time, or given at start-up when read-only."""
    with isolated_domain() as domain, probe_context(domain) as context:
        node = NODES[node_name](context=context)
        try:
            cases = choices_of(node)
            assert cases
            for name, choice, read_only in cases:
                for text in (yaml.dump({f"/{node_name}": {"ros__parameters": {name: choice}}}),
                             f"/{node_name}:\n  ros__parameters:\n    {name}: {choice}\n"):
                    path = tmp_path / "params.yaml"
                    path.write_text(text)
                    parameter = loaded(path, f"/{node_name}")[name]
                    if read_only:
                        started = NODES[node_name](context=context, parameter_overrides=[parameter])
                        try:
                            assert started.get_parameter(name).value == choice, (name, text)
                        finally:
                            started.destroy_node()
                    else:
                        result = node.set_parameters([parameter])[0]
                        assert result.successful, (name, text, result.reason)
                        assert node.get_parameter(name).value == choice, (name, text)
        finally:
            node.destroy_node()


def test_feedback_correction_off_as_ros2_param_set_sends_it(platform) -> None:
    """``ros2 param set /ik_node feedback_correction off`` sends the boolean false."""
    with isolated_domain() as domain, probe_context(domain) as context:
        node = IkNode(context=context)
        try:
            for word in ("off", "Off", "OFF", "no", "false"):
                sent = yaml.safe_load(word)
                assert sent is False
                assert node.set_parameters([Parameter("feedback_correction", value=sent)])[0].successful, word
                assert node.get_parameter("feedback_correction").value == "off"
                assert node.config.controller.correction_mode == "off"
                assert node.set_parameters([Parameter("feedback_correction", value="integral")])[0].successful
            # "on" is no choice: true is refused (by rclpy's type check), the value stays
            assert not node.set_parameters([Parameter("feedback_correction", value=True)])[0].successful
            assert node.get_parameter("feedback_correction").value == "integral"
        finally:
            node.destroy_node()


def rcl_context(domain: int, arguments: list[str]) -> Context:
    context = Context()
    rclpy.init(args=["test", "--ros-args", *arguments], context=context, domain_id=domain)
    return context


@pytest.mark.parametrize("how", ["p", "file", "file_quoted"])
def test_feedback_correction_off_at_start_up_as_rcl_parses_it(tmp_path, how: str) -> None:
    path = tmp_path / "params.yaml"
    value = "'off'" if how == "file_quoted" else "off"
    path.write_text(f"/**:\n  ros__parameters:\n    feedback_correction: {value}\n    saturation_policy: clamp\n")
    arguments = ["-p", "feedback_correction:=off"] if how == "p" else ["--params-file", str(path)]
    with isolated_domain() as domain:
        context = rcl_context(domain, arguments)
        try:
            node = IkNode(context=context)
            try:
                assert node.get_parameter("feedback_correction").value == "off"
            finally:
                node.destroy_node()
        finally:
            rclpy.try_shutdown(context=context)


def wait_for(process: NodeProcess, text: str, timeout: float = 60.0) -> bool:
    deadline = time.monotonic() + timeout
    while text not in process.output():
        if not process.running() or time.monotonic() > deadline:
            return False
        time.sleep(0.05)
    return True


def test_an_ik_node_process_starts_with_feedback_correction_off(tmp_path) -> None:
    with isolated_domain() as domain:
        process = NodeProcess("ik_node", domain, tmp_path, ["-p", "feedback_correction:=off"]).start()
        try:
            assert wait_for(process, "ready:"), process.output()
        finally:
            code = process.stop(signal.SIGINT, timeout=10.0)
        assert code == 0, process.output()


@pytest.mark.parametrize(("override", "hint"), [("saturation_policy:=yes", "quote the text"),
                                                ("frame_id:=on", "quote the text"),
                                                ("load.mass:=50", "decimal point")])
def test_a_word_yaml_reads_as_another_type_stops_the_start_with_the_right_hint(tmp_path, override, hint) -> None:
    with isolated_domain() as domain:
        process = NodeProcess("ik_node", domain, tmp_path, ["-p", override]).start()
        code = process.wait(timeout=60.0)
    output = process.output()
    errors = [line for line in output.splitlines() if line.startswith("error:")]
    assert code == 2 and len(errors) == 1 and hint in errors[0], output
    assert "Traceback" not in output
