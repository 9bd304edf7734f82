"""A move read back from its commands (what the controller benchmark reports): the tick intervals while it moved
and its duration, with or without the hold's command (sent at hold_rate) before its first tick."""

from __future__ import annotations

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from sensor_msgs.msg import JointState

from fsp_ros.tools.recorded_moves import RATE, move_duration, move_intervals


def _command(seconds: float, length: float) -> JointState:
    stamp = Time(sec=int(seconds), nanosec=round((seconds - int(seconds)) * 1e9))
    command = JointState(position=[length] * 6)
    command.header.stamp = stamp
    return command


def _move(hold_before: float | None) -> list[JointState]:
    """A hold command ``hold_before`` s before the first tick of a move (None: the tick before it),
    then 100 ticks of 1 µm each with one tick late by two periods, then the hold at the end."""
    period = 1.0 / RATE
    start = 10.0
    commands = [_command(start - (period if hold_before is None else hold_before), 0.25)]
    times = start + period * np.arange(100)
    times[50:] += 2 * period  # a tick two periods late: two missed
    commands += [_command(float(t), 0.25 + 1e-6 * (k + 1)) for k, t in enumerate(times)]
    commands.append(_command(float(times[-1]) + 0.1, 0.25 + 1e-6 * 100))
    return commands


@pytest.mark.parametrize("hold_before", [0.045, None])
def test_a_move_is_read_from_its_first_tick_and_the_hold_before_it_is_not(hold_before: float | None) -> None:
    intervals = move_intervals(_move(hold_before))
    period = 1.0 / RATE
    # 100 ticks (101 with the tick before the move) and one interval of three periods
    assert intervals.size == (99 if hold_before else 100)
    assert np.count_nonzero(intervals > 1.5 * period) == 1
    assert np.max(intervals) == pytest.approx(3 * period, abs=1e-6)
    missed = np.sum(np.maximum(np.rint(intervals * RATE) - 1.0, 0.0))
    assert missed == 2
    # from a tick before the first change to the last change: 101 periods plus the two missed
    assert move_duration(_move(hold_before)) == pytest.approx(102 * period, abs=1e-6)
