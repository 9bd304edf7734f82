"""Hysteresis of a PZT stack's free extension against its drive voltage: a Prandtl-Ishlinskii model.

The free extension (no load) of a stack driven at ``V`` (V) is

    e = n d33 · (a₀ V + Σⱼ wⱼ zⱼ),    zⱼ ← max(V − rⱼ, min(V + rⱼ, zⱼ))

a linear part plus ``N`` play (backlash) operators of thresholds ``rⱼ = j ρ (V_max − V_min) / N``
(``j = 1 … N``), with equal weights ``wⱼ = w`` and ``a₀ = 1 − N w`` so that far from a reversal
the slope is the model's ``n d33``. With the fraction ``h = 0`` there are no operators and the
extension is exactly the model's ``n d33 V``.

Why Prandtl-Ishlinskii rather than Bouc-Wen: a play operator's output after a monotone input
segment depends only on the segment's end, so the model is rate-independent by construction and
exact whatever instants the plant samples the voltage at (a Bouc-Wen model is an ODE in ``dV``
whose discretisation, and so its loop, depends on the step). Its major loop has a closed form,
which sets the weight from the loop width directly, and it is the model piezo controllers
commonly invert, so a controller can be tested against it.

Loop width: on a cycle ``V_min → V_max → V_min`` every play with ``rⱼ ≤ (V_max − V_min)/4``
opens a gap of ``2 rⱼ`` between the falling and the rising branch, widest at mid-voltage, for the
first cycle from rest as for every later one. The loop's largest width is therefore
``n d33 · 2 w Σⱼ rⱼ = n d33 (V_max − V_min) · w ρ (N + 1)``; the weight ``w = h / (ρ (N + 1))``
makes it ``h`` of the free stroke ``n d33 (V_max − V_min)``. ``a₀ ≥ 0`` (branches that never
fall while the voltage rises) needs ``h ≤ ρ (N + 1) / N``.

Initial state: every play at ``zⱼ = V_min``, a stack that has rested at its lowest voltage.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from fsp_ros.core.errors import ConfigError
from fsp_ros.core.rotations import FloatArray

#: Largest threshold span ρ for which the closed-form loop width holds.
MAX_THRESHOLD_SPAN = 0.25


@dataclass(frozen=True)
class HysteresisShape:
    """Size and shape of the loop: width fraction of the free stroke, operators, threshold span."""

    fraction: float = 0.0  # largest loop width / free stroke n d33 (V_max - V_min)
    operators: int = 10  # number N of play operators
    threshold_span: float = MAX_THRESHOLD_SPAN  # largest threshold ρ, a fraction of V_max - V_min

    def __post_init__(self) -> None:
        if isinstance(self.operators, bool) or not isinstance(self.operators, (int, np.integer)) or self.operators < 1:
            raise ConfigError(f"plant.hysteresis.operators must be an integer >= 1, got {self.operators!r}")
        if not (np.isfinite(self.threshold_span) and 0.0 < self.threshold_span <= MAX_THRESHOLD_SPAN):
            raise ConfigError(
                f"plant.hysteresis.threshold_span must be in (0, {MAX_THRESHOLD_SPAN}], got {self.threshold_span!r}"
            )
        if not (np.isfinite(self.fraction) and self.fraction >= 0.0):
            raise ConfigError(f"plant.hysteresis.fraction must be >= 0, got {self.fraction!r}")
        largest = self.threshold_span * (self.operators + 1) / self.operators
        if self.fraction > largest:
            raise ConfigError(
                f"plant.hysteresis.fraction {self.fraction:g} is wider than {self.operators} operators spanning "
                f"{self.threshold_span:g} of the voltage range can make with rising branches that never fall "
                f"(at most {largest:.4g}); raise plant.hysteresis.threshold_span"
            )

    @property
    def enabled(self) -> bool:
        """True when the loop has a width."""
        return self.fraction > 0.0

    @property
    def weight(self) -> float:
        """Weight w of each play operator (dimensionless)."""
        return self.fraction / (self.threshold_span * (self.operators + 1))


class StackHysteresis:
    """Free extensions (m) of ``legs`` stacks from their drive voltages, with the history they carry."""

    def __init__(
        self, shape: HysteresisShape, stroke_per_volt: float, min_voltage: float, max_voltage: float, legs: int = 6
    ) -> None:
        self.shape = shape
        self.stroke_per_volt = stroke_per_volt  # n d33, m/V
        span = max_voltage - min_voltage
        count = shape.operators if shape.enabled else 0
        self.thresholds = np.arange(1, count + 1) * (shape.threshold_span * span / max(count, 1))  # (N,) V
        self.weight = shape.weight if shape.enabled else 0.0
        self.linear_weight = 1.0 - count * self.weight
        self.plays = np.full((legs, count), float(min_voltage))  # (legs, N) operator outputs, V

    def extension(self, voltages: ArrayLike) -> FloatArray:
        """Drive the stacks to ``voltages`` ``(legs,)`` (V): their free extensions ``(legs,)`` (m)."""
        volts = np.asarray(voltages, dtype=np.float64)
        if not self.shape.enabled:
            return self.stroke_per_volt * volts
        column = volts[:, None]
        self.plays = np.maximum(column - self.thresholds, np.minimum(column + self.thresholds, self.plays))
        free = self.stroke_per_volt * (self.linear_weight * volts + self.weight * np.sum(self.plays, axis=1))
        return np.asarray(free, dtype=np.float64)
