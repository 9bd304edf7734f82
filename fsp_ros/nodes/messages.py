"""Conversions between ROS messages and numpy arrays, with validation that never raises.

Every ``parse_*`` function returns either the converted values or a :class:`Rejected` with a
one-line reason and a short category (used to count rejections in diagnostics). A reason quotes
at most :data:`MAX_ECHO` characters of what it was given, and a message is judged by its sizes
before its contents, so a huge one costs no more than a small one. The ``*_message`` builders
take numpy values and return the message objects the nodes publish.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import Enum
from operator import attrgetter
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, WrenchStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from fsp_ros.core.errors import MAX_ECHO, echo
from fsp_ros.core.rotations import FloatArray, quaternion_to_matrix

#: Joint names of the six legs, in leg order.
LEG_NAMES = tuple(f"leg_{i}" for i in range(1, 7))
#: Label of the single dimension of the per-leg Float64MultiArray topics.
LEG_DIMENSION = "leg"
#: Accepted deviation of a quaternion's norm from 1 (normalised within it, rejected beyond).
DEFAULT_QUATERNION_TOLERANCE = 1e-3
#: Field types of a ROS message whose values are floating point (scalars, arrays, sequences).
_FLOAT_TYPES = ("double", "float")


def bounded(text: str, limit: int = MAX_ECHO) -> str:
    """``text`` itself if at most ``limit`` characters, else its start and how long it was."""
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"


class _FieldKind(Enum):
    """How :func:`non_finite_field` checks one field of a message class."""

    FLOAT = "float"  # a floating-point scalar
    FLOATS = "floats"  # a fixed array or sequence of floating-point values
    MESSAGES = "messages"  # a fixed array or sequence of nested messages (each searched in turn)


#: A field :func:`non_finite_field` looks at: its dotted path through nested messages, a getter of
#: that path and how to check the value.
_Field = tuple[str, Callable[[Any], Any], _FieldKind]
#: Per message class, its fields that hold floats or sequences of messages, in declaration order,
#: nested messages flattened into them. Parsed once from ``get_fields_and_field_types()``.
_FLOAT_LAYOUTS: dict[type, tuple[_Field, ...]] = {}
#: Float arrays up to this length are checked value by value (cheaper than a numpy round trip).
_SHORT_FLOATS = 64


def _float_layout(message: Any) -> tuple[_Field, ...]:
    """The fields of ``message``'s class that :func:`non_finite_field` looks at, cached per class.

    A nested message (a single one, always present) contributes its own fields under its name;
    one without any float field contributes nothing.
    """
    message_type = type(message)
    layout = _FLOAT_LAYOUTS.get(message_type)
    if layout is not None:
        return layout
    fields: list[_Field] = []
    for name, kind in message.get_fields_and_field_types().items():
        base = kind.split("<", 1)[-1].split("[", 1)[0].rstrip(">").split(",", 1)[0]
        if base in _FLOAT_TYPES:
            fields.append((name, attrgetter(name), _FieldKind.FLOAT if kind in _FLOAT_TYPES else _FieldKind.FLOATS))
        elif "/" in base and (kind.startswith("sequence<") or kind.endswith("]")):
            fields.append((name, attrgetter(name), _FieldKind.MESSAGES))
        elif "/" in base:
            fields += [(f"{name}.{path}", attrgetter(f"{name}.{path}"), inner)
                       for path, _, inner in _float_layout(getattr(message, name))]
    layout = _FLOAT_LAYOUTS[message_type] = tuple(fields)
    return layout


def non_finite_field(message: Any) -> str | None:
    """The first field (dotted path) of a ROS message holding a NaN or an infinity, or None.

    Nested messages and arrays or sequences of them are searched too (``field[index].inner``).
    """
    for path, get, kind in _float_layout(message):
        value = get(message)
        if kind is _FieldKind.FLOAT:
            if not math.isfinite(value):
                return path
        elif kind is _FieldKind.FLOATS:
            if len(value) <= _SHORT_FLOATS:
                if not all(map(math.isfinite, value)):
                    return path
            elif not np.all(np.isfinite(np.asarray(value, dtype=np.float64))):
                return path
        else:
            for index, item in enumerate(value):
                inner = non_finite_field(item)
                if inner is not None:
                    return f"{path}[{index}].{inner}"
    return None


@dataclass(frozen=True)
class Rejected:
    """Why a message was not used: a category (for counting) and a one-line reason."""

    category: str
    reason: str


@dataclass(frozen=True)
class Pose:
    """A validated pose: position (3,) m, unit quaternion (4,) xyzw, rotation (3, 3)."""

    position: FloatArray
    quaternion: FloatArray
    rotation: FloatArray


def stamp_seconds(stamp: Time) -> float:
    """A ``builtin_interfaces/Time`` as seconds (float)."""
    return stamp.sec + stamp.nanosec * 1e-9


def parse_pose(message: PoseStamped, frame_id: str, quaternion_tolerance: float) -> Pose | Rejected:
    """Position and rotation of a PoseStamped in ``frame_id``; quaternion normalised within tolerance."""
    if message.header.frame_id != frame_id:
        return Rejected("frame_id", f"frame_id is {echo(message.header.frame_id)}, expected {frame_id!r}")
    point, orientation = message.pose.position, message.pose.orientation
    position = (point.x, point.y, point.z)
    quaternion = (orientation.x, orientation.y, orientation.z, orientation.w)
    if not all(map(math.isfinite, position)):
        return Rejected("non_finite", f"position is not finite: {list(position)}")
    if not all(map(math.isfinite, quaternion)):
        return Rejected("non_finite", f"orientation is not finite: {list(quaternion)}")
    norm = math.sqrt(sum(value * value for value in quaternion))
    if not abs(norm - 1.0) <= quaternion_tolerance:
        return Rejected(
            "quaternion",
            f"quaternion norm is {norm:.6g}, not within {quaternion_tolerance:g} of 1",
        )
    unit = np.array(quaternion) / norm
    return Pose(np.array(position), unit, quaternion_to_matrix(unit))


def parse_joint_state(
    message: JointState, fields: Sequence[str], names: Sequence[str] = LEG_NAMES
) -> dict[str, FloatArray] | Rejected:
    """The arrays ``fields`` (e.g. ``("position",)``) of a JointState, reordered to ``names``.

    The message must name every leg exactly once (any order) and nothing else; each requested
    array must have one finite value per name. Any other number of names, or of values, is
    refused from the lengths alone, before a name or a value is looked at.
    """
    count = len(message.name)
    if count != len(names):
        reason = f"{count} joint names, expected {len(names)}"
        if count > 2 * len(names):  # refused from the count alone: the names are not read
            return Rejected("names", reason)
        return Rejected("names", f"{reason}: {_name_problems(list(message.name), names)}")
    given = list(message.name)
    problems = _name_problems(given, names)
    if problems:
        return Rejected("names", problems)
    order = [given.index(name) for name in names]
    arrays: dict[str, FloatArray] = {}
    for field in fields:
        raw = getattr(message, field)
        if len(raw) != len(given):
            return Rejected("size", f"{field} has {len(raw)} values for {len(given)} names")
        values = np.asarray(raw, dtype=np.float64)
        if not np.all(np.isfinite(values)):
            return Rejected("non_finite", f"{field} is not finite: {values.tolist()}")
        arrays[field] = values[order]
    return arrays


def _name_problems(given: list[str], names: Sequence[str]) -> str:
    """What is wrong with a short list of joint names ("" if nothing): duplicates, missing, unexpected."""
    if len(set(given)) != len(given):
        duplicates = sorted({name for name in given if given.count(name) > 1})
        return f"duplicate joint names [{', '.join(echo(name) for name in duplicates)}]"
    missing = [name for name in names if name not in given]
    extra = [name for name in given if name not in names]
    parts = [f"missing {missing}"] if missing else []
    parts += [f"unexpected [{', '.join(echo(name) for name in extra)}]"] if extra else []
    return "joint names: " + ", ".join(parts) if parts else ""


def parse_wrench(message: WrenchStamped, frame_id: str) -> FloatArray | Rejected:
    """``[Fx, Fy, Fz, Mx, My, Mz]`` (N, N·m) of a WrenchStamped in ``frame_id``."""
    if message.header.frame_id != frame_id:
        return Rejected("frame_id", f"frame_id is {echo(message.header.frame_id)}, expected {frame_id!r}")
    force, torque = message.wrench.force, message.wrench.torque
    wrench = np.array([force.x, force.y, force.z, torque.x, torque.y, torque.z])
    if not np.all(np.isfinite(wrench)):
        return Rejected("non_finite", f"wrench is not finite: {wrench.tolist()}")
    return wrench


def parse_leg_array(message: Float64MultiArray, quantity: str) -> FloatArray | Rejected:
    """The six finite per-leg values of a Float64MultiArray (layout, if given, must be ``leg`` × 6)."""
    if len(message.data) != 6:
        return Rejected("size", f"{quantity} has {len(message.data)} values, expected 6 (one per leg)")
    dims = message.layout.dim
    if dims and (len(dims) != 1 or dims[0].label != LEG_DIMENSION or dims[0].size != 6):
        layout = "[" + ", ".join(f"({echo(dim.label, 20)}, {dim.size})" for dim in dims[:4])
        layout += f", ...] ({len(dims)} dimensions)" if len(dims) > 4 else "]"
        return Rejected("size", f"{quantity} layout is {layout}, expected [({LEG_DIMENSION!r}, 6)]")
    values = np.asarray(message.data, dtype=np.float64)
    if not np.all(np.isfinite(values)):
        return Rejected("non_finite", f"{quantity} is not finite: {values.tolist()}")
    return values


def joint_state_message(
    stamp: Time, positions: FloatArray, efforts: FloatArray | None = None
) -> JointState:
    """A JointState over the six legs: ``position`` (m) and optionally ``effort`` (N)."""
    message = JointState()
    message.header.stamp = stamp
    message.name = list(LEG_NAMES)
    message.position = _floats(positions)
    if efforts is not None:
        message.effort = _floats(efforts)
    return message


def leg_array_message(values: FloatArray) -> Float64MultiArray:
    """A Float64MultiArray of six per-leg values with the layout dimension ``leg``."""
    message = Float64MultiArray()
    message.layout.dim = [MultiArrayDimension(label=LEG_DIMENSION, size=6, stride=6)]
    message.data = _floats(values)
    return message


def pose_message(stamp: Time, frame_id: str, position: FloatArray, quaternion: FloatArray) -> PoseStamped:
    """A PoseStamped from a position (3,) m and a quaternion (4,) xyzw."""
    message = PoseStamped()
    message.header.stamp = stamp
    message.header.frame_id = frame_id
    x, y, z = _floats(position)
    message.pose.position.x, message.pose.position.y, message.pose.position.z = x, y, z
    qx, qy, qz, qw = _floats(quaternion)
    orientation = message.pose.orientation
    orientation.x, orientation.y, orientation.z, orientation.w = qx, qy, qz, qw
    return message


def wrench_message(stamp: Time, frame_id: str, wrench: FloatArray) -> WrenchStamped:
    """A WrenchStamped from ``[Fx, Fy, Fz, Mx, My, Mz]`` (N, N·m)."""
    message = WrenchStamped()
    message.header.stamp = stamp
    message.header.frame_id = frame_id
    fx, fy, fz, mx, my, mz = _floats(wrench)
    message.wrench.force.x, message.wrench.force.y, message.wrench.force.z = fx, fy, fz
    message.wrench.torque.x, message.wrench.torque.y, message.wrench.torque.z = mx, my, mz
    return message


def _floats(values: FloatArray) -> list[float]:
    return np.asarray(values, dtype=np.float64).tolist()
