"""CheckPose's check (``Controller.check_poses``) against the move itself (``plan_move``): one shared
set of cases, each judged both ways from the same state, gives the same answer, and the check moves
and counts nothing. Headroom is recomputed here from the stroke and voltage limits."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fsp_ros.core.command import CommandPolicy
from fsp_ros.core.controller import Controller
from fsp_ros.core.controller_settings import ControllerSettings
from fsp_ros.core.kinematics import condition_number, solve_inverse
from fsp_ros.core.motion import MotionLimits, PathRefusal

TWIST = Rotation.from_euler("z", 1.4).as_matrix()  # a large twist about z: the statics near a singularity


def _case(platform, name: str) -> tuple[Controller, np.ndarray, np.ndarray]:
    """A controller holding home and a target for case ``name``."""
    home = platform.home_position
    settings = ControllerSettings(correction_mode="off")
    target, rotation = home + [0.003, 0.0, 0.0], np.eye(3)
    if name == "stroke":
        target = home + [0.0, 0.0, 0.2]
    elif name == "singular":
        kappa = float(condition_number(solve_inverse(platform, home, TWIST).jacobian))
        settings = ControllerSettings(correction_mode="off", policy=CommandPolicy(max_condition=0.5 * kappa))
        target, rotation = home, TWIST
    elif name == "duration":
        settings = ControllerSettings(correction_mode="off", limits=MotionLimits(max_duration=0.1))
    controller = Controller(platform, settings)
    if name == "saturation":
        controller.set_disturbance([0.0, 0.0, -2000.0, 0.0, 0.0, 0.0], 0.0)  # 2 kN down: the stacks saturate
    controller.tick(0.0)
    return controller, target, rotation


@pytest.mark.parametrize("name", ["reachable", "stroke", "singular", "saturation", "duration"])
def test_check_poses_answers_as_the_move_does_and_moves_nothing(platform, name: str) -> None:
    controller, target, rotation = _case(platform, name)
    check = controller.check_poses([(target, rotation)], 0.001)
    assert controller.pending is None and controller.refused == 0 and controller.moves == 0
    planned = controller.plan_move(target, rotation, 0.001)
    if name == "reachable":
        assert check.refusal is None and not isinstance(planned, PathRefusal)
        assert check.duration == pytest.approx(planned.trajectory.duration, rel=1e-9)
        expected = solve_inverse(platform, target, rotation)
        end = check.end
        np.testing.assert_allclose(end.lengths, np.reshape(expected.commanded_lengths, 6), atol=1e-15)
        stroke_room = np.minimum(end.lengths - platform.min_length, platform.max_length - end.lengths)
        assert np.all(stroke_room > 0.0)
        return
    assert isinstance(planned, PathRefusal) and check.refusal is not None
    assert (check.refusal.category, check.refusal.leg, check.refusal.reason) == (
        planned.category, planned.leg, planned.reason)
    assert check.refusal.category == name and check.failing_pose == 0


def test_a_sequence_fails_at_its_first_failing_pose_from_the_previous_one(platform) -> None:
    controller, _, _ = _case(platform, "reachable")
    home = platform.home_position
    poses = [(home + [0.002, 0.0, 0.0], np.eye(3)), (home + [0.002, 0.002, 0.0], np.eye(3)),
             (home + [0.0, 0.0, 0.2], np.eye(3))]
    check = controller.check_poses(poses, 0.001)
    assert check.refusal is not None and check.failing_pose == 2 and check.refusal.category == "stroke"
    # the duration is that of the two moves before it, each from the previous at rest
    first = controller.check_poses(poses[:1], 0.001).duration
    second = controller.check_poses(poses[1:2], 0.001, start=poses[0]).duration
    assert check.duration == pytest.approx(first + second, rel=1e-9)
