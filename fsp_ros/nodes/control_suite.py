"""The control loop's nodes in one process, spun by one executor.

Runs ik_node, load_simulator, fk_node and saturation_monitor (or those named before ``--ros-args``;
they start in this order, platform_visualizer last) with their own names, topics, parameters and statuses, exactly as
the separate executables do: the same parameters file configures them (each node reads its
section), ``ros2 param set /ik_node ...`` reaches each by name. One process saves the transport
between processes and their scheduling on a small machine; its callbacks share one thread, so a
slow callback of one node delays the others (``python -m fsp_ros bench --only controller``
compares the two). A fatal error of any node stops them all, with exit code 2. Do not rename the
nodes with ``-r __node:=``: the remapping would give all of them one name.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from fsp_ros.nodes import CONTROL_LOOP
from fsp_ros.nodes.fk_node import FkNode
from fsp_ros.nodes.ik_node import IkNode
from fsp_ros.nodes.load_simulator import LoadSimulator
from fsp_ros.nodes.node import COMMON_SPECS
from fsp_ros.nodes.platform_visualizer import PlatformVisualizer
from fsp_ros.nodes.runner import START_FAILURE, NodeFactory, run
from fsp_ros.nodes.saturation_monitor import SaturationMonitor

#: node name -> class, in start-up order: the nodes the suite can run.
SUITE_NODES: dict[str, NodeFactory] = {
    "ik_node": IkNode,
    "load_simulator": LoadSimulator,
    "fk_node": FkNode,
    "saturation_monitor": SaturationMonitor,
    "platform_visualizer": PlatformVisualizer,
}


def chosen_nodes(arguments: Sequence[str]) -> tuple[str, ...] | str:
    """The nodes named before ``--ros-args`` (the default set if none), in start-up order; or why
    they cannot run (an unknown or repeated name)."""
    names = []
    for argument in arguments:
        if argument == "--ros-args":
            break
        if argument not in SUITE_NODES:
            return f"unknown node {argument[:60]!r}: choose from {', '.join(SUITE_NODES)}"
        if argument in names:
            return f"node {argument!r} named twice"
        names.append(argument)
    return tuple(name for name in SUITE_NODES if name in names) if names else CONTROL_LOOP


def usage() -> str:
    """The ``--help`` text: usage, what the suite does, its nodes."""
    return "\n".join([
        "usage: ros2 run fsp_ros control_suite [--help] [NODE ...] [--ros-args [--params-file FILE] [-p NAME:=VALUE] ...]",
        "",
        (__doc__ or "").strip(),
        "",
        f"NODE: any of {', '.join(SUITE_NODES)}; default {' '.join(CONTROL_LOOP)}.",
        "Each node's topics and parameters: ros2 run fsp_ros <node> --help.",
        f"Every node also has {', '.join(spec.name for spec in COMMON_SPECS)}; the first node's executor spins them all.",
        "",
        "Exit codes: 0 after SIGINT / SIGTERM; 2 when a node cannot start (bad parameters or files) or",
        "stops on a fatal error, with the reason on one line; 130 after a SIGINT while it was still importing.",
    ])


def main(args: list[str] | None = None) -> int:
    """Run the chosen nodes in one executor until shut down; exit code 0, or 2 (see :func:`run`)."""
    arguments = list(sys.argv[1:] if args is None else args)
    if "--help" in arguments or "-h" in arguments:
        print(usage())
        return 0
    names = chosen_nodes(arguments)
    if isinstance(names, str):
        print(f"error: {names}", file=sys.stderr)
        return START_FAILURE
    return run([SUITE_NODES[name] for name in names], args)


if __name__ == "__main__":
    raise SystemExit(main())
