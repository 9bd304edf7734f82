"""``source env.sh`` gives the environment of a Jazzy user: the ament index resolves every message
package the package's code imports (the wheels' index in the virtualenv's ``share``), and fsp_ros."""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
from pathlib import Path
from xml.etree import ElementTree

REPO = Path(__file__).resolve().parents[2]
#: Interface kinds a ROS package's Python module exposes.
KINDS = ("msg", "srv")


def _used_interfaces() -> dict[str, set[tuple[str, str]]]:
    """package -> {(kind, name)} of every ``from <package>.msg|srv import ...`` in fsp_ros."""
    used: dict[str, set[tuple[str, str]]] = {}
    for path in (REPO / "fsp_ros").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.count(".") == 1:
                package, kind = node.module.split(".")
                if kind in KINDS:
                    used.setdefault(package, set()).update((kind, alias.name) for alias in node.names)
    return used


RESOLVE = """
import json, os, sys
from ament_index_python.packages import get_package_share_directory, get_packages_with_prefixes
packages = json.loads(sys.argv[1])
print(json.dumps({
    "shares": {name: get_package_share_directory(name) for name in [*packages, "fsp_ros"]},
    "indexed": sorted(get_packages_with_prefixes()),
    "ROS_DISTRO": os.environ.get("ROS_DISTRO"),
    "ROS_VERSION": os.environ.get("ROS_VERSION"),
}))
"""


def test_the_sourced_environment_resolves_every_message_package_the_nodes_use() -> None:
    used = _used_interfaces()
    assert {"geometry_msgs", "sensor_msgs", "std_msgs", "diagnostic_msgs", "visualization_msgs",
            "rcl_interfaces"} <= set(used)
    environment = {key: value for key, value in os.environ.items() if key not in ("AMENT_PREFIX_PATH", "ROS_DISTRO")}
    environment["VIRTUAL_ENV"] = sys.prefix  # the environment these tests run in
    result = subprocess.run(
        ["bash", "-c", 'source "$0" && exec python -c "$1" "$2"', str(REPO / "env.sh"), RESOLVE, json.dumps(sorted(used))],
        env=environment, capture_output=True, text=True, timeout=120, cwd=REPO,
    )
    assert result.returncode == 0, result.stderr
    found = json.loads(result.stdout)
    assert found["ROS_DISTRO"] == "jazzy" and found["ROS_VERSION"] == "2"
    assert set(used) <= set(found["indexed"])
    for package, interfaces in used.items():
        share = Path(found["shares"][package])
        for kind, name in interfaces:
            assert (share / kind / f"{name}.{kind}").is_file(), (package, kind, name)
    assert Path(found["shares"]["fsp_ros"]) == REPO / "install" / "fsp_ros" / "share" / "fsp_ros"


def test_sourcing_twice_adds_the_virtualenv_once() -> None:
    environment = {key: value for key, value in os.environ.items() if key != "AMENT_PREFIX_PATH"}
    environment["VIRTUAL_ENV"] = sys.prefix
    result = subprocess.run(
        ["bash", "-c", 'source "$0" && source "$0" && echo "$AMENT_PREFIX_PATH"', str(REPO / "env.sh")],
        env=environment, capture_output=True, text=True, timeout=60, cwd=REPO,
    )
    assert result.returncode == 0, result.stderr
    prefixes = result.stdout.strip().split(":")
    assert prefixes.count(sys.prefix) == 1
    assert str(REPO / "install" / "fsp_ros") in prefixes


def test_package_xml_declares_every_message_package_used() -> None:
    root = ElementTree.parse(REPO / "package.xml").getroot()
    declared = {element.text for element in root.iter("exec_depend")}
    assert set(_used_interfaces()) <= declared
