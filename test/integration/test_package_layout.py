"""A real `colcon build` of a copy of the package installs what `ros2 run` looks for."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from fsp_ros.nodes import EXECUTABLES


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
