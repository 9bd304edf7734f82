"""Pure functions behind the command-line tools: plain-Python results, no printing."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from fsp_ros.core.command import Command, CommandPolicy, judge
from fsp_ros.core.errors import ConfigError, PoseError
from fsp_ros.core.kinematics import MAX_CONDITION_NUMBER, check_limits, condition_number, manipulability, solve_inverse
from fsp_ros.core.platform import Platform, load_parameters_file
from fsp_ros.core.rotations import rpy_to_matrix

#: The parameters file section ik_node reads its own settings from.
IK_SECTION = "/**/ik_node"
#: Outcomes of :func:`ik_report`: sent as computed, sent with clamped voltages, refused as saturated.
OUTCOMES = ("command", "clamped", "refused")


def pose_from_vector(pose: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """``[x, y, z, roll, pitch, yaw]`` (m, rad) -> position (3,), rotation (3, 3); checked finite."""
    vector = np.asarray(pose, dtype=np.float64)
    if vector.shape != (6,):
        raise PoseError(f"a pose is 6 numbers x y z roll pitch yaw, got shape {vector.shape}")
    if not np.all(np.isfinite(vector)):
        raise PoseError(f"pose values must be finite, got {vector.tolist()}")
    return vector[:3], rpy_to_matrix(vector[3:])


def ik_node_policy(path: str | Path) -> CommandPolicy:
    """The command policy ik_node applies with the parameters file at ``path``: its ``/**/ik_node``
    section's ``compensate``, ``saturation_policy`` and ``max_condition_number``, ik_node's defaults
    for what is missing (the whole section may be)."""
    try:
        values = load_parameters_file(path, IK_SECTION)
    except ConfigError:
        load_parameters_file(path)  # an unreadable file says so; a file without the section is fine
        values = {}
    return CommandPolicy(
        compensate=values.get("compensate", True),
        saturation_policy=values.get("saturation_policy", "reject"),
        max_condition=values.get("max_condition_number", MAX_CONDITION_NUMBER),
    )


def ik_report(platform: Platform, pose: ArrayLike, load_force: ArrayLike, policy: CommandPolicy) -> dict[str, Any]:
    """Per-leg inverse kinematics, compensation, limit headroom and ik_node's verdict for one pose.

    ``load_force`` (3,) N is applied at the platform origin on top of gravity. A pose ik_node
    would refuse as singular, outside the stroke or under an impossible load raises
    :class:`PoseError` with ik_node's reason; a saturated one is ``refused`` (reject policy) or
    ``clamped`` (clamp policy), with the reason in ``reason``.
    """
    position, rotation = pose_from_vector(pose)
    force = np.asarray(load_force, dtype=np.float64)
    if force.shape != (3,) or not np.all(np.isfinite(force)):
        raise PoseError(f"load force must be 3 finite numbers FX FY FZ (N), got {force.tolist()}")
    solution = solve_inverse(
        platform, position[None], rotation[None], np.r_[force, 0.0, 0.0, 0.0], compensate=policy.compensate
    )
    (verdict,) = judge(platform, solution, policy)
    if not isinstance(verdict, Command) and verdict.category != "saturation":
        raise PoseError(verdict.reason)
    limits = check_limits(platform, solution)
    if isinstance(verdict, Command):
        commanded, compensation, voltages = verdict.lengths, verdict.compression, verdict.voltages
        outcome, reason = ("clamped", verdict.clamped) if verdict.clamped else ("command", "")
    else:
        commanded, compensation, voltages = solution.commanded_lengths[0], solution.compression[0], solution.voltages[0]
        outcome, reason = "refused", verdict.reason
    stroke_room = np.minimum(limits.stroke_low[0], limits.stroke_high[0])
    legs = [
        {
            "leg": i + 1,
            "length": float(solution.lengths[0, i]),
            "force": float(solution.forces[0, i]),
            "compensation": float(compensation[i]),
            "voltage": float(voltages[i]),
            "commanded_length": float(commanded[i]),
            "stroke_headroom": float(stroke_room[i]),
            "voltage_headroom": float(min(limits.voltage_low[0, i], limits.voltage_high[0, i])),
            "force_headroom": float(limits.force_high[0, i]),
        }
        for i in range(6)
    ]
    return {
        "pose": np.asarray(pose, dtype=float).tolist(),
        "load_force": force.tolist(),
        "legs": legs,
        "manipulability": float(manipulability(solution.jacobian)[0]),
        "condition_number": float(condition_number(solution.jacobian)[0]),
        "saturation_policy": policy.saturation_policy,
        "outcome": outcome,
        "reason": reason,
        "within_limits": outcome == "command",
    }
