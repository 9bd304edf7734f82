"""One pose per call, as the 1 kHz loop asks: the float fast paths against the batched reference.

For each function the nodes call once per tick or feedback, the same stream of one-pose inputs (a
5 µm circle at 1 Hz sampled at 1 kHz about a pose off home, as in the plant benchmark) goes through
the function itself (its one-pose fast path) and through its ``*_batch`` reference, alternately,
each call timed on its own in CPU time of the calling thread (``time.thread_time``: what the call
costs the loop's core, without the time other processes on a shared machine take from it); the
table gives the median per call of each and their ratio, and the largest difference between the
two answers over the stream:

- ``solve_inverse`` (IK, statics, compensation) and ``judge`` (limits, the condition number's SVD),
  and the two together: ik_node's numerics of one tick;
- ``solve_forward`` by Newton from the last estimate (fk_node while its network is prepared, and
  the refinement of the hybrid);
- ``Plant.settle`` (load_simulator per command), with every mismatch off and with the mismatch of
  config/realistic_plant.yaml less its sensor noise; the reference is the same settle written with
  :func:`~fsp_ros.core.plant.reach_batch`: the linear step from the last equilibrium, then reach.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import numpy as np

from fsp_ros.core.command import Command, CommandPolicy, judge, judge_batch
from fsp_ros.core.forward import ForwardSolution, solve_forward, solve_forward_batch
from fsp_ros.core.kinematics import InverseSolution, solve_inverse, solve_inverse_batch
from fsp_ros.core.plant import Plant, PlantMismatch, PlantState, reach_batch
from fsp_ros.core.platform import Platform, load_platform
from fsp_ros.core.rotations import FloatArray, rpy_to_matrix
from fsp_ros.tools.benchmarks.plant import CENTRE, COMMAND_RATE, REALISTIC

TITLE = "One pose per call (one core): the float fast paths against the batched reference, same inputs"


def _circle(count: int) -> FloatArray:
    """Poses ``(count, 6)`` on a 5 µm circle at 1 Hz about CENTRE, sampled at 1 kHz."""
    phase = 2.0 * np.pi * np.arange(count) / COMMAND_RATE
    poses = np.tile(CENTRE, (count, 1))
    poses[:, 0] += 5e-6 * np.cos(phase)
    poses[:, 1] += 5e-6 * np.sin(phase)
    return poses


def _timed(call: Callable[[], object]) -> tuple[float, object]:
    """The thread's CPU time (s) ``call`` took, and its answer."""
    start = time.thread_time()
    result = call()
    return time.thread_time() - start, result


def _row(case: str, fast: list[float], reference: list[float], difference: float, of: str) -> dict[str, object]:
    fast_median, reference_median = float(np.median(fast)), float(np.median(reference))
    return {
        "case": case,
        "calls": len(fast),
        "fast path median (us)": fast_median * 1e6,
        "batched reference median (us)": reference_median * 1e6,
        "reference / fast": reference_median / fast_median,
        "max difference": difference,
        "difference of": of,
    }


def _side_by_side(
    count: int,
    fast: Callable[[int], object],
    reference: Callable[[int], object],
    difference: Callable[[object, object], float],
) -> tuple[list[float], list[float], float]:
    """Call ``fast(i)`` and ``reference(i)`` for each input, alternating which goes first; their
    per-call times (s) and the largest ``difference`` of their answers."""
    fast_times, reference_times, largest = [], [], 0.0
    for index in range(count):
        if index % 2:
            reference_time, expected = _timed(lambda: reference(index))
            fast_time, got = _timed(lambda: fast(index))
        else:
            fast_time, got = _timed(lambda: fast(index))
            reference_time, expected = _timed(lambda: reference(index))
        fast_times.append(fast_time)
        reference_times.append(reference_time)
        largest = max(largest, difference(got, expected))
    return fast_times, reference_times, largest


def _relative(a: FloatArray, b: FloatArray) -> float:
    return float(np.abs(a - b).max() / np.abs(b).max())


def _inverse_rows(platform: Platform, poses: FloatArray) -> list[dict[str, object]]:
    positions, rotations = poses[:, :3].copy(), rpy_to_matrix(poses[:, 3:])
    load = np.array([2.0, -1.0, -30.0, 0.1, 0.05, 0.0])
    policy, correction = CommandPolicy(), np.full(6, 1e-9)

    def forces(a: object, b: object) -> float:
        assert isinstance(a, InverseSolution) and isinstance(b, InverseSolution)
        return _relative(a.forces, b.forces)

    rows = [_row("solve_inverse (IK, statics, compensation)", *_side_by_side(
        len(poses),
        lambda i: solve_inverse(platform, positions[i], rotations[i], load),
        lambda i: solve_inverse_batch(platform, positions[i], rotations[i], load),
        forces,
    ), "forces, relative")]
    solutions = [solve_inverse(platform, positions[i], rotations[i], load) for i in range(len(poses))]

    def lengths(a: object, b: object) -> float:
        assert isinstance(a, list) and isinstance(b, list)
        first, second = a[0], b[0]
        assert isinstance(first, Command) and isinstance(second, Command)
        return _relative(first.lengths, second.lengths)

    rows.append(_row("judge (limits, condition number)", *_side_by_side(
        len(poses),
        lambda i: judge(platform, solutions[i], policy, correction),
        lambda i: judge_batch(platform, solutions[i], policy, correction),
        lengths,
    ), "commanded lengths, relative"))
    rows.append(_row("solve_inverse + judge (ik_node's tick)", *_side_by_side(
        len(poses),
        lambda i: judge(platform, solve_inverse(platform, positions[i], rotations[i], load), policy, correction),
        lambda i: judge_batch(platform, solve_inverse_batch(platform, positions[i], rotations[i], load), policy,
                              correction),
        lengths,
    ), "commanded lengths, relative"))
    return rows


def _forward_row(platform: Platform, poses: FloatArray) -> dict[str, object]:
    lengths = solve_inverse_batch(platform, poses[:, :3], rpy_to_matrix(poses[:, 3:])).lengths

    def difference(first: object, second: object) -> float:
        assert isinstance(first, ForwardSolution) and isinstance(second, ForwardSolution)
        same = (first.status[0], first.iterations[0]) == (second.status[0], second.iterations[0])
        return float(np.abs(first.poses[0] - second.poses[0]).max()) if same else np.inf

    return _row("solve_forward, Newton from the last estimate", *_side_by_side(
        len(poses) - 1,
        lambda i: solve_forward(platform, lengths[i + 1][None], method="newton", initial=poses[i]),
        lambda i: solve_forward_batch(platform, lengths[i + 1][None], method="newton", initial=poses[i]),
        difference,
    ), "poses (m, rad; inf: status or iterations differ)")


def _settle_row(platform: Platform, name: str, mismatch: PlantMismatch, poses: FloatArray) -> dict[str, object]:
    solution = solve_inverse_batch(platform, poses[:, :3], rpy_to_matrix(poses[:, 3:]))
    fast, reference = Plant(platform, mismatch), Plant(platform, mismatch)
    wrench = np.zeros(6)
    last: list[tuple[PlantState, FloatArray]] = []

    def reference_settle() -> PlantState:
        """Plant.settle written with reach_batch (no sensor blur: exact, to the default tolerance)."""
        free = reference.free_lengths()
        initial = None if not last else last[0][0].poses[0] + np.linalg.solve(last[0][0].jacobian[0], free - last[0][1])
        state = reach_batch(reference.true_platform, free, wrench, initial=initial, stiffness=reference.stiffness)
        if state.converged[0]:
            last[:] = [(state, free)]
        return state

    def step(index: int) -> None:
        for plant in (fast, reference):
            plant.command(solution.commanded_lengths[index], solution.voltages[index], index / COMMAND_RATE)

    fast.command(solution.commanded_lengths[0], solution.voltages[0], 0.0)
    reference.command(solution.commanded_lengths[0], solution.voltages[0], 0.0)
    fast.settle(wrench)
    reference_settle()
    fast_times, reference_times, largest = [], [], 0.0
    for index in range(1, len(poses)):
        step(index)
        fast_time, got = _timed(lambda: fast.settle(wrench))
        reference_time, expected = _timed(reference_settle)
        fast_times.append(fast_time)
        reference_times.append(reference_time)
        assert isinstance(got, PlantState) and isinstance(expected, PlantState)
        largest = max(largest, float(np.abs(got.poses[0] - expected.poses[0]).max()))
    return _row(f"Plant.settle, {name}", fast_times, reference_times, largest, "reached poses (m, rad)")


def run(quick: bool) -> list[dict[str, object]]:
    platform = load_platform()
    poses = _circle(300 if quick else 3000)
    quiet = dataclasses.replace(REALISTIC, noise_std=0.0, sensor_resolution=0.0)
    return [
        *_inverse_rows(platform, poses),
        _forward_row(platform, poses),
        _settle_row(platform, "every mismatch off (the model)", PlantMismatch(), poses),
        _settle_row(platform, "config/realistic_plant.yaml mismatch less its sensor noise", quiet, poses),
    ]
