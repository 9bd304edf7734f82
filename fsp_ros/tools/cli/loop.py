"""``python -m fsp_ros loop``: the control loop's nodes in the shipped layout, until Ctrl-C.

The default layout, ``split``, fits two cores: ik_node in a process of its own (with the real-time
priority of the shipped parameters) and load_simulator, fk_node and saturation_monitor (and
platform_visualizer, ``--visualizer``) in one ``control_suite`` process. ``--layout processes``
runs each node in its own process, ``--layout suite`` all in one. ROS arguments after ``--`` go
to every process (``-- -p compensate:=false``). Each process logs to ``<logs>/<executable>.log``;
the domain is ``ROS_DOMAIN_ID`` (0 if unset). Ctrl-C stops every process it started, by PID.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

from fsp_ros.core.errors import FspError
from fsp_ros.tools.processes import LAYOUTS, SHIPPED_LAYOUT, NodeProcesses, find_install_prefix

#: Seconds between two looks at the processes.
POLL_PERIOD = 0.5


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--layout", choices=LAYOUTS, default=SHIPPED_LAYOUT,
                        help="processes of the nodes (default: %(default)s, the controller alone and the rest together)")
    parser.add_argument("--visualizer", action="store_true", help="also run platform_visualizer (with the plant)")
    parser.add_argument("--logs", default="fsp_loop_logs", help="directory of the processes' logs")
    parser.add_argument(
        "--install", help="install prefix of fsp_ros (default: from AMENT_PREFIX_PATH, else install/fsp_ros)"
    )
    parser.add_argument("ros_arguments", nargs=argparse.REMAINDER,
                        help="after --: ROS arguments for every process (-p NAME:=VALUE, --params-file FILE)")


def run(args: argparse.Namespace) -> int:
    prefix = find_install_prefix(args.install)
    ros_arguments = [argument for argument in args.ros_arguments if argument != "--"]
    domain = int(os.environ.get("ROS_DOMAIN_ID", "0") or "0")
    with NodeProcesses(prefix, domain, Path(args.logs).resolve()) as nodes:
        pids = nodes.start_control_loop(args.layout, ros_arguments, visualizer=args.visualizer)
        print(f"layout {args.layout}, ROS_DOMAIN_ID {domain}: " + ", ".join(
            f"{name} (pid {pid})" for name, pid in pids.items()) + f"; logs in {args.logs}; Ctrl-C stops them")
        try:
            while not nodes.exited():
                time.sleep(POLL_PERIOD)
        except KeyboardInterrupt:
            pass
        exited = nodes.exited()
    codes = nodes.exit_codes
    print("stopped " + ", ".join(f"{name} (exit {code})" for name, code in codes.items()))
    if exited:
        name = next(iter(exited))
        raise FspError(f"{name} exited with code {exited[name]}; its log: {nodes.nodes[name].log_path}")
    return 0 if set(codes.values()) <= {0} else 1
