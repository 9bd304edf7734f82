"""Report steps of the forward-kinematics half of the paper: Figs 5-8, 18-23 and Table 6."""

from __future__ import annotations

import numpy as np

from fsp_ros.tools.benchmarks import median_seconds
from fsp_ros.learning.dataset import (
    WORKSPACE_NAMES,
    Dataset,
    PoseSet,
    make_dataset,
    make_test_sets,
    pose_lengths,
    sample_pose_set,
)
from fsp_ros.core.forward import TRAP_CONDITION, FkStatus, newton_trace, solve_forward
from fsp_ros.learning.network import FkNetwork, TrainingHistory, pose_errors, relative_errors
from fsp_ros.learning.training import grid_search_hidden, sample_size_ablation, train_bp, train_lm
from fsp_ros.tools.report import paper
from fsp_ros.tools.report.content import Comparison, FigureFile, Section, Table, relative_difference
from fsp_ros.tools.report.context import ReportContext
from fsp_ros.tools.report.plotting import COLOURS, new_figure, save_figure
from fsp_ros.core.rotations import FloatArray

#: Hidden units of the networks the figures use (the paper's choice).
HIDDEN = paper.BEST_HIDDEN
#: Names of the pose components and the unit their values are shown in.
COMPONENTS = ("x", "y", "z", "roll", "pitch", "yaw")
#: Display labels of the test sets.
SET_LABELS = {"nominal": "nominal", "near_boundary": "near-boundary", "out_of_range": "out-of-range"}
#: Table 6 row of the bare LM network evaluation (no residual check).
PREDICT_ONLY = "lm network evaluation only"
#: Half-widths of the random Newton starts searched for a matrix trap: ±150 mm, ±1.2 rad (~69°).
TRAP_SEARCH_WIDTHS = np.array([0.15] * 3 + [1.2] * 3)
#: Forward-kinematics methods of Table 6, with the network each uses.
TIMED_METHODS = (("newton", None), ("bp", "bp"), ("lm", "lm"), ("hybrid", "lm"))


def _dataset(context: ReportContext) -> Dataset:
    """The shared 7:1:2 data set of the nominal workspace (cached)."""
    if "dataset" not in context.cache:
        context.cache["dataset"] = make_dataset(
            context.platform, context.workspaces["nominal"], context.settings.samples, context.seed
        )
    return context.cache["dataset"]


def _trained(context: ReportContext, method: str) -> tuple[FkNetwork, TrainingHistory]:
    """The LM or BP network (H = 30) trained on the shared data set (cached)."""
    key = f"network_{method}"
    if key not in context.cache:
        trainer = train_lm if method == "lm" else train_bp
        context.cache[key] = trainer(
            context.platform, context.workspaces["nominal"], hidden=HIDDEN, seed=context.seed,
            epochs=context.settings.epochs, dataset=_dataset(context),
        )
    return context.cache[key]


def _test_sets(context: ReportContext) -> dict[str, PoseSet]:
    """The three 200-pose test sets (nominal, near-boundary, out-of-range), cached."""
    if "test_sets" not in context.cache:
        context.cache["test_sets"] = make_test_sets(context.platform, context.workspaces, seed=context.seed)
    return context.cache["test_sets"]


def _epochs_note(context: ReportContext) -> str:
    return (f"at most {context.settings.epochs} epochs" +
            (" (quick report; the full report trains up to 1000)" if context.quick else ""))


def figures_network_design(context: ReportContext) -> Section:
    """Figs 5-6: validation MSE against hidden-layer size, test MSE against sample size."""
    platform, nominal, settings = context.platform, context.workspaces["nominal"], context.settings
    grid = grid_search_hidden(platform, nominal, paper.HIDDEN_SIZES, settings.samples, context.seed,
                              settings.epochs)
    ablation = sample_size_ablation(platform, nominal, paper.SAMPLE_SIZES, HIDDEN, context.seed,
                                    settings.epochs)
    sizes = [int(row["hidden"]) for row in grid]
    validation = np.array([row["validation_mse"] for row in grid])
    samples = [int(row["samples"]) for row in ablation]
    test = np.array([row["test_mse"] for row in ablation])
    best_hidden = sizes[int(np.argmin(validation))]
    best_samples = samples[int(np.argmin(test))]

    figure = new_figure(11.5, 4.4)
    left, right = figure.subplots(1, 2)
    left.semilogy(sizes, validation, "o-", color=COLOURS["validation"], label="ours (best-epoch validation MSE)")
    left.semilogy([paper.BEST_HIDDEN], [paper.BEST_VALIDATION_MSE], "x", color="k", markersize=10,
                  markeredgewidth=2, label=f"paper: minimum {paper.BEST_VALIDATION_MSE} at H = {paper.BEST_HIDDEN}")
    left.semilogy([best_hidden], [validation.min()], "*", color=COLOURS["validation"], markersize=15,
                  markeredgecolor="k", label=f"our minimum at H = {best_hidden}")
    left.set_xticks(sizes)
    left.set_xlabel("hidden-layer neurons H")
    left.set_ylabel("validation MSE (normalised [-1, 1] units)")
    left.set_title("Fig 5 — grid search over the hidden-layer size")
    left.grid(alpha=0.3, which="both")
    left.legend(fontsize=8)
    right.semilogy(samples, test, "o-", color=COLOURS["test"], label="ours (test MSE at best epoch)")
    right.semilogy([best_samples], [test.min()], "*", color=COLOURS["test"], markersize=15,
                   markeredgecolor="k", label=f"our minimum at {best_samples} samples")
    right.axvline(paper.BEST_SAMPLE_SIZE, color="k", linestyle=":", label=f"paper: best at {paper.BEST_SAMPLE_SIZE}")
    right.set_xticks(samples)
    right.set_xlabel("data-set size (samples, split 7:1:2)")
    right.set_ylabel("test MSE (normalised [-1, 1] units)")
    right.set_title(f"Fig 6 — sample-size ablation (H = {HIDDEN})")
    right.grid(alpha=0.3, which="both")
    right.legend(fontsize=8)
    name = save_figure(figure, context.out_dir, "fig05_06_network_design.png")

    section = Section(title="Figures 5-6: hidden-layer grid search and sample-size ablation")
    section.paragraphs.append(
        f"Levenberg-Marquardt training ({_epochs_note(context)}, validation early stop) on "
        f"{settings.samples} nominal poses for each H, and on each data-set size with H = {HIDDEN}. "
        f"MSE is over the six outputs in the network's normalised [-1, 1] units (one unit is half the "
        f"training range: ~20 mm or ~5°); the paper does not state its units."
    )
    section.tables.append(Table(
        "Grid search and ablation",
        ("study", "value", "validation MSE", "test MSE", "best epoch", "epochs run", "mean test position error (mm)", "wall time (s)"),
        tuple(("hidden size", str(int(row["hidden"])), f"{row['validation_mse']:.3e}", f"{row['test_mse']:.3e}",
               str(int(row["best_epoch"])), str(int(row["epochs"])),
               f"{row['test_mean_position_error_m'] * 1e3:.5f}", f"{row['wall_time_s']:.2f}") for row in grid)
        + tuple(("samples", str(int(row["samples"])), f"{row['validation_mse']:.3e}", f"{row['test_mse']:.3e}",
                 str(int(row["best_epoch"])), str(int(row["epochs"])),
                 f"{row['test_mean_position_error_m'] * 1e3:.5f}", f"{row['wall_time_s']:.2f}") for row in ablation),
        "Wall times are measured on this machine and vary from run to run; every other number is "
        "deterministic in the seed.",
    ))
    section.figures.append(FigureFile(
        name, "Fig 5 (left) — best-epoch validation MSE per hidden-layer size; Fig 6 (right) — test "
        "MSE per data-set size. Log scales; crosses and dotted line: the paper.",
    ))
    section.comparisons.append(Comparison(
        "hidden-layer grid search 10..50", f"best H = {paper.BEST_HIDDEN}, validation MSE {paper.BEST_VALIDATION_MSE}",
        f"best H = {best_hidden}, validation MSE {validation.min():.3e} (H = 30: {validation[sizes.index(30)]:.3e})",
        "agrees" if best_hidden == paper.BEST_HIDDEN else "differs",
        "our MATLAB-style LM keeps improving with H on noise-free data (no overfitting shows); MSE "
        "units differ (ours normalised, the paper's unstated)",
    ))
    section.comparisons.append(Comparison(
        "sample-size ablation 200..2000", f"best at {paper.BEST_SAMPLE_SIZE}",
        f"best at {best_samples} (test MSE {test.min():.3e}; 2000: {test[samples.index(2000)]:.3e})",
        "agrees" if best_samples == paper.BEST_SAMPLE_SIZE else "differs",
        "from 1000 samples on, the epoch cap rather than the data limits the fit, and each size is "
        "a different random sample, so their order is not significant",
    ))
    section.numbers.update({"grid_best_hidden": float(best_hidden),
                            "grid_best_validation_mse": float(validation.min()),
                            "ablation_best_samples": float(best_samples)})
    return section


def figures_generalisation(context: ReportContext) -> Section:
    """Figs 7-8: position and attitude errors of the LM network on the three test sets."""
    network, _ = _trained(context, "lm")
    sets = _test_sets(context)
    errors = {name: pose_errors(network.predict(data.lengths), data.poses) for name, data in sets.items()}
    section = Section(title="Figures 7-8: LM network errors on the nominal, near-boundary and out-of-range test sets")
    section.paragraphs.append(
        f"LM network (H = {HIDDEN}) trained on the nominal workspace only; three independent test "
        f"sets of {len(sets['nominal'])} poses: nominal (±{context.workspaces['nominal'].position * 1e3:g} mm, "
        f"±{np.rad2deg(context.workspaces['nominal'].angle):g}°), near-boundary "
        f"(±{context.workspaces['near_boundary'].position * 1e3:g} mm, ±{np.rad2deg(context.workspaces['near_boundary'].angle):g}°) "
        f"and out-of-range (±{context.workspaces['out_of_range'].position * 1e3:g} mm, "
        f"±{np.rad2deg(context.workspaces['out_of_range'].angle):g}°). Attitude error is the angle of R_trueᵀ R_estimate."
    )
    rows = []
    for number, key, scale, unit, title in (
        (7, "position", 1e3, "mm", "position error ‖Δp‖"),
        (8, "orientation", np.rad2deg(1.0), "deg", "attitude error (rotation angle)"),
    ):
        figure = new_figure(7.5, 4.6)
        axes = figure.subplots()
        data = [errors[name][key] * scale for name in WORKSPACE_NAMES]
        parts = axes.boxplot(data, tick_labels=[SET_LABELS[name] for name in WORKSPACE_NAMES],
                             whis=(0, 100), patch_artist=True, widths=0.5)
        for patch, name in zip(parts["boxes"], WORKSPACE_NAMES):
            patch.set_facecolor(COLOURS[name])
            patch.set_alpha(0.55)
        for index, values in enumerate(data, start=1):
            axes.plot(index, np.mean(values), "kD", markersize=5, label="mean" if index == 1 else None)
        axes.set_yscale("log")
        axes.set_ylabel(f"{title} ({unit})")
        axes.set_xlabel("test set (200 poses each)")
        axes.set_title(f"Fig {number} — LM network {title.split(' (')[0]} per test set")
        axes.grid(alpha=0.3, which="both", axis="y")
        axes.legend(fontsize=8, loc="upper left")
        name = save_figure(figure, context.out_dir, f"fig{number:02d}_{key}_error.png")
        section.figures.append(FigureFile(
            name, f"Fig {number} — {title} of the LM network on each test set: boxes span the quartiles, "
            f"whiskers the minimum and maximum, diamonds the mean (log scale).",
        ))
    for name in WORKSPACE_NAMES:
        rows.append((SET_LABELS[name], f"{errors[name]['position'].mean() * 1e3:.5f}",
                     f"{errors[name]['position'].max() * 1e3:.5f}",
                     f"{np.rad2deg(errors[name]['orientation'].mean()):.6f}",
                     f"{np.rad2deg(errors[name]['orientation'].max()):.6f}"))
        section.numbers[f"lm_{name}_mean_position_error"] = float(errors[name]["position"].mean())
    section.tables.append(Table(
        "LM network errors per test set",
        ("test set", "mean ‖Δp‖ (mm)", "max ‖Δp‖ (mm)", "mean attitude error (deg)", "max attitude error (deg)"),
        tuple(rows),
    ))
    growth = errors["near_boundary"]["position"].mean() / errors["nominal"]["position"].mean()
    section.comparisons.append(Comparison(
        "generalisation to near-boundary / out-of-range poses",
        "errors increase only slightly near the boundary, more out of range, still acceptable",
        f"mean position error ×{growth:.1f} near the boundary, "
        f"×{errors['out_of_range']['position'].mean() / errors['nominal']['position'].mean():.1f} out of range",
        "qualitative", "the paper's Figs 7-8 give no numbers; outside the training box the network "
        "extrapolates, which tanh units do poorly",
    ))
    return section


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
    network, _ = _trained(context, "lm")
    target_set = _test_sets(context)["nominal"]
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
    section = Section(title="Figure 18: Newton-Raphson convergence and the non-singular matrix trap")
    section.paragraphs.append(
        "Target: the first nominal test pose. Undamped Newton steps x ← x − J⁻¹ r from three starts. "
        + (f"The trap start is the closest of {tried} seeded random starts (within ±150 mm, ±69° of "
           f"the target) from which Newton ends non-converged with a full-rank but ill-conditioned "
           f"Jacobian (κ above {TRAP_CONDITION:.0e}); it is {offset_text} away. Of all {tried} starts "
           f"{converged_share * 100:.1f} % converge and {trap_share * 100:.1f} % are trapped."
           if trap is not None else
           f"None of {tried} seeded random starts (within ±150 mm, ±69°) fell into the matrix trap.")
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
        "the trap exists, but here only from starts tens of mm and degrees off; starts near the "
        "true pose converge in 2-4 steps",
    ))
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
    if method in ("lm", "bp"):
        assert network is not None, f"method {method} is drawn from its network"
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


def _training_curve(context: ReportContext, method: str, number: int) -> tuple[str, TrainingHistory]:
    _, history = _trained(context, method)
    figure = new_figure(7.5, 4.6)
    axes = figure.subplots()
    epochs = np.arange(len(history.train_mse))
    for key, values in (("train", history.train_mse), ("validation", history.validation_mse),
                        ("test", history.test_mse)):
        axes.semilogy(epochs, values, color=COLOURS[key], linewidth=1.4, label=key)
    axes.axvline(history.best_epoch, color="k", linestyle=":", linewidth=1.2,
                 label=f"best validation epoch {history.best_epoch}: {history.best_validation_mse:.3e}")
    axes.set_xlabel("epoch")
    axes.set_ylabel("MSE (normalised [-1, 1] units)")
    title = {"bp": "traditional BP (gradient descent with momentum)", "lm": "Levenberg-Marquardt"}[method]
    axes.set_title(f"Fig {number} — training curves, {title}\nstopped: {history.stop_reason}; "
                   f"{history.wall_time:.1f} s", fontsize=10)
    axes.grid(alpha=0.3, which="both")
    axes.legend(fontsize=8)
    return save_figure(figure, context.out_dir, f"fig{number}_{method}_training.png"), history


def figures_bp(context: ReportContext) -> Section:
    """Figs 19-20: BP training curves and its x-y position-error heatmap."""
    curve, history = _training_curve(context, "bp", 19)
    network, _ = _trained(context, "bp")
    heatmap, error = _heatmap(context, "bp", network, "20", 1e3, "mm")
    section = Section(title="Figures 19-20: traditional BP network")
    section.paragraphs.append(
        f"The same 6-{HIDDEN}-6 network and data trained by full-batch gradient descent with momentum "
        f"and an adaptive learning rate (MATLAB traingdx rules), {_epochs_note(context)}. "
        f"Best validation MSE {history.best_validation_mse:.3e} at epoch {history.best_epoch}; "
        f"x-y heatmap mean error {error.mean() * 1e3:.3f} mm, max {error.max() * 1e3:.3f} mm."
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


def figures_lm(context: ReportContext) -> Section:
    """Figs 21-23: LM training curves, x-y heatmap and relative error per pose component."""
    curve, history = _training_curve(context, "lm", 21)
    network, _ = _trained(context, "lm")
    heatmap, error = _heatmap(context, "lm", network, "22", 1e3, "mm")
    test = _test_sets(context)["nominal"]
    relative = _relative(context, network.predict(test.lengths), test)
    figure23 = _relative_error_figure(context, "lm", relative, "23")
    largest, smallest = float(np.nanmax(relative)), float(np.nanmin(relative))
    admitted = relative[np.isfinite(relative)]
    within = float(np.mean(admitted < paper.LM_MAX_RELATIVE_ERROR))
    worst = np.unravel_index(np.nanargmax(relative), relative.shape)
    worst_true = float(test.poses[worst])
    worst_text = (f"{worst_true * 1e3:.2f} mm" if worst[1] < 3 else f"{np.rad2deg(worst_true):.2f}°")
    section = Section(title="Figures 21-23: Levenberg-Marquardt network (the paper's method)")
    section.paragraphs.append(
        f"6-{HIDDEN}-6 network trained with MATLAB trainlm rules, {_epochs_note(context)}. Best "
        f"validation MSE {history.best_validation_mse:.3e} at epoch {history.best_epoch} "
        f"({history.stop_reason}). x-y heatmap: mean {error.mean() * 1e3:.4f} mm, max "
        f"{error.max() * 1e3:.4f} mm. Relative error on the nominal test set: largest "
        f"{largest * 100:.3g} %, smallest {smallest * 100:.3g} %, {within * 100:.1f} % of components "
        f"below the paper's 0.5 %. " + RELATIVE_NOTE
    )
    section.figures.append(FigureFile(curve, "Fig 21 — LM training, validation and test MSE per epoch (log scale)."))
    section.figures.append(FigureFile(heatmap, "Fig 22 — LM network position error over x-y (mm)."))
    section.figures.append(FigureFile(
        figure23, "Fig 23 — LM network relative error per pose component on the nominal test set "
        "(log scale, whiskers at minimum and maximum); dashed and dotted: the paper's bounds."))
    bp_history = _trained(context, "bp")[1]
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
        "the smallest of 1200 components depends on the sample; only its order of magnitude means much",
    ))
    section.comparisons.append(Comparison(
        "LM network FK: absolute position error (x-y heatmap)", f"~{paper.LM_ABSOLUTE_ERROR * 1e3:g} mm",
        f"mean {error.mean() * 1e3:.4f} mm, max {error.max() * 1e3:.4f} mm",
        relative_difference(float(error.max()), paper.LM_ABSOLUTE_ERROR) + " (max)",
        "the paper's heatmap scale; ours at the same height, no rotation",
    ))
    section.comparisons.append(Comparison(
        "LM against BP (validation MSE)", "LM: faster convergence and a smaller MSE",
        f"LM {history.best_validation_mse:.3e} vs BP {bp_history.best_validation_mse:.3e} "
        f"(×{bp_history.best_validation_mse / history.best_validation_mse:.3g})",
        "agrees" if history.best_validation_mse < bp_history.best_validation_mse else "differs", "",
    ))
    section.numbers.update({
        "lm_best_validation_mse": history.best_validation_mse,
        "lm_heatmap_mean_error": float(error.mean()),
        "lm_max_relative_error": largest,
        "lm_min_relative_error": smallest,
    })
    return section


def figures_hybrid(context: ReportContext) -> Section:
    """Beyond the paper: the hybrid solver's x-y heatmap and relative error (nanometres and below)."""
    network, _ = _trained(context, "lm")
    heatmap, error = _heatmap(context, "hybrid", network, "H1", 1e9, "nm")
    test = _test_sets(context)["nominal"]
    solution = solve_forward(context.platform, test.lengths, method="hybrid", network=network)
    relative = _relative(context, solution.poses, test)
    figure = _relative_error_figure(context, "hybrid", relative, "H2")
    section = Section(title="Beyond the paper: the hybrid solver (LM estimate refined by Newton)")
    section.paragraphs.append(
        f"The default solver takes the LM estimate and refines it with Newton steps to a leg residual "
        f"of 1e-12 m. x-y heatmap: mean {error.mean() * 1e9:.3g} nm, max {error.max() * 1e9:.3g} nm; "
        f"nominal test set: {int(np.sum(solution.converged))}/{len(test)} converged, largest relative "
        f"error {np.nanmax(relative) * 100:.3g} %. This is what lets the platform's forward kinematics "
        f"see the tens of nanometres the compensation is about."
    )
    section.figures.append(FigureFile(
        heatmap, "Fig H1 — hybrid solver position error over x-y, in nanometres: what remains is float64 "
        "rounding (~1e-16 m) without structure."))
    section.figures.append(FigureFile(
        figure, "Fig H2 — hybrid solver relative error per pose component on the nominal test set (log "
        "scale); exact zeros are drawn at float64 resolution (2.2e-14 %)."))
    section.comparisons.append(Comparison(
        "hybrid FK (beyond the paper): position error", "—",
        f"max {error.max() * 1e9:.3g} nm over the x-y map", "—",
        "Newton refinement of the network's estimate: float64 accuracy instead of ~0.02 mm",
    ))
    section.numbers.update({"hybrid_heatmap_max_error": float(error.max()),
                            "hybrid_max_relative_error": float(np.nanmax(relative))})
    return section


def table_timing(context: ReportContext) -> Section:
    """Table 6: computation time per forward-kinematics method, measured on this machine."""
    platform, settings = context.platform, context.settings
    rng = np.random.default_rng([context.seed, 6])
    data = sample_pose_set(platform, context.workspaces["nominal"], settings.timing_poses, rng)
    networks = {method: (_trained(context, trained)[0] if trained else None) for method, trained in TIMED_METHODS}
    lm_network = networks["lm"]
    assert lm_network is not None  # TIMED_METHODS trains it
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
        ("method", "batched µs per pose", "batched poses/s", "single solve median (µs)", "converged (1e-12 m)",
         "mean ‖Δp‖ (m)", "max ‖Δp‖ (m)"),
        tuple(rows),
        "'converged' applies the 1e-12 m leg-residual test to every method; the networks alone never "
        "reach it. Every solve_forward call also checks the leg residual of its result and, where "
        "that fails, its condition number; the last row is the bare network evaluation.",
    ))
    section.comparisons.append(Comparison(
        "computation time (Table 6)", "LM network faster than Newton-Raphson and BP (values not in the text)",
        f"batched: LM {batched['lm'] / len(data) * 1e6:.2f} µs, Newton {batched['newton'] / len(data) * 1e6:.2f} µs, "
        f"hybrid {batched['hybrid'] / len(data) * 1e6:.2f} µs per pose",
        "agrees" if batched["lm"] < batched["newton"] else "differs",
        "BP and LM networks cost the same to evaluate (same shape); they differ in training",
    ))
    return section
