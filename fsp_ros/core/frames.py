"""Work and tool frames, and the soft limits of the tool frame in the work frame.

Besides fsp_base and fsp_platform (doc/frames.md) there are three frames:

- the **work frame** ``W``, fixed in fsp_base: its pose ``(p_W, R_W)`` in fsp_base, given as
  ``[x, y, z, roll, pitch, yaw]`` (m, rad);
- the **tool frame** ``T``, fixed in fsp_platform: its pose ``(p_T, R_T)`` in fsp_platform, given the
  same way. Its origin ``p_T`` is the *pivot* (it generalises ``motion.pivot``);
- the **pivot frame** ``P``: origin at the tool origin, axes of fsp_platform. This is the frame the
  controller moves (:mod:`~fsp_ros.core.motion`).

For the platform at ``(p, R)`` (its origin and rotation in fsp_base) the pivot frame is at
``(p + R p_T, R)`` and the tool frame at ``(p + R p_T, R R_T)`` in fsp_base, so a tool pose
``(q, Q)`` in fsp_base is the pivot pose ``(q, Q R_Tᵀ)``, and in the work frame the tool is at
``(R_Wᵀ (q - p_W), R_Wᵀ Q)``. With both frames the identity (the tool's origin the pivot) every
conversion gives back its input: the controller works as without frames.

Angles ``[roll, pitch, yaw]`` are the project's fixed-axis X-Y-Z angles everywhere,
``R = Rz(yaw) Ry(pitch) Rx(roll)`` (:func:`~fsp_ros.core.rotations.rpy_to_matrix`; scipy's
``Rotation.from_euler("xyz", ...)``, lower case).

**Soft limits** (:class:`SoftLimits`) bound the tool frame's pose in the work frame, per axis: x, y,
z (m) and roll, pitch, yaw (rad) of those angles. Limits on roll, pitch and yaw are boxes in angles
that are meaningful for the small rotations of this platform (a few degrees, far from pitch ±π/2
where the angles are singular and from ±π where they wrap); they are not a bound on a rotation's
angle in general.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from fsp_ros.core.errors import ConfigError, echo, length_of
from fsp_ros.core.motion import PathRefusal
from fsp_ros.core.platform import pivot_of
from fsp_ros.core.rotations import FloatArray, matrix_to_rpy, rpy_to_matrix

#: The six components of a pose or a soft limit, in order: m, m, m, rad, rad, rad.
AXES = ("x", "y", "z", "roll", "pitch", "yaw")
#: Their units.
UNITS = ("m", "m", "m", "rad", "rad", "rad")
#: The frames a twist may be given in: fsp_base, the work frame, the current tool frame.
TwistFrame = Literal["base", "work", "tool"]
TWIST_FRAMES = ("base", "work", "tool")
_IDENTITY_POSE = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def _six(name: str, value: object, *, finite: bool) -> tuple[float, ...]:
    """``value`` as six floats; :class:`ConfigError` naming ``name`` when it is not six numbers (finite ones when
    ``finite``, else any but NaN)."""
    what = "6 finite numbers" if finite else "6 numbers (±inf for none)"
    if isinstance(value, str | bytes) or length_of(value) != 6:
        raise ConfigError(f"{name} must be [x, y, z, roll, pitch, yaw] (m, rad): {what}, got {echo(value)}")
    items = list(value)  # type: ignore[call-overload]
    numbers: list[float] = []
    for axis, item in zip(AXES, items, strict=True):
        if isinstance(item, bool) or not isinstance(item, int | float | np.integer | np.floating):
            raise ConfigError(f"{name} must be [x, y, z, roll, pitch, yaw] (m, rad): {what}; {axis} is {echo(item)}")
        number = float(item)
        if math.isnan(number) or (finite and not math.isfinite(number)):
            raise ConfigError(f"{name} must be [x, y, z, roll, pitch, yaw] (m, rad): {what}; {axis} is {number!r}")
        numbers.append(number)
    return tuple(numbers)


def _frozen(array: FloatArray) -> FloatArray:
    array.flags.writeable = False
    return array


@dataclass(frozen=True)
class ToolPoses:
    """Tool-frame poses in the work frame: positions ``(..., 3)`` (m), rotations ``(..., 3, 3)``."""

    positions: FloatArray
    rotations: FloatArray

    @cached_property
    def rpy(self) -> FloatArray:
        """``(..., 3)`` roll, pitch, yaw (rad), ``R = Rz(yaw) Ry(pitch) Rx(roll)``, pitch in [-π/2, π/2]."""
        return matrix_to_rpy(self.rotations)

    @cached_property
    def values(self) -> FloatArray:
        """``(..., 6)`` [x, y, z, roll, pitch, yaw] (m, rad), the components the soft limits bound."""
        return np.concatenate([self.positions, self.rpy], axis=-1)


@dataclass(frozen=True)
class Frames:
    """The work frame in fsp_base and the tool frame in fsp_platform, each ``[x, y, z, roll, pitch, yaw]``
    (m, rad); the tool's origin is the pivot. ``Frames()`` is the identity: fsp_base, and the platform origin."""

    work: tuple[float, ...] = _IDENTITY_POSE
    tool: tuple[float, ...] = _IDENTITY_POSE

    def __post_init__(self) -> None:
        object.__setattr__(self, "work", _six("frames.work", self.work, finite=True))
        object.__setattr__(self, "tool", _six("frames.tool", self.tool, finite=True))

    @classmethod
    def at_pivot(cls, pivot: ArrayLike, work: ArrayLike = _IDENTITY_POSE) -> Frames:
        """Frames whose tool frame is at ``pivot`` (m, fsp_platform) with the platform's axes: what
        ``motion.pivot`` alone means."""
        x, y, z = pivot_of(pivot).tolist()
        return cls(work=_six("frames.work", work, finite=True), tool=(x, y, z, 0.0, 0.0, 0.0))

    @cached_property
    def work_position(self) -> FloatArray:
        """(3,) the work frame's origin in fsp_base, m."""
        return _frozen(np.array(self.work[:3], dtype=np.float64))

    @cached_property
    def work_rotation(self) -> FloatArray:
        """(3, 3) the work frame's axes in fsp_base."""
        return _frozen(rpy_to_matrix(self.work[3:]))

    @cached_property
    def pivot(self) -> FloatArray:
        """(3,) the tool frame's origin in fsp_platform (m): the point the controller moves."""
        return _frozen(np.array(self.tool[:3], dtype=np.float64))

    @cached_property
    def tool_rotation(self) -> FloatArray:
        """(3, 3) the tool frame's axes in fsp_platform."""
        return _frozen(rpy_to_matrix(self.tool[3:]))

    @cached_property
    def tool_tilted(self) -> bool:
        """Whether the tool frame's axes differ from the platform's (else a tool pose's rotation is the
        pivot frame's)."""
        return any(self.tool[3:])

    @cached_property
    def work_is_base(self) -> bool:
        """Whether the work frame is fsp_base itself."""
        return not any(self.work)

    # -- targets ---------------------------------------------------------------------------------------
    def pivot_pose_of_work_target(self, position: ArrayLike, rotation: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """The pivot-frame pose in fsp_base ``(3,)``, ``(3, 3)`` (or batches ``(..., 3)``, ``(..., 3, 3)``) that puts
        the tool frame at ``(position, rotation)`` given in the work frame: ``(p_W + R_W q, R_W Q R_Tᵀ)``."""
        q = np.asarray(position, dtype=np.float64)
        target = np.asarray(rotation, dtype=np.float64)
        positions = self.work_position + np.einsum("ij,...j->...i", self.work_rotation, q)
        rotations = self.work_rotation @ target @ self.tool_rotation.T
        return np.asarray(positions, dtype=np.float64), np.asarray(rotations, dtype=np.float64)

    def pivot_pose_of_base_target(self, position: ArrayLike, rotation: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """The pivot-frame pose in fsp_base that puts the tool frame at ``(position, rotation)`` given in
        fsp_base: ``(q, Q R_Tᵀ)`` (the input itself when the tool's axes are the platform's)."""
        q = np.array(position, dtype=np.float64)
        target = np.asarray(rotation, dtype=np.float64)
        return q, np.asarray(target @ self.tool_rotation.T, dtype=np.float64)

    def pivot_pose_of_tool_offset(
        self,
        setpoint_position: ArrayLike,
        setpoint_rotation: ArrayLike,
        offset_position: ArrayLike,
        offset_rotation: ArrayLike,
    ) -> tuple[FloatArray, FloatArray]:
        """The pivot-frame pose in fsp_base after a relative move ``(d, D)`` given in the current tool frame
        (``d`` along the tool's axes, m; ``D`` a rotation about them) from the pivot-frame setpoint ``(s, S)``:
        the tool goes from ``(s, S R_T)`` to ``(s + S R_T d, S R_T D)``, so the pivot frame to
        ``(s + S R_T d, S R_T D R_Tᵀ)``."""
        s = np.asarray(setpoint_position, dtype=np.float64)
        tool = np.asarray(setpoint_rotation, dtype=np.float64) @ self.tool_rotation
        d = np.asarray(offset_position, dtype=np.float64)
        turn = np.asarray(offset_rotation, dtype=np.float64)
        positions = s + np.einsum("...ij,...j->...i", tool, d)
        return np.asarray(positions, dtype=np.float64), np.asarray(tool @ turn @ self.tool_rotation.T, dtype=np.float64)

    def axes_of(self, frame: TwistFrame, setpoint_rotation: ArrayLike) -> FloatArray:
        """(3, 3) the axes of ``frame`` ("base", "work" or "tool": the current tool frame, ``S R_T`` for the
        pivot-frame setpoint rotation ``S``) in fsp_base: a vector given in them is ``axes @ v`` in fsp_base."""
        if frame == "base":
            return np.eye(3)
        if frame == "work":
            return np.array(self.work_rotation)
        if frame == "tool":
            return np.asarray(np.asarray(setpoint_rotation, dtype=np.float64) @ self.tool_rotation, dtype=np.float64)
        raise ConfigError(f"a frame must be one of {TWIST_FRAMES}, got {echo(frame)}")

    def pivot_pose_of_target(self, frame: TwistFrame, position: ArrayLike, rotation: ArrayLike,
                             setpoint_position: ArrayLike, setpoint_rotation: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """The pivot-frame pose in fsp_base (or batches) of a tool-frame target given in ``frame``: absolute in
        fsp_base ("base") or the work frame ("work"), or relative to the pivot-frame setpoint in the current
        tool frame ("tool")."""
        if frame == "base":
            return self.pivot_pose_of_base_target(position, rotation)
        if frame == "work":
            return self.pivot_pose_of_work_target(position, rotation)
        if frame == "tool":
            return self.pivot_pose_of_tool_offset(setpoint_position, setpoint_rotation, position, rotation)
        raise ConfigError(f"a target's frame must be one of {TWIST_FRAMES}, got {echo(frame)}")

    # -- outputs -----------------------------------------------------------------------------------------
    def tool_pose_in_work(self, positions: ArrayLike, rotations: ArrayLike) -> ToolPoses:
        """Tool-frame poses in the work frame of pivot-frame poses in fsp_base (``(..., 3)``, ``(..., 3, 3)``,
        batched): ``(R_Wᵀ (p - p_W), R_Wᵀ R R_T)``, with their roll, pitch and yaw (:attr:`ToolPoses.rpy`)."""
        p = np.asarray(positions, dtype=np.float64)
        r = np.asarray(rotations, dtype=np.float64)
        if self.work_is_base and not self.tool_tilted:  # the identity (a control tick's usual case)
            return ToolPoses(np.array(p), np.array(r))
        in_work = np.einsum("...j,ji->...i", p - self.work_position, self.work_rotation)
        turned = self.work_rotation.T @ r @ self.tool_rotation
        return ToolPoses(np.asarray(in_work, dtype=np.float64), np.asarray(turned, dtype=np.float64))

    def tool_pose_in_base(self, positions: ArrayLike, rotations: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Tool-frame poses in fsp_base of pivot-frame poses in fsp_base (batched): ``(p, R R_T)``; the
        inverse of :meth:`pivot_pose_of_base_target`."""
        p = np.array(positions, dtype=np.float64)
        r = np.asarray(rotations, dtype=np.float64)
        return p, np.asarray(r @ self.tool_rotation, dtype=np.float64) if self.tool_tilted else np.array(r)

    def twist_in_base(
        self, frame: TwistFrame, linear: ArrayLike, angular: ArrayLike, setpoint_rotation: ArrayLike,
    ) -> tuple[FloatArray, FloatArray]:
        """A twist given in ``frame`` ("base", "work" or "tool": the current tool frame, whose axes are
        ``S R_T`` for the pivot-frame setpoint rotation ``S``) as the velocity of the tool origin (= the
        pivot point, m/s) and the angular velocity (rad/s), both in fsp_base axes (``(3,)`` each)."""
        v = np.array(linear, dtype=np.float64)
        w = np.array(angular, dtype=np.float64)
        if frame == "base":
            return v, w
        if frame == "work":
            axes = self.work_rotation
        elif frame == "tool":
            axes = np.asarray(setpoint_rotation, dtype=np.float64) @ self.tool_rotation
        else:
            raise ConfigError(f"a twist's frame must be one of {TWIST_FRAMES}, got {echo(frame)}")
        return np.asarray(axes @ v, dtype=np.float64), np.asarray(axes @ w, dtype=np.float64)


def resolve_tool(tool: object, pivot: object) -> tuple[float, ...]:
    """``frames.tool`` with ``motion.pivot``, the former name of its origin, kept as an alias: a non-zero
    ``motion.pivot`` is the tool's origin when ``frames.tool[0:3]`` is zero; both non-zero is a
    :class:`ConfigError` (one point, two names)."""
    values = _six("frames.tool", tool, finite=True)
    arm = pivot_of(pivot)
    if not np.any(arm):
        return values
    if any(values[:3]):
        raise ConfigError(
            f"motion.pivot {arm.tolist()} and frames.tool[0:3] {list(values[:3])} are both set: motion.pivot is the "
            "former name of frames.tool[0:3] (kept as an alias); set frames.tool alone, motion.pivot [0.0, 0.0, 0.0]"
        )
    return (*(float(v) for v in arm), *values[3:])


@dataclass(frozen=True)
class SoftLimits:
    """Bounds of the tool frame's pose in the work frame, ``[x, y, z, roll, pitch, yaw]`` (m, rad; ±inf: none).

    ``name`` is what a refusal calls them (``<name>.work_min``, ``<name>.work_max``): the parameters'
    prefix. Angle bounds are on the X-Y-Z angles, meaningful for small rotations (see the module).
    """

    work_min: tuple[float, ...] = (-math.inf,) * 6
    work_max: tuple[float, ...] = (math.inf,) * 6
    name: str = "limits"

    def __post_init__(self) -> None:
        low = _six(f"{self.name}.work_min", self.work_min, finite=False)
        high = _six(f"{self.name}.work_max", self.work_max, finite=False)
        for axis, unit, lower, upper in zip(AXES, UNITS, low, high, strict=True):
            if lower == math.inf or upper == -math.inf or not lower <= upper:
                raise ConfigError(
                    f"{self.name}: the {axis} range [{lower!r}, {upper!r}] {unit} is empty "
                    f"(work_min must be <= work_max, below +inf and above -inf respectively)"
                )
        object.__setattr__(self, "work_min", low)
        object.__setattr__(self, "work_max", high)

    @cached_property
    def active(self) -> bool:
        """Whether any bound is finite (no finite bound: nothing is ever refused)."""
        return any(math.isfinite(value) for value in (*self.work_min, *self.work_max))

    def widened_to(self, values: ArrayLike) -> SoftLimits:
        """These limits with each bound that ``values`` (``(6,)``, a tool pose in the work frame:
        :attr:`ToolPoses.values`) lies beyond moved out to it: what a path that starts there may keep to (it
        may go back inside, never further out); the limits themselves when ``values`` is inside."""
        given = np.asarray(values, dtype=np.float64).tolist()
        low = tuple(min(bound, value) for bound, value in zip(self.work_min, given, strict=True))
        high = tuple(max(bound, value) for bound, value in zip(self.work_max, given, strict=True))
        if low == self.work_min and high == self.work_max:
            return self
        return SoftLimits(low, high, self.name)


def _first_outside(frames: Frames, limits: SoftLimits, positions: ArrayLike,
                   rotations: ArrayLike) -> tuple[int, str] | None:
    """The index of the first pivot-frame pose whose tool frame leaves the soft limits, with what is outside
    ("z 0.006001000 m above limits.work_max 0.006000000 m (by 1e-06 m)"); None when every pose is inside."""
    poses = frames.tool_pose_in_work(positions, rotations)
    angles = any(math.isfinite(v) for v in (*limits.work_min[3:], *limits.work_max[3:]))
    values = np.atleast_2d(poses.values if angles else poses.positions)
    low = np.asarray(limits.work_min[: values.shape[-1]])
    high = np.asarray(limits.work_max[: values.shape[-1]])
    below, above = values < low, values > high
    outside = below | above
    rows = np.flatnonzero(np.any(outside, axis=1))
    if len(rows) == 0:
        return None
    index = int(rows[0])
    axis = int(np.flatnonzero(outside[index])[0])
    value = float(values[index, axis])
    side, bound, bound_name = (("below", float(low[axis]), "work_min") if below[index, axis]
                               else ("above", float(high[axis]), "work_max"))
    unit = UNITS[axis]
    return index, (f"{AXES[axis]} {value:.9f} {unit} {side} {limits.name}.{bound_name} {bound:.9f} {unit} "
                   f"(by {abs(value - bound):.3g} {unit})")


def first_violation(
    frames: Frames,
    limits: SoftLimits,
    times: ArrayLike,
    positions: ArrayLike,
    rotations: ArrayLike,
    duration: float | None = None,
) -> PathRefusal | None:
    """The first pivot-frame pose (``(N, 3)``, ``(N, 3, 3)`` in fsp_base at ``times`` ``(N,)`` s, increasing)
    whose tool frame leaves the soft limits in the work frame, as a refusal of category ``soft_limit``
    (no leg) naming the axis, the side and the bound; None when every pose is inside. ``duration``
    (s, default the last time) is the move's, for the reason."""
    if not limits.active:
        return None
    t = np.atleast_1d(np.asarray(times, dtype=np.float64))
    if len(t) == 0:
        return None
    found = _first_outside(frames, limits, positions, rotations)
    if found is None:
        return None
    index, what = found
    time = float(t[index])
    total = float(t[-1]) if duration is None else float(duration)
    return PathRefusal(time, "soft_limit", None,
                       f"soft limit: {what} at t = {time:.3f} s of {total:.3f} s along the move")


def pose_violation(frames: Frames, limits: SoftLimits, position: ArrayLike, rotation: ArrayLike) -> str | None:
    """Why one pivot-frame pose (``(3,)`` m, ``(3, 3)``, fsp_base) puts the tool frame outside the soft
    limits ("soft limit: z ... above limits.work_max ..."), or None when it is inside."""
    if not limits.active:
        return None
    found = _first_outside(frames, limits, np.asarray(position, dtype=np.float64)[None],
                           np.asarray(rotation, dtype=np.float64)[None])
    return None if found is None else f"soft limit: {found[1]}"


@dataclass(frozen=True)
class WorkspaceLimits:
    """Frames and the soft limits of the tool frame in the work frame: what :func:`~fsp_ros.core.motion.check_path`
    takes as its ``workspace`` (a :class:`~fsp_ros.core.motion.PoseLimits`)."""

    frames: Frames
    limits: SoftLimits

    def first_violation(self, times: FloatArray, positions: FloatArray, rotations: FloatArray,
                        duration: float | None = None) -> PathRefusal | None:
        """:func:`first_violation` of these frames and limits."""
        return first_violation(self.frames, self.limits, times, positions, rotations, duration)
