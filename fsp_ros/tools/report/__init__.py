"""Reproduce the paper's tables and figures: PNGs plus one report.md that compares the numbers.

:func:`generate_report` runs every :data:`STEPS` entry in order (each one figure or table group of
the paper), reporting progress per step, then writes ``report.md`` and ``numbers.json``. All
numbers come from the core modules; the steps only arrange and plot them.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from fsp_ros.core.errors import ConfigError, FspError
from fsp_ros.core.platform import Platform, default_config_path, load_parameters_file
from fsp_ros.learning.dataset import workspaces_from_parameters
from fsp_ros.tools.api import ik_node_policy
from fsp_ros.tools.report import (
    figures_baseline,
    figures_constants,
    figures_fk,
    figures_ik,
    figures_noise,
    figures_plant,
    figures_saturation,
    paper,
    singular,
)
from fsp_ros.tools.report.content import Section
from fsp_ros.tools.report.context import FULL, QUICK, ReportContext
from fsp_ros.tools.report.document import NUMBERS_NAME, REPORT_NAME, render_report, write_numbers


TITLE = ("Reproduction of Su, Hou, Liu (2026), 'Modeling and analysis of forward and inverse "
         "kinematics for a flexible Stewart platform'")


@dataclass(frozen=True)
class Step:
    """One unit of the report: a figure or table group of the paper."""

    title: str
    run: Callable[[ReportContext], Section]


#: The report, in the order report.md shows it.
STEPS: tuple[Step, ...] = (
    Step("Tables 1-2 (parameters, hinges)", figures_ik.tables_platform),
    Step("Fig 9 (hinge layout)", figures_constants.figure_hinges),
    Step("What the constants were fitted to (cos α fit)", figures_constants.constants_fitted),
    Step("Table 3 (example pose)", figures_ik.table_example_pose),
    Step("Fig 12 (manipulability map)", figures_ik.figure_manipulability_map),
    Step("Figs 13-14 (ellipsoids)", figures_ik.figure_ellipsoids),
    Step("Figs 15-17 (disturbances)", figures_ik.figures_disturbance),
    Step("Saturation maps (beyond Figs 15-17)", figures_saturation.figures_saturation),
    Step("Figs 5-6 (hidden-size grid search, sample-size ablation, all seeds)", figures_fk.figures_network_design),
    Step("Figs 7-8 (LM network on our test sets)", figures_fk.figures_generalisation),
    Step("Near-singular test set", singular.figures_near_singular),
    Step("Fig 18 (Newton-Raphson, matrix trap)", figures_fk.figure_newton),
    Step("Figs 19-20 (BP network)", figures_fk.figures_bp),
    Step("Figs 21-23 (LM network)", figures_fk.figures_lm),
    Step("LM against BP at equal epochs and equal time", figures_baseline.figures_fair_baseline),
    Step("Table 5 (predicted initial pose)", figures_baseline.table_predicted_pose),
    Step("Hybrid solver (beyond the paper)", figures_fk.figures_hybrid),
    Step("FK under sensor noise (beyond the paper)", figures_noise.figure_sensor_noise),
    Step("Table 6 (FK computation time, training time)", figures_fk.table_timing),
    Step("Plant mismatch (beyond the paper)", figures_plant.figure_plant_mismatch),
)


@dataclass(frozen=True)
class ReportResult:
    """What :func:`generate_report` wrote."""

    report: Path  # report.md
    files: tuple[str, ...]  # every file written, relative to the output directory
    sections: tuple[Section, ...]
    step_seconds: tuple[float, ...]  # wall time of each step, in STEPS order


def _max_condition(config_path: Path) -> float:
    """ik_node's max_condition_number from the file, or its default without an ik_node section."""
    return float(ik_node_policy(config_path).max_condition)


def load_context(out_dir: str | Path, quick: bool, config: str | Path | None, seed: int,
                 goal: float | None = paper.TRAINING_GOAL) -> ReportContext:
    """Read and validate the configuration, create the output directory; FspError on failure."""
    config_path = Path(config) if config is not None else default_config_path()
    if goal is not None and not (math.isfinite(goal) and goal >= 0.0):
        raise ConfigError(f"the training goal must be a finite MSE >= 0, got {goal!r}")
    try:
        parameters = load_parameters_file(config_path)
        platform = Platform.from_parameters(parameters)
        workspaces = workspaces_from_parameters(parameters)
        max_condition = _max_condition(config_path)
    except ConfigError as error:  # YAML parser messages span several lines: keep one
        raise ConfigError(" ".join(str(error).split())) from error
    directory = Path(out_dir)
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise FspError(f"cannot create output directory {directory}: {error.strerror}") from error
    return ReportContext(
        platform=platform, workspaces=workspaces, config_path=config_path,
        out_dir=directory, quick=quick, seed=seed, settings=QUICK if quick else FULL, goal=goal,
        max_condition=max_condition,
    )


def generate_report(
    out_dir: str | Path,
    quick: bool = False,
    config: str | Path | None = None,
    seed: int = 0,
    progress: Callable[[str], None] = lambda line: None,
    goal: float | None = paper.TRAINING_GOAL,
) -> ReportResult:
    """Run every step and write the report into ``out_dir``; ``progress`` gets one line per step.

    ``goal`` is the training-MSE goal of the paper-reproduction networks (normalised units; the
    paper's 1e-6 by default, None for none); the no-goal variant is reported next to it anyway.
    """
    context = load_context(out_dir, quick, config, seed, goal)
    sections: list[Section] = []
    seconds: list[float] = []
    started = time.perf_counter()
    for index, step in enumerate(STEPS, start=1):
        progress(f"[{index:2d}/{len(STEPS)}] {step.title} ...")
        begin = time.perf_counter()
        sections.append(step.run(context))
        seconds.append(time.perf_counter() - begin)
        progress(f"        done in {seconds[-1]:.1f} s")
    files = [figure.name for section in sections for figure in section.figures]
    files += [REPORT_NAME, NUMBERS_NAME]
    mode = "quick (smaller grids, fewer epochs, fewer seeds)" if quick else "full"
    timed = [figure.name for section in sections for figure in section.figures if figure.timed]
    preamble = [
        (f"Generated by `python -m fsp_ros report` ({mode}, seeds {', '.join(str(s) for s in context.seeds)}, "
        f"training goal {'none' if goal is None else f'{goal:g}'}) from `{context.config_path.name}` "
        f"(platform digest `{context.platform.digest[:12]}`). Every number below is computed by the "
        f"package's core modules; the paper's values are quoted from its text (its tables and figures "
        f"are not available). SI units unless a column says otherwise."),
        "The geometry, the PZT constants, the Table 3 pose and the test sets are ours (the paper's tables "
        "are not available): the closing table says for every number whether one of our constants was "
        "fitted to it. With one seed every number and figure is the same from run to run, except measured "
        "times: Table 6, the wall-time columns and " + (", ".join(f"`{name}`" for name in timed) or "no figure")
        + ", which plot measured time.",
    ]
    report_path = context.out_dir / REPORT_NAME
    report_path.write_text(render_report(TITLE, preamble, sections, files), encoding="utf-8")
    write_numbers(context.out_dir / NUMBERS_NAME, sections,
                  {"quick": quick, "seed": seed, "seeds": context.seeds, "goal": goal,
                   "config": context.config_path.name, "platform_digest": context.platform.digest,
                   "timed_figures": timed,
                   "timed_numbers": sorted(key for section in sections for key in section.timed_numbers)})
    progress(f"report written to {report_path} in {time.perf_counter() - started:.1f} s")
    return ReportResult(report_path, tuple(files), tuple(sections), tuple(seconds))
