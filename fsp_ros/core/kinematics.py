"""Inverse kinematics, statics and piezo compensation, vectorised over batches of poses.

Shapes: ``N`` poses; positions ``(N, 3)`` (m) of the fsp_platform origin in fsp_base, rotations
``(N, 3, 3)`` (base <- platform). A single pose may be passed without the leading ``N``; the
results then have no leading ``N`` either.

Sign conventions: axial leg force ``f`` is positive in compression (the leg pushes the platform
along ``u_i``, from base hinge to platform hinge). External wrenches ``[F; M]`` are those applied
*to* the platform, in fsp_base axes, moment about the platform origin. The legs balance them:
``Jᵀ f = -(w_gravity + w_disturbance)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fsp_ros.core.errors import PoseError
from fsp_ros.core.one_pose import Rows, Vector, all_finite
from fsp_ros.core.platform import Platform
from fsp_ros.core.rotations import FloatArray

BoolArray = NDArray[np.bool_]

#: The singularity rule: a pose whose statics Jacobian has a larger condition number is too close
#: to a singularity to command (dimensionless, with the Jacobian in m). Forward kinematics calls a
#: non-converging start beyond it a "matrix trap".
MAX_CONDITION_NUMBER = 1000.0
#: Beyond this condition number float64 cannot tell the Jacobian from a rank-deficient one.
RANK_DEFICIENT_CONDITION = 1e12


@dataclass(frozen=True)
class InverseSolution:
    """Everything inverse kinematics and compensation give for a batch of poses (SI units)."""

    lengths: FloatArray  # (N, 6) geometric leg lengths ℓ, m
    unit_vectors: FloatArray  # (N, 6, 3) u_i, base hinge -> platform hinge
    jacobian: FloatArray  # (N, 6, 6) statics Jacobian, rows [u_iᵀ, ((R b_i) × u_i)ᵀ]
    external_wrench: FloatArray  # (N, 6) gravity + disturbance on the platform, N and N·m
    forces: FloatArray  # (N, 6) axial leg forces, compression positive, N
    compression: FloatArray  # (N, 6) PZT compression δ = f / k, m
    voltages: FloatArray  # (N, 6) drive voltage V = δ / (n d33), V
    commanded_lengths: FloatArray  # (N, 6) L = ℓ + δ with compensation, ℓ without, m


@dataclass(frozen=True)
class LimitReport:
    """Per-leg headroom to each limit (positive = inside) in the limit's unit; never clipped."""

    stroke_low: FloatArray  # L - L_min, m
    stroke_high: FloatArray  # L_max - L, m
    voltage_low: FloatArray  # V - V_min, V
    voltage_high: FloatArray  # V_max - V, V
    force_high: FloatArray  # F_max - f, N

    @property
    def within_stroke(self) -> BoolArray:
        """(N, 6) True where the commanded length is inside the stroke."""
        return (self.stroke_low >= 0.0) & (self.stroke_high >= 0.0)

    @property
    def within_voltage(self) -> BoolArray:
        """(N, 6) True where the drive voltage is inside [V_min, V_max]."""
        return (self.voltage_low >= 0.0) & (self.voltage_high >= 0.0)

    @property
    def within_force(self) -> BoolArray:
        """(N, 6) True where the axial force is at most F_max."""
        return self.force_high >= 0.0

    @property
    def within_all(self) -> BoolArray:
        """(..., 6) True where every limit holds (NaN counts as outside)."""
        return self.within_stroke & self.within_voltage & self.within_force


def as_pose_batch(positions: ArrayLike, rotations: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Positions ``(N, 3)`` and rotations ``(N, 3, 3)`` as float64, checked for shape."""
    p = np.asarray(positions, dtype=np.float64)
    r = np.asarray(rotations, dtype=np.float64)
    if p.shape[-1:] != (3,) or r.shape[-2:] != (3, 3) or p.shape[:-1] != r.shape[:-2]:
        raise PoseError(
            f"positions must be (..., 3) and rotations (..., 3, 3) with matching batch shape, "
            f"got {p.shape} and {r.shape}"
        )
    return p, r


def leg_vectors(platform: Platform, positions: ArrayLike, rotations: ArrayLike) -> FloatArray:
    """Leg vectors ``l_i = p + R b_i - a_i`` ``(N, 6, 3)``, m."""
    p, r = as_pose_batch(positions, rotations)
    rotated = np.matmul(platform.platform_hinges, np.swapaxes(r, -1, -2))
    return np.asarray(rotated + (p[..., None, :] - platform.base_hinges), dtype=np.float64)


def leg_lengths(platform: Platform, positions: ArrayLike, rotations: ArrayLike) -> FloatArray:
    """Geometric leg lengths ``ℓ_i`` ``(N, 6)``, m."""
    vectors = leg_vectors(platform, positions, rotations)
    return np.asarray(np.sqrt(np.einsum("...ij,...ij->...i", vectors, vectors)), dtype=np.float64)


def cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """Cross product along the last axis (faster than ``np.cross`` for small batches)."""
    out = np.empty(a.shape if a.shape == b.shape else np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def statics_jacobian(
    platform: Platform, positions: ArrayLike, rotations: ArrayLike
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Statics Jacobian ``(N, 6, 6)`` with the geometric lengths ``(N, 6)`` and units ``(N, 6, 3)``.

    Row i is ``[u_iᵀ, ((R b_i) × u_i)ᵀ]``: ``J @ [v; ω]`` gives the leg-length rates of a platform
    twist (v of the platform origin, ω in fsp_base), and ``Jᵀ f`` the wrench the legs exert.
    """
    p, r = as_pose_batch(positions, rotations)
    rotated = np.matmul(platform.platform_hinges, np.swapaxes(r, -1, -2))
    vectors = rotated + (p[..., None, :] - platform.base_hinges)
    lengths = np.sqrt(np.einsum("...ij,...ij->...i", vectors, vectors))
    units = vectors / lengths[..., None]
    jacobian = np.empty(units.shape[:-1] + (6,))
    jacobian[..., :3] = units
    jacobian[..., 3:] = cross(rotated, units)
    return jacobian, lengths, units


def gravity_wrench(platform: Platform, rotations: ArrayLike) -> FloatArray:
    """Wrench of gravity on the platform ``(N, 6)``: ``[0, 0, -m g]`` at ``p + R c``, about ``p``."""
    r = np.asarray(rotations, dtype=np.float64)
    arm = np.matmul(r, platform.com)
    weight = platform.weight
    wrench = np.zeros(r.shape[:-2] + (6,))
    wrench[..., 2] = -weight
    # (R c) × (0, 0, -W) = W (-(R c)_y, (R c)_x, 0)
    wrench[..., 3] = -weight * arm[..., 1]
    wrench[..., 4] = weight * arm[..., 0]
    return wrench


def axial_forces(jacobian: FloatArray, external_wrench: ArrayLike) -> FloatArray:
    """Axial leg forces ``(N, 6)`` (compression positive, N) solving ``Jᵀ f = -w_external``.

    An exactly singular pose gets NaN forces; the other poses of its batch are still solved.
    """
    wrench = np.asarray(external_wrench, dtype=np.float64)
    if wrench.shape != jacobian.shape[:-1]:  # one wrench for a batch (broadcast_to costs more than the solve of one pose)
        wrench = np.broadcast_to(wrench, jacobian.shape[:-1])
    transposed = np.swapaxes(jacobian, -1, -2)
    try:
        forces = np.asarray(np.linalg.solve(transposed, -wrench[..., None])[..., 0], dtype=np.float64)
    except np.linalg.LinAlgError:
        if jacobian.ndim == 2:
            return np.full(wrench.shape, np.nan)
        return np.stack([axial_forces(one, load) for one, load in zip(jacobian, wrench, strict=True)])
    return forces


def solve_inverse(
    platform: Platform,
    positions: ArrayLike,
    rotations: ArrayLike,
    disturbance: ArrayLike | None = None,
    compensate: bool = True,
) -> InverseSolution:
    """Inverse kinematics with piezo compensation for a batch of poses.

    ``disturbance`` is an extra external wrench ``(6,)`` or ``(N, 6)`` on the platform (fsp_base
    axes, N and N·m about the platform origin), added to gravity. With ``compensate=False`` the
    commanded lengths are the geometric ones (what an uncompensated controller would send).
    Raises :class:`PoseError` for malformed shapes; singular poses give non-finite forces, which
    :func:`check_limits` reports as outside every limit. One finite pose (``(3,)`` and ``(3, 3)``,
    or a batch of one) is solved on floats, the formulas of :func:`solve_inverse_batch` term by
    term (agreeing with it to round-off); everything else is :func:`solve_inverse_batch`.
    """
    one = _solve_inverse_one(platform, positions, rotations, disturbance, compensate)
    return one if one is not None else solve_inverse_batch(platform, positions, rotations, disturbance, compensate)


def solve_inverse_batch(
    platform: Platform,
    positions: ArrayLike,
    rotations: ArrayLike,
    disturbance: ArrayLike | None = None,
    compensate: bool = True,
) -> InverseSolution:
    """:func:`solve_inverse` vectorised over the batch whatever its size: the reference of its one-pose path."""
    jacobian, lengths, units = statics_jacobian(platform, positions, rotations)
    wrench = gravity_wrench(platform, rotations)
    if disturbance is not None:
        extra = np.asarray(disturbance, dtype=np.float64)
        if extra.shape[-1:] != (6,):
            raise PoseError(f"disturbance must be (..., 6) [Fx, Fy, Fz, Mx, My, Mz], got {extra.shape}")
        wrench = wrench + extra
    return _solution(platform, lengths, units, jacobian, wrench, axial_forces(jacobian, wrench), compensate)


def _solution(platform: Platform, lengths: FloatArray, units: FloatArray, jacobian: FloatArray, wrench: FloatArray,
              forces: FloatArray, compensate: bool) -> InverseSolution:
    """The solution of the geometry and statics: each leg's PZT compression (m) and voltage (V) from its
    axial force (N), and the commanded lengths (m), compensated or geometric."""
    compression = forces / platform.stiffness
    return InverseSolution(
        lengths=lengths,
        unit_vectors=units,
        jacobian=jacobian,
        external_wrench=wrench,
        forces=forces,
        compression=compression,
        voltages=compression / platform.stroke_per_volt,
        commanded_lengths=lengths + compression if compensate else lengths,
    )


def pose_statics(platform: Platform, position: Vector, rotation: Rows) -> tuple[Rows, Vector, Rows, Rows] | None:
    """:func:`statics_jacobian` of one pose on floats: ``R b_i`` ``(6, 3)``, ``ℓ`` ``(6,)``, ``u_i``
    ``(6, 3)`` and the Jacobian's rows ``(6, 6)`` (m); None where a leg has zero length."""
    px, py, pz = position
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = rotation
    rotated, vectors, lengths = [], [], []
    for (bx, by, bz), (ax, ay, az) in zip(platform.platform_hinges.tolist(), platform.base_hinges.tolist(), strict=True):
        rx, ry, rz = bx * r00 + by * r01 + bz * r02, bx * r10 + by * r11 + bz * r12, bx * r20 + by * r21 + bz * r22
        vx, vy, vz = rx + (px - ax), ry + (py - ay), rz + (pz - az)
        rotated.append([rx, ry, rz])
        vectors.append((vx, vy, vz))
        lengths.append(math.sqrt(vx * vx + vy * vy + vz * vz))
    if 0.0 in lengths:
        return None
    units: Rows = []
    rows: Rows = []
    for (rx, ry, rz), (vx, vy, vz), length in zip(rotated, vectors, lengths, strict=True):
        ux, uy, uz = vx / length, vy / length, vz / length
        units.append([ux, uy, uz])
        rows.append([ux, uy, uz, ry * uz - rz * uy, rz * ux - rx * uz, rx * uy - ry * ux])
    return rotated, lengths, units, rows


def pose_wrench(platform: Platform, rotation: Rows, extra: Vector | None) -> Vector:
    """:func:`gravity_wrench` of one pose plus the disturbance ``extra`` ``(6,)`` (N, N·m), on floats."""
    cx, cy, cz = platform.com.tolist()
    weight = platform.weight
    arm_x, arm_y = [row[0] * cx + row[1] * cy + row[2] * cz for row in rotation[:2]]
    wrench = [0.0, 0.0, -weight, -weight * arm_y, weight * arm_x, 0.0]
    return wrench if extra is None else [w + e for w, e in zip(wrench, extra, strict=True)]


def pose_forces(jacobian: FloatArray, wrench: Vector) -> FloatArray:
    """:func:`axial_forces` of one pose ``(6,)`` (N): NaN where the Jacobian ``(6, 6)`` is singular."""
    try:
        return np.asarray(np.linalg.solve(jacobian.T, -np.array(wrench)), dtype=np.float64)
    except np.linalg.LinAlgError:
        return np.full(6, np.nan)


def _solve_inverse_one(
    platform: Platform, positions: ArrayLike, rotations: ArrayLike, disturbance: ArrayLike | None, compensate: bool
) -> InverseSolution | None:
    """:func:`solve_inverse` of one pose on floats; None for a batch, a non-finite or a degenerate pose."""
    p = np.asarray(positions, dtype=np.float64)
    r = np.asarray(rotations, dtype=np.float64)
    batched = p.shape == (1, 3) and r.shape == (1, 3, 3)
    if not (batched or (p.shape == (3,) and r.shape == (3, 3))):
        return None
    extra = None
    if disturbance is not None:
        load = np.asarray(disturbance, dtype=np.float64)
        if not (load.shape == (6,) or (batched and load.shape == (1, 6))):
            return None
        extra = load.ravel().tolist()
    position, rotation = p.ravel().tolist(), r.reshape(3, 3).tolist()
    if not (all_finite(position) and all_finite([value for row in rotation for value in row])
            and (extra is None or all_finite(extra))):
        return None
    statics = pose_statics(platform, position, rotation)
    if statics is None:
        return None
    _, lengths_list, units_list, rows = statics
    jacobian = np.array(rows)
    wrench_list = pose_wrench(platform, rotation, extra)
    forces = pose_forces(jacobian, wrench_list)
    lengths, units, wrench = np.array(lengths_list), np.array(units_list), np.array(wrench_list)
    if batched:
        lengths, units, jacobian, wrench, forces = lengths[None], units[None], jacobian[None], wrench[None], forces[None]
    return _solution(platform, lengths, units, jacobian, wrench, forces, compensate)


def check_limits(platform: Platform, solution: InverseSolution) -> LimitReport:
    """Headroom of every leg to the stroke, voltage and force limits (nothing is clipped)."""
    commanded = solution.commanded_lengths
    return LimitReport(
        stroke_low=commanded - platform.min_length,
        stroke_high=platform.max_length - commanded,
        voltage_low=solution.voltages - platform.min_voltage,
        voltage_high=platform.max_voltage - solution.voltages,
        force_high=platform.max_force - solution.forces,
    )


def manipulability(jacobian: ArrayLike) -> FloatArray:
    """Yoshikawa manipulability ``sqrt(det(J Jᵀ)) = |det J|`` per pose ``(N,)``."""
    return np.asarray(np.abs(np.linalg.det(np.asarray(jacobian, dtype=np.float64))), dtype=np.float64)


def condition_number(jacobian: ArrayLike) -> FloatArray:
    """``σ_max / σ_min`` of the Jacobian per pose ``(N,)``; inf where singular.

    The Jacobian mixes m (force rows) and m·rad (moment rows), so κ depends on the unit of
    length; it is used here to compare poses of one platform, not platforms with each other.
    """
    singular_values = np.linalg.svd(np.asarray(jacobian, dtype=np.float64), compute_uv=False)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = singular_values[..., 0] / singular_values[..., -1]
    return np.where(np.isfinite(ratio), ratio, np.inf)
