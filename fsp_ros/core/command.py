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

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from fsp_ros.core.errors import ConfigError
from fsp_ros.core.kinematics import MAX_CONDITION_NUMBER, InverseSolution, condition_number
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


def _legs(values: FloatArray) -> str:
    return " ".join(f"{v:.3g}" for v in values)


def _metres(value: float) -> str:
    """A length for a reason: µm resolution where that is short, three digits where it is absurd."""
    return f"{value:.6f}" if abs(value) < 1e3 else f"{value:.3g}"


def judge(
    platform: Platform,
    solution: InverseSolution,
    policy: CommandPolicy,
    correction: ArrayLike | None = None,
) -> list[Verdict]:
    """The verdict for each pose of a batch ``solution`` (``N`` poses) under ``policy``.

    ``correction`` ``(6,)`` or ``(N, 6)`` (m) adds to the PZT share of compensated commands.
    """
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
    # array methods: np.all / np.any add wrapper overhead that dominates for the one pose of a tick
    finite_forces = np.asarray(np.isfinite(forces).all(axis=1))
    within_stroke = np.asarray((stroke_room >= 0.0).all(axis=1))
    any_saturated = np.asarray(saturated.any(axis=1))
    verdicts: list[Verdict] = []
    for i in range(lengths.shape[0]):
        kappa = float(conditions[i])
        if not kappa <= policy.max_condition:
            verdicts.append(Refusal(
                "singular",
                f"pose too close to a singularity: condition number {kappa:.4g} > {policy.max_condition:g}",
            ))
        elif not finite_forces[i]:
            verdicts.append(Refusal(
                "load",
                "the leg forces are not finite under the external wrench (gravity plus load) "
                f"[{_legs(wrenches[i])}]: the load is out of range",
            ))
        elif not within_stroke[i]:
            leg = int(np.argmin(np.where(np.isnan(stroke_room[i]), -np.inf, stroke_room[i])))
            if not abs(share[i, leg]) <= platform.max_length - platform.min_length:
                verdicts.append(Refusal(  # no pose could take it: blame the load, not the pose
                    "load",
                    f"leg {leg + 1}'s PZT share would be {_metres(share[i, leg])} m under the external wrench "
                    f"[{_legs(wrenches[i])}], more than the whole stroke: the load is out of range",
                    leg,
                ))
                continue
            verdicts.append(Refusal(
                "stroke",
                f"leg {leg + 1} would need {_metres(commanded[i, leg])} m, outside the stroke "
                f"[{platform.min_length}, {platform.max_length}] m",
                leg,
            ))
        elif any_saturated[i]:
            leg = int(np.flatnonzero(saturated[i])[0])
            reason = (
                f"leg {leg + 1} needs {voltages[i, leg]:.5g} V / {forces[i, leg]:.5g} N, "
                f"limits [{platform.min_voltage:.5g}, {platform.max_voltage:.5g}] V / {platform.max_force:.5g} N"
            )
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
                verdicts.append(Refusal(
                    "stroke",
                    f"leg {leg + 1} would need {_metres(clamped_lengths[leg])} m once clamped ({reason}), outside "
                    f"the stroke [{platform.min_length}, {platform.max_length}] m",
                    leg,
                ))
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
