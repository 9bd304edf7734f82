"""Report steps of the forward-kinematics half of the paper: Figs 5-8, 18-23 and Table 6."""

from __future__ import annotations

import numpy as np
from matplotlib.ticker import LogLocator

from fsp_ros.core.forward import DEFAULT_TOLERANCE, TRAP_CONDITION, FkStatus, newton_trace, solve_forward
from fsp_ros.core.kinematics import solve_inverse
from fsp_ros.core.rotations import FloatArray
from fsp_ros.learning.dataset import (
    WORKSPACE_NAMES,
    PoseSet,
    pose_lengths,
    sample_pose_set,
)
from fsp_ros.learning.network import FkNetwork, TrainingHistory, pose_errors, relative_errors
from fsp_ros.tools.benchmarks import median_seconds
from fsp_ros.tools.report import paper
from fsp_ros.tools.report.content import Comparison, FigureFile, Section, Table, relative_difference
from fsp_ros.tools.report.context import ReportContext
from fsp_ros.tools.report.networks import (
    HIDDEN,
    VARIANT_LABELS,
    best_by_spread,
    bp,
    goal_of,
    goal_text,
    lm,
    spread,
    spread_text,
    test_sets,
)
from fsp_ros.tools.report.plotting import COLOURS, new_figure, save_figure
from fsp_ros.tools.report.singular import NEAR_SINGULAR, SET_LABELS, near_singular_set, statics_condition

#: Names of the pose components and the unit their values are shown in.
COMPONENTS = ("x", "y", "z", "roll", "pitch", "yaw")
#: Table 6 row of the bare LM network evaluation (no residual check).
PREDICT_ONLY = "lm network evaluation only"
#: Half-widths of the random Newton starts searched for a matrix trap: ±150 mm, ±1.2 rad (~69°).
TRAP_SEARCH_WIDTHS = np.array([0.15] * 3 + [1.2] * 3)
#: Forward-kinematics methods of Table 6, with the network each uses.
TIMED_METHODS = (("newton", None), ("bp", "bp"), ("lm", "lm"), ("hybrid", "lm"))
#: Colours of the two LM stopping rules in the design figures.
VARIANT_COLOURS = {"goal": "#1f77b4", "no_goal": "#d62728"}
#: How much larger than the nominal error the paper's "only slightly" can be (our reading).
SLIGHT_GROWTH = 2.0


def _epochs_note(context: ReportContext) -> str:
    return (f"at most {context.settings.epochs} epochs" +
            (" (quick report; the full report trains up to 1000)" if context.quick else ""))


def _units_note(context: ReportContext) -> str:
    nominal = context.workspaces["nominal"]
    return (f"one normalised unit is half the training range: ~{nominal.position * 1e3:.3g} mm or "
            f"~{np.rad2deg(nominal.angle):.3g}°")


def _design_values(context: ReportContext, variant: str) -> dict[str, dict[int, list[TrainingHistory]]]:
    grid = {hidden: [lm(context, seed, variant, hidden=hidden)[1] for seed in context.seeds]
            for hidden in paper.HIDDEN_SIZES}
    ablation = {samples: [lm(context, seed, variant, samples=samples)[1] for seed in context.seeds]
                for samples in paper.SAMPLE_SIZES}
    return {"grid": grid, "ablation": ablation}


def _band(axes: object, xs: list[int], values: FloatArray, colour: str, label: str) -> None:
    """Mean line, min-max band and the single seeds of ``values`` (candidates × seeds)."""
    axes.fill_between(xs, values.min(axis=1), values.max(axis=1), color=colour, alpha=0.18, linewidth=0)  # type: ignore[attr-defined]
    axes.semilogy(xs, values.mean(axis=1), "o-", color=colour, label=label)  # type: ignore[attr-defined]
    for column in values.T:
        axes.semilogy(xs, column, ".", color=colour, markersize=4, alpha=0.7)  # type: ignore[attr-defined]


def figures_network_design(context: ReportContext) -> Section:
    """Figs 5-6: validation MSE against hidden-layer size, test MSE against sample size, over seeds."""
    settings, seeds = context.settings, context.seeds
    studies = {variant: _design_values(context, variant) for variant in ("goal", "no_goal")}
    hidden_sizes, sample_sizes = list(paper.HIDDEN_SIZES), list(paper.SAMPLE_SIZES)
    figure = new_figure(12.0, 4.8)
    left, right = figure.subplots(1, 2)
    verdicts: dict[str, tuple[int, str]] = {}
    for variant, study in studies.items():
        label = f"{VARIANT_LABELS[variant]} (goal {goal_text(goal_of(context, variant))})"
        validation = np.array([[h.best_validation_mse for h in study["grid"][size]] for size in hidden_sizes])
        test = np.array([[h.best_test_mse for h in study["ablation"][size]] for size in sample_sizes])
        _band(left, hidden_sizes, validation, VARIANT_COLOURS[variant], label)
        _band(right, sample_sizes, test, VARIANT_COLOURS[variant], label)
        verdicts[f"grid_{variant}"] = best_by_spread(hidden_sizes, validation.tolist(), paper.BEST_HIDDEN)
        verdicts[f"ablation_{variant}"] = best_by_spread(sample_sizes, test.tolist(), paper.BEST_SAMPLE_SIZE)
    left.semilogy([paper.BEST_HIDDEN], [paper.BEST_VALIDATION_MSE], "x", color="k", markersize=10,
                  markeredgewidth=2, label=f"paper: minimum {paper.BEST_VALIDATION_MSE} at H = {paper.BEST_HIDDEN}")
    left.set_xticks(hidden_sizes)
    left.set_xlabel("hidden-layer neurons H")
    left.set_ylabel("best-epoch validation MSE (normalised units)")
    left.set_title("Fig 5 — grid search over the hidden-layer size")
    right.axvline(paper.BEST_SAMPLE_SIZE, color="k", linestyle=":", label=f"paper: best at {paper.BEST_SAMPLE_SIZE}")
    right.set_xticks(sample_sizes)
    right.set_xlabel("data-set size (samples, split 7:1:2)")
    right.set_ylabel("best-epoch test MSE (normalised units)")
    right.set_title(f"Fig 6 — sample-size ablation (H = {HIDDEN})")
    for axes in (left, right):
        axes.grid(alpha=0.3, which="both")
    left.legend(fontsize=7.5, loc="lower left")
    right.legend(fontsize=7.5, loc="upper right")
    figure.suptitle(f"Lines: mean over {len(seeds)} seeds; bands: smallest to largest seed; dots: single seeds",
                    fontsize=9)
    name = save_figure(figure, context.out_dir, "fig05_06_network_design.png")

    section = Section(title="Figures 5-6: hidden-layer grid search and sample-size ablation")
    section.paragraphs.append(
        f"Levenberg-Marquardt training ({_epochs_note(context)}, validation early stop) on "
        f"{settings.samples} nominal poses for each H, and on each data-set size with H = {HIDDEN}, for "
        f"{len(seeds)} seeds ({', '.join(str(seed) for seed in seeds)}: data set, split and initial "
        f"weights) and two stopping rules: with the paper's training goal (MSE "
        f"{goal_text(context.goal)}) and without a goal. MSE is over the six outputs in the network's "
        f"normalised [-1, 1] units ({_units_note(context)}); the paper does not state its units. A "
        f"verdict 'agrees' needs the paper's choice to beat every other candidate on every seed; "
        f"overlapping seed ranges are 'not resolved'."
    )
    section.paragraphs.append(
        f"Where the paper contradicts itself: its procedure (step 3) uses {paper.BEST_HIDDEN} hidden "
        f"neurons and a training goal of {paper.TRAINING_GOAL_ALTERNATIVE:g}, the MATLAB paragraph of the "
        f"same section {paper.HIDDEN_IN_MATLAB_TEXT} neurons and a goal of {paper.TRAINING_GOAL:g} (which the "
        f"forward-kinematics section repeats); both give an LM 'learning rate' of 0.01, which trainlm does "
        f"not have (it has mu). Its best validation MSE {paper.BEST_VALIDATION_MSE} is three orders of "
        f"magnitude above either goal: on noise-free data a network stopped at a training MSE of 1e-6 "
        f"validates near 1e-6 (ours: see the table), so the paper's MSE is in other units or its training "
        f"did not reach its goal. We use H = {HIDDEN} and the goal {goal_text(context.goal)}."
    )
    rows = []
    for variant, study in studies.items():
        for kind, label in (("grid", "hidden size"), ("ablation", "samples")):
            for value, histories in study[kind].items():
                rows.append((label, str(value), VARIANT_LABELS[variant],
                             spread_text([h.best_validation_mse for h in histories]),
                             spread_text([h.best_test_mse for h in histories]),
                             spread_text([float(h.epochs) for h in histories], ".0f"),
                             spread_text([h.wall_time for h in histories], ".2f")))
    section.tables.append(Table(
        f"Grid search and ablation: mean [smallest–largest] over {len(seeds)} seeds",
        ("study", "value", "stopping rule", "validation MSE", "test MSE", "epochs run", "wall time (s)"),
        tuple(rows),
        "Wall times are measured on this machine and vary from run to run; every other number is "
        "deterministic in the seed.",
    ))
    section.figures.append(FigureFile(
        name, f"Fig 5 (left) — best-epoch validation MSE per hidden-layer size; Fig 6 (right) — test "
        f"MSE per data-set size; blue with the paper's goal {goal_text(context.goal)}, red without a "
        f"goal; mean, range and single seeds. Log scales; cross and dotted line: the paper.",
    ))
    for variant in ("goal", "no_goal"):
        best_hidden, verdict = verdicts[f"grid_{variant}"]
        at_30 = [h.best_validation_mse for h in studies[variant]["grid"][paper.BEST_HIDDEN]]
        best_values = [h.best_validation_mse for h in studies[variant]["grid"][best_hidden]]
        section.comparisons.append(Comparison(
            f"hidden-layer grid search 10..50 ({VARIANT_LABELS[variant]})",
            f"best H = {paper.BEST_HIDDEN}, validation MSE {paper.BEST_VALIDATION_MSE}",
            f"lowest mean at H = {best_hidden} ({spread_text(best_values)}); H = 30: {spread_text(at_30)}",
            verdict,
            ("with the goal every H stops as soon as its training MSE reaches the goal, so every H "
             "validates near the goal and the search cannot rank them" if variant == "goal" else
             "without a goal, LM on noise-free data keeps improving with H (no overfitting shows); "
             "MSE units differ (ours normalised, the paper's unstated)"),
        ))
        best_samples, verdict = verdicts[f"ablation_{variant}"]
        at_best = [h.best_test_mse for h in studies[variant]["ablation"][best_samples]]
        section.comparisons.append(Comparison(
            f"sample-size ablation 200..2000 ({VARIANT_LABELS[variant]})", f"best at {paper.BEST_SAMPLE_SIZE}",
            f"lowest mean at {best_samples} (test MSE {spread_text(at_best)})", verdict,
            "each size is a different random sample; the verdict is read from the seeds' spread",
        ))
        section.numbers[f"grid_best_hidden_{variant}"] = float(best_hidden)
        section.numbers[f"ablation_best_samples_{variant}"] = float(best_samples)
    for seed in seeds:
        section.numbers[f"lm_validation_mse_seed{seed}"] = lm(context, seed, "goal")[1].best_validation_mse
    return section


def _seed_errors(context: ReportContext, data: PoseSet) -> list[dict[str, FloatArray]]:
    """Pose errors of the main LM network of every seed on one pose set."""
    return [pose_errors(lm(context, seed)[0].predict(data.lengths), data.poses) for seed in context.seeds]


def figures_generalisation(context: ReportContext) -> Section:
    """Figs 7-8: position and attitude errors of the LM networks on our test sets, over seeds."""
    sets = dict(test_sets(context))
    singular = near_singular_set(context)
    if len(singular):
        sets[NEAR_SINGULAR] = singular
    names = [*WORKSPACE_NAMES, *([NEAR_SINGULAR] if len(singular) else [])]
    per_seed = {name: _seed_errors(context, sets[name]) for name in names}
    seeds = context.seeds
    section = Section(title="Figures 7-8: LM network errors on our test sets (nominal, near-boundary, "
                            "out-of-range, near-singular)")
    workspaces = context.workspaces
    section.paragraphs.append(
        f"LM networks (H = {HIDDEN}, goal {goal_text(context.goal)}, {len(seeds)} seeds) trained on the "
        f"nominal workspace only. The paper gives the ranges of its three test sets as symbols that are "
        f"not in its text, so **all test sets here are ours**: nominal (±{workspaces['nominal'].position * 1e3:g} mm, "
        f"±{np.rad2deg(workspaces['nominal'].angle):g}°), near-boundary "
        f"(±{workspaces['near_boundary'].position * 1e3:g} mm, ±{np.rad2deg(workspaces['near_boundary'].angle):g}°), "
        f"out-of-range (±{workspaces['out_of_range'].position * 1e3:g} mm, "
        f"±{np.rad2deg(workspaces['out_of_range'].angle):g}°), {len(sets['nominal'])} poses each. None of "
        f"these boxes comes near a singularity (the largest condition number of the statics Jacobian "
        f"on them is {max(float(np.max(_kappa(context, sets[n]))) for n in WORKSPACE_NAMES):.3g}), so a "
        f"fourth set does: {len(singular)} poses whose condition number lies within 10× of ik_node's "
        f"max_condition_number = {context.max_condition:g} (see 'Near-singular test set'). Boxes pool "
        f"the {len(seeds)} seeds; attitude error is the angle of R_trueᵀ R_estimate."
    )
    for number, key, scale, unit, title in (
        (7, "position", 1e3, "mm", "position error ‖Δp‖"),
        (8, "orientation", np.rad2deg(1.0), "deg", "attitude error, rotation angle"),
    ):
        figure = new_figure(8.5, 4.8)
        axes = figure.subplots()
        data = [np.concatenate([errors[key] for errors in per_seed[name]]) * scale for name in names]
        parts = axes.boxplot(data, tick_labels=[SET_LABELS[name] for name in names], whis=(0, 100),
                             patch_artist=True, widths=0.5,
                             medianprops={"color": "k", "linewidth": 2.0})
        for patch, name in zip(parts["boxes"], names, strict=True):
            patch.set_facecolor(COLOURS[name])
            patch.set_alpha(0.55)
        for index, values in enumerate(data, start=1):
            axes.plot(index, np.mean(values), "wD", markeredgecolor="k", markersize=6,
                      label="mean" if index == 1 else None)
        axes.plot([], [], color="k", linewidth=2.0, label="median")
        axes.set_yscale("log")
        axes.set_ylabel(f"{title} ({unit})")
        axes.set_xlabel(f"test set (ours; {len(sets['nominal'])} poses each, {len(seeds)} seeds pooled)")
        axes.set_title(f"Fig {number} — LM network {title.split(',')[0]} per test set (test sets are ours)")
        axes.grid(alpha=0.3, which="both", axis="y")
        axes.legend(fontsize=8, loc="upper left")
        name = save_figure(figure, context.out_dir, f"fig{number:02d}_{key}_error.png")
        section.figures.append(FigureFile(
            name, f"Fig {number} — {title} of the LM networks on each of our test sets: boxes span the "
            f"quartiles, black line the median, whiskers the minimum and maximum, diamonds the mean "
            f"(log scale).",
        ))
    rows = []
    means = {name: [float(errors["position"].mean()) for errors in per_seed[name]] for name in names}
    for name in names:
        rows.append((SET_LABELS[name], spread_text(means[name], ".4g", 1e3),
                     spread_text([float(e["position"].max()) for e in per_seed[name]], ".4g", 1e3),
                     spread_text([float(e["orientation"].mean()) for e in per_seed[name]], ".4g", np.rad2deg(1.0)),
                     spread_text([float(e["orientation"].max()) for e in per_seed[name]], ".4g", np.rad2deg(1.0))))
        section.numbers[f"lm_{name}_mean_position_error"] = spread(means[name])[0]
    section.tables.append(Table(
        f"LM network errors per test set: mean [smallest–largest] over {len(seeds)} seeds",
        ("test set", "mean ‖Δp‖ (mm)", "max ‖Δp‖ (mm)", "mean attitude error (deg)", "max attitude error (deg)"),
        tuple(rows),
    ))
    growth = {name: [means[name][i] / means["nominal"][i] for i in range(len(seeds))] for name in names}
    smallest_growth = min(*growth["near_boundary"], *growth["out_of_range"])
    section.comparisons.append(Comparison(
        "generalisation to near-boundary / out-of-range poses (test sets ours)",
        "errors increase only slightly near singular poses, more out of range, still acceptable",
        f"mean position error ×{spread_text(growth['near_boundary'], '.1f')} near the boundary, "
        f"×{spread_text(growth['out_of_range'], '.1f')} out of range (over seeds)",
        "differs" if smallest_growth > SLIGHT_GROWTH else "agrees",
        f"'only slightly' read as less than ×{SLIGHT_GROWTH:g}; outside the training box the network "
        f"extrapolates, which tanh units do poorly; the paper's ranges are not in its text",
    ))
    if len(singular):
        section.comparisons.append(Comparison(
            "LM network near singular poses (our near-singular set)",
            "errors increase only slightly near singular poses",
            f"mean position error {spread_text(means[NEAR_SINGULAR], '.3g', 1e3)} mm "
            f"(×{spread_text(growth[NEAR_SINGULAR], '.3g')} the nominal)",
            "differs" if min(growth[NEAR_SINGULAR]) > SLIGHT_GROWTH else "agrees",
            f"poses within 10× of max_condition_number = {context.max_condition:g} lie far outside the "
            f"nominal training box (a large yaw), where the network has never been",
        ))
    for name in ("near_boundary", "out_of_range"):
        section.numbers[f"lm_{name}_error_growth"] = spread(growth[name])[0]
    return section


def _kappa(context: ReportContext, data: PoseSet) -> FloatArray:
    return statics_condition(context.platform, data.poses)


def _trap_start(
    context: ReportContext, lengths: FloatArray, target: FloatArray
) -> tuple[FloatArray | None, float, float]:
    """Newton from seeded random starts: the closest start that falls into the matrix trap (or
    None), and the share of all starts that converge and that are trapped.

    Starts are offset from the target uniformly within ±TRAP_SEARCH_WIDTHS; "closest" is the
    smallest largest offset relative to those widths.
    """
    count = context.settings.trap_candidates
    rng = np.random.default_rng([context.seed, 18])
    relative = rng.uniform(-1.0, 1.0, size=(count, 6))
    starts = target + relative * TRAP_SEARCH_WIDTHS
    solution = solve_forward(context.platform, np.tile(lengths, (count, 1)), method="newton", initial=starts)
    spread = np.abs(relative).max(axis=1)
    trapped = np.flatnonzero(solution.status == int(FkStatus.MATRIX_TRAP))
    converged, trap_share = float(np.mean(solution.converged)), trapped.size / count
    if trapped.size == 0:
        return None, converged, trap_share
    return starts[trapped[np.argmin(spread[trapped])]], converged, trap_share


def figure_newton(context: ReportContext) -> Section:
    """Fig 18: Newton-Raphson residual and κ per iteration, including a non-singular matrix trap."""
    platform = context.platform
    network, _ = lm(context)
    target_set = test_sets(context)["nominal"]
    target, lengths = target_set.poses[0], target_set.lengths[0]
    trap, converged_share, trap_share = _trap_start(context, lengths, target)
    tried = context.settings.trap_candidates
    cases = [("start at the LM network estimate", network.predict(lengths)[0], COLOURS["compensated"]),
             ("start at home", platform.home_pose, COLOURS["ideal"])]
    if trap is not None:
        cases.append(("perturbed start: non-singular matrix trap", trap, COLOURS["uncompensated"]))
    figure = new_figure(11.5, 4.6)
    left, right = figure.subplots(1, 2)
    rows = []
    for label, start, colour in cases:
        trace = np.array(newton_trace(platform, lengths, start))
        iterations = np.arange(len(trace))
        left.semilogy(iterations, np.maximum(trace[:, 0], 1e-17), "o-", color=colour, markersize=3.5, label=label)
        right.semilogy(iterations, trace[:, 1], "o-", color=colour, markersize=3.5, label=label)
        rows.append((label, str(len(trace) - 1), f"{trace[-1, 0]:.2e}", f"{trace[:, 1].max():.3g}",
                     f"{trace[-1, 1]:.3g}"))
    left.axhline(1e-12, color="k", linestyle="--", linewidth=1, label="tolerance 1e-12 m")
    left.set_xlabel("iteration")
    left.set_ylabel("leg residual max|ℓ(x) − ℓ_measured| (m)")
    left.set_title("Fig 18 — Newton-Raphson convergence")
    left.grid(alpha=0.3, which="both")
    left.legend(fontsize=7.5, loc="lower right")
    right.axhline(TRAP_CONDITION, color="k", linestyle="--", linewidth=1,
                  label=f"trap threshold κ = {TRAP_CONDITION:.0e}")
    right.set_xlabel("iteration")
    right.set_ylabel("condition number κ of the pose Jacobian")
    right.set_title("Condition number along the iteration")
    right.grid(alpha=0.3, which="both")
    right.legend(fontsize=7.5, loc="upper left")
    name = save_figure(figure, context.out_dir, "fig18_newton.png")
    offset_text = ""
    if trap is not None:
        offset = np.abs(trap - target)
        offset_text = (f"{offset[:3].max() * 1e3:.0f} mm and {np.rad2deg(offset[3:].max()):.0f}° "
                       f"(largest position and angle offsets)")
    search = (f"±{TRAP_SEARCH_WIDTHS[0] * 1e3:.0f} mm, ±{np.rad2deg(TRAP_SEARCH_WIDTHS[3]):.0f}°")
    section = Section(title="Figure 18: Newton-Raphson convergence and the non-singular matrix trap")
    section.paragraphs.append(
        "Target: the first nominal test pose. Undamped Newton steps x ← x − J⁻¹ r from three starts. "
        + (f"The trap start is the closest of {tried} seeded random starts (within {search} of "
           f"the target) from which Newton ends non-converged with a full-rank but ill-conditioned "
           f"Jacobian (κ above {TRAP_CONDITION:.0e}); it is {offset_text} away. Of all {tried} starts "
           f"{converged_share * 100:.1f} % converge and {trap_share * 100:.1f} % are trapped."
           if trap is not None else
           f"None of {tried} seeded random starts (within {search}) fell into the matrix trap.")
    )
    section.tables.append(Table("Newton runs", ("start", "iterations", "final residual (m)", "largest κ", "final κ"),
                                tuple(rows)))
    section.figures.append(FigureFile(
        name, "Fig 18 — leg residual (left) and condition number κ (right) per Newton iteration; a "
        "start near the solution converges quadratically, a poor one wanders through ill-conditioned "
        "poses without converging.",
    ))
    section.comparisons.append(Comparison(
        "Newton-Raphson near the true pose / from a poor start",
        "converges from a start near the true pose; small changes of the start can trap it",
        f"converges in {rows[0][1]} iterations from the LM estimate"
        + (f"; trapped from a perturbed start (largest κ {rows[-1][3]})" if trap is not None else "; no trap found"),
        "partly" if trap is not None else "differs",
        f"the trap exists, but here only from starts {offset_text or 'far'} off; the start at the "
        f"network's estimate converges in {rows[0][1]} steps, the one at home in {rows[1][1]}",
    ))
    newton = solve_forward(platform, target_set.lengths, method="newton")
    newton_error = pose_errors(newton.poses, target_set.poses)["position"]
    lm_error = pose_errors(network.predict(target_set.lengths), target_set.poses)["position"]
    section.paragraphs.append(
        f"Newton-Raphson started at home on all {len(target_set)} nominal test poses: "
        f"{np.mean(newton.converged) * 100:.1f} % converge to the {DEFAULT_TOLERANCE:g} m leg residual, "
        f"position error mean {newton_error.mean():.2e} m, max {newton_error.max():.2e} m; the LM network "
        f"alone: mean {lm_error.mean():.2e} m, max {lm_error.max():.2e} m."
    )
    section.comparisons.append(Comparison(
        "LM network more accurate than Newton-Raphson (implied)",
        "the LM network improves accuracy over Newton-Raphson",
        f"nominal test set: Newton from home mean ‖Δp‖ {newton_error.mean():.2e} m "
        f"({np.mean(newton.converged) * 100:.0f} % converged), LM network {lm_error.mean():.2e} m",
        "differs" if newton_error.mean() < lm_error.mean() else "agrees",
        "Newton solves the six length equations to float64 rounding wherever it converges, and from home "
        "it converges on the whole nominal box; the network is an approximation of the same map",
    ))
    section.numbers["newton_home_mean_position_error"] = float(newton_error.mean())
    section.numbers["newton_home_converged_share"] = float(np.mean(newton.converged))
    return section


def _heatmap(context: ReportContext, method: str, network: FkNetwork | None, number: str,
             scale: float, unit: str) -> tuple[str, FloatArray]:
    """x-y heatmap of the position error of ``method`` at home height with no rotation."""
    platform = context.platform
    extent = context.workspaces["nominal"].position
    axis = np.linspace(-extent, extent, context.settings.heatmap_grid)
    grid_x, grid_y = np.meshgrid(axis, axis)
    poses = np.tile(platform.home_pose, (grid_x.size, 1))
    poses[:, 0], poses[:, 1] = grid_x.ravel(), grid_y.ravel()
    lengths = pose_lengths(platform, poses)
    if method in ("lm", "bp") and network is not None:
        estimate = network.predict(lengths)
    else:
        estimate = solve_forward(platform, lengths, method=method, network=network).poses
    error = pose_errors(estimate, poses)["position"].reshape(grid_x.shape)
    figure = new_figure(6.6, 5.4)
    axes = figure.subplots()
    image = axes.pcolormesh(grid_x * 1e3, grid_y * 1e3, error * scale, shading="auto", cmap="viridis")
    figure.colorbar(image, ax=axes, label=f"position error ‖Δp‖ ({unit})", format="%.3g")
    axes.set_xlabel("x (mm)")
    axes.set_ylabel("y (mm)")
    axes.set_aspect("equal")
    label = {"bp": "BP network", "lm": "LM network", "hybrid": "hybrid solver (LM + Newton)"}[method]
    axes.set_title(f"Fig {number} — {label} position error\nz = {platform.home_height * 1e3:.0f} mm, no rotation; "
                   f"mean {error.mean() * scale:.3g} {unit}, max {error.max() * scale:.3g} {unit}", fontsize=10)
    return save_figure(figure, context.out_dir, f"fig{number.lower()}_{method}_heatmap.png"), error


def _curve(axes: object, history: TrainingHistory, title: str) -> None:
    epochs = np.arange(len(history.train_mse))
    for key, values in (("train", history.train_mse), ("validation", history.validation_mse),
                        ("test", history.test_mse)):
        axes.semilogy(epochs, values, color=COLOURS[key], linewidth=1.4, label=key)  # type: ignore[attr-defined]
    axes.axvline(history.best_epoch, color="k", linestyle=":", linewidth=1.2,  # type: ignore[attr-defined]
                 label=f"best validation epoch {history.best_epoch}: {history.best_validation_mse:.3e}")
    axes.set_xlabel("epoch")  # type: ignore[attr-defined]
    axes.set_ylabel("MSE (normalised [-1, 1] units)")  # type: ignore[attr-defined]
    axes.set_title(f"{title}\nstopped after {history.epochs} epochs: {history.stop_reason}",  # type: ignore[attr-defined]
                   fontsize=9.5)
    axes.grid(alpha=0.3, which="both")  # type: ignore[attr-defined]
    axes.legend(fontsize=8)  # type: ignore[attr-defined]


def _bp_curve(context: ReportContext) -> tuple[str, TrainingHistory]:
    _, history = bp(context)
    figure = new_figure(7.5, 4.6)
    axes = figure.subplots()
    _curve(axes, history, f"Fig 19 — training curves, traditional BP (gradient descent with momentum), "
                          f"goal {goal_text(context.goal)}")
    return save_figure(figure, context.out_dir, "fig19_bp_training.png"), history


def figures_bp(context: ReportContext) -> Section:
    """Figs 19-20: BP training curves and its x-y position-error heatmap."""
    curve, history = _bp_curve(context)
    network, _ = bp(context)
    heatmap, error = _heatmap(context, "bp", network, "20", 1e3, "mm")
    section = Section(title="Figures 19-20: traditional BP network")
    section.paragraphs.append(
        f"The same 6-{HIDDEN}-6 network and data (seed {context.seed}) trained by full-batch gradient "
        f"descent with momentum and an adaptive learning rate (MATLAB traingdx rules), the same stopping "
        f"rules as LM (goal {goal_text(context.goal)}, validation stop), {_epochs_note(context)}. "
        f"Best validation MSE {history.best_validation_mse:.3e} at epoch {history.best_epoch} "
        f"({history.stop_reason}); x-y heatmap mean error {error.mean() * 1e3:.3f} mm, max "
        f"{error.max() * 1e3:.3f} mm. The early stop ends BP long before LM: see 'LM against BP at "
        f"equal epochs and equal time' for a fair comparison."
    )
    section.figures.append(FigureFile(curve, "Fig 19 — BP training, validation and test MSE per epoch (log scale)."))
    section.figures.append(FigureFile(heatmap, "Fig 20 — BP network position error over x-y (mm)."))
    section.numbers.update({"bp_best_validation_mse": history.best_validation_mse,
                            "bp_heatmap_mean_error": float(error.mean())})
    return section


def _relative_error_figure(context: ReportContext, method: str, relative: FloatArray, number: str) -> str:
    figure = new_figure(8.0, 4.6)
    axes = figure.subplots()
    # Exact zeros (estimate equal to the truth to the last bit) are drawn at float64 resolution.
    percent = np.maximum(relative, np.finfo(np.float64).eps) * 100.0
    data = [column[np.isfinite(column)] for column in percent.T]
    parts = axes.boxplot(data, tick_labels=list(COMPONENTS), whis=(0, 100), patch_artist=True, widths=0.5)
    for patch in parts["boxes"]:
        patch.set_facecolor(COLOURS["test"] if method == "lm" else COLOURS["ideal"])
        patch.set_alpha(0.55)
    axes.set_yscale("log")
    if method == "lm":
        axes.axhline(paper.LM_MAX_RELATIVE_ERROR * 100, color="k", linestyle="--", linewidth=1.2,
                     label=f"paper: below {paper.LM_MAX_RELATIVE_ERROR * 100:g} % everywhere")
        axes.axhline(paper.LM_MIN_RELATIVE_ERROR * 100, color="grey", linestyle=":", linewidth=1.2,
                     label=f"paper: minimum {paper.LM_MIN_RELATIVE_ERROR * 100:.3g} %")
        axes.legend(fontsize=8, loc="lower right")
    finite = np.concatenate(data)
    low, high = np.floor(np.log10(finite.min())), np.ceil(np.log10(finite.max()))
    axes.set_ylim(10.0**low, 10.0**high)
    axes.yaxis.set_major_locator(LogLocator(base=10.0, numticks=int(high - low) + 2))
    axes.set_ylabel("relative error |estimate − true| / |true| (%)")
    axes.set_xlabel("pose component (nominal test set)")
    label = {"lm": "LM network", "hybrid": "hybrid solver"}[method]
    axes.set_title(f"Fig {number} — relative error per pose component, {label}", fontsize=10)
    axes.grid(alpha=0.3, which="both", axis="y")
    return save_figure(figure, context.out_dir, f"fig{number.lower()}_{method}_relative_error.png")


def _relative(context: ReportContext, estimate: FloatArray, data: PoseSet) -> FloatArray:
    return relative_errors(estimate, data.poses, context.workspaces["nominal"])


RELATIVE_NOTE = ("The relative error divides by the true component (x, y, z from the fsp_base origin, "
                 "so z is divided by the ~270 mm height; angles in rad); components within 10 % of "
                 "the workspace half-width of zero (2 mm, 0.5°) are left out, as a relative error "
                 "means nothing there.")


def _lm_curves(context: ReportContext) -> str:
    figure = new_figure(12.0, 4.6)
    left, right = figure.subplots(1, 2)
    _curve(left, lm(context)[1], f"Fig 21 — Levenberg-Marquardt, the paper's goal {goal_text(context.goal)}")
    _curve(right, lm(context, variant="no_goal")[1], "Levenberg-Marquardt without a goal (validation stop only)")
    return save_figure(figure, context.out_dir, "fig21_lm_training.png")


def figures_lm(context: ReportContext) -> Section:
    """Figs 21-23: LM training curves, x-y heatmap and relative error per pose component."""
    curve = _lm_curves(context)
    network, history = lm(context)
    heatmap, error = _heatmap(context, "lm", network, "22", 1e3, "mm")
    test = test_sets(context)["nominal"]
    relative = _relative(context, network.predict(test.lengths), test)
    figure23 = _relative_error_figure(context, "lm", relative, "23")
    largest, smallest = float(np.nanmax(relative)), float(np.nanmin(relative))
    admitted = relative[np.isfinite(relative)]
    within = float(np.mean(admitted < paper.LM_MAX_RELATIVE_ERROR))
    worst = np.unravel_index(np.nanargmax(relative), relative.shape)
    worst_true = float(test.poses[worst])
    worst_text = (f"{worst_true * 1e3:.2f} mm" if worst[1] < 3 else f"{np.rad2deg(worst_true):.2f}°")
    variants = {variant: [lm(context, seed, variant) for seed in context.seeds]
                for variant in ("goal", "goal_alternative", "no_goal")}
    section = Section(title="Figures 21-23: Levenberg-Marquardt network (the paper's method)")
    section.paragraphs.append(
        f"6-{HIDDEN}-6 network (seed {context.seed}) trained with MATLAB trainlm rules and the paper's goal "
        f"{goal_text(context.goal)}, {_epochs_note(context)}. Best validation MSE "
        f"{history.best_validation_mse:.3e} at epoch {history.best_epoch} ({history.stop_reason}). x-y "
        f"heatmap: mean {error.mean() * 1e3:.4f} mm, max {error.max() * 1e3:.4f} mm. Relative error on the "
        f"nominal test set: largest {largest * 100:.3g} %, smallest {smallest * 100:.3g} %, "
        f"{within * 100:.1f} % of components below the paper's 0.5 %. " + _relative_note(context)
    )
    home = context.platform.home_position
    compensation = float(solve_inverse(context.platform, home, np.eye(3)).compression.mean())
    lm_mean = float(pose_errors(network.predict(test.lengths), test.poses)["position"].mean())
    lm_no_goal = float(pose_errors(lm(context, variant="no_goal")[0].predict(test.lengths), test.poses)["position"].mean())
    ratio = lm_mean / compensation
    section.paragraphs.append(
        f"In plain terms: the LM network misses the pose by {lm_mean * 1e6:.1f} µm on average (nominal "
        f"test set), about {ratio:,.0f} times the {compensation * 1e9:.1f} nm compensation it is meant to "
        f"support (trained without a goal: {lm_no_goal * 1e6:.1f} µm, {lm_no_goal / compensation:,.0f} times), so "
        f"on its own it cannot see whether the compensation worked; the hybrid solver below (and only with "
        f"clean leg lengths) can."
    )
    rows = []
    for variant, runs in variants.items():
        errors = [float(pose_errors(net.predict(test.lengths), test.poses)["position"].mean()) for net, _ in runs]
        rows.append((VARIANT_LABELS[variant], goal_text(goal_of(context, variant)),
                     spread_text([float(h.epochs) for _, h in runs], ".0f"),
                     spread_text([h.best_validation_mse for _, h in runs]),
                     spread_text(errors, ".4g", 1e3)))
        section.numbers[f"lm_{variant}_mean_epochs"] = spread([float(h.epochs) for _, h in runs])[0]
        section.numbers[f"lm_{variant}_mean_position_error"] = spread(errors)[0]
    section.tables.append(Table(
        f"The stopping rule decides the network: LM (H = {HIDDEN}) per rule, mean [smallest–largest] over "
        f"{len(context.seeds)} seeds",
        ("stopping rule", "goal", "epochs run", "best validation MSE", "mean ‖Δp‖ nominal test set (mm)"),
        tuple(rows),
        "With a goal, trainlm stops at the first epoch whose training MSE is at or below it, so the goal "
        "and not the data sets the accuracy; without one it runs to the validation stop or the epoch cap.",
    ))
    section.figures.append(FigureFile(
        curve, "Fig 21 — LM training, validation and test MSE per epoch (log scale): with the paper's goal "
        "(left) and without a goal (right)."))
    section.figures.append(FigureFile(heatmap, "Fig 22 — LM network position error over x-y (mm)."))
    section.figures.append(FigureFile(
        figure23, "Fig 23 — LM network relative error per pose component on the nominal test set "
        "(log scale, whiskers at minimum and maximum); dashed and dotted: the paper's bounds."))
    section.comparisons.append(Comparison(
        "LM network FK: largest relative error", f"< {paper.LM_MAX_RELATIVE_ERROR * 100:g} % everywhere",
        f"{largest * 100:.3g} % ({within * 100:.1f} % of components below 0.5 %)",
        "agrees" if largest < paper.LM_MAX_RELATIVE_ERROR else "differs",
        f"denominator: the true component, near-zero ones left out (see Fig 23); the largest is "
        f"{COMPONENTS[worst[1]]} where the true value is only {worst_text}",
    ))
    section.comparisons.append(Comparison(
        "LM network FK: smallest relative error", f"{paper.LM_MIN_RELATIVE_ERROR * 100:.3g} %",
        f"{smallest * 100:.3g} %", relative_difference(smallest, paper.LM_MIN_RELATIVE_ERROR),
        f"the smallest of {relative.size} components depends on the sample; only its order of magnitude "
        f"means much",
    ))
    section.comparisons.append(Comparison(
        "LM network FK: absolute position error (x-y heatmap)", f"~{paper.LM_ABSOLUTE_ERROR * 1e3:g} mm",
        f"mean {error.mean() * 1e3:.4f} mm, max {error.max() * 1e3:.4f} mm",
        relative_difference(float(error.max()), paper.LM_ABSOLUTE_ERROR) + " (max)",
        f"the paper's heatmap scale; ours at the same height, no rotation, goal {goal_text(context.goal)} "
        f"(the goal sets this error: without a goal it is "
        f"{section.numbers['lm_no_goal_mean_position_error'] * 1e3:.4f} mm mean on the test set)",
    ))
    section.comparisons.append(Comparison(
        "LM network error against the compensation it supports", "— (the paper compares neither)",
        f"{lm_mean * 1e6:.1f} µm mean error = {ratio:,.0f}× the {compensation * 1e9:.1f} nm nominal "
        f"compensation", "—", "the network alone cannot resolve the displacement the paper compensates",
    ))
    section.numbers.update({
        "lm_best_validation_mse": history.best_validation_mse,
        "lm_heatmap_mean_error": float(error.mean()),
        "lm_max_relative_error": largest,
        "lm_min_relative_error": smallest,
        "lm_error_over_compensation": ratio,
    })
    return section


def _relative_note(context: ReportContext) -> str:
    nominal = context.workspaces["nominal"]
    return (f"The relative error divides by the true component (x, y, z from the fsp_base origin, so z is "
            f"divided by the ~{context.platform.home_height * 1e3:.0f} mm height; angles in rad); components "
            f"within 10 % of the workspace half-width of zero ({nominal.position * 0.1e3:.3g} mm, "
            f"{np.rad2deg(nominal.angle) * 0.1:.3g}°) are left out, as a relative error means nothing there.")


def figures_hybrid(context: ReportContext) -> Section:
    """Beyond the paper: the hybrid solver's x-y heatmap and relative error (nanometres and below)."""
    network, _ = lm(context)
    heatmap, error = _heatmap(context, "hybrid", network, "H1", 1e9, "nm")
    test = test_sets(context)["nominal"]
    solution = solve_forward(context.platform, test.lengths, method="hybrid", network=network)
    relative = _relative(context, solution.poses, test)
    figure = _relative_error_figure(context, "hybrid", relative, "H2")
    section = Section(title="Beyond the paper: the hybrid solver (LM estimate refined by Newton)")
    section.paragraphs.append(
        f"The default solver takes the LM estimate and refines it with Newton steps to a leg residual "
        f"of {DEFAULT_TOLERANCE:g} m. x-y heatmap: mean {error.mean() * 1e9:.3g} nm, max {error.max() * 1e9:.3g} nm; "
        f"nominal test set: {int(np.sum(solution.converged))}/{len(test)} converged, largest relative "
        f"error {np.nanmax(relative) * 100:.3g} %. With exact leg lengths this lets the forward kinematics "
        f"see the tens of nanometres the compensation is about; with a noisy sensor it cannot (see 'Forward "
        f"kinematics under leg-length sensor noise')."
    )
    section.figures.append(FigureFile(
        heatmap, f"Fig H1 — hybrid solver position error over x-y, in nanometres: what remains is float64 "
        f"rounding (at most {error.max():.1e} m) without structure."))
    section.figures.append(FigureFile(
        figure, "Fig H2 — hybrid solver relative error per pose component on the nominal test set (log "
        f"scale, every decade labelled); exact zeros are drawn at float64 resolution "
        f"({np.finfo(np.float64).eps * 100:.2g} %)."))
    section.comparisons.append(Comparison(
        "hybrid FK (beyond the paper): position error", "—",
        f"max {error.max() * 1e9:.3g} nm over the x-y map", "—",
        f"Newton refinement of the network's estimate: float64 accuracy instead of the network's "
        f"~{float(np.mean(pose_errors(network.predict(test.lengths), test.poses)['position'])) * 1e3:.3f} mm, "
        f"for exact leg lengths only",
    ))
    section.numbers.update({"hybrid_heatmap_max_error": float(error.max()),
                            "hybrid_max_relative_error": float(np.nanmax(relative))})
    return section


def _first_reach(history: TrainingHistory, values: list[float], target: float) -> tuple[float, int] | None:
    """(s, epoch) at which ``values`` first reaches ``target``, None if never."""
    for epoch, value in enumerate(values):
        if value <= target:
            return history.elapsed[epoch], epoch
    return None


def _reach_text(reached: list[tuple[float, int] | None], budget: list[float]) -> str:
    hits = [item for item in reached if item is not None]
    if not hits:
        return f"not reached in {len(reached)} of {len(reached)} seeds (within {min(budget):.2f}–{max(budget):.2f} s)"
    text = (f"{spread_text([t for t, _ in hits], '.3f')} s, epoch {spread_text([float(e) for _, e in hits], '.0f')}")
    if len(hits) < len(reached):
        text += f"; not reached in {len(reached) - len(hits)} of {len(reached)} seeds"
    return text


def table_timing(context: ReportContext) -> Section:
    """Table 6: computation time per forward-kinematics method, and training time to the paper's MSEs."""
    platform, settings = context.platform, context.settings
    rng = np.random.default_rng([context.seed, 6])
    data = sample_pose_set(platform, context.workspaces["nominal"], settings.timing_poses, rng)
    networks: dict[str, FkNetwork | None] = {
        method: (None if trained is None else (lm(context)[0] if trained == "lm" else bp(context)[0]))
        for method, trained in TIMED_METHODS
    }
    lm_network = lm(context)[0]
    batch_times: dict[str, list[float]] = {method: [] for method in (*networks, PREDICT_ONLY)}
    single_times: dict[str, list[float]] = {method: [] for method in batch_times}
    for _ in range(settings.timing_repeats):  # methods interleaved, so load changes hit all alike
        for method, network in networks.items():
            batch_times[method].append(median_seconds(
                lambda: solve_forward(platform, data.lengths, method=method, network=network), 1))
            single_times[method].append(median_seconds(
                lambda: solve_forward(platform, data.lengths[0], method=method, network=network), 1,
                settings.timing_single_calls))
        batch_times[PREDICT_ONLY].append(median_seconds(lambda: lm_network.predict(data.lengths), 1))
        single_times[PREDICT_ONLY].append(median_seconds(
            lambda: lm_network.predict(data.lengths[0]), 1, settings.timing_single_calls))
    rows = []
    batched: dict[str, float] = {}
    for method, network in networks.items():
        solution = solve_forward(platform, data.lengths, method=method, network=network)
        errors = pose_errors(solution.poses, data.poses)["position"]
        batch, single = float(np.median(batch_times[method])), float(np.median(single_times[method]))
        batched[method] = batch
        rows.append((method, f"{batch / len(data) * 1e6:.2f}", f"{len(data) / batch:,.0f}", f"{single * 1e6:.1f}",
                     f"{np.mean(solution.converged) * 100:.1f} %", f"{errors.mean():.2e}", f"{errors.max():.2e}"))
    estimate = lm_network.predict(data.lengths)
    errors = pose_errors(estimate, data.poses)["position"]
    batch, single = float(np.median(batch_times[PREDICT_ONLY])), float(np.median(single_times[PREDICT_ONLY]))
    rows.append((PREDICT_ONLY, f"{batch / len(data) * 1e6:.2f}", f"{len(data) / batch:,.0f}", f"{single * 1e6:.1f}",
                 "—", f"{errors.mean():.2e}", f"{errors.max():.2e}"))
    section = Section(title="Table 6: computation time per forward-kinematics method")
    section.paragraphs.append(
        f"{len(data)} nominal poses solved in one batch and one at a time ({settings.timing_single_calls} "
        f"calls), median of {settings.timing_repeats} repeats with the methods interleaved, on this "
        f"machine, numpy on the calling thread. Newton starts at home; lm / bp are the networks alone; hybrid "
        f"refines the LM estimate. Timings vary between runs and machines; the paper's Table 6 values "
        f"are not in its text."
    )
    section.tables.append(Table(
        "Table 6: forward kinematics per method",
        ("method", "batched µs per pose", "batched poses/s", "single solve median (µs)",
         f"converged ({DEFAULT_TOLERANCE:g} m)", "mean ‖Δp‖ (m)", "max ‖Δp‖ (m)"),
        tuple(rows),
        f"'converged' applies the {DEFAULT_TOLERANCE:g} m leg-residual test to every method; the networks "
        f"alone never reach it. Every solve_forward call also checks the leg residual of its result and, "
        f"where that fails, its condition number; the last row is the bare network evaluation.",
    ))
    lm_runs = [lm(context, seed, "no_goal")[1] for seed in context.seeds]
    bp_runs = [bp(context, seed, "equal_time")[1] for seed in context.seeds]
    training_rows = []
    targets = {"goal": context.goal or paper.TRAINING_GOAL, "paper_validation": paper.BEST_VALIDATION_MSE}
    for method, label, runs in (("lm", "lm (no goal, validation stop)", lm_runs),
                                ("bp", "bp (equal wall time, no validation stop)", bp_runs)):
        budget = [h.wall_time for h in runs]
        reached = {"goal": [_first_reach(h, h.train_mse, targets["goal"]) for h in runs],
                   "paper_validation": [_first_reach(h, h.validation_mse, targets["paper_validation"]) for h in runs]}
        training_rows.append((label, spread_text(budget, ".2f"), _reach_text(reached["goal"], budget),
                              _reach_text(reached["paper_validation"], budget)))
        for target, items in reached.items():
            hits = [item[0] for item in items if item is not None]
            key = f"{method}_seconds_to_{target}"
            section.numbers[key] = spread(hits)[0] if hits else float("nan")  # null in numbers.json: never reached
            section.timed_numbers.add(key)
    section.tables.append(Table(
        f"Table 6 (training): wall time to reach the paper's MSEs, mean [smallest–largest] over "
        f"{len(context.seeds)} seeds",
        ("network", "training run (s)",
         f"to training MSE {goal_text(context.goal or paper.TRAINING_GOAL)} (the paper's goal)",
         f"to validation MSE {paper.BEST_VALIDATION_MSE} (the paper's best)"),
        tuple(training_rows),
        "BP runs as long as LM's run of the same seed, without the validation stop, so it gets the same "
        "time; both measured on one thread of this machine.",
    ))
    section.comparisons.append(Comparison(
        "computation time (Table 6)", "LM network faster than Newton-Raphson and BP (values not in the text)",
        f"batched: LM {batched['lm'] / len(data) * 1e6:.2f} µs, Newton {batched['newton'] / len(data) * 1e6:.2f} µs, "
        f"hybrid {batched['hybrid'] / len(data) * 1e6:.2f} µs per pose",
        "agrees" if batched["lm"] < batched["newton"] else "differs",
        "BP and LM networks cost the same to evaluate (same shape); they differ in training",
    ))
    return section
