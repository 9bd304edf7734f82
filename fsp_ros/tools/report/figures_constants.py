"""Report steps: Fig 9 (hinge layout) and what the project's constants were fitted to (with the cos α fit)."""

from __future__ import annotations

import numpy as np

from fsp_ros.core.kinematics import solve_inverse
from fsp_ros.core.platform import Platform
from fsp_ros.tools.report import paper
from fsp_ros.tools.report.content import FigureFile, Section, Table, relative_difference
from fsp_ros.tools.report.context import ReportContext
from fsp_ros.tools.report.figures_ik import EXAMPLE_OFFSET
from fsp_ros.tools.report.plotting import COLOURS, new_figure, save_figure

#: Extra vertical load of each disturbance case at the instant the paper quotes, N.
EXTRA_LOAD = {"nominal": 0.0, "step": paper.STEP_FORCE, "sine": paper.SINE_AMPLITUDE}


def home_cos_alpha(platform: Platform) -> float:
    """Mean cosine of the legs' angle to the vertical at home."""
    return float(solve_inverse(platform, platform.home_position, np.eye(3)).unit_vectors[:, 2].mean())


def figure_hinges(context: ReportContext) -> Section:
    """Fig 9: base and platform hinges seen from above at home, with leg numbers."""
    platform = context.platform
    base = platform.base_hinges
    top = platform.platform_hinges + platform.home_position  # at home, no rotation
    figure = new_figure(6.8, 6.4)
    axes = figure.subplots()
    for hinges, colour, marker, label in ((base, COLOURS["ideal"], "o", "base hinges a_i (fsp_base)"),
                                          (top, COLOURS["uncompensated"], "^", "platform hinges b_i at home")):
        radius = float(np.linalg.norm(hinges[:, :2], axis=1).mean())
        circle = np.linspace(0.0, 2 * np.pi, 361)
        axes.plot(radius * 1e3 * np.cos(circle), radius * 1e3 * np.sin(circle), "--", color=colour, linewidth=0.8)
        axes.plot(hinges[:, 0] * 1e3, hinges[:, 1] * 1e3, marker, color=colour, markersize=9,
                  label=f"{label}, radius {radius * 1e3:.1f} mm")
    for leg in range(6):
        axes.plot([base[leg, 0] * 1e3, top[leg, 0] * 1e3], [base[leg, 1] * 1e3, top[leg, 1] * 1e3], "-",
                  color="0.4", linewidth=1.6)
        middle = (base[leg, :2] + top[leg, :2]) / 2 * 1e3
        axes.annotate(str(leg + 1), (float(middle[0]), float(middle[1])), ha="center", va="center",
                      fontsize=9, bbox={"boxstyle": "circle,pad=0.25", "facecolor": "white", "edgecolor": "0.4"})
    axes.plot([], [], "-", color="0.4", label="leg i (top view), number at its middle")
    axes.set_aspect("equal")
    axes.set_xlabel("x (mm)")
    axes.set_ylabel("y (mm)")
    axes.set_title("Fig 9 — hinge layout seen from above (ours: the paper's Table 2 is not available)", fontsize=9.5)
    axes.grid(alpha=0.3)
    extent = float(np.abs(base[:, :2]).max()) * 1e3 * 1.25
    axes.set_xlim(-extent, extent)
    axes.set_ylim(-extent, extent * 1.25)
    axes.legend(fontsize=7.5, loc="upper center", ncol=1)
    name = save_figure(figure, context.out_dir, "fig09_hinges.png")
    section = Section(title="Figure 9: hinge layout")
    section.paragraphs.append(
        f"The paper's Fig 9 and Table 2 are not in its text; this is our layout (`{context.config_path.name}`), "
        f"leg i joining a_i to b_i as in Table 2; home height {platform.home_height * 1e3:.0f} mm, leg lengths "
        f"in Table 1."
    )
    section.figures.append(FigureFile(name, "Fig 9 — base (circles) and platform (triangles) hinges from above "
                                            "at home, legs numbered as in Tables 2-3."))
    return section


def _model(platform: Platform) -> dict[tuple[str, str], float]:
    """The coefficient a of each disturbance number, value = a / cos α (forces N, compensation m, voltage V)."""
    coefficients = {}
    for case, extra in EXTRA_LOAD.items():
        force = (platform.weight + extra) / 6.0
        coefficients[(case, "force")] = force
        coefficients[(case, "compensation")] = force / platform.stiffness
        coefficients[(case, "voltage")] = force / platform.stiffness / platform.stroke_per_volt
    return coefficients


def fit_cos_alpha(platform: Platform) -> tuple[float, dict[tuple[str, str], float]]:
    """cos α that best fits the paper's disturbance numbers (relative least squares), nominal force left out.

    Each number is ``a / cos α`` with ``a`` from the weight, k and n d33 of ``platform``; with
    ``u = 1 / cos α`` the relative residuals ``a u / p - 1`` are linear in ``u``. The nominal force
    is left out: no cos α ≤ 1 gives less than W/6. Returns cos α and the coefficients used.
    """
    coefficients = _model(platform)
    used = [key for key in coefficients if key != ("nominal", "force")]
    ratios = np.array([coefficients[key] / paper.DISTURBANCE[key[0]][key[1]] for key in used])
    inverse = float(np.sum(ratios) / np.sum(ratios**2))
    return 1.0 / inverse, coefficients


def constants_fitted(context: ReportContext) -> Section:
    """Which paper numbers fixed which constants of ours, and the one-parameter cos α fit with its residuals."""
    platform = context.platform
    ours = home_cos_alpha(platform)
    fitted, coefficients = fit_cos_alpha(platform)
    disturbance = paper.DISTURBANCE
    d33_implied = [disturbance[case]["compensation"] / disturbance[case]["voltage"] for case in disturbance]
    k_from_limit = paper.MAX_FORCE / (np.mean(d33_implied) * paper.MAX_VOLTAGE)
    k_from_pairs = [disturbance[case]["force"] / disturbance[case]["compensation"] for case in ("step", "sine")]
    cos_from_forces = [(platform.weight + EXTRA_LOAD[case]) / (6.0 * disturbance[case]["force"])
                       for case in ("step", "sine")]
    section = Section(title="What the constants were fitted to")
    section.paragraphs.append(
        "The paper's Tables 1-2 are not in its text, so the geometry, the PZT constants and the Table 3 "
        "pose are ours, chosen so that the paper's numbers come out. A number a constant was fitted to "
        "cannot confirm the model; the closing table marks each comparison 'fitted' or 'predicted'. "
        "Which paper numbers fixed which constant:"
    )
    section.tables.append(Table(
        "Constants and the paper's numbers that fix them",
        ("constant", "ours (configuration)", "fixed by", "what those numbers imply"),
        (
            ("weight W = m g", f"{platform.weight:.2f} N", "the rated load 490 N (50 kg, g = 9.8)", f"{paper.LOAD:g} N"),
            ("d33 (n = 1)", f"{platform.d33 * 1e12:.4g} pm/V", "the δ / V pairs of the nominal, step and sine cases",
             " / ".join(f"{value * 1e12:.1f}" for value in d33_implied) + " pm/V"),
            ("k = E A / t", f"{platform.stiffness:.4g} N/m", ("F_max = k n d33 V_max = 169.65 N (with d33 above); "
             "also f / δ of the step and sine cases"),
             f"{k_from_limit:.4g} N/m; f / δ: " + " / ".join(f"{value:.4g}" for value in k_from_pairs) + " N/m"),
            ("cos α at home (geometry)", f"{ours:.4f}", "the step and sine forces with W (f = (W + ΔF) / (6 cos α))",
             " / ".join(f"{value:.5f}" for value in cos_from_forces) + f"; all eight numbers at once: {fitted:.4f}"),
            ("Table 3 pose x, y", f"{EXAMPLE_OFFSET[0] * 1e3:g} mm, {EXAMPLE_OFFSET[1] * 1e3:g} mm",
             ("the compensation range 27.9–47.4 nm (two numbers, two "
             "coordinates)"), "—"),
            ("V_max", f"{platform.max_voltage:g} V", "stated by the paper", f"{paper.MAX_VOLTAGE:g} V"),
        ),
    ))
    rows = []
    residuals_fit, residuals_ours = [], []
    for (case, quantity), coefficient in coefficients.items():
        reference = disturbance[case][quantity]
        scale, unit = {"force": (1.0, "N"), "compensation": (1e9, "nm"), "voltage": (1.0, "V")}[quantity]
        at_fit, at_ours = coefficient / fitted, coefficient / ours
        left_out = (case, quantity) == ("nominal", "force")
        if not left_out:
            residuals_fit.append((at_fit - reference) / reference)
            residuals_ours.append((at_ours - reference) / reference)
        rows.append((f"{case} {quantity}", f"{reference * scale:g} {unit}", f"{coefficient / reference:.5f}",
                     f"{at_fit * scale:.2f} {unit}", relative_difference(at_fit, reference),
                     f"{at_ours * scale:.2f} {unit}", relative_difference(at_ours, reference)
                     + (" (left out of the fit)" if left_out else "")))
    rms_fit = float(np.sqrt(np.mean(np.square(residuals_fit))))
    rms_ours = float(np.sqrt(np.mean(np.square(residuals_ours))))
    section.paragraphs.append(
        f"One value fitted: with W, k and n d33 of the configuration, every disturbance number of the paper is "
        f"a / cos α, so cos α alone can be fitted to them (relative least squares). The eight numbers other "
        f"than the nominal force (which needs cos α > 1) give cos α = {fitted:.4f}, RMS residual "
        f"{rms_fit * 100:.3f} %; our geometry's cos α = {ours:.4f} leaves {rms_ours * 100:.3f} %. The paper's "
        f"forces alone give {cos_from_forces[0]:.4f} and {cos_from_forces[1]:.4f}: "
        f"({platform.weight:g} + {paper.STEP_FORCE:g}) / (6 · {ours:.4f}) = "
        f"{(platform.weight + paper.STEP_FORCE) / (6 * ours):.2f} N, not {disturbance['step']['force']:g} N."
    )
    section.tables.append(Table(
        f"The cos α fit: each number, the cos α it implies alone, and the residuals at the fit ({fitted:.4f}) "
        f"and at ours ({ours:.4f})",
        ("paper number", "paper", "cos α it implies", f"at cos α = {fitted:.4f}", "residual",
         f"at cos α = {ours:.4f} (ours)", "residual"),
        tuple(rows),
    ))
    section.numbers.update({"cos_alpha_fit": fitted, "cos_alpha_fit_rms_residual": rms_fit,
                            "cos_alpha_ours_rms_residual": rms_ours})
    return section
