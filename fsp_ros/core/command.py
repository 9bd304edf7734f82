"""The one judge of leg commands: inverse solutions in, per pose the command to send or why not.

ik_node publishes what :func:`judge` returns and ``python -m fsp_ros ik`` prints it, so both give
the same verdict with the same reason. The checks, in order, each refusing the pose outright:

1. ``singular``: the statics Jacobian's condition number exceeds ``max_condition``
   (:data:`~fsp_ros.core.kinematics.MAX_CONDITION_NUMBER` by default);
2. ``load``: the leg forces are not finite under the external wrench;
3. ``stroke``: a commanded length is outside ``[L_min, L_max]`` (``load`` when the PZT share
   alone is longer than the whole stroke: no pose could carry that load);
4. ``saturation``: a leg's force exceeds ``F_max`` or (when compensating) its drive voltage
   leaves ``[V_min, V_max]``. Under the ``reject`` policy the pose is refused; under ``clamp``
   the voltages are clipped, the PZT share and the commanded lengths follow, and the command
   carries the reason it was clamped.

A per-leg ``correction`` (m, from feedback) adds to the PZT share ``δ`` of a compensated command,
so its voltage, its saturation and its stroke include it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from fsp_ros.core.errors import ConfigError
from fsp_ros.core.kinematics import MAX_CONDITION_NUMBER, InverseSolution, condition_number
from fsp_ros.core.one_pose import Vector
from fsp_ros.core.platform import Platform
from fsp_ros.core.rotations import FloatArray

#: What a command whose voltage or force exceeds a limit becomes.
SATURATION_POLICIES = ("reject", "clamp")
#: Refusal categories, in the order they are checked.
REFUSALS = ("singular", "load", "stroke", "saturation")


@dataclass(frozen=True)
class CommandPolicy:
    """How commands are judged: compensation, the saturation policy and the singularity limit."""

    compensate: bool = True
    saturation_policy: str = "reject"
    max_condition: float = MAX_CONDITION_NUMBER  # dimensionless (m-based Jacobian)

    def __post_init__(self) -> None:
        if self.saturation_policy not in SATURATION_POLICIES:
            raise ConfigError(f"saturation_policy must be one of {SATURATION_POLICIES}, got {self.saturation_policy!r}")
        if isinstance(self.max_condition, bool) or not isinstance(self.max_condition, int | float) or not (
            self.max_condition >= 1.0
        ):
            raise ConfigError(f"max_condition_number must be a number >= 1, got {self.max_condition!r}")

    @property
    def clamp(self) -> bool:
        """Saturated commands are clamped and sent (True) or refused (False)."""
        return self.saturation_policy == "clamp"


@dataclass(frozen=True)
class Command:
    """The command for one pose (SI units, one value per leg)."""

    lengths: FloatArray  # (6,) commanded length L = ℓ + PZT share, m
    geometric_lengths: FloatArray  # (6,) ℓ, m
    forces: FloatArray  # (6,) axial force, compression positive, N
    compression: FloatArray  # (6,) PZT share: model compression δ plus the correction, m (0 uncompensated)
    voltages: FloatArray  # (6,) drive voltage, V (0 uncompensated)
    condition: float  # condition number of the statics Jacobian
    clamped: str  # why the voltages were clamped; "" when they were not


@dataclass(frozen=True)
class Refusal:
    """Why a pose gets no command."""

    category: str  # one of REFUSALS
    reason: str
    leg: int | None = None  # 0-based leg that fails, where one does


Verdict = Command | Refusal


def _legs(values: Vector | FloatArray) -> str:
    return " ".join(f"{v:.3g}" for v in values)


def _metres(value: float) -> str:
    """A length for a reason: µm resolution where that is short, three digits where it is absurd."""
    return f"{value:.6f}" if abs(value) < 1e3 else f"{value:.3g}"


def _singular(kappa: float, policy: CommandPolicy) -> Refusal:
    return Refusal(
        "singular", f"pose too close to a singularity: condition number {kappa:.4g} > {policy.max_condition:g}"
    )


def _unloadable(wrench: Vector | FloatArray) -> Refusal:
    return Refusal(
        "load",
        "the leg forces are not finite under the external wrench (gravity plus load) "
        f"[{_legs(wrench)}]: the load is out of range",
    )


def _off_stroke(platform: Platform, leg: int, share: float, length: float, wrench: Vector | FloatArray) -> Refusal:
    """The refusal of a pose whose leg ``leg`` leaves the stroke: the load's when its PZT share alone
    (m) is longer than the whole stroke (no pose could take it), the stroke's otherwise."""
    if not abs(share) <= platform.max_length - platform.min_length:
        return Refusal(
            "load",
            f"leg {leg + 1}'s PZT share would be {_metres(share)} m under the external wrench "
            f"[{_legs(wrench)}], more than the whole stroke: the load is out of range",
            leg,
        )
    return Refusal(
        "stroke",
        f"leg {leg + 1} would need {_metres(length)} m, outside the stroke "
        f"[{platform.min_length}, {platform.max_length}] m",
        leg,
    )


def _saturation(platform: Platform, leg: int, voltage: float, force: float) -> str:
    return (
        f"leg {leg + 1} needs {voltage:.5g} V / {force:.5g} N, "
        f"limits [{platform.min_voltage:.5g}, {platform.max_voltage:.5g}] V / {platform.max_force:.5g} N"
    )


def _clamped_off_stroke(platform: Platform, leg: int, length: float, reason: str) -> Refusal:
    return Refusal(
        "stroke",
        f"leg {leg + 1} would need {_metres(length)} m once clamped ({reason}), outside "
        f"the stroke [{platform.min_length}, {platform.max_length}] m",
        leg,
    )


def judge(
    platform: Platform,
    solution: InverseSolution,
    policy: CommandPolicy,
    correction: ArrayLike | None = None,
) -> list[Verdict]:
    """The verdict for each pose of a batch ``solution`` (``N`` poses) under ``policy``.

    ``correction`` ``(6,)`` or ``(N, 6)`` (m) adds to the PZT share of compensated commands. One
    pose is judged on floats (:func:`_judge_one`), with the checks, formulas and reasons of
    :func:`judge_batch`, which judges every other batch.
    """
    if solution.lengths.size == 6 and (correction is None or np.size(correction) == 6):
        return [_judge_one(platform, solution, policy, correction)]
    return judge_batch(platform, solution, policy, correction)


def _judge_one(
    platform: Platform, solution: InverseSolution, policy: CommandPolicy, correction: ArrayLike | None
) -> Verdict:
    """The verdict of a one-pose ``solution``: :func:`judge_batch`'s, computed on floats."""
    values = np.linalg.svd(solution.jacobian.reshape(6, 6), compute_uv=False).tolist()
    kappa = values[0] / values[-1] if values[-1] != 0.0 else math.inf
    if not kappa <= policy.max_condition:
        return _singular(kappa if math.isfinite(kappa) else math.inf, policy)
    forces = solution.forces.reshape(6).tolist()
    if not all(map(math.isfinite, forces)):
        return _unloadable(solution.external_wrench.reshape(6).tolist())
    lengths = solution.lengths.reshape(6).tolist()
    if policy.compensate:
        share = solution.compression.reshape(6).tolist()
        if correction is not None:
            share = [s + c for s, c in zip(share, np.asarray(correction, dtype=np.float64).reshape(6).tolist(), strict=True)]
    else:
        share = [0.0] * 6
    spv, low, high = platform.stroke_per_volt, platform.min_length, platform.max_length
    voltages = [s / spv for s in share]
    commanded = [length + s for length, s in zip(lengths, share, strict=True)]
    # np.minimum's NaN, and argmin's choice of the first NaN leg, as judge_batch takes them
    room = [-math.inf if math.isnan(c) else min(c - low, high - c) for c in commanded]
    if not all(value >= 0.0 for value in room):
        leg = room.index(min(room))
        return _off_stroke(platform, leg, share[leg], commanded[leg], solution.external_wrench.reshape(6).tolist())
    v_min, v_max, f_max = platform.min_voltage, platform.max_voltage, platform.max_force
    saturated = [
        not f <= f_max or (policy.compensate and not v_min <= v <= v_max) for f, v in zip(forces, voltages, strict=True)
    ]
    if not any(saturated):
        return Command(
            lengths=np.array(commanded), geometric_lengths=np.array(lengths), forces=np.array(forces),
            compression=np.array(share), voltages=np.array(voltages), condition=kappa, clamped="",
        )
    leg = saturated.index(True)
    reason = _saturation(platform, leg, voltages[leg], forces[leg])
    if not policy.clamp:
        return Refusal("saturation", f"saturated: {reason}", leg)
    if policy.compensate:
        clipped = [min(max(v, v_min), v_max) for v in voltages]
        clipped_share = [v * spv for v in clipped]
    else:  # the stacks stay undriven: only the force saturated, and it cannot be clamped
        clipped, clipped_share = voltages, share
    clamped = [length + s for length, s in zip(lengths, clipped_share, strict=True)]
    outside = [not low <= length <= high for length in clamped]
    if any(outside):  # clamping up to V_min lengthens the legs: the stroke is judged again
        leg = outside.index(True)
        return _clamped_off_stroke(platform, leg, clamped[leg], reason)
    return Command(
        lengths=np.array(clamped), geometric_lengths=np.array(lengths), forces=np.array(forces),
        compression=np.array(clipped_share), voltages=np.array(clipped), condition=kappa, clamped=reason,
    )


def judge_batch(
    platform: Platform,
    solution: InverseSolution,
    policy: CommandPolicy,
    correction: ArrayLike | None = None,
) -> list[Verdict]:
    """:func:`judge` vectorised over the batch whatever its size: the reference of its one-pose path."""
    lengths = np.atleast_2d(solution.lengths)
    forces = np.atleast_2d(solution.forces)
    wrenches = np.atleast_2d(solution.external_wrench)
    conditions = np.atleast_1d(condition_number(solution.jacobian))
    if policy.compensate:
        share = np.atleast_2d(solution.compression)
        if correction is not None:
            share = share + np.asarray(correction, dtype=np.float64)
    else:
        share = np.zeros_like(lengths)
    with np.errstate(invalid="ignore", over="ignore"):
        voltages = share / platform.stroke_per_volt
        commanded = lengths + share
        over_force = ~(forces <= platform.max_force)
        off_voltage = ~((voltages >= platform.min_voltage) & (voltages <= platform.max_voltage))
        saturated = over_force | (off_voltage if policy.compensate else False)
        stroke_room = np.minimum(commanded - platform.min_length, platform.max_length - commanded)
    # per pose, once for the batch (a path check judges thousands of poses)
    finite_forces = np.asarray(np.isfinite(forces).all(axis=1))
    within_stroke = np.asarray((stroke_room >= 0.0).all(axis=1))
    any_saturated = np.asarray(saturated.any(axis=1))
    verdicts: list[Verdict] = []
    for i in range(lengths.shape[0]):
        kappa = float(conditions[i])
        if not kappa <= policy.max_condition:
            verdicts.append(_singular(kappa, policy))
        elif not finite_forces[i]:
            verdicts.append(_unloadable(wrenches[i]))
        elif not within_stroke[i]:
            leg = int(np.argmin(np.where(np.isnan(stroke_room[i]), -np.inf, stroke_room[i])))
            verdicts.append(_off_stroke(platform, leg, float(share[i, leg]), float(commanded[i, leg]), wrenches[i]))
        elif any_saturated[i]:
            leg = int(np.flatnonzero(saturated[i])[0])
            reason = _saturation(platform, leg, float(voltages[i, leg]), float(forces[i, leg]))
            if not policy.clamp:
                verdicts.append(Refusal("saturation", f"saturated: {reason}", leg))
                continue
            if policy.compensate:
                clipped = np.clip(voltages[i], platform.min_voltage, platform.max_voltage)
                clipped_share = clipped * platform.stroke_per_volt
            else:  # the stacks stay undriven: only the force saturated, and it cannot be clamped
                clipped, clipped_share = voltages[i], share[i]
            clamped_lengths = lengths[i] + clipped_share
            outside = ~((clamped_lengths >= platform.min_length) & (clamped_lengths <= platform.max_length))
            if np.any(outside):  # clamping up to V_min lengthens the legs: the stroke is judged again
                leg = int(np.flatnonzero(outside)[0])
                verdicts.append(_clamped_off_stroke(platform, leg, float(clamped_lengths[leg]), reason))
                continue
            verdicts.append(Command(
                lengths=lengths[i] + clipped_share, geometric_lengths=lengths[i], forces=forces[i],
                compression=clipped_share, voltages=clipped, condition=kappa, clamped=reason,
            ))
        else:
            verdicts.append(Command(
                lengths=commanded[i], geometric_lengths=lengths[i], forces=forces[i],
                compression=share[i], voltages=voltages[i], condition=kappa, clamped="",
            ))
    return verdicts
