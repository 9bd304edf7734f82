"""Pure functions behind the command-line tools: plain-Python results, no printing."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from fsp_ros.core.errors import PoseError
from fsp_ros.core.kinematics import check_limits, condition_number, manipulability, solve_inverse
from fsp_ros.core.platform import Platform
from fsp_ros.core.rotations import rpy_to_matrix

#: Poses whose statics Jacobian has a larger condition number count as singular.
SINGULAR_CONDITION = 1e8


def pose_from_vector(pose: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """``[x, y, z, roll, pitch, yaw]`` (m, rad) -> position (3,), rotation (3, 3); checked finite."""
    vector = np.asarray(pose, dtype=np.float64)
    if vector.shape != (6,):
        raise PoseError(f"a pose is 6 numbers x y z roll pitch yaw, got shape {vector.shape}")
    if not np.all(np.isfinite(vector)):
        raise PoseError(f"pose values must be finite, got {vector.tolist()}")
    return vector[:3], rpy_to_matrix(vector[3:])


def ik_report(platform: Platform, pose: ArrayLike, load_force: ArrayLike) -> dict[str, Any]:
    """Per-leg inverse kinematics, compensation and limit headroom for one pose.

    ``load_force`` (3,) N is applied at the platform origin on top of gravity. Raises
    :class:`PoseError` when the pose cannot be reached (outside the leg stroke, or singular).
    Voltage and force saturation are reported in ``violations``, not raised.
    """
    position, rotation = pose_from_vector(pose)
    force = np.asarray(load_force, dtype=np.float64)
    if force.shape != (3,) or not np.all(np.isfinite(force)):
        raise PoseError(f"load force must be 3 finite numbers FX FY FZ (N), got {force.tolist()}")
    solution = solve_inverse(platform, position, rotation, disturbance=np.r_[force, 0.0, 0.0, 0.0])
    kappa = float(condition_number(solution.jacobian))
    if not kappa < SINGULAR_CONDITION or not np.all(np.isfinite(solution.forces)):
        raise PoseError(f"pose is singular (condition number {kappa:.3g}); no leg forces exist")
    limits = check_limits(platform, solution)
    stroke_room = np.minimum(limits.stroke_low, limits.stroke_high)
    if np.any(stroke_room < 0):
        leg = int(np.argmin(stroke_room))
        raise PoseError(
            f"pose is unreachable: leg {leg + 1} needs {solution.commanded_lengths[leg]:.6f} m, "
            f"stroke is [{platform.min_length}, {platform.max_length}] m"
        )
    violations = [
        f"leg {i + 1} voltage {solution.voltages[i]:.2f} V outside "
        f"[{platform.min_voltage}, {platform.max_voltage}] V"
        for i in np.flatnonzero(~limits.within_voltage)
    ] + [
        f"leg {i + 1} force {solution.forces[i]:.2f} N above F_max {platform.max_force:.2f} N"
        for i in np.flatnonzero(~limits.within_force)
    ]
    legs = [
        {
            "leg": i + 1,
            "length": float(solution.lengths[i]),
            "force": float(solution.forces[i]),
            "compensation": float(solution.compression[i]),
            "voltage": float(solution.voltages[i]),
            "commanded_length": float(solution.commanded_lengths[i]),
            "stroke_headroom": float(stroke_room[i]),
            "voltage_headroom": float(min(limits.voltage_low[i], limits.voltage_high[i])),
            "force_headroom": float(limits.force_high[i]),
        }
        for i in range(6)
    ]
    return {
        "pose": np.asarray(pose, dtype=float).tolist(),
        "load_force": force.tolist(),
        "legs": legs,
        "manipulability": float(manipulability(solution.jacobian)),
        "condition_number": kappa,
        "reachable": True,
        "within_limits": not violations,
        "violations": violations,
    }
