"""Report steps: LM against BP on fair terms (equal epochs, equal wall time) and Table 5 (predicted pose)."""

from __future__ import annotations

import numpy as np

from fsp_ros.core.forward import solve_forward
from fsp_ros.core.rotations import FloatArray
from fsp_ros.learning.dataset import pose_lengths
from fsp_ros.learning.network import TrainingHistory, pose_errors
from fsp_ros.tools.report import paper
from fsp_ros.tools.report.content import Comparison, FigureFile, Section, Table
from fsp_ros.tools.report.context import ReportContext
from fsp_ros.tools.report.figures_ik import example_pose
from fsp_ros.tools.report.networks import HIDDEN, bp, goal_text, lm, spread, spread_text
from fsp_ros.tools.report.plotting import COLOURS, new_figure, save_figure

#: The runs compared, with their labels and colours: (network, rule) -> (label, colour).
RUNS = {
    ("lm", "goal"): ("LM, paper's goal + validation stop", COLOURS["compensated"]),
    ("lm", "no_goal"): ("LM, validation stop only", COLOURS["ideal"]),
    ("bp", "early"): ("BP, paper's goal + validation stop", COLOURS["near_boundary"]),
    ("bp", "equal_epochs"): ("BP, LM's epochs, no validation stop", COLOURS["uncompensated"]),
    ("bp", "equal_time"): ("BP, LM's wall time, no validation stop", "#9467bd"),
}


def _history(context: ReportContext, network: str, rule: str, seed: int | None = None) -> TrainingHistory:
    return (lm(context, seed, rule) if network == "lm" else bp(context, seed, rule))[1]


def figures_fair_baseline(context: ReportContext) -> Section:
    """LM against BP: at the paper's rules, at equal epochs and at equal wall time, over seeds."""
    seeds = context.seeds
    by_epoch = new_figure(8.0, 4.8)
    axes = by_epoch.subplots()
    styles = {("lm", "goal"): {"linewidth": 5.0, "alpha": 0.55}, ("lm", "no_goal"): {"linewidth": 1.4},
              ("bp", "early"): {"linewidth": 5.0, "alpha": 0.55}, ("bp", "equal_epochs"): {"linewidth": 1.4}}
    for key, style in styles.items():
        history = _history(context, *key)
        label, colour = RUNS[key]
        epochs = np.arange(1, len(history.validation_mse) + 1)
        axes.loglog(epochs, history.validation_mse, color=colour, label=f"{label} (stops at {history.epochs})",
                    **style)
        axes.loglog(epochs[-1], history.validation_mse[-1], "o", color=colour, markeredgecolor="k", markersize=7)
    axes.axhline(paper.BEST_VALIDATION_MSE, color="k", linestyle=":", linewidth=1.2,
                 label=f"paper's best validation MSE {paper.BEST_VALIDATION_MSE}")
    axes.set_xlabel("epoch + 1 (log scale; dots: where each run stopped)")
    axes.set_ylabel("validation MSE (normalised units)")
    axes.set_title(f"Fig B1 — LM against BP per epoch (seed {context.seed}, H = {HIDDEN})", fontsize=10)
    axes.grid(alpha=0.3, which="both")
    axes.legend(fontsize=7.5, loc="center right", bbox_to_anchor=(1.0, 0.42))
    epoch_name = save_figure(by_epoch, context.out_dir, "figb1_lm_bp_per_epoch.png")

    by_time = new_figure(8.0, 4.8)
    axes = by_time.subplots()
    for key in (("lm", "no_goal"), ("bp", "equal_time")):
        history = _history(context, *key)
        label, colour = RUNS[key]
        axes.loglog(np.maximum(history.elapsed, 1e-4), history.validation_mse, color=colour, linewidth=1.4,
                    label=label)
    axes.axhline(paper.BEST_VALIDATION_MSE, color="k", linestyle=":", linewidth=1.2,
                 label=f"paper's best validation MSE {paper.BEST_VALIDATION_MSE}")
    axes.set_xlabel("wall time since training started (s, measured on this machine)")
    axes.set_ylabel("validation MSE (normalised units)")
    axes.set_title(f"Fig B2 — LM against BP at equal wall time (seed {context.seed}; measured, varies by run)",
                   fontsize=10)
    axes.grid(alpha=0.3, which="both")
    axes.legend(fontsize=7.5, loc="lower left")
    time_name = save_figure(by_time, context.out_dir, "figb2_lm_bp_equal_time.png")

    mse = {key: [_history(context, *key, seed).best_validation_mse for seed in seeds] for key in RUNS}
    rows = []
    for key, (label, _) in RUNS.items():
        histories = [_history(context, *key, seed) for seed in seeds]
        rows.append((label, spread_text([float(h.epochs) for h in histories], ".0f"),
                     spread_text([h.wall_time for h in histories], ".2f"), spread_text(mse[key])))
    early_epochs = [float(_history(context, "bp", "early", seed).epochs) for seed in seeds]
    section = Section(title="LM against BP at equal epochs and equal time")
    section.paragraphs.append(
        f"With the paper's rules BP's validation stop ends it after {spread_text(early_epochs, '.0f')} "
        f"epochs, a fraction of a second, while LM without a goal trains for seconds, so their MSE ratio "
        f"mostly measures the stopping rule. Here BP also gets LM's epochs (no validation stop) and LM's "
        f"wall time (no validation stop, stopped when the seed's LM run took as long), for "
        f"{len(seeds)} seeds; both return their best validation epoch."
    )
    section.tables.append(Table(
        f"Training runs, mean [smallest–largest] over {len(seeds)} seeds",
        ("run", "epochs", "wall time (s)", "best validation MSE"), tuple(rows),
        "Epochs and MSEs of the equal-time runs, and every wall time, are measured and vary from run to run.",
    ))
    section.figures.append(FigureFile(
        epoch_name, "Fig B1 — validation MSE per epoch of LM (with and without the goal) and BP (early "
        "stopped, and run for LM's epochs): per epoch, LM is orders of magnitude ahead."))
    section.figures.append(FigureFile(
        time_name, "Fig B2 — validation MSE against measured wall time, LM and BP given the same time "
        "(this figure plots measured time and differs between runs).", timed=True))
    notes = {
        "early": "BP's validation stop and LM's goal end the two runs at different points; this ratio measures "
                 "the stopping rules as much as the methods",
        "equal_epochs": "per epoch LM solves a damped Gauss-Newton system, BP takes one gradient step",
        "equal_time": "BP runs many more (cheaper) epochs in the same time; the ratio is measured, so it varies "
                      "between runs",
    }
    for rule, text, reference in (("early", "both at the paper's rules", ("lm", "goal")),
                                  ("equal_epochs", "equal epochs", ("lm", "no_goal")),
                                  ("equal_time", "equal wall time", ("lm", "no_goal"))):
        ratios = [b / a for a, b in zip(mse[reference], mse[("bp", rule)], strict=True)]
        separated = max(mse[reference]) < min(mse[("bp", rule)])
        section.comparisons.append(Comparison(
            f"LM against BP, {text} (validation MSE)", "LM: faster convergence and a smaller MSE",
            f"LM {spread_text(mse[reference])} vs BP {spread_text(mse[('bp', rule)])}: BP/LM ×{spread_text(ratios, '.3g')}",
            "agrees" if separated else "not resolved (seed ranges overlap)", notes[rule],
        ))
        section.numbers[f"bp_over_lm_{rule}"] = spread(ratios)[0]
        if rule == "equal_time":
            section.timed_numbers.add(f"bp_over_lm_{rule}")
    return section


def table_predicted_pose(context: ReportContext) -> Section:
    """Table 5: the predicted initial pose (the Table 3 pose) per method, against the true pose."""
    platform = context.platform
    truth = example_pose(context)
    legs = pose_lengths(platform, truth[None, :])
    estimates = {
        f"LM network (goal {goal_text(context.goal)}), seed {seed}": lm(context, seed)[0].predict(legs)[0]
        for seed in context.seeds
    }
    estimates[f"BP network (seed {context.seed})"] = bp(context)[0].predict(legs)[0]
    estimates["Newton-Raphson from home"] = solve_forward(platform, legs, method="newton").poses[0]
    estimates[f"hybrid (seed {context.seed} LM + Newton)"] = solve_forward(
        platform, legs, method="hybrid", network=lm(context)[0]).poses[0]

    def cells(pose: FloatArray) -> tuple[str, ...]:
        return (*(f"{value * 1e3:.6f}" for value in pose[:3]), *(f"{np.rad2deg(value):.6f}" for value in pose[3:]))

    rows = [("true (Table 3 pose)", *cells(truth), "—", "—")]
    lm_errors = []
    for label, estimate in estimates.items():
        error = pose_errors(estimate[None, :], truth[None, :])
        rows.append((label, *cells(estimate), f"{error['position'][0]:.3e}", f"{np.rad2deg(error['orientation'][0]):.3e}"))
        if label.startswith("LM"):
            lm_errors.append(float(error["position"][0]))
    section = Section(title="Table 5: the predicted initial pose")
    section.paragraphs.append(
        f"The paper's Table 5 (the pose predicted from the initial pose's leg lengths, trained to the goal "
        f"{paper.TRAINING_GOAL:g}) is not in its text. Ours: the leg lengths of the Table 3 pose (x = "
        f"{truth[0] * 1e3:.1f} mm, y = {truth[1] * 1e3:.1f} mm, z = {truth[2] * 1e3:.1f} mm, no rotation) fed to "
        f"each method. LM position error over {len(context.seeds)} seeds: {spread_text(lm_errors, '.3e')} m."
    )
    section.tables.append(Table(
        "Table 5: predicted initial pose (x, y, z in mm; roll, pitch, yaw in degrees)",
        ("method", "x", "y", "z", "roll", "pitch", "yaw", "‖Δp‖ (m)", "attitude error (deg)"), tuple(rows),
    ))
    section.numbers["table5_lm_mean_position_error"] = spread(lm_errors)[0]
    return section
