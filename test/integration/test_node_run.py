"""The nodes' spin loop: each executor serves callbacks and stops soon after it is asked to.

``run()`` installs SIGINT / SIGTERM handlers that only set the stop event given to :func:`spin`;
the signals themselves are sent to node processes in ``test_faults.py``.
"""

from __future__ import annotations

import signal
import subprocess
import threading
import time
from collections.abc import Callable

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


@pytest.mark.parametrize("delay", [0.2, 0.4])
def test_a_ctrl_c_while_a_node_starts_ends_it_quietly(colcon_install, tmp_path, delay: float) -> None:
    """SIGINT while the executable imports (rclpy, numpy: most of its first second): one line and
    exit code 130, or, on a fast machine that got further, a clean exit; never a traceback. (In the
    first ~0.1 s the interpreter runs setuptools' entry-point script, before any of the package's
    code: a SIGINT there is Python's own KeyboardInterrupt.)"""
    executable = colcon_install / "lib" / "fsp_ros" / "ik_node"
    with isolated_domain() as domain:
        process = subprocess.Popen([str(executable)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                   env=node_environment(colcon_install, domain, tmp_path / "ros_home"))
        try:
            time.sleep(delay)
            process.send_signal(signal.SIGINT)
            output, _ = process.communicate(timeout=60.0)
        finally:
            process.kill()  # a node that took no notice would run on
    assert "Traceback" not in output, output
    assert process.returncode in (0, INTERRUPTED), (process.returncode, output)
    if process.returncode == INTERRUPTED:
        assert output.strip().endswith("ik_node: interrupted while starting")
