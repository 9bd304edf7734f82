"""Report step beyond the paper: the reached-pose error a mismatched plant leaves, each mismatch alone,
with compensation from the model only and with the feedback correction (issue 12)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from matplotlib.ticker import NullFormatter

from fsp_ros.core.controller_settings import ControllerSettings
from fsp_ros.core.errors import ConfigError
from fsp_ros.core.hysteresis import HysteresisShape
from fsp_ros.core.motion import MotionLimits
from fsp_ros.core.plant import PlantMismatch
from fsp_ros.core.platform import default_config_path, node_parameters
from fsp_ros.core.simulation import HoldResult, HoldScenario, compare_corrections
from fsp_ros.tools.api import IK_SECTION
from fsp_ros.tools.report.content import FigureFile, Section, Table
from fsp_ros.tools.report.context import ReportContext
from fsp_ros.tools.report.plotting import new_figure, save_figure

#: Per-leg sign and share of the stiffness error, the spread of config/realistic_plant.yaml
#: (-8, +5, -5, +8, -6, +3 %) over its largest: stiffness error e gives s_i = 1 + e · pattern_i.
STIFFNESS_PATTERN = (-1.0, 0.625, -0.625, 1.0, -0.75, 0.375)
#: The move to the target: ten times ik_node's default limits, so that the run is mostly hold. The
#: held state does not depend on it (the hysteresis is rate-independent and the legs do not lag here).
MOVE_LIMITS = MotionLimits(max_linear_velocity=0.05, max_linear_acceleration=0.5, max_angular_velocity=0.5,
                           max_angular_acceleration=5.0)
#: Length of each run from the target request (s); the last ``HoldScenario.window`` of it is judged.
DURATION = 0.4
#: Curves of the figure: correction mode, label, colour, marker.
MODES = (("off", "model only (correction off)", "#d62728", "o"),
         ("integral", "integral correction", "#2ca02c", "s"))


@dataclass(frozen=True)
class MismatchKind:
    """One mismatch, alone: how a size becomes a plant, and the sizes the report sweeps."""

    key: str  # numbers.json name
    title: str
    axis: str  # x-axis label, with the unit shown
    unit: str  # the unit shown, after a size in the text
    shown: float  # factor from the SI size to the unit shown
    realistic: float  # the config/realistic_plant.yaml value (SI)
    full: tuple[float, ...]  # SI sizes of the full report
    quick: tuple[float, ...]  # of the quick one
    plant: Callable[[float], PlantMismatch]

    def __post_init__(self) -> None:
        if self.realistic not in self.full or self.realistic not in self.quick:
            raise ValueError(f"{self.key}: the realistic size {self.realistic} must be among the sizes swept")


KINDS = (
    MismatchKind("stiffness", "stack stiffness error", "largest stiffness error of a leg (%)", "%", 100.0, 0.08,
                 (0.02, 0.04, 0.08, 0.12, 0.16, 0.2), (0.02, 0.08, 0.2),
                 lambda size: PlantMismatch(stiffness_scale=tuple(1.0 + size * np.asarray(STIFFNESS_PATTERN)))),
    MismatchKind("payload", "payload error", "payload mass the model does not know (kg)", "kg", 1.0, 10.0,
                 (1.0, 2.5, 5.0, 10.0, 15.0, 20.0), (1.0, 10.0, 20.0),
                 lambda size: PlantMismatch(mass_offset=size)),
    MismatchKind("hysteresis", "PZT hysteresis", "hysteresis loop width (fraction of the free stroke)",
                 "of the free stroke", 1.0, 0.12,
                 (0.02, 0.05, 0.08, 0.12, 0.16, 0.2), (0.02, 0.12, 0.2),
                 lambda size: PlantMismatch(hysteresis=HysteresisShape(fraction=size))),
    MismatchKind("noise", "sensor noise", "leg-length sensor noise σ (nm)", "nm", 1e9, 0.5e-9,
                 (0.1e-9, 0.2e-9, 0.5e-9, 1e-9, 2e-9, 5e-9), (0.1e-9, 0.5e-9, 5e-9),
                 lambda size: PlantMismatch(noise_std=size)),
)


def _ik_parameters(context: ReportContext) -> tuple[dict[str, Any], str]:
    """ik_node's parameters from the report's configuration, else from the shipped one (and which)."""
    try:
        return node_parameters(context.config_path, IK_SECTION), context.config_path.name
    except ConfigError:
        return node_parameters(default_config_path(), IK_SECTION), default_config_path().name


def _nm(value: float) -> str:
    return f"{value * 1e9:.3g}"


def figure_plant_mismatch(context: ReportContext) -> Section:
    """Steady-state reached-pose error against each mismatch alone, correction off and integral."""
    platform = context.platform
    parameters, source = _ik_parameters(context)
    settings = ControllerSettings.from_parameters(parameters, limits=MOVE_LIMITS)
    scenario = HoldScenario(duration=DURATION, seed=context.seed)
    exact = compare_corrections(platform, PlantMismatch(), settings, scenario)
    sweeps: dict[str, list[tuple[float, dict[str, HoldResult]]]] = {}
    for kind in KINDS:
        swept = kind.quick if context.quick else kind.full
        sweeps[kind.key] = [(size, compare_corrections(platform, kind.plant(size), settings, scenario)) for size in swept]

    figure = new_figure(11.0, 8.0)
    panels = figure.subplots(2, 2)
    for panel, kind in zip(panels.ravel(), KINDS, strict=True):
        sizes = np.array([size for size, _ in sweeps[kind.key]])
        for mode, label, colour, marker in MODES:
            errors = np.array([runs[mode].position_rms for _, runs in sweeps[kind.key]])
            panel.plot(sizes * kind.shown, errors * 1e9, marker=marker, color=colour, linewidth=1.8, label=label)
        if kind.key == "noise":
            panel.plot(sizes * kind.shown, sizes * 1e9, linestyle="--", color="grey", linewidth=1.2,
                       label="sensor noise σ")
        else:
            panel.axhline(settings.command_deadband * 1e9, linestyle="--", color="grey", linewidth=1.2,
                          label="ik_node command deadband (a leg length)")
        panel.axvline(kind.realistic * kind.shown, color="black", linestyle=":", linewidth=1.0,
                      label="realistic_plant.yaml")
        panel.set_xscale("log")
        panel.set_yscale("log")
        panel.set_xticks(sizes * kind.shown, [f"{value:g}" for value in sizes * kind.shown])
        panel.xaxis.set_minor_formatter(NullFormatter())
        panel.set_xlim(sizes[0] * kind.shown / 1.25, sizes[-1] * kind.shown * 1.25)
        panel.set_xlabel(kind.axis)
        panel.set_ylabel("steady-state position error, RMS (nm)")
        panel.set_title(kind.title)
        panel.grid(alpha=0.3, which="both")
        panel.legend(fontsize=8, loc="center right", framealpha=0.9)
    figure.suptitle("Reached-pose error of a held target against each plant mismatch alone", fontsize=12)
    name = save_figure(figure, context.out_dir, "plant_mismatch.png")

    section = Section(title="Plant mismatch: model-only compensation against the feedback correction (beyond the paper)")
    offset = np.asarray(scenario.target_offset)
    section.paragraphs.append(
        f"The core controller (as ik_node runs it, settings from the `ik_node` section of `{source}`: "
        f"{settings.control_rate:g} Hz ticks, correction gain {settings.gain:g}/s) holds a target "
        f"({offset[0] * 1e3:g}, {offset[1] * 1e3:g}, {offset[2] * 1e3:g}) mm and "
        f"({offset[3] * 1e3:g}, {offset[4] * 1e3:g}, {offset[5] * 1e3:g}) mrad about home under gravity, "
        f"against the core plant with one mismatch at a time; a {scenario.sensor_rate:g} Hz sensor stream "
        f"feeds it back. The run is {scenario.duration:g} s from the request (the move takes "
        f"{exact['off'].move_duration:.2f} s); the error is the true reached pose of the platform origin "
        f"against the target, RMS over the last {scenario.window:g} s. Stiffness errors follow the per-leg "
        f"spread of `realistic_plant.yaml` scaled to the largest; the extra payload sits at the "
        f"configured centre of mass."
    )
    section.paragraphs.append(
        f"With no mismatch model-only compensation holds the target to round-off "
        f"({exact['off'].position_max:.1e} m), the correction to {exact['integral'].position_max:.1e} m. "
        f"Model-only errors grow in proportion to the mismatch; the correction removes them, down to the "
        f"sensor noise it passes on. At the sizes of `realistic_plant.yaml` (position RMS / orientation RMS):"
    )
    rows: list[tuple[str, ...]] = []
    for kind in KINDS:
        for size, runs in sweeps[kind.key]:
            off, integral = runs["off"], runs["integral"]
            rows.append((kind.title, f"{size * kind.shown:g}", _nm(off.position_rms), f"{off.orientation_rms * 1e9:.3g}",
                         _nm(integral.position_rms), _nm(integral.position_max),
                         f"{integral.orientation_rms * 1e9:.3g}"))
        off, integral = (dict(sweeps[kind.key])[kind.realistic][mode] for mode in ("off", "integral"))
        section.paragraphs.append(
            f"- {kind.title} {kind.realistic * kind.shown:g} {kind.unit}: "
            f"{_nm(off.position_rms)} nm / {off.orientation_rms * 1e9:.3g} nrad model only, "
            f"{_nm(integral.position_rms)} nm / {integral.orientation_rms * 1e9:.3g} nrad with the correction."
        )
        section.numbers.update({
            f"plant_{kind.key}_size": kind.realistic,
            f"plant_{kind.key}_off_position_rms": off.position_rms,
            f"plant_{kind.key}_off_orientation_rms": off.orientation_rms,
            f"plant_{kind.key}_integral_position_rms": integral.position_rms,
            f"plant_{kind.key}_integral_position_max": integral.position_max,
            f"plant_{kind.key}_integral_orientation_rms": integral.orientation_rms,
        })
    quiet = [runs["integral"].position_rms for kind in KINDS if kind.key != "noise" for _, runs in sweeps[kind.key]]
    section.paragraphs.append(
        f"Without sensor noise what the correction leaves ({_nm(min(quiet))}–{_nm(max(quiet))} nm) is what it "
        f"has not learnt yet by the end of the run (it shrinks by 1 - gain·Δt per sample). ik_node's command "
        f"deadband ({settings.command_deadband:g} m) does not hold it up: a command within the deadband of the "
        f"one in force is not sent (the one in force is sent again at the hold rate, {settings.hold_rate:g} Hz), "
        f"the feedback is compared with the commands sent, and the error the command in force leaves is "
        f"integrated up to once in full, so the next command sent takes it all and the loop does not cycle "
        f"(an exact plant stays at round-off). With noise the remainder is a fraction of σ (the integrator "
        f"averages over about 1/(gain·Δt) samples). Model-only compensation does not use the sensor: its "
        f"error under noise alone is of the order of the plant's equilibrium tolerance (at most a "
        f"thousandth of σ in the legs). Stiffness errors show mostly as a tilt (the orientation column), "
        f"which the correction removes as well."
    )
    section.numbers.update({
        "plant_exact_off_position_max": exact["off"].position_max,
        "plant_exact_integral_position_max": exact["integral"].position_max,
    })
    section.tables.append(Table(
        "Steady-state reached-pose error per mismatch (RMS over the last part of the hold)",
        ("mismatch", "size", "model only |Δp| (nm)", "model only angle (nrad)", "correction |Δp| (nm)",
         "correction max |Δp| (nm)", "correction angle (nrad)"),
        tuple(rows),
    ))
    section.figures.append(FigureFile(
        name, "Plant mismatch — steady-state position error of the held target (RMS, log scales) against each "
              "mismatch alone: model-only compensation (red) and the integral correction (green); dotted: "
              "the size in realistic_plant.yaml; dashed: ik_node's command deadband, or the sensor noise σ.",
    ))
    return section
