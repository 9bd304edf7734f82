"""Workspaces, pose sampling and data-set splits (checked against scipy and the YAML numbers)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fsp_ros.core.errors import ConfigError
from fsp_ros.core.platform import default_config_path, load_parameters_file
from fsp_ros.learning.dataset import (
    Workspace,
    make_dataset,
    make_test_sets,
    pose_lengths,
    sample_poses,
    split_counts,
    workspaces_from_parameters,
)


def test_workspaces_match_the_issue_boxes(workspaces):
    expected = {"nominal": (0.020, 5.0), "near_boundary": (0.030, 8.0), "out_of_range": (0.040, 12.0)}
    assert set(workspaces) == set(expected)
    for name, (position, degrees) in expected.items():
        assert workspaces[name].position == pytest.approx(position, abs=1e-12)
        assert workspaces[name].angle == pytest.approx(math.radians(degrees), abs=1e-9)


def test_missing_or_bad_workspace_parameters_are_config_errors():
    flat = load_parameters_file(default_config_path())
    incomplete = {k: v for k, v in flat.items() if k != "workspace.near_boundary.angle"}
    with pytest.raises(ConfigError, match="workspace.near_boundary.angle"):
        workspaces_from_parameters(incomplete)
    with pytest.raises(ConfigError, match="out_of_range"):
        workspaces_from_parameters({**flat, "workspace.out_of_range.position": -0.01})
    for bad, reason in ((float("nan"), "finite and > 0"), (0.0, "finite and > 0"), ("wide", "a number"), (True, "a number")):
        with pytest.raises(ConfigError, match=f"^workspace position (half-width )?must be {reason}, got {bad!r}$"):
            Workspace(bad, 0.1)
    with pytest.raises(ConfigError, match="^workspace angle half-width must be below pi/2 rad, got 2.0$"):
        Workspace(0.01, 2.0)


def test_samples_fill_the_box_uniformly(platform, workspaces):
    box = workspaces["nominal"]
    poses = sample_poses(platform, box, 20000, np.random.default_rng(3))
    centre = np.array([0.0, 0.0, platform.home_height, 0.0, 0.0, 0.0])
    scaled = (poses - centre) / box.half_widths
    assert poses.shape == (20000, 6)
    assert np.all(np.abs(scaled) <= 1.0)
    assert np.all(box.contains(platform, poses))
    # Uniform on [-1, 1]: mean 0, variance 1/3, and the corners are reached.
    assert np.all(np.abs(scaled.mean(axis=0)) < 0.03)
    assert np.allclose(scaled.var(axis=0), 1.0 / 3.0, atol=0.02)
    assert np.all(scaled.max(axis=0) > 0.99) and np.all(scaled.min(axis=0) < -0.99)


def test_sampling_is_deterministic_in_the_seed(platform, workspaces):
    box = workspaces["nominal"]
    first = sample_poses(platform, box, 50, np.random.default_rng(7))
    again = sample_poses(platform, box, 50, np.random.default_rng(7))
    other = sample_poses(platform, box, 50, np.random.default_rng(8))
    assert np.array_equal(first, again)
    assert not np.allclose(first, other)


def test_pose_lengths_match_scipy_rotations(platform, workspaces):
    poses = sample_poses(platform, workspaces["out_of_range"], 25, np.random.default_rng(1))
    lengths = pose_lengths(platform, poses)
    for pose, row in zip(poses, lengths, strict=False):
        rotation = Rotation.from_euler("xyz", pose[3:]).as_matrix()  # extrinsic X-Y-Z
        legs = pose[:3] + platform.platform_hinges @ rotation.T - platform.base_hinges
        assert np.allclose(row, np.linalg.norm(legs, axis=1), rtol=0, atol=1e-15)


def test_dataset_split_is_7_1_2_disjoint_and_shuffled(platform, workspaces):
    data = make_dataset(platform, workspaces["nominal"], 2000, seed=0)
    assert (len(data.train), len(data.validation), len(data.test)) == (1400, 200, 400)
    everything = np.concatenate([data.train.poses, data.validation.poses, data.test.poses])
    assert np.unique(everything, axis=0).shape[0] == 2000
    for part in (data.train, data.validation, data.test):
        assert np.allclose(part.lengths, pose_lengths(platform, part.poses), rtol=0, atol=1e-15)
    again = make_dataset(platform, workspaces["nominal"], 2000, seed=0)
    assert np.array_equal(again.train.poses, data.train.poses)
    assert split_counts(500) == (350, 50, 100)
    with pytest.raises(ConfigError, match="needs at least 10 samples for a 7:1:2 split, got 5"):
        split_counts(5)


def test_test_sets_have_200_poses_in_their_own_boxes(platform, workspaces):
    sets = make_test_sets(platform, workspaces)
    assert set(sets) == {"nominal", "near_boundary", "out_of_range"}
    for name, pose_set in sets.items():
        assert len(pose_set) == 200
        assert np.all(workspaces[name].contains(platform, pose_set.poses))
    # The wider sets really leave the nominal box.
    nominal = workspaces["nominal"]
    assert not np.all(nominal.contains(platform, sets["near_boundary"].poses))
    assert np.mean(nominal.contains(platform, sets["out_of_range"].poses)) < 0.2
    # Different sets are independent draws.
    assert not np.allclose(sets["nominal"].poses, make_test_sets(platform, workspaces, seed=1)["nominal"].poses)
