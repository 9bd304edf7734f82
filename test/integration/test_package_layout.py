"""A real `colcon build` of a copy of the package installs what `ros2 run` looks for."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from fsp_ros.nodes import EXECUTABLES
from fsp_ros.tools.processes import node_environment


@pytest.fixture(scope="module")
def install(colcon_install: Path) -> Path:
    """The install prefix (``install/``) of the real colcon build of a copy of the sources."""
    return colcon_install.parent


def test_executables_are_where_ros2_run_looks(install: Path) -> None:
    for name in EXECUTABLES:
        executable = install / "fsp_ros" / "lib" / "fsp_ros" / name
        assert executable.is_file(), name
        assert os.access(executable, os.X_OK), name


def test_ament_index_and_share_files(install: Path) -> None:
    share = install / "fsp_ros" / "share"
    assert (share / "ament_index" / "resource_index" / "packages" / "fsp_ros").is_file()
    assert (share / "fsp_ros" / "package.xml").is_file()
    assert (share / "fsp_ros" / "config" / "fsp_params.yaml").is_file()
    assert (share / "fsp_ros" / "config" / "fsp_platform.rviz").is_file()
    for profile in ("fastdds_loopback_udp.xml", "fastdds_two_hosts.xml"):  # the Fast DDS profiles
        assert (share / "fsp_ros" / "config" / profile).is_file(), profile
    assert (install / "setup.bash").is_file()


def test_package_is_found_through_the_ament_index(install: Path) -> None:
    # What `ros2 run fsp_ros ik_node` does: prefix from the ament index, then lib/<package>/<exe>.
    script = (
        "from ament_index_python.packages import get_package_prefix, get_package_share_directory;"
        "import os;"
        "prefix = get_package_prefix('fsp_ros');"
        "print(os.path.join(prefix, 'lib', 'fsp_ros', 'ik_node'));"
        "print(get_package_share_directory('fsp_ros'))"
    )
    env = dict(os.environ, AMENT_PREFIX_PATH=str(install / "fsp_ros"))
    result = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    executable, share = result.stdout.split()
    assert Path(executable) == install / "fsp_ros" / "lib" / "fsp_ros" / "ik_node"
    assert Path(share) == install / "fsp_ros" / "share" / "fsp_ros"


#: Imports the controller's action and service as a node does, loads their C type supports and
#: round-trips a message of each through CDR; prints what the test checks, as JSON.
INTERFACES_SCRIPT = """
import json
import fsp_interfaces
from fsp_interfaces.action import MoveTo
from fsp_interfaces.srv import CheckPose
from rclpy.serialization import deserialize_message, serialize_message
from rclpy.type_support import check_for_type_support

check_for_type_support(MoveTo)
check_for_type_support(CheckPose)
result = MoveTo.Result(code=MoveTo.Result.PREEMPTED, reason='a newer goal', settle_time=0.25)
response = CheckPose.Response(reachable=False, failing_leg=4, limit_layer='stroke', stroke_headroom=[1e-6] * 6)
result_back = deserialize_message(serialize_message(result), MoveTo.Result)
response_back = deserialize_message(serialize_message(response), CheckPose.Response)
print(json.dumps({
    'module': fsp_interfaces.__file__,
    'codes': {name: getattr(MoveTo.Result, name) for name in (
        'SUCCEEDED', 'REFUSED', 'CANCELLED', 'PREEMPTED', 'ABORTED_FOLLOWING_ERROR', 'ABORTED_FAULT',
        'ABORTED_TIMEOUT')},
    'goal': MoveTo.Goal.get_fields_and_field_types(),
    'feedback': list(MoveTo.Feedback.get_fields_and_field_types()),
    'request': CheckPose.Request.get_fields_and_field_types(),
    'response': CheckPose.Response.get_fields_and_field_types(),
    'result_back': [result_back.code, result_back.reason, result_back.settle_time],
    'response_back': [response_back.failing_leg, response_back.limit_layer, list(response_back.stroke_headroom)],
}))
"""
#: The environment variables a sourced install puts packages on.
PATH_VARIABLES = ("PYTHONPATH", "AMENT_PREFIX_PATH", "CMAKE_PREFIX_PATH", "COLCON_PREFIX_PATH", "LD_LIBRARY_PATH")


def holds_fsp_interfaces(entry: str) -> bool:
    """Whether a path entry is (a part of) an install of fsp_interfaces."""
    where = Path(entry)
    return ((where / "fsp_interfaces").is_dir() or (where / "share" / "fsp_interfaces").is_dir()
            or (where / "libfsp_interfaces__rosidl_generator_c.so").is_file())


def without_other_interface_installs(monkeypatch: pytest.MonkeyPatch) -> dict[str, str]:
    """This process's environment without any fsp_interfaces install on its paths (the repository's
    own, if sourced), so only the build under test can provide it; also set so for node_environment."""
    for variable in PATH_VARIABLES:
        kept = [p for p in os.environ.get(variable, "").split(os.pathsep) if p and not holds_fsp_interfaces(p)]
        if kept:
            monkeypatch.setenv(variable, os.pathsep.join(kept))
        else:
            monkeypatch.delenv(variable, raising=False)
    return dict(os.environ)


def check_interfaces(output: str, install: Path) -> None:
    found = json.loads(output)
    assert Path(found["module"]).is_relative_to(install / "fsp_interfaces"), found["module"]
    assert found["codes"] == {
        "SUCCEEDED": 0, "REFUSED": 1, "CANCELLED": 2, "PREEMPTED": 3, "ABORTED_FOLLOWING_ERROR": 4,
        "ABORTED_FAULT": 5, "ABORTED_TIMEOUT": 6,
    }
    assert found["goal"] == {
        "target": "geometry_msgs/PoseStamped", "speed_scale": "double", "position_tolerance": "double",
        "orientation_tolerance": "double",
    }
    assert found["feedback"] == [
        "setpoint", "estimate", "estimate_valid", "distance_remaining", "angle_remaining", "time_remaining",
        "following_error",
    ]
    assert found["request"] == {
        "poses": "sequence<geometry_msgs/PoseStamped>", "use_start": "boolean", "start": "geometry_msgs/PoseStamped",
    }
    assert found["response"] == {
        "reachable": "boolean", "reason": "string", "failing_pose": "uint32", "failing_time": "double",
        "failing_leg": "int32", "limit_layer": "string", "duration": "double",
        "stroke_headroom": "sequence<double>", "voltage_headroom": "sequence<double>",
    }
    assert found["result_back"] == [3, "a newer goal", 0.25]
    assert found["response_back"] == [4, "stroke", [1e-6] * 6]


def test_interface_package_is_installed_and_imports_from_setup_bash(
    install: Path, monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    share = install / "fsp_interfaces" / "share"
    assert (share / "ament_index" / "resource_index" / "packages" / "fsp_interfaces").is_file()
    assert (share / "fsp_interfaces" / "action" / "MoveTo.action").is_file()
    assert (share / "fsp_interfaces" / "srv" / "CheckPose.srv").is_file()
    environment = without_other_interface_installs(monkeypatch)
    result = subprocess.run(
        ["bash", "-c", 'source "$0/setup.bash" && exec "$1" -c "$2"', str(install), sys.executable, INTERFACES_SCRIPT],
        env=environment, capture_output=True, text=True, timeout=120, cwd=tmp_path,
    )
    assert result.returncode == 0, result.stderr
    check_interfaces(result.stdout, install)


def test_node_processes_get_the_interface_package_without_a_sourced_install(
    colcon_install: Path, install: Path, monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    # What a NodeProcess started from the install gets: node_environment of the fsp_ros prefix alone.
    without_other_interface_installs(monkeypatch)
    environment = node_environment(colcon_install, 0)
    result = subprocess.run(
        [sys.executable, "-c", INTERFACES_SCRIPT], env=environment, capture_output=True, text=True, timeout=120,
        cwd=tmp_path,
    )
    assert result.returncode == 0, result.stderr
    check_interfaces(result.stdout, install)
