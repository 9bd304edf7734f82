"""Real-time scheduling of the thread that runs a control loop (Linux; no ROS).

What a process may set is decided from its limits by :func:`plan_realtime` (pure, testable), and
:func:`apply_realtime` applies that plan to the calling thread: ``SCHED_FIFO`` at the requested
priority, pinned to one CPU, and the process's memory locked (``mlockall``), as ros2_control's
controller_manager does for its update thread. On request it also holds the kernel's CPU latency
QoS (``/dev/cpu_dma_latency``, as cyclictest does while it measures) for as long as the process runs:
an idle CPU then sleeps no deeper than that latency allows, so a timer wakes the control thread
without a CPU's (or a virtual CPU's host's) wake-up first. Whatever is not allowed is left as it is
and said in one sentence; the thread then runs with the scheduling it had.

A process may use ``SCHED_FIFO`` priority *p* when it has ``CAP_SYS_NICE`` (root) or its soft
``RLIMIT_RTPRIO`` (``ulimit -r``) is at least *p*. Locking all memory, current and future, is done
only when the process has ``CAP_IPC_LOCK`` or an unlimited ``RLIMIT_MEMLOCK`` (``ulimit -l``): with
a finite limit, allocations would fail once the locked memory reached it.
"""

from __future__ import annotations

import ctypes
import errno
import os
import resource
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

#: Capability bits (linux/capability.h) read from ``CapEff`` in ``/proc/self/status``.
CAP_IPC_LOCK = 14
CAP_SYS_NICE = 23
#: ``mlockall`` flags (sys/mman.h): the pages mapped now and those mapped later, each locked once it
#: is touched (ONFAULT, Linux 4.4): resident pages never page out, and mappings never touched (thread
#: stacks, reserved arenas) are not made resident: an ik_node process stays at ~89 MB resident (345 MB
#: without ONFAULT).
MCL_CURRENT = 1
MCL_FUTURE = 2
MCL_ONFAULT = 4
#: Highest SCHED_FIFO priority on Linux.
MAX_FIFO_PRIORITY = 99
#: Where the set-up of a user without root is described.
SETUP_HINT = "see doc/realtime.md"
#: The kernel's CPU latency QoS: a 32-bit latency (µs) written to it is in force while the file is open.
CPU_LATENCY_DEVICE = "/dev/cpu_dma_latency"
#: Largest CPU latency that may be asked for (µs).
MAX_CPU_LATENCY = 1_000_000
#: The open CPU latency requests of this process: kept open (in force) until the process exits.
_CPU_LATENCY_HOLDS: list[int] = []


@dataclass(frozen=True)
class RealtimeRequest:
    """What a node asks for: ``priority`` SCHED_FIFO 1-99 (0: normal scheduling), ``cpu`` (-1: any),
    ``cpu_latency`` the longest wake-up latency the CPUs may have, µs (0: never deeper than polling;
    -1: as the kernel decides)."""

    priority: int = 0
    cpu: int = -1
    cpu_latency: int = -1

    @property
    def wanted(self) -> bool:
        return self.priority > 0 or self.cpu >= 0 or self.cpu_latency >= 0


@dataclass(frozen=True)
class ProcessLimits:
    """What this process may do to its scheduling and memory."""

    rtprio: int  # soft RLIMIT_RTPRIO: highest SCHED_FIFO priority without CAP_SYS_NICE
    memlock: int | None  # soft RLIMIT_MEMLOCK (bytes); None: unlimited
    sys_nice: bool  # CAP_SYS_NICE in the effective set: any priority
    ipc_lock: bool  # CAP_IPC_LOCK in the effective set: any amount of locked memory
    cpus: frozenset[int]  # CPUs the calling thread may run on


@dataclass(frozen=True)
class RealtimePlan:
    """What :func:`apply_realtime` will set (0 / None / False: leave as is) and what it will not, and why."""

    priority: int
    cpu: int | None
    lock_memory: bool
    refusals: tuple[str, ...]


@dataclass(frozen=True)
class RealtimeOutcome:
    """What was set on the thread, and what was refused (one sentence each)."""

    request: RealtimeRequest
    priority: int  # SCHED_FIFO priority in force; 0: normal scheduling
    cpu: int | None  # the CPU the thread is pinned to; None: any
    memory_locked: bool
    refusals: tuple[str, ...]
    helpers: int = 0  # the process's other threads, running SCHED_FIFO one priority below the thread
    cpu_latency: int | None = None  # µs held on the CPU latency QoS while the process runs; None: none
    companions: int = 0  # the helpers that run Python, pinned to the thread's CPU

    def summary(self) -> str:
        """One line for the log and the status: what is in force, then what was refused."""
        if not self.request.wanted:
            return "off (realtime.priority 0, realtime.cpu -1, realtime.cpu_latency -1)"
        granted = [f"SCHED_FIFO priority {self.priority}" if self.priority else "normal scheduling"]
        if self.cpu is not None:
            plural = "s" if self.companions > 1 else ""
            granted.append(f"pinned to CPU {self.cpu}" + (f" with its {self.companions} Python thread{plural}"
                                                          if self.companions else ""))
        if self.memory_locked:
            granted.append("memory locked")
        if self.helpers:
            granted.append(f"{self.helpers} other thread{'s' if self.helpers > 1 else ''} at priority {self.priority - 1}")
        if self.cpu_latency is not None:
            granted.append(f"CPU latency held at {self.cpu_latency} µs")
        text = ", ".join(granted)
        if self.refusals:
            text += "; not granted: " + " ".join(self.refusals)
        return text


def plan_realtime(request: RealtimeRequest, limits: ProcessLimits) -> RealtimePlan:
    """What of ``request`` a process with ``limits`` may set; each part it may not, with the reason."""
    refusals: list[str] = []
    priority = 0
    lock_memory = False
    if request.priority > MAX_FIFO_PRIORITY:
        refusals.append(f"SCHED_FIFO priority {request.priority}: above the highest, {MAX_FIFO_PRIORITY}.")
    elif request.priority > 0:
        if limits.sys_nice or request.priority <= limits.rtprio:
            priority = request.priority
        else:
            refusals.append(
                f"SCHED_FIFO priority {request.priority}: RLIMIT_RTPRIO is {limits.rtprio} (`ulimit -r`) "
                f"and no CAP_SYS_NICE ({SETUP_HINT})."
            )
        if limits.ipc_lock or limits.memlock is None:
            lock_memory = True
        else:
            refusals.append(
                f"memory locking: RLIMIT_MEMLOCK is {limits.memlock // 1024} KiB (`ulimit -l`), not unlimited "
                f"({SETUP_HINT})."
            )
    cpu: int | None = None
    if request.cpu >= 0:
        if request.cpu in limits.cpus:
            cpu = request.cpu
        else:
            allowed = ", ".join(str(number) for number in sorted(limits.cpus))
            refusals.append(f"CPU {request.cpu}: not one this process may run on ({allowed}).")
    if request.cpu_latency > MAX_CPU_LATENCY:
        refusals.append(f"CPU latency {request.cpu_latency} µs: above the largest, {MAX_CPU_LATENCY} µs.")
    return RealtimePlan(priority, cpu, lock_memory, tuple(refusals))


def process_limits() -> ProcessLimits:
    """The limits of this process and of the calling thread (Linux)."""
    soft_rtprio = resource.getrlimit(resource.RLIMIT_RTPRIO)[0]
    soft_memlock = resource.getrlimit(resource.RLIMIT_MEMLOCK)[0]
    capabilities = _effective_capabilities()
    return ProcessLimits(
        rtprio=MAX_FIFO_PRIORITY if soft_rtprio == resource.RLIM_INFINITY else int(soft_rtprio),
        memlock=None if soft_memlock == resource.RLIM_INFINITY else int(soft_memlock),
        sys_nice=bool(capabilities >> CAP_SYS_NICE & 1),
        ipc_lock=bool(capabilities >> CAP_IPC_LOCK & 1),
        cpus=frozenset(os.sched_getaffinity(0)),
    )


def apply_realtime(request: RealtimeRequest, limits: ProcessLimits | None = None,
                   helpers: Sequence[int] = (), companions: Sequence[int] = ()) -> RealtimeOutcome:
    """Apply what :func:`plan_realtime` allows to the calling thread (and lock the process's memory,
    and hold the CPU latency asked for while the process runs).

    ``helpers`` are the kernel thread ids of the process's other threads: once the calling thread runs
    ``SCHED_FIFO`` at *p*, they run at *p* - 1 (at least 1). A normal thread holding the interpreter
    lock, or one that receives the control thread's input or sends its output (the DDS threads), could
    otherwise be preempted by any other process while the control thread waits for it (a priority
    inversion).
    ``companions`` are those of the helpers that run Python (and so take the interpreter lock): once the
    calling thread runs ``SCHED_FIFO`` pinned to a CPU, they are pinned to that CPU too. One priority
    below it there, a companion runs only while the calling thread waits: it hands the lock over once
    when the thread wakes, instead of taking it back each time the thread releases it (a publish) and
    keeping it for a switch interval (doc/realtime.md gives the figures).
    A call the kernel still refuses (a container without the capability, a cgroup without a
    real-time budget) adds its reason; the thread keeps what it had.
    """
    plan = plan_realtime(request, process_limits() if limits is None else limits)
    refusals = list(plan.refusals)
    priority = 0
    raised = 0
    if plan.priority:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(plan.priority))
            priority = plan.priority
        except OSError as error:
            refusals.append(f"SCHED_FIFO priority {plan.priority}: refused by the kernel, {_reason(error)}.")
    if priority:
        for thread_id in helpers:
            try:
                os.sched_setscheduler(thread_id, os.SCHED_FIFO, os.sched_param(max(priority - 1, 1)))
                raised += 1
            except OSError as error:
                refusals.append(f"thread {thread_id}: SCHED_FIFO refused by the kernel, {_reason(error)}.")
    cpu = None
    if plan.cpu is not None:
        try:
            os.sched_setaffinity(0, {plan.cpu})
            cpu = plan.cpu
        except OSError as error:
            refusals.append(f"CPU {plan.cpu}: pinning refused by the kernel, {_reason(error)}.")
    pinned = 0
    if priority and cpu is not None:
        for thread_id in companions:
            try:
                os.sched_setaffinity(thread_id, {cpu})
                pinned += 1
            except OSError as error:
                refusals.append(f"thread {thread_id}: pinning to CPU {cpu} refused by the kernel, {_reason(error)}.")
    locked = False
    if plan.lock_memory:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.mlockall(MCL_CURRENT | MCL_FUTURE | MCL_ONFAULT) == 0:
            locked = True
        else:
            code = ctypes.get_errno()
            refusals.append(f"memory locking: mlockall failed, {os.strerror(code)} ({errno.errorcode.get(code, code)}).")
    latency = None
    if 0 <= request.cpu_latency <= MAX_CPU_LATENCY:
        try:
            hold_cpu_latency(request.cpu_latency)
            latency = request.cpu_latency
        except OSError as error:
            refusals.append(f"CPU latency {request.cpu_latency} µs: {CPU_LATENCY_DEVICE} refused, {_reason(error)}.")
    return RealtimeOutcome(request, priority, cpu, locked, tuple(refusals), raised, latency, pinned)


def hold_cpu_latency(microseconds: int, device: str = CPU_LATENCY_DEVICE) -> None:
    """Ask the kernel to keep every CPU's wake-up latency within ``microseconds`` until this process
    exits (the request lasts while its file stays open; the kernel keeps the strictest of all).
    :class:`OSError` where the device is missing or not writable (root only by default)."""
    handle = os.open(device, os.O_WRONLY | os.O_CLOEXEC)
    try:
        os.write(handle, struct.pack("=i", microseconds))
    except OSError:
        os.close(handle)
        raise
    _CPU_LATENCY_HOLDS.append(handle)


def _effective_capabilities() -> int:
    """The ``CapEff`` bit mask of this process (0 where ``/proc`` does not say)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("CapEff:"):
                return int(line.split()[1], 16)
    except OSError:
        pass
    return 0


def _reason(error: OSError) -> str:
    return f"{error.strerror} ({errno.errorcode.get(error.errno, error.errno)})" if error.errno else str(error)
