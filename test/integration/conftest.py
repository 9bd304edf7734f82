"""Fixtures shared by the integration test modules (the helpers are in ``ros_harness``)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from ros_harness import REPOSITORY


@pytest.fixture(scope="session")
def colcon_install(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``install/fsp_ros`` of a real ``colcon build`` of a copy of the sources.

    The copy is laid out as the repository is, the interface package ``fsp_interfaces`` inside the
    package's directory, and built as a ROS workspace builds it (README, "Building in a ROS
    workspace"): ``colcon build --paths src/fsp_ros src/fsp_ros/fsp_interfaces``. Its install holds
    both packages, ``install/fsp_interfaces`` next to the prefix returned.
    """
    workspace = tmp_path_factory.mktemp("nodes_ws")
    source = workspace / "src" / "fsp_ros"
    source.mkdir(parents=True)
    for name in ("package.xml", "setup.py", "setup.cfg", "resource", "fsp_ros", "config", "fsp_interfaces"):
        origin = REPOSITORY / name
        if origin.is_dir():
            shutil.copytree(origin, source / name, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy2(origin, source / name)
    # CMake finds the ROS packages of the virtualenv (the wheels' ament index in <venv>/share) only
    # through AMENT_PREFIX_PATH.
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    environment = dict(os.environ, AMENT_PREFIX_PATH=os.pathsep.join(dict.fromkeys([*prefixes, sys.prefix])))
    colcon = Path(sys.executable).parent / "colcon"
    result = subprocess.run(
        [str(colcon), "build", "--paths", "src/fsp_ros", "src/fsp_ros/fsp_interfaces",
         "--event-handlers", "console_direct-"],
        cwd=workspace, env=environment, capture_output=True, text=True, timeout=600,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    return workspace / "install" / "fsp_ros"
