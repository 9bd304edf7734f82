"""A held target in closed loop without ROS: the core :class:`Controller` driving the core :class:`Plant`
the way ik_node and load_simulator run them, and the reached-pose error that is left.

One clock (s). The controller ticks at ``control_rate`` (``t_k = k / control_rate``); the sensor
samples the plant at ``sensor_rate`` (``t_j = j / sensor_rate``): the sensor stream of load_simulator,
:class:`~fsp_ros.core.sensor.SensorStream`, each sample stamped with its instant and delivered
``feedback_latency`` later. At one instant the order is:

1. the feedback delivered by then goes to :meth:`Controller.on_feedback` (stamp = sampling instant);
2. the load_wrench of that instant (the disturbance the plant is under, as a force sensor reports
   it) goes to :meth:`Controller.set_disturbance`;
3. the tick; the command it sends (:attr:`TickResult.sent`, the controller's ``command_deadband`` and
   ``hold_rate`` rule that ik_node publishes by) acts on the plant at once (lengths ``L`` and voltages
   ``V`` together);
4. the sensor's sample of that instant, if any: :meth:`Plant.advance`, :meth:`Plant.settle` under the
   true payload plus the disturbance, :meth:`Plant.measure`. While the legs' free lengths and the
   disturbance are exactly those of the last equilibrium, that equilibrium is the answer again and is
   not solved anew; the sensor still reads it afresh.

A sample taken at a tick's instant is therefore seen by the next tick: the one-tick transport delay
of the nodes. The run starts with the target requested at ``t = 0`` from home, so the move to it
(under the settings' motion limits) is part of the run and the stacks carry its voltage history.

The reached-pose error of each sample is the true reached pose (the plant's equilibrium, not the
sensor's reading) against the target pose of the platform origin: position ``‖Δp‖`` (m) and the
angle of ``R_targetᵀ R_reached`` (rad). :func:`compare_corrections` runs one scenario with the
correction ``off`` (compensation from the model alone) and ``integral`` (the report's plant figure);
:func:`plant_comparison` gives the README demo table's three runs (exact plant; a mismatched plant
from load_simulator's parameters, model only and corrected) with ik_node's parameters, each
:class:`HoldResult` carrying the table's columns: steady-state RMS and max (m, rad), settling time
(s) and peak voltage (V).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fsp_ros.core.command import Refusal
from fsp_ros.core.controller import Controller
from fsp_ros.core.controller_settings import CORRECTIONS, ControllerSettings
from fsp_ros.core.errors import ConfigError, PoseError
from fsp_ros.core.loads import LoadProfile
from fsp_ros.core.motion import MotionLimits, origin_poses
from fsp_ros.core.plant import Plant, PlantMismatch
from fsp_ros.core.platform import Platform
from fsp_ros.core.rotations import FloatArray, matrix_to_rpy, rpy_to_matrix
from fsp_ros.core.sensor import SensorStream


@dataclass(frozen=True)
class HoldScenario:
    """One held target: where, under which load, for how long, with what sensor (SI units)."""

    # target of the pivot frame about its home pose: x, y, z (m), roll, pitch, yaw (rad, fixed-axis X-Y-Z)
    target_offset: tuple[float, float, float, float, float, float] = (0.5e-3, -0.25e-3, 0.5e-3, 1e-3, -0.5e-3, 1.5e-3)
    load: LoadProfile = field(default_factory=LoadProfile)  # disturbance on top of gravity (nominal: none)
    duration: float = 0.4  # s, from the target request to the end of the run
    window: float = 0.1  # s, the last part of the run the steady-state error is taken over
    sensor_rate: float = 1000.0  # Hz, the sensor stream's rate
    settle_band: float = 1e-9  # m, position error the settling time waits for
    seed: int = 0  # the sensor noise's generator

    def __post_init__(self) -> None:
        if len(self.target_offset) != 6 or not all(math.isfinite(value) for value in self.target_offset):
            raise ConfigError(f"target_offset must be 6 finite numbers, got {self.target_offset!r}")
        for name in ("duration", "window", "sensor_rate", "settle_band"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"{name} must be a finite number > 0, got {value!r}")
        if not self.window <= self.duration:
            raise ConfigError(f"window {self.window} s must not be longer than duration {self.duration} s")


@dataclass(frozen=True)
class HoldResult:
    """What a held target came to: the error at every sensor sample and its steady state (SI units)."""

    times: FloatArray  # (N,) instants of the sensor samples, s
    position_errors: FloatArray  # (N,) ‖p_reached - p_target‖ of the platform origin, m (NaN: no equilibrium)
    orientation_errors: FloatArray  # (N,) angle of R_targetᵀ R_reached, rad (NaN: no equilibrium)
    position_rms: float  # m, over the samples of the last ``window``
    position_max: float  # m, over the same samples
    orientation_rms: float  # rad
    orientation_max: float  # rad
    settling_time: float  # s from the request until the position error stays within settle_band (NaN: never)
    move_duration: float  # s, the move from home to the target (the hold follows)
    peak_voltage: float  # V, largest drive voltage of any command that acted
    target_pose: FloatArray  # (6,) target of the platform origin [x, y, z, roll, pitch, yaw], m / rad
    reached_pose: FloatArray  # (6,) the last sample's true reached pose
    reached_lengths: FloatArray  # (6,) its geometric leg lengths, m
    commanded_lengths: FloatArray  # (6,) the last command that acted, m
    correction: FloatArray  # (6,) the controller's correction at the end, m
    commands: int  # commands that acted on the plant
    refused_ticks: int  # ticks that held the last command (refused)
    unmatched_feedback: int  # samples the controller had no command for
    failed_samples: int  # samples where the plant found no equilibrium


def simulate_hold(
    platform: Platform, mismatch: PlantMismatch, settings: ControllerSettings, scenario: HoldScenario | None = None
) -> HoldResult:
    """Run ``scenario`` (default :class:`HoldScenario`) with the controller's model ``platform`` and
    ``settings`` against a plant that differs from it by ``mismatch``; PoseError if the target is refused.

    Deterministic for a given scenario (its seed draws the sensor noise).
    """
    scenario = HoldScenario() if scenario is None else scenario
    controller = Controller(platform, settings)
    plant = Plant(platform, mismatch)
    stream: SensorStream[float] = SensorStream(plant, scenario.sensor_rate, np.random.default_rng(scenario.seed))
    stream.restart(0.0)
    half_sample = 0.5 / scenario.sensor_rate
    offset = np.asarray(scenario.target_offset, dtype=np.float64)
    target_position = platform.home_position + settings.pivot + offset[:3]
    target_rotation = rpy_to_matrix(offset[3:])
    origin = origin_poses(target_position[None], target_rotation[None], settings.pivot)[0]
    target_pose = np.concatenate([origin, matrix_to_rpy(target_rotation)])
    load = scenario.load
    constant = np.zeros(6) if load.kind == "nominal" else None

    def disturbance(time: float) -> FloatArray:
        """The disturbance at ``time`` (s), turned with the platform's last reached orientation."""
        if constant is not None:
            return constant
        reached = plant.reached
        rotation = target_rotation if reached is None else rpy_to_matrix(reached.poses[0, 3:])
        return np.asarray(load.wrench(time, rotation), dtype=np.float64)

    controller.set_disturbance(disturbance(0.0), 0.0)
    refusal = controller.request(target_position, target_rotation, 0.0)
    if refusal is not None:
        raise PoseError(f"target {scenario.target_offset} about home refused: {refusal.reason}")
    move_duration = 0.0 if controller.pending is None else controller.pending.trajectory.duration

    last_tick = round(scenario.duration * settings.control_rate)
    last_sample = math.floor(scenario.duration * scenario.sensor_rate + 1e-9)
    times: list[float] = []
    poses: list[FloatArray] = []  # reached pose of each sample, NaN where there was no equilibrium
    applied: FloatArray | None = None
    reached_pose = np.full(6, np.nan)
    reached_lengths = np.full(6, np.nan)
    peak_voltage = -math.inf
    commands = refused = failed = 0
    tick = sample = 0
    while tick <= last_tick or sample <= last_sample:
        tick_time = tick / settings.control_rate
        sample_time = sample / scenario.sensor_rate
        if tick <= last_tick and (sample > last_sample or tick_time <= sample_time):
            for reading in stream.delivered(tick_time):
                controller.on_feedback(reading.measured, reading.stamp, tick_time)
            controller.set_disturbance(disturbance(tick_time), tick_time)
            result = controller.tick(tick_time)
            tick += 1
            if result is None:
                continue
            if isinstance(result.verdict, Refusal):
                refused += 1
            sent = result.sent
            if sent is not None:
                plant.command(sent.lengths, sent.voltages, tick_time)
                applied = sent.lengths
                peak_voltage = max(peak_voltage, float(np.max(sent.voltages)))
                commands += 1
            continue
        sample += 1
        state = stream.sample_if_due(sample_time, sample_time, disturbance(sample_time), half_sample)
        if state is None:
            continue
        times.append(sample_time)
        if not state.converged[0]:
            failed += 1
            poses.append(np.full(6, np.nan))
            continue
        reached_pose, reached_lengths = state.poses[0], state.lengths[0]
        poses.append(reached_pose)

    sample_times = np.asarray(times, dtype=np.float64)
    position_errors, orientation_errors = pose_errors(np.reshape(poses, (-1, 6)), target_pose)
    steady = sample_times >= scenario.duration - scenario.window - 1e-12
    return HoldResult(
        times=sample_times,
        position_errors=position_errors,
        orientation_errors=orientation_errors,
        position_rms=_rms(position_errors[steady]),
        position_max=float(np.max(position_errors[steady])),
        orientation_rms=_rms(orientation_errors[steady]),
        orientation_max=float(np.max(orientation_errors[steady])),
        settling_time=settling_time(sample_times, position_errors, scenario.settle_band),
        move_duration=move_duration,
        peak_voltage=peak_voltage,
        target_pose=target_pose,
        reached_pose=np.asarray(reached_pose, dtype=np.float64),
        reached_lengths=np.asarray(reached_lengths, dtype=np.float64),
        commanded_lengths=np.full(6, np.nan) if applied is None else applied,
        correction=controller.correction.copy(),
        commands=commands,
        refused_ticks=refused,
        unmatched_feedback=controller.feedback_unmatched,
        failed_samples=failed,
    )


def pose_errors(reached: FloatArray, target: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Position errors ``‖Δp‖`` (m) and rotation angles of ``R_targetᵀ R_reached`` (rad), ``(N,)`` each,
    of reached poses ``(N, 6)`` against one target pose ``(6,)`` (NaN rows give NaN)."""
    positions = np.linalg.norm(reached[:, :3] - target[:3], axis=1)
    relative = np.matmul(rpy_to_matrix(target[3:]).T, rpy_to_matrix(reached[:, 3:]))
    skew = np.stack([relative[:, 2, 1] - relative[:, 1, 2], relative[:, 0, 2] - relative[:, 2, 0],
                     relative[:, 1, 0] - relative[:, 0, 1]], axis=1)
    trace = relative[:, 0, 0] + relative[:, 1, 1] + relative[:, 2, 2]
    angles = np.arctan2(0.5 * np.linalg.norm(skew, axis=1), (trace - 1.0) / 2.0)
    return np.asarray(positions, dtype=np.float64), np.asarray(angles, dtype=np.float64)


def _rms(values: FloatArray) -> float:
    return float(np.sqrt(np.mean(np.square(values))))


def settling_time(times: FloatArray, errors: FloatArray, band: float) -> float:
    """The first instant (s) from which every error (m) stays within ``band`` (m); NaN if the last does not."""
    outside = np.flatnonzero(~(errors <= band))  # NaN counts as outside
    if len(outside) == 0:
        return float(times[0]) if len(times) else math.nan
    last = int(outside[-1])
    return math.nan if last == len(times) - 1 else float(times[last + 1])


def compare_corrections(
    platform: Platform,
    mismatch: PlantMismatch,
    settings: ControllerSettings,
    scenario: HoldScenario | None = None,
    corrections: Sequence[str] = CORRECTIONS,
) -> dict[str, HoldResult]:
    """The same held target with each of ``corrections`` (default ``integral`` and ``off``), by name.

    ``off`` is compensation from the model alone, ``integral`` adds the feedback correction; every
    other setting and the sensor's noise draws (same seed) are the same.
    """
    return {
        mode: simulate_hold(platform, mismatch, dataclasses.replace(settings, correction_mode=mode), scenario)
        for mode in corrections
    }


def plant_comparison(
    platform: Platform,
    controller_parameters: Mapping[str, Any],
    plant_parameters: Mapping[str, Any],
    scenario: HoldScenario | None = None,
    limits: MotionLimits | None = None,
) -> dict[str, HoldResult]:
    """The README demo's three runs of one held target: ``exact`` (the plant of the paper, correction
    off), ``model_only`` and ``corrected`` (the plant of ``plant_parameters``, correction off and integral).

    ``controller_parameters`` are ik_node's flat parameters (:meth:`ControllerSettings.from_parameters`,
    with ``limits`` if given); ``plant_parameters`` load_simulator's (``plant.*``, ``noise_std``, and
    ``feedback_rate`` as the sensor rate when it streams), e.g. the ``/**/load_simulator`` section of
    ``config/realistic_plant.yaml``.
    """
    base = HoldScenario() if scenario is None else scenario
    changes: dict[str, Any] = {}
    if plant_parameters.get("feedback_stream", False) and "feedback_rate" in plant_parameters:
        changes["sensor_rate"] = float(plant_parameters["feedback_rate"])
    run = dataclasses.replace(base, **changes)
    settings = ControllerSettings.from_parameters(controller_parameters, limits=limits)
    mismatch = PlantMismatch.from_parameters(plant_parameters)
    compared = compare_corrections(platform, mismatch, settings, run)
    return {
        "exact": simulate_hold(platform, PlantMismatch(), dataclasses.replace(settings, correction_mode="off"), run),
        "model_only": compared["off"],
        "corrected": compared["integral"],
    }
