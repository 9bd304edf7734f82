"""Real-time scheduling: what a process may set, decided from its limits; then applied in child
processes, one with the limits it has and one without CAP_SYS_NICE and with RLIMIT_RTPRIO 0."""

from __future__ import annotations

import json
import os
import resource
import struct
import subprocess
import sys
from pathlib import Path

import pytest

from fsp_ros.core.realtime import (
    CAP_SYS_NICE,
    CPU_LATENCY_DEVICE,
    MAX_CPU_LATENCY,
    MAX_FIFO_PRIORITY,
    ProcessLimits,
    RealtimeOutcome,
    RealtimeRequest,
    plan_realtime,
    process_limits,
)

REPOSITORY = Path(__file__).resolve().parents[3]
#: prctl(2) option that removes a capability from the bounding set (linux/prctl.h).
PR_CAPBSET_DROP = 24
#: Applies a request on the child's main thread and prints what the kernel then reports for it.
#: A second thread of the child (waiting, a Python thread) is passed as one to run one priority below
#: and to pin beside it.
CHILD = """
import json, os, sys, threading
from fsp_ros.core.realtime import ProcessLimits, RealtimeRequest, apply_realtime, process_limits
request = RealtimeRequest(int(sys.argv[1]), int(sys.argv[2]))
limits = process_limits()
if sys.argv[3] == "claim_privilege":  # as if the checks passed: the kernel decides
    limits = ProcessLimits(99, None, True, True, limits.cpus)
stop = threading.Event()
helper = threading.Thread(target=stop.wait)
helper.start()
outcome = apply_realtime(request, limits, helpers=[helper.native_id], companions=[helper.native_id])
helper_scheduling = [os.sched_getscheduler(helper.native_id), os.sched_getparam(helper.native_id).sched_priority]
helper_cpus = sorted(os.sched_getaffinity(helper.native_id))
stop.set()
status = open("/proc/self/status").read()
print(json.dumps({
    "helper": helper_scheduling, "helpers": outcome.helpers, "helper_cpus": helper_cpus,
    "companions": outcome.companions, "process_cpus": sorted(limits.cpus),
    "policy": os.sched_getscheduler(0), "priority": os.sched_getparam(0).sched_priority,
    "cpus": sorted(os.sched_getaffinity(0)), "locked_kib": int(status.split("VmLck:")[1].split()[0]),
    "summary": outcome.summary(), "refusals": list(outcome.refusals),
    "granted": [outcome.priority, outcome.cpu, outcome.memory_locked],
}))
"""

UNPRIVILEGED = ProcessLimits(rtprio=0, memlock=8 * 1024 * 1024, sys_nice=False, ipc_lock=False, cpus=frozenset({0, 1}))


def test_nothing_asked_nothing_set() -> None:
    plan = plan_realtime(RealtimeRequest(), UNPRIVILEGED)
    assert (plan.priority, plan.cpu, plan.lock_memory, plan.refusals) == (0, None, False, ())
    assert RealtimeOutcome(RealtimeRequest(), 0, None, False, ()).summary().startswith("off")


def test_without_privilege_a_priority_above_rtprio_is_refused_with_the_limit_named() -> None:
    plan = plan_realtime(RealtimeRequest(priority=50), UNPRIVILEGED)
    assert plan.priority == 0 and not plan.lock_memory
    assert len(plan.refusals) == 2
    assert "RLIMIT_RTPRIO is 0" in plan.refusals[0] and "CAP_SYS_NICE" in plan.refusals[0]
    assert "RLIMIT_MEMLOCK is 8192 KiB" in plan.refusals[1]


def test_an_rtprio_limit_allows_up_to_itself_and_unlimited_memlock_allows_locking() -> None:
    limits = ProcessLimits(rtprio=60, memlock=None, sys_nice=False, ipc_lock=False, cpus=frozenset({0, 1}))
    assert plan_realtime(RealtimeRequest(priority=60), limits) == plan_realtime(RealtimeRequest(60), limits)
    plan = plan_realtime(RealtimeRequest(priority=60, cpu=1), limits)
    assert (plan.priority, plan.cpu, plan.lock_memory, plan.refusals) == (60, 1, True, ())
    refused = plan_realtime(RealtimeRequest(priority=61), limits)
    assert refused.priority == 0 and refused.lock_memory and "RLIMIT_RTPRIO is 60" in refused.refusals[0]


def test_capabilities_allow_any_priority_and_locking_whatever_the_rlimits() -> None:
    limits = ProcessLimits(rtprio=0, memlock=65536, sys_nice=True, ipc_lock=True, cpus=frozenset({0}))
    plan = plan_realtime(RealtimeRequest(priority=MAX_FIFO_PRIORITY), limits)
    assert (plan.priority, plan.lock_memory, plan.refusals) == (MAX_FIFO_PRIORITY, True, ())
    assert plan_realtime(RealtimeRequest(priority=MAX_FIFO_PRIORITY + 1), limits).priority == 0


def test_a_cpu_outside_the_affinity_is_refused_and_the_priority_still_set() -> None:
    limits = ProcessLimits(rtprio=99, memlock=None, sys_nice=False, ipc_lock=False, cpus=frozenset({0, 1}))
    plan = plan_realtime(RealtimeRequest(priority=10, cpu=2), limits)
    assert (plan.priority, plan.cpu) == (10, None)
    assert plan.refusals == ("CPU 2: not one this process may run on (0, 1).",)
    pinned_only = plan_realtime(RealtimeRequest(cpu=0), limits)
    assert (pinned_only.priority, pinned_only.cpu, pinned_only.lock_memory) == (0, 0, False)


def test_process_limits_read_this_process() -> None:
    limits = process_limits()
    soft = resource.getrlimit(resource.RLIMIT_RTPRIO)[0]
    assert limits.rtprio == (MAX_FIFO_PRIORITY if soft == resource.RLIM_INFINITY else soft)
    assert limits.cpus == frozenset(os.sched_getaffinity(0))
    effective = int(next(line for line in Path("/proc/self/status").read_text().splitlines()
                         if line.startswith("CapEff:")).split()[1], 16)
    assert limits.sys_nice == bool(effective & (1 << CAP_SYS_NICE))


#: Runs argv[1:] without CAP_SYS_NICE (dropped from the bounding set: gone after exec, even for root;
#: refused without CAP_SETPCAP, when there is none to drop) and with RLIMIT_RTPRIO 0.
WITHOUT_RTPRIO = f"""
import ctypes, os, resource, sys
ctypes.CDLL(None, use_errno=True).prctl({PR_CAPBSET_DROP}, {CAP_SYS_NICE}, 0, 0, 0)
resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0))
os.execv(sys.argv[1], sys.argv[1:])
"""


def _child(priority: int, cpu: int, unprivileged: bool, claim_privilege: bool = False) -> dict:
    command = [sys.executable, "-c", CHILD, str(priority), str(cpu), "claim_privilege" if claim_privilege else "own"]
    if unprivileged:
        command = [sys.executable, "-c", WITHOUT_RTPRIO, *command]
    result = subprocess.run(command, capture_output=True, text=True, timeout=60, cwd=REPOSITORY,
                            env={**os.environ, "PYTHONPATH": str(REPOSITORY)})
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout)


def test_a_process_allowed_to_gets_sched_fifo_its_cpu_and_locked_memory() -> None:
    limits = process_limits()
    cpu = max(limits.cpus)
    child = _child(40, cpu, unprivileged=False)
    if limits.sys_nice or limits.rtprio >= 40:
        assert (child["policy"], child["priority"]) == (os.SCHED_FIFO, 40), child
        assert child["granted"][0] == 40 and "SCHED_FIFO priority 40" in child["summary"]
        # the helper thread runs one below, so that it is never preempted holding the interpreter lock
        assert child["helper"] == [os.SCHED_FIFO, 39] and child["helpers"] == 1, child
        assert "1 other thread at priority 39" in child["summary"], child
        # the Python thread runs on the same CPU, so that it runs only while the thread waits
        assert child["helper_cpus"] == [cpu] and child["companions"] == 1, child
        assert f"pinned to CPU {cpu} with its 1 Python thread," in child["summary"], child
    else:
        assert (child["policy"], child["priority"]) == (os.SCHED_OTHER, 0), child
        assert child["helper"] == [os.SCHED_OTHER, 0] and child["helpers"] == 0, child
        assert "RLIMIT_RTPRIO" in child["refusals"][0]
        # at normal scheduling it would share the CPU's time with the thread: it stays where it was
        assert child["helper_cpus"] == child["process_cpus"] and child["companions"] == 0, child
    assert child["cpus"] == [cpu] and child["granted"][1] == cpu
    assert child["granted"][2] == (limits.ipc_lock or limits.memlock is None)
    assert (child["locked_kib"] > 0) == child["granted"][2], child


def test_a_thread_left_on_any_cpu_leaves_its_python_threads_where_they_were() -> None:
    limits = process_limits()
    child = _child(40, -1, unprivileged=False)
    assert child["helper_cpus"] == child["process_cpus"] and child["companions"] == 0, child
    assert "Python thread" not in child["summary"], child
    if limits.sys_nice or limits.rtprio >= 40:
        assert child["helper"] == [os.SCHED_FIFO, 39], child


def test_without_cap_sys_nice_and_rtprio_0_the_thread_keeps_normal_scheduling_and_says_why() -> None:
    child = _child(50, -1, unprivileged=True)
    assert (child["policy"], child["priority"]) == (os.SCHED_OTHER, 0), child
    assert child["granted"][0] == 0
    assert child["helper"] == [os.SCHED_OTHER, 0] and child["helpers"] == 0, child
    assert child["helper_cpus"] == child["process_cpus"] and child["companions"] == 0, child
    assert "RLIMIT_RTPRIO is 0" in child["refusals"][0], child
    assert child["summary"].startswith("normal scheduling")
    assert "not granted: SCHED_FIFO priority 50: RLIMIT_RTPRIO is 0" in child["summary"]


@pytest.mark.parametrize("priority", [1, 50])
def test_a_refusal_by_the_kernel_itself_is_caught_and_said(priority: int) -> None:
    child = _child(priority, -1, unprivileged=True, claim_privilege=True)
    assert (child["policy"], child["priority"]) == (os.SCHED_OTHER, 0), child
    assert any(f"SCHED_FIFO priority {priority}: refused by the kernel" in text and "EPERM" in text
               for text in child["refusals"]), child


def test_a_cpu_latency_above_the_largest_is_refused_with_the_limit_named() -> None:
    plan = plan_realtime(RealtimeRequest(cpu_latency=MAX_CPU_LATENCY + 1), UNPRIVILEGED)
    assert plan.refusals == (f"CPU latency {MAX_CPU_LATENCY + 1} µs: above the largest, {MAX_CPU_LATENCY} µs.",)
    assert RealtimeRequest(cpu_latency=0).wanted and not RealtimeRequest().wanted


#: Holds a CPU latency through apply_realtime, says what it got, and keeps running until told to stop.
LATENCY_CHILD = """
import json, sys
from fsp_ros.core.realtime import RealtimeRequest, apply_realtime
outcome = apply_realtime(RealtimeRequest(cpu_latency=int(sys.argv[1])))
print(json.dumps({"held": outcome.cpu_latency, "summary": outcome.summary(), "refusals": list(outcome.refusals)}),
      flush=True)
sys.stdin.readline()
"""


def _kernel_cpu_latency() -> int:
    """The CPU latency the kernel keeps now (µs), as its QoS device reports it."""
    with open(CPU_LATENCY_DEVICE, "rb") as device:
        return int(struct.unpack("=i", device.read(4))[0])


def test_a_held_cpu_latency_is_in_force_while_the_process_runs_and_released_when_it_exits() -> None:
    readable = os.access(CPU_LATENCY_DEVICE, os.R_OK)
    before = _kernel_cpu_latency() if readable else None
    child = subprocess.Popen([sys.executable, "-c", LATENCY_CHILD, "3"], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                             text=True, env={**os.environ, "PYTHONPATH": str(REPOSITORY)})
    try:
        assert child.stdout is not None and child.stdin is not None
        said = json.loads(child.stdout.readline())
        if os.access(CPU_LATENCY_DEVICE, os.W_OK):
            assert said["held"] == 3 and "CPU latency held at 3 µs" in said["summary"], said
            assert before is not None and _kernel_cpu_latency() == min(3, before)  # the strictest request counts
        else:  # not root: one sentence says why, and nothing else changes
            assert said["held"] is None, said
            assert said["refusals"][0].startswith(f"CPU latency 3 µs: {CPU_LATENCY_DEVICE} refused"), said
        child.stdin.write("\n")
        child.stdin.flush()
        assert child.wait(timeout=30) == 0
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    if readable:
        assert _kernel_cpu_latency() == before  # released with the process
