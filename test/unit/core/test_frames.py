"""Work and tool frames against scipy.spatial.transform.Rotation compositions; identity frames change
nothing; invalid frames and twist frames are refused with their names."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fsp_ros.core.errors import ConfigError
from fsp_ros.core.frames import Frames, SoftLimits

#: A work frame 10 mm / -20 mm / 260 mm from fsp_base's origin, tilted and turned; a tool 40 mm above the
#: platform, offset and tilted.
WORK = (0.010, -0.020, 0.260, 0.03, -0.02, 0.5)
TOOL = (0.005, -0.003, 0.040, 0.01, 0.02, -0.3)


def _pose(values):
    """scipy's (origin, rotation) of [x, y, z, roll, pitch, yaw] (fixed-axis X-Y-Z, lower case)."""
    return np.asarray(values[:3]), Rotation.from_euler("xyz", values[3:])


def test_the_pivot_pose_of_a_work_target_is_scipys_composition() -> None:
    frames = Frames(work=WORK, tool=TOOL)
    work_origin, work_axes = _pose(WORK)
    tool_origin, tool_axes = _pose(TOOL)
    q, turn = np.array([0.001, 0.002, 0.010]), Rotation.from_euler("xyz", [0.01, -0.005, 0.02])
    position, rotation = frames.pivot_pose_of_work_target(q, turn.as_matrix())
    # the tool frame at (q, turn) in the work frame is at (p_W + R_W q, R_W turn) in fsp_base ...
    np.testing.assert_allclose(position, work_origin + work_axes.apply(q), atol=1e-16)
    tool_in_base = work_axes * turn
    # ... and the platform carrying it turns by tool_in_base R_T⁻¹, its origin at the tool origin minus R p_T
    np.testing.assert_allclose(rotation, (tool_in_base * tool_axes.inv()).as_matrix(), atol=1e-15)
    platform_origin = position - rotation @ tool_origin
    np.testing.assert_allclose(platform_origin + Rotation.from_matrix(rotation).apply(tool_origin), position, atol=1e-16)
    np.testing.assert_allclose((Rotation.from_matrix(rotation) * tool_axes).as_matrix(), tool_in_base.as_matrix(),
                               atol=1e-15)
    np.testing.assert_array_equal(frames.pivot, tool_origin)


def test_a_base_target_changes_only_by_the_tools_axes() -> None:
    frames = Frames(work=WORK, tool=TOOL)
    q, turn = np.array([0.003, 0.0, 0.27]), Rotation.from_euler("xyz", [0.0, 0.01, -0.02])
    position, rotation = frames.pivot_pose_of_base_target(q, turn.as_matrix())
    np.testing.assert_array_equal(position, q)
    np.testing.assert_allclose(rotation, (turn * _pose(TOOL)[1].inv()).as_matrix(), atol=1e-15)
    untilted = Frames(work=WORK, tool=(*TOOL[:3], 0.0, 0.0, 0.0))
    np.testing.assert_array_equal(untilted.pivot_pose_of_base_target(q, turn.as_matrix())[1], turn.as_matrix())


def test_tool_pose_in_work_inverts_the_work_target_batched_with_scipys_angles(rng) -> None:
    frames = Frames(work=WORK, tool=TOOL)
    positions = rng.uniform(-0.02, 0.02, (200, 3))
    turns = Rotation.from_euler("xyz", rng.uniform(-0.1, 0.1, (200, 3)))
    pivot_positions, pivot_rotations = frames.pivot_pose_of_work_target(positions, turns.as_matrix())
    assert pivot_positions.shape == (200, 3) and pivot_rotations.shape == (200, 3, 3)
    back = frames.tool_pose_in_work(pivot_positions, pivot_rotations)
    np.testing.assert_allclose(back.positions, positions, atol=1e-16)
    np.testing.assert_allclose(back.rotations, turns.as_matrix(), atol=1e-15)
    np.testing.assert_allclose(back.rpy, turns.as_euler("xyz"), atol=1e-14)
    np.testing.assert_allclose(back.values, np.concatenate([positions, turns.as_euler("xyz")], axis=1), atol=1e-14)
    # and independently: the tool of a platform pose, expressed in the work frame by scipy
    work_origin, work_axes = _pose(WORK)
    tool_origin, tool_axes = _pose(TOOL)
    platform_rotation = Rotation.from_euler("xyz", [0.02, -0.01, 0.03])
    platform_origin = np.array([0.001, -0.002, 0.27])
    tool_position = platform_origin + platform_rotation.apply(tool_origin)
    one = frames.tool_pose_in_work(tool_position, platform_rotation.as_matrix())
    np.testing.assert_allclose(one.positions, work_axes.inv().apply(tool_position - work_origin), atol=1e-16)
    np.testing.assert_allclose(one.rpy, (work_axes.inv() * platform_rotation * tool_axes).as_euler("xyz"), atol=1e-14)


def test_a_1_mm_tool_z_move_goes_along_the_tilted_tool_axis() -> None:
    frames = Frames(work=WORK, tool=TOOL)
    setpoint = np.array([0.002, -0.001, 0.31])
    setpoint_turn = Rotation.from_euler("xyz", [0.04, -0.03, 0.2])
    tool_axes = setpoint_turn * _pose(TOOL)[1]  # the current tool frame's axes in fsp_base
    position, rotation = frames.pivot_pose_of_tool_offset(setpoint, setpoint_turn.as_matrix(), [0.0, 0.0, 0.001],
                                                          np.eye(3))
    np.testing.assert_allclose(position - setpoint, tool_axes.apply([0.0, 0.0, 0.001]), atol=1e-18)
    np.testing.assert_allclose(rotation, setpoint_turn.as_matrix(), atol=1e-15)
    assert np.linalg.norm(position - setpoint) == pytest.approx(0.001, rel=1e-12)
    assert abs(position[2] - setpoint[2]) < 0.001 * (1 - 1e-4)  # tilted: not straight up fsp_base's z
    # in the work frame the tool moved 1 mm along its own z axis
    before = frames.tool_pose_in_work(setpoint, setpoint_turn.as_matrix())
    after = frames.tool_pose_in_work(position, rotation)
    np.testing.assert_allclose(after.positions - before.positions, 0.001 * before.rotations[:, 2], atol=1e-18)
    # a turn about the tool's z keeps the tool origin and turns the tool frame about its own z axis
    turned_position, turned = frames.pivot_pose_of_tool_offset(setpoint, setpoint_turn.as_matrix(), np.zeros(3),
                                                               Rotation.from_euler("z", 0.01).as_matrix())
    np.testing.assert_allclose(turned_position, setpoint, atol=0.0)
    tool_after = Rotation.from_matrix(turned) * _pose(TOOL)[1]
    np.testing.assert_allclose(tool_after.as_matrix(), (tool_axes * Rotation.from_euler("z", 0.01)).as_matrix(),
                               atol=1e-15)


def test_twists_in_the_work_and_tool_frames_turn_into_fsp_base() -> None:
    frames = Frames(work=WORK, tool=TOOL)
    linear, angular = np.array([0.001, -0.002, 0.0005]), np.array([0.01, 0.0, -0.02])
    setpoint_turn = Rotation.from_euler("xyz", [0.04, -0.03, 0.2])
    for frame, axes in (("work", _pose(WORK)[1]), ("tool", setpoint_turn * _pose(TOOL)[1])):
        v, w = frames.twist_in_base(frame, linear, angular, setpoint_turn.as_matrix())
        np.testing.assert_allclose(v, axes.apply(linear), atol=1e-18)
        np.testing.assert_allclose(w, axes.apply(angular), atol=1e-17)
    v, w = frames.twist_in_base("base", linear, angular, setpoint_turn.as_matrix())
    np.testing.assert_array_equal(v, linear)
    np.testing.assert_array_equal(w, angular)
    with pytest.raises(ConfigError, match="frame must be one of"):
        frames.twist_in_base("platform", linear, angular, np.eye(3))  # type: ignore[arg-type]


def test_identity_frames_change_nothing(rng) -> None:
    identity = Frames()
    pivot = np.array([0.0, 0.01, 0.05])
    at_pivot = Frames.at_pivot(pivot)
    positions = rng.uniform(-0.02, 0.02, (50, 3)) + [0.0, 0.0, 0.27]
    rotations = Rotation.random(50, random_state=rng).as_matrix()
    for frames in (identity, at_pivot):
        for convert in (frames.pivot_pose_of_work_target, frames.pivot_pose_of_base_target):
            position, rotation = convert(positions, rotations)
            np.testing.assert_array_equal(position, positions)
            np.testing.assert_array_equal(rotation, rotations)
        back = frames.tool_pose_in_work(positions, rotations)
        np.testing.assert_array_equal(back.positions, positions)
        np.testing.assert_array_equal(back.rotations, rotations)
        moved, turned = frames.pivot_pose_of_tool_offset(positions[0], rotations[0], [0.0, 0.0, 0.0], np.eye(3))
        np.testing.assert_array_equal(moved, positions[0])
        np.testing.assert_array_equal(turned, rotations[0])
        for frame in ("base", "work"):
            v, w = frames.twist_in_base(frame, positions[1], positions[2], rotations[0])
            np.testing.assert_array_equal(v, positions[1])
            np.testing.assert_array_equal(w, positions[2])
    np.testing.assert_array_equal(identity.pivot, np.zeros(3))
    np.testing.assert_array_equal(at_pivot.pivot, pivot)
    assert at_pivot == Frames(tool=(0.0, 0.01, 0.05, 0.0, 0.0, 0.0))


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"work": (0.0, 0.0, 0.0, 0.0, 0.0)}, r"frames\.work must be \[x, y, z, roll, pitch, yaw\]"),
    ({"tool": (0.0, 0.0, math.nan, 0.0, 0.0, 0.0)}, r"frames\.tool .*z is nan"),
    ({"tool": (0.0, 0.0, 0.0, math.inf, 0.0, 0.0)}, r"frames\.tool .*roll is inf"),
    ({"work": "0 0 0 0 0 0"}, r"frames\.work must be"),
    ({"work": (0.0, 0.0, 0.0, 0.0, True, 0.0)}, r"frames\.work .*pitch is True"),
    ({"work": 1.0}, r"frames\.work must be"),
    ({"tool": np.array(3.0)}, r"frames\.tool must be"),
])
def test_invalid_frames_are_refused_naming_the_field(kwargs, message) -> None:
    with pytest.raises(ConfigError, match=message):
        Frames(**kwargs)


def test_frames_at_a_bad_pivot_are_refused_as_motion_pivot() -> None:
    with pytest.raises(ConfigError, match=r"motion\.pivot must be \[x, y, z\]"):
        Frames.at_pivot([0.0, 0.0])
    with pytest.raises(ConfigError, match=r"motion\.pivot must be finite"):
        Frames.at_pivot([0.0, math.inf, 0.0])
    with pytest.raises(ConfigError, match=r"frames\.work must be"):
        Frames.at_pivot([0.0, 0.0, 0.0], work=[0.0] * 3)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"work_min": (0.0,) * 6, "work_max": (0.0, 0.0, -1e-3, 0.0, 0.0, 0.0)}, r"the z range \[0\.0, -0\.001\] m is empty"),
    ({"work_min": (-math.inf,) * 5 + (math.inf,)}, r"the yaw range \[inf, inf\] rad is empty"),
    ({"work_max": (math.inf,) * 5 + (-math.inf,)}, r"the yaw range \[-inf, -inf\] rad is empty"),
    ({"work_max": (math.nan,) * 6}, r"limits\.work_max .*x is nan"),
    ({"work_min": (0.0,) * 7}, r"limits\.work_min must be"),
])
def test_invalid_soft_limits_are_refused_naming_the_field(kwargs, message) -> None:
    with pytest.raises(ConfigError, match=message):
        SoftLimits(**kwargs)


def test_soft_limits_default_to_none() -> None:
    assert not SoftLimits().active
    assert SoftLimits(work_max=(math.inf, math.inf, 0.03, math.inf, math.inf, math.inf)).active
    assert SoftLimits(work_min=[0] * 6, work_max=[0] * 6).work_min == (0.0,) * 6  # a point: allowed, as floats
