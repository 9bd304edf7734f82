"""The load simulator's plant: the cost of one step with every mismatch off and on, against 1 kHz.

One step is what load_simulator does per command: :meth:`Plant.command` (with its voltage),
:meth:`Plant.settle` under the load, :meth:`Plant.measure`. The commands follow a 1 kHz circle of
a few micrometres about a pose, compensated by the model (ik_node's commands with the
correction off). The peer is the path before the Plant: :func:`reach` warm-started from the pose
the previous command reached, plus the noise-free reading.
"reached - setpoint" is the largest distance of the reached platform origin from the commanded
pose over the run, the error model-only compensation leaves (lag transients included).
"""

from __future__ import annotations

import numpy as np

from fsp_ros.core.hysteresis import HysteresisShape
from fsp_ros.core.kinematics import solve_inverse
from fsp_ros.core.plant import Plant, PlantMismatch, feedback_lengths, reach
from fsp_ros.core.platform import Platform, load_platform
from fsp_ros.core.rotations import rpy_to_matrix
from fsp_ros.tools.benchmarks import median_seconds

TITLE = "Plant step (one core): every mismatch off and on, and the 1 kHz command rate it must hold"

#: The mismatch of config/realistic_plant.yaml.
REALISTIC = PlantMismatch(
    stiffness_scale=(0.92, 1.05, 0.95, 1.08, 0.94, 1.03),
    mass_offset=10.0,
    com_offset=(0.004, 0.003, 0.0),
    hysteresis=HysteresisShape(0.12, 10, 0.25),
    actuator_time_constant=1e-3,
    feedback_latency=1e-3,
    noise_std=5e-10,
    sensor_resolution=1e-10,
)
CENTRE = np.array([0.012, -0.008, 0.281, 0.03, -0.05, 0.07])
COMMAND_RATE = 1000.0  # Hz


def _commands(platform: Platform, count: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Poses on a 5 um circle at 1 Hz sampled at 1 kHz, their compensated lengths and voltages."""
    phase = 2.0 * np.pi * np.arange(count) / COMMAND_RATE
    poses = np.tile(CENTRE, (count, 1))
    poses[:, 0] += 5e-6 * np.cos(phase)
    poses[:, 1] += 5e-6 * np.sin(phase)
    solution = solve_inverse(platform, poses[:, :3], rpy_to_matrix(poses[:, 3:]))
    return poses, solution.commanded_lengths, solution.voltages


def _plant_row(platform: Platform, name: str, mismatch: PlantMismatch, count: int, repeats: int) -> dict[str, object]:
    poses, lengths, voltages = _commands(platform, count)
    rng = np.random.default_rng(0)
    plant = Plant(platform, mismatch)
    wrench = np.zeros(6)
    worst = 0.0
    for index in range(count):  # one pass for the accuracy, from the plant's start
        plant.command(lengths[index], voltages[index], index / COMMAND_RATE)
        state = plant.settle(wrench)
        plant.measure(state, rng)
        worst = max(worst, float(np.linalg.norm(state.poses[0, :3] - poses[index, :3])))
    step = iter(range(10**9))

    def one_step() -> None:
        index = next(step)
        plant.command(lengths[index % count], voltages[index % count], (count + index) / COMMAND_RATE)
        plant.measure(plant.settle(wrench), rng)

    seconds = median_seconds(one_step, repeats, count)
    return _row(name, len(mismatch.active()), seconds, worst)


def _row(name: str, active: int, seconds: float, worst: float) -> dict[str, object]:
    return {
        "plant": name,
        "mismatches on": active,
        "step median (us)": seconds * 1e6,
        "steps/s": 1.0 / seconds,
        "headroom at 1 kHz": 1.0 / (seconds * COMMAND_RATE),
        "holds 1 kHz": "yes" if seconds * COMMAND_RATE < 1.0 else "no",
        "reached - setpoint max (nm)": worst * 1e9,
    }


def run(quick: bool) -> list[dict[str, object]]:
    platform = load_platform()
    count = 200 if quick else 2000
    repeats = 3 if quick else 7
    rows = [
        _plant_row(platform, "Plant, every mismatch off (the model)", PlantMismatch(), count, repeats),
        _plant_row(platform, "Plant, config/realistic_plant.yaml mismatch", REALISTIC, count, repeats),
    ]
    poses, lengths, _ = _commands(platform, count)
    last = reach(platform, lengths[0]).poses[0]
    worst = 0.0
    for index in range(count):
        state = reach(platform, lengths[index], np.zeros(6), initial=last)
        last = state.poses[0]
        worst = max(worst, float(np.linalg.norm(last[:3] - poses[index, :3])))
    step = iter(range(10**9))

    def peer_step() -> None:  # warm-started from the pose the previous command reached, as the node did
        index = next(step) % count
        feedback_lengths(reach(platform, lengths[index], np.zeros(6), initial=poses[index - 1]))

    rows.append(_row("peer: reach() from the last pose + reading (no Plant, no predictor)", 0,
                     median_seconds(peer_step, repeats, count), worst))
    return rows
