"""Helpers of the one-pose fast paths: the batched core's arithmetic on Python floats.

For a single pose numpy's per-call overhead (about 1 µs per operation on a 6-vector) costs more
than the arithmetic, so :func:`~fsp_ros.core.kinematics.solve_inverse`,
:func:`~fsp_ros.core.command.judge`, :func:`~fsp_ros.core.forward.solve_forward` and
:func:`~fsp_ros.core.plant.reach` take a batch of one pose through the same formulas written on
floats, term by term, and keep LAPACK (``numpy.linalg``) for the 6×6 solves and the SVD. What the
floats cannot take the way numpy does (a zero length, a non-finite start) goes the batched way.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

Vector = list[float]
Rows = list[list[float]]


def max_abs(values: Sequence[float]) -> float:
    """``max_i |v_i|`` as ``np.max(np.abs(v))`` gives it: NaN when any value is NaN."""
    if any(map(math.isnan, values)):
        return math.nan
    return max(map(abs, values))


def all_finite(values: Sequence[float]) -> bool:
    """True when every value is finite."""
    return all(map(math.isfinite, values))


def solve(rows: Rows, rhs: Sequence[float]) -> Vector:
    """``A⁻¹ b`` of a 6×6 matrix given by its rows (LAPACK, as the batched path); raises LinAlgError if singular."""
    return list(np.linalg.solve(np.array(rows), np.array(rhs)).tolist())


def rpy_rows(roll: float, pitch: float, yaw: float) -> Rows:
    """:func:`~fsp_ros.core.rotations.rpy_to_matrix` of one set of angles (rad), as rows."""
    cr, cp, cy = math.cos(roll), math.cos(pitch), math.cos(yaw)
    sr, sp, sy = math.sin(roll), math.sin(pitch), math.sin(yaw)
    return [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
