"""Inverse kinematics + compensation: fsp_ros against a plain numpy baseline, batched and single."""

from __future__ import annotations

import numpy as np

from fsp_ros.core.kinematics import solve_inverse
from fsp_ros.core.platform import Platform, load_platform
from fsp_ros.core.rotations import FloatArray, rpy_to_matrix
from fsp_ros.tools.benchmarks import median_seconds

TITLE = "Inverse kinematics + piezo compensation (one core)"


def baseline_forces(platform: Platform, positions: FloatArray, rotations: FloatArray) -> FloatArray:
    """The obvious implementation: a loop over legs, np.cross, and an explicit inverse of Jᵀ."""
    count = positions.shape[0]
    jacobian = np.zeros((count, 6, 6))
    for i in range(6):
        top = np.einsum("nij,j->ni", rotations, platform.platform_hinges[i])
        vector = positions + top - platform.base_hinges[i]
        unit = vector / np.linalg.norm(vector, axis=1, keepdims=True)
        jacobian[:, i, :3] = unit
        jacobian[:, i, 3:] = np.cross(top, unit)
    weight = np.array([0.0, 0.0, -platform.mass * platform.gravity])
    arms = np.einsum("nij,j->ni", rotations, platform.com)
    wrench = np.concatenate([np.tile(weight, (count, 1)), np.cross(arms, weight)], axis=1)
    return np.einsum("nij,nj->ni", np.linalg.inv(np.transpose(jacobian, (0, 2, 1))), -wrench)


def run(quick: bool) -> list[dict[str, object]]:
    platform = load_platform()
    count = 10_000 if quick else 100_000
    repeats = 3 if quick else 7
    rng = np.random.default_rng(0)
    positions = platform.home_position + rng.uniform(-0.02, 0.02, size=(count, 3))
    rotations = rpy_to_matrix(rng.uniform(-0.087, 0.087, size=(count, 3)))

    ours = solve_inverse(platform, positions, rotations).forces
    peer = baseline_forces(platform, positions, rotations)
    agreement = float(np.abs(ours - peer).max())

    batch_ours = median_seconds(lambda: solve_inverse(platform, positions, rotations), repeats)
    batch_peer = median_seconds(lambda: baseline_forces(platform, positions, rotations), repeats)
    single_calls = 200 if quick else 2000
    single_ours = median_seconds(
        lambda: solve_inverse(platform, positions[0], rotations[0]), repeats, single_calls
    )
    single_peer = median_seconds(
        lambda: baseline_forces(platform, positions[:1], rotations[:1]), repeats, single_calls
    )
    return [
        {
            "method": "fsp_ros.solve_inverse",
            "poses": count,
            "batched poses/s": count / batch_ours,
            "single pose median (us)": single_ours * 1e6,
            "speed-up vs baseline (batched)": batch_peer / batch_ours,
            "max |Δf| vs baseline (N)": agreement,
        },
        {
            "method": "numpy baseline (loop over legs, inv)",
            "poses": count,
            "batched poses/s": count / batch_peer,
            "single pose median (us)": single_peer * 1e6,
            "speed-up vs baseline (batched)": 1.0,
            "max |Δf| vs baseline (N)": 0.0,
        },
    ]
