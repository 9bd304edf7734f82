"""The control thread against a planning thread for the interpreter lock, in one process.

A 1 kHz loop (``SCHED_FIFO`` 50 where the process may, as ik_node's spinning thread) sleeps to each
period's start, then does :data:`TICK_WORK` of Python with a C call that releases the lock between
each slice, as a tick's publishes do; it is pinned to the last CPU (as ik_node to its shipped
``realtime.cpu`` 1). Beside it, a helper thread plans: bursts of Python work, each as much as takes
:data:`PLAN_BURST` alone, then as long a pause (ik_node's shipped ``planning_share``, 0.5). Four cases,
each quiet and beside two busy CPU processes that the benchmark starts and stops itself:

- no helper (the peer);
- the helper at normal scheduling: while it holds the lock, any other process may preempt it, and
  the control thread waits for the lock;
- the helper one priority below the control thread, on any CPU;
- the same, pinned to the control thread's CPU (as ik_node's planner and operator threads run,
  :func:`~fsp_ros.core.realtime.apply_realtime`): it runs only while the control thread waits.

The table gives how late each period's work started (wake-up to holding the lock: p50, p99, max),
how long the work took (p50, p99), and how long the helper's bursts took (p50).
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time

import numpy as np

TITLE = "Interpreter lock: a 1 kHz control thread beside a planning thread at normal priority or one below"

PERIOD = 1e-3  # s
TICK_WORK = 40e-6  # s of Python per slice
TICK_SLICES = 6  # slices per period, a lock release (time.sleep(0)) after each
PLAN_BURST = 5e-3  # s of Python per planning burst, then as long a pause (a share of 0.5)
PRIORITY = 50  # SCHED_FIFO priority of the control thread (ik_node's shipped realtime.priority)
SWITCH_INTERVAL = 2e-4  # s, ik_node's
HELPERS = ("no helper (peer)", "helper at normal scheduling", "helper one priority below",
           "helper one priority below, on the control thread's CPU")
LOADS = {"quiet": 0, "2 busy CPU processes": 2}


def _busy(seconds: float) -> None:
    """Python work for ``seconds`` (s), holding the interpreter lock between its checks."""
    end = time.perf_counter() + seconds
    count = 0
    while time.perf_counter() < end:
        count += 1


def _count(iterations: int) -> None:
    """A fixed amount of Python work: ``iterations`` of :func:`_busy`'s loop."""
    count = 0
    while count < iterations:
        time.perf_counter()
        count += 1


def burst_iterations() -> int:
    """The iterations of :func:`_count` that take :data:`PLAN_BURST` on this thread, alone (median of 5)."""
    counts = []
    for _ in range(5):
        end, count = time.perf_counter() + PLAN_BURST, 0
        while time.perf_counter() < end:
            count += 1
        counts.append(count)
    return int(np.median(counts))


def _planner(stop: threading.Event, iterations: int, bursts: list[float]) -> None:
    """Bursts of ``iterations`` until ``stop``, each followed by a pause as long; ``bursts`` gets each one's time (s)."""
    while not stop.is_set():
        began = time.perf_counter()
        _count(iterations)
        bursts.append(time.perf_counter() - began)
        time.sleep(bursts[-1])


def _schedule(thread_id: int, priority: int) -> str:
    """``thread_id`` (0: the calling thread) at SCHED_FIFO ``priority``; what it runs at."""
    try:
        os.sched_setscheduler(thread_id, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as error:
        return f"normal scheduling (SCHED_FIFO refused: {error.strerror})"
    return f"SCHED_FIFO {priority}"


def _control(periods: int, helper: threading.Thread | None, pin_helper: bool, out: dict[str, object]) -> None:
    """The loop on this thread, at SCHED_FIFO where allowed and pinned to the last CPU (``helper`` one
    below, and on the same CPU with ``pin_helper``); ``out`` gets its figures. The threads' scheduling
    ends with them; the process's memory is not locked."""
    cpu = max(os.sched_getaffinity(0))
    out["scheduling"] = f"{_schedule(0, PRIORITY)} on CPU {cpu}"
    os.sched_setaffinity(0, {cpu})
    if helper is not None and helper.native_id is not None:
        out["scheduling"] = f"{out['scheduling']}, helper {_schedule(helper.native_id, PRIORITY - 1)}"
        if pin_helper:
            os.sched_setaffinity(helper.native_id, {cpu})
            out["scheduling"] = f"{out['scheduling']} on CPU {cpu}"
    late, work = [], []
    due = time.perf_counter() + PERIOD
    for _ in range(periods):
        delay = due - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        began = time.perf_counter()
        late.append(began - due)
        for _ in range(TICK_SLICES):
            _busy(TICK_WORK)
            time.sleep(0)  # a C call that releases the lock, as a publish does
        work.append(time.perf_counter() - began)
        due += PERIOD
    out["late"], out["work"] = np.array(late), np.array(work)


def case_row(helper_case: str, load: str, seconds: float, iterations: int) -> dict[str, object]:
    """One case: the loop for ``seconds`` beside the helper of ``helper_case`` (bursts of ``iterations``)
    under ``load``."""
    background = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(LOADS[load])]
    stop = threading.Event()
    bursts: list[float] = []
    helper = None if helper_case == HELPERS[0] else threading.Thread(
        target=_planner, args=(stop, iterations, bursts), daemon=True)
    out: dict[str, object] = {}
    previous = sys.getswitchinterval()
    sys.setswitchinterval(SWITCH_INTERVAL)
    try:
        if helper is not None:
            helper.start()
        below = helper if helper_case in HELPERS[2:] else None
        control = threading.Thread(target=_control, args=(round(seconds / PERIOD), below, helper_case == HELPERS[3], out))
        control.start()
        control.join()
    finally:
        stop.set()
        if helper is not None:
            helper.join(timeout=5.0)
        sys.setswitchinterval(previous)
        for process in background:
            process.kill()
        for process in background:
            process.wait(timeout=10.0)
    late, work = np.asarray(out["late"]) * 1e3, np.asarray(out["work"]) * 1e3
    return {
        "case": f"{helper_case}, {load}",
        "periods": len(late),
        "late p50 (ms)": float(np.median(late)),
        "late p99 (ms)": float(np.percentile(late, 99)),
        "late max (ms)": float(late.max()),
        "work p50 (ms)": float(np.median(work)),
        "work p99 (ms)": float(np.percentile(work, 99)),
        "helper burst p50 (ms)": f"{np.median(bursts) * 1e3:.2f}" if bursts else "no helper",
        "control thread": str(out["scheduling"]),
        "load average (1 min)": os.getloadavg()[0],
    }


def run(quick: bool) -> list[dict[str, object]]:
    seconds = 1.0 if quick else 4.0
    iterations = burst_iterations()
    return [case_row(helper, load, seconds, iterations) for load in LOADS for helper in HELPERS]
