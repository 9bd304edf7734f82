"""Forward kinematics: the pose that gives measured leg lengths, batched, float64.

Pose parameters are ``x = [x, y, z, roll, pitch, yaw]`` (m, rad; fixed-axis X-Y-Z angles). The leg
residual is ``r(x) = ℓ(x) - ℓ_measured`` (m) and its pose Jacobian, row i,
``dℓ_i/dx = [u_iᵀ, ((R b_i) × u_i)ᵀ E(rpy)]`` with ``E`` the angle-rate matrix (ω = E d(rpy)/dt).

Methods (:func:`solve_forward`):

- ``newton``: Newton-Raphson ``x ← x - J⁻¹ r`` from ``initial`` (default: home);
- ``lm`` / ``bp``: the trained network's estimate alone (no refinement);
- ``hybrid`` (default): network estimate (or ``initial``/home without a network), Newton steps,
  and where Newton does not converge a damped Levenberg-Marquardt search in pose space from the
  best Newton iterate.

Every result is finite and carries its residual, condition number and a :class:`FkStatus`. The
paper's "non-singular matrix trap" (Jacobian of full rank, but so ill-conditioned that the iteration
does not converge) is reported as :attr:`FkStatus.MATRIX_TRAP`. A converged result reproduces the
measured lengths; leg lengths alone do not say which assembly mode the platform is in, so an
iteration started far from the truth (Newton from home at large rotations, or the hybrid far outside
its network's training box) can converge to another pose with the same lengths.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from functools import cached_property
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fsp_ros.core.errors import LegLengthError
from fsp_ros.core.kinematics import MAX_CONDITION_NUMBER, RANK_DEFICIENT_CONDITION, BoolArray, condition_number
from fsp_ros.core.one_pose import Rows, Vector, all_finite, max_abs, solve
from fsp_ros.core.platform import Platform
from fsp_ros.core.rotations import FloatArray, rpy_to_matrix, rpy_to_quaternion


class PoseEstimator(Protocol):
    """What forward kinematics needs of a trained network: a pose guess per set of leg lengths."""

    def predict(self, lengths: FloatArray) -> FloatArray:
        """Poses ``(N, 6)`` [x, y, z, roll, pitch, yaw] (m, rad) for leg lengths ``(N, 6)`` (m)."""
        ...

IntArray = NDArray[np.int64]

#: Largest leg residual max_i |ℓ_i(x) - ℓ_i,measured| (m) that counts as converged.
DEFAULT_TOLERANCE = 1e-12
#: Newton iterations per solve (the LM fallback of ``hybrid`` has its own budget).
DEFAULT_MAX_ITERATIONS = 30
#: Leg residuals (m) at or below this are round-off (one ulp of a 0.29 m length is 5.6e-17 m):
#: converged solves above it take one polishing Newton step.
ROUND_OFF = 1e-16
#: Iterations of the damped (LM in pose space) fallback of the hybrid solver.
FALLBACK_ITERATIONS = 200
#: A non-converged solve whose Jacobian condition number exceeds the singularity rule is a matrix
#: trap; beyond float64's rank limit it is numerically singular (no longer "non-singular").
TRAP_CONDITION = MAX_CONDITION_NUMBER
SINGULAR_CONDITION = RANK_DEFICIENT_CONDITION
#: A pose of the shipped geometry (m, rad) whose leg lengths trap Newton started from home: the
#: second iterate has condition number ~5e3 (full rank), the iteration then diverges. The hybrid's
#: damped fallback solves it. Far outside the workspaces (|angles| ~ 40-56 deg).
MATRIX_TRAP_EXAMPLE = np.array([0.0901, -0.0597, 0.2142, -0.7194, -0.9805, -0.7787])
#: Accepted values of ``solve_forward(method=...)``.
METHODS = ("hybrid", "newton", "lm", "bp")
#: The network each method uses (its training method), None for none; lm and bp answer with it alone.
NETWORK_OF_METHOD: dict[str, str | None] = {"hybrid": "lm", "newton": None, "lm": "lm", "bp": "bp"}
NETWORK_ONLY_METHODS = ("lm", "bp")
#: Largest leg residual (m) accepted from a network's estimate alone (methods lm and bp).
DEFAULT_NETWORK_TOLERANCE = 1e-4


def method_tolerance(method: str, tolerance: float, network_tolerance: float) -> float:
    """The leg residual (m) a solve by ``method`` must reach: the network's for lm and bp."""
    return network_tolerance if method in NETWORK_ONLY_METHODS else tolerance


def network_problem(method: str, network_method: str | None) -> str | None:
    """Why ``method`` cannot run with a network trained by ``network_method`` (None: no network)."""
    if method not in NETWORK_ONLY_METHODS or network_method == method:
        return None
    have = "no network" if network_method is None else f"a network trained with {network_method}"
    return f"method {method} needs the {method.upper()} network, and there is {have}"


class FkStatus(enum.IntEnum):
    """Outcome of one forward-kinematics solve."""

    CONVERGED = 0
    MAX_ITERATIONS = 1  # iteration budget spent, residual above tolerance
    MATRIX_TRAP = 2  # not converged, Jacobian full rank but condition number > TRAP_CONDITION
    OUTSIDE_STROKE = 3  # a measured length lies outside [min_length, max_length]
    INVALID_INPUT = 4  # non-finite or non-positive lengths (or non-finite initial guess)


@dataclass(frozen=True)
class ForwardSolution:
    """Per-pose results of :func:`solve_forward` for ``N`` sets of leg lengths."""

    poses: FloatArray  # (N, 6) [x, y, z, roll, pitch, yaw], m / rad, always finite
    converged: BoolArray  # (N,) residual <= tolerance and lengths inside the stroke
    iterations: IntArray  # (N,) Newton + fallback iterations spent
    residual: FloatArray  # (N,) max_i |ℓ_i(pose) - ℓ_i,measured|, m (inf for invalid input)
    status: IntArray  # (N,) FkStatus values
    measured: FloatArray  # (N, 6) the leg lengths asked for, m
    method: str
    tolerance: float  # m
    platform: Platform

    def __len__(self) -> int:
        return int(self.poses.shape[0])

    @cached_property
    def jacobian(self) -> FloatArray:
        """``(N, 6, 6)`` pose Jacobian dℓ/dx at the result (computed on first use)."""
        return residual_and_jacobian(self.platform, self.poses)[1]

    @cached_property
    def condition(self) -> FloatArray:
        """``(N,)`` condition number σ_max/σ_min of the pose Jacobian at the result (inf if singular)."""
        return condition_number(self.jacobian)

    @property
    def positions(self) -> FloatArray:
        """``(N, 3)`` platform origin in fsp_base, m."""
        return self.poses[:, :3]

    @property
    def rotations(self) -> FloatArray:
        """``(N, 3, 3)`` rotation matrices base <- platform."""
        return rpy_to_matrix(self.poses[:, 3:])

    @property
    def quaternions(self) -> FloatArray:
        """``(N, 4)`` unit quaternions (x, y, z, w)."""
        return rpy_to_quaternion(self.poses[:, 3:])

    def reason(self, index: int) -> str:
        """One line saying how solve ``index`` ended."""
        status = FkStatus(int(self.status[index]))
        iterations = int(self.iterations[index])
        residual = float(self.residual[index])
        lengths = self.measured[index]
        if status is FkStatus.INVALID_INPUT:
            bad = [i for i, value in enumerate(lengths) if not (np.isfinite(value) and value > 0)]
            if bad:
                leg = bad[0]
                return f"invalid input: leg {leg + 1} length is {float(lengths[leg])} (must be finite and > 0 m)"
            return "invalid input: the initial pose is not finite"
        if status is FkStatus.OUTSIDE_STROKE:
            low, high = self.platform.min_length, self.platform.max_length
            leg = int(np.argmax(np.maximum(low - lengths, lengths - high)))
            return (
                f"leg {leg + 1} length {lengths[leg]:.9g} m is outside the stroke [{low}, {high}] m, "
                f"the legs cannot reach it (geometric estimate residual {residual:.2e} m)"
            )
        if status is FkStatus.CONVERGED:
            if self.method in NETWORK_ONLY_METHODS:
                return f"{self.method} network estimate, residual {residual:.2e} m"
            return f"converged in {iterations} iterations, residual {residual:.2e} m"
        if self.method in NETWORK_ONLY_METHODS and iterations == 0:
            return (
                f"{self.method} network estimate only: residual {residual:.2e} m is above the "
                f"tolerance {self.tolerance:.1e} m"
            )
        if status is FkStatus.MATRIX_TRAP:
            return (
                f"non-singular matrix trap: Jacobian full rank but condition number "
                f"{self.condition[index]:.3g} > {TRAP_CONDITION:.0e}; no convergence after "
                f"{iterations} iterations, residual {residual:.2e} m"
            )
        return (
            f"not converged after {iterations} iterations: residual {residual:.2e} m above "
            f"{self.tolerance:.1e} m (no pose reaches these leg lengths, or a poor start)"
        )


_Legs = tuple[list[FloatArray], list[FloatArray], FloatArray]


def _legs(platform: Platform, poses: FloatArray) -> _Legs:
    """Components ``[x, y, z]`` of ``R b_i`` and of ``l_i = p + R b_i - a_i``, each ``(N, 6)``, and
    the lengths ``(N, 6)`` (m). Component-wise arrays keep every operation contiguous."""
    roll, pitch, yaw = poses[:, 3:4], poses[:, 4:5], poses[:, 5:6]
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    # Columns of R = Rz(yaw) Ry(pitch) Rx(roll) applied to b = (bx, by, bz).
    bx, by, bz = platform.platform_hinges.T
    spcr, spsr = sp * cr, sp * sr
    rotated = [
        (cy * cp) * bx + (cy * spsr - sy * cr) * by + (cy * spcr + sy * sr) * bz,
        (sy * cp) * bx + (sy * spsr + cy * cr) * by + (sy * spcr - cy * sr) * bz,
        -sp * bx + (cp * sr) * by + (cp * cr) * bz,
    ]
    ax, ay, az = platform.base_hinges.T
    legs = [rotated[0] + (poses[:, 0:1] - ax), rotated[1] + (poses[:, 1:2] - ay), rotated[2] + (poses[:, 2:3] - az)]
    lengths = np.sqrt(legs[0] * legs[0] + legs[1] * legs[1] + legs[2] * legs[2])
    return rotated, legs, lengths


def leg_lengths_of(platform: Platform, poses: FloatArray) -> FloatArray:
    """Leg lengths ``(N, 6)`` (m) of poses ``(N, 6)`` [x, y, z, roll, pitch, yaw]."""
    return _legs(platform, poses)[2]


def residual_and_jacobian(
    platform: Platform, poses: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Leg lengths ``(N, 6)`` (m) and the pose Jacobian ``dℓ/dx`` ``(N, 6, 6)`` at poses ``(N, 6)``.

    Row i is ``[u_iᵀ, ((R b_i) × u_i)ᵀ E(rpy)]``; E has columns ``[cy cp, sy cp, -sp]``,
    ``[-sy, cy, 0]`` and ``[0, 0, 1]``.
    """
    parts = _legs(platform, poses)
    return parts[2], _jacobian(parts, poses)


def _jacobian(parts: _Legs, poses: FloatArray) -> FloatArray:
    """Pose Jacobian ``(N, 6, 6)`` from the output of :func:`_legs` at ``poses``."""
    (rx, ry, rz), legs, lengths = parts
    inverse = 1.0 / lengths
    ux, uy, uz = legs[0] * inverse, legs[1] * inverse, legs[2] * inverse
    mx, my, mz = ry * uz - rz * uy, rz * ux - rx * uz, rx * uy - ry * ux
    pitch, yaw = poses[:, 4:5], poses[:, 5:6]
    cp, sp, cy, sy = np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    return np.stack([ux, uy, uz, (mx * cy + my * sy) * cp - mz * sp, my * cy - mx * sy, mz], axis=-1)


def pose_jacobian(platform: Platform, poses: ArrayLike) -> FloatArray:
    """Pose Jacobian ``dℓ/d[x, y, z, roll, pitch, yaw]`` ``(N, 6, 6)`` (m per m, m per rad)."""
    return residual_and_jacobian(platform, _as_pose_batch(poses))[1]


def _as_pose_batch(poses: ArrayLike) -> FloatArray:
    array = np.asarray(poses, dtype=np.float64)
    return array.reshape(1, 6) if array.shape == (6,) else array


def _safe_solve(matrix: FloatArray, rhs: FloatArray) -> FloatArray:
    """``matrix⁻¹ rhs`` per pose ``(N, 6)``; least squares where a matrix is exactly singular."""
    try:
        return np.asarray(np.linalg.solve(matrix, rhs[..., None])[..., 0], dtype=np.float64)
    except np.linalg.LinAlgError:
        return np.asarray(np.einsum("nij,nj->ni", np.linalg.pinv(matrix), rhs), dtype=np.float64)


def _max_abs(residual: FloatArray) -> FloatArray:
    return np.asarray(np.max(np.abs(residual), axis=-1), dtype=np.float64)


def _wrap_angles(poses: FloatArray) -> FloatArray:
    wrapped = poses.copy()
    wrapped[:, 3:] = np.angle(np.exp(1j * poses[:, 3:]))
    return wrapped


@dataclass
class _Search:
    """Mutable per-pose state shared by the Newton and fallback loops."""

    target: FloatArray  # (N, 6) measured lengths
    best: FloatArray  # (N, 6) best iterate so far
    best_residual: FloatArray  # (N,) its max |r|
    best_errors: FloatArray  # (N, 6) its r = ℓ(x) - ℓ_measured
    jacobian: FloatArray  # (N, 6, 6) the last pose Jacobian a step was taken with
    linearised: BoolArray  # (N,) whether ``jacobian`` has been set
    iterations: IntArray  # (N,)

    def record(self, index: NDArray[np.intp], poses: FloatArray, errors: FloatArray) -> None:
        residual = _max_abs(errors)
        better = residual < self.best_residual[index]
        self.best[index[better]] = poses[better]
        self.best_residual[index[better]] = residual[better]
        self.best_errors[index[better]] = errors[better]

    def linearise(self, index: NDArray[np.intp], jacobian: FloatArray) -> None:
        self.jacobian[index] = jacobian
        self.linearised[index] = True


def _newton(
    platform: Platform, search: _Search, active: NDArray[np.intp], tolerance: float, max_iterations: int
) -> None:
    """Undamped Newton steps on the ``active`` poses, starting from ``search.best``."""
    poses = search.best[active].copy()
    for iteration in range(max_iterations + 1):
        legs = _legs(platform, poses)
        residual = legs[2] - search.target[active]
        size = _max_abs(residual)
        finite = np.isfinite(size)
        search.record(active[finite], poses[finite], residual[finite])
        search.iterations[active] = iteration
        keep = finite & (size > tolerance)
        if iteration == max_iterations or not np.any(keep):
            return
        # The Jacobian only where a step follows: converged iterates never need one.
        if not np.all(keep):
            active, poses, residual = active[keep], poses[keep], residual[keep]
            legs = ([c[keep] for c in legs[0]], [c[keep] for c in legs[1]], legs[2][keep])
        jacobian = _jacobian(legs, poses)
        search.linearise(active, jacobian)
        poses = poses - _safe_solve(jacobian, residual)


def _levenberg_marquardt(
    platform: Platform, search: _Search, active: NDArray[np.intp], tolerance: float, max_iterations: int
) -> None:
    """Damped least squares ``(JᵀJ + μ diag(JᵀJ)) δ = Jᵀ r`` from ``search.best`` on ``active``."""
    poses = search.best[active].copy()
    damping = np.full(active.shape, 1e-3)
    lengths, jacobian = residual_and_jacobian(platform, poses)
    residual = lengths - search.target[active]
    cost = np.einsum("ni,ni->n", residual, residual)
    for _ in range(max_iterations):
        normal = np.einsum("nki,nkj->nij", jacobian, jacobian)
        gradient = np.einsum("nki,nk->ni", jacobian, residual)
        scale = np.einsum("nii->ni", normal) + 1e-30
        damped = normal + damping[:, None, None] * (scale[:, :, None] * np.eye(6))
        trial = poses - _safe_solve(damped, gradient)
        trial_lengths, trial_jacobian = residual_and_jacobian(platform, trial)
        trial_residual = trial_lengths - search.target[active]
        trial_cost = np.einsum("ni,ni->n", trial_residual, trial_residual)
        accept = np.isfinite(trial_cost) & (trial_cost < cost)
        poses[accept], jacobian[accept] = trial[accept], trial_jacobian[accept]
        residual[accept], cost[accept] = trial_residual[accept], trial_cost[accept]
        damping = np.where(accept, np.maximum(damping * 0.1, 1e-12), damping * 10.0)
        search.iterations[active] += 1
        size = _max_abs(residual)
        search.record(active, poses, residual)
        search.linearise(active, jacobian)
        keep = (size > tolerance) & (damping < 1e16)
        if not np.any(keep):
            return
        active, poses, jacobian = active[keep], poses[keep], jacobian[keep]
        residual, cost, damping = residual[keep], cost[keep], damping[keep]


def _polish(platform: Platform, search: _Search, converged: NDArray[np.intp]) -> None:
    """One more Newton step on converged poses above round-off, kept where it lowers the residual.

    Quadratic convergence takes a residual just below the tolerance to round-off in one step, so
    results are as accurate as float64 allows. The step reuses the Jacobian of the last Newton step
    (an iterate at most one step away): the contraction stays quadratic-small.
    """
    if converged.size == 0:
        return
    poses = search.best[converged]
    missing = converged[~search.linearised[converged]]
    if missing.size:
        search.linearise(missing, residual_and_jacobian(platform, search.best[missing])[1])
    trial = poses - _safe_solve(search.jacobian[converged], search.best_errors[converged])
    errors = leg_lengths_of(platform, trial) - search.target[converged]
    search.record(converged, trial, errors)
    search.iterations[converged] += 1


def _check_lengths(platform: Platform, lengths: ArrayLike) -> FloatArray:
    try:
        array = np.asarray(lengths, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise LegLengthError(f"leg lengths must be numbers, got {lengths!r}") from error
    if array.shape == (6,):
        array = array.reshape(1, 6)
    if array.ndim != 2 or array.shape[1] != 6:
        raise LegLengthError(f"leg lengths must be (6,) or (N, 6) in m, got shape {array.shape}")
    return array


def _initial_poses(platform: Platform, initial: ArrayLike | None, count: int) -> FloatArray:
    if initial is None:
        return np.tile(platform.home_pose, (count, 1))
    array = np.asarray(initial, dtype=np.float64)
    if array.shape == (6,):
        return np.tile(array, (count, 1))
    if array.shape != (count, 6):
        raise LegLengthError(f"initial poses must be (6,) or ({count}, 6), got shape {array.shape}")
    return array.copy()


def solve_forward(
    platform: Platform,
    lengths: ArrayLike,
    method: str = "hybrid",
    network: PoseEstimator | None = None,
    initial: ArrayLike | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
    max_iterations: int = DEFAULT_MAX_ITERATIONS,
) -> ForwardSolution:
    """Poses for measured leg lengths ``(N, 6)`` or ``(6,)`` m (a single set gives ``N = 1``).

    Invalid lengths (non-finite, non-positive) and lengths outside the stroke are flagged per pose,
    never raised; only a malformed call (wrong shape, unknown method, missing network) raises
    :class:`LegLengthError`. One set of lengths that Newton solves (methods newton and hybrid) is
    iterated on floats (:func:`_solve_forward_one`), the steps of :func:`solve_forward_batch`
    term by term; what that path does not finish (invalid input, outside the stroke, no
    convergence) and every batch is :func:`solve_forward_batch`.
    """
    _check_call(method, network, tolerance, max_iterations)
    target = _check_lengths(platform, lengths)
    if target.shape[0] == 1 and method in ("newton", "hybrid"):
        one = _solve_forward_one(platform, target, method, network, initial, tolerance, max_iterations)
        if one is not None:
            return one
    return solve_forward_batch(platform, target, method, network, initial, tolerance, max_iterations)


def _check_call(method: str, network: PoseEstimator | None, tolerance: float, max_iterations: int) -> None:
    if method not in METHODS:
        raise LegLengthError(f"unknown forward-kinematics method {method!r}; use one of {METHODS}")
    if method in NETWORK_ONLY_METHODS and network is None:
        raise LegLengthError(f"method {method!r} needs a trained network")
    if not (np.isfinite(tolerance) and tolerance > 0.0):
        raise LegLengthError(f"tolerance must be a finite length > 0 (m), got {tolerance!r}")
    if max_iterations < 0:
        raise LegLengthError(f"max_iterations must be >= 0, got {max_iterations!r}")


def solve_forward_batch(
    platform: Platform,
    lengths: ArrayLike,
    method: str = "hybrid",
    network: PoseEstimator | None = None,
    initial: ArrayLike | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
    max_iterations: int = DEFAULT_MAX_ITERATIONS,
) -> ForwardSolution:
    """:func:`solve_forward` vectorised over the batch whatever its size: the reference of its one-pose path."""
    _check_call(method, network, tolerance, max_iterations)
    target = _check_lengths(platform, lengths)
    count = target.shape[0]
    start = _initial_poses(platform, initial, count)
    valid = np.all(np.isfinite(target) & (target > 0.0), axis=1) & np.all(np.isfinite(start), axis=1)
    if network is not None and method != "newton":
        guess = network.predict(np.where(valid[:, None], target, 1.0))
        start = np.where(valid[:, None] & np.isfinite(guess), guess, start)
    start = np.where(np.isfinite(start), start, platform.home_pose)
    search = _Search(
        target=np.where(valid[:, None], target, 1.0),
        best=start.copy(),
        best_residual=np.full(count, np.inf),
        best_errors=np.zeros((count, 6)),
        jacobian=np.empty((count, 6, 6)),
        linearised=np.zeros(count, dtype=bool),
        iterations=np.zeros(count, dtype=np.int64),
    )
    index = np.flatnonzero(valid)
    inside = np.all((target >= platform.min_length) & (target <= platform.max_length), axis=1)
    iterations = 0 if method in NETWORK_ONLY_METHODS else max_iterations
    _newton(platform, search, index, tolerance, iterations)
    if method == "hybrid":
        # Lengths outside the stroke fail whatever the search finds: they keep Newton's estimate
        # instead of paying for the damped fallback (up to FALLBACK_ITERATIONS more steps).
        stuck = index[~(search.best_residual[index] <= tolerance) & inside[index]]
        if stuck.size:
            _levenberg_marquardt(platform, search, stuck, tolerance, FALLBACK_ITERATIONS)
    if method not in NETWORK_ONLY_METHODS:
        residual = search.best_residual[index]
        _polish(platform, search, index[(residual <= tolerance) & (residual > ROUND_OFF)])
    poses = _wrap_angles(search.best)
    residual = np.where(valid, search.best_residual, np.inf)
    converged = valid & inside & (residual <= tolerance)
    status = np.full(count, int(FkStatus.MAX_ITERATIONS), dtype=np.int64)
    # The trap is a failure of the iteration; network estimates alone are not classified.
    failed = np.flatnonzero(~converged) if method not in NETWORK_ONLY_METHODS else np.empty(0, dtype=np.intp)
    if failed.size:
        condition = condition_number(residual_and_jacobian(platform, poses[failed])[1])
        trapped = (condition > TRAP_CONDITION) & (condition < SINGULAR_CONDITION)
        status[failed[trapped]] = int(FkStatus.MATRIX_TRAP)
    status[converged] = int(FkStatus.CONVERGED)
    status[valid & ~inside] = int(FkStatus.OUTSIDE_STROKE)
    status[~valid] = int(FkStatus.INVALID_INPUT)
    return ForwardSolution(
        poses=poses,
        converged=converged,
        iterations=np.where(valid, search.iterations, 0),
        residual=residual,
        status=status,
        measured=target,
        method=method,
        tolerance=float(tolerance),
        platform=platform,
    )



_Hinges = tuple[list[list[float]], list[list[float]]]
_OneLegs = tuple[Rows, Rows, Vector]


def _legs_one(hinges: _Hinges, pose: Vector) -> _OneLegs:
    """:func:`_legs` of one pose on floats: ``R b_i``, ``l_i`` (each ``(6, 3)``) and ``ℓ`` ``(6,)``, m."""
    x, y, z, roll, pitch, yaw = pose
    cr, sr, cp, sp, cy, sy = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch), math.cos(yaw), math.sin(yaw)
    spcr, spsr = sp * cr, sp * sr
    xx, xy, xz = cy * cp, cy * spsr - sy * cr, cy * spcr + sy * sr
    yx, yy, yz = sy * cp, sy * spsr + cy * cr, sy * spcr - cy * sr
    zx, zy, zz = -sp, cp * sr, cp * cr
    rotated, legs, lengths = [], [], []
    for (bx, by, bz), (ax, ay, az) in zip(*hinges, strict=True):
        rx, ry, rz = xx * bx + xy * by + xz * bz, yx * bx + yy * by + yz * bz, zx * bx + zy * by + zz * bz
        lx, ly, lz = rx + (x - ax), ry + (y - ay), rz + (z - az)
        rotated.append([rx, ry, rz])
        legs.append([lx, ly, lz])
        lengths.append(math.sqrt(lx * lx + ly * ly + lz * lz))
    return rotated, legs, lengths


def _jacobian_one(parts: _OneLegs, pose: Vector) -> Rows:
    """:func:`_jacobian` of one pose on floats ``(6, 6)``."""
    pitch, yaw = pose[4], pose[5]
    cp, sp, cy, sy = math.cos(pitch), math.sin(pitch), math.cos(yaw), math.sin(yaw)
    rows = []
    for (rx, ry, rz), (lx, ly, lz), length in zip(*parts, strict=True):
        inverse = 1.0 / length
        ux, uy, uz = lx * inverse, ly * inverse, lz * inverse
        mx, my, mz = ry * uz - rz * uy, rz * ux - rx * uz, rx * uy - ry * ux
        rows.append([ux, uy, uz, (mx * cy + my * sy) * cp - mz * sp, my * cy - mx * sy, mz])
    return rows


def _solve_forward_one(
    platform: Platform,
    target: FloatArray,
    method: str,
    network: PoseEstimator | None,
    initial: ArrayLike | None,
    tolerance: float,
    max_iterations: int,
) -> ForwardSolution | None:
    """:func:`solve_forward_batch` of one set of lengths ``(1, 6)`` on floats, where Newton (and the
    polishing step) converges from a finite start; None for every other case."""
    measured = target[0].tolist()
    if initial is None:
        start = platform.home_pose.tolist()
    else:
        array = np.asarray(initial, dtype=np.float64)
        if array.shape not in ((6,), (1, 6)):
            return None
        start = array.ravel().tolist()
    low, high = platform.min_length, platform.max_length
    if not (all_finite(measured) and all_finite(start) and all(low <= value <= high for value in measured)):
        return None  # invalid or outside the stroke (lengths inside it are > 0): flagged by the batch
    if network is not None and method != "newton":
        guess = network.predict(target)[0].tolist()
        start = [g if math.isfinite(g) else s for g, s in zip(guess, start, strict=True)]
    hinges = platform.platform_hinges.tolist(), platform.base_hinges.tolist()
    pose, best, best_residual, best_errors = start, start, math.inf, [0.0] * 6
    jacobian: Rows | None = None  # the last one a Newton step was taken with
    iterations = 0
    for iteration in range(max_iterations + 1):
        legs = _legs_one(hinges, pose)
        if 0.0 in legs[2]:
            return None
        errors = [length - value for length, value in zip(legs[2], measured, strict=True)]
        size = max_abs(errors)
        finite = math.isfinite(size)
        if finite and size < best_residual:
            best, best_residual, best_errors = pose, size, errors
        iterations = iteration
        if iteration == max_iterations or not (finite and size > tolerance):
            break
        jacobian = _jacobian_one(legs, pose)
        try:
            step = solve(jacobian, errors)
        except np.linalg.LinAlgError:
            return None
        pose = [value - delta for value, delta in zip(pose, step, strict=True)]
    if not best_residual <= tolerance:
        return None  # the damped fallback (hybrid) or the trap classification: the batch's
    if best_residual > ROUND_OFF:  # _polish
        if jacobian is None:
            parts = _legs_one(hinges, best)
            jacobian = _jacobian_one(parts, best)
        try:
            step = solve(jacobian, best_errors)
        except np.linalg.LinAlgError:
            return None
        trial = [value - delta for value, delta in zip(best, step, strict=True)]
        trial_lengths = _legs_one(hinges, trial)[2]
        size = max_abs([length - value for length, value in zip(trial_lengths, measured, strict=True)])
        if size < best_residual:
            best, best_residual = trial, size
        iterations += 1
    wrapped = best[:3] + [math.atan2(math.sin(angle), math.cos(angle)) for angle in best[3:]]
    return ForwardSolution(
        poses=np.array([wrapped]),
        converged=np.ones(1, dtype=bool),
        iterations=np.array([iterations], dtype=np.int64),
        residual=np.array([best_residual]),
        status=np.full(1, int(FkStatus.CONVERGED), dtype=np.int64),
        measured=target,
        method=method,
        tolerance=float(tolerance),
        platform=platform,
    )


def newton_trace(
    platform: Platform,
    lengths: ArrayLike,
    initial: ArrayLike | None = None,
    max_iterations: int = DEFAULT_MAX_ITERATIONS,
    tolerance: float = DEFAULT_TOLERANCE,
) -> list[tuple[float, float]]:
    """Undamped Newton from ``initial`` (default home) for one set of lengths ``(6,)``.

    Returns ``(residual max|r| in m, condition number of the pose Jacobian)`` at every iterate,
    the start included; stops at convergence, at the iteration cap or at a non-finite iterate.
    """
    target = np.asarray(lengths, dtype=np.float64).reshape(1, 6)
    pose = _initial_poses(platform, initial, 1)
    trace: list[tuple[float, float]] = []
    for iteration in range(max_iterations + 1):
        current, jacobian = residual_and_jacobian(platform, pose)
        residual = current - target
        size = float(_max_abs(residual)[0])
        if not np.isfinite(size):
            break
        trace.append((size, float(condition_number(jacobian)[0])))
        if size <= tolerance or iteration == max_iterations:
            break
        pose = pose - _safe_solve(jacobian, residual)
    return trace
