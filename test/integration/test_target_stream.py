"""A target stream three times faster than the control rate, into the shipped layout (ik_node in a
process of its own, the other three nodes in one control_suite process), shipped parameters.

However fast targets arrive, ik_node's tick keeps running: the commands it publishes (stamped with
their tick's time) leave no gap longer than :data:`MAX_GAP` while the stream lasts (the largest is
printed), and the hold goes on at hold_rate after it. Every target is counted: received, valid, and then either
planned into a move (started or refused) or coalesced into a newer one. No command steps faster
than ``leg.max_velocity``.

The gaps are judged on the commands' own stamps, not on when the probe received them: the probe
shares the two cores and may fall behind; it takes every command from a deep reliable queue.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped
from rclpy.qos import QoSProfile
from ros_harness import Harness, ros_context, shipped_parameters_file, target_pose
from sensor_msgs.msg import JointState

from fsp_ros.core.platform import Platform, load_parameters_file
from fsp_ros.nodes import CONTROL_LOOP, status_keys
from fsp_ros.nodes.messages import stamp_seconds
from fsp_ros.tools.processes import SHIPPED_LAYOUT, NodeProcesses

STREAM_RATE = 3000.0  # Hz
STREAM = 3.0  # s
#: s between consecutive commands while the stream lasts: the issue's aim. Measured 2.7-5.1 ms (the
#: largest gap of each of six runs on the quiet two-core machine) and 3.6-6.8 ms (two runs) beside two busy
#: processes. Before the tick took the targets itself and the runner froze the objects that live as
#: long as the process, a stream stalled the commands 15-85 ms a few times in 3 s (a backlog of
#: target callbacks ahead of the tick, a full collection of 38 ms); before the targets were taken in
#: batches a 1 kHz stream left gaps of 0.73 s, a 4 kHz one no command at all.
MAX_GAP = 0.020
START = 120.0  # s; the nodes starting on a loaded two-core machine
HELD = 1.5  # s of the hold after the stream that are judged
TARGET_DEPTH = 1000  # ik_node's shipped target_depth (a reliable writer keeps what is not acknowledged)
#: ik_node's status values printed with the figures
REPORTED = (status_keys.REALTIME_SCHEDULING, status_keys.TICKS_MISSED_TOTAL, status_keys.TICK_INTERVAL_P99,
            status_keys.TICK_COMPUTE_P99, status_keys.LAST_PLANNING_TIME, status_keys.TICKS_HELD,
            status_keys.COMMANDS_RATE_LIMITED, status_keys.MOVE_TIME_LOST, status_keys.LAST_REJECTION)


def _stream(targets: object, home_height: float, sent: list[float]) -> None:
    """Publish ``STREAM_RATE * STREAM`` targets on an absolute schedule (late ones are caught up),
    each on a ±5 mm circle; ``sent`` gets the wall-clock time (s) of the first and the last."""
    period = 1.0 / STREAM_RATE
    count = int(STREAM_RATE * STREAM)
    start = time.perf_counter()
    for index in range(count):
        delay = start + index * period - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        now = time.time_ns()
        if index in (0, count - 1):
            sent.append(now * 1e-9)
        stamp = rclpy.time.Time(nanoseconds=now).to_msg()
        targets.publish(target_pose(home_height, 2 * math.pi * index / 2000.0, stamp))  # type: ignore[attr-defined]


def _counts(status: dict[str, str]) -> dict[str, int]:
    keys = (status_keys.TARGETS_RECEIVED, status_keys.TARGETS_VALID, status_keys.MOVES_STARTED,
            status_keys.MOVES_REFUSED, status_keys.TARGETS_COALESCED)
    return {key: int(status[key]) for key in keys}


def _values(rig: Harness, condition: object = None) -> dict[str, str]:
    status = rig.fresh_status("/ik_node", condition or (lambda _: True))  # type: ignore[arg-type]
    return {item.key: item.value for item in status.values}


def test_a_3_khz_target_stream_never_starves_the_tick(platform: Platform, colcon_install, fk_model_file,
                                                      tmp_path) -> None:
    count = int(STREAM_RATE * STREAM)
    ik_parameters = load_parameters_file(shipped_parameters_file(), "/**/ik_node")
    hold_rate = float(ik_parameters["hold_rate"])  # Hz
    with ros_context() as (context, domain), NodeProcesses(colcon_install, domain, tmp_path / "logs") as nodes:
        nodes.start_control_loop(SHIPPED_LAYOUT, ["-p", f"model_path:={fk_model_file}"])
        rig = Harness(context)
        try:
            commands: list[JointState] = rig.collect(JointState, "leg_lengths", QoSProfile(depth=50_000))
            targets = rig.publisher(PoseStamped, "target_pose", QoSProfile(depth=TARGET_DEPTH))
            seen = {f"/{name}" for name in CONTROL_LOOP}
            assert rig.spin_until(lambda: seen <= set(rig.diagnostics) and not nodes.exited(), START), (
                nodes.exited(), nodes.log_tails())
            rig.wait_connected(targets, "leg_lengths", timeout=START)
            before = _counts(_values(rig))

            sent: list[float] = []
            streamer = threading.Thread(target=_stream, args=(targets, platform.home_height, sent), daemon=True)
            streamer.start()
            assert rig.spin_until(lambda: not streamer.is_alive(), STREAM * 20.0), "the stream did not end"
            assert len(sent) == 2

            def all_counted(status: object) -> bool:
                values = {item.key: item.value for item in status.values}  # type: ignore[attr-defined]
                if values.get(status_keys.MOTION_STATE) != "holding":
                    return False
                counts = _counts(values)
                return counts[status_keys.TARGETS_RECEIVED] - before[status_keys.TARGETS_RECEIVED] >= count

            # the setpoint catches up with the last target, then holds
            after_status = _values(rig, all_counted)
            after = _counts(after_status)
            held_from = rig.now()
            # until a command stamped after the window arrives: a loaded probe may lag its queue by seconds
            rig.spin_until(lambda: rig.now() > held_from + HELD and bool(commands)
                           and stamp_seconds(commands[-1].header.stamp) > held_from + HELD, timeout=30.0)
            assert not nodes.exited(), nodes.log_tails()
        finally:
            rig.close()

    delta = {key: after[key] - before[key] for key in after}
    # every target arrived and was valid; each was planned (started or refused) or coalesced, none lost
    assert delta[status_keys.TARGETS_RECEIVED] == count, delta
    assert delta[status_keys.TARGETS_VALID] == count, delta
    planned_or_coalesced = (delta[status_keys.MOVES_STARTED] + delta[status_keys.MOVES_REFUSED]
                            + delta[status_keys.TARGETS_COALESCED])
    assert planned_or_coalesced == count, delta
    assert delta[status_keys.MOVES_STARTED] > 0, delta

    times = np.array([stamp_seconds(m.header.stamp) for m in commands])
    lengths = np.array([m.position for m in commands])
    assert np.all(np.isfinite(lengths)) and np.all(np.diff(times) > 0.0)
    first, last = sent
    # judged from the first command that moved (until the first target's move starts, the hold's
    # commands come at hold_rate) to the last target sent
    held = lengths[np.flatnonzero(times < first)[-1]]
    moving = np.flatnonzero((times >= first) & np.any(lengths != held, axis=1))
    assert moving.size, "no command moved during the stream"
    judged = times[moving[0]:np.flatnonzero(times <= last)[-1] + 1]
    gaps = np.diff(judged)
    print(f"{count} targets in {last - first:.2f} s: {len(judged)} commands, largest gaps "
          f"{np.round(np.sort(gaps)[-3:] * 1e3, 1)} ms, median {np.median(gaps) * 1e3:.2f} ms; {delta}; "
          + ", ".join(f"{key} {after_status.get(key)}" for key in REPORTED))
    assert gaps.max() <= MAX_GAP, (gaps.max(), np.sort(gaps)[-5:])
    # no step faster than the leg velocity limit over the interval it spans
    steps = np.max(np.abs(np.diff(lengths, axis=0)), axis=1)
    assert np.all(steps <= platform.max_leg_velocity * np.diff(times) * 1.01 + 1e-12), steps.max()
    # the hold goes on after the stream: at least half of hold_rate while the probe listened on
    hold = times[(times >= held_from) & (times <= held_from + HELD)]
    assert len(hold) >= 0.5 * hold_rate * HELD, len(hold)
