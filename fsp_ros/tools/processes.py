"""Start the installed node executables as separate processes, and stop exactly those again.

The executables are those ``colcon build`` installs in ``<prefix>/lib/fsp_ros/`` (what
``ros2 run fsp_ros <node>`` runs); the parameters file is ``<prefix>/share/fsp_ros/config/``.
Every child gets the same ``ROS_DOMAIN_ID``, DDS discovery limited to this machine, and the
install's Python path, so it runs with or without a sourced ROS environment. Output goes to one
log file per node. Processes are stopped by their PID: SIGINT, then SIGTERM, then SIGKILL.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType

from fsp_ros.core.errors import FspError
from fsp_ros.nodes import NODE_EXECUTABLES

PACKAGE = "fsp_ros"
#: Seconds a node gets to exit after each of SIGINT and SIGTERM.
STOP_GRACE = 10.0


def find_install_prefix(explicit: str | Path | None = None) -> Path:
    """The install prefix of the package: ``explicit``, else from ``AMENT_PREFIX_PATH``, else
    ``install/fsp_ros`` of the source tree. Raises :class:`FspError` when none has the nodes."""
    candidates: list[Path] = []
    if explicit is not None:
        candidates.append(Path(explicit))
    else:
        candidates += [Path(entry) for entry in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if entry]
        candidates.append(Path(__file__).resolve().parents[2] / "install" / PACKAGE)
    for prefix in candidates:
        if all((prefix / "lib" / PACKAGE / name).is_file() for name in NODE_EXECUTABLES):
            return prefix.resolve()
    where = ", ".join(str(c) for c in candidates) or "(none)"
    raise FspError(f"no fsp_ros install with the node executables found in {where}; run `make build` first")


def parameters_file(prefix: Path) -> Path:
    """The parameters YAML shipped in the install."""
    return prefix / "share" / PACKAGE / "config" / "fsp_params.yaml"


def node_environment(prefix: Path, domain: int) -> dict[str, str]:
    """Environment of a child node: this one plus the domain, discovery limited to this machine, and
    the install on the Python and ament prefix paths."""
    environment = dict(os.environ)
    site = prefix / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / "site-packages"
    paths = [str(site)] + [p for p in environment.get("PYTHONPATH", "").split(os.pathsep) if p]
    prefixes = [str(prefix)] + [p for p in environment.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    environment.update({
        "AMENT_PREFIX_PATH": os.pathsep.join(dict.fromkeys(prefixes)),
        "ROS_DOMAIN_ID": str(domain),
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
        "PYTHONPATH": os.pathsep.join(paths),
        "PYTHONUNBUFFERED": "1",
    })
    return environment


class NodeProcesses:
    """The node processes one run started (a context manager that stops them on exit)."""

    def __init__(self, prefix: Path, domain: int, log_directory: Path) -> None:
        self.prefix = prefix
        self.domain = domain
        self.log_directory = log_directory
        self.processes: dict[str, subprocess.Popen[bytes]] = {}
        self.exit_codes: dict[str, int] = {}

    def start(self, name: str, ros_arguments: Sequence[str] = (), parameters: Path | None = None) -> int:
        """Start node ``name`` with the install's (or the given) parameters file; returns its PID."""
        self.log_directory.mkdir(parents=True, exist_ok=True)
        command = [
            str(self.prefix / "lib" / PACKAGE / name), "--ros-args",
            "--params-file", str(parameters or parameters_file(self.prefix)), *ros_arguments,
        ]
        with open(self.log_path(name), "wb") as log:
            process = subprocess.Popen(
                command, env=node_environment(self.prefix, self.domain), stdout=log, stderr=subprocess.STDOUT,
            )
        self.processes[name] = process
        return process.pid

    def log_path(self, name: str) -> Path:
        return self.log_directory / f"{name}.log"

    def log_tail(self, name: str, lines: int = 15) -> str:
        """The last lines a node wrote."""
        try:
            text = self.log_path(name).read_text(encoding="utf-8", errors="replace")
        except OSError:
            return ""
        return "\n".join(text.splitlines()[-lines:])

    def exited(self) -> dict[str, int]:
        """Nodes that have already exited, with their exit codes."""
        return {name: code for name, p in self.processes.items() if (code := p.poll()) is not None}

    def stop(self) -> dict[str, int]:
        """Stop every started process by PID (SIGINT, SIGTERM, SIGKILL); their exit codes."""
        for escalation in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            running = [p for p in self.processes.values() if p.poll() is None]
            for process in running:
                process.send_signal(escalation)
            deadline = time.monotonic() + STOP_GRACE
            for process in running:
                with contextlib.suppress(subprocess.TimeoutExpired):
                    process.wait(timeout=max(deadline - time.monotonic(), 0.1))
        self.exit_codes = {name: process.wait() for name, process in self.processes.items()}
        return self.exit_codes

    def __enter__(self) -> NodeProcesses:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, value: BaseException | None, traceback: TracebackType | None
    ) -> None:
        self.stop()
