"""The nodes' spin loop: each executor serves callbacks and stops soon after it is asked to.

``run()`` installs SIGINT / SIGTERM handlers that only set the stop event given to :func:`spin`;
the signals themselves are sent to node processes in ``test_faults.py``.
"""

from __future__ import annotations

import contextlib
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from ros_harness import isolated_domain

from fsp_ros.nodes.node import EXECUTORS
from fsp_ros.nodes.runner import SPIN_PERIOD, spin
from fsp_ros.nodes.start import INTERRUPTED
from fsp_ros.tools.processes import node_environment
from fsp_ros.tools.ros_context import probe_context

#: Slack on top of one bounded wait for the loop to notice (a loaded 2-core machine).
STOP_SLACK = 2.0


def spin_then_stop(executor: str, ask_to_stop: Callable[[Context, threading.Event], None]) -> tuple[int, float, bool]:
    """Spin a node with a 100 Hz timer until it ticked 5 times, then ask it to stop.

    Returns the ticks, the seconds from asking until the loop returned, and whether it returned.
    """
    with isolated_domain() as domain, probe_context(domain) as context:
        node = Node("spin_probe", context=context)
        ticks: list[float] = []
        node.create_timer(0.01, lambda: ticks.append(time.monotonic()))
        stop = threading.Event()
        thread = threading.Thread(target=spin, args=(node, executor, stop), daemon=True)
        thread.start()
        deadline = time.monotonic() + 10.0
        while len(ticks) < 5 and time.monotonic() < deadline:
            time.sleep(0.01)
        asked = time.monotonic()
        ask_to_stop(context, stop)
        thread.join(timeout=SPIN_PERIOD + STOP_SLACK + 5.0)
        stopped_after = time.monotonic() - asked
        returned = not thread.is_alive()
        if returned:
            node.destroy_node()
    return len(ticks), stopped_after, returned


@pytest.mark.parametrize("executor", EXECUTORS)
def test_spin_stops_when_the_stop_event_is_set(executor: str) -> None:
    ticks, stopped_after, returned = spin_then_stop(executor, lambda context, stop: stop.set())
    assert ticks >= 5, "the timer callback was not served"
    assert returned and stopped_after < SPIN_PERIOD + STOP_SLACK, f"stopped after {stopped_after:.2f} s"


@pytest.mark.parametrize("executor", EXECUTORS)
def test_spin_stops_when_the_context_shuts_down(executor: str) -> None:
    ticks, stopped_after, returned = spin_then_stop(executor, lambda context, stop: rclpy.try_shutdown(context=context))
    assert ticks >= 5, "the timer callback was not served"
    assert returned and stopped_after < SPIN_PERIOD + STOP_SLACK, f"stopped after {stopped_after:.2f} s"


#: Runs argv[1:] in its place (the same PID) with SIGINT's default disposition (an inherited "ignore"
#: would survive the exec).
SIGINT_DEFAULT = "import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_DFL); os.execv(sys.argv[1], sys.argv[1:])"


def _wait_until_mapped(process: subprocess.Popen[str], library: str, timeout: float = 60.0) -> bool:
    """Wait until ``process`` has mapped a shared object whose path holds ``library`` (it imports it)."""
    deadline = time.monotonic() + timeout
    maps = Path(f"/proc/{process.pid}/maps")
    while time.monotonic() < deadline and process.poll() is None:
        with contextlib.suppress(OSError):
            if library in maps.read_text():
                return True
        time.sleep(0.002)
    return False


@pytest.mark.parametrize("library", ["_multiarray_umath", "_rclpy_pybind11"])
def test_a_ctrl_c_while_a_node_starts_ends_it_quietly(colcon_install, tmp_path, library: str) -> None:
    """SIGINT while the executable imports (numpy's, then rclpy's extension just loaded): one line and
    exit code 130, or, where the imports were over before the signal came, a clean exit; never a
    traceback. The signal follows the import, not a time: on a loaded machine the interpreter's own
    start (setuptools' entry-point script, before any of the package's code, where a SIGINT is
    Python's KeyboardInterrupt) can take longer than a fixed delay."""
    executable = colcon_install / "lib" / "fsp_ros" / "ik_node"
    with isolated_domain() as domain:
        # SIGINT as a terminal delivers it: not ignored, even where this test's parent ignores it
        process = subprocess.Popen([sys.executable, "-c", SIGINT_DEFAULT, str(executable)], stdout=subprocess.PIPE,
                                   stderr=subprocess.STDOUT, text=True,
                                   env=node_environment(colcon_install, domain, tmp_path / "ros_home"))
        try:
            assert _wait_until_mapped(process, library), f"{library} never loaded: {process.poll()}"
            process.send_signal(signal.SIGINT)
            output, _ = process.communicate(timeout=60.0)
        finally:
            process.kill()  # a node that took no notice would run on
    assert "Traceback" not in output, output
    assert process.returncode in (0, INTERRUPTED), (process.returncode, output)
    if process.returncode == INTERRUPTED:
        assert output.strip().endswith("ik_node: interrupted while starting")
