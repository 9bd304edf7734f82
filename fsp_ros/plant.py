"""The platform the load simulator stands for: where commanded leg lengths really take it.

A leg commanded to ``L`` (m) is shortened by the compression of its PZT stack under the axial force
it carries, so the platform settles at the pose ``x`` whose geometric lengths satisfy
``ℓ(x) = L - δ(x, w)``, with ``δ = f / k`` the compression under the true external wrench ``w``
(gravity of the rated load plus the disturbance) at that pose. ``δ`` depends on ``x`` only
weakly (through the leg directions), so the fixed-point iteration ``x ← FK(L - δ(x))`` contracts
by a factor of about ``δ / ℓ`` (~1e-7) per step and converges in two or three forward solves.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from fsp_ros.forward import DEFAULT_TOLERANCE, IntArray, solve_forward
from fsp_ros.kinematics import BoolArray, solve_inverse
from fsp_ros.platform import Platform
from fsp_ros.rotations import FloatArray, rpy_to_matrix

#: Fixed-point steps before giving up (each one a Newton forward solve).
MAX_PLANT_ITERATIONS = 8


@dataclass(frozen=True)
class PlantState:
    """Where ``N`` commands took the platform (SI units)."""

    poses: FloatArray  # (N, 6) reached [x, y, z, roll, pitch, yaw], m / rad
    lengths: FloatArray  # (N, 6) reached geometric leg lengths ℓ(x), m
    compression: FloatArray  # (N, 6) PZT compression δ at the reached pose, m
    forces: FloatArray  # (N, 6) axial leg forces there, compression positive, N
    residual: FloatArray  # (N,) max_i |ℓ_i(x) + δ_i(x) - L_i|, m
    converged: BoolArray  # (N,) residual within tolerance and the forward solve converged
    status: IntArray  # (N,) FkStatus of the last forward solve
    reasons: tuple[str, ...]  # (N,) why a pose did not converge ("" where it did)


def reach(
    platform: Platform,
    commanded_lengths: ArrayLike,
    disturbance: ArrayLike | None = None,
    initial: ArrayLike | None = None,
    compression: ArrayLike | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
) -> PlantState:
    """Reached poses for commanded lengths ``(N, 6)`` or ``(6,)`` (m) under a disturbance wrench.

    ``disturbance`` ``(6,)`` or ``(N, 6)`` (N, N·m, fsp_base axes, about the platform origin) adds
    to gravity. ``initial`` (pose, ``(6,)`` or ``(N, 6)``, default home) and ``compression``
    (``(6,)`` or ``(N, 6)`` m, default 0) are starting guesses, e.g. the last reached state: with
    both close, one forward solve suffices.
    """
    commanded = np.atleast_2d(np.asarray(commanded_lengths, dtype=np.float64))
    target = commanded if compression is None else commanded - np.asarray(compression, dtype=np.float64)
    guess = initial
    for _ in range(MAX_PLANT_ITERATIONS):
        forward = solve_forward(platform, target, method="newton", initial=guess, tolerance=tolerance)
        statics = solve_inverse(
            platform, forward.positions, rpy_to_matrix(forward.poses[:, 3:]), disturbance=disturbance
        )
        residual = np.max(np.abs(statics.lengths + statics.compression - commanded), axis=1)
        finite = np.all(np.isfinite(statics.compression), axis=1)
        if np.all(~forward.converged | ~finite | (residual <= tolerance)):
            break
        target = np.where(finite[:, None], commanded - statics.compression, commanded)
        guess = forward.poses
    converged = forward.converged & finite & (residual <= tolerance)
    reasons = tuple(
        "" if converged[i] else _reason(forward.reason(i), bool(finite[i]), float(residual[i]))
        for i in range(commanded.shape[0])
    )
    return PlantState(
        poses=forward.poses,
        lengths=statics.lengths,
        compression=statics.compression,
        forces=statics.forces,
        residual=residual,
        converged=converged,
        status=forward.status,
        reasons=reasons,
    )


def _reason(forward_reason: str, finite: bool, residual: float) -> str:
    if not finite:
        return "singular pose: the legs cannot carry the load there"
    if forward_reason.startswith("converged"):
        return f"load equilibrium not reached: residual {residual:.2e} m"
    return forward_reason


def feedback_lengths(
    state: PlantState, noise_std: float = 0.0, rng: np.random.Generator | None = None
) -> FloatArray:
    """What the leg length sensors read ``(N, 6)`` (m): reached lengths plus Gaussian noise."""
    if noise_std == 0.0:
        return state.lengths.copy()
    generator = rng if rng is not None else np.random.default_rng()
    return state.lengths + generator.normal(0.0, noise_std, size=state.lengths.shape)

