"""Manipulability ellipsoids and the pose a loaded platform reaches, with and without compensation.

Poses are ``(N, 6)`` vectors ``[x, y, z, roll, pitch, yaw]`` (m, rad; fixed-axis X-Y-Z angles).

The *translational manipulability ellipsoid* of a pose is the set of platform forces unit-norm leg
forces can produce, ``{J_vᵀ f : ‖f‖ ≤ 1}`` with ``J_v`` the first three columns of the statics
Jacobian. Its semi-axes are the singular values of ``J_v`` (dimensionless), its volume
``4π/3 · sqrt(det(J_vᵀ J_v))``. The six-dimensional ellipsoid has volume proportional to the
manipulability ``|det J|``, so the ratio of two manipulabilities is the ratio of those volumes.

A loaded PZT stack is shorter by its compression ``δ = f / k``. A platform whose legs are commanded
to ``L`` therefore reaches the pose ``x`` where ``ℓ(x) + δ(x) = L``, with ``δ(x)`` the compression
under the load *at* ``x`` (:func:`fsp_ros.core.plant.reach`). :func:`compare_compensation` contrasts
the ideal (rigid) platform with the loaded one commanded with and without compensation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from fsp_ros.core.errors import PoseError
from fsp_ros.core.kinematics import manipulability, solve_inverse, statics_jacobian
from fsp_ros.core.plant import reach
from fsp_ros.core.platform import Platform
from fsp_ros.core.rotations import FloatArray, rpy_to_matrix

#: Leg-length residual (m) the reached poses must meet: far below the ~40 nm sag they resolve.
REACHED_TOLERANCE = 1e-14

#: The three states :func:`compare_compensation` returns, in display order.
COMPENSATION_CASES = ("ideal", "uncompensated", "compensated")


@dataclass(frozen=True)
class Ellipsoid:
    """Translational manipulability ellipsoids of a batch of poses."""

    semi_axes: FloatArray  # (N, 3) singular values of J_v, largest first (dimensionless)
    directions: FloatArray  # (N, 3, 3) unit principal directions as columns, fsp_base axes
    volume: FloatArray  # (N,) 4π/3 · product of the semi-axes


@dataclass(frozen=True)
class LoadedState:
    """Where a batch of target poses ends up in one of the :data:`COMPENSATION_CASES`."""

    poses: FloatArray  # (N, 6) reached pose, m and rad
    pose_error: FloatArray  # (N, 6) reached minus target, m and rad
    residual: FloatArray  # (N,) largest |ℓ + δ - L| at the reached pose, m
    manipulability: FloatArray  # (N,) |det J| at the reached pose, m³
    ellipsoid: Ellipsoid


def translational_ellipsoid(jacobian: ArrayLike) -> Ellipsoid:
    """Ellipsoid ``{J_vᵀ f : ‖f‖ ≤ 1}`` of statics Jacobians ``(N, 6, 6)``."""
    translational = np.asarray(jacobian, dtype=np.float64)[..., :3]
    _, singular_values, right = np.linalg.svd(translational, full_matrices=False)
    return Ellipsoid(
        semi_axes=singular_values,
        directions=np.swapaxes(right, -1, -2),
        volume=4.0 / 3.0 * np.pi * np.prod(singular_values, axis=-1),
    )


def pose_batch(poses: ArrayLike) -> FloatArray:
    """Poses as a float64 ``(N, 6)`` array, checked for shape and finiteness."""
    batch = np.asarray(poses, dtype=np.float64)
    if batch.ndim != 2 or batch.shape[1] != 6:
        raise PoseError(f"poses must be (N, 6) [x, y, z, roll, pitch, yaw], got {batch.shape}")
    if not np.all(np.isfinite(batch)):
        raise PoseError("poses must be finite")
    return batch


def compare_compensation(
    platform: Platform, targets: ArrayLike, disturbance: ArrayLike | None = None
) -> dict[str, LoadedState]:
    """The ideal, loaded-uncompensated and loaded-compensated states of target poses ``(N, 6)``.

    - ``ideal``: a rigid platform (no compression) commanded with the geometric lengths ``ℓ``;
    - ``uncompensated``: the loaded platform commanded with ``ℓ``, so it sags by the compression;
    - ``compensated``: the loaded platform commanded with ``ℓ + δ`` (the inverse kinematics output).

    Each state carries the reached pose, its error to the target, the manipulability and the
    translational ellipsoid at the reached pose.
    """
    goal = pose_batch(targets)
    load = None if disturbance is None else np.asarray(disturbance, dtype=np.float64)
    target = solve_inverse(platform, goal[:, :3], rpy_to_matrix(goal[:, 3:]), load)
    states: dict[str, LoadedState] = {}
    for case in COMPENSATION_CASES:
        if case == "ideal":
            poses, residual = goal.copy(), np.zeros(len(goal))
        else:
            command = target.commanded_lengths if case == "compensated" else target.lengths
            state = reach(platform, command, load, initial=goal, tolerance=REACHED_TOLERANCE)
            if not np.all(state.converged):
                first = int(np.argmin(state.converged))
                raise PoseError(f"pose {first}: the loaded platform finds no equilibrium: "
                                f"{state.reasons[first]}")
            poses, residual = state.poses, state.residual
        jacobian, _, _ = statics_jacobian(platform, poses[:, :3], rpy_to_matrix(poses[:, 3:]))
        states[case] = LoadedState(
            poses=poses,
            pose_error=poses - goal,
            residual=residual,
            manipulability=manipulability(jacobian),
            ellipsoid=translational_ellipsoid(jacobian),
        )
    return states
