"""A move read back from the commands a controller published (sensor_msgs/JointState, one per tick
while it moves, stamped with the tick's time): its tick intervals and its duration. Shared by the
controller benchmark and its tests."""

from __future__ import annotations

import numpy as np
from sensor_msgs.msg import JointState

from fsp_ros.core.controller_settings import ControllerSettings
from fsp_ros.nodes.messages import stamp_seconds

#: The shipped control rate (Hz): a command this close after another is the next tick's.
RATE = ControllerSettings().control_rate
#: A commanded length within this of its final value has arrived (m).
ARRIVED = 1e-9


def move_duration(commands: list[JointState]) -> float:
    """Seconds from the last command before the lengths changed to the first at their final values."""
    window = _move_stamps(commands)
    if window is None:
        return float("nan")
    times, begin, first = window
    return float(times[-1] - (times[begin] if begin < first else times[first] - 1.0 / RATE))


def move_intervals(commands: list[JointState]) -> np.ndarray:
    """Seconds between consecutive ticks while the move lasted, from the commands' stamps (each tick of a
    move publishes one, stamped with the tick's time): from the last command before the lengths changed
    to the first at their final values."""
    window = _move_stamps(commands)
    if window is None:
        return np.zeros(0)
    times, begin, _ = window
    return np.diff(times[begin:])


def _move_stamps(commands: list[JointState]) -> tuple[np.ndarray, int, int] | None:
    """The commands' stamps (s) up to the first at the final lengths, the index of the move's start
    and that of the first command that changed; None when the lengths never changed. The move starts
    at the command before the first change when that one is a tick before it, else at the first change
    (the command before is then the hold's, sent at hold_rate while the move was being planned)."""
    times = np.array([stamp_seconds(command.header.stamp) for command in commands])
    lengths = np.array([command.position for command in commands])
    changed = np.flatnonzero(np.any(np.abs(lengths - lengths[0]) > ARRIVED, axis=1))
    arrived = np.flatnonzero(np.all(np.abs(lengths - lengths[-1]) <= ARRIVED, axis=1))
    if changed.size == 0:
        return None
    first = int(changed[0])
    begin = first - 1 if first > 0 and times[first] - times[first - 1] <= 2.0 / RATE else first
    return times[:int(arrived[arrived >= first][0]) + 1], begin, first
