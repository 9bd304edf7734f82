"""Faults, with the nodes as separate processes from the colcon install (``make build``).

- ``load_simulator`` killed (SIGKILL) mid-stream and restarted: ``fk_node`` reports STALE within
  2x its input timeout, ``ik_node`` answers every target meanwhile, and estimates resume within
  :data:`SIMULATOR_RECOVERY_LIMIT` of the restarted simulator being up.
- ``fk_node`` killed and restarted: it loads the model it cached (no retraining) and publishes its
  first estimate within :data:`FK_FIRST_ESTIMATE_LIMIT` of the restart.
- A corrupt or foreign model file: ``fk_node`` says so; a bad cache file is retrained and
  replaced, an explicitly configured bad file stops the node with a one-line reason (exit 2).
- SIGINT / SIGTERM: every node exits 0 with no traceback, also in the middle of training.

``make test`` runs this module twice. With the shipped loopback profile
(``config/fastdds_loopback_udp.xml`` in every process) the restart limits are the requirements'
1 s and 2 s. With Fast DDS's defaults they are 6 s: a node restarted after SIGKILL is up and
publishing 0.5-0.7 s after the spawn, but its peers keep writing into the killed process's
shared-memory segment, which the new process has recreated under the same name, until Fast DDS's
port watchdog notices; data to the new process then starts flowing only 1.2-4.2 s later
(measured here), or not at all: a restarted load_simulator's feedback never reached fk_node within
35 s in 1 of 3 runs (2026-12-25), so with the defaults that recovery is printed, not asserted.

Times are measured with ``time.monotonic()`` in this process, from the moment the signal is sent
or the process is spawned.
"""

from __future__ import annotations

import contextlib
import math
import signal
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped, WrenchStamped
from ros_harness import (
    NODE_NAMES,
    NodeProcess,
    Probe,
    Received,
    isolated_domain,
    loopback_profile_active,
    node_arguments,
    node_processes,
    shipped_parameters_file,
    target_pose,
)
from sensor_msgs.msg import JointState

from fsp_ros.core.kinematics import leg_lengths
from fsp_ros.core.platform import Platform, load_parameters_file
from fsp_ros.core.rotations import rpy_to_matrix
from fsp_ros.learning.dataset import Workspace, workspaces_from_parameters
from fsp_ros.learning.model_cache import TrainingSettings, cached_model_path
from fsp_ros.learning.network import FkNetwork
from fsp_ros.learning.training import train_lm
from fsp_ros.nodes.messages import joint_state_message
from fsp_ros.tools.ros_context import probe_context

#: fk_node's input timeout in these tests (s) and its diagnostics period (s).
FK_STALE_TIMEOUT = 0.5
DIAGNOSTICS_PERIOD = 0.05
#: ik_node's shipped hold_rate (Hz): an unchanged command is published again at this rate.
HOLD_RATE = 10.0
#: Rate of the target / feedback streams the probe publishes (Hz).
STREAM_RATE = 100.0
#: Small start-up training, so that a test trains in about a second.
TRAINING = {"training.samples": 300, "training.hidden": 12, "training.epochs": 40}
STARTUP_TIMEOUT = 60.0
STALE, OK = 3, 0

#: Seconds from a restart after SIGKILL to the loop running again (see the module docstring).
SIMULATOR_RECOVERY_LIMIT = 1.0 if loopback_profile_active() else 6.0
FK_FIRST_ESTIMATE_LIMIT = 2.0 if loopback_profile_active() else 6.0


def assert_clean_exit(node: NodeProcess, code: int) -> None:
    output = node.output()
    assert code == 0, f"{node.name} exited {code}:\n{output}"
    assert "Traceback" not in output, f"{node.name} printed a traceback:\n{output}"


class TargetStream:
    """Targets published by the probe at STREAM_RATE, stamped with the probe's clock."""

    def __init__(self, probe: Probe, home_height: float) -> None:
        self.sent: list[int] = []  # stamps in ns
        self.publisher = probe.node.create_publisher(PoseStamped, "target_pose", 10)
        self.probe, self.home_height = probe, home_height
        probe.node.create_timer(1.0 / STREAM_RATE, self.publish)

    def publish(self) -> None:
        now = self.probe.node.get_clock().now()
        phase = 2 * math.pi * 0.5 * now.nanoseconds * 1e-9
        self.publisher.publish(target_pose(self.home_height, phase, now.to_msg()))
        self.sent.append(now.nanoseconds)


def wait_until_ready(probe: Probe, fk: NodeProcess, since: int = 0) -> None:
    """Spin until fk_node logs that its network is ready (it is loaded or trained in the background)."""
    ready = probe.spin_until(lambda: "ready: method" in fk.output()[since:], STARTUP_TIMEOUT)
    assert ready, fk.output()


def stamp_ns(message: object) -> int:
    stamp = message.header.stamp
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def test_load_simulator_killed_and_restarted(tmp_path: Path, fk_model_file: Path, platform: Platform) -> None:
    fk_parameters = dict(model_path=fk_model_file, stale_timeout=FK_STALE_TIMEOUT, diagnostics_period=DIAGNOSTICS_PERIOD)
    with isolated_domain() as domain, probe_context(domain) as context:
        probe = Probe(context)
        ik = NodeProcess("ik_node", domain, tmp_path, node_arguments("ik_node", tmp_path))
        simulator = NodeProcess("load_simulator", domain, tmp_path, node_arguments("load_simulator", tmp_path))
        fk = NodeProcess("fk_node", domain, tmp_path, node_arguments("fk_node", tmp_path, **fk_parameters))
        try:
            with node_processes(ik, simulator, fk):
                commands = probe.record(JointState, "leg_lengths")
                estimates = probe.record(PoseStamped, "estimated_pose")
                wrenches = probe.record(WrenchStamped, "load_wrench", best_effort=True, keep=False)
                assert probe.wait_for_nodes(["ik_node", "load_simulator", "fk_node"], STARTUP_TIMEOUT), (
                    ik.output() + simulator.output() + fk.output()
                )
                stream = TargetStream(probe, platform.home_height)
                wait_until_ready(probe, fk)  # the fault hits the steady state
                assert probe.spin_until(lambda: len(estimates) >= 20, 30.0), "no estimates before the fault"

                killed, killed_stamp = time.monotonic(), time.time()
                sent_before_kill = len(stream.sent)
                simulator.kill()
                probe.spin_for(2.5 * FK_STALE_TIMEOUT + 0.5)
                # by fk_node's own stamps: the probe, busy with 1 kHz commands, may hear it later
                stale = [t - killed_stamp + killed for t, level in probe.stamped_levels.get("/fk_node", [])
                         if t > killed_stamp and level == STALE]
                heard = [t for t, level in probe.levels_since("/fk_node", killed) if level == STALE]
                outage = list(stream.sent[sent_before_kill:])

                simulator.start()
                spawned = time.monotonic()
                commanded_in_outage = len(commands.after(killed)) - len(commands.after(spawned))
                # Up = its first load_wrench (the killed one's name lingers in the graph for a while).
                assert probe.spin_until(lambda: bool(wrenches.after(spawned)), STARTUP_TIMEOUT), simulator.output()
                up = min(t for t in wrenches.times if t > spawned)

                def recovered() -> bool:
                    return bool(estimates.after(up)) and any(
                        level == OK for _, level in probe.levels_since("/fk_node", up)
                    )

                probe.spin_until(recovered, 10.0)
                recovery = time.monotonic()
        finally:
            probe.close()

    resumed = estimates.after(up)
    # The controller goes on commanding the moving targets without its plant: at least at hold_rate.
    least = HOLD_RATE * (spawned - killed) / 2
    facts = {
        "targets during the outage": len(outage),
        "commands published during the outage": commanded_in_outage,
        "fk_node STALE after (s)": round(stale[0] - killed, 3) if stale else None,
        "the probe heard it after (s)": round(heard[0] - killed, 3) if heard else None,
        "restarted simulator up after spawn (s)": round(up - spawned, 3),
        "estimates resumed after up (s)": round(min(t for t in estimates.times if t > up) - up, 3) if resumed else None,
        "recovered (estimates and fk_node OK) after up (s)": round(recovery - up, 3) if recovered() else None,
    }
    print(f"load_simulator killed and restarted: {facts}")
    problems = []
    if not outage or commanded_in_outage < least:
        problems.append(f"ik_node stopped commanding during the outage (fewer than {least:.0f} commands)")
    if not stale:
        problems.append("fk_node never reported STALE after its feedback stopped (it has no input timeout)")
    elif stale[0] - killed > 2 * FK_STALE_TIMEOUT:
        problems.append(f"STALE later than 2 x {FK_STALE_TIMEOUT} s")
    # With Fast DDS's defaults the restarted process may not be reached at all (module docstring):
    # the recovery is printed there, and asserted with the loopback profile, made for crash recovery.
    if loopback_profile_active() and (not recovered() or recovery - up > SIMULATOR_RECOVERY_LIMIT):
        problems.append(f"no full recovery within {SIMULATOR_RECOVERY_LIMIT} s of the restarted simulator being up")
    assert not problems, f"{problems}; measured: {facts}"


def feedback_message(platform: Platform, stamp: object) -> JointState:
    """A valid leg_length_feedback for a pose near home."""
    pose = np.array([0.002, -0.001, platform.home_height + 0.001, 0.01, -0.005, 0.02])
    lengths = leg_lengths(platform, pose[:3], rpy_to_matrix(pose[3:]))
    return joint_state_message(stamp, lengths)


class FeedbackStream:
    """leg_length_feedback published by the probe at STREAM_RATE."""

    def __init__(self, probe: Probe, platform: Platform) -> None:
        self.publisher = probe.node.create_publisher(JointState, "leg_length_feedback", 10)
        self.probe, self.platform = probe, platform
        probe.node.create_timer(1.0 / STREAM_RATE, self.publish)

    def publish(self) -> None:
        self.publisher.publish(feedback_message(self.platform, self.probe.node.get_clock().now().to_msg()))


def cache_files(ros_home: Path) -> list[Path]:
    return sorted((ros_home / "fsp_ros" / "fk_models").glob("*.npz"))


@contextlib.contextmanager
def fk_node_answering_feedback(tmp_path: Path, platform: Platform) -> Iterator[tuple[Probe, NodeProcess, Received]]:
    """fk_node (small training settings) as a process, answering the probe's feedback stream.

    Yields once its network is ready and it has published a few estimates.
    """
    with isolated_domain() as domain, probe_context(domain) as context:
        probe = Probe(context)
        fk = NodeProcess("fk_node", domain, tmp_path, node_arguments("fk_node", tmp_path, **TRAINING))
        try:
            with node_processes(fk):
                estimates = probe.record(PoseStamped, "estimated_pose")
                FeedbackStream(probe, platform)
                wait_until_ready(probe, fk)
                assert probe.spin_until(lambda: len(estimates) > 5, STARTUP_TIMEOUT), fk.output()
                yield probe, fk, estimates
        finally:
            probe.close()


def test_fk_node_restarts_with_its_cached_model(tmp_path: Path, platform: Platform) -> None:
    with fk_node_answering_feedback(tmp_path, platform) as (probe, fk, estimates):
        first_log = fk.output()
        (cached,) = cache_files(tmp_path / "ros_home")
        trained_at = cached.stat().st_mtime_ns

        fk.kill()
        fk.start()
        spawned = time.monotonic()
        # Up = its first status (the killed one's name lingers in the graph for a while).
        assert probe.spin_until(lambda: bool(probe.levels_since("/fk_node", spawned)), STARTUP_TIMEOUT)
        visible = probe.levels_since("/fk_node", spawned)[0][0] - spawned
        assert probe.spin_until(lambda: bool(estimates.after(spawned)), STARTUP_TIMEOUT), fk.output()
        first_estimate = min(t for t in estimates.times if t > spawned) - spawned
        wait_until_ready(probe, fk, since=len(first_log))
    second_log = fk.output()[len(first_log):]
    assert "training the" in first_log and "cached as" in first_log, first_log
    assert "loaded from cache" in second_log and "training the" not in second_log, second_log
    assert cache_files(tmp_path / "ros_home") == [cached] and cached.stat().st_mtime_ns == trained_at
    assert first_estimate <= FK_FIRST_ESTIMATE_LIMIT, (
        f"first estimate {first_estimate:.2f} s after the restart, {first_estimate - visible:.2f} s "
        f"after its first status ({visible:.2f} s)"
    )


def test_fk_node_replaces_a_corrupt_cached_model(
    tmp_path: Path, platform: Platform, monkeypatch: pytest.MonkeyPatch
) -> None:
    shipped = load_parameters_file(shipped_parameters_file())
    workspace = workspaces_from_parameters(shipped)["nominal"]
    settings = TrainingSettings(
        samples=TRAINING["training.samples"], hidden=TRAINING["training.hidden"],
        epochs=TRAINING["training.epochs"], seed=0, method="lm",
    )
    monkeypatch.setenv("ROS_HOME", str(tmp_path / "ros_home"))  # where the node will look
    cache = cached_model_path(platform, workspace, settings)
    cache.parent.mkdir(parents=True)
    cache.write_bytes(b"PK\x03\x04 this is not a model")
    with fk_node_answering_feedback(tmp_path, platform) as (_, fk, _):
        code = fk.stop(signal.SIGINT)
    log = fk.output()
    assert "cached model unusable" in log and "corrupt" in log and "training the" in log, log
    assert_clean_exit(fk, code)
    FkNetwork.load(cache, platform)  # replaced by a good model


def foreign_model(platform: Platform, path: Path) -> Path:
    """A valid model file, trained for a platform 5 mm taller than ``platform``."""
    other = platform.replace(home_height=platform.home_height + 0.005)
    network, _ = train_lm(other, Workspace(0.02, 0.087), samples=100, hidden=4, epochs=5, seed=0)
    network.save(path)
    return path


@pytest.mark.parametrize("kind", ["foreign", "corrupt", "pickled"])
def test_fk_node_refuses_a_bad_configured_model_file(tmp_path: Path, platform: Platform, kind: str) -> None:
    path = tmp_path / "model.npz"
    marker = tmp_path / "ran"
    if kind == "foreign":
        foreign_model(platform, path)
        expected = "another platform"
    elif kind == "corrupt":
        path.write_bytes(b"\x93NUMPY" + np.random.default_rng(0).bytes(4096))  # a broken .npy header
        expected = "corrupt"
    else:
        import pickle

        from test_security import TouchMarker

        path.write_bytes(pickle.dumps(TouchMarker(marker)))
        expected = "model file"
    with isolated_domain() as domain:
        fk = NodeProcess("fk_node", domain, tmp_path, node_arguments("fk_node", tmp_path, model_path=path))
        with node_processes(fk):
            deadline = time.monotonic() + STARTUP_TIMEOUT
            while fk.running() and time.monotonic() < deadline:
                time.sleep(0.05)
            code = fk.stop(signal.SIGINT)
    output = fk.output()
    assert code == 2, output
    assert expected in output and str(path) in output, output
    assert "Traceback" not in output, output
    assert not marker.exists()


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_every_node_exits_cleanly_on_a_signal(tmp_path: Path, fk_model_file: Path, platform: Platform, signum: int) -> None:
    with isolated_domain() as domain, probe_context(domain) as context:
        probe = Probe(context)
        nodes = [
            NodeProcess(
                name, domain, tmp_path,
                node_arguments(name, tmp_path, **({"model_path": fk_model_file} if name == "fk_node" else {})),
            )
            for name in NODE_NAMES
        ]
        try:
            with node_processes(*nodes):
                assert probe.wait_for_nodes(NODE_NAMES, STARTUP_TIMEOUT), [node.output() for node in nodes]
                estimates = probe.record(PoseStamped, "estimated_pose")
                TargetStream(probe, platform.home_height)
                assert probe.spin_until(lambda: len(estimates) >= 10, 30.0), "the loop is not running"
                for node in nodes:  # one signal each, as a supervisor sends it
                    node.signal(signum)
                codes = [node.wait(timeout=20.0) for node in nodes]
        finally:
            probe.close()
    for node, code in zip(nodes, codes, strict=False):
        assert_clean_exit(node, code)


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_fk_node_exits_cleanly_when_signalled_during_training(tmp_path: Path, signum: int) -> None:
    with isolated_domain() as domain:
        fk = NodeProcess("fk_node", domain, tmp_path, node_arguments("fk_node", tmp_path))  # full training
        with node_processes(fk):
            deadline = time.monotonic() + STARTUP_TIMEOUT
            while "training epoch" not in fk.output() and time.monotonic() < deadline:
                time.sleep(0.05)
            assert "training epoch" in fk.output(), fk.output()
            fk.signal(signum)
            code = fk.wait(timeout=20.0)
    assert_clean_exit(fk, code)
    assert not cache_files(tmp_path / "ros_home"), "an interrupted training left a cache file"


# --- a lying model file, a background thread that fails -------------------------------------------


def huge_shape_model(platform: Platform, path: Path) -> Path:
    """A small .npz whose hidden_weights header claims (10^12, 6) float64 (48 TB)."""
    from test_security import model_arrays, write_members

    header = {"descr": "<f8", "fortran_order": False, "shape": (10**12, 6)}
    return write_members(path, {"hidden_weights": (header, bytes(48))}, model_arrays(platform, np.random.default_rng(0)))


def test_fk_node_stops_with_one_line_on_a_model_file_that_lies(tmp_path: Path, platform: Platform) -> None:
    path = huge_shape_model(platform, tmp_path / "model.npz")
    with isolated_domain() as domain:
        fk = NodeProcess("fk_node", domain, tmp_path, node_arguments("fk_node", tmp_path, model_path=path))
        with node_processes(fk):
            code = fk.wait(timeout=STARTUP_TIMEOUT)
    output = fk.output()
    assert code == 2, output
    assert "Traceback" not in output and "shape" in output and str(path) in output, output
    assert len([line for line in output.splitlines() if line.startswith("error:")]) == 1, output


def test_a_failure_in_fk_node_s_preparation_thread_is_never_silent(
    fk_model_file: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Anything the background thread raises (here MemoryError) makes the status ERROR with the
    reason and stops the node, which run() turns into exit code 2."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from ros_harness import spin_until

    from fsp_ros.learning import model_cache
    from fsp_ros.nodes.fk_node import FkNode

    def exhausted(*_: object, **__: object) -> None:
        raise MemoryError("the test's allocation failure")

    monkeypatch.setattr(model_cache, "prepare_model", exhausted)
    with isolated_domain() as domain, probe_context(domain) as context:
        statuses: list[object] = []
        listener = rclpy.create_node("status_listener", context=context)
        listener.create_subscription(DiagnosticArray, "/diagnostics", statuses.append, 10)
        node = FkNode(context=context, parameter_overrides=[
            Parameter("model_path", value=str(fk_model_file)), Parameter("diagnostics_period", value=60.0),
        ])
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(listener)
        executor.add_node(node)  # the preparation starts with the node's first spin
        try:
            # the node shuts the context down from its thread, maybe while a spin builds its wait set
            # (rcl's "context is not valid", a RuntimeError): either way the context must be down
            with contextlib.suppress(ExternalShutdownException, RuntimeError):
                spin_until(executor, lambda: not context.ok(), 30.0)
            node.preparation.join(timeout=10.0)
            assert not context.ok(), "the node was not stopped"
            assert "MemoryError" in (node.fatal_error or "") and not node.started
        finally:
            listener.destroy_node()
            node.destroy_node()


# --- one-line errors: node start-up -----------------------------------------------------------------


def start_up_case(tmp_path: Path, case: str) -> tuple[list[str], dict[str, str]]:
    """ROS arguments and environment of a node start-up that must fail."""
    import os

    params = tmp_path / "params.yaml"
    if case == "fifo":
        os.mkfifo(params)
    elif case == "binary":
        params.write_bytes(np.random.default_rng(1).bytes(4096))
    elif case == "duplicate":
        params.write_text("/**:\n  ros__parameters:\n    frame_id: a\n    frame_id: b\n")
    elif case == "mixed_list":
        params.write_text("/**:\n  ros__parameters:\n    load:\n      com: [0.0, 'x', 1]\n")
    elif case == "alias_bomb":  # 8 levels of ten aliases: 10^8 numbers once expanded, 0.8 kB of text
        levels = [f"&b{i} [{', '.join([f'*b{i - 1}'] * 10)}]" for i in range(1, 9)]
        params.write_text(f"/**:\n  ros__parameters:\n    load:\n      com: [&b0 [0.1], {', '.join(levels)}, *b8]\n")
    elif case == "long_list":  # 1 MB
        params.write_text("/**:\n  ros__parameters:\n    load:\n      com: [" + ", ".join(["0.1"] * 200_000) + "]\n")
    if case in ("fifo", "binary", "duplicate", "mixed_list", "alias_bomb", "long_list"):
        return ["--params-file", str(params)], {}
    if case == "device":
        return ["--params-file", "/dev/zero"], {}
    if case == "malformed_p":
        return ["-p", "frame_id"], {}
    if case == "bad_remap":
        return ["-r", "__node:=1bad"], {}
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    return [], {"ROS_LOG_DIR": str(blocker / "log")}  # unwritable: its parent is a file


@pytest.mark.parametrize(
    "case", ["fifo", "device", "binary", "duplicate", "mixed_list", "alias_bomb", "long_list", "malformed_p",
             "bad_remap", "log_dir"]
)
def test_node_start_up_failures_are_one_line_and_exit_2(tmp_path: Path, case: str) -> None:
    arguments, environment = start_up_case(tmp_path, case)
    with isolated_domain() as domain:
        node = NodeProcess("ik_node", domain, tmp_path, arguments, environment)
        with node_processes(node):
            code = node.wait(timeout=30.0)  # a FIFO must not hang it
    output = node.output()
    assert code == 2, output
    assert "Traceback" not in output, output
    errors = [line for line in output.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and len(errors[0]) < 400, output


# --- node command lines -----------------------------------------------------------------------------


@pytest.mark.parametrize("arguments", [["--help"], ["-h"], ["--ros-args", "--help"]], ids=["help", "h", "ros-args"])
@pytest.mark.parametrize("name", NODE_NAMES)
def test_every_node_prints_its_help_and_exits_0(tmp_path: Path, name: str, arguments: list[str]) -> None:
    import importlib
    import subprocess

    from fsp_ros.tools.processes import PACKAGE, find_install_prefix, node_environment

    module = importlib.import_module(f"fsp_ros.nodes.{name}")
    prefix = find_install_prefix()
    command = [str(prefix / "lib" / PACKAGE / name), *arguments]
    with isolated_domain() as domain:
        result = subprocess.run(
            command, capture_output=True, text=True, timeout=60, env=node_environment(prefix, domain, tmp_path),
        )
    assert result.returncode == 0, result.stderr
    assert "Traceback" not in result.stderr and "ready:" not in result.stdout + result.stderr
    text = result.stdout
    assert text.startswith("usage:") and name in text.splitlines()[0]
    subscribed = {"ik_node": "target_pose", "fk_node": "leg_length_feedback", "load_simulator": "leg_lengths",
                  "saturation_monitor": "pzt_voltage", "platform_visualizer": "estimated_pose"}.get(name, "")
    assert subscribed in text
    for spec in module.SPECS:
        assert f"  {spec.name} = " in text, spec.name


def test_a_node_logs_one_ready_line_with_what_it_serves(tmp_path: Path) -> None:
    with isolated_domain() as domain:
        ik = NodeProcess("ik_node", domain, tmp_path, node_arguments("ik_node", tmp_path))
        with node_processes(ik):
            deadline = time.monotonic() + STARTUP_TIMEOUT
            while "ready:" not in ik.output() and time.monotonic() < deadline:
                time.sleep(0.05)
            time.sleep(0.5)
            code = ik.stop(signal.SIGINT)
    output = ik.output()
    assert code == 0, output
    ready = [line for line in output.splitlines() if "ready:" in line]
    assert len(ready) == 1, output
    assert "/target_pose" in ready[0] and "/leg_lengths" in ready[0]
    assert str(shipped_parameters_file()) in ready[0]


# --- one-line errors: the command line --------------------------------------------------------------


def cli(*arguments: str, timeout: float = 60.0, stdout: int | None = None) -> tuple[int, str]:
    """Run ``python -m fsp_ros`` in the source tree; its exit code and stderr."""
    import subprocess
    import sys

    from ros_harness import REPOSITORY

    result = subprocess.run(
        [sys.executable, "-m", "fsp_ros", *arguments], stdout=stdout if stdout is not None else subprocess.DEVNULL,
        stderr=subprocess.PIPE, text=True, timeout=timeout, cwd=REPOSITORY,
    )
    return result.returncode, result.stderr


def assert_one_line(code: int, stderr: str, *words: str) -> None:
    assert code == 2, stderr
    assert "Traceback" not in stderr and len(stderr.strip().splitlines()) == 1, stderr
    assert len(stderr) < 500, stderr[:600]
    for word in words:
        assert word in stderr, stderr


@pytest.mark.parametrize("kind", ["binary", "device", "fifo", "duplicate", "directory"])
def test_cli_config_that_cannot_be_a_parameters_file(tmp_path: Path, kind: str) -> None:
    import os

    path = tmp_path / "config.yaml"
    if kind == "binary":
        path.write_bytes(np.random.default_rng(2).bytes(2048))
    elif kind == "device":
        path = Path("/dev/zero")
    elif kind == "fifo":
        os.mkfifo(path)
    elif kind == "duplicate":
        path.write_text("/**:\n  ros__parameters:\n    load:\n      mass: 50.0\n      mass: 500.0\n")
    else:
        path = tmp_path
    for command in (["ik", "--pose", "0", "0", "0.27", "0", "0", "0"], ["fk", "--legs", *["0.2872"] * 6]):
        code, stderr = cli(*command, "--config", str(path), timeout=30.0)  # a FIFO must not hang
        assert_one_line(code, stderr, str(path))


@pytest.mark.parametrize(
    ("option", "value"),
    [("--samples", "100000000000"), ("--hidden", "1000000000"), ("--seed", "-1"), ("--epochs", "9" * 4000)],
)
def test_cli_train_refuses_sizes_it_cannot_run(tmp_path: Path, option: str, value: str) -> None:
    code, stderr = cli("train", "--out", str(tmp_path / "model.npz"), option, value)
    assert_one_line(code, stderr, option)
    assert not (tmp_path / "model.npz").exists()


def test_cli_train_refuses_a_run_that_does_not_fit_in_memory(tmp_path: Path) -> None:
    code, stderr = cli("train", "--out", str(tmp_path / "model.npz"), "--samples", "10000000", "--hidden", "1000")
    assert_one_line(code, stderr, "GB")


def test_cli_limit_exit_code_survives_a_closed_pipe() -> None:
    """Exit code 1 (a limit exceeded) stays 1 when the reader of stdout is gone or the disk is full."""
    import subprocess
    import sys

    from ros_harness import REPOSITORY

    over = ["ik", "--pose", "0", "0", "0.27", "0", "0", "0", "--load-force", "0", "0", "-5000"]
    code, _ = cli(*over)
    assert code == 1  # the control
    reader_gone = subprocess.Popen(
        [sys.executable, "-m", "fsp_ros", *over], stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=REPOSITORY,
    )
    assert reader_gone.stdout is not None
    reader_gone.stdout.close()  # the reader exits before the table is printed
    _, stderr = reader_gone.communicate(timeout=60)
    assert reader_gone.returncode == 1, stderr
    assert b"Traceback" not in stderr
    with open("/dev/full", "wb") as full:
        code, stderr_text = cli(*over, stdout=full.fileno())
    assert code == 1 and "Traceback" not in stderr_text, stderr_text
    with open("/dev/full", "wb") as full:
        code, stderr_text = cli(*over[:8], stdout=full.fileno())  # within limits, but nothing could be written
    assert_one_line(code, stderr_text, "No space left")


def test_cli_blames_an_absurd_load_on_the_load_with_bounded_numbers() -> None:
    for force in (["0", "0", "1e300"], ["1e10", "0", "0"], ["0", "0", "1.7e308"]):
        code, stderr = cli("ik", "--pose", "0", "0", "0.27", "0", "0", "0", "--load-force", *force)
        assert_one_line(code, stderr, "load")
        assert "stroke [" not in stderr and "singular" not in stderr, stderr


def test_cli_echoes_a_huge_argument_bounded() -> None:
    code, stderr = cli("ik", "--pose", "0", "0", "0.27", "0", "0", "x" * 100_000)
    assert code == 2 and len(stderr) < 1000, stderr[:1000]
    assert "invalid float value" in stderr
