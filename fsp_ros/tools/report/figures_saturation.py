"""Report step beyond the paper's Figs 15-17: the worst leg over the x-y workspace and the saturation boundary."""

from __future__ import annotations

import numpy as np
from matplotlib.ticker import MaxNLocator

from fsp_ros.core.kinematics import solve_inverse
from fsp_ros.core.rotations import FloatArray
from fsp_ros.tools.report import paper
from fsp_ros.tools.report.content import Comparison, FigureFile, Section, Table
from fsp_ros.tools.report.context import ReportContext
from fsp_ros.tools.report.plotting import new_figure, save_figure

#: Extra vertical (downward) load of each map, N, and its label.
LOADS = {
    "nominal": (0.0, "nominal (gravity only)"),
    "step": (paper.STEP_FORCE, f"after the {paper.STEP_FORCE:g} N step"),
    "sine": (paper.SINE_AMPLITUDE, f"sine peak (+{paper.SINE_AMPLITUDE:g} N)"),
}


def _grid(context: ReportContext) -> tuple[FloatArray, FloatArray, FloatArray]:
    extent = context.workspaces["out_of_range"].position
    axis = np.linspace(-extent, extent, context.settings.manipulability_grid)
    grid_x, grid_y = np.meshgrid(axis, axis)
    positions = np.stack([grid_x.ravel(), grid_y.ravel(), np.full(grid_x.size, context.platform.home_height)], axis=1)
    return grid_x, grid_y, positions


def worst_leg_forces(context: ReportContext, positions: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Leg forces under gravity ``(N, 6)`` and their change per newton of extra downward load ``(N, 6)``."""
    rotations = np.broadcast_to(np.eye(3), (len(positions), 3, 3))
    gravity = solve_inverse(context.platform, positions, rotations).forces
    unit = np.array([0.0, 0.0, -1.0, 0.0, 0.0, 0.0])
    loaded = solve_inverse(context.platform, positions, rotations, disturbance=unit).forces
    return gravity, loaded - gravity


def figures_saturation(context: ReportContext) -> Section:
    """Worst-leg voltage (and force, compensation) maps per load, and the extra load that saturates the first leg."""
    platform = context.platform
    grid_x, grid_y, positions = _grid(context)
    gravity, per_newton = worst_leg_forces(context, positions)
    with np.errstate(divide="ignore", invalid="ignore"):
        margin = np.where(per_newton > 0.0, (platform.max_force - gravity) / per_newton, np.inf)
    boundary = margin.min(axis=1).reshape(grid_x.shape)  # N of extra load at which the first leg saturates
    to_volts = 1.0 / (platform.stiffness * platform.stroke_per_volt)  # V per N of axial force
    figure = new_figure(13.0, 10.0)
    panels = figure.subplots(2, 2).ravel()
    worst = {case: (gravity + extra * per_newton).max(axis=1).reshape(grid_x.shape)
             for case, (extra, _) in LOADS.items()}
    volts = MaxNLocator(nbins=16).tick_values(min(float(v.min()) for v in worst.values()) * to_volts,
                                              max(float(v.max()) for v in worst.values()) * to_volts)
    bar_label = (f"worst-leg drive voltage V (V)\nforce f = {1.0 / to_volts:.4g} N/V × V, "
                 f"compensation δ = {platform.stroke_per_volt * 1e9:.3g} nm/V × V")
    for panel, (case, (_, label)) in zip(panels[:3], LOADS.items(), strict=True):
        filled = panel.contourf(grid_x * 1e3, grid_y * 1e3, worst[case] * to_volts, levels=volts, cmap="plasma")
        figure.colorbar(filled, ax=panel, label=bar_label)
        if worst[case].max() * to_volts > platform.max_voltage:
            lines = panel.contour(grid_x * 1e3, grid_y * 1e3, worst[case] * to_volts, levels=[platform.max_voltage],
                                  colors="white", linewidths=2.0)
            panel.clabel(lines, fmt=f"V_max {platform.max_voltage:g} V", fontsize=7.5)
        panel.set_title(f"{label}: the most loaded leg", fontsize=9.5)
    panel = panels[3]
    filled = panel.contourf(grid_x * 1e3, grid_y * 1e3, boundary, levels=16, cmap="viridis")
    figure.colorbar(filled, ax=panel, label="extra downward load that saturates the first leg (N)")
    marks = [level for level in (0.0, paper.STEP_FORCE) if boundary.min() < level < boundary.max()]
    if marks:
        lines = panel.contour(grid_x * 1e3, grid_y * 1e3, boundary, levels=marks, colors="white", linewidths=2.0)
        panel.clabel(lines, fmt={0.0: "0 N: saturated by gravity", paper.STEP_FORCE: f"{paper.STEP_FORCE:g} N (the step)"},
                     fontsize=7.5)
    panel.set_title(f"Saturation boundary: first leg at F_max = {platform.max_force:.2f} N "
                    f"(= V_max {platform.max_voltage:g} V)", fontsize=9.5)
    half = context.workspaces["nominal"].position * 1e3
    for axes in panels:
        axes.plot([-half, half, half, -half, -half], [-half, -half, half, half, -half], "--", color="white",
                  linewidth=1.3, label=f"nominal box ±{half:g} mm")
        axes.set_xlabel("x (mm)")
        axes.set_ylabel("y (mm)")
        axes.set_aspect("equal")
    panels[0].legend(loc="lower left", fontsize=7, facecolor="0.35", labelcolor="white", framealpha=0.9)
    figure.suptitle(f"Fig S1 — worst leg over x-y at z = {platform.home_height * 1e3:.0f} mm, no rotation, "
                    f"load {platform.weight:.0f} N plus the extra load", fontsize=11)
    name = save_figure(figure, context.out_dir, "figs1_saturation.png")

    centre = np.unravel_index(np.argmin(np.hypot(grid_x, grid_y)), grid_x.shape)
    nominal_mask = (np.abs(grid_x) <= half / 1e3 + 1e-12) & (np.abs(grid_y) <= half / 1e3 + 1e-12)
    rows = []
    for case, (_, label) in LOADS.items():
        values = worst[case]
        rows.append((label, f"{values[centre]:.2f}", f"{values[nominal_mask].max():.2f}", f"{values.max():.2f}",
                     f"{values.max() * to_volts:.2f}", f"{values.max() / platform.stiffness * 1e9:.2f}"))
    section = Section(title="Saturation over the workspace (beyond Figs 15-17)")
    section.paragraphs.append(
        f"Figs 15-17 show the mean leg at home only. Over the x-y grid (±{grid_x.max() * 1e3:g} mm at "
        f"z = {platform.home_height * 1e3:.0f} mm, no rotation) the leg carrying the most is the one that "
        f"saturates first. Voltage, force and compensation are proportional (δ = f / k, V = δ / (n d33)), "
        f"and F_max = k n d33 V_max, so force and voltage saturate at the same load. The extra downward load "
        f"that brings the first leg to F_max is {boundary[centre]:.1f} N at home, "
        f"{boundary[nominal_mask].min():.1f} N at worst in the nominal box and {boundary.min():.1f} N over the "
        f"whole map (negative: gravity alone saturates it). The paper's {paper.STEP_FORCE:g} N step "
        + ("stays below the limit everywhere in the nominal box."
           if boundary[nominal_mask].min() > paper.STEP_FORCE else
           f"saturates the most loaded leg over {np.mean(boundary[nominal_mask] < paper.STEP_FORCE) * 100:.0f} % "
           f"of the nominal box (its corners): its 'far below the saturation boundary' holds at home only.")
    )
    section.tables.append(Table(
        "Worst-leg axial force (N) per load",
        ("load", "at home", "worst in the nominal box", "worst over the map", "its voltage (V)", "its compensation (nm)"),
        tuple(rows),
    ))
    section.figures.append(FigureFile(
        name, "Fig S1 — worst-leg drive voltage (one colour scale; force and compensation are proportional) under the "
        "nominal load, after the step and at the sine peak, and the extra load that saturates the first leg "
        "(bottom right); dashed: the nominal box."))
    section.comparisons.append(Comparison(
        "saturation margin (beyond the paper)", "every case below the limits (at home)",
        f"first leg saturates at +{boundary[centre]:.1f} N extra load at home, +{boundary[nominal_mask].min():.1f} N "
        f"at worst in the nominal box", "agrees" if boundary[nominal_mask].min() > paper.STEP_FORCE else "differs",
        "the paper checks the mean leg at home only; off centre the most loaded leg carries more"
        + ("" if boundary[nominal_mask].min() > paper.STEP_FORCE else
           f", and the {paper.STEP_FORCE:g} N step saturates it in part of the nominal box"),
    ))
    section.numbers.update({
        "saturation_margin_home": float(boundary[centre]),
        "saturation_margin_nominal_min": float(boundary[nominal_mask].min()),
        "saturation_margin_map_min": float(boundary.min()),
    })
    return section
