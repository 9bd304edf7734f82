"""Figures of the controller, from the core alone (no ROS): a limited move, and a mismatched plant held
by the feedback correction.

``python -c "from fsp_ros.tools.report.figures_controller import write; write('doc/figures')"``
writes ``controller_move.png`` and ``controller_correction.png``.

The plant of the second figure is the model with a softer stack (true stiffness 0.8 k),
3 kg more payload with its centre of mass off-centre, a sensor with 1 nm of noise sampled every
10 ms and delivered 3 ms late, and a 100 N step at 1 s that ik_node learns from ``load_wrench``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from fsp_ros.core.command import Command, CommandPolicy
from fsp_ros.core.controller import Controller
from fsp_ros.core.controller_settings import ControllerSettings
from fsp_ros.core.motion import MotionLimits
from fsp_ros.core.rotations import rotations_about
from fsp_ros.core.plant import reach
from fsp_ros.core.platform import Platform, load_platform
from fsp_ros.core.rotations import FloatArray
from fsp_ros.tools.report.plotting import COLOURS, new_figure, save_figure

RATE = ControllerSettings().control_rate  # Hz, ik_node's
#: The mismatched plant's feedback: every 10 ms, 3 ms late, 1 nm noise.
FEEDBACK_PERIOD, LATENCY, NOISE = 0.010, 0.003, 1e-9
STEP = np.array([0.0, 0.0, -100.0, 0.0, 0.0, 0.0])  # N, at STEP_TIME
STEP_TIME = 1.0  # s


def settings(correction_mode: str = "integral") -> ControllerSettings:
    """The shipped controller settings (ik_node's defaults) at the figure's tick rate."""
    return ControllerSettings(control_rate=RATE, correction_mode=correction_mode)


def mismatched(platform: Platform) -> Platform:
    """The plant of the correction figure: stack 0.8 k, 3 kg more payload at an off-centre CoM."""
    return platform.replace(elastic_modulus=platform.elastic_modulus * 0.8, mass=platform.mass + 3.0,
                            com=np.array([0.004, -0.002, 0.01]))


def hold_errors(platform: Platform, plant: Platform, correction: str, seconds: float,
                seed: int = 0) -> tuple[FloatArray, FloatArray]:
    """Times (s) and the largest leg error ``|ℓ_plant - ℓ_s|`` (m) while holding a target."""
    controller = Controller(platform, settings(correction))
    target = platform.home_position + np.array([0.002, -0.001, 0.002])
    controller.request(target, rotations_about(np.array([0.01, 0.0, 0.02]), np.ones(1))[0], 0.0)
    rng = np.random.default_rng(seed)
    pending: list[tuple[float, FloatArray, float]] = []
    pose = None
    times, errors = [], []
    every = round(FEEDBACK_PERIOD * RATE)
    for k in range(round(seconds * RATE)):
        now = k / RATE
        disturbance = STEP if now >= STEP_TIME else np.zeros(6)
        controller.set_disturbance(disturbance, now)
        result = controller.tick(now)
        if result is None or k % every:
            continue
        command = _in_force(controller)
        state = reach(plant, command.lengths, disturbance, initial=pose)
        pose = state.poses[0]
        pending.append((now + LATENCY, state.lengths[0] + rng.normal(0.0, NOISE, 6), now))
        while pending and pending[0][0] <= now + 1.0 / RATE:
            _, measured, stamp = pending.pop(0)
            controller.on_feedback(measured, stamp, now)
        times.append(now)
        errors.append(float(np.max(np.abs(state.lengths[0] - command.geometric_lengths))))
    return np.array(times), np.array(errors)


def _in_force(controller: Controller) -> Command:
    """The command at the plant: the last one the controller sent."""
    assert controller.command is not None, controller.last_refusal
    return controller.command


def move_figure(platform: Platform, out_dir: Path) -> str:
    """Setpoint and leg rates of a 10 mm, 3 degree move at 1 kHz."""
    controller = Controller(platform, settings())
    rotation = rotations_about(np.array([0.0, 0.0, math.radians(3.0)]), np.ones(1))[0]
    controller.request(platform.home_position + np.array([0.010, 0.0, 0.0]), rotation, 0.0)
    times, positions, yaws, commands = [], [], [], []
    k = 0
    while k == 0 or controller.state.value == "moving":
        result = controller.tick(k / RATE)
        assert result is not None
        times.append(k / RATE)
        positions.append(result.position[0])
        yaws.append(math.degrees(math.atan2(result.rotation[1, 0], result.rotation[0, 0])))
        commands.append(_in_force(controller).lengths)
        k += 1
    t = np.array(times)
    rates = np.diff(np.array(commands), axis=0) * RATE
    figure = new_figure(7.5, 5.0)
    top, bottom = figure.subplots(2, 1, sharex=True)
    top.plot(t, np.array(positions) * 1e3 - platform.home_position[0] * 1e3, label="x (mm)", color=COLOURS["nominal"])
    top.plot(t, yaws, label="yaw (deg)", color=COLOURS["step"])
    top.set_ylabel("setpoint")
    top.legend(loc="lower right")
    top.set_title("A 10 mm, 3 degree move: one profile, both axes arrive together")
    for leg in range(6):
        bottom.plot(t[1:], rates[:, leg] * 1e3, label=f"leg {leg + 1}")
    for sign in (1, -1):
        bottom.axhline(sign * platform.max_leg_velocity * 1e3, color=COLOURS["limit"], linestyle="--", linewidth=0.8)
    bottom.set_ylabel("commanded leg rate (mm/s)")
    bottom.set_xlabel("time (s)")
    bottom.legend(ncol=6, fontsize="small", loc="lower center")
    return save_figure(figure, out_dir, "controller_move.png")


def correction_figure(platform: Platform, out_dir: Path) -> str:
    """Leg error of the mismatched plant with the correction on and off."""
    plant = mismatched(platform)
    figure = new_figure(7.5, 4.0)
    axes = figure.subplots()
    for mode, colour in (("off", COLOURS["uncompensated"]), ("integral", COLOURS["compensated"])):
        t, errors = hold_errors(platform, plant, mode, 2.0)
        late = errors[t > STEP_TIME + 0.5]
        axes.semilogy(t, np.maximum(errors, 1e-12) * 1e9, color=colour,
                      label=f"feedback_correction {mode}: {np.max(late) * 1e9:.1f} nm after the step")
    axes.axhline(3 * NOISE * 1e9, color=COLOURS["limit"], linestyle="--", linewidth=0.8, label="3 x sensor noise")
    axes.axvline(STEP_TIME, color="grey", linewidth=0.6)
    axes.set_xlabel("time (s); 100 N step at 1 s")
    axes.set_ylabel("largest leg error |l - l_s| (nm)")
    axes.set_title("Mismatched plant held by the correction (stack 0.8 k, +3 kg off-centre, 1 nm noise, 3 ms late)",
                   fontsize="medium")
    axes.legend(fontsize="small")
    return save_figure(figure, out_dir, "controller_correction.png")


def write(out_dir: str | Path) -> list[str]:
    """Both figures into ``out_dir``; their file names."""
    directory = Path(out_dir)
    directory.mkdir(parents=True, exist_ok=True)
    platform = load_platform()
    return [move_figure(platform, directory), correction_figure(platform, directory)]
