"""Report step beyond the paper: forward kinematics from noisy leg-length measurements."""

from __future__ import annotations

import numpy as np

from fsp_ros.core.forward import solve_forward
from fsp_ros.core.kinematics import solve_inverse
from fsp_ros.learning.dataset import sample_pose_set
from fsp_ros.learning.network import pose_errors
from fsp_ros.tools.report.content import Comparison, FigureFile, Section, Table
from fsp_ros.tools.report.context import ReportContext
from fsp_ros.tools.report.networks import lm
from fsp_ros.tools.report.plotting import COLOURS, new_figure, save_figure

#: Standard deviations of the Gaussian leg-length noise, m (0.1 nm to 10 µm).
NOISE_LEVELS = (1e-10, 1e-9, 1e-8, 1e-7, 1e-6, 1e-5)
#: Methods compared, with label and colour.
METHODS = {
    "newton": ("Newton-Raphson from home", COLOURS["ideal"]),
    "lm": ("LM network alone", COLOURS["near_boundary"]),
    "hybrid": ("hybrid (LM + Newton)", COLOURS["compensated"]),
}


def _solve(context: ReportContext, method: str, lengths: np.ndarray) -> np.ndarray:
    network, _ = lm(context)
    if method == "lm":
        return network.predict(lengths)
    return solve_forward(context.platform, lengths, method=method, network=network).poses


def figure_sensor_noise(context: ReportContext) -> Section:
    """Mean position error against leg-length noise σ for Newton, the LM network and the hybrid."""
    platform = context.platform
    rng = np.random.default_rng([context.seed, 11])
    data = sample_pose_set(platform, context.workspaces["nominal"], context.settings.noise_poses, rng)
    noise = rng.standard_normal(data.lengths.shape)  # one draw, scaled per level
    clean = {method: float(pose_errors(_solve(context, method, data.lengths), data.poses)["position"].mean())
             for method in METHODS}
    errors = {method: [float(pose_errors(_solve(context, method, data.lengths + sigma * noise), data.poses)
                             ["position"].mean()) for sigma in NOISE_LEVELS] for method in METHODS}
    compensation = float(solve_inverse(platform, platform.home_position, np.eye(3)).compression.mean())
    gain = [error / sigma for error, sigma in zip(errors["hybrid"], NOISE_LEVELS, strict=True)]
    gain_text = f"{min(gain):.3g}" if max(gain) < 1.01 * min(gain) else f"{min(gain):.3g}–{max(gain):.3g}"

    figure = new_figure(8.0, 5.0)
    axes = figure.subplots()
    styles = {"newton": {"marker": "o", "markersize": 11, "markerfacecolor": "none", "linewidth": 3.5, "alpha": 0.6},
              "lm": {"marker": "s", "markersize": 6}, "hybrid": {"marker": "o", "markersize": 5}}
    for method, (label, colour) in METHODS.items():
        axes.loglog(NOISE_LEVELS, errors[method], "-", color=colour, label=f"{label} (clean: {clean[method]:.2e} m)",
                    **styles[method])
    axes.loglog(NOISE_LEVELS, NOISE_LEVELS, ":", color="grey", label="error = σ")
    axes.axhline(compensation, color=COLOURS["limit"], linestyle="--", linewidth=1.2,
                 label=f"nominal compensation {compensation * 1e9:.1f} nm")
    axes.set_xlabel("leg-length noise σ (m, Gaussian, each leg independent)")
    axes.set_ylabel("mean position error ‖Δp‖ (m)")
    axes.set_title(f"Fig N1 — forward kinematics from noisy leg lengths ({len(data)} nominal poses; "
                   f"Newton and hybrid coincide)", fontsize=10)
    axes.grid(alpha=0.3, which="both")
    axes.legend(fontsize=7.5, loc="lower right")
    name = save_figure(figure, context.out_dir, "fign1_sensor_noise.png")

    above = [sigma for sigma, error in zip(NOISE_LEVELS, errors["hybrid"], strict=True) if error > compensation]
    crossing = above[0] if above else None
    section = Section(title="Beyond the paper: forward kinematics under leg-length sensor noise")
    section.paragraphs.append(
        f"{len(data)} nominal poses; their exact leg lengths plus independent Gaussian noise of σ = "
        f"{NOISE_LEVELS[0]:g}–{NOISE_LEVELS[-1]:g} m (one seeded draw, scaled). Six noisy lengths still "
        f"define a pose, so Newton and the hybrid converge, to the wrong pose: their error is "
        f"{gain_text} × σ, while the LM network's own error hides the noise until σ "
        f"approaches it. The hybrid's nanometres therefore hold only for clean inputs: its error exceeds the "
        f"{compensation * 1e9:.1f} nm compensation "
        + (f"from σ = {crossing:g} m on." if crossing is not None else "at none of these noise levels.")
    )
    rows = [(f"{sigma:g}", *(f"{errors[method][index]:.3e}" for method in METHODS))
            for index, sigma in enumerate(NOISE_LEVELS)]
    section.tables.append(Table(
        "Mean position error (m) against leg-length noise σ (m)",
        ("σ (m)", *(METHODS[method][0] for method in METHODS)),
        (("0 (clean)", *(f"{clean[method]:.3e}" for method in METHODS)), *rows),
    ))
    section.figures.append(FigureFile(
        name, "Fig N1 — mean position error against leg-length noise σ (log-log); dotted: error = σ; dashed: "
        "the nominal compensation the forward kinematics is meant to resolve."))
    section.comparisons.append(Comparison(
        "forward kinematics from noisy leg lengths (beyond the paper)", "— (the paper uses exact lengths)",
        f"hybrid error {gain_text} × σ; above the {compensation * 1e9:.1f} nm compensation "
        + (f"from σ = {crossing:g} m" if crossing is not None else "nowhere in the range"), "—",
        "the forward kinematics can only be as good as the leg-length sensor",
    ))
    section.numbers["noise_hybrid_gain_min"] = min(gain)
    section.numbers["noise_hybrid_gain_max"] = max(gain)
    return section
