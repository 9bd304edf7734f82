"""The most recent samples of a timing figure in a fixed ring, and the figures a status reports of it.

A control loop adds one sample a tick and reports percentiles a few times a second: appending costs
one array store, and a report works on the whole window at once (no per-sample Python), so that
building a status never takes a control period.
"""

from __future__ import annotations

import numpy as np


class SampleWindow:
    """The last ``size`` samples added (any unit; the caller's)."""

    def __init__(self, size: int) -> None:
        if size < 1:
            raise ValueError(f"a sample window holds at least one sample, got size {size}")
        self._ring = np.zeros(size)
        self._count = 0  # samples added so far

    def __len__(self) -> int:
        return min(self._count, self._ring.size)

    def clear(self) -> None:
        """Forget every sample."""
        self._count = 0

    def append(self, value: float) -> None:
        self._ring[self._count % self._ring.size] = value
        self._count += 1

    def values(self, last: int | None = None) -> np.ndarray:
        """The samples held (or the ``last`` newest of them), oldest first (a copy)."""
        held = len(self)
        wanted = held if last is None else max(0, min(last, held))
        end = self._count % self._ring.size
        indices = np.arange(end - wanted, end) % self._ring.size
        return self._ring[indices]

    def percentiles(self, *quantiles: float) -> tuple[float, ...]:
        """The given percentiles (0-100) of the samples held, interpolated linearly between the
        ranks (numpy's default method); empty without samples."""
        held = len(self)
        if held == 0:
            return ()
        ordered = np.sort(self._ring[:held])
        result = []
        for quantile in quantiles:
            rank = min(max(quantile, 0.0), 100.0) / 100.0 * (held - 1)
            below = int(rank)
            above = min(below + 1, held - 1)
            result.append(float(ordered[below] + (ordered[above] - ordered[below]) * (rank - below)))
        return tuple(result)


def missed_percent(intervals: np.ndarray, rate: float) -> float:
    """Percentage of the ticks due over ``intervals`` (s between consecutive ticks of a ``rate`` Hz
    loop) that did not happen: an interval of *n* periods (rounded) is one tick and *n* - 1 missed."""
    if intervals.size == 0:
        return 0.0
    due = np.maximum(1.0, np.rint(intervals * rate))
    return float(100.0 * (due.sum() - due.size) / due.sum())
