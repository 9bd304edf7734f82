"""``python -m fsp_ros demo``: the closed loop of the nodes as separate processes.

Starts the installed ``ik_node``, ``load_simulator``, ``fk_node``, ``saturation_monitor`` and
``platform_visualizer`` with the shipped parameters file, drives a scripted sequence of target
poses under the nominal load and then the step profile (200 N at t = 1 s after the switch), prints
a live table per target (per leg: command, δ, voltage, force; FK pose error against the target;
monitor level), writes a PNG plot and ``summary.json`` to ``--out``, stops every process it started
and exits 0. With ``--record FILE.mcap`` every topic of the run is written to a ROS 2 MCAP bag
(:mod:`fsp_ros.tools.bag`).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from domain_coordinator import domain_id
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rcl_interfaces.srv import SetParameters
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from fsp_ros.core.errors import FspError
from fsp_ros.core.platform import default_config_path, load_platform
from fsp_ros.core.rotations import FloatArray, quaternion_to_matrix, rpy_to_matrix, rpy_to_quaternion
from fsp_ros.nodes import NODE_EXECUTABLES
from fsp_ros.nodes.messages import pose_message, stamp_seconds
from fsp_ros.tools.demo_report import PAPER, Recording, format_block, plot, rotation_angle
from fsp_ros.tools.processes import NodeProcesses, find_install_prefix

#: Targets per second while a pose is held.
TARGET_RATE = 50.0
#: Seconds each scripted pose is held (its table block is printed at the end).
HOLD = 0.8
#: Profile time of the step after the switch to the step profile (the shipped step_time).
STEP_TIME = 1.0


def _pose(x_mm: float, y_mm: float, z_mm: float, roll_deg: float, pitch_deg: float, yaw_deg: float) -> FloatArray:
    return np.array([x_mm * 1e-3, y_mm * 1e-3, z_mm * 1e-3, *np.deg2rad([roll_deg, pitch_deg, yaw_deg])])


HOME = _pose(0, 0, 270, 0, 0, 0)
OFFSET = _pose(10, -5, 276, 2, -1, 3)
TILTED = _pose(-15, 12, 262, -3, 2.5, -2)
#: (phase, label, pose, hold s, table blocks at these seconds into the hold)
SCRIPT: tuple[tuple[str, str, FloatArray, float, tuple[float, ...]], ...] = (
    ("nominal", "home", HOME, HOLD, (HOLD,)),
    ("nominal", "offset", OFFSET, HOLD, (HOLD,)),
    ("nominal", "tilted", TILTED, HOLD, (HOLD,)),
    ("step", "home", HOME, STEP_TIME + 1.0, (STEP_TIME - 0.2, STEP_TIME + 1.0)),
    ("step", "offset", OFFSET, HOLD, (HOLD,)),
    ("step", "tilted", TILTED, HOLD, (HOLD,)),
)
#: Seconds to wait for all the nodes (fk_node may train its network first).
START_TIMEOUT = 180.0
#: Seconds a table block waits for the first estimate of the current target beyond its hold.
ANSWER_TIMEOUT = 10.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--no-compensation", action="store_true",
                        help="command the geometric leg lengths (ik_node compensate:=false) to see the error")
    parser.add_argument("--out", default="demo_out", help="directory for the plot, summary and node logs")
    parser.add_argument(
        "--install", help="install prefix of fsp_ros (default: from AMENT_PREFIX_PATH, else install/fsp_ros)"
    )
    parser.add_argument("--fk-model", help="trained network file for fk_node (default: trained at start-up, cached)")
    parser.add_argument("--record", metavar="FILE.mcap", help="record every topic of the run as a ROS 2 MCAP bag")


def run(args: argparse.Namespace) -> int:
    prefix = find_install_prefix(args.install)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    platform = load_platform(default_config_path(prefix))
    compensate = not args.no_compensation
    print("fsp_ros closed-loop demo: ik_node -> load_simulator -> fk_node, saturation_monitor watching")
    print(f"compensation {'ON' if compensate else 'OFF'}; load nominal, then the step profile "
          f"(200 N more at t = {STEP_TIME:g} s after the switch); nodes from {prefix}")
    with domain_id() as domain, NodeProcesses(prefix, domain, out / "logs") as nodes:
        pids = {
            "load_simulator": nodes.start("load_simulator", ["-p", "profile.kind:=nominal"]),
            "ik_node": nodes.start("ik_node", ["-p", f"compensate:={'true' if compensate else 'false'}"]),
            "fk_node": nodes.start("fk_node", ["-p", f"model_path:={args.fk_model}"] if args.fk_model else []),
            "saturation_monitor": nodes.start("saturation_monitor"),
            "platform_visualizer": nodes.start("platform_visualizer"),
        }
        print("started " + ", ".join(f"{name} (pid {pid})" for name, pid in pids.items()))
        context = Context()
        rclpy.init(context=context, domain_id=domain)
        try:
            driver = Driver(context, Recording(compensate=compensate))
            bag = None
            if args.record:
                from fsp_ros.tools.bag import BagRecorder  # the MCAP writer only when recording

                bag = BagRecorder(driver.node, args.record)
            try:
                driver.wait_ready(nodes)
                driver.run_script(platform)
            finally:
                if bag is not None:
                    counts = bag.close()
                    print(f"recorded {sum(counts.values())} messages on {len(counts)} topics to {args.record}")
                driver.close()
                recording = driver.recording
        finally:
            rclpy.try_shutdown(context=context)
    codes = nodes.exit_codes
    print("stopped " + ", ".join(f"{name} (exit {code})" for name, code in codes.items()))
    return finish(recording, platform, out, codes)


def finish(recording: Recording, platform: Any, out: Path, codes: dict[str, int]) -> int:
    """Print the summary, write the plot and summary.json; the exit code."""
    stem = "closed_loop" if recording.compensate else "closed_loop_no_compensation"
    image = out / f"{stem}.png"
    plot(recording, platform, str(image))
    _times, positions, angles, phases = recording.errors()
    summary: dict[str, Any] = {"compensation": recording.compensate, "plot": str(image), "exit_codes": codes}
    for phase in ("nominal", "step"):
        chosen = np.array([p == phase for p in phases], dtype=bool)
        summary[phase] = {
            "estimates": int(chosen.sum()),
            "max_position_error_m": float(positions[chosen].max()) if chosen.any() else None,
            "median_position_error_m": float(np.median(positions[chosen])) if chosen.any() else None,
            "max_orientation_error_rad": float(angles[chosen].max()) if chosen.any() else None,
        }
    summary["settled"] = recording.settled
    (out / f"{stem}_summary.json").write_text(json.dumps(summary, indent=2))
    print()
    print(f"{'':34}{'nominal':>14}{'step':>14}")
    for key, label, scale in (("median_position_error_m", "median |pose error| (nm)", 1e9),
                              ("max_position_error_m", "max |pose error| (nm)", 1e9)):
        row = [summary[phase][key] for phase in ("nominal", "step")]
        print(f"{label:34}" + "".join(f"{'-' if v is None else f'{v * scale:.3f}':>14}" for v in row))
    if recording.compensate:
        print("(the max includes the moment the step hits, before ik_node's next command compensates it)")
        home = {entry["phase"]: entry for entry in summary["settled"] if entry["label"] == "home"}
        for phase, (volts, force, nm) in PAPER.items():
            if phase in home:
                entry = home[phase]
                print(f"home pose, {phase:<8} mean over legs: δ {entry['mean_compensation_nm']:6.2f} nm (paper {nm}), "
                      f"V {entry['mean_voltage']:6.1f} V (paper {volts}), f {entry['mean_force']:6.1f} N (paper {force})")
    settled = [entry["position_error_m"] for entry in summary["settled"]]
    if settled:
        verdict = "compensation keeps" if recording.compensate else "without compensation"
        print(f"{verdict}: settled FK pose error at most {max(settled) * 1e9:.3g} nm over {len(settled)} blocks")
    print(f"plot: {image}")
    if not settled or any(code != 0 for code in codes.values()):
        return 1
    return 0


class Driver:
    """The demo's own node: sends targets, listens to every topic of the loop."""

    def __init__(self, context: Context, recording: Recording) -> None:
        self.recording = recording
        self.node = Node("fsp_demo", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.start = self.now()
        self.target: FloatArray | None = None
        self.phase = "nominal"
        self.commands: dict[float, tuple[float, float, FloatArray, FloatArray]] = {}  # by stamp
        self.nodes_seen: set[str] = set()
        reliable = QoSProfile(depth=50)
        node = self.node
        node.create_subscription(JointState, "leg_lengths", self.on_command, reliable)
        node.create_subscription(Float64MultiArray, "pzt_voltage", self.on_voltage, reliable)
        node.create_subscription(Float64MultiArray, "pzt_compensation", self.on_compensation, reliable)
        node.create_subscription(PoseStamped, "estimated_pose", self.on_estimate, reliable)
        node.create_subscription(WrenchStamped, "load_wrench", self.on_wrench, qos_profile_sensor_data)
        node.create_subscription(DiagnosticArray, "/diagnostics", self.on_diagnostics, 50)
        self.publisher = node.create_publisher(PoseStamped, "target_pose", 10)
        self.parameters = node.create_client(SetParameters, "/load_simulator/set_parameters")
        node.create_timer(1.0 / TARGET_RATE, self.send_target)

    def now(self) -> float:
        return self.node.get_clock().now().nanoseconds * 1e-9

    def elapsed(self, stamp: float | None = None) -> float:
        return (self.now() if stamp is None else stamp) - self.start

    # -- callbacks ------------------------------------------------------------------------------
    def send_target(self) -> None:
        if self.target is None:
            return
        now = self.now()
        message = pose_message(self.node.get_clock().now().to_msg(), "fsp_base", self.target[:3],
                               rpy_to_quaternion(self.target[3:]))
        self.publisher.publish(message)
        self.recording.targets.append((self.elapsed(now), stamp_seconds(message.header.stamp), self.target, self.phase))

    def on_command(self, message: JointState) -> None:
        entry = (self.elapsed(), stamp_seconds(message.header.stamp), np.array(message.position), np.array(message.effort))
        self.recording.commands.append(entry)
        self.commands[entry[1]] = entry

    def on_voltage(self, message: Float64MultiArray) -> None:
        self.recording.voltages.append((self.elapsed(), np.array(message.data)))

    def on_compensation(self, message: Float64MultiArray) -> None:
        self.recording.compensation.append((self.elapsed(), np.array(message.data)))

    def on_estimate(self, message: PoseStamped) -> None:
        p, o = message.pose.position, message.pose.orientation
        self.recording.estimates.append((self.elapsed(), stamp_seconds(message.header.stamp),
                                         np.array([p.x, p.y, p.z]), np.array([o.x, o.y, o.z, o.w])))

    def on_wrench(self, message: WrenchStamped) -> None:
        f, m = message.wrench.force, message.wrench.torque
        self.recording.wrenches.append((self.elapsed(), np.array([f.x, f.y, f.z, m.x, m.y, m.z])))

    def on_diagnostics(self, message: DiagnosticArray) -> None:
        statuses = {status.name: status.level[0] for status in message.status}
        self.nodes_seen.update(name for name in statuses if ":" not in name)
        if "/saturation_monitor: legs" in statuses:
            legs = tuple(statuses.get(f"/saturation_monitor: leg_{i}", 3) for i in range(1, 7))
            self.recording.monitor.append((self.elapsed(), statuses["/saturation_monitor: legs"], legs))

    # -- script ---------------------------------------------------------------------------------
    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=min(0.01, max(deadline - time.monotonic(), 0.0)))

    def wait_ready(self, nodes: NodeProcesses) -> None:
        """Until every node reports on /diagnostics and a target comes round the loop."""
        print("waiting for the nodes (on the first run fk_node trains its network, ~10-20 s; cached afterwards)")
        wanted = {f"/{name}" for name in NODE_EXECUTABLES}
        self.target = HOME
        deadline = time.monotonic() + START_TIMEOUT
        while not (wanted <= self.nodes_seen and self.recording.estimates):
            dead = nodes.exited()
            if dead:
                name = next(iter(dead))
                raise FspError(f"{name} exited with code {dead[name]} during start-up:\n{nodes.log_tail(name)}")
            if time.monotonic() > deadline:
                raise FspError(f"nodes not ready after {START_TIMEOUT:.0f} s (seen: {sorted(self.nodes_seen)})")
            self.spin_for(0.1)
        self.target = None
        self.spin_for(0.2)
        print(f"all nodes up after {self.elapsed():.1f} s; the script's clock starts now\n")
        self.recording = Recording(compensate=self.recording.compensate)
        self.commands.clear()
        self.start = self.now()

    def set_profile(self, kind: str) -> None:
        """Switch the simulator's load profile (its profile clock restarts)."""
        if not self.parameters.wait_for_service(timeout_sec=10.0):
            raise FspError("load_simulator's parameter service is not available")
        future = self.parameters.call_async(SetParameters.Request(
            parameters=[Parameter("profile.kind", value=kind).to_parameter_msg()]
        ))
        deadline = time.monotonic() + 10.0
        while not future.done() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)
        result = future.result()
        if result is None or not result.results[0].successful:
            raise FspError(f"load_simulator refused profile {kind}: {result}")

    def run_script(self, platform: Any) -> None:
        for phase, label, pose, _hold, checkpoints in SCRIPT:
            if phase != self.phase:
                self.recording.events.append((self.elapsed(), f"profile {phase}"))
                self.set_profile(phase)
                self.phase = phase
            self.target = pose
            begin = self.elapsed()
            for checkpoint in checkpoints:
                self.spin_for(max(begin + checkpoint - self.elapsed(), 0.0))
                self.print_block(platform, phase, label, pose)
        self.target = None
        self.spin_for(0.3)
        step = next((t for t, wrench in self.recording.wrenches if wrench[2] < -100.0), None)
        if step is not None:
            self.recording.events.append((step, "step +200 N"))
        print(f"script done in {self.elapsed():.1f} s")

    def print_block(self, platform: Any, phase: str, label: str, pose: FloatArray) -> None:
        """Print the state reached for the current target and keep it for the summary."""
        rec = self.recording

        def answer_for_this_target() -> tuple[float, float, FloatArray, FloatArray] | None:
            for estimate in reversed(rec.estimates):
                found = rec.target_for(estimate[1]) if estimate[1] in self.commands else None
                if found is not None and np.array_equal(found[0], pose):
                    return estimate
            return None

        deadline = time.monotonic() + ANSWER_TIMEOUT  # a loaded machine may lag behind the script
        while (answered := answer_for_this_target()) is None and time.monotonic() < deadline:
            self.spin_for(0.05)
        if answered is None or not rec.voltages or not rec.compensation:
            print(f"t = {self.elapsed():5.2f} s  {phase} {label}: no estimate for this target yet")
            return
        _, stamp, position, quaternion = answered
        command = self.commands[stamp]
        position_error = float(np.linalg.norm(position - pose[:3]))
        angle_error = rotation_angle(quaternion_to_matrix(quaternion), rpy_to_matrix(pose[3:]))
        monitor = rec.monitor[-1] if rec.monitor else None
        disturbance = rec.wrenches[-1][1][2] if rec.wrenches else float("nan")
        voltages, compensation = rec.voltages[-1][1], rec.compensation[-1][1]
        print(format_block(
            self.elapsed(), phase, label, disturbance, pose, command[2], compensation, voltages, command[3],
            position_error, angle_error, None if monitor is None else monitor[2],
            None if monitor is None else monitor[1],
        ), flush=True)
        rec.settled.append({
            "phase": phase, "label": label, "t": self.elapsed(), "disturbance_z": float(disturbance),
            "position_error_m": position_error, "orientation_error_rad": angle_error,
            "mean_compensation_nm": float(np.mean(compensation) * 1e9), "mean_voltage": float(np.mean(voltages)),
            "mean_force": float(np.mean(command[3])), "max_voltage": float(np.max(voltages)),
            "monitor": None if monitor is None else monitor[1],
        })

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
