"""Start the installed node executables as separate processes, and stop exactly those again.

The one launcher of the package: the demo, the benchmarks and the tests start nodes through it.
The executables are those ``colcon build`` installs in ``<prefix>/lib/fsp_ros/`` (what
``ros2 run fsp_ros <node>`` runs); the parameters file is ``<prefix>/share/fsp_ros/config/``.
Every child gets the same ``ROS_DOMAIN_ID``, DDS discovery limited to this machine (unless the
caller's environment chooses a range), a private ``ROS_HOME`` if asked, and the install (with the
interface package ``fsp_interfaces`` installed next to it) on its Python, library and ament paths,
so it runs with or without a sourced ROS environment. Its output goes
to ``<name>.log``. Processes are stopped by their PID: SIGINT, then SIGTERM, then SIGKILL.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from signal import SIGINT, SIGKILL, SIGTERM
from types import TracebackType

from fsp_ros.core.errors import FspError
from fsp_ros.core.platform import default_config_path
from fsp_ros.nodes import CONTROL_LOOP, EXECUTABLES

PACKAGE = "fsp_ros"
#: The interface package (the controller's action and service), built next to the package.
INTERFACES = "fsp_interfaces"
#: How the control loop's nodes can run: each in its own process; all in one ``control_suite``; or
#: ``split``, the shipped layout for two cores: ik_node (the controller, with its real-time
#: priority) in a process of its own and the other nodes together in one ``control_suite``.
LAYOUTS = ("processes", "suite", "split")
#: The layout the demo uses and ``python -m fsp_ros loop`` starts by default.
SHIPPED_LAYOUT = "split"
#: The node of its own process in the ``split`` layout.
CONTROLLER = "ik_node"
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
        if all((prefix / "lib" / PACKAGE / name).is_file() for name in EXECUTABLES):
            return prefix.resolve()
    where = ", ".join(str(c) for c in candidates) or "(none)"
    raise FspError(f"no fsp_ros install with the node executables found in {where}; run `make build` first")


def install_prefixes(prefix: Path) -> list[Path]:
    """``prefix`` and, in an isolated colcon install, the interface package's prefix next to it
    (``install/fsp_interfaces`` beside ``install/fsp_ros``), whose messages the nodes import."""
    companion = prefix.parent / INTERFACES
    if companion != prefix and (companion / "share" / INTERFACES / "package.xml").is_file():
        return [prefix, companion]
    return [prefix]


def node_environment(
    prefix: Path, domain: int, ros_home: Path | None = None, extra: Mapping[str, str] | None = None
) -> dict[str, str]:
    """Environment of a child node: this one plus the domain, discovery limited to this machine
    (unless already chosen), the install (and the interface package's install next to it, with
    its type support libraries on ``LD_LIBRARY_PATH``) on the Python and ament prefix paths, one
    BLAS thread, a private ``ROS_HOME`` (and its log directory) if given, then ``extra``."""
    environment = dict(os.environ)
    installs = install_prefixes(prefix)

    def joined(variable: str, first: list[Path]) -> str:
        entries = [str(p) for p in first] + [p for p in environment.get(variable, "").split(os.pathsep) if p]
        return os.pathsep.join(dict.fromkeys(entries))

    python = f"python{sys.version_info.major}.{sys.version_info.minor}"
    sites = [install / "lib" / python / "site-packages" for install in installs]
    libraries = [install / "lib" for install in installs if any((install / "lib").glob("*.so"))]
    environment.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    if libraries:
        environment["LD_LIBRARY_PATH"] = joined("LD_LIBRARY_PATH", libraries)
    environment.update({
        "AMENT_PREFIX_PATH": joined("AMENT_PREFIX_PATH", installs),
        "ROS_DOMAIN_ID": str(domain),
        "PYTHONPATH": joined("PYTHONPATH", sites),
        "PYTHONUNBUFFERED": "1",
        "RCUTILS_COLORIZED_OUTPUT": "0",
        "OMP_NUM_THREADS": "1",
        "OPENBLAS_NUM_THREADS": "1",
        "MKL_NUM_THREADS": "1",
    })
    if ros_home is not None:
        environment.update(ROS_HOME=str(ros_home), ROS_LOG_DIR=str(ros_home / "log"))
    environment.update(extra or {})
    return environment


@dataclass
class NodeProcess:
    """One installed executable running in its own process (the PID is the nodes' Python).

    ``arguments`` follow ``--ros-args``, ``options`` come before it; ``environment`` adds to
    :func:`node_environment`. ``launcher`` is a command prefix that runs the executable, e.g.
    ``["ip", "netns", "exec", "<namespace>"]``; it must exec the executable in its own process, so
    that the PID stays the node's. Its stdout and stderr go to ``<name>.log`` in ``workdir``,
    appended across restarts.
    """

    name: str
    domain: int
    workdir: Path
    arguments: list[str] = field(default_factory=list)
    environment: dict[str, str] = field(default_factory=dict)
    prefix: Path | None = None  # install prefix; found by find_install_prefix() when None
    ros_home: Path | None = None  # private ROS_HOME; workdir/ros_home when None
    process: subprocess.Popen[bytes] | None = None
    starts: int = 0
    options: list[str] = field(default_factory=list)
    launcher: list[str] = field(default_factory=list)

    def start(self) -> NodeProcess:
        """Start (or restart) the node."""
        if self.running():
            raise FspError(f"{self.name} is already running")
        prefix = self.prefix or find_install_prefix()
        self.workdir.mkdir(parents=True, exist_ok=True)
        self.starts += 1
        command = [*self.launcher, str(prefix / "lib" / PACKAGE / self.name), *self.options]
        if self.arguments:
            command += ["--ros-args", *self.arguments]
        environment = node_environment(
            prefix, self.domain, self.ros_home or self.workdir / "ros_home", self.environment
        )
        with self.log_path.open("ab") as log:
            self.process = subprocess.Popen(
                command, stdout=log, stderr=subprocess.STDOUT, env=environment, cwd=self.workdir
            )
        return self

    @property
    def pid(self) -> int:
        return self._started().pid

    @property
    def log_path(self) -> Path:
        return self.workdir / f"{self.name}.log"

    def _started(self) -> subprocess.Popen[bytes]:
        if self.process is None:
            raise FspError(f"{self.name} was never started")
        return self.process

    def output(self) -> str:
        """Everything the node wrote so far."""
        return self.log_path.read_text(errors="replace") if self.log_path.exists() else ""

    def tail(self, lines: int = 15) -> str:
        """The last lines the node wrote."""
        return "\n".join(self.output().splitlines()[-lines:])

    def running(self) -> bool:
        return self.process is not None and self.process.poll() is None

    def exit_code(self) -> int | None:
        """The exit code, or None while it runs (or never ran)."""
        return None if self.process is None else self.process.poll()

    def signal(self, signum: int) -> None:
        """Send ``signum`` once (nothing happens once the process has exited)."""
        self._started().send_signal(signum)

    def settle(self, timeout: float) -> bool:
        """Wait up to ``timeout`` s for the process to exit; whether it has."""
        with contextlib.suppress(subprocess.TimeoutExpired):
            self._started().wait(timeout=max(timeout, 0.0))
        return not self.running()

    def stop(self, signum: int = SIGINT, timeout: float = STOP_GRACE) -> int:
        """Send ``signum``, then SIGTERM and SIGKILL each after ``timeout`` s; the exit code."""
        process = self._started()
        for escalation in (signum, SIGTERM, SIGKILL):
            if not self.running():
                break
            process.send_signal(escalation)
            self.settle(timeout)
        return int(process.wait())

    def wait(self, timeout: float) -> int:
        """The exit code, waiting up to ``timeout`` s (then SIGKILL and :class:`FspError`)."""
        try:
            return int(self._started().wait(timeout=timeout))
        except subprocess.TimeoutExpired:
            self.kill()
            raise FspError(f"{self.name} did not exit within {timeout} s:\n{self.tail()}") from None

    def kill(self) -> None:
        """SIGKILL, as a crash would end it."""
        if self.running():
            process = self._started()
            process.kill()
            process.wait(timeout=STOP_GRACE)


def node_scoped(node: str, ros_arguments: Sequence[str]) -> list[str]:
    """``ros_arguments`` with each ``-p name:=value`` made ``-p node:name:=value`` (for ``node`` alone)."""
    scoped = list(ros_arguments)
    for index, argument in enumerate(scoped[:-1]):
        if argument in ("-p", "--param") and ":" not in scoped[index + 1].split(":=", 1)[0]:
            scoped[index + 1] = f"{node}:{scoped[index + 1]}"
    return scoped


class NodeProcesses:
    """The node processes one run started (a context manager that stops them on exit)."""

    def __init__(self, prefix: Path, domain: int, log_directory: Path) -> None:
        self.prefix = prefix
        self.domain = domain
        self.log_directory = log_directory
        self.nodes: dict[str, NodeProcess] = {}
        self.exit_codes: dict[str, int] = {}

    def start(self, name: str, ros_arguments: Sequence[str] = (), parameters: Path | None = None,
              options: Sequence[str] = ()) -> int:
        """Start executable ``name`` (``options`` before its ROS arguments) with the install's (or the
        given) parameters file; returns its PID."""
        arguments = ["--params-file", str(parameters or default_config_path(self.prefix)), *ros_arguments]
        node = NodeProcess(name, self.domain, self.log_directory, arguments, prefix=self.prefix, options=list(options))
        self.nodes[name] = node.start()
        return node.pid

    def start_control_loop(self, layout: str, ros_arguments: Sequence[str] = (),
                           node_arguments: Mapping[str, Sequence[str]] | None = None,
                           visualizer: bool = False) -> dict[str, int]:
        """Start the nodes of :data:`CONTROL_LOOP` (and platform_visualizer, last) in one of
        :data:`LAYOUTS`; the PID of each process started, by executable.

        Every process gets ``ros_arguments``; ``node_arguments`` adds ROS arguments for one node: as
        given where the node has a process of its own, in a ``control_suite`` with each ``-p`` given
        for that node alone (``-p node:name:=value``), so a name two nodes declare reaches only one.
        """
        if layout not in LAYOUTS:
            raise FspError(f"layout must be one of {LAYOUTS}, got {layout!r}")
        names = [*CONTROL_LOOP, *(["platform_visualizer"] if visualizer else [])]
        groups = {
            "processes": [[name] for name in names],
            "suite": [names],
            "split": [[CONTROLLER], [name for name in names if name != CONTROLLER]],
        }[layout]
        extra = node_arguments or {}
        pids = {}
        for group in groups:
            if len(group) == 1:
                pids[group[0]] = self.start(group[0], [*ros_arguments, *extra.get(group[0], ())])
            else:
                scoped = [argument for name in group for argument in node_scoped(name, extra.get(name, ()))]
                pids["control_suite"] = self.start("control_suite", [*ros_arguments, *scoped], options=group)
        return pids

    def log_tails(self, lines: int = 15) -> dict[str, str]:
        """The last lines each started process wrote."""
        return {name: self.log_tail(name, lines) for name in self.nodes}

    def log_tail(self, name: str, lines: int = 15) -> str:
        """The last lines a node wrote."""
        return self.nodes[name].tail(lines)

    def exited(self) -> dict[str, int]:
        """Nodes that have already exited, with their exit codes."""
        return {name: code for name, node in self.nodes.items() if (code := node.exit_code()) is not None}

    def stop(self) -> dict[str, int]:
        """Stop every started process by PID (SIGINT, SIGTERM, SIGKILL, all at once); their exit codes."""
        for escalation in (SIGINT, SIGTERM, SIGKILL):
            running = [node for node in self.nodes.values() if node.running()]
            for node in running:
                node.signal(escalation)
            deadline = time.monotonic() + STOP_GRACE
            for node in running:
                node.settle(deadline - time.monotonic())
        self.exit_codes = {name: node.stop() for name, node in self.nodes.items()}
        return self.exit_codes

    def __enter__(self) -> NodeProcesses:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, value: BaseException | None, traceback: TracebackType | None
    ) -> None:
        self.stop()
