"""The operator's interface with every installed node running as its own process (the exact plant,
the shipped parameters): MoveTo succeeded with feedback, refused, cancelled and preempted; CheckPose
as the move judges; halt; a target published once, as ``ros2 topic pub --once`` does, is used every
time with the visualizer running. Figures are checked against the motion limits and the stroke the
test reads from the shipped parameters."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
import rclpy
import yaml
from fsp_interfaces.action import MoveTo
from fsp_interfaces.srv import CheckPose
from geometry_msgs.msg import PoseStamped
from rclpy.action import ActionClient
from rclpy.action.client import ClientGoalHandle
from rclpy.duration import Duration
from ros_harness import Harness, ros_context, status_values, target_message
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from fsp_ros.core.motion import MotionLimits
from fsp_ros.core.platform import default_config_path
from fsp_ros.nodes import status_keys
from fsp_ros.nodes.messages import stamp_seconds
from fsp_ros.tools.processes import NodeProcesses

START = 120.0  # s; five Python processes starting on a loaded 2-core machine
LIMITS = MotionLimits()  # the shipped motion limits are the defaults
CONTROL_RATE = 1000.0  # Hz, the shipped control_rate


class Operator:
    """The probe's action client, its outputs and the node processes."""

    def __init__(self, rig: Harness, nodes: NodeProcesses) -> None:
        self.rig, self.nodes = rig, nodes
        self.client = ActionClient(rig.probe, MoveTo, "/move_to")
        self.commands = rig.collect(JointState, "leg_lengths", 10000)
        self.targets = rig.publisher(PoseStamped, "target_pose")

    def send(self, pose: np.ndarray, feedback: list | None = None, **goal_fields: float) -> ClientGoalHandle:
        goal = MoveTo.Goal(target=target_message(pose, 0.0), **goal_fields)
        future = self.client.send_goal_async(goal, feedback_callback=None if feedback is None else feedback.append)
        assert self.rig.spin_until(future.done), "goal not answered"
        handle = future.result()
        assert handle.accepted
        return handle

    def result(self, handle: ClientGoalHandle, timeout: float = 60.0) -> MoveTo.Result:
        future = handle.get_result_async()
        assert self.rig.spin_until(future.done, timeout), "no result"
        return future.result().result

    def status(self) -> dict[str, str]:
        return status_values(self.rig.fresh_status("/ik_node"))


@pytest.fixture(scope="module")
def operator(colcon_install, fk_model_file, tmp_path_factory) -> Iterator[Operator]:
    logs = tmp_path_factory.mktemp("operator_logs")
    with ros_context() as (context, domain), NodeProcesses(colcon_install, domain, logs) as nodes:
        nodes.start_control_loop("processes", ["-p", f"model_path:={fk_model_file}"], visualizer=True)
        rig = Harness(context)
        try:
            ops = Operator(rig, nodes)
            assert rig.spin_until(lambda: ops.client.server_is_ready() and not nodes.exited(), START), (
                nodes.exited(), nodes.log_tails())
            assert rig.spin_until(lambda: "/fk_node" in rig.diagnostics and "/saturation_monitor" in rig.diagnostics,
                                  START), nodes.log_tails()
            yield ops
        finally:
            rig.close()
    assert set(nodes.exit_codes.values()) == {0}, (nodes.exit_codes, nodes.log_tails())


def _home(platform) -> np.ndarray:
    return np.array([0.0, 0.0, platform.home_height, 0.0, 0.0, 0.0])


def test_a_goal_succeeds_on_target_with_feedback_during_the_move(operator, platform) -> None:
    feedback: list = []
    target = _home(platform) + [0.002, -0.001, 0.0, 0.0, 0.0, 0.004]
    result = operator.result(operator.send(target, feedback))
    assert result.code == MoveTo.Result.SUCCEEDED, result.reason
    window = 1e-8  # m, the shipped on_target.position_window
    assert 0.0 <= result.position_error <= window and 0.0 <= result.orientation_error <= 1e-7
    distance = float(np.linalg.norm(target[:3] - _home(platform)[:3]))
    planned = distance / LIMITS.max_linear_velocity  # a lower bound of the move's time
    assert result.move_time >= planned * 0.99 and result.settle_time >= 0.0
    remaining = [f.feedback.distance_remaining for f in feedback]
    assert len(remaining) >= 3 and remaining[0] > remaining[-1]
    print(f"MoveTo 2.2 mm: move {result.move_time:.3f} s (>= {planned:.3f} s), settle {result.settle_time:.3f} s, "
          f"final error {result.position_error * 1e9:.3f} nm, {len(feedback)} feedback messages")


def test_a_goal_outside_the_stroke_is_refused_at_once_and_nothing_moves(operator, platform) -> None:
    moves = int(operator.status()[status_keys.MOVES_STARTED])
    result = operator.result(operator.send(_home(platform) + [0.0, 0.0, 0.2, 0.0, 0.0, 0.0]), timeout=30.0)
    assert result.code == MoveTo.Result.REFUSED and "stroke" in result.reason
    assert int(operator.status()[status_keys.MOVES_STARTED]) == moves


def test_a_cancel_decelerates_within_the_limits_and_a_new_goal_preempts(operator, platform) -> None:
    rig = operator.rig
    start = rig.now()
    handle = operator.send(_home(platform) + [0.008, 0.0, 0.0, 0.0, 0.0, 0.0])
    rig.spin_until(lambda: rig.now() > start + 0.6, timeout=10.0)  # cruising
    cancel = handle.cancel_goal_async()
    assert rig.spin_until(cancel.done)
    result = operator.result(handle)
    assert result.code == MoveTo.Result.CANCELLED, result.reason
    moved = [m for m in operator.commands if stamp_seconds(m.header.stamp) >= start]
    lengths = np.array([m.position for m in moved])
    ticks = np.maximum(np.round(np.diff([stamp_seconds(m.header.stamp) for m in moved]) * CONTROL_RATE), 1.0)
    steps = np.max(np.abs(np.diff(lengths, axis=0)), axis=1)
    assert np.max(steps / np.minimum(ticks, 5.0)) <= platform.max_leg_velocity / CONTROL_RATE * 1.01

    # the second goal goes once the first is under way (a fixed wait could outlast the first's move)
    progress: list = []
    first = operator.send(_home(platform) + [0.0, 0.004, 0.0, 0.0, 0.0, 0.0], feedback=progress)
    assert rig.spin_until(lambda: any(f.feedback.distance_remaining > 0.001 for f in progress), timeout=10.0)
    second = operator.send(_home(platform))
    assert operator.result(first).code == MoveTo.Result.PREEMPTED
    assert operator.result(second).code == MoveTo.Result.SUCCEEDED


def test_check_pose_answers_as_the_move_does_and_moves_nothing(operator, platform) -> None:
    moves = int(operator.status()[status_keys.MOVES_STARTED])
    cases = {
        "reachable": (_home(platform) + [0.003, 0.0, 0.0, 0.0, 0.0, 0.0], True, ""),
        # off to one side, so that one leg is clearly the furthest out: straight up, all six are nearly
        # tied and the leg named would depend on nanometres of feedback correction
        "stroke": (_home(platform) + [0.01, 0.0, 0.2, 0.0, 0.0, 0.0], False, "stroke"),
    }
    for name, (pose, reachable, layer) in cases.items():
        request = CheckPose.Request(poses=[target_message(pose, 0.0)])
        response = operator.rig.call(CheckPose, "/check_pose", request)
        assert response.reachable is reachable, (name, response.reason)
        assert response.limit_layer == layer, (name, response.limit_layer)
        if reachable:
            assert len(response.stroke_headroom) == 6 and min(response.stroke_headroom) > 0.0
            assert response.duration >= 0.003 / LIMITS.max_linear_velocity * 0.99
        # the move answers the same
        result = operator.result(operator.send(pose))
        assert (result.code == MoveTo.Result.SUCCEEDED) is reachable, (name, result.reason)
        if not reachable:
            assert result.reason.replace("path refused: ", "") == response.reason
    assert int(operator.status()[status_keys.MOVES_STARTED]) == moves + 1  # only the reachable one moved


def test_halt_stops_within_the_stopping_distance(operator, platform) -> None:
    rig = operator.rig
    setpoints = rig.collect(PoseStamped, "setpoint_pose", 10000)
    assert rig.spin_until(lambda: bool(setpoints))  # matched before the move (the hold comes at hold_rate)
    handle = operator.send(_home(platform) + [-0.01, 0.0, 0.0, 0.0, 0.0, 0.0])
    start = rig.now()
    rig.spin_until(lambda: rig.now() > start + 1.0, timeout=10.0)
    assert rig.call(Trigger, "/halt", Trigger.Request()).success
    result = operator.result(handle)
    assert result.code == MoveTo.Result.CANCELLED and "halt" in result.reason
    halted_at = float(operator.status()[status_keys.LAST_HALT_TIME])  # when ik_node took the call
    final = stamp_seconds(setpoints[-1].header.stamp)
    assert rig.spin_until(lambda: stamp_seconds(setpoints[-1].header.stamp) > final + 0.3, timeout=30.0)  # all in
    times = np.array([stamp_seconds(m.header.stamp) for m in setpoints])
    x = np.array([m.pose.position.x for m in setpoints])
    before = x[times <= halted_at]
    # from the last setpoint before the call: at most the speed limit for the time until the call, then
    # v² / (2a) (its stop's margin, 1 %) and one tick's travel
    speed, gap = LIMITS.max_linear_velocity, halted_at - times[times <= halted_at][-1]
    bound = 1.01 * speed**2 / (2 * LIMITS.max_linear_acceleration) + speed * (gap + 1.0 / CONTROL_RATE)
    travelled = before[-1] - x[-1]
    print(f"halt: {travelled * 1e6:.1f} um after the last setpoint {gap * 1e3:.1f} ms before the call, "
          f"bound {bound * 1e6:.1f} um")
    assert 0.0 <= travelled <= bound


def test_a_target_published_once_is_used_every_time_with_the_visualizer_running(operator, platform) -> None:
    rig = operator.rig
    used = int(operator.status()[status_keys.TARGETS_RECEIVED])
    for attempt in range(20):
        node = rclpy.create_node(f"once_{attempt}", context=rig.context)  # a new publisher each time
        publisher = node.create_publisher(PoseStamped, "/target_pose", 10)
        assert rig.spin_until(lambda: publisher.get_subscription_count() > 0, timeout=30.0)  # as --once waits
        offset = 1e-4 * (attempt % 2)
        publisher.publish(target_message(_home(platform) + [offset, 0.0, 0.0, 0.0, 0.0, 0.0], 0.0))
        # acknowledged by its one subscriber before the publisher goes (ros2 topic pub keeps it 0.1 s,
        # which a loaded machine can outlast: 19 of 20 arrived once here)
        assert publisher.wait_for_all_acked(Duration(seconds=10.0))
        node.destroy_node()
    counts: list[int] = []
    assert rig.spin_until(lambda: counts.append(int(operator.status()[status_keys.TARGETS_RECEIVED])) or
                          counts[-1] == used + 20, timeout=30.0), (used, counts[-1:])


def test_a_sagging_plant_trips_the_following_error_fault_until_it_is_cleared(operator, platform) -> None:
    """Last in this module: it leaves the plant as it found it, but runs it into the fault first."""
    rig = operator.rig
    # the stacks give way 100 times: the platform sags by 99 times the model's 38 nm compression, 3.8 um,
    # past a following_error limit of 2 um (the shipped 1 mm leaves room for a moving platform's lag)
    for name in ("following_error.limit", "following_error.leg_limit"):
        rig.set_parameter("ik_node", name, 2e-6)
    rig.set_parameter("load_simulator", "plant.stiffness_scale", [0.01] * 6)
    status = rig.fresh_status("/ik_node", lambda s: "fault" in s.message, timeout=60.0)
    assert status.level == b"\x02" and "following error" in status.message
    result = operator.result(operator.send(_home(platform) + [0.001, 0.0, 0.0, 0.0, 0.0, 0.0]), timeout=30.0)
    assert result.code == MoveTo.Result.REFUSED and "clear_fault" in result.reason
    rig.set_parameter("load_simulator", "plant.stiffness_scale", [1.0] * 6)
    for name in ("following_error.limit", "following_error.leg_limit"):
        rig.set_parameter("ik_node", name, 1e-3)
    assert rig.call(Trigger, "/clear_fault", Trigger.Request()).success
    # the correction took up the sag up to correction.limit meanwhile: it unwinds on the feedback first
    rig.fresh_status("/ik_node", lambda s: s.level == b"\x00", timeout=60.0)
    result = operator.result(operator.send(_home(platform)))
    assert result.code == MoveTo.Result.SUCCEEDED, result.reason
    values = status_values(rig.fresh_status("/ik_node", lambda s: "fault" not in s.message))
    assert int(values[status_keys.FOLLOWING_ERROR_FAULTS]) == 1


@pytest.mark.slow
def test_on_the_realistic_plant_a_goal_succeeds_within_three_times_the_sensor_noise(
        colcon_install, fk_model_file, tmp_path, platform) -> None:
    realistic = default_config_path(colcon_install).with_name("realistic_plant.yaml")
    noise = float(yaml.safe_load(realistic.read_text())["/**/load_simulator"]["ros__parameters"]["noise_std"])
    with ros_context() as (context, domain), NodeProcesses(colcon_install, domain, tmp_path / "logs") as nodes:
        # the realistic plant's 1 kHz stream falls behind on a loaded machine (1.6 mm behind a 2 mm move was
        # seen): the following error is not what this test judges
        nodes.start_control_loop("processes", ["-p", f"model_path:={fk_model_file}", "--params-file", str(realistic)],
                                 {"ik_node": ["-p", "following_error.limit:=0.01"]})
        rig = Harness(context)
        try:
            ops = Operator(rig, nodes)
            assert rig.spin_until(lambda: ops.client.server_is_ready() and "/fk_node" in rig.diagnostics
                                  and not nodes.exited(), START), (nodes.exited(), nodes.log_tails())
            window = 3.0 * noise
            result = ops.result(ops.send(_home(platform) + [0.002, 0.0, 0.0, 0.0, 0.0, 0.0],
                                         position_tolerance=window), timeout=60.0)
            print(f"realistic plant: {result.code=} {result.reason!r}, final error {result.position_error * 1e9:.3f} nm "
                  f"(window {window * 1e9:.2f} nm), settle {result.settle_time:.3f} s")
            assert result.code == MoveTo.Result.SUCCEEDED, result.reason
            assert 0.0 <= result.position_error <= window
        finally:
            rig.close()
    assert set(nodes.exit_codes.values()) == {0}, (nodes.exit_codes, nodes.log_tails())
