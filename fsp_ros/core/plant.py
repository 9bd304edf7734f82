"""The platform the load simulator stands for: where commanded leg lengths really take it.

A leg commanded to ``L`` (m) is shortened by the compression of its PZT stack under the axial force
it carries, so the platform settles at the pose ``x`` whose geometric lengths satisfy
``ℓ(x) = L - δ(x, w)``, with ``δ = f / k`` the compression under the true external wrench ``w``
(gravity of the rated load plus the disturbance) at that pose. The solution is a forward-kinematics
problem for the lengths ``L - δ``; it is found by iterating ``x ← x - J_ℓ(x)⁻¹ (ℓ(x) + δ(x) - L)``
from a forward solve of ``L - δ_guess`` (or from the given pose). ``δ`` depends on ``x`` only
weakly (through the leg directions), so this is Newton's method on the lengths with the coupling
contracting by about ``δ / ℓ`` (~1e-7) per step: two or three steps from a warm start.

:class:`Plant` is that platform when it is not the controller's model (:class:`PlantMismatch`):

- each stack's true stiffness ``k_i = s_i k`` and the true payload ``m + Δm`` at ``c + Δc``;
- the stack's free extension from its drive voltage through hysteresis
  (:mod:`fsp_ros.core.hysteresis`), not the share of ``L`` that was asked of it: a command is the
  pair ``(L, V)``, its coarse share ``L - n d33 V`` is set exactly and the stack adds
  ``e = H(V, history)``, so the free (unloaded) length is ``u = L - n d33 V + e`` and the platform
  settles where ``ℓ_i(x) = u_i - f_i(x) / k_i``. Without hysteresis ``e = n d33 V`` and ``u = L``
  whatever the voltage, which is also what is assumed while no voltage has been given (the stack
  delivers exactly what was asked, the plant of the paper);
- a first-order lag of each leg to its command (time constant ``τ``): the coarse share and the drive
  voltage both follow their targets as ``y ← y* + (y - y*) e^{-Δt/τ}``, the exact solution for a
  command held over ``Δt``, so the plant can be advanced to any instant without a fixed step; the
  hysteresis sees the lagging voltage, monotone between two commands, which its rate independence
  makes exact too. The legs start at the first command;
- a sensor that adds Gaussian noise, quantises to its resolution and delivers after a latency
  (:class:`DelayLine`). Under such a sensor the equilibrium is solved to a thousandth of its noise
  or quantum, which no reading can tell (one Newton step from the linear prediction, mostly);
  with an ideal sensor to round-off.

The motion is quasi-static: the platform is in elastic equilibrium with its load at every instant.
With every mismatch at its default the plant is the model and :func:`reach` of ``L`` exactly.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

import numpy as np
from numpy.typing import ArrayLike

from fsp_ros.core.errors import ConfigError, PoseError
from fsp_ros.core.forward import DEFAULT_TOLERANCE, solve_forward
from fsp_ros.core.hysteresis import HysteresisShape, StackHysteresis
from fsp_ros.core.kinematics import (
    BoolArray,
    axial_forces,
    gravity_wrench,
    pose_forces,
    pose_statics,
    pose_wrench,
    statics_jacobian,
)
from fsp_ros.core.one_pose import Rows, Vector, all_finite, max_abs, rpy_rows, solve
from fsp_ros.core.platform import Platform
from fsp_ros.core.rotations import FloatArray, rpy_rate_matrix, rpy_to_matrix

#: Newton steps on the elastic equilibrium before giving up.
MAX_PLANT_ITERATIONS = 8
#: Residual (m) below which another step cannot improve a float64 leg length (~0.3 m) any more.
ROUND_OFF = 2e-16
#: The equilibrium under a noisy or quantising sensor is solved to this fraction of its noise or quantum.
SENSOR_BLUR_FRACTION = 1e-3
#: Prefix of the load simulator's mismatch parameters (``plant.stiffness_scale`` ...).
PLANT_PREFIX = "plant."

Item = TypeVar("Item")


@dataclass(frozen=True)
class PlantState:
    """Where ``N`` commands took the platform (SI units)."""

    poses: FloatArray  # (N, 6) reached [x, y, z, roll, pitch, yaw], m / rad
    lengths: FloatArray  # (N, 6) reached geometric leg lengths ℓ(x), m
    compression: FloatArray  # (N, 6) PZT compression δ at the reached pose, m
    forces: FloatArray  # (N, 6) axial leg forces there, compression positive, N
    residual: FloatArray  # (N,) max_i |ℓ_i(x) + δ_i(x) - L_i|, m
    jacobian: FloatArray  # (N, 6, 6) pose Jacobian dℓ/dx where the residual was last evaluated
    converged: BoolArray  # (N,) residual within tolerance, legs inside the stroke
    reasons: tuple[str, ...]  # (N,) why a pose did not converge ("" where it did)


def reach(
    platform: Platform,
    commanded_lengths: ArrayLike,
    disturbance: ArrayLike | None = None,
    initial: ArrayLike | None = None,
    compression: ArrayLike | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
    stiffness: ArrayLike | None = None,
    exact: bool = True,
) -> PlantState:
    """Reached poses for commanded lengths ``(N, 6)`` or ``(6,)`` (m) under a disturbance wrench.

    ``disturbance`` ``(6,)`` or ``(N, 6)`` (N, N·m, fsp_base axes, about the platform origin) adds
    to gravity. ``initial`` (a pose ``(6,)`` or ``(N, 6)`` close to the answer, e.g. the last one
    reached) starts the iteration directly; without it a forward solve of the commanded lengths less
    ``compression`` (``(6,)`` or ``(N, 6)`` m, default 0) starts it. ``stiffness`` ``(6,)`` (N/m)
    is each stack's true stiffness, default the platform's ``k`` for all; the payload is the
    platform's (pass the true one, :meth:`Platform.replace`). With ``exact`` the iteration goes on to
    round-off; without, it stops as soon as the residual is within ``tolerance``. One command
    with a finite ``initial`` iterates on floats (:func:`_reach_one`), the steps of
    :func:`reach_batch` term by term; everything else is :func:`reach_batch`.
    """
    one = _reach_one(platform, commanded_lengths, disturbance, initial, tolerance, stiffness, exact)
    if one is not None:
        return one
    return reach_batch(platform, commanded_lengths, disturbance, initial, compression, tolerance, stiffness, exact)


def reach_batch(
    platform: Platform,
    commanded_lengths: ArrayLike,
    disturbance: ArrayLike | None = None,
    initial: ArrayLike | None = None,
    compression: ArrayLike | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
    stiffness: ArrayLike | None = None,
    exact: bool = True,
) -> PlantState:
    """:func:`reach` vectorised over the batch whatever its size: the reference of its one-pose path."""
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
        lengths, jacobian, forces = _loaded_legs(platform, poses, disturbance)
        squeezed = forces / (platform.stiffness if stiffness is None else np.asarray(stiffness, dtype=np.float64))
        error = lengths + squeezed - commanded
        residual = np.max(np.abs(error), axis=1)
        # beyond the tolerance, keep stepping while it still helps: the result is exact to round-off
        active = np.isfinite(residual) & (residual > ROUND_OFF) & ((residual > tolerance) | (exact & (residual < previous)))
        previous = residual
        if not np.any(active):
            break
        try:
            if count == 1:  # one pose: numpy's 2-D solve costs less than its batched one
                poses[0] -= np.linalg.solve(jacobian[0], error[0])
            else:
                poses[active] -= np.linalg.solve(jacobian[active], error[active][..., None])[..., 0]
        except np.linalg.LinAlgError:
            break
    return _state(platform, poses, lengths, squeezed, forces, residual, jacobian, tolerance, reasons)


def _state(
    platform: Platform,
    poses: FloatArray,
    lengths: FloatArray,
    squeezed: FloatArray,
    forces: FloatArray,
    residual: FloatArray,
    jacobian: FloatArray,
    tolerance: float,
    reasons: list[str],
) -> PlantState:
    """The :class:`PlantState` of the last iterate, with its convergence and the reasons it failed."""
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
        compression=squeezed,
        forces=forces,
        residual=residual,
        jacobian=jacobian,
        converged=converged,
        reasons=tuple(reasons),
    )


def _reach_one(
    platform: Platform,
    commanded_lengths: ArrayLike,
    disturbance: ArrayLike | None,
    initial: ArrayLike | None,
    tolerance: float,
    stiffness: ArrayLike | None,
    exact: bool,
) -> PlantState | None:
    """:func:`reach_batch` of one command ``(6,)`` or ``(1, 6)`` from a finite ``initial`` pose, on floats;
    None for a batch, no or a non-finite start, or a zero leg or a non-finite step on the way."""
    commanded = np.asarray(commanded_lengths, dtype=np.float64)
    if initial is None or commanded.shape not in ((6,), (1, 6)):
        return None
    start = np.asarray(initial, dtype=np.float64)
    extra = None if disturbance is None else np.asarray(disturbance, dtype=np.float64)
    scale = None if stiffness is None else np.asarray(stiffness, dtype=np.float64)
    if (start.shape not in ((6,), (1, 6)) or (extra is not None and extra.shape not in ((6,), (1, 6)))
            or (scale is not None and scale.shape != (6,))):
        return None
    pose = start.ravel().tolist()
    if not all_finite(pose):
        return None
    target = commanded.ravel().tolist()
    load = None if extra is None else extra.ravel().tolist()
    stiffnesses = [platform.stiffness] * 6 if scale is None else scale.tolist()
    previous = math.inf
    for _ in range(MAX_PLANT_ITERATIONS + 1):
        legs = _loaded_legs_one(platform, pose, load)
        if legs is None:
            return None
        lengths, jacobian, forces = legs
        squeezed = [force / k for force, k in zip(forces, stiffnesses, strict=True)]
        error = [length + squeeze - value for length, squeeze, value in zip(lengths, squeezed, target, strict=True)]
        residual = max_abs(error)
        active = (math.isfinite(residual) and residual > ROUND_OFF
                  and (residual > tolerance or (exact and residual < previous)))
        previous = residual
        if not active:
            break
        try:
            step = solve(jacobian, error)
        except np.linalg.LinAlgError:
            break
        pose = [value - delta for value, delta in zip(pose, step, strict=True)]
        if not all_finite(pose):
            return None
    arrays = (np.array([pose]), np.array([lengths]), np.array([squeezed]), np.array([forces]), np.array([residual]),
              np.array([jacobian]))
    low, high = platform.min_length, platform.max_length
    if residual <= tolerance and all(low <= length <= high for length in lengths):  # _state's converged, no reasons
        return PlantState(*arrays, converged=np.ones(1, dtype=bool), reasons=("",))
    return _state(platform, *arrays, tolerance, [""])


def _loaded_legs_one(platform: Platform, pose: Vector, load: Vector | None) -> tuple[Vector, Rows, Vector] | None:
    """:func:`_loaded_legs` of one pose on floats; None where a leg has zero length."""
    rotation = rpy_rows(pose[3], pose[4], pose[5])
    statics = pose_statics(platform, pose[:3], rotation)
    if statics is None:
        return None
    _, lengths, _, rows = statics
    forces = pose_forces(np.array(rows), pose_wrench(platform, rotation, load)).tolist()
    pitch, yaw = pose[4], pose[5]
    cp, cy, sp, sy = math.cos(pitch), math.cos(yaw), math.sin(pitch), math.sin(yaw)
    e00, e10, e20 = cy * cp, sy * cp, -sp
    jacobian = [row[:3] + [row[3] * e00 + row[4] * e10 + row[5] * e20, row[3] * -sy + row[4] * cy, row[5]]
                for row in rows]
    return lengths, jacobian, forces


def _loaded_legs(
    platform: Platform, poses: FloatArray, disturbance: ArrayLike | None
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Geometric lengths ``(N, 6)`` (m), pose Jacobian ``dℓ/dx`` ``(N, 6, 6)`` and axial forces ``(N, 6)``
    (N, NaN where the legs cannot carry the load) at poses ``(N, 6)`` under gravity plus ``disturbance``.

    One leg geometry serves both: the pose Jacobian is the statics Jacobian with its moment columns
    turned from angular velocity to angle rates, ``[u_iᵀ, ((R b_i) × u_i)ᵀ E(rpy)]``.
    """
    rotations = rpy_to_matrix(poses[:, 3:])
    statics, lengths, _ = statics_jacobian(platform, poses[:, :3], rotations)
    wrench = gravity_wrench(platform, rotations)
    if disturbance is not None:
        extra = np.asarray(disturbance, dtype=np.float64)
        if extra.shape[-1:] != (6,):
            raise PoseError(f"disturbance must be (..., 6) [Fx, Fy, Fz, Mx, My, Mz], got {extra.shape}")
        wrench = wrench + extra
    try:
        # one pose through the 2-D solve, which costs less than the batched one
        forces = axial_forces(statics[0], wrench[0])[None] if len(poses) == 1 else axial_forces(statics, wrench)
    except np.linalg.LinAlgError:
        forces = np.full(lengths.shape, np.nan)
    jacobian = statics.copy()
    jacobian[..., 3:] = np.matmul(statics[..., 3:], rpy_rate_matrix(poses[:, 3:]))
    return lengths, jacobian, forces


def feedback_lengths(
    state: PlantState, noise_std: float = 0.0, rng: np.random.Generator | None = None, resolution: float = 0.0
) -> FloatArray:
    """What the leg length sensors read ``(N, 6)`` (m): reached lengths plus Gaussian noise of
    ``noise_std`` (m), rounded to the nearest multiple of ``resolution`` (m) unless it is 0."""
    measured = state.lengths.copy()
    if noise_std != 0.0:
        generator = rng if rng is not None else np.random.default_rng()
        measured = measured + generator.normal(0.0, noise_std, size=measured.shape)
    if resolution != 0.0:
        measured = resolution * np.round(measured / resolution)
    return measured


@dataclass(frozen=True)
class PlantMismatch:
    """How the plant differs from the controller's model; every field at its default: not at all."""

    stiffness_scale: tuple[float, ...] = (1.0,) * 6  # true stack stiffness / model's, per leg
    mass_offset: float = 0.0  # kg, true payload mass minus the configured one
    com_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m, true CoM minus configured, fsp_platform
    hysteresis: HysteresisShape = field(default_factory=HysteresisShape)
    actuator_time_constant: float = 0.0  # s, first-order lag of each leg to its command
    feedback_latency: float = 0.0  # s, from the sensor's sample to its delivery
    noise_std: float = 0.0  # m, Gaussian sensor noise
    sensor_resolution: float = 0.0  # m, quantum of the sensor's output (0: not quantised)

    def __post_init__(self) -> None:
        scale = _reals(PLANT_PREFIX + "stiffness_scale", self.stiffness_scale, 6)
        if not np.all(scale > 0.0):
            raise ConfigError(f"{PLANT_PREFIX}stiffness_scale must be > 0 for every leg, got {scale.tolist()}")
        object.__setattr__(self, "stiffness_scale", tuple(scale.tolist()))
        object.__setattr__(self, "com_offset", tuple(_reals(PLANT_PREFIX + "com_offset", self.com_offset, 3).tolist()))
        object.__setattr__(self, "mass_offset", float(_reals(PLANT_PREFIX + "mass_offset", [self.mass_offset], 1)[0]))
        for name in ("actuator_time_constant", "feedback_latency", "noise_std", "sensor_resolution"):
            parameter = name if name == "noise_std" else PLANT_PREFIX + name
            value = float(_reals(parameter, [getattr(self, name)], 1)[0])
            if value < 0.0:
                raise ConfigError(f"{parameter} must be >= 0, got {value!r}")
            object.__setattr__(self, name, value)

    @classmethod
    def from_parameters(cls, parameters: Mapping[str, Any]) -> PlantMismatch:
        """From flat dotted parameters ``plant.<field>``, ``plant.hysteresis.<field>`` and ``noise_std``."""
        prefix = PLANT_PREFIX
        values = {
            name: parameters[prefix + name]
            for name in ("stiffness_scale", "mass_offset", "com_offset", "actuator_time_constant",
                         "feedback_latency", "sensor_resolution")
            if prefix + name in parameters
        }
        if "noise_std" in parameters:
            values["noise_std"] = parameters["noise_std"]
        shape = {
            name: parameters[f"{prefix}hysteresis.{name}"]
            for name in ("fraction", "operators", "threshold_span")
            if f"{prefix}hysteresis.{name}" in parameters
        }
        return cls(**values, hysteresis=HysteresisShape(**shape))

    @property
    def dynamic(self) -> bool:
        """True when the legs lag or the sensor delays: no sample can answer a command at once."""
        return self.actuator_time_constant > 0.0 or self.feedback_latency > 0.0

    def active(self) -> dict[str, str]:
        """Every mismatch that is not at its default, by parameter name (unit last: ``mass_offset_kg``), with its value."""
        default = PlantMismatch()
        found: dict[str, str] = {}
        if self.stiffness_scale != default.stiffness_scale:
            found["stiffness_scale"] = " ".join(f"{value:.4g}" for value in self.stiffness_scale)
        if self.mass_offset != 0.0:
            found["mass_offset_kg"] = f"{self.mass_offset:.6g}"
        if self.com_offset != default.com_offset:
            found["com_offset_m"] = " ".join(f"{value:.6g}" for value in self.com_offset)
        if self.hysteresis.enabled:
            shape = self.hysteresis
            found["hysteresis"] = (
                f"fraction {shape.fraction:.4g} of the free stroke, {shape.operators} operators up to "
                f"{shape.threshold_span:.4g} of the voltage range"
            )
        for name, unit in (("actuator_time_constant", "s"), ("feedback_latency", "s"), ("noise_std", "m"),
                           ("sensor_resolution", "m")):
            if getattr(self, name) != 0.0:
                found[f"{name}_{unit}"] = f"{getattr(self, name):.6g}"
        return found


class DelayLine(Generic[Item]):
    """Samples held for ``latency`` (s): each is released at its sampling time plus the latency."""

    def __init__(self, latency: float) -> None:
        self.latency = latency
        self.queue: deque[tuple[float, Item]] = deque()

    def push(self, sampled_at: float, item: Item) -> None:
        """Hold ``item`` sampled at ``sampled_at`` (s); samples must come in time order."""
        self.queue.append((sampled_at, item))

    def clear(self) -> None:
        """Drop every held sample."""
        self.queue.clear()

    def due(self, now: float) -> list[tuple[float, Item]]:
        """The held samples whose delivery time has come at ``now`` (s), oldest first, with their sampling time."""
        released = []
        while self.queue and self.queue[0][0] + self.latency <= now:
            released.append(self.queue.popleft())
        return released


class Plant:
    """The platform with its mismatch: commands in, reached poses and sensor readings out (SI units).

    Call :meth:`command` for each new command, :meth:`advance` to a later instant of the plant's
    clock (s), :meth:`settle` for the equilibrium there under the disturbance of that instant, and
    :meth:`measure` for what the sensor reads of it.
    """

    def __init__(self, model: Platform, mismatch: PlantMismatch) -> None:
        self.model = model
        self.mismatch = mismatch
        self.true_platform = model.replace(
            mass=model.mass + mismatch.mass_offset, com=model.com + np.asarray(mismatch.com_offset)
        )
        self.stiffness = model.stiffness * np.asarray(mismatch.stiffness_scale)  # (6,) N/m
        # the model's own k where the scale is 1, so that the default plant is the model to the last bit
        self._stiffness = None if mismatch.stiffness_scale == (1.0,) * 6 else self.stiffness
        # a sensor with noise or a quantum cannot tell the equilibrium closer than a fraction of it
        blur = max(mismatch.noise_std, mismatch.sensor_resolution) * SENSOR_BLUR_FRACTION
        self._exact = blur == 0.0
        self._tolerance = DEFAULT_TOLERANCE if self._exact else min(blur, DEFAULT_TOLERANCE)  # m
        self.stack = StackHysteresis(mismatch.hysteresis, model.stroke_per_volt, model.min_voltage, model.max_voltage)
        self.time: float | None = None  # s, the instant the state below belongs to
        self.command_lengths: FloatArray | None = None  # (6,) L of the command in force, m
        self.command_voltages: FloatArray | None = None  # (6,) its V, or None when none was given
        self._coarse_target = np.zeros(6)  # m, what the coarse share (the whole L without a voltage) heads for
        self._coarse = np.zeros(6)  # m, where it is
        self._voltage_target: FloatArray | None = None  # V, only with hysteresis
        self._voltage = np.zeros(6)  # V, the lagging drive voltage
        self._extension = np.zeros(6)  # m, the stack's free extension at that voltage
        self.reached: PlantState | None = None  # the last equilibrium that converged
        self._reached_free = np.zeros(6)  # m, the free lengths it was found for

    def command(self, lengths: ArrayLike, voltages: ArrayLike | None, time: float) -> None:
        """A new command at ``time`` (s): lengths ``L`` ``(6,)`` (m), drive voltages ``(6,)`` (V) or None."""
        self.command_lengths = np.asarray(lengths, dtype=np.float64).copy()
        self.command_voltages = None if voltages is None else np.asarray(voltages, dtype=np.float64).copy()
        first = self.time is None
        if not first:
            self.advance(time)
        self.time = time
        if self.command_voltages is None or not self.mismatch.hysteresis.enabled:
            self._coarse_target = self.command_lengths
            if self._voltage_target is not None:  # the stack's share returns to the coarse one: keep u
                self._coarse = self._coarse + self._extension
                self._voltage_target = None
        else:
            self._coarse_target = self.command_lengths - self.model.stroke_per_volt * self.command_voltages
            if self._voltage_target is None:  # the stack joins at rest: keep u continuous
                self._voltage = np.full(6, self.model.min_voltage)
                self._extension = self.stack.extension(self._voltage)
                self._coarse = self._coarse - self._extension
            self._voltage_target = self.command_voltages
        if first or self.mismatch.actuator_time_constant == 0.0:
            self._settle_actuators(0.0)

    def note_voltages(self, voltages: ArrayLike) -> None:
        """The drive voltages ``(6,)`` (V) of the command in force, arrived after it acted.

        Without hysteresis the stacks' extension does not depend on them, so the legs do not move;
        they only tell the command's coarse share, and so its intended pose.
        """
        if self.command_lengths is not None and not self.mismatch.hysteresis.enabled:
            self.command_voltages = np.asarray(voltages, dtype=np.float64).copy()

    def take_over(self, previous: Plant, time: float) -> None:
        """Start where ``previous`` left off: its last equilibrium, and its command acting fully at ``time`` (s)."""
        self.reached = previous.reached
        self._reached_free = previous._reached_free
        if previous.command_lengths is not None:
            self.command(previous.command_lengths, previous.command_voltages, time)

    def advance(self, time: float) -> None:
        """Let the legs follow their command up to ``time`` (s); an earlier time changes nothing."""
        if self.time is None or time <= self.time:
            return
        tau = self.mismatch.actuator_time_constant
        self._settle_actuators(0.0 if tau == 0.0 else float(np.exp(-(time - self.time) / tau)))
        self.time = time

    def restart_clock(self, time: float) -> None:
        """The plant's clock starts again at ``time`` (s), e.g. earlier after the node clock jumped back:
        the legs stay where they are and follow their command on from there."""
        if self.time is not None:
            self.time = time

    def _settle_actuators(self, remaining: float) -> None:
        """Move the coarse share and the voltage to ``remaining`` of their distance from the targets."""
        self._coarse = self._coarse_target + (self._coarse - self._coarse_target) * remaining
        if remaining == 0.0:
            self._coarse = self._coarse_target.copy()
        if self._voltage_target is not None:
            self._voltage = self._voltage_target + (self._voltage - self._voltage_target) * remaining
            self._extension = self.stack.extension(self._voltage)

    def free_lengths(self) -> FloatArray:
        """Each leg's length without load ``u`` ``(6,)`` (m): coarse share plus the stack's free extension."""
        if self._voltage_target is None:
            return self._coarse.copy()
        return self._coarse + self._extension

    def drive_voltages(self) -> FloatArray | None:
        """The stacks' (lagging) drive voltages ``(6,)`` (V), None while the voltage plays no part."""
        return None if self._voltage_target is None else self._voltage.copy()

    def settle(self, disturbance: ArrayLike) -> PlantState:
        """The equilibrium now under the true payload plus ``disturbance`` ``(6,)`` (N, N·m, fsp_base)."""
        free = self.free_lengths()
        initial = None
        if self.reached is not None:  # a linear step from the last equilibrium: one Newton step fewer
            moved = free - self._reached_free
            try:
                initial = self.reached.poses[0] + np.linalg.solve(self.reached.jacobian[0], moved)
            except np.linalg.LinAlgError:
                initial = self.reached.poses[0]
        state = reach(
            self.true_platform, free, disturbance, initial=initial, stiffness=self._stiffness,
            tolerance=self._tolerance, exact=self._exact,
        )
        if state.converged[0]:
            self.reached = state
            self._reached_free = free
        return state

    def measure(self, state: PlantState, rng: np.random.Generator) -> FloatArray:
        """What the sensor reads of ``state`` ``(6,)`` (m): noise, then quantisation."""
        measured = feedback_lengths(state, self.mismatch.noise_std, rng, self.mismatch.sensor_resolution)
        return np.asarray(measured[0], dtype=np.float64)

    def intended_pose(self, disturbance: ArrayLike) -> FloatArray | None:
        """The pose ``(6,)`` the command in force means, None before the first command.

        With a voltage it is the pose whose geometric lengths are the coarse share ``L - n d33 V``
        (the PZT share is there to cancel the compression: for ik_node's commands this is the
        setpoint, feedback correction or not); without one, the pose the model (configured
        stiffness and payload, ideal stack) reaches for ``L`` under ``disturbance``.
        """
        if self.command_lengths is None:
            return None
        initial = None if self.reached is None else self.reached.poses[0]
        if self.command_voltages is None:
            poses = reach(self.model, self.command_lengths, disturbance, initial=initial).poses
        else:
            coarse = self.command_lengths - self.model.stroke_per_volt * self.command_voltages
            poses = solve_forward(self.model, coarse, method="newton", initial=initial).poses
        return np.asarray(poses[0], dtype=np.float64)


def pose_error(reached: ArrayLike, intended: ArrayLike) -> tuple[float, float]:
    """Position error ‖Δp‖ (m) and orientation error (rad, angle of ``R_intendedᵀ R_reached``)."""
    a = np.asarray(reached, dtype=np.float64)
    b = np.asarray(intended, dtype=np.float64)
    relative = rpy_to_matrix(b[3:]).T @ rpy_to_matrix(a[3:])
    skew = np.array([relative[2, 1] - relative[1, 2], relative[0, 2] - relative[2, 0], relative[1, 0] - relative[0, 1]])
    angle = float(np.arctan2(0.5 * np.linalg.norm(skew), (np.trace(relative) - 1.0) / 2.0))
    return float(np.linalg.norm(a[:3] - b[:3])), angle


def _reals(name: str, value: Any, count: int) -> FloatArray:
    """``value`` as ``count`` finite floats, or a ConfigError naming ``name``."""
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != count:
        raise ConfigError(f"{name} must be {count} number(s), got {value!r}")
    if any(isinstance(item, bool) or not isinstance(item, (int, float, np.integer, np.floating)) for item in value):
        raise ConfigError(f"{name} must be numbers, got {value!r}")
    array = np.asarray(value, dtype=np.float64)
    if not np.all(np.isfinite(array)):
        raise ConfigError(f"{name} must be finite, got {array.tolist()}")
    return array
