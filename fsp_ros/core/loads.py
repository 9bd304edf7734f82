"""External load profiles on the platform: pure functions of time, batched over time arrays.

A profile gives the disturbance wrench ``[F; M]`` (N, N·m) applied *to* the platform on top of
the gravity of the rated load, in fsp_base axes with the moment about the platform origin (the
convention of :func:`fsp_ros.core.kinematics.solve_inverse`). The force acts at ``application_point``
(m, in fsp_platform); the moment is ``(R r) × F``. Times are seconds since the profile started;
before ``t = 0`` every profile is zero.

Profiles (``kind``):

- ``nominal``: no disturbance (gravity of the rated load only);
- ``step``: ``step_force`` along ``direction`` from ``t = step_time`` on;
- ``sine``: ``sine_amplitude · sin(2π · sine_frequency · t)`` along ``direction``;
- ``shock``: one half-sine impulse per ``shock_interval`` window, ``shock_duration`` long, at a
  random offset in the window with a random peak in ``[0.5, 1] · shock_force``, drawn from
  ``(seed, window index)`` so the value at any time is reproducible;
- ``mass_change``: the payload mass grows by ``mass_change`` kg at ``mass_change_time``; its weight
  acts along ``-z`` of fsp_base whatever ``direction`` says.

:func:`wrench_due` is the publish rule of the load simulator: the profile is evaluated on every tick,
and a tick publishes when the wrench changed by more than a deadband since the last one published,
or when the keep-alive is due.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from fsp_ros.core.errors import ConfigError
from fsp_ros.core.rotations import FloatArray

#: Accepted values of :attr:`LoadProfile.kind`.
PROFILE_KINDS = ("nominal", "step", "sine", "shock", "mass_change")
#: Prefix of the profile parameters of the load simulator (``profile.kind`` ...).
PARAMETER_PREFIX = "profile."


@dataclass(frozen=True)
class LoadProfile:
    """A validated load profile. Forces in N, times in s, mass in kg, lengths in m."""

    kind: str = "nominal"
    direction: tuple[float, float, float] = (0.0, 0.0, -1.0)  # force axis in fsp_base, normalised
    step_force: float = 200.0  # N
    step_time: float = 1.0  # s
    sine_amplitude: float = 150.0  # N
    sine_frequency: float = 1.0  # Hz
    shock_force: float = 300.0  # N, largest impulse peak
    shock_interval: float = 0.5  # s, one impulse per window
    shock_duration: float = 0.02  # s
    seed: int = 0
    mass_change: float = 20.0  # kg added to the payload
    mass_change_time: float = 1.0  # s
    gravity: float = 9.8  # m/s², for the weight of the added mass
    application_point: tuple[float, float, float] = (0.0, 0.0, 0.0)  # in fsp_platform, m

    def __post_init__(self) -> None:
        if self.kind not in PROFILE_KINDS:
            raise ConfigError(f"profile.kind must be one of {', '.join(PROFILE_KINDS)}, got {self.kind!r}")
        direction = _vector3("direction", self.direction)
        norm = float(np.linalg.norm(direction))
        if not norm > 1e-9:
            raise ConfigError(f"profile.direction must be a non-zero vector, got {list(self.direction)}")
        object.__setattr__(self, "direction", tuple((direction / norm).tolist()))
        object.__setattr__(
            self, "application_point", tuple(_vector3("application_point", self.application_point).tolist())
        )
        for name in ("step_force", "step_time", "sine_amplitude", "mass_change", "mass_change_time"):
            object.__setattr__(self, name, _finite(name, getattr(self, name)))
        for name in ("sine_frequency", "shock_interval", "shock_duration", "gravity"):
            value = _finite(name, getattr(self, name))
            if not value > 0.0:
                raise ConfigError(f"profile.{name} must be > 0, got {value!r}")
            object.__setattr__(self, name, value)
        shock = _finite("shock_force", self.shock_force)
        if shock < 0.0:
            raise ConfigError(f"profile.shock_force must be >= 0 N, got {shock!r}")
        object.__setattr__(self, "shock_force", shock)
        if not self.shock_duration < self.shock_interval:
            raise ConfigError(
                f"profile.shock_duration ({self.shock_duration} s) must be shorter than "
                f"profile.shock_interval ({self.shock_interval} s)"
            )
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ConfigError(f"profile.seed must be an integer >= 0, got {self.seed!r}")

    @classmethod
    def from_parameters(cls, parameters: Mapping[str, Any], prefix: str = PARAMETER_PREFIX) -> LoadProfile:
        """Build from flat dotted parameters ``profile.<field>``; missing fields keep their defaults."""
        values = {
            item.name: parameters[prefix + item.name]
            for item in fields(cls)
            if prefix + item.name in parameters
        }
        for name in ("direction", "application_point"):
            if name in values:
                values[name] = tuple(values[name])
        return cls(**values)

    def force(self, times: ArrayLike) -> FloatArray:
        """Disturbance force ``(..., 3)`` in fsp_base (N) at profile times ``(...)`` (s)."""
        axis = np.array([0.0, 0.0, -1.0]) if self.kind == "mass_change" else np.asarray(self.direction)
        return np.asarray(self.magnitude(times)[..., None] * axis, dtype=np.float64)

    def magnitude(self, times: ArrayLike) -> FloatArray:
        """Signed force magnitude along ``direction`` ``(...)`` (N); for ``mass_change`` the added weight."""
        t = np.asarray(times, dtype=np.float64)
        started = t >= 0.0
        if self.kind == "nominal":
            return np.zeros_like(t)
        if self.kind == "step":
            return np.where(started & (t >= self.step_time), self.step_force, 0.0)
        if self.kind == "sine":
            return np.where(started, self.sine_amplitude * np.sin(2.0 * math.pi * self.sine_frequency * t), 0.0)
        if self.kind == "mass_change":
            return np.where(started & (t >= self.mass_change_time), self.mass_change * self.gravity, 0.0)
        return np.where(started, self._shock(t), 0.0)

    def wrench(self, times: ArrayLike, rotations: ArrayLike | None = None) -> FloatArray:
        """Disturbance wrench ``(..., 6)`` [F; M] (N, N·m) about the platform origin, fsp_base axes.

        ``rotations`` ``(..., 3, 3)`` (base <- platform) turn the application point into fsp_base;
        without them the platform is taken as unrotated.
        """
        force = self.force(times)
        point = np.asarray(self.application_point)
        arm = point if rotations is None else np.matmul(np.asarray(rotations, dtype=np.float64), point)
        arm = np.broadcast_to(arm, force.shape)
        wrench = np.empty(force.shape[:-1] + (6,))
        wrench[..., :3] = force
        # (R r) × F, written out: np.cross costs more than the rest of a 1 kHz tick
        wrench[..., 3] = arm[..., 1] * force[..., 2] - arm[..., 2] * force[..., 1]
        wrench[..., 4] = arm[..., 2] * force[..., 0] - arm[..., 0] * force[..., 2]
        wrench[..., 5] = arm[..., 0] * force[..., 1] - arm[..., 1] * force[..., 0]
        return wrench

    def next_change(self, time: float) -> float:
        """The earliest profile time from ``time`` (s) on at which the force may differ from its value at
        ``time``: ``time`` itself while it changes (a sine, inside a shock impulse), ``inf`` if never."""
        t = float(time)
        if self.kind == "nominal":
            return math.inf
        if self.kind in ("step", "mass_change"):
            size, at = (
                (self.step_force, self.step_time) if self.kind == "step" else (self.mass_change, self.mass_change_time)
            )
            switch = max(at, 0.0)
            return switch if size != 0.0 and t < switch else math.inf
        if self.kind == "sine":
            return max(t, 0.0) if self.sine_amplitude != 0.0 else math.inf
        if self.shock_force == 0.0:
            return math.inf
        window = max(math.floor(t / self.shock_interval), 0)
        onset = window * self.shock_interval + self._shock_window(window)[0]
        if t < onset:
            return onset
        if t <= onset + self.shock_duration:
            return t
        return (window + 1) * self.shock_interval + self._shock_window(window + 1)[0]  # after this window's impulse

    def _shock_window(self, window: int) -> tuple[float, float]:
        """Onset in its window (s) and peak (N) of the shock impulse of ``window``, drawn from ``(seed, window)``."""
        rng = np.random.default_rng([self.seed, int(window) & 0x7FFFFFFFFFFFFFFF])
        onset = float(rng.uniform(0.0, self.shock_interval - self.shock_duration))
        return onset, self.shock_force * float(rng.uniform(0.5, 1.0))

    def _shock(self, t: FloatArray) -> FloatArray:
        """Half-sine impulses, one per window, parameters drawn from ``(seed, window)``."""
        windows = np.floor(t / self.shock_interval).astype(np.int64)
        unique, inverse = np.unique(windows, return_inverse=True)
        onsets = np.empty(unique.shape)
        peaks = np.empty(unique.shape)
        for index, window in enumerate(unique):
            onsets[index], peaks[index] = self._shock_window(int(window))
        inverse = inverse.reshape(t.shape)
        phase = (t - windows * self.shock_interval - onsets[inverse]) / self.shock_duration
        inside = (phase >= 0.0) & (phase <= 1.0)
        return np.where(inside, peaks[inverse] * np.sin(math.pi * np.clip(phase, 0.0, 1.0)), 0.0)


def wrench_due(
    wrench: ArrayLike, published: ArrayLike | None, elapsed: float, deadband: float, hold_period: float,
    tick_period: float,
) -> bool:
    """Whether a tick publishes ``wrench`` ``(6,)`` (N, N·m), given the last one published (None: none yet).

    Due when any component differs from the last published one by more than ``deadband`` (N or N·m),
    or when the keep-alive is: ``elapsed`` s since that publication reaches ``hold_period`` (s) on the
    tick nearest it (to within half a ``tick_period``, s). A negative ``elapsed`` (the clock went
    back) makes it due as well.
    """
    if published is None or not elapsed >= 0.0:
        return True
    if elapsed >= hold_period - 0.5 * tick_period:
        return True
    change = np.abs(np.asarray(wrench, dtype=np.float64) - np.asarray(published, dtype=np.float64))
    return bool(np.max(change) > deadband)


def _finite(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ConfigError(f"profile.{name} must be a number, got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise ConfigError(f"profile.{name} must be finite, got {number!r}")
    return number


def _vector3(name: str, value: Any) -> FloatArray:
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != 3:
        raise ConfigError(f"profile.{name} must be 3 numbers [x, y, z], got {value!r}")
    return np.array([_finite(f"{name}[{i}]", item) for i, item in enumerate(value)])
