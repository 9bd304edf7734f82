"""Saturation monitoring of the six PZT legs: OK / WARN / ERROR / STALE with headroom.

Each monitored quantity has a range ``[low, high]``: drive voltage ``[V_min, V_max]`` (V), axial
force ``[F_min, F_max]`` = ``k n d33 [V_min, V_max]`` (N) and commanded length ``[L_min, L_max]``
(m). Its *usage* is the fraction of the range consumed toward the limit that matters: for voltage
and force the upper one (saturation), ``(q - low) / (high - low)`` (``V / V_max`` when
``V_min = 0``, the paper's "51.4 % of 150 V"); for the leg stroke the nearer end,
``max(q - low, high - q) / (high - low)``. A leg is WARN when a usage reaches ``warn_fraction``,
ERROR when a value is outside its range (or not finite), and STALE when an input has not arrived
within ``stale_timeout``. ERROR outranks STALE, which outranks WARN.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from fsp_ros.core.errors import ConfigError
from fsp_ros.core.platform import Platform
from fsp_ros.core.rotations import FloatArray


class Level(enum.IntEnum):
    """Status levels, numbered as ``diagnostic_msgs/DiagnosticStatus`` numbers them."""

    OK = 0
    WARN = 1
    ERROR = 2
    STALE = 3


#: Order used to combine levels: the later, the worse.
SEVERITY = (Level.OK, Level.WARN, Level.STALE, Level.ERROR)

#: quantity -> (unit, scale to the printed unit, usage counted toward both ends of the range).
QUANTITIES = {"voltage": ("V", 1.0, False), "force": ("N", 1.0, False), "length": ("mm", 1e3, True)}


def worst(levels: list[Level]) -> Level:
    """The most severe of ``levels`` (OK for none)."""
    return max(levels, key=SEVERITY.index, default=Level.OK)


def usage(values: ArrayLike, low: float, high: float, two_sided: bool) -> FloatArray:
    """Usage ``(...)`` of values in ``[low, high]``: toward ``high``, or toward the nearer end."""
    q = np.asarray(values, dtype=np.float64)
    toward_high = (q - low) / (high - low)
    return np.maximum(toward_high, 1.0 - toward_high) if two_sided else toward_high


def headroom(values: ArrayLike, low: float, high: float) -> FloatArray:
    """Distance ``(...)`` to the nearer end of the range in the value's unit; negative outside."""
    q = np.asarray(values, dtype=np.float64)
    return np.minimum(q - low, high - q)


def levels(
    values: ArrayLike, low: float, high: float, warn_fraction: float, two_sided: bool
) -> np.ndarray:
    """Level per value ``(...)``: ERROR outside ``[low, high]`` or non-finite, WARN at high usage."""
    q = np.asarray(values, dtype=np.float64)
    inside = (q >= low) & (q <= high)
    warn = usage(q, low, high, two_sided) >= warn_fraction
    return np.where(~inside, int(Level.ERROR), np.where(warn, int(Level.WARN), int(Level.OK)))


@dataclass(frozen=True)
class MonitorSettings:
    """Thresholds: ``warn_fraction`` of a range (0.5 < f < 1), ``stale_timeout`` in s."""

    warn_fraction: float = 0.9
    stale_timeout: float = 1.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.warn_fraction) and 0.5 < self.warn_fraction < 1.0):
            raise ConfigError(f"warn_fraction must be in (0.5, 1), got {self.warn_fraction!r}")
        if not (math.isfinite(self.stale_timeout) and self.stale_timeout > 0.0):
            raise ConfigError(f"stale_timeout must be > 0 s, got {self.stale_timeout!r}")


@dataclass(frozen=True)
class Input:
    """The latest values of one input topic (per leg) and their age (s); ``None`` if never seen."""

    values: dict[str, FloatArray]  # quantity -> (6,)
    age: float | None


@dataclass(frozen=True)
class LegStatus:
    """Level of one leg, a one-line message and its values with headroom (printed units)."""

    leg: int  # 1..6
    level: Level
    message: str
    values: dict[str, float]


@dataclass(frozen=True)
class MonitorReport:
    """Per-leg statuses and the summary over all legs."""

    legs: tuple[LegStatus, ...]
    level: Level
    message: str


def limits(platform: Platform) -> dict[str, tuple[float, float]]:
    """``quantity -> (low, high)`` in SI units for the platform."""
    return {
        "voltage": (platform.min_voltage, platform.max_voltage),
        "force": (platform.min_force, platform.max_force),
        "length": (platform.min_length, platform.max_length),
    }


def assess(platform: Platform, inputs: dict[str, Input], settings: MonitorSettings) -> MonitorReport:
    """Levels of the six legs from the latest inputs.

    ``inputs`` maps a topic name to its :class:`Input`; together they must provide the quantities
    ``voltage``, ``force`` and ``length``. A topic never seen, or older than the stale timeout, makes
    every leg STALE (its quantities are not judged).
    """
    ranges = limits(platform)
    stale = {
        topic: item.age is None or item.age > settings.stale_timeout for topic, item in inputs.items()
    }
    legs = []
    for leg in range(6):
        findings: list[tuple[Level, float, str]] = []
        values: dict[str, float] = {}
        for topic, item in inputs.items():
            if stale[topic]:
                age = "never received" if item.age is None else f"last {item.age:.2f} s ago"
                findings.append((Level.STALE, math.inf, f"no {topic} ({age})"))
                continue
            for quantity, array in item.values.items():
                findings.append(_judge(quantity, float(array[leg]), ranges[quantity], settings, values))
        level = worst([finding[0] for finding in findings])
        relevant = [finding for finding in findings if finding[0] == level]
        message = max(relevant, key=lambda finding: finding[1])[2]
        legs.append(LegStatus(leg + 1, level, message, values))
    overall = worst([leg.level for leg in legs])
    counts = {level: sum(leg.level == level for leg in legs) for level in SEVERITY}
    summary = ", ".join(f"{counts[level]} {level.name}" for level in SEVERITY if counts[level])
    worst_leg = next(leg for leg in legs if leg.level == overall)
    detail = "" if overall == Level.OK else f"; leg {worst_leg.leg}: {worst_leg.message}"
    return MonitorReport(tuple(legs), overall, f"legs: {summary}{detail}")


def _judge(
    quantity: str,
    value: float,
    bounds: tuple[float, float],
    settings: MonitorSettings,
    values: dict[str, float],
) -> tuple[Level, float, str]:
    """Level, usage and message of one value; records the value and headroom in ``values``."""
    low, high = bounds
    unit, scale, two_sided = QUANTITIES[quantity]
    level = Level(int(levels(value, low, high, settings.warn_fraction, two_sided)))
    fraction = float(usage(value, low, high, two_sided))
    room = float(headroom(value, low, high))
    values[f"{quantity}_{unit}"] = value * scale
    values[f"{quantity}_headroom_{unit}"] = room * scale
    text = f"{quantity} {value * scale:.4g} {unit}"
    if level == Level.ERROR:
        return level, math.inf if not math.isfinite(fraction) else fraction, (
            f"{text} outside [{low * scale:.4g}, {high * scale:.4g}] {unit}"
        )
    return level, fraction, (
        f"{text}, {fraction:.1%} of its range"
        + (f" (warn at {settings.warn_fraction:.0%})" if level == Level.WARN else "")
    )
