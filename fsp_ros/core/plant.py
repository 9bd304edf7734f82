"""The platform the load simulator stands for: where commanded leg lengths really take it.

A leg commanded to ``L`` (m) is shortened by the compression of its PZT stack under the axial force
it carries, so the platform settles at the pose ``x`` whose geometric lengths satisfy
``ℓ(x) = L - δ(x, w)``, with ``δ = f / k`` the compression under the true external wrench ``w``
(gravity of the rated load plus the disturbance) at that pose. The solution is a forward-kinematics
problem for the lengths ``L - δ``; it is found by iterating ``x ← x - J_ℓ(x)⁻¹ (ℓ(x) + δ(x) - L)``
from a forward solve of ``L - δ_guess`` (or from the given pose). ``δ`` depends on ``x`` only
weakly (through the leg directions), so this is Newton's method on the lengths with the coupling
contracting by about ``δ / ℓ`` (~1e-7) per step: two or three steps from a warm start.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from fsp_ros.core.forward import DEFAULT_TOLERANCE, residual_and_jacobian, solve_forward
from fsp_ros.core.kinematics import BoolArray, solve_inverse
from fsp_ros.core.platform import Platform
from fsp_ros.core.rotations import FloatArray, rpy_to_matrix

#: Newton steps on the elastic equilibrium before giving up.
MAX_PLANT_ITERATIONS = 8
#: Residual (m) below which another step cannot improve a float64 leg length (~0.3 m) any more.
ROUND_OFF = 2e-16


@dataclass(frozen=True)
class PlantState:
    """Where ``N`` commands took the platform (SI units)."""

    poses: FloatArray  # (N, 6) reached [x, y, z, roll, pitch, yaw], m / rad
    lengths: FloatArray  # (N, 6) reached geometric leg lengths ℓ(x), m
    compression: FloatArray  # (N, 6) PZT compression δ at the reached pose, m
    forces: FloatArray  # (N, 6) axial leg forces there, compression positive, N
    residual: FloatArray  # (N,) max_i |ℓ_i(x) + δ_i(x) - L_i|, m
    converged: BoolArray  # (N,) residual within tolerance, legs inside the stroke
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
    to gravity. ``initial`` (a pose ``(6,)`` or ``(N, 6)`` close to the answer, e.g. the last one
    reached) starts the iteration directly; without it a forward solve of the commanded lengths less
    ``compression`` (``(6,)`` or ``(N, 6)`` m, default 0) starts it.
    """
    commanded = np.atleast_2d(np.asarray(commanded_lengths, dtype=np.float64))
    count = commanded.shape[0]
    reasons = [""] * count
    if initial is None:
        guess = commanded if compression is None else commanded - np.asarray(compression, dtype=np.float64)
        start = solve_forward(platform, guess, method="newton", tolerance=tolerance)
        poses = start.poses.copy()
        for i in np.flatnonzero(~start.converged):
            reasons[i] = start.reason(int(i))
    else:
        poses = np.array(np.broadcast_to(np.asarray(initial, dtype=np.float64), commanded.shape))
    previous = np.full(count, np.inf)
    for _ in range(MAX_PLANT_ITERATIONS + 1):
        lengths, jacobian = residual_and_jacobian(platform, poses)
        statics = solve_inverse(platform, poses[:, :3], rpy_to_matrix(poses[:, 3:]), disturbance=disturbance)
        error = lengths + statics.compression - commanded
        residual = np.max(np.abs(error), axis=1)
        # beyond the tolerance, keep stepping while it still helps: the result is exact to round-off
        active = np.isfinite(residual) & (residual > ROUND_OFF) & ((residual > tolerance) | (residual < previous))
        previous = residual
        if not np.any(active):
            break
        try:
            poses[active] -= np.linalg.solve(jacobian[active], error[active][..., None])[..., 0]
        except np.linalg.LinAlgError:
            break
    inside = np.all((lengths >= platform.min_length) & (lengths <= platform.max_length), axis=1)
    converged = np.isfinite(residual) & (residual <= tolerance) & inside
    for i in np.flatnonzero(~converged):
        if reasons[i]:
            continue
        if not inside[i]:
            leg = int(np.argmax(np.maximum(platform.min_length - lengths[i], lengths[i] - platform.max_length)))
            reasons[i] = (
                f"leg {leg + 1} would reach {lengths[i, leg]:.6f} m, outside the stroke "
                f"[{platform.min_length}, {platform.max_length}] m"
            )
        elif not np.isfinite(residual[i]):
            reasons[i] = "singular pose: the legs cannot carry the load there"
        else:
            reasons[i] = f"load equilibrium not reached: residual {residual[i]:.2e} m"
    return PlantState(
        poses=poses,
        lengths=lengths,
        compression=statics.compression,
        forces=statics.forces,
        residual=residual,
        converged=converged,
        reasons=tuple(reasons),
    )


def feedback_lengths(
    state: PlantState, noise_std: float = 0.0, rng: np.random.Generator | None = None
) -> FloatArray:
    """What the leg length sensors read ``(N, 6)`` (m): reached lengths plus Gaussian noise."""
    if noise_std == 0.0:
        return state.lengths.copy()
    generator = rng if rng is not None else np.random.default_rng()
    return state.lengths + generator.normal(0.0, noise_std, size=state.lengths.shape)

