"""Benchmarks run by ``python -m fsp_ros bench``.

Every module here defines ``TITLE`` and ``run(quick: bool) -> list[dict[str, object]]``: one row
per method, each timed side by side with a peer in the same run. Timings are medians of repeats.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np


def median_seconds(function: Callable[[], object], repeats: int, number: int = 1) -> float:
    """Median wall time of ``number`` calls of ``function`` over ``repeats`` repeats, per call (s)."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(number):
            function()
        times.append((time.perf_counter() - start) / number)
    return float(np.median(times))
