"""control_suite from a real colcon install: the nodes it runs in one process, its command line, and
that a node which cannot start stops the whole process with one line. (The control loop itself, run
by the suite and by four processes, is test_controller_processes.py.)"""

from __future__ import annotations

import os
import subprocess
import time

import pytest
from ros_harness import Harness, ros_context

from fsp_ros.core.platform import default_config_path
from fsp_ros.nodes import CONTROL_LOOP, NODES
from fsp_ros.tools.processes import NodeProcesses, node_environment

START = 120.0  # s


def _run(colcon_install, arguments: list[str], tmp_path) -> subprocess.CompletedProcess[str]:
    executable = colcon_install / "lib" / "fsp_ros" / "control_suite"
    return subprocess.run(
        [str(executable), *arguments], env=node_environment(colcon_install, 0, tmp_path / "ros_home"),
        capture_output=True, text=True, timeout=120,
    )


def test_help_names_every_node_and_the_default_set(colcon_install, tmp_path) -> None:
    result = _run(colcon_install, ["--help"], tmp_path)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("usage: ros2 run fsp_ros control_suite")
    for name in NODES:
        assert name in result.stdout
    assert f"default {' '.join(CONTROL_LOOP)}" in result.stdout


@pytest.mark.parametrize(("arguments", "reason"), [
    (["ik_node", "planner"], "unknown node 'planner'"),
    (["fk_node", "fk_node"], "node 'fk_node' named twice"),
])
def test_a_bad_node_list_is_one_line_and_exit_2(colcon_install, tmp_path, arguments, reason) -> None:
    result = _run(colcon_install, arguments, tmp_path)
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [result.stderr.strip()]
    assert reason in result.stderr


def test_a_node_that_cannot_start_stops_the_suite_with_its_reason(colcon_install, tmp_path) -> None:
    # fk_node starts third: ik_node and load_simulator are already built and must be cleaned up
    arguments = ["--ros-args", "--params-file", str(default_config_path(colcon_install)), "-p", "method:=magic"]
    result = _run(colcon_install, arguments, tmp_path)
    assert result.returncode == 2, result.stdout + result.stderr
    errors = [line for line in result.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and "method" in errors[0] and "magic" in errors[0], result.stderr
    assert "Traceback" not in result.stdout + result.stderr


def test_a_node_that_fails_as_it_starts_stops_the_suite_with_its_own_reason(colcon_install, tmp_path) -> None:
    # fk_node's model is loaded in the background in milliseconds and fails; saturation_monitor and
    # platform_visualizer are built after fk_node on the same context: their start-up must not
    # turn the failure into rcl's "context is invalid"
    model = tmp_path / "model.npz"
    model.write_bytes(b"not a model")
    arguments = ["--ros-args", "--params-file", str(default_config_path(colcon_install)), "-p", f"model_path:={model}"]
    result = _run(colcon_install, ["ik_node", "fk_node", "saturation_monitor", "platform_visualizer", *arguments], tmp_path)
    assert result.returncode == 2, result.stdout + result.stderr
    errors = [line for line in result.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and "corrupt" in errors[0] and str(model) in errors[0], result.stderr
    assert "Traceback" not in result.stdout + result.stderr


def test_the_named_nodes_run_in_one_process_and_answer_by_name(colcon_install, tmp_path) -> None:
    with ros_context() as (context, domain), NodeProcesses(colcon_install, domain, tmp_path / "logs") as nodes:
        pid = nodes.start("control_suite", options=["saturation_monitor", "ik_node"])
        rig = Harness(context)
        try:
            chosen = {"/ik_node", "/saturation_monitor"}
            assert rig.spin_until(lambda: chosen <= set(rig.diagnostics) and not nodes.exited(), START), (
                nodes.exited(), nodes.log_tails())
            # the parameter service of each node is served by the one process
            rig.set_parameter("ik_node", "hold_rate", 20.0)
            status = rig.fresh_status("/ik_node")
            assert status.name == "/ik_node"
            time.sleep(1.0)
            rig.spin_until(lambda: False, timeout=1.0)
            others = {f"/{name}" for name in NODES} - chosen
            assert not others & set(rig.diagnostics), sorted(rig.diagnostics)
            log = nodes.log_tail("control_suite", 200)
            # start-up order is the suite's, whatever order the command line named them in
            assert log.index("[ik_node]: ready") < log.index("[saturation_monitor]: ready"), log
        finally:
            rig.close()
        assert os.path.exists(f"/proc/{pid}")
    assert nodes.exit_codes == {"control_suite": 0}, nodes.log_tails()
