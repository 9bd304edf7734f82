"""fk_node over DDS: poses from leg lengths (IK round trip), bad feedback, model file handling."""

from __future__ import annotations

import contextlib
import time

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.qos import qos_profile_sensor_data
from ros_harness import harness, overrides, ros_context, stamp, status_values
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import JointState

from fsp_ros.core.kinematics import leg_lengths
from fsp_ros.learning.model_cache import cache_directory
from fsp_ros.nodes import status_keys
from fsp_ros.nodes.fk_node import FkNode
from fsp_ros.nodes.messages import LEG_NAMES, stamp_seconds
from fsp_ros.nodes.node import MAX_BATCH

POSES = np.array([
    [0.012, -0.008, 0.281, 0.03, -0.05, 0.07],
    [-0.018, 0.015, 0.255, -0.07, 0.04, -0.02],
    [0.0, 0.0, 0.270, 0.0, 0.0, 0.0],
])


def _lengths(platform, pose: np.ndarray) -> np.ndarray:
    return leg_lengths(platform, pose[:3], Rotation.from_euler("xyz", pose[3:]).as_matrix())


def _feedback(lengths, seconds: float, order=range(6), names=None) -> JointState:
    message = JointState()
    message.header.stamp = stamp(seconds)
    message.name = list(names) if names is not None else [LEG_NAMES[i] for i in order]
    message.position = [float(lengths[i]) for i in order] if names is None else [float(v) for v in lengths]
    return message


class FkRig:
    def __init__(self, rig, **parameters) -> None:
        self.rig = rig
        self.node = rig.add(FkNode(context=rig.context, parameter_overrides=overrides(diagnostics_period=0.1, **parameters)))
        assert rig.spin_until(lambda: self.node.started or self.node.fatal_error is not None), "network not ready"
        assert self.node.fatal_error is None, self.node.fatal_error
        self.feedback = rig.publisher(JointState, "leg_length_feedback", qos_profile_sensor_data)
        self.poses = rig.collect(PoseStamped, "estimated_pose")
        rig.wait_connected(self.feedback, "estimated_pose")

    def estimate(self, message: JointState) -> PoseStamped:
        """Publish (best effort: again until answered) and return the pose with the same stamp."""
        wanted = stamp_seconds(message.header.stamp)
        def answered() -> bool:
            return any(stamp_seconds(p.header.stamp) == wanted for p in self.poses)
        for _ in range(50):
            self.feedback.publish(message)
            if self.rig.spin_until(answered, timeout=0.5):
                return next(p for p in self.poses if stamp_seconds(p.header.stamp) == wanted)
        raise AssertionError("no estimated_pose")


def _check_pose(message: PoseStamped, pose: np.ndarray, tolerance: float) -> None:
    position = message.pose.position
    np.testing.assert_allclose([position.x, position.y, position.z], pose[:3], atol=tolerance, rtol=0)
    o = message.pose.orientation
    angle = (Rotation.from_quat([o.x, o.y, o.z, o.w]).inv() * Rotation.from_euler("xyz", pose[3:])).magnitude()
    assert angle < tolerance / 0.1  # rad, platform radius ~0.1 m
    assert message.header.frame_id == "fsp_base"


@pytest.mark.parametrize("method", ["hybrid", "newton"])
def test_leg_lengths_in_any_order_give_the_pose(platform, fk_model_file, method: str) -> None:
    with harness() as rig:
        fk = FkRig(rig, method=method, model_path=str(fk_model_file))
        for index, pose in enumerate(POSES):
            message = _feedback(_lengths(platform, pose), 10.0 + index, order=[5, 2, 0, 4, 1, 3])
            _check_pose(fk.estimate(message), pose, 1e-12)
        assert fk.node.rejections == {}


def test_network_alone_is_accurate_to_its_tolerance(platform, fk_model_file) -> None:
    with harness() as rig:
        fk = FkRig(rig, method="lm", model_path=str(fk_model_file), network_tolerance=5e-3)
        _check_pose(fk.estimate(_feedback(_lengths(platform, POSES[0]), 1.0)), POSES[0], 5e-3)


def _bad_feedback(platform, case: str) -> JointState:
    lengths = _lengths(platform, POSES[0])
    if case == "missing_name":
        return _feedback(lengths[:5], 50.0, names=LEG_NAMES[:5])
    if case == "extra_name":
        return _feedback([*lengths, 0.28], 50.0, names=[*LEG_NAMES, "leg_7"])
    if case == "wrong_size":
        message = _feedback(lengths, 50.0)
        message.position = list(message.position)[:4]
        return message
    if case == "nan":
        message = _feedback(lengths, 50.0)
        message.position[3] = float("nan")
        return message
    if case == "outside_stroke":
        return _feedback(np.full(6, platform.max_length + 0.05), 50.0)
    raise ValueError(case)


@pytest.mark.parametrize(
    ("case", "category"),
    [
        ("missing_name", "names"),
        ("extra_name", "names"),
        ("wrong_size", "size"),
        ("nan", "non_finite"),
        ("outside_stroke", "outside_stroke"),
    ],
)
def test_bad_feedback_publishes_nothing_and_is_counted(platform, case: str, category: str) -> None:
    with harness() as rig:
        fk = FkRig(rig, method="newton")
        bad = _bad_feedback(platform, case)
        for _ in range(50):
            fk.feedback.publish(bad)
            if rig.spin_until(lambda: fk.node.rejections[category] > 0, timeout=0.2):
                break
        assert fk.node.rejections[category] > 0
        fk.estimate(_feedback(_lengths(platform, POSES[1]), 60.0))
        assert all(stamp_seconds(p.header.stamp) == 60.0 for p in fk.poses)
        assert set(fk.node.rejections) == {category}
        status = rig.fresh_status("/fk_node", lambda s: status_keys.rejected(category) in status_values(s))
        assert "leg_length_feedback" in status_values(status)[status_keys.LAST_REJECTION]


def test_empty_model_path_trains_once_and_caches(platform, tmp_path, monkeypatch, capfd) -> None:
    monkeypatch.setenv("ROS_HOME", str(tmp_path))
    settings = dict(method="hybrid", training__samples=200, training__hidden=8, training__epochs=15)
    with harness() as rig:
        first = FkRig(rig, **settings)
        assert "trained at start-up" in first.node.model_origin
        cached = list(cache_directory().glob("fk_lm_*.npz"))
        assert len(cached) == 1 and str(tmp_path) in str(cached[0])
        _check_pose(first.estimate(_feedback(_lengths(platform, POSES[0]), 1.0)), POSES[0], 1e-12)
    assert "training epoch 0" in capfd.readouterr().err
    with harness() as rig:
        second = FkRig(rig, **settings)
        assert second.node.model_origin == f"loaded from cache {cached[0]}"
    with harness() as rig:
        other = FkRig(rig, **{**settings, "training__seed": 3})
        assert "trained at start-up" in other.node.model_origin
    assert len(list(cache_directory().glob("fk_lm_*.npz"))) == 2


def test_corrupt_cache_is_retrained(platform, tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("ROS_HOME", str(tmp_path))
    settings = dict(training__samples=100, training__hidden=4, training__epochs=5)
    with harness() as rig:
        FkRig(rig, **settings)
    [cached] = cache_directory().glob("fk_lm_*.npz")
    cached.write_bytes(b"not a model")
    with harness() as rig:
        again = FkRig(rig, **settings)
        assert "trained at start-up" in again.node.model_origin
    assert cached.stat().st_size > 100


def test_unusable_model_path_stops_the_node(tmp_path) -> None:
    missing = tmp_path / "absent.npz"
    with ros_context() as (context, _):
        node = FkNode(context=context, parameter_overrides=overrides(model_path=str(missing)))
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)  # the model is loaded from the node's first spin on
        deadline = time.monotonic() + 60.0
        with contextlib.suppress(ExternalShutdownException):  # the node shuts the context down
            while context.ok() and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.01)
        node.preparation.join(timeout=10.0)
        assert node.fatal_error is not None and "does not exist" in node.fatal_error
        assert not context.ok()  # the node shut its context down: its process exits with code 2
        node.destroy_node()


def test_hybrid_answers_while_the_network_is_prepared(platform, tmp_path, monkeypatch) -> None:
    """Start-up training runs in the background; meanwhile Newton from the last estimate answers."""
    monkeypatch.setenv("ROS_HOME", str(tmp_path))
    with harness() as rig:
        node = rig.add(FkNode(context=rig.context, parameter_overrides=overrides(
            diagnostics_period=0.1, training__samples=2000, training__hidden=30, training__epochs=300)))
        feedback = rig.publisher(JointState, "leg_length_feedback", qos_profile_sensor_data)
        poses = rig.collect(PoseStamped, "estimated_pose")
        rig.wait_connected(feedback, "estimated_pose")
        message = _feedback(_lengths(platform, POSES[0]), 5.0)
        for _ in range(100):
            feedback.publish(message)
            if rig.spin_until(lambda: bool(poses), timeout=0.2):
                break
        assert not node.started, "training finished before the first answer: nothing was tested"
        _check_pose(poses[0], POSES[0], 1e-12)
        status = rig.fresh_status("/fk_node")
        assert "being prepared" in status.message


def _count_taken(node) -> list[int]:
    """Record how many queued messages each of ``node``'s batch takes returns."""
    taken: list[int] = []
    original = node.take_waiting

    def counting(subscription, limit=MAX_BATCH - 1):
        messages = original(subscription, limit)
        taken.append(len(messages))
        return messages

    node.take_waiting = counting
    return taken


@pytest.mark.parametrize("method", ["hybrid", "newton"])
def test_queued_feedback_is_solved_together_and_each_correctly(platform, fk_model_file, method: str) -> None:
    with harness() as rig:
        fk = FkRig(rig, method=method, model_path=str(fk_model_file), publish_rate=0.0)
        taken = _count_taken(fk.node)
        bad = _bad_feedback(platform, "nan")
        bad.header.stamp = stamp(21.0)
        queue = [_feedback(_lengths(platform, POSES[0]), 20.0), bad,
                 _feedback(_lengths(platform, POSES[1]), 22.0), _feedback(_lengths(platform, POSES[2]), 23.0)]
        for message in queue:  # published without spinning: they queue at fk_node (depth 5)
            fk.feedback.publish(message)
        time.sleep(0.3)
        assert rig.spin_until(lambda: len(fk.poses) == 3)
        assert max(taken) >= 1, "the queued feedback was not taken as a batch"
        assert [stamp_seconds(p.header.stamp) for p in fk.poses] == [20.0, 22.0, 23.0]
        for message, pose in zip(fk.poses, POSES, strict=False):
            _check_pose(message, pose, 1e-9)
        assert fk.node.rejections == {"non_finite": 1}


def test_at_a_publish_rate_each_solve_takes_the_newest_feedback_never_a_backlog(platform, fk_model_file) -> None:
    with harness() as rig:
        fk = FkRig(rig, method="newton", model_path=str(fk_model_file), publish_rate=20.0)
        assert all(s.topic_name != "/leg_length_feedback" for s in fk.node.subscriptions)  # no callback of its own
        for index in range(100):  # a burst, published without spinning
            pose = POSES[index % len(POSES)]
            fk.feedback.publish(_feedback(_lengths(platform, pose), 100.0 + index))
        time.sleep(0.3)
        assert rig.spin_until(lambda: len(fk.poses) >= 1)
        rig.spin_until(lambda: False, timeout=0.5)  # ten periods more: nothing else waits
        assert [stamp_seconds(p.header.stamp) for p in fk.poses] == [199.0]
        _check_pose(fk.poses[0], POSES[99 % len(POSES)], 1e-9)
        assert fk.node.solves == 1

        # a stream: at most one solve per period, each of a feedback newer than the last solved
        fk.poses.clear()
        began = time.monotonic()
        for index in range(300):
            fk.feedback.publish(_feedback(_lengths(platform, POSES[index % len(POSES)]), 300.0 + index))
            rig.spin_until(lambda: False, timeout=0.002)
        elapsed = time.monotonic() - began
        rig.spin_until(lambda: False, timeout=0.2)
        stamps = [stamp_seconds(p.header.stamp) for p in fk.poses]
        assert 1 <= len(stamps) <= elapsed * 20.0 + 2, (len(stamps), elapsed)
        assert stamps == sorted(set(stamps))
        for message in fk.poses:
            _check_pose(message, POSES[int(stamp_seconds(message.header.stamp) - 300.0) % len(POSES)], 1e-9)
        assert fk.node.rejections == {}


def test_the_estimate_is_the_pose_of_the_pivot_frame(platform, fk_model_file) -> None:
    pivot = np.array([0.01, -0.02, 0.05])
    with harness() as rig:
        fk = FkRig(rig, method="newton", model_path=str(fk_model_file), motion__pivot=pivot.tolist())
        pose = POSES[0]
        rotation = Rotation.from_euler("xyz", pose[3:]).as_matrix()
        message = fk.estimate(_feedback(_lengths(platform, pose), 30.0))
        # the pivot point in fsp_base: the platform origin plus the rotated arm, computed with scipy
        _check_pose(message, np.r_[pose[:3] + rotation @ pivot, pose[3:]], 1e-12)
