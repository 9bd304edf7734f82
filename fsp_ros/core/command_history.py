"""The commands a controller sent, to look up the one in force at a feedback stamp."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fsp_ros.core.rotations import FloatArray

#: Commands the history keeps (at 1 kHz: 4 s of a move, far longer than any feedback latency).
HISTORY_LENGTH = 4096


@dataclass
class CommandHistory:
    """The last commands sent, to look up the one in force at a feedback stamp."""

    capacity: int = HISTORY_LENGTH
    times: FloatArray = field(init=False)
    geometric: FloatArray = field(init=False)
    commanded: FloatArray = field(init=False)
    corrections: FloatArray = field(init=False)
    jacobians: FloatArray = field(init=False)
    disturbances: FloatArray = field(init=False)
    positions: FloatArray = field(init=False)
    rotations: FloatArray = field(init=False)
    count: int = 0

    def __post_init__(self) -> None:
        self.times = np.full(self.capacity, -np.inf)
        self.geometric = np.zeros((self.capacity, 6))
        self.commanded = np.zeros((self.capacity, 6))
        self.corrections = np.zeros((self.capacity, 6))
        self.jacobians = np.zeros((self.capacity, 6, 6))
        self.disturbances = np.zeros((self.capacity, 6))
        self.positions = np.zeros((self.capacity, 3))
        self.rotations = np.zeros((self.capacity, 3, 3))

    def append(self, time: float, geometric: FloatArray, commanded: FloatArray, correction: FloatArray,
               jacobian: FloatArray, disturbance: FloatArray, position: FloatArray, rotation: FloatArray) -> None:
        """Record the command sent at ``time`` (s; not earlier than the last one) with the correction it
        applied, the statics Jacobian, the disturbance its model compression was computed for and the
        setpoint it commands (pivot position in m, rotation)."""
        index = self.count % self.capacity
        self.times[index] = time
        self.geometric[index] = geometric
        self.commanded[index] = commanded
        self.corrections[index] = correction
        self.jacobians[index] = jacobian
        self.disturbances[index] = disturbance
        self.positions[index] = position
        self.rotations[index] = rotation
        self.count += 1

    def in_force(self, time: float) -> int | None:
        """Slot of the newest command sent at or before ``time``; None if older than the history."""
        if self.count == 0:
            return None
        newest = (self.count - 1) % self.capacity
        if time >= self.times[newest]:
            return newest
        kept = min(self.count, self.capacity)
        order = (np.arange(self.count - kept, self.count)) % self.capacity
        position = int(np.searchsorted(self.times[order], time, side="right")) - 1
        return None if position < 0 else int(order[position])
