"""fsp_ros: kinematics, piezo compensation and ROS 2 nodes for a flexible Stewart platform.

The package has four rooms, with imports running one way (tools -> nodes -> learning -> core):

- :mod:`fsp_ros.core`: the model and its decisions, numpy only (no ROS);
- :mod:`fsp_ros.learning`: the forward-kinematics network (torch only inside training);
- :mod:`fsp_ros.nodes`: the rclpy nodes, thin glue around the core;
- :mod:`fsp_ros.tools`: the command line (``python -m fsp_ros``), report, benchmarks and demo.

The public API below is the ROS-free core: everything a script needs to compute commands and
poses without a running ROS graph.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from fsp_ros.core.command import Command, CommandPolicy, Refusal, judge
    from fsp_ros.core.errors import ConfigError, FspError, LegLengthError, ModelFileError, PoseError
    from fsp_ros.core.forward import ForwardSolution, solve_forward
    from fsp_ros.core.kinematics import InverseSolution, check_limits, solve_inverse
    from fsp_ros.core.platform import Platform, load_platform

#: The public API and the core module of each name: imported when first used, so that importing any
#: part of the package (a node executable's start, ``setup.py``) does not load numpy first.
_PUBLIC = {
    **dict.fromkeys(("Command", "CommandPolicy", "Refusal", "judge"), "fsp_ros.core.command"),
    **dict.fromkeys(("ConfigError", "FspError", "LegLengthError", "ModelFileError", "PoseError"), "fsp_ros.core.errors"),
    **dict.fromkeys(("ForwardSolution", "solve_forward"), "fsp_ros.core.forward"),
    **dict.fromkeys(("InverseSolution", "check_limits", "solve_inverse"), "fsp_ros.core.kinematics"),
    **dict.fromkeys(("Platform", "load_platform"), "fsp_ros.core.platform"),
}


def __getattr__(name: str) -> Any:
    """A name of the public API, from its core module on first use."""
    if name not in _PUBLIC:
        raise AttributeError(f"module 'fsp_ros' has no attribute {name!r}")
    value = getattr(importlib.import_module(_PUBLIC[name]), name)
    globals()[name] = value
    return value


def _package_version() -> str:
    """The installed distribution's version; in a source tree, the version in its package.xml (the
    one place the version is written)."""
    from importlib.metadata import PackageNotFoundError, version
    from pathlib import Path
    from xml.etree import ElementTree

    try:
        return version("fsp_ros")
    except PackageNotFoundError:
        manifest = Path(__file__).resolve().parents[1] / "package.xml"
        return ElementTree.parse(manifest).getroot().findtext("version", "").strip()


__version__ = _package_version()

__all__ = [
    "Command",
    "CommandPolicy",
    "ConfigError",
    "ForwardSolution",
    "FspError",
    "InverseSolution",
    "LegLengthError",
    "ModelFileError",
    "Platform",
    "PoseError",
    "Refusal",
    "check_limits",
    "judge",
    "load_platform",
    "solve_forward",
    "solve_inverse",
]
