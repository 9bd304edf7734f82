"""The installed executables' entry points (``ros2 run fsp_ros ik_node`` runs :func:`ik_node`).

Each imports its node's module only when called: the imports (rclpy, numpy, torch) take a second
on a loaded machine. A Ctrl-C (SIGINT) meanwhile is only noted, and once the imports are done it ends
the process with one line and exit code 130: raised inside an extension module's initialisation it
could be swallowed (the node then started and ran on as if nothing had been asked) or print a
traceback. From then on :func:`fsp_ros.nodes.runner.run` handles the signals.
"""

from __future__ import annotations

import importlib
import signal
import sys

from fsp_ros.nodes import EXECUTABLES

#: Exit code of a process interrupted while it started (128 + SIGINT, as a shell reports it).
INTERRUPTED = 130
#: Exit code of a process that cannot start (as :func:`fsp_ros.nodes.runner.run` gives it).
CANNOT_START = 2


def start(name: str) -> int:
    """Import executable ``name``'s module and run its ``main()``; its exit code."""
    module, _, function = EXECUTABLES[name].partition(":")
    interrupts: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, _frame: interrupts.append(signum))
    try:
        main = getattr(importlib.import_module(module), function)
    except ModuleNotFoundError as error:  # most often the interface package's install, not on the paths
        print(f"error: cannot start {name}: no module named {error.name!r}; source the install's setup.bash "
              "(it puts fsp_interfaces beside fsp_ros)", file=sys.stderr)
        return CANNOT_START
    finally:
        signal.signal(signal.SIGINT, previous)
    try:
        if not interrupts:
            return int(main())
    except KeyboardInterrupt:  # before run() took the signal over
        pass
    print(f"{name}: interrupted while starting", file=sys.stderr)
    return INTERRUPTED


def ik_node() -> int:
    return start("ik_node")


def fk_node() -> int:
    return start("fk_node")


def load_simulator() -> int:
    return start("load_simulator")


def saturation_monitor() -> int:
    return start("saturation_monitor")


def platform_visualizer() -> int:
    return start("platform_visualizer")


def control_suite() -> int:
    return start("control_suite")
