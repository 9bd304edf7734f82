"""What the controller watches besides the command: whether the platform is on target, and whether it
follows (ROS-free; :class:`~fsp_ros.core.controller.Controller` feeds both from its feedback).

- **On target** (PI's qONT, Symétrie's "in position"): the platform is on target once the setpoint
  rests and every error sample stays within the position and orientation windows for ``dwell`` s
  (sample stamps, not arrival times). An error sample is the latest estimate of the pivot frame against
  the setpoint in force at its stamp or, without a recent estimate, the measured leg lengths against
  the setpoint's (the largest leg error against the position window).
- **Following error**: the same errors against ``limit`` (m, at the pivot) and ``leg_limit`` (m, per
  leg); an error over a limit for ``duration`` s without a break trips the fault, whose reason stays
  until it is cleared.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fsp_ros.core.errors import ConfigError


def _check(name: str, value: float, low: float) -> None:
    if not (math.isfinite(value) and value >= low):
        raise ConfigError(f"{name} must be a finite number >= {low:g}, got {value!r}")


@dataclass(frozen=True)
class OnTargetWindow:
    """When a move is done: errors within ``position_window`` (m) and ``orientation_window`` (rad) for
    ``dwell`` s; a move not on target ``timeout`` s after its setpoint came to rest has timed out."""

    position_window: float = 1e-8
    orientation_window: float = 1e-7
    dwell: float = 0.05
    timeout: float = 5.0

    def __post_init__(self) -> None:
        for name in ("position_window", "orientation_window", "timeout"):
            _check(name, getattr(self, name), 1e-15)
        _check("dwell", self.dwell, 0.0)


@dataclass(frozen=True)
class FollowingErrorLimits:
    """The fault: an error over ``limit`` (m, pivot) or ``leg_limit`` (m, a leg) for ``duration`` s."""

    limit: float = 1e-3
    leg_limit: float = 1e-3
    duration: float = 0.1

    def __post_init__(self) -> None:
        _check("limit", self.limit, 1e-12)
        _check("leg_limit", self.leg_limit, 1e-12)
        _check("duration", self.duration, 0.0)


@dataclass(frozen=True)
class ErrorSample:
    """One error of the platform against the setpoint at ``stamp`` (s): at the pivot (m and rad), or
    per leg (the largest, m, and its 0-based leg) when no estimate is at hand."""

    stamp: float
    position: float
    orientation: float
    leg: int | None = None  # set: a leg error, ``position`` is that leg's


class OnTargetJudge:
    """Whether the errors stayed within the windows for the dwell since the setpoint came to rest."""

    def __init__(self) -> None:
        self.within_since: float | None = None  # stamp of the first sample of the current run within the windows
        self.latest: ErrorSample | None = None

    def reset(self) -> None:
        """A new move: nothing is on target until its samples say so."""
        self.within_since, self.latest = None, None

    def update(self, sample: ErrorSample, window: OnTargetWindow, at_rest: bool) -> None:
        """Take an error sample; samples taken while the setpoint moves never count."""
        self.latest = sample
        within = at_rest and sample.position <= window.position_window and (
            sample.leg is not None or sample.orientation <= window.orientation_window)
        if not within:
            self.within_since = None
        elif self.within_since is None:
            self.within_since = sample.stamp

    def on_target(self, window: OnTargetWindow) -> bool:
        """The latest samples stayed within the windows for ``dwell`` s."""
        latest, since = self.latest, self.within_since
        return latest is not None and since is not None and latest.stamp - since >= window.dwell


class FollowingErrorMonitor:
    """Trips when an error stays over its limit for the duration; the reason stays until cleared."""

    def __init__(self) -> None:
        self.over_since: float | None = None  # stamp of the first sample of the current run over a limit
        self.fault = ""
        self.trips = 0

    def clear(self) -> None:
        """The fault is cleared (clear_fault): the monitor starts afresh."""
        self.over_since, self.fault = None, ""

    def update(self, sample: ErrorSample, limits: FollowingErrorLimits) -> bool:
        """Take an error sample; True when it trips the fault (once, until cleared)."""
        limit = limits.limit if sample.leg is None else limits.leg_limit
        if sample.position <= limit:
            self.over_since = None
            return False
        if self.over_since is None:
            self.over_since = sample.stamp
        if self.fault or sample.stamp - self.over_since < limits.duration:
            return False
        where = "the pivot" if sample.leg is None else f"leg {sample.leg + 1}"
        name = "following_error.limit" if sample.leg is None else "following_error.leg_limit"
        self.fault = (f"following error at {where} {sample.position:.3g} m over {name} {limit:g} m for "
                      f"{sample.stamp - self.over_since:.3g} s")
        self.trips += 1
        return True
