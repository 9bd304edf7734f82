"""Conversions between ROS messages and numpy arrays, with validation that never raises.

Every ``parse_*`` function returns either the converted values or a :class:`Rejected` with a
one-line reason and a short category (used to count rejections in diagnostics). A reason quotes
at most :data:`MAX_ECHO` characters of what it was given, and a message is judged by its sizes
before its contents, so a huge one costs no more than a small one. The ``*_message`` builders
take numpy values and return the message objects the nodes publish.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from enum import Enum
from operator import attrgetter
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from trajectory_msgs.msg import MultiDOFJointTrajectory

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
    return _pose(message.pose.position, message.pose.orientation, quaternion_tolerance)


def _pose(point: Any, orientation: Any, quaternion_tolerance: float, what: str = "") -> Pose | Rejected:
    """A point (x, y, z) and a quaternion (x, y, z, w) of a message as a :class:`Pose` (``what`` prefixes
    a reason: "point 3: ")."""
    position = (point.x, point.y, point.z)
    quaternion = (orientation.x, orientation.y, orientation.z, orientation.w)
    if not all(map(math.isfinite, position)):
        return Rejected("non_finite", f"{what}position is not finite: {list(position)}")
    if not all(map(math.isfinite, quaternion)):
        return Rejected("non_finite", f"{what}orientation is not finite: {list(quaternion)}")
    norm = math.sqrt(sum(value * value for value in quaternion))
    if not abs(norm - 1.0) <= quaternion_tolerance:
        return Rejected(
            "quaternion",
            f"{what}quaternion norm is {norm:.6g}, not within {quaternion_tolerance:g} of 1",
        )
    unit = np.array(quaternion) / norm
    return Pose(np.array(position), unit, quaternion_to_matrix(unit))


def frame_of(frame_id: str, frames: Mapping[str, str]) -> str | Rejected:
    """The kind (``frames[frame_id]``: "base", "work" or "tool") of a header's ``frame_id``."""
    kind = frames.get(frame_id)
    if kind is None:
        names = ", ".join(repr(name) for name in frames)
        return Rejected("frame_id", f"frame_id is {echo(frame_id)}, expected one of {names}")
    return kind


@dataclass(frozen=True)
class FramedPose:
    """A target pose and the kind of frame it is given in ("base", "work" or "tool", see
    :meth:`fsp_ros.core.frames.Frames.pivot_pose_of_target`)."""

    frame: str
    pose: Pose


def parse_target(message: PoseStamped, frames: Mapping[str, str], quaternion_tolerance: float) -> FramedPose | Rejected:
    """A target PoseStamped in one of ``frames`` (frame_id -> kind); quaternion normalised within tolerance."""
    kind = frame_of(message.header.frame_id, frames)
    if isinstance(kind, Rejected):
        return kind
    pose = _pose(message.pose.position, message.pose.orientation, quaternion_tolerance)
    return pose if isinstance(pose, Rejected) else FramedPose(kind, pose)


@dataclass(frozen=True)
class Twist:
    """A velocity input: the kind of its frame, the velocity (3,) m/s and angular velocity (3,) rad/s."""

    frame: str
    linear: FloatArray
    angular: FloatArray


def parse_twist(message: TwistStamped, frames: Mapping[str, str]) -> Twist | Rejected:
    """The finite twist of a TwistStamped in one of ``frames`` (frame_id -> kind)."""
    kind = frame_of(message.header.frame_id, frames)
    if isinstance(kind, Rejected):
        return kind
    linear, angular = message.twist.linear, message.twist.angular
    values = (linear.x, linear.y, linear.z, angular.x, angular.y, angular.z)
    if not all(map(math.isfinite, values)):
        return Rejected("non_finite", f"twist is not finite: {list(values)}")
    return Twist(kind, np.array(values[:3]), np.array(values[3:]))


@dataclass(frozen=True)
class Waypoints:
    """A timed trajectory of one frame: the kind of its frame, times from the start ``(N,)`` s, positions
    ``(N, 3)`` m, rotations ``(N, 3, 3)``, and velocities and angular velocities ``(N, 3)`` when given."""

    frame: str
    times: FloatArray
    positions: FloatArray
    rotations: FloatArray
    velocities: FloatArray | None
    angular_velocities: FloatArray | None


def parse_trajectory(message: MultiDOFJointTrajectory, frames: Mapping[str, str], quaternion_tolerance: float,
                     max_points: int) -> Waypoints | Rejected:
    """The waypoints of a MultiDOFJointTrajectory of one joint in one of ``frames`` (frame_id -> kind): per
    point one transform, a velocity at every point or at none, ``time_from_start``; accelerations are not
    used. Judged by its sizes before its values (at most ``max_points`` points); the times themselves are
    judged with the path (:func:`fsp_ros.core.timed_path.timed_path`)."""
    kind = frame_of(message.header.frame_id, frames)
    if isinstance(kind, Rejected):
        return kind
    joints = len(message.joint_names)
    if joints != 1:
        return Rejected("joints", f"{joints} joint names, expected 1 (the tool frame)")
    count = len(message.points)
    if count == 0:
        return Rejected("size", "no points")
    if count > max_points:
        return Rejected("size", f"{count} points, at most {max_points}")
    points = message.points
    with_velocities = len(points[0].velocities) == 1
    for index, point in enumerate(points):
        if len(point.transforms) != 1:
            return Rejected("size", f"point {index} has {len(point.transforms)} transforms, expected 1 (one joint)")
        if len(point.velocities) != (1 if with_velocities else 0):
            return Rejected("size", f"point {index} has {len(point.velocities)} velocities: give one at every "
                                    "point or none (none: chosen by three-point differences)")
    times = np.array([point.time_from_start.sec + point.time_from_start.nanosec * 1e-9 for point in points])
    positions = np.empty((count, 3))
    rotations = np.empty((count, 3, 3))
    for index, point in enumerate(points):
        transform = point.transforms[0]
        pose = _pose(transform.translation, transform.rotation, quaternion_tolerance, f"point {index}: ")
        if isinstance(pose, Rejected):
            return pose
        positions[index], rotations[index] = pose.position, pose.rotation
    velocities = angular = None
    if with_velocities:
        values = np.array([[t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z]
                           for t in (point.velocities[0] for point in points)])
        if not np.all(np.isfinite(values)):
            index = int(np.flatnonzero(~np.all(np.isfinite(values), axis=1))[0])
            return Rejected("non_finite", f"point {index}: velocity is not finite: {values[index].tolist()}")
        velocities, angular = values[:, :3], values[:, 3:]
    return Waypoints(kind, times, positions, rotations, velocities, angular)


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
