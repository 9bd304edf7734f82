"""The closed loop ik_node -> load_simulator -> fk_node recovers the target (simulated time).

The clock stands still while a target goes round the loop, so ik_node's wrench is exactly the
simulator's true disturbance; the test checks that from the forces ik_node reports.
"""

from __future__ import annotations

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.qos import qos_profile_sensor_data
from ros_harness import harness, overrides, sim_time, stamp, target_message
from rosgraph_msgs.msg import Clock
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import JointState

from fsp_ros.core.kinematics import solve_inverse
from fsp_ros.nodes.fk_node import FkNode
from fsp_ros.nodes.ik_node import IkNode
from fsp_ros.nodes.load_simulator import LoadSimulator
from fsp_ros.nodes.messages import stamp_seconds

TARGETS = np.array([
    [0.0, 0.0, 0.270, 0.0, 0.0, 0.0],
    [0.015, -0.010, 0.282, 0.04, -0.06, 0.08],
    [-0.015, 0.012, 0.258, -0.05, 0.04, -0.03],
])
#: Simulated times per profile: before and after the step, and along the sine.
TIMES = {"nominal": [0.5], "step": [0.5, 1.5], "sine": [0.125, 0.3, 0.65]}


class Loop:
    def __init__(self, rig, profile: str, compensate: bool, model_path: str) -> None:
        self.rig = rig
        self.ik = rig.add(IkNode(context=rig.context, parameter_overrides=sim_time() + overrides(compensate=compensate)))
        self.sim = rig.add(
            LoadSimulator(context=rig.context, parameter_overrides=sim_time() + overrides(profile__kind=profile))
        )
        self.fk = rig.add(FkNode(context=rig.context, parameter_overrides=overrides(method="hybrid", model_path=model_path)))
        assert rig.spin_until(lambda: self.fk.started), "fk_node's network did not load"
        self.clock = rig.publisher(Clock, "/clock")
        self.targets = rig.publisher(PoseStamped, "target_pose")
        self.wrenches = rig.collect(WrenchStamped, "load_wrench", qos_profile_sensor_data)
        self.commands = rig.collect(JointState, "leg_lengths")
        self.estimates = rig.collect(PoseStamped, "estimated_pose")
        rig.wait_connected(self.clock, self.targets, "load_wrench", "leg_lengths", "estimated_pose")
        self.next_stamp = 1000.0

    def advance(self, seconds: float) -> np.ndarray:
        """Set the simulated clock; wait until ik_node holds the simulator's wrench for that time."""
        def wrench_at_t() -> np.ndarray | None:
            for w in self.wrenches:
                if abs(stamp_seconds(w.header.stamp) - seconds) < 1e-9:
                    f, m = w.wrench.force, w.wrench.torque
                    return np.array([f.x, f.y, f.z, m.x, m.y, m.z])
            return None
        for _ in range(100):
            self.clock.publish(Clock(clock=stamp(seconds)))
            if self.rig.spin_until(lambda: wrench_at_t() is not None, timeout=0.2):
                break
        wrench = wrench_at_t()
        assert wrench is not None, f"no wrench at t = {seconds}"
        assert self.rig.spin_until(lambda: np.array_equal(self.ik.wrench, wrench))
        return wrench

    def round_trip(self, target: np.ndarray) -> tuple[JointState, PoseStamped]:
        """Send a target; its command and the pose estimate of the platform it reached."""
        for _ in range(20):
            self.next_stamp += 1.0
            wanted = self.next_stamp
            self.targets.publish(target_message(target, wanted))
            def answered() -> bool:
                return any(stamp_seconds(e.header.stamp) == wanted for e in self.estimates) or bool(self.ik.rejections)
            if self.rig.spin_until(answered, timeout=3.0):  # best-effort feedback may be dropped: retry
                assert not self.ik.rejections, self.ik.last_rejection
                command = next(c for c in self.commands if stamp_seconds(c.header.stamp) == wanted)
                estimate = next(e for e in self.estimates if stamp_seconds(e.header.stamp) == wanted)
                return command, estimate
        raise AssertionError("the target did not come round the loop")


def _errors(estimate: PoseStamped, target: np.ndarray) -> tuple[float, float]:
    p, o = estimate.pose.position, estimate.pose.orientation
    position = float(np.linalg.norm(np.array([p.x, p.y, p.z]) - target[:3]))
    angle = (Rotation.from_quat([o.x, o.y, o.z, o.w]).inv() * Rotation.from_euler("xyz", target[3:])).magnitude()
    return position, float(angle)


@pytest.mark.parametrize("profile", ["nominal", "step", "sine"])
def test_compensated_loop_recovers_the_target_within_a_nanometre(platform, fk_model_file, profile: str) -> None:
    with harness() as rig:
        loop = Loop(rig, profile, compensate=True, model_path=str(fk_model_file))
        for t in TIMES[profile]:
            wrench = loop.advance(t)
            for target in TARGETS:
                command, estimate = loop.round_trip(target)
                rotation = Rotation.from_euler("xyz", target[3:]).as_matrix()
                # ik_node commanded for exactly the simulator's disturbance
                np.testing.assert_allclose(command.effort, solve_inverse(platform, target[:3], rotation, wrench).forces,
                                           rtol=1e-12)
                position_error, angle_error = _errors(estimate, target)
                assert position_error < 1e-9, (profile, t, target, position_error)
                assert angle_error < 1e-8
        assert sum(node.rejections.total() for node in (loop.ik, loop.sim, loop.fk)) == 0


def test_without_compensation_the_platform_misses_by_tens_of_nanometres(fk_model_file) -> None:
    with harness() as rig:
        loop = Loop(rig, "step", compensate=False, model_path=str(fk_model_file))
        misses = {}
        for t in (0.5, 1.5):
            loop.advance(t)
            misses[t] = _errors(loop.round_trip(TARGETS[1])[1], TARGETS[1])[0]
        assert 10e-9 < misses[0.5] < 200e-9
        assert misses[1.5] > misses[0.5] * 1.2  # the 200 N step deepens the sag
