"""``python -m fsp_ros demo``: the controller against three plants, each node in a process of its own.

Each run starts the installed ``ik_node``, ``load_simulator``, ``fk_node``, ``saturation_monitor``
and ``platform_visualizer`` as five processes (the ``processes`` layout of
:mod:`fsp_ros.tools.processes`: in the ``split`` layout the plant's and the estimator's share of one
process starves fk_node's estimates while the integral correction changes the command every tick
against the realistic plant) with the shipped parameters file (and, for the
realistic plant, ``realistic_plant.yaml`` after it), publishes home once and holds it, publishes two targets once
each (ik_node moves to each along its limited trajectory; the next step waits until its
``setpoint_pose`` is the target, then holds it), switches load_simulator to the step profile
(100 N more along -z, 0.3 s after the switch) and stops the processes. The runs: the exact plant
(the paper's case), the realistic plant with compensation from the model alone
(``feedback_correction: off``) and with the integral correction; ``--no-compensation`` adds the
exact plant with ``compensate: false``. The demo prints each run's segments and one comparison
table (steady-state error RMS and max, settling times, peak voltage), writes ``closed_loop.png``
and ``closed_loop_summary.json`` to ``--out`` and exits 0 if every segment reached a steady state
and every process exited 0. With ``--record FILE.mcap`` every topic of every run goes into one
ROS 2 MCAP bag (:mod:`fsp_ros.tools.bag`).

The demo runs on the ``ROS_DOMAIN_ID`` of its environment when one is set (so that ``ros2 topic``
in the same shell sees it), else on a free one. SIGTERM stops it as Ctrl-C does: the node processes
are stopped, the bag is finished, and the exit code is 130.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import signal
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from types import FrameType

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
from std_msgs.msg import Float64MultiArray

from fsp_ros.core.errors import FspError
from fsp_ros.core.platform import default_config_path
from fsp_ros.core.rotations import FloatArray, quaternion_to_matrix, rpy_to_matrix, rpy_to_quaternion
from fsp_ros.nodes import NODE_EXECUTABLES
from fsp_ros.nodes.messages import pose_message, stamp_seconds
from fsp_ros.tools.demo_report import (
    ANGLE_TOLERANCE,
    ARRIVAL_TOLERANCE,
    POSITION_TOLERANCE,
    SMOOTHING,
    Recording,
    Segment,
    format_segments,
    format_table,
    plot_comparison,
    rotation_angle,
    summarise,
)
from fsp_ros.tools.processes import NodeProcesses, find_install_prefix

#: The layout of the demo's nodes (see the module's docstring for why not the shipped one).
DEMO_LAYOUT = "processes"


@dataclass(frozen=True)
class RunConfig:
    """One configuration of the nodes the demo runs."""

    title: str
    realistic_plant: bool  # load_simulator also loads realistic_plant.yaml
    feedback_correction: str  # ik_node feedback_correction
    compensate: bool  # ik_node compensate


RUNS = {
    "exact": RunConfig("exact plant (paper)", False, "integral", True),
    "off": RunConfig("realistic plant, correction off", True, "off", True),
    "integral": RunConfig("realistic plant, correction integral", True, "integral", True),
    "uncompensated": RunConfig("exact plant, compensate false", False, "off", False),
}
DEFAULT_RUNS = ("exact", "off", "integral")


def _pose(x_mm: float, y_mm: float, z_mm: float, roll_deg: float, pitch_deg: float, yaw_deg: float) -> FloatArray:
    return np.array([x_mm * 1e-3, y_mm * 1e-3, z_mm * 1e-3, *np.deg2rad([roll_deg, pitch_deg, yaw_deg])])


#: Where every run starts (the shipped home pose) and holds until the script starts.
HOME = _pose(0, 0, 270, 0, 0, 0)
#: (label, target): each published once; ik_node moves to it along its limited trajectory.
MOVES: tuple[tuple[str, FloatArray], ...] = (
    ("target A", _pose(1, -0.5, 270.5, 0.1, -0.05, 0.15)),
    ("target B", _pose(-1, 0.75, 269.5, -0.15, 0.12, -0.1)),
)
#: Seconds a target is held after the setpoint reached it (the segment's end), and the longest
#: wait for the setpoint to come any closer to it: ik_node slows a move when its ticks are late
#: (a move's clock advances one control period per tick at most), and on a loaded two-core machine
#: its ticks came 26 ms apart (p50), and the 0.35 s move to target A took longer than 20 s.
HOLD = 1.3
ARRIVAL_TIMEOUT = 20.0
#: Profile time of the load step after the switch to the step profile (set with the switch), and
#: the seconds the load segment lasts after the switch.
STEP_TIME = 0.3
STEP_FORCE = 100.0  # N along -z: with the realistic plant the shipped 200 N needs more than 150 V on a leg
LOAD_SEGMENT = STEP_TIME + 1.7
#: Seconds at the end of each segment whose estimates are its steady state.
WINDOW = 0.8
#: Seconds to wait for all the nodes (fk_node may train its network first).
START_TIMEOUT = 180.0
#: Seconds held at home after the first estimate before the script starts (the correction settles).
LEAD_IN = 0.5


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--runs", default=",".join(DEFAULT_RUNS),
                        help=f"comma-separated configurations to run, of {', '.join(RUNS)} (default: %(default)s)")
    parser.add_argument("--no-compensation", action="store_true",
                        help="also run the exact plant with ik_node compensate:=false (the run 'uncompensated')")
    parser.add_argument("--out", default="demo_out", help="directory for the figure, summary and node logs")
    parser.add_argument(
        "--install", help="install prefix of fsp_ros (default: from AMENT_PREFIX_PATH, else install/fsp_ros)"
    )
    parser.add_argument("--fk-model", help="trained network file for fk_node (default: trained at start-up, cached)")
    parser.add_argument("--record", metavar="FILE.mcap", help="record every topic of every run as a ROS 2 MCAP bag")


def chosen_runs(args: argparse.Namespace) -> list[str]:
    """The run names asked for, in order, each once."""
    names = [name.strip() for name in args.runs.split(",") if name.strip()]
    if args.no_compensation:
        names.append("uncompensated")
    unknown = [name for name in names if name not in RUNS]
    if unknown or not names:
        raise FspError(f"--runs takes names of {', '.join(RUNS)}, got {args.runs!r}")
    return list(dict.fromkeys(names))


def run(args: argparse.Namespace) -> int:
    names = chosen_runs(args)
    prefix = find_install_prefix(args.install)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    realistic = default_config_path(prefix).with_name("realistic_plant.yaml")
    print("fsp_ros closed-loop demo: ik_node (controller) -> load_simulator (plant) -> fk_node, saturation_monitor "
          f"watching; runs: {', '.join(RUNS[name].title for name in names)}; nodes from {prefix}")
    began = time.monotonic()
    recordings: list[Recording] = []
    codes: dict[str, dict[str, int]] = {}
    with chosen_domain() as domain, sigterm_as_interrupt():
        print(f"ROS_DOMAIN_ID {domain}")
        context = Context()
        rclpy.init(context=context, domain_id=domain)
        try:
            driver = Driver(context)
            bag = None
            if args.record:
                from fsp_ros.tools.bag import BagRecorder  # the MCAP writer only when recording

                bag = BagRecorder(driver.node, args.record)
            try:
                for name in names:
                    config = RUNS[name]
                    print(f"\n== run {name}: {config.title}")
                    with NodeProcesses(prefix, domain, out / "logs") as nodes:
                        start_nodes(nodes, config, realistic, args.fk_model)
                        driver.wait_ready(nodes)
                        recordings.append(driver.run_script(name, config.title))
                    codes[name] = nodes.exit_codes
                    print("stopped " + ", ".join(f"{node} (exit {code})" for node, code in nodes.exit_codes.items()))
            finally:
                if bag is not None:
                    counts = bag.close()
                    print(f"recorded {sum(counts.values())} messages on {len(counts)} topics to {args.record}")
                driver.close()
        finally:
            rclpy.try_shutdown(context=context)
    return finish(recordings, out, codes, time.monotonic() - began)


#: Largest ROS_DOMAIN_ID rcl accepts (with Fast DDS's default port mapping, on Linux).
MAX_DOMAIN_ID = 232


@contextlib.contextmanager
def chosen_domain() -> Iterator[int]:
    """The ``ROS_DOMAIN_ID`` of the environment when set (:class:`FspError` unless an integer in
    0..MAX_DOMAIN_ID), else a free domain for the time of the block."""
    text = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if not text:
        with domain_id() as domain:
            yield domain
        return
    if not text.isdigit() or int(text) > MAX_DOMAIN_ID:
        raise FspError(f"ROS_DOMAIN_ID must be an integer from 0 to {MAX_DOMAIN_ID}, got {text[:40]!r}")
    yield int(text)


#: Set by SIGINT or SIGTERM while the demo runs; its spin loops then raise KeyboardInterrupt.
STOP_REQUESTED = threading.Event()


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """While the block runs, SIGTERM is handled as Ctrl-C: either asks the script to stop (once: a
    second one during the clean-up is ignored), and the driver's next spin raises KeyboardInterrupt,
    so that the nodes are stopped and the bag is finished. The handler only sets a flag: an exception
    raised inside rclpy's own calls would come out as one of rclpy's errors instead."""
    def interrupt(_signum: int, _frame: FrameType | None) -> None:
        STOP_REQUESTED.set()

    STOP_REQUESTED.clear()
    previous = {signum: signal.signal(signum, interrupt) for signum in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def start_nodes(nodes: NodeProcesses, config: RunConfig, realistic: Path, fk_model: str | None) -> None:
    """The five nodes of one run, configured for it, each in a process of its own (:data:`DEMO_LAYOUT`)."""
    plant = ["--params-file", str(realistic)] if config.realistic_plant else []
    pids = nodes.start_control_loop(DEMO_LAYOUT, node_arguments={
        "load_simulator": [*plant, "-p", "profile.kind:=nominal"],
        "ik_node": ["-p", f"compensate:={'true' if config.compensate else 'false'}",
                    "-p", f"feedback_correction:='{config.feedback_correction}'"],
        "fk_node": ["-p", f"model_path:={fk_model}"] if fk_model else [],
    }, visualizer=True)
    print(f"started ({DEMO_LAYOUT} layout) " + ", ".join(f"{name} (pid {pid})" for name, pid in pids.items()))


def finish(recordings: list[Recording], out: Path, codes: dict[str, dict[str, int]], seconds: float) -> int:
    """Print the segments and the table, write the figure and closed_loop_summary.json; the exit code."""
    image = out / "closed_loop.png"
    plot_comparison(recordings, WINDOW, str(image))
    summaries = [summarise(recording, WINDOW) for recording in recordings]
    print()
    for summary in summaries:
        print(format_segments(summary))
    print(f"\nsteady state = the last {WINDOW:g} s of each segment; settled = the estimate (averaged over "
          f"{SMOOTHING * 1e3:g} ms) within {POSITION_TOLERANCE * 1e9:g} nm and {ANGLE_TOLERANCE * 1e9:g} nrad of the "
          "target to the segment's end, timed from the move's end or the load step")
    print(format_table(summaries))
    print(f"figure: {image}  (demo wall time {seconds:.0f} s)")
    summary_file = out / "closed_loop_summary.json"
    summary_file.write_text(json.dumps({"window_s": WINDOW, "runs": summaries, "figure": str(image),
                                        "exit_codes": codes, "wall_time_s": seconds}, indent=2))
    print(f"summary: {summary_file}")
    complete = all(summary["rms_position_m"] is not None for summary in summaries)
    if not complete or any(code != 0 for run_codes in codes.values() for code in run_codes.values()):
        return 1
    return 0


class Driver:
    """The demo's own node: sends targets, switches the load, listens to the loop's topics."""

    def __init__(self, context: Context) -> None:
        self.node = Node("fsp_demo", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.recording = Recording("", "")
        self.start = 0.0
        self.nodes_seen: set[str] = set()
        many = QoSProfile(depth=1000)  # 1 kHz streams; a busy executor must not lose the steady state
        node = self.node
        node.create_subscription(PoseStamped, "setpoint_pose", self.on_setpoint, many)
        node.create_subscription(Float64MultiArray, "pzt_voltage", self.on_voltage, many)
        node.create_subscription(PoseStamped, "estimated_pose", self.on_estimate, many)
        node.create_subscription(WrenchStamped, "load_wrench", self.on_wrench, qos_profile_sensor_data)
        node.create_subscription(DiagnosticArray, "/diagnostics", self.on_diagnostics, 50)
        self.publisher = node.create_publisher(PoseStamped, "target_pose", 10)
        self.parameters = node.create_client(SetParameters, "/load_simulator/set_parameters")

    def now(self) -> float:
        return self.node.get_clock().now().nanoseconds * 1e-9

    def elapsed(self) -> float:
        return self.now() - self.start

    # -- callbacks (times since the script started) -----------------------------------------------
    def on_setpoint(self, message: PoseStamped) -> None:
        p, o = message.pose.position, message.pose.orientation
        self.recording.setpoints.append((stamp_seconds(message.header.stamp) - self.start,
                                         np.array([p.x, p.y, p.z]), np.array([o.x, o.y, o.z, o.w])))

    def on_voltage(self, message: Float64MultiArray) -> None:
        self.recording.voltages.append((self.elapsed(), np.array(message.data)))

    def on_estimate(self, message: PoseStamped) -> None:
        p, o = message.pose.position, message.pose.orientation
        self.recording.estimates.append((stamp_seconds(message.header.stamp) - self.start,
                                         np.array([p.x, p.y, p.z]), np.array([o.x, o.y, o.z, o.w])))

    def on_wrench(self, message: WrenchStamped) -> None:
        f, m = message.wrench.force, message.wrench.torque
        self.recording.wrenches.append((stamp_seconds(message.header.stamp) - self.start,
                                        np.array([f.x, f.y, f.z, m.x, m.y, m.z])))

    def on_diagnostics(self, message: DiagnosticArray) -> None:
        self.nodes_seen.update(status.name for status in message.status if ":" not in status.name)

    # -- script ---------------------------------------------------------------------------------
    def spin_once(self, timeout: float) -> None:
        """One spin of the driver's executor; KeyboardInterrupt once a stop was asked for (a signal)."""
        self.executor.spin_once(timeout_sec=timeout)
        if STOP_REQUESTED.is_set():
            raise KeyboardInterrupt

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.spin_once(min(0.01, max(deadline - time.monotonic(), 0.0)))

    def wait_ready(self, nodes: NodeProcesses) -> None:
        """Until every node of this run reports on /diagnostics and ik_node subscribes the targets;
        then home is published once and held until an estimate came round the loop and LEAD_IN passed."""
        print("waiting for the nodes (on the first run fk_node trains its network, ~10-20 s; cached afterwards)")
        began = time.monotonic()
        self.nodes_seen.clear()
        self.recording = Recording("", "")
        wanted = {f"/{name}" for name in NODE_EXECUTABLES}
        deadline = began + START_TIMEOUT
        sent = False
        while not (sent and self.recording.estimates):
            if not sent and wanted <= self.nodes_seen and self.publisher.get_subscription_count():
                self.publish_target(HOME)  # ik_node is idle until its first target
                sent = True
            dead = nodes.exited()
            if dead:
                name = next(iter(dead))
                raise FspError(f"{name} exited with code {dead[name]} during start-up:\n{nodes.log_tail(name)}")
            if time.monotonic() > deadline:
                raise FspError(f"nodes not ready after {START_TIMEOUT:.0f} s (seen: {sorted(self.nodes_seen)})")
            self.spin_for(0.1)
        self.spin_for(LEAD_IN)
        print(f"all nodes up after {time.monotonic() - began:.1f} s; the script's clock starts now")

    def set_profile(self, **values: object) -> None:
        """Set load_simulator's profile parameters ``profile.<name>`` at once (its profile clock restarts)."""
        if not self.parameters.wait_for_service(timeout_sec=10.0):
            raise FspError("load_simulator's parameter service is not available")
        future = self.parameters.call_async(SetParameters.Request(
            parameters=[Parameter(f"profile.{name}", value=value).to_parameter_msg() for name, value in values.items()]
        ))
        deadline = time.monotonic() + 10.0
        while not future.done() and time.monotonic() < deadline:
            self.spin_once(0.01)
        result = future.result()
        if result is None or not result.results[0].successful:
            raise FspError(f"load_simulator refused profile {values}: {result}")

    def publish_target(self, target: FloatArray) -> None:
        """One target pose [x, y, z, roll, pitch, yaw] (m, rad), published once."""
        self.publisher.publish(pose_message(self.node.get_clock().now().to_msg(), "fsp_base", target[:3],
                                            rpy_to_quaternion(target[3:])))

    def wait_arrival(self, target: FloatArray) -> None:
        """Until ik_node's setpoint_pose is the target (its move ended); an error if the setpoint came
        no closer to it for ``ARRIVAL_TIMEOUT`` s."""
        goal = rpy_to_matrix(target[3:])
        deadline = time.monotonic() + ARRIVAL_TIMEOUT
        closest = (math.inf, math.inf)  # m, rad: the setpoint's distance to the target so far

        while True:
            if self.recording.setpoints:
                _, position, quaternion = self.recording.setpoints[-1]
                distance = (float(np.linalg.norm(position - target[:3])),
                            rotation_angle(quaternion_to_matrix(quaternion), goal))
                if max(distance) < ARRIVAL_TOLERANCE:
                    return
                if distance[0] < closest[0] or distance[1] < closest[1]:
                    closest = (min(distance[0], closest[0]), min(distance[1], closest[1]))
                    deadline = time.monotonic() + ARRIVAL_TIMEOUT
            if time.monotonic() > deadline:
                raise FspError(f"the setpoint came no closer to the target for {ARRIVAL_TIMEOUT:g} s")
            self.spin_for(0.01)

    def run_script(self, name: str, title: str) -> Recording:
        """Each target published once and held, then the load step; what the run saw."""
        self.start = self.now()
        self.recording = Recording(name, title)
        for label, target in MOVES:
            begin = self.elapsed()
            self.publish_target(target)
            self.wait_arrival(target)
            self.spin_for(HOLD)
            self.recording.segments.append(Segment(label, target, begin, self.elapsed(), load_change=False))
        begin = self.elapsed()
        self.set_profile(step_time=STEP_TIME, step_force=STEP_FORCE, kind="step")
        self.spin_for(begin + LOAD_SEGMENT - self.elapsed())
        self.recording.segments.append(Segment("load step", target, begin, self.elapsed(), load_change=True))
        self.spin_for(0.1)  # the last estimates of the window still in flight
        print(f"script done in {self.elapsed():.1f} s: {len(self.recording.estimates)} estimates, "
              f"{len(self.recording.setpoints)} setpoints")
        return self.recording

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
