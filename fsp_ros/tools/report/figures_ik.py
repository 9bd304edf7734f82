"""Report steps of the inverse-kinematics half of the paper: Tables 1-3 and Figures 12-17."""

from __future__ import annotations

import numpy as np

from fsp_ros.core.ellipsoids import COMPENSATION_CASES, LoadedState, compare_compensation
from fsp_ros.core.kinematics import (
    check_limits,
    condition_number,
    manipulability,
    solve_inverse,
    statics_jacobian,
)
from fsp_ros.core.loads import LoadProfile
from fsp_ros.core.rotations import FloatArray, rpy_to_matrix
from fsp_ros.tools.report import paper
from fsp_ros.tools.report.content import Comparison, FigureFile, Section, Table, relative_difference
from fsp_ros.tools.report.context import ReportContext
from fsp_ros.tools.report.plotting import COLOURS, new_figure, save_figure

#: The off-centre example pose of Table 3, offset from home: x, y (m); no rotation.
EXAMPLE_OFFSET = (13.6e-3, 3.0e-3)
#: Disturbance runs: duration (s) and the pose (home).
DISTURBANCE_DURATION = 3.0
#: How the paper describes the uncompensated ellipsoid's change (its Figs 13-14 have no numbers).
PAPER_ELLIPSOID_CHANGE = {"centre": "slightly", "edge": "significantly, with severe distortion"}
#: Names of the pose components, with the unit their errors are shown in.
POSE_ERROR_LABELS = ("x", "y", "z", "roll", "pitch", "yaw")


def _mm(value: float) -> str:
    return f"{value * 1e3:.3f}"


def tables_platform(context: ReportContext) -> Section:
    """Tables 1-2: the parameters and hinge coordinates of the configuration actually used."""
    platform = context.platform
    home = solve_inverse(platform, platform.home_position, np.eye(3))
    cos_alpha = home.unit_vectors[:, 2]
    rows: list[tuple[str, ...]] = []
    for ring, hinges in (("base", platform.base_hinges), ("platform", platform.platform_hinges)):
        radii = np.linalg.norm(hinges[:, :2], axis=1)
        angles = np.sort(np.mod(np.arctan2(hinges[:, 1], hinges[:, 0]), 2 * np.pi))
        gaps = np.diff(np.r_[angles, angles[0] + 2 * np.pi])
        rows.append((f"{ring} hinge radius", f"{radii.mean() * 1e3:.3f}", "mm",
                     f"range {radii.min() * 1e3:.3f}–{radii.max() * 1e3:.3f}"))
        rows.append((f"{ring} hinge pair half-angle", f"{np.rad2deg(gaps.min()) / 2:.3f}", "deg",
                     "half the smallest angular gap between neighbouring hinges"))
    rows += [
        ("home height (platform origin above base)", _mm(platform.home_height), "mm", ""),
        ("leg length at home", f"{home.lengths.mean() * 1e3:.3f}", "mm",
         f"range {home.lengths.min() * 1e3:.3f}–{home.lengths.max() * 1e3:.3f}"),
        ("cos α of the legs to the vertical at home", f"{cos_alpha.mean():.4f}", "", ""),
        ("leg stroke", f"{_mm(platform.min_length)}–{_mm(platform.max_length)}", "mm", ""),
        ("mass of platform and payload", f"{platform.mass:g}", "kg", ""),
        ("gravity g", f"{platform.gravity:g}", "m/s²", ""),
        ("weight W = m g", f"{platform.weight:.2f}", "N", f"paper {paper.LOAD:g} N"),
        ("PZT elastic modulus E", f"{platform.elastic_modulus:.4g}", "Pa", ""),
        ("PZT cross-section A", f"{platform.area * 1e6:.4g}", "mm²", ""),
        ("PZT thickness t", _mm(platform.thickness), "mm", ""),
        ("PZT stiffness k = E A / t", f"{platform.stiffness:.4g}", "N/m", ""),
        ("d33", f"{platform.d33 * 1e12:.4g}", "pm/V", ""),
        ("PZT layers n", f"{platform.layers}", "", ""),
        ("drive voltage range", f"{platform.min_voltage:g}–{platform.max_voltage:g}", "V", ""),
        ("largest compensable force F_max = k n d33 V_max", f"{platform.max_force:.2f}", "N",
         f"paper {paper.MAX_FORCE} N"),
        ("largest compensation n d33 V_max", f"{platform.stroke_per_volt * platform.max_voltage * 1e9:.2f}",
         "nm", ""),
    ]
    hinge_rows = tuple(
        (str(i + 1), *(f"{v * 1e3:.6f}" for v in platform.base_hinges[i]),
         *(f"{v * 1e3:.6f}" for v in platform.platform_hinges[i]))
        for i in range(6)
    )
    section = Section(title="Tables 1-2: platform parameters and hinge coordinates")
    section.paragraphs.append(
        f"The paper's Tables 1 and 2 are not in its text, so the geometry below is this project's "
        f"(read from `{context.config_path.name}`): chosen so that the legs lean at cos α = "
        f"{cos_alpha.mean():.4f} at home and k n d33 V_max = {platform.max_force:.2f} N (the paper's limit: "
        f"{paper.MAX_FORCE} N); see 'What the constants were fitted to'."
    )
    section.tables.append(Table("Table 1: platform parameters", ("parameter", "value", "unit", "note"),
                                tuple(rows)))
    section.tables.append(Table(
        "Table 2: hinge coordinates (mm); a_i in fsp_base, b_i in fsp_platform",
        ("leg", "a_x", "a_y", "a_z", "b_x", "b_y", "b_z"), hinge_rows,
    ))
    section.comparisons.append(Comparison(
        "load (platform + payload)", f"{paper.LOAD:g} N", f"{platform.weight:.2f} N",
        relative_difference(platform.weight, paper.LOAD),
        f"{platform.mass:g} kg at g = {platform.gravity:g} m/s² (the paper: 50 kg at 9.8)", basis="input",
    ))
    paper_d33 = paper.DISTURBANCE["nominal"]["compensation"] / paper.DISTURBANCE["nominal"]["voltage"]
    section.comparisons.append(Comparison(
        "limits V_max / F_max", f"{paper.MAX_VOLTAGE:g} V / {paper.MAX_FORCE} N",
        f"{platform.max_voltage:g} V / {platform.max_force:.2f} N",
        relative_difference(platform.max_force, paper.MAX_FORCE),
        f"F_max = k n d33 V_max with our k = {platform.stiffness:.4g} N/m and d33 = {platform.d33 * 1e12:.4g} "
        f"pm/V; the paper implies d33 = {paper_d33 * 1e12:.1f} pm/V "
        f"(38.5 nm / 77.1 V) and k = {paper.MAX_FORCE / (500e-12 * paper.MAX_VOLTAGE):.4g} N/m (with 500 pm/V)",
        basis="fitted",
    ))
    section.numbers.update({
        "weight": platform.weight,
        "max_force": platform.max_force,
        "home_cos_alpha": float(cos_alpha.mean()),
    })
    return section


def example_pose(context: ReportContext) -> FloatArray:
    """The Table 3 pose ``(6,)``: home height, x and y of :data:`EXAMPLE_OFFSET`, no rotation."""
    pose = context.platform.home_pose
    pose[:2] = EXAMPLE_OFFSET
    return pose


def table_example_pose(context: ReportContext) -> Section:
    """Table 3: per-leg inverse kinematics and compensation at the example pose, and the FEM check."""
    platform = context.platform
    pose = example_pose(context)
    solution = solve_inverse(platform, pose[:3], rpy_to_matrix(pose[3:]))
    limits = check_limits(platform, solution)
    rows = tuple(
        (str(i + 1), f"{solution.lengths[i] * 1e3:.6f}", f"{solution.forces[i]:.3f}",
         f"{solution.compression[i] * 1e9:.2f}", f"{solution.voltages[i]:.2f}",
         f"{solution.commanded_lengths[i] * 1e3:.6f}", "yes" if limits.within_all[i] else "NO")
        for i in range(6)
    )
    low, high = float(solution.compression.min()), float(solution.compression.max())
    leg_one = float(solution.compression[0])
    section = Section(title="Table 3: inverse kinematics and compensation at the example pose")
    section.paragraphs.append(
        f"Example pose: x = {pose[0] * 1e3:.1f} mm, y = {pose[1] * 1e3:.1f} mm, "
        f"z = {pose[2] * 1e3:.1f} mm, no rotation; gravity only (W = {platform.weight:.1f} N). "
        f"Compensation ranges from {low * 1e9:.2f} nm to {high * 1e9:.2f} nm "
        f"(paper: {paper.COMPENSATION_RANGE[0] * 1e9:.1f}–{paper.COMPENSATION_RANGE[1] * 1e9:.1f} nm)."
    )
    section.paragraphs.append(
        f"FEM check of leg 1: the paper's Ansys model gave {paper.FEM_ANSYS * 1e9:.3f}e-6 mm against "
        f"its theory {paper.FEM_THEORY * 1e9:.3f}e-6 mm ({paper.FEM_DIFFERENCE * 100:.2f} %). The "
        f"finite-element model cannot be rerun here; our theory for leg 1 at the example pose is "
        f"{leg_one * 1e9:.3f}e-6 mm, on our geometry (the paper's hinge table is not available, so "
        f"which leg is 'leg 1' and its load differ)."
    )
    section.tables.append(Table(
        "Table 3: per leg at the example pose",
        ("leg", "ℓ (mm)", "axial force (N)", "δ (nm)", "voltage (V)", "L = ℓ + δ (mm)", "within limits"),
        rows,
    ))
    section.comparisons.append(Comparison(
        "compensation range at the Table 3 pose",
        f"{paper.COMPENSATION_RANGE[0] * 1e9:.1f}–{paper.COMPENSATION_RANGE[1] * 1e9:.1f} nm",
        f"{low * 1e9:.2f}–{high * 1e9:.2f} nm",
        f"{relative_difference(low, paper.COMPENSATION_RANGE[0])} / "
        f"{relative_difference(high, paper.COMPENSATION_RANGE[1])}",
        "the pose was chosen on our geometry to give the paper's range; the paper's pose and "
        "Table 2 are not available", basis="fitted",
    ))
    section.comparisons.append(Comparison(
        "FEM check, leg 1", f"{paper.FEM_ANSYS * 1e9:.3f}e-6 mm Ansys vs "
        f"{paper.FEM_THEORY * 1e9:.3f}e-6 mm theory", f"{leg_one * 1e9:.3f}e-6 mm theory",
        relative_difference(leg_one, paper.FEM_THEORY),
        "no FEM here; our leg 1 at our fitted pose (the paper's leg numbering and pose are unknown)",
        basis="predicted (at a fitted pose)",
    ))
    section.numbers.update({
        "example_min_compensation": low,
        "example_max_compensation": high,
        "example_leg1_compensation": leg_one,
    })
    return section


def figure_manipulability_map(context: ReportContext) -> Section:
    """Fig 12: manipulability and condition number over x-y at the paper's platform height."""
    platform = context.platform
    extent = context.workspaces["out_of_range"].position
    axis = np.linspace(-extent, extent, context.settings.manipulability_grid)
    grid_x, grid_y = np.meshgrid(axis, axis)
    positions = np.stack(
        [grid_x.ravel(), grid_y.ravel(), np.full(grid_x.size, paper.MANIPULABILITY_HEIGHT)], axis=1
    )
    rotations = np.broadcast_to(np.eye(3), (len(positions), 3, 3))
    jacobian, _, _ = statics_jacobian(platform, positions, rotations)
    values = manipulability(jacobian).reshape(grid_x.shape)
    kappa = condition_number(jacobian).reshape(grid_x.shape)
    centre = float(manipulability(statics_jacobian(
        platform, np.array([0.0, 0.0, paper.MANIPULABILITY_HEIGHT]), np.eye(3))[0]))
    best = np.unravel_index(np.argmax(values), values.shape)
    nominal_extent = context.workspaces["nominal"].position
    inside = (np.abs(grid_x) <= nominal_extent + 1e-12) & (np.abs(grid_y) <= nominal_extent + 1e-12)
    nominal_min = float(values[inside].min())
    overall_min = float(values.min())

    figure = new_figure(11.5, 4.8)
    panels = figure.subplots(1, 2)
    for panel, data, label, cmap in (
        (panels[0], values * 1e3, "manipulability |det J| (10⁻³ m³)", "viridis"),
        (panels[1], kappa, "condition number κ (J in m)", "magma_r"),
    ):
        filled = panel.contourf(grid_x * 1e3, grid_y * 1e3, data, levels=14, cmap=cmap)
        panel.contour(grid_x * 1e3, grid_y * 1e3, data, levels=filled.levels, colors="k",
                      linewidths=0.3, alpha=0.5)
        figure.colorbar(filled, ax=panel, label=label)
        for name, style in (("nominal", "--"), ("near_boundary", ":")):
            half = context.workspaces[name].position * 1e3
            panel.plot([-half, half, half, -half, -half], [-half, -half, half, half, -half],
                       style, color="white", linewidth=1.4, label=f"{name.replace('_', '-')} box ±{half:g} mm")
        panel.plot(grid_x[best] * 1e3, grid_y[best] * 1e3, "w*", markersize=11,
                   markeredgecolor="k", label="maximum manipulability")
        panel.set_xlabel("x (mm)")
        panel.set_ylabel("y (mm)")
        panel.set_aspect("equal")
        panel.legend(loc="lower left", fontsize=7, facecolor="0.35", labelcolor="white", framealpha=0.9)
    panels[0].set_title(f"Manipulability at z = {paper.MANIPULABILITY_HEIGHT * 1e3:.0f} mm, no rotation")
    panels[1].set_title("Condition number κ of the statics Jacobian")
    name = save_figure(figure, context.out_dir, "fig12_manipulability.png")

    section = Section(title="Figure 12: manipulability over x-y at z = 270 mm")
    zero_free = overall_min > 0.0 and np.all(np.isfinite(kappa))
    section.paragraphs.append(
        f"Grid of {values.shape[0]} × {values.shape[1]} poses over ±{extent * 1e3:g} mm. The maximum "
        f"{values[best] * 1e3:.4f}e-3 m³ is at x = {grid_x[best] * 1e3:.1f} mm, y = "
        f"{grid_y[best] * 1e3:.1f} mm; inside the nominal box the smallest value is "
        f"{nominal_min / centre * 100:.1f} % of the centre value, over the whole map "
        f"{overall_min / centre * 100:.1f} %. Zero-free check: "
        f"{'no zero and a finite κ everywhere' if zero_free else 'FAILED, a zero or infinite κ occurs'} "
        f"(κ from {kappa.min():.2f} to {kappa.max():.2f})."
    )
    section.figures.append(FigureFile(
        name, "Fig 12 — manipulability |det J| (left) and condition number κ (right) over x-y at "
        "z = 270 mm with no rotation; dashed: nominal box, dotted: near-boundary box. The colour "
        f"scales do not start at zero: the map varies by {(1 - overall_min / centre) * 100:.0f} % over "
        f"±{extent * 1e3:g} mm.",
    ))
    at_centre = bool(np.hypot(grid_x[best], grid_y[best]) <= axis[1] - axis[0])
    section.comparisons.append(Comparison(
        "manipulability map at z = 270 mm", "highest at the centre, no zero inside the workspace",
        f"highest at ({grid_x[best] * 1e3:.1f}, {grid_y[best] * 1e3:.1f}) mm; nominal-box minimum "
        f"{nominal_min / centre * 100:.1f} % of centre",
        "agrees" if at_centre and zero_free else "differs",
        "the paper gives no numbers for this map, only its shape",
    ))
    section.paragraphs.append(
        f"The condition number on this map stays below {kappa.max():.3g}, far from ik_node's "
        f"max_condition_number = {context.max_condition:g}: no pose of the map, or of our three test boxes, "
        f"approaches a singularity (see the near-singular test set for poses that do)."
    )
    section.numbers.update({
        "manipulability_centre": centre,
        "manipulability_nominal_min": nominal_min,
        "manipulability_min": overall_min,
        "condition_max": float(kappa.max()),
    })
    return section


def edge_pose(context: ReportContext) -> FloatArray:
    """The 'typical edge pose' of Fig 14: the nominal box corner at home height (+x, +y, +angles)."""
    nominal = context.workspaces["nominal"]
    pose = context.platform.home_pose
    pose[:2] = nominal.position
    pose[3:] = nominal.angle
    return pose


def _radius_change(state: LoadedState, ideal: LoadedState, angles: FloatArray) -> FloatArray:
    """Relative change of the first pose's ellipsoid radius against the ideal, along directions
    ``(sin θ, 0, cos θ)`` of the Fx-Fz plane, ppb."""
    directions = np.stack([np.sin(angles), np.zeros_like(angles), np.cos(angles)], axis=1)

    def radius(loaded: LoadedState) -> FloatArray:
        ellipsoid = loaded.ellipsoid
        shape = ellipsoid.directions[0] * ellipsoid.semi_axes[0]  # columns: semi-axes as vectors
        inverse = np.linalg.inv(shape @ shape.T)
        return np.asarray(1.0 / np.sqrt(np.einsum("ni,ij,nj->n", directions, inverse, directions)), dtype=np.float64)

    return (radius(state) / radius(ideal) - 1.0) * 1e9


def _ellipsoid_figure(context: ReportContext, label: str, pose: FloatArray,
                      states: dict[str, LoadedState], file_name: str, number: int) -> str:
    ideal = states["ideal"]
    figure = new_figure(12.5, 8.4)
    grid = figure.add_gridspec(2, 2)
    view = figure.add_subplot(grid[:, 0])
    angles = np.linspace(0.0, np.pi, 181)
    for case, style in (("uncompensated", "-"), ("compensated", "--")):
        view.plot(np.rad2deg(angles), _radius_change(states[case], ideal, angles), style, color=COLOURS[case],
                  linewidth=2.0, label=f"{case} against ideal")
    view.axhline(0.0, color=COLOURS["ideal"], linewidth=1.0, label="ideal")
    view.set_xticks(np.arange(0, 181, 30))
    view.set_xlabel("direction in the Fx-Fz plane, angle from the vertical Fz axis (deg)")
    view.set_ylabel("change of the ellipsoid radius against ideal (ppb)")
    largest = float(np.abs(_radius_change(states["uncompensated"], ideal, angles)).max()) * 1e-9
    view.set_title("Translational ellipsoid {J_vᵀ f : |f| ≤ 1}: radius change per direction\n"
                   f"(drawn in 3-D, the three states coincide: they differ by {largest:.1e} at most)", fontsize=10)
    view.grid(alpha=0.3)
    view.legend(loc="best", fontsize=8)

    changes = figure.add_subplot(grid[0, 1])
    width = 0.38
    ideal_axes = ideal.ellipsoid.semi_axes[0]
    names = [f"semi-axis {i + 1}\n({ideal_axes[i]:.3f})" for i in range(3)]
    names += [f"3-D volume\n({ideal.ellipsoid.volume[0]:.3f})",
              f"6-D |det J|\n({ideal.manipulability[0] * 1e3:.3f}e-3 m³)"]
    positions = np.arange(len(names))
    for offset, case in ((-width / 2, "uncompensated"), (width / 2, "compensated")):
        state = states[case]
        relative = np.r_[
            state.ellipsoid.semi_axes[0] / ideal_axes - 1.0,
            state.ellipsoid.volume[0] / ideal.ellipsoid.volume[0] - 1.0,
            state.manipulability[0] / ideal.manipulability[0] - 1.0,
        ] * 1e9
        bars = changes.bar(positions + offset, relative, width, color=COLOURS[case], label=case)
        changes.bar_label(bars, fmt="%+.1f", fontsize=7, padding=2)
    changes.axhline(0.0, color="k", linewidth=0.6)
    changes.set_xticks(positions, names, fontsize=8)
    changes.set_ylabel("change against ideal (parts per billion)")
    changes.set_title("Ellipsoid change against the ideal platform, ×10⁻⁹ (ideal values in brackets)",
                      fontsize=10)
    changes.margins(y=0.18)
    changes.legend(fontsize=8, loc="upper left")

    errors = figure.add_subplot(grid[1, 1])
    components = np.arange(6)
    compensated = np.abs(states["compensated"].pose_error[0]).max()
    for offset, case in ((-width / 2, "uncompensated"), (width / 2, "compensated")):
        values = states[case].pose_error[0] * 1e9
        bars = errors.bar(components + offset, values, width, color=COLOURS[case],
                          label=case if case == "uncompensated" else
                          f"compensated (all below {max(compensated, 1e-15) * 1e9:.0e})")
        if case == "uncompensated":
            errors.bar_label(bars, labels=[f"{v:+.1f}" if abs(v) >= 0.05 else "" for v in values],
                             fontsize=7, padding=2)
    errors.axhline(0.0, color="k", linewidth=0.6)
    errors.set_xticks(components, [f"{name}\n({'nm' if i < 3 else 'nrad'})"
                                   for i, name in enumerate(POSE_ERROR_LABELS)])
    errors.set_ylabel("reached minus target (nm, nrad)")
    errors.set_title("Pose error the load leaves (nm / nrad)", fontsize=10, pad=12)
    errors.margins(y=0.2)
    errors.legend(fontsize=8, loc="best")
    figure.suptitle(
        f"Fig {number} — manipulability ellipsoids at the {label} pose "
        f"(x {pose[0] * 1e3:.0f} mm, y {pose[1] * 1e3:.0f} mm, z {pose[2] * 1e3:.0f} mm, "
        f"angles {np.rad2deg(pose[3]):.0f}°/{np.rad2deg(pose[4]):.0f}°/{np.rad2deg(pose[5]):.0f}°), "
        f"load {context.platform.weight:.0f} N",
        fontsize=11,
    )
    return save_figure(figure, context.out_dir, file_name)


def figure_ellipsoids(context: ReportContext) -> Section:
    """Figs 13-14: ellipsoids and pose errors, ideal / loaded uncompensated / compensated."""
    section = Section(title="Figures 13-14: manipulability ellipsoids before and after compensation")
    section.paragraphs.append(
        "The loaded platform commanded with the geometric lengths ℓ sags until ℓ(x) + δ(x) = ℓ_target; "
        "commanded with ℓ + δ it reaches the target. Each state's ellipsoid is evaluated at the pose "
        f"it reaches. The compression is tens of nanometres on legs of "
        f"~{solve_inverse(context.platform, context.platform.home_position, np.eye(3)).lengths.mean():.3f} m, "
        f"so the ellipsoids change by parts per billion: a 3-D drawing of them shows three identical "
        f"surfaces, so the figures plot the change itself, the radius per direction and the semi-axes "
        f"in ppb, and the pose error in nm / nrad. With this static model the compensated platform "
        f"reaches the target exactly (to float64 rounding), because the command adds the compression "
        f"computed at the target itself."
    )
    rows: list[tuple[str, ...]] = []
    for label, pose, number, file_name in (
        ("centre", context.platform.home_pose, 13, "fig13_ellipsoid_centre.png"),
        ("edge", edge_pose(context), 14, "fig14_ellipsoid_edge.png"),
    ):
        states = compare_compensation(context.platform, pose[None, :])
        name = _ellipsoid_figure(context, label, pose, states, file_name, number)
        section.figures.append(FigureFile(
            name, f"Fig {number} — {label} pose: change of the ellipsoid radius per direction against the "
            f"ideal platform (left) and of its semi-axes and volumes (top right), in parts per billion, and "
            f"the pose error left by the load in nm / nrad (bottom right).",
        ))
        ideal = states["ideal"]
        for case in COMPENSATION_CASES:
            state = states[case]
            error = state.pose_error[0]
            volume_ratio = state.ellipsoid.volume[0] / ideal.ellipsoid.volume[0]
            six_ratio = state.manipulability[0] / ideal.manipulability[0]
            rows.append((label, case, f"{(volume_ratio - 1) * 1e9:+.2f}", f"{(six_ratio - 1) * 1e9:+.2f}",
                         f"{np.linalg.norm(error[:3]) * 1e9:.3f}", f"{np.linalg.norm(error[3:]) * 1e9:.3f}",
                         " / ".join(f"{value * 1e9:+.2f}" for value in error)))
            section.numbers[f"{label}_{case}_position_error"] = float(np.linalg.norm(error[:3]))
            section.numbers[f"{label}_{case}_volume_ratio"] = float(volume_ratio)
        uncompensated = float(np.linalg.norm(states["uncompensated"].pose_error[0, :3]))
        volume_change = (states["uncompensated"].ellipsoid.volume[0] / ideal.ellipsoid.volume[0] - 1) * 1e9
        section.comparisons.append(Comparison(
            f"ellipsoid at the {label} pose, loaded without / with compensation",
            f"volume decreases {PAPER_ELLIPSOID_CHANGE[label]} without compensation; compensation "
            f"restores it",
            f"3-D volume {volume_change:+.1f} ppb without, {rows[-1][2]} ppb with compensation; "
            f"pose error {uncompensated * 1e9:.1f} nm / {rows[-1][4]} nm",
            "differs",
            "the load moves the pose by tens of nanometres, so the ellipsoid changes by parts per "
            "billion (the sagging platform's legs lean slightly more: the vertical axis shrinks, "
            "the horizontal ones grow, the volume grows); no visible change can come from that "
            "sag. Compensation cancels it exactly",
        ))
    section.tables.append(Table(
        "Ellipsoid volume change and pose error per state",
        ("pose", "state", "3-D volume change (ppb)", "6-D volume change (ppb)", "|Δp| (nm)",
         "|Δangles| (nrad)", "Δx / Δy / Δz (nm), Δroll / Δpitch / Δyaw (nrad)"),
        tuple(rows),
    ))
    return section


def disturbance_profile(kind: str) -> LoadProfile:
    """The paper's load case ``kind`` (nominal, step, sine) as a vertical, downward load profile."""
    return LoadProfile(
        kind=kind, direction=(0.0, 0.0, -1.0), step_force=paper.STEP_FORCE, step_time=paper.STEP_TIME,
        sine_amplitude=paper.SINE_AMPLITUDE, sine_frequency=paper.SINE_FREQUENCY,
    )


def figures_disturbance(context: ReportContext) -> Section:
    """Figs 15-17: mean voltage, axial force and compensation over 0-3 s under three loads."""
    platform = context.platform
    times = np.arange(0.0, DISTURBANCE_DURATION + 1e-12, context.settings.time_step)
    pose = platform.home_pose
    count = len(times)
    positions = np.broadcast_to(pose[:3], (count, 3))
    rotations = np.broadcast_to(rpy_to_matrix(pose[3:]), (count, 3, 3))
    means: dict[str, dict[str, FloatArray]] = {}
    for profile in paper.DISTURBANCE:
        wrench = disturbance_profile(profile).wrench(times, rotations)
        solution = solve_inverse(platform, positions, rotations, disturbance=wrench)
        means[profile] = {
            "voltage": solution.voltages.mean(axis=1),
            "force": solution.forces.mean(axis=1),
            "compensation": solution.compression.mean(axis=1),
        }
    after_step = times >= paper.STEP_TIME
    ours = {
        "nominal": {key: float(values.mean()) for key, values in means["nominal"].items()},
        "step": {key: float(values[after_step].mean()) for key, values in means["step"].items()},
        "sine": {key: float(values.max()) for key, values in means["sine"].items()},
    }
    limits = {
        "voltage": (platform.max_voltage, "V_max"),
        "force": (platform.max_force, "F_max"),
        "compensation": (platform.max_force / platform.stiffness, "n d33 V_max"),
    }
    scales = {"voltage": (1.0, "V"), "force": (1.0, "N"), "compensation": (1e9, "nm")}
    titles = {"voltage": "drive voltage", "force": "axial force", "compensation": "compensation δ"}
    paper_times = {"nominal": 0.5, "step": 2.0, "sine": 0.25 / paper.SINE_FREQUENCY}
    cos_alpha = float(solve_inverse(platform, platform.home_position, np.eye(3)).unit_vectors[:, 2].mean())
    reference_nm = paper.DISTURBANCE["nominal"]["compensation"] * 1e9
    section = Section(title="Figures 15-17: actuator behaviour under disturbance")
    section.paragraphs.append(
        f"Home pose, {count} samples over 0–{DISTURBANCE_DURATION:g} s; gravity "
        f"({platform.weight:.0f} N) plus a vertical disturbance: none, a {paper.STEP_FORCE:g} N step "
        f"at t = {paper.STEP_TIME:g} s, or {paper.SINE_AMPLITUDE:g} N sin(2π·{paper.SINE_FREQUENCY:g} Hz·t). "
        f"Values are the mean over the six legs (equal at home); nominal: mean over time, step: mean "
        f"after the step, sine: peak. Crosses mark the paper's values."
    )
    for number, quantity in ((15, "voltage"), (16, "force"), (17, "compensation")):
        scale, unit = scales[quantity]
        figure = new_figure(8.0, 4.6)
        axes = figure.subplots()
        widths = {"sine": 1.6, "step": 2.6, "nominal": 1.3}  # the nominal line runs on top of the step's
        for profile in ("sine", "step", "nominal"):
            value = ours[profile][quantity] * scale
            reference = paper.DISTURBANCE[profile][quantity] * scale
            axes.plot(times, means[profile][quantity] * scale, color=COLOURS[profile],
                      linewidth=widths[profile],
                      label=f"{profile}: ours {value:.2f} {unit}, paper {reference:g} {unit}")
            axes.plot(paper_times[profile], paper.DISTURBANCE[profile][quantity] * scale, "x",
                      color=COLOURS[profile], markersize=10, markeredgewidth=2.2)
        axes.plot([], [], "x", color="grey", markersize=9, markeredgewidth=2, label="the paper's values")
        limit, limit_name = limits[quantity]
        axes.axhline(limit * scale, color=COLOURS["limit"], linestyle="--", linewidth=1.3,
                     label=f"limit {limit_name} = {limit * scale:.2f} {unit}")
        if quantity == "force":
            axes.axhline(platform.weight / 6, color="grey", linestyle=":", linewidth=1.2,
                         label=f"W/6 = {platform.weight / 6:.2f} N (no tilt)")
        axes.set_ylim(0.0, limit * scale * 1.12)
        axes.set_xlim(0.0, DISTURBANCE_DURATION)
        axes.set_xlabel("time (s)")
        axes.set_ylabel(f"mean {titles[quantity]} per leg ({unit})")
        axes.set_title(f"Fig {number} — {titles[quantity]} under nominal, step and sine loads")
        axes.grid(alpha=0.3)
        axes.legend(loc="lower right", fontsize=7.5, ncol=2, framealpha=0.9)
        name = save_figure(figure, context.out_dir, f"fig{number}_{quantity}.png")
        section.figures.append(FigureFile(
            name, f"Fig {number} — mean {titles[quantity]} per leg over time; dashed: the limit; "
            f"crosses: the paper's values (nominal: mean, step: after the step, sine: peak).",
        ))
    rows = []
    for profile in paper.DISTURBANCE:
        for quantity in ("voltage", "force", "compensation"):
            scale, unit = scales[quantity]
            value = ours[profile][quantity]
            reference = paper.DISTURBANCE[profile][quantity]
            rows.append((profile, quantity, f"{reference * scale:.2f} {unit}", f"{value * scale:.2f} {unit}",
                         relative_difference(value, reference)))
            section.numbers[f"{profile}_{quantity}"] = value
            note = (f"the static model: δ = f/k, V = δ/(n d33), f = W'/(6 cos α) at home; cos α = {cos_alpha:.4f} "
                    f"(geometry), k and d33 were fitted to these numbers")
            basis = "fitted"
            if profile == "nominal" and quantity == "force":
                basis = "predicted"
                note = (f"the paper contradicts itself: W/6 = {platform.weight / 6:.2f} N is the least a "
                        f"pure gravity load can give, and with cos α = {cos_alpha:.4f} the legs carry "
                        f"{value:.1f} N; its own {reference_nm:g} nm × k = "
                        f"{paper.DISTURBANCE['nominal']['compensation'] * platform.stiffness:.1f} N "
                        f"agrees with ours, not with {paper.DISTURBANCE['nominal']['force']:g} N")
            label = {"nominal": "nominal mean", "step": "after the 200 N step", "sine": "sine peak"}[profile]
            section.comparisons.append(Comparison(
                f"{label}: {titles[quantity]}", f"{reference * scale:.1f} {unit}",
                f"{value * scale:.2f} {unit}", relative_difference(value, reference), note, basis=basis,
            ))
    share = ours["nominal"]["voltage"] / platform.max_voltage
    section.comparisons.insert(1, Comparison(
        "nominal mean voltage / V_max", f"{paper.NOMINAL_VOLTAGE_SHARE * 100:.1f} %",
        f"{share * 100:.2f} %", relative_difference(share, paper.NOMINAL_VOLTAGE_SHARE), "", basis="fitted",
    ))
    section.numbers["nominal_voltage_share"] = share
    section.tables.append(Table(
        "Disturbance cases: paper against ours", ("case", "quantity", "paper", "ours", "difference"),
        tuple(rows),
    ))
    return section
