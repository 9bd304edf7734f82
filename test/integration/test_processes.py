"""The nodes as separate processes from a real colcon install, talking over DDS."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from ros_harness import (
    Harness,
    ros_context,
    status_values,
    target_message,
)
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from fsp_ros.core.kinematics import solve_inverse
from fsp_ros.core.platform import default_config_path
from fsp_ros.core.realtime import CAP_SYS_NICE, process_limits
from fsp_ros.nodes import NODE_EXECUTABLES, status_keys
from fsp_ros.tools.processes import NodeProcesses, node_environment

#: prctl(2) option that removes a capability from the bounding set (linux/prctl.h).
PR_CAPBSET_DROP = 24
#: ik_node's realtime.priority in the shipped parameters file.
SHIPPED_PRIORITY = 50
TARGET = np.array([0.012, -0.008, 0.281, 0.03, -0.05, 0.07])
START = 120.0  # s; five Python processes starting on a loaded 2-core machine


def test_installed_nodes_close_the_loop_over_dds(platform, colcon_install, fk_model_file, tmp_path) -> None:
    with ros_context() as (context, domain), NodeProcesses(colcon_install, domain, tmp_path / "logs") as nodes:
        nodes.start("ik_node")
        nodes.start("load_simulator")
        nodes.start("fk_node", ["-p", f"model_path:={fk_model_file}"])
        nodes.start("saturation_monitor")
        nodes.start("platform_visualizer")
        rig = Harness(context)
        try:
            estimates = rig.collect(PoseStamped, "estimated_pose")
            targets = rig.publisher(PoseStamped, "target_pose")
            seen = {f"/{name}" for name in NODE_EXECUTABLES}
            assert rig.spin_until(lambda: seen <= set(rig.diagnostics) and not nodes.exited(), START), (
                nodes.exited(), sorted(rig.diagnostics), {n: nodes.log_tail(n) for n in NODE_EXECUTABLES})
            rig.wait_connected(targets, "estimated_pose", timeout=START)
            targets.publish(target_message(TARGET, 1.0))  # once: ik_node moves there and holds

            def on_target() -> bool:
                if not estimates:
                    return False
                p = estimates[-1].pose.position
                return bool(np.linalg.norm(np.array([p.x, p.y, p.z]) - TARGET[:3]) < 1e-9)

            assert rig.spin_until(on_target, timeout=60.0)
            estimate = estimates[-1]
            p, o = estimate.pose.position, estimate.pose.orientation
            assert np.linalg.norm(np.array([p.x, p.y, p.z]) - TARGET[:3]) < 1e-9
            angle = (Rotation.from_quat([o.x, o.y, o.z, o.w]).inv() * Rotation.from_euler("xyz", TARGET[3:])).magnitude()
            assert angle < 1e-8
            legs = rig.fresh_status("/saturation_monitor: legs")
            assert legs.level == b"\x00", legs.message
        finally:
            rig.close()
        pids = {name: node.pid for name, node in nodes.nodes.items()}
        nodes.nodes["ik_node"].signal(signal.SIGTERM)
        assert nodes.nodes["ik_node"].wait(timeout=30) == 0
    assert nodes.exit_codes == dict.fromkeys(pids, 0), {n: nodes.log_tail(n) for n in pids}
    for pid in pids.values():
        with pytest.raises(ProcessLookupError, match="No such process"):
            os.kill(pid, 0)


def test_command_line_overrides_beat_the_parameters_file(platform, colcon_install, tmp_path) -> None:
    """``-p compensate:=false`` after ``--params-file`` wins over the file's ik_node section."""
    with ros_context() as (context, domain), NodeProcesses(colcon_install, domain, tmp_path / "logs") as nodes:
        nodes.start("ik_node", ["-p", "compensate:=false"])
        rig = Harness(context)
        try:
            voltages = rig.collect(Float64MultiArray, "pzt_voltage")
            lengths = rig.collect(JointState, "leg_lengths")
            targets = rig.publisher(PoseStamped, "target_pose")
            rig.wait_connected(targets, "pzt_voltage", "leg_lengths", timeout=START)
            targets.publish(target_message(TARGET, 1.0))
            rotation = Rotation.from_euler("xyz", TARGET[3:]).as_matrix()
            geometric = solve_inverse(platform, TARGET[:3], rotation).lengths
            # the move ends on the geometric lengths of the target
            assert rig.spin_until(lambda: bool(lengths) and np.allclose(lengths[-1].position, geometric, rtol=0,
                                                                         atol=1e-15), timeout=60.0)
        finally:
            rig.close()
    assert all(list(message.data) == [0.0] * 6 for message in voltages)


@pytest.mark.parametrize(
    ("override", "reason"),
    [
        ("saturation_policy:=sometimes", "error: saturation_policy must be one of reject, clamp, got 'sometimes'"),
        ("load.mass:=50", "expecting type 'DOUBLE'"),
    ],
    ids=["invalid_value", "integer_for_a_double"],
)
def test_executables_run_without_a_sourced_environment(colcon_install, override: str, reason: str) -> None:
    """Only the two packages' Python paths and the interface package's libraries (what sourcing
    would add for them): a bad parameter ends the node with exit code 2 and a reason."""
    interfaces = colcon_install.parent / "fsp_interfaces"
    environment = {"PATH": os.environ.get("PATH", ""), "HOME": os.environ.get("HOME", "/tmp"),
                   "PYTHONPATH": f"{_site(colcon_install)}:{_site(interfaces)}", "LD_LIBRARY_PATH": str(interfaces / "lib"),
                   "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    result = subprocess.run(
        [str(colcon_install / "lib" / "fsp_ros" / "ik_node"), "--ros-args",
         "--params-file", str(default_config_path(colcon_install)), "-p", override],
        env=environment, capture_output=True, text=True, timeout=120,
    )
    assert result.returncode == 2, result.stderr
    assert reason in result.stderr
    assert "Traceback" not in result.stderr


def test_an_executable_without_the_interface_package_says_so_in_one_line(colcon_install) -> None:
    environment = {"PATH": os.environ.get("PATH", ""), "HOME": os.environ.get("HOME", "/tmp"),
                   "PYTHONPATH": str(_site(colcon_install)), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    result = subprocess.run([str(colcon_install / "lib" / "fsp_ros" / "ik_node")], env=environment,
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2, result.stderr
    assert "fsp_interfaces" in result.stderr and "setup.bash" in result.stderr
    assert "Traceback" not in result.stderr and len(result.stderr.strip().splitlines()) == 1


def _site(prefix: Path) -> Path:
    """The Python packages of an install prefix."""
    return prefix / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / "site-packages"


#: Runs argv[1:] without CAP_SYS_NICE (dropped from the bounding set: gone after exec, even for root;
#: refused without CAP_SETPCAP, when there is none to drop) and with RLIMIT_RTPRIO 0.
WITHOUT_RTPRIO = f"""
import ctypes, os, resource, sys
ctypes.CDLL(None, use_errno=True).prctl({PR_CAPBSET_DROP}, {CAP_SYS_NICE}, 0, 0, 0)
resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0))
os.execv(sys.argv[1], sys.argv[1:])
"""


@pytest.mark.parametrize("privileged", [True, False], ids=["as_allowed_here", "without_rtprio"])
def test_the_shipped_real_time_priority_is_set_where_allowed_and_said_where_not(
    platform, colcon_install, tmp_path, privileged: bool
) -> None:
    """ik_node's spinning thread gets SCHED_FIFO 50 and the CPU asked for where the process may; where it
    may not (no CAP_SYS_NICE, RLIMIT_RTPRIO 0), one warning and the status say so, and the loop runs."""
    limits = process_limits()
    cpu = max(limits.cpus)
    allowed = privileged and (limits.sys_nice or limits.rtprio >= SHIPPED_PRIORITY)
    log = tmp_path / "ik_node.log"
    with ros_context() as (context, domain):
        command = [str(colcon_install / "lib" / "fsp_ros" / "ik_node"), "--ros-args",
                   "--params-file", str(default_config_path(colcon_install)), "-p", f"realtime.cpu:={cpu}",
                   "-p", "compensate:=false"]  # the command is then the geometric lengths
        if not privileged:
            command = [sys.executable, "-c", WITHOUT_RTPRIO, *command]
        with log.open("wb") as output:
            process = subprocess.Popen(command, env=node_environment(colcon_install, domain, tmp_path / "ros_home"),
                                       stdout=output, stderr=subprocess.STDOUT)
        rig = Harness(context)
        try:
            lengths = rig.collect(JointState, "leg_lengths")
            targets = rig.publisher(PoseStamped, "target_pose")
            rig.wait_connected(targets, "leg_lengths", timeout=START)
            status = rig.fresh_status("/ik_node", lambda s: status_keys.REALTIME_SCHEDULING in status_values(s),
                                      timeout=START)
            summary = status_values(status)[status_keys.REALTIME_SCHEDULING]
            # the main thread spins the executor: its thread id is the process id
            policy, priority = os.sched_getscheduler(process.pid), os.sched_getparam(process.pid).sched_priority
            assert os.sched_getaffinity(process.pid) == {cpu}, summary
            if allowed:
                assert (policy, priority) == (os.SCHED_FIFO, SHIPPED_PRIORITY), summary
                assert summary.startswith(f"SCHED_FIFO priority {SHIPPED_PRIORITY}, pinned to CPU {cpu}"), summary
                # every other thread (the planner's, the operator's, rclpy's and the DDS threads) runs one
                # below; a thread started later inherits its starter's priority
                said = re.search(rf"(\d+) other threads at priority {SHIPPED_PRIORITY - 1}", summary)
                assert said is not None, summary
                tasks = [int(task.name) for task in Path(f"/proc/{process.pid}/task").iterdir()]
                scheduling = {task: (os.sched_getscheduler(task), os.sched_getparam(task).sched_priority)
                              for task in tasks}
                below = [task for task, policy_priority in scheduling.items()
                         if policy_priority == (os.SCHED_FIFO, SHIPPED_PRIORITY - 1)]
                assert len(below) >= int(said.group(1)) >= 5, (summary, scheduling)
                assert set(scheduling.values()) <= {(os.SCHED_FIFO, SHIPPED_PRIORITY),
                                                    (os.SCHED_FIFO, SHIPPED_PRIORITY - 1)}, scheduling
            else:
                assert (policy, priority) == (os.SCHED_OTHER, 0), summary
                assert summary.startswith(f"normal scheduling, pinned to CPU {cpu}"), summary
                assert f"not granted: SCHED_FIFO priority {SHIPPED_PRIORITY}: RLIMIT_RTPRIO is 0" in summary, summary
            targets.publish(target_message(TARGET, 1.0))  # the loop runs either way
            geometric = solve_inverse(platform, TARGET[:3], Rotation.from_euler("xyz", TARGET[3:]).as_matrix()).lengths
            assert rig.spin_until(lambda: bool(lengths) and np.allclose(lengths[-1].position, geometric, rtol=0,
                                                                         atol=1e-15), timeout=60.0)
        finally:
            rig.close()
            process.send_signal(signal.SIGINT)
            code = process.wait(timeout=30)
    text = log.read_text()
    assert code == 0, text[-3000:]
    granted = [line for line in text.splitlines() if "real-time scheduling:" in line]
    refused = [line for line in text.splitlines() if "real-time scheduling not granted" in line]
    assert (len(granted), len(refused)) == ((1, 0) if allowed else (0, 1)), text[-3000:]
