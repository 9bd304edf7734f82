"""A leg-length sensor that streams: it samples the plant at a fixed rate whether or not anything
changed, stamps each sample with its instant and delivers it ``feedback_latency`` later.

load_simulator (with ``feedback_stream: true``) and the core closed-loop simulation
(:mod:`fsp_ros.core.simulation`) run this one stream. A sample is due once the clock is within half
a step of its instant (the caller's step: load_simulator's timer, the simulation's sensor instants);
the next one is due a sensor period later, or half a step after the clock if the clock ran past it
(a late step costs no more than the samples it missed). While the legs' free lengths and the
disturbance are exactly those of the last equilibrium, that equilibrium is the answer again and is
not solved anew (a solve that failed is not kept); the sensor still reads it afresh (its noise is
drawn per sample).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Generic, TypeVar

import numpy as np

from fsp_ros.core.plant import DelayLine, Plant, PlantState
from fsp_ros.core.rotations import FloatArray

Stamp = TypeVar("Stamp")


@dataclass(frozen=True)
class Reading(Generic[Stamp]):
    """One sample of the sensor: its stamp (the sampling instant, in the caller's form) and what it read."""

    stamp: Stamp
    measured: FloatArray  # (6,) geometric leg lengths as the sensor reads them, m
    forces: FloatArray  # (6,) the true axial forces, N


class SensorStream(Generic[Stamp]):
    """The sensor stream of ``plant`` at ``rate`` (Hz), its noise drawn from ``rng``."""

    def __init__(self, plant: Plant, rate: float, rng: np.random.Generator) -> None:
        self.plant = plant
        self.rate = rate
        self.rng = rng
        self.next_sample = -math.inf  # s, the instant the next sample is due
        self.delay: DelayLine[Reading[Stamp]] = DelayLine(plant.mismatch.feedback_latency)
        self._settled: tuple[FloatArray, FloatArray, PlantState] | None = None  # free lengths, disturbance, state

    def replace_plant(self, plant: Plant) -> None:
        """Read ``plant`` from now on (a changed mismatch or model; its latency too)."""
        self.plant = plant
        self.delay.latency = plant.mismatch.feedback_latency
        self._settled = None

    def restart(self, now: float) -> None:
        """Sample again from ``now`` (s); the samples held for the latency (taken before) are dropped."""
        self.next_sample = now
        self.delay.clear()
        self._settled = None

    def sample_if_due(self, now: float, stamp: Stamp, disturbance: FloatArray, half_step: float) -> PlantState | None:
        """Take the sample due at ``now`` (s, stamped ``stamp``) under ``disturbance`` (N, N·m), if one is
        due within ``half_step`` (s) and the plant has a command: the equilibrium read (a converged one
        is held for delivery), or None when no sample was taken."""
        if now < self.next_sample - half_step or self.plant.command_lengths is None:
            return None
        self.next_sample = max(self.next_sample + 1.0 / self.rate, now + half_step)
        self.plant.advance(now)
        free = self.plant.free_lengths()
        settled = self._settled
        if settled is not None and np.array_equal(free, settled[0]) and np.array_equal(disturbance, settled[1]):
            state = settled[2]
        else:
            state = self.plant.settle(disturbance)
            # only an equilibrium is kept: a solve that failed is tried again (from the plant's last
            # equilibrium) at the next sample, or a held command would never be read again
            self._settled = (np.array(free), np.array(disturbance, dtype=np.float64), state) if state.converged[0] else None
        if state.converged[0]:
            self.delay.push(now, Reading(stamp, self.plant.measure(state, self.rng), state.forces[0]))
        return state

    def delivered(self, now: float) -> list[Reading[Stamp]]:
        """The readings whose delivery time has come at ``now`` (s), oldest first."""
        return [reading for _, reading in self.delay.due(now)]
