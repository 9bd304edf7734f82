"""Pose workspaces, random pose sampling and the data sets for the forward-kinematics networks.

A workspace is a box about the home pose: ``±position`` (m) on x, y and z about
``[0, 0, home_height]`` and ``±angle`` (rad) on roll, pitch and yaw about zero. Poses are
``[x, y, z, roll, pitch, yaw]`` (m, rad, fixed-axis X-Y-Z angles); leg lengths come from inverse
kinematics (geometric lengths, no compensation: that is what the leg sensors measure).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from fsp_ros.core.errors import ConfigError
from fsp_ros.core.kinematics import leg_lengths
from fsp_ros.core.platform import Platform
from fsp_ros.core.rotations import FloatArray, rpy_to_matrix

#: The workspace names of the parameters file (``workspace.<name>.position`` / ``.angle``).
WORKSPACE_NAMES = ("nominal", "near_boundary", "out_of_range")
#: Fractions of a data set used for training, validation and test (the paper's 7:1:2).
SPLIT_FRACTIONS = (0.7, 0.1, 0.2)
#: Poses per test set (one per workspace).
TEST_SET_SIZE = 200


@dataclass(frozen=True)
class Workspace:
    """A pose box about home: ``±position`` m on x, y, z and ``±angle`` rad on roll, pitch, yaw."""

    position: float  # m, half-width
    angle: float  # rad, half-width

    def __post_init__(self) -> None:
        for name in ("position", "angle"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                raise ConfigError(f"workspace {name} must be a number, got {value!r}")
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"workspace {name} half-width must be finite and > 0, got {value!r}")
            object.__setattr__(self, name, float(value))
        if self.angle >= math.pi / 2:
            raise ConfigError(f"workspace angle half-width must be below pi/2 rad, got {self.angle!r}")

    @property
    def half_widths(self) -> FloatArray:
        """``(6,)`` half-widths [position ×3, angle ×3] (m, rad)."""
        return np.array([self.position] * 3 + [self.angle] * 3)

    @staticmethod
    def centre(platform: Platform) -> FloatArray:
        """The home pose ``[0, 0, home_height, 0, 0, 0]`` (m, rad)."""
        return platform.home_pose

    def contains(self, platform: Platform, poses: FloatArray) -> np.ndarray:
        """``(N,)`` True where a pose lies inside the box (edges included)."""
        offset = np.abs(np.asarray(poses, dtype=np.float64) - self.centre(platform))
        return np.asarray(np.all(offset <= self.half_widths, axis=-1), dtype=np.bool_)


@dataclass(frozen=True)
class PoseSet:
    """Poses ``(N, 6)`` (m, rad) and their geometric leg lengths ``(N, 6)`` (m)."""

    poses: FloatArray
    lengths: FloatArray

    def __len__(self) -> int:
        return int(self.poses.shape[0])


@dataclass(frozen=True)
class Dataset:
    """A shuffled sample of one workspace split into training, validation and test sets."""

    workspace: Workspace
    train: PoseSet
    validation: PoseSet
    test: PoseSet


def workspaces_from_parameters(parameters: Mapping[str, Any]) -> dict[str, Workspace]:
    """The three workspaces of flat dotted parameters (``workspace.nominal.position`` ...)."""
    workspaces: dict[str, Workspace] = {}
    for name in WORKSPACE_NAMES:
        keys = (f"workspace.{name}.position", f"workspace.{name}.angle")
        missing = [key for key in keys if key not in parameters]
        if missing:
            raise ConfigError(f"missing parameter(s): {', '.join(missing)}")
        try:
            workspaces[name] = Workspace(parameters[keys[0]], parameters[keys[1]])
        except ConfigError as error:
            raise ConfigError(f"workspace.{name}: {error}") from error
    return workspaces


def pose_lengths(platform: Platform, poses: FloatArray) -> FloatArray:
    """Geometric leg lengths ``(N, 6)`` (m) of poses ``(N, 6)`` [x, y, z, roll, pitch, yaw]."""
    poses = np.asarray(poses, dtype=np.float64)
    return leg_lengths(platform, poses[..., :3], rpy_to_matrix(poses[..., 3:]))


def sample_poses(
    platform: Platform, workspace: Workspace, count: int, rng: np.random.Generator
) -> FloatArray:
    """``count`` poses ``(count, 6)`` drawn uniformly and independently in the workspace box."""
    if count < 0:
        raise ConfigError(f"pose count must be >= 0, got {count}")
    unit = rng.uniform(-1.0, 1.0, size=(count, 6))
    return workspace.centre(platform) + unit * workspace.half_widths


def sample_pose_set(
    platform: Platform, workspace: Workspace, count: int, rng: np.random.Generator
) -> PoseSet:
    """Uniform poses in the workspace with their leg lengths."""
    poses = sample_poses(platform, workspace, count, rng)
    return PoseSet(poses, pose_lengths(platform, poses))


def split_counts(samples: int) -> tuple[int, int, int]:
    """Training, validation and test sizes of ``samples`` in the ratio 7:1:2 (each at least 1)."""
    if samples < 10:
        raise ConfigError(f"a data set needs at least 10 samples for a 7:1:2 split, got {samples}")
    validation = max(1, round(samples * SPLIT_FRACTIONS[1]))
    test = max(1, round(samples * SPLIT_FRACTIONS[2]))
    return samples - validation - test, validation, test


def make_dataset(platform: Platform, workspace: Workspace, samples: int, seed: int) -> Dataset:
    """``samples`` uniform poses of the workspace, shuffled, split 7:1:2; deterministic in ``seed``."""
    rng = np.random.default_rng(seed)
    full = sample_pose_set(platform, workspace, samples, rng)
    order = rng.permutation(samples)
    train_count, validation_count, _ = split_counts(samples)
    parts = np.split(order, [train_count, train_count + validation_count])
    train, validation, test = (PoseSet(full.poses[idx], full.lengths[idx]) for idx in parts)
    return Dataset(workspace, train, validation, test)


def make_test_sets(
    platform: Platform,
    workspaces: Mapping[str, Workspace],
    count: int = TEST_SET_SIZE,
    seed: int = 2026,
) -> dict[str, PoseSet]:
    """One set of ``count`` uniform poses per workspace (nominal, near_boundary, out_of_range)."""
    sets: dict[str, PoseSet] = {}
    for offset, name in enumerate(WORKSPACE_NAMES):
        rng = np.random.default_rng([seed, offset])
        sets[name] = sample_pose_set(platform, workspaces[name], count, rng)
    return sets
