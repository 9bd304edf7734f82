"""Batched rotation conversions (float64, radians).

Conventions:
- quaternions are ``(x, y, z, w)`` as in ``geometry_msgs/Quaternion``;
- roll/pitch/yaw are fixed-axis X-Y-Z angles, ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``;
- Z-Y-Z angles (the paper's precession, nutation, spin) are ``R = Rz(precession) @ Ry(nutation)
  @ Rz(spin)``. They are singular at nutation 0 (the home pose) and pi: there only the sum (or
  difference) of precession and spin is defined. :func:`matrix_to_zyz` reports that instead of
  hiding it; the solvers never use Z-Y-Z angles internally.

Every conversion accepts a single item (``(4,)``, ``(3,)``, ``(3, 3)``) or a batch with leading
dimensions, and returns the same leading shape. Rotation vectors (axis × angle, rad) turn into
matrices by Rodrigues' formula (:func:`rotation_exp`, :class:`RotationAxis` for many angles about
one axis) and back (:func:`rotation_log`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

_IDENTITY = np.eye(3)
_IDENTITY.flags.writeable = False

#: Nutation (rad) closer than this to 0 or pi counts as gimbal lock for Z-Y-Z angles.
GIMBAL_LOCK_TOLERANCE = 1e-6


def quaternion_to_matrix(quaternion: ArrayLike) -> FloatArray:
    """Rotation matrices from unit quaternions ``(..., 4)`` in ``(x, y, z, w)`` order.

    The quaternion is normalised; callers that must reject non-unit input check the norm first.
    """
    q = np.asarray(quaternion, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    matrix = np.empty(q.shape[:-1] + (3, 3))
    matrix[..., 0, 0] = 1.0 - 2.0 * (yy + zz)
    matrix[..., 0, 1] = 2.0 * (xy - wz)
    matrix[..., 0, 2] = 2.0 * (xz + wy)
    matrix[..., 1, 0] = 2.0 * (xy + wz)
    matrix[..., 1, 1] = 1.0 - 2.0 * (xx + zz)
    matrix[..., 1, 2] = 2.0 * (yz - wx)
    matrix[..., 2, 0] = 2.0 * (xz - wy)
    matrix[..., 2, 1] = 2.0 * (yz + wx)
    matrix[..., 2, 2] = 1.0 - 2.0 * (xx + yy)
    return matrix


def matrix_to_quaternion(matrix: ArrayLike) -> FloatArray:
    """Unit quaternions ``(..., 4)`` in ``(x, y, z, w)`` order with ``w >= 0``.

    A single ``(3, 3)`` matrix (ik_node's setpoint, every tick) takes :func:`_matrix_to_quaternion_one`,
    the same arithmetic on Python floats without the batch's numpy overhead.
    """
    m = np.asarray(matrix, dtype=np.float64)
    if m.shape == (3, 3):
        return _matrix_to_quaternion_one(m)
    m00, m01, m02 = m[..., 0, 0], m[..., 0, 1], m[..., 0, 2]
    m10, m11, m12 = m[..., 1, 0], m[..., 1, 1], m[..., 1, 2]
    m20, m21, m22 = m[..., 2, 0], m[..., 2, 1], m[..., 2, 2]
    # Shepperd's method: row k is the quaternion times 4 q_k, whose own component 4 q_k² sits on
    # the diagonal; the row with the largest diagonal is the numerically stable one.
    rows = np.stack(
        [
            1.0 + m00 - m11 - m22, m01 + m10, m02 + m20, m21 - m12,
            m01 + m10, 1.0 - m00 + m11 - m22, m12 + m21, m02 - m20,
            m02 + m20, m12 + m21, 1.0 - m00 - m11 + m22, m10 - m01,
            m21 - m12, m02 - m20, m10 - m01, 1.0 + m00 + m11 + m22,
        ],
        axis=-1,
    ).reshape(m.shape[:-2] + (4, 4))
    choice = np.argmax(np.diagonal(rows, axis1=-2, axis2=-1), axis=-1)
    q = np.take_along_axis(rows, choice[..., None, None], axis=-2)[..., 0, :]
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.asarray(np.where(q[..., 3:4] < 0.0, -q, q), dtype=np.float64)


def _matrix_to_quaternion_one(matrix: FloatArray) -> FloatArray:
    """:func:`matrix_to_quaternion` of one ``(3, 3)`` matrix: the same rows, choice and sign, in floats."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = matrix.tolist()
    rows = (
        (1.0 + m00 - m11 - m22, m01 + m10, m02 + m20, m21 - m12),
        (m01 + m10, 1.0 - m00 + m11 - m22, m12 + m21, m02 - m20),
        (m02 + m20, m12 + m21, 1.0 - m00 - m11 + m22, m10 - m01),
        (m21 - m12, m02 - m20, m10 - m01, 1.0 + m00 + m11 + m22),
    )
    row = rows[int(np.argmax([row[k] for k, row in enumerate(rows)]))]  # NaN and ties as the batch
    q = np.array(row) / math.sqrt(row[0] * row[0] + row[1] * row[1] + row[2] * row[2] + row[3] * row[3])
    return -q if q[3] < 0.0 else q


def rpy_to_quaternion(rpy: ArrayLike) -> FloatArray:
    """Unit quaternions ``(..., 4)`` ``(x, y, z, w)``, ``w >= 0``, of X-Y-Z angles ``(..., 3)``, rad.

    The same rotation as :func:`rpy_to_matrix`, composed directly: ``q = q_z(yaw) q_y(pitch)
    q_x(roll)``.
    """
    half = 0.5 * np.asarray(rpy, dtype=np.float64)
    cos, sin = np.cos(half), np.sin(half)
    cr, cp, cy = cos[..., 0], cos[..., 1], cos[..., 2]
    sr, sp, sy = sin[..., 0], sin[..., 1], sin[..., 2]
    q = np.stack(
        [
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy,
        ],
        axis=-1,
    )
    return np.asarray(np.where(q[..., 3:4] < 0.0, -q, q), dtype=np.float64)


def rpy_to_matrix(rpy: ArrayLike) -> FloatArray:
    """Rotation matrices from fixed-axis X-Y-Z angles ``(..., 3)`` = (roll, pitch, yaw), rad."""
    angles = np.asarray(rpy, dtype=np.float64)
    cr, cp, cy = np.cos(angles[..., 0]), np.cos(angles[..., 1]), np.cos(angles[..., 2])
    sr, sp, sy = np.sin(angles[..., 0]), np.sin(angles[..., 1]), np.sin(angles[..., 2])
    matrix = np.empty(angles.shape[:-1] + (3, 3))
    matrix[..., 0, 0] = cy * cp
    matrix[..., 0, 1] = cy * sp * sr - sy * cr
    matrix[..., 0, 2] = cy * sp * cr + sy * sr
    matrix[..., 1, 0] = sy * cp
    matrix[..., 1, 1] = sy * sp * sr + cy * cr
    matrix[..., 1, 2] = sy * sp * cr - cy * sr
    matrix[..., 2, 0] = -sp
    matrix[..., 2, 1] = cp * sr
    matrix[..., 2, 2] = cp * cr
    return matrix


def matrix_to_rpy(matrix: ArrayLike) -> FloatArray:
    """Fixed-axis X-Y-Z angles ``(..., 3)``, rad; pitch in [-pi/2, pi/2].

    At pitch = ±pi/2 (cos(pitch) below :data:`GIMBAL_LOCK_TOLERANCE`) only yaw ∓ roll is defined:
    roll is set to 0 and yaw carries the whole rotation about z.
    """
    m = np.asarray(matrix, dtype=np.float64)
    cos_pitch = np.hypot(m[..., 2, 1], m[..., 2, 2])
    locked = cos_pitch < GIMBAL_LOCK_TOLERANCE
    roll = np.where(locked, 0.0, np.arctan2(m[..., 2, 1], m[..., 2, 2]))
    pitch = np.arctan2(-m[..., 2, 0], cos_pitch)
    yaw = np.where(
        locked, np.arctan2(-m[..., 0, 1], m[..., 1, 1]), np.arctan2(m[..., 1, 0], m[..., 0, 0])
    )
    return np.stack([roll, pitch, yaw], axis=-1)


def rpy_rate_matrix(rpy: ArrayLike) -> FloatArray:
    """``E(rpy)`` ``(..., 3, 3)`` mapping angle rates to the angular velocity in the base frame."""
    angles = np.asarray(rpy, dtype=np.float64)
    cp, cy = np.cos(angles[..., 1]), np.cos(angles[..., 2])
    sp, sy = np.sin(angles[..., 1]), np.sin(angles[..., 2])
    rate = np.zeros(angles.shape[:-1] + (3, 3))
    rate[..., 0, 0] = cy * cp
    rate[..., 1, 0] = sy * cp
    rate[..., 2, 0] = -sp
    rate[..., 0, 1] = -sy
    rate[..., 1, 1] = cy
    rate[..., 2, 2] = 1.0
    return rate


def quaternion_to_rpy(quaternion: ArrayLike) -> FloatArray:
    """Fixed-axis X-Y-Z angles from ``(x, y, z, w)`` quaternions."""
    return matrix_to_rpy(quaternion_to_matrix(quaternion))


def zyz_to_matrix(zyz: ArrayLike) -> FloatArray:
    """Rotation matrices from Z-Y-Z angles ``(..., 3)`` = (precession, nutation, spin), rad."""
    angles = np.asarray(zyz, dtype=np.float64)
    c1, c2, c3 = np.cos(angles[..., 0]), np.cos(angles[..., 1]), np.cos(angles[..., 2])
    s1, s2, s3 = np.sin(angles[..., 0]), np.sin(angles[..., 1]), np.sin(angles[..., 2])
    matrix = np.empty(angles.shape[:-1] + (3, 3))
    matrix[..., 0, 0] = c1 * c2 * c3 - s1 * s3
    matrix[..., 0, 1] = -c1 * c2 * s3 - s1 * c3
    matrix[..., 0, 2] = c1 * s2
    matrix[..., 1, 0] = s1 * c2 * c3 + c1 * s3
    matrix[..., 1, 1] = -s1 * c2 * s3 + c1 * c3
    matrix[..., 1, 2] = s1 * s2
    matrix[..., 2, 0] = -s2 * c3
    matrix[..., 2, 1] = s2 * s3
    matrix[..., 2, 2] = c2
    return matrix


class ZyzAngles(NamedTuple):
    """Z-Y-Z angles ``(..., 3)`` and where they are singular."""

    angles: FloatArray
    #: True where nutation is within :data:`GIMBAL_LOCK_TOLERANCE` of 0 or pi. There spin is set
    #: to 0 and precession carries the whole rotation about z.
    gimbal_lock: NDArray[np.bool_]


def matrix_to_zyz(matrix: ArrayLike) -> ZyzAngles:
    """Z-Y-Z angles (precession, nutation in [0, pi], spin), with the gimbal-lock flag."""
    m = np.asarray(matrix, dtype=np.float64)
    nutation = np.arctan2(np.hypot(m[..., 0, 2], m[..., 1, 2]), m[..., 2, 2])
    locked = (nutation < GIMBAL_LOCK_TOLERANCE) | (nutation > np.pi - GIMBAL_LOCK_TOLERANCE)
    precession = np.arctan2(m[..., 1, 2], m[..., 0, 2])
    spin = np.arctan2(m[..., 2, 1], -m[..., 2, 0])
    # Locked: R = Rz(precession ± spin) (Ry(0 or pi)); put the whole z rotation in precession.
    locked_precession = np.where(
        nutation < np.pi / 2,
        np.arctan2(m[..., 1, 0], m[..., 0, 0]),
        np.arctan2(-m[..., 0, 1], -m[..., 0, 0]),
    )
    precession = np.where(locked, locked_precession, precession)
    spin = np.where(locked, 0.0, spin)
    return ZyzAngles(np.stack([precession, nutation, spin], axis=-1), np.asarray(locked))


# -- rotation vectors (axis × angle, rad): Rodrigues' formula and its inverse --------------------------
def skew(vectors: FloatArray) -> FloatArray:
    """Cross-product matrices ``(..., 3, 3)`` of vectors ``(..., 3)``."""
    x, y, z = vectors[..., 0], vectors[..., 1], vectors[..., 2]
    matrices = np.zeros(vectors.shape + (3,), dtype=vectors.dtype)
    matrices[..., 0, 1], matrices[..., 0, 2] = -z, y
    matrices[..., 1, 0], matrices[..., 1, 2] = z, -x
    matrices[..., 2, 0], matrices[..., 2, 1] = -y, x
    return matrices


def rotation_exp(rotation_vectors: ArrayLike) -> FloatArray:
    """Rotation matrices ``(..., 3, 3)`` of rotation vectors ``(..., 3)`` (axis × angle, rad), Rodrigues."""
    v = np.asarray(rotation_vectors, dtype=np.float64)
    angle = np.linalg.norm(v, axis=-1)[..., None, None]
    k = skew(v)
    small = angle < 1e-8
    safe = np.where(small, 1.0, angle)
    a = np.where(small, 1.0 - angle**2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - angle**2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    return np.asarray(np.eye(3) + a * k + b * (k @ k), dtype=np.float64)


@dataclass(frozen=True)
class RotationAxis:
    """A rotation vector split for Rodrigues' formula: its angle (rad), ``K`` and ``K²`` of its unit axis."""

    angle: float
    cross: FloatArray  # (3, 3) K, zero when the angle is 0
    cross_squared: FloatArray  # (3, 3) K @ K

    @classmethod
    def of(cls, vector: FloatArray) -> RotationAxis:
        """The axis of a rotation vector ``(3,)`` (rad)."""
        angle = float(np.linalg.norm(vector))
        k = skew(vector / angle) if angle != 0.0 else np.zeros((3, 3))
        return cls(angle, k, k @ k)

    def rotations(self, scales: FloatArray) -> FloatArray:
        """``exp(scale · vector)`` ``(N, 3, 3)`` for scales ``(N,)``."""
        if self.angle == 0.0:
            return np.broadcast_to(_IDENTITY, (len(scales), 3, 3)).copy()
        turned = scales * self.angle
        return np.asarray(_IDENTITY + np.sin(turned)[:, None, None] * self.cross
                          + (1.0 - np.cos(turned))[:, None, None] * self.cross_squared, dtype=np.float64)

    def rotation(self, scale: float) -> FloatArray:
        """``exp(scale · vector)`` ``(3, 3)``: :meth:`rotations` of one scale, the same arithmetic."""
        if self.angle == 0.0:
            return _IDENTITY.copy()
        turned = scale * self.angle
        return np.asarray(_IDENTITY + math.sin(turned) * self.cross + (1.0 - math.cos(turned)) * self.cross_squared,
                          dtype=np.float64)


def rotations_about(vector: FloatArray, scales: FloatArray) -> FloatArray:
    """``exp(scale · vector)`` ``(N, 3, 3)`` for scales ``(N,)``: rotations about one fixed axis (Rodrigues)."""
    return RotationAxis.of(vector).rotations(scales)


def rotation_log(matrix: ArrayLike) -> FloatArray:
    """Rotation vector ``(3,)`` (rad) of a rotation matrix: the shortest rotation, angle in [0, π]."""
    m = np.asarray(matrix, dtype=np.float64)
    cosine = np.clip((np.trace(m) - 1.0) / 2.0, -1.0, 1.0)
    angle = math.acos(cosine)
    axis_sin = np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]]) / 2.0
    if angle < 1e-6:
        return np.asarray(axis_sin, dtype=np.float64)  # sin(angle) ≈ angle
    if angle < math.pi - 1e-6:
        return np.asarray(axis_sin * (angle / math.sin(angle)), dtype=np.float64)
    # near π: the axis from the symmetric part, sign from the (tiny) antisymmetric part
    symmetric = (m + np.eye(3)) / 2.0
    column = int(np.argmax(np.diag(symmetric)))
    axis = symmetric[:, column] / math.sqrt(max(symmetric[column, column], 1e-300))
    if float(axis @ axis_sin) < 0.0:
        axis = -axis
    return np.asarray(axis * angle, dtype=np.float64)
