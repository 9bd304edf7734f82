"""Our near-singular test set (poses within 10x of ik_node's condition-number limit) and a report step on it.

The paper's "near-boundary" claim is about poses near singularities; the three box-shaped test
sets (ours) stay far from any (condition number ~30). This set does approach one: nominal-box
offsets about home plus a large yaw, kept where the statics Jacobian's condition number lies within
10x of ``max_condition_number`` and every leg within its stroke.
"""

from __future__ import annotations

import numpy as np

from fsp_ros.core.forward import solve_forward
from fsp_ros.core.kinematics import condition_number, statics_jacobian
from fsp_ros.core.platform import Platform
from fsp_ros.core.rotations import FloatArray, rpy_to_matrix
from fsp_ros.learning.dataset import TEST_SET_SIZE, PoseSet, pose_lengths
from fsp_ros.learning.network import pose_errors
from fsp_ros.tools.report.content import Comparison, Section, Table
from fsp_ros.tools.report.context import ReportContext
from fsp_ros.tools.report.networks import lm

#: Key of the near-singular set among the test sets.
NEAR_SINGULAR = "near_singular"
#: Display labels of all test sets.
SET_LABELS = {"nominal": "nominal", "near_boundary": "near-boundary", "out_of_range": "out-of-range",
              NEAR_SINGULAR: "near-singular"}
#: Yaw range (rad, either sign) added to the nominal-box offsets: where this hexapod nears a singularity.
SINGULAR_YAW = (np.deg2rad(70.0), np.deg2rad(90.0))
#: How far below the limit the set's condition numbers may lie (the issue's "within 10x").
CONDITION_FACTOR = 10.0
#: Candidate poses drawn per batch, and the batches tried before giving up.
BATCH, BATCHES = 4000, 25


def statics_condition(platform: Platform, poses: FloatArray) -> FloatArray:
    """Condition number of the statics Jacobian (m-based, as ik_node checks it) per pose ``(N,)``."""
    jacobian, _, _ = statics_jacobian(platform, poses[:, :3], rpy_to_matrix(poses[:, 3:]))
    return condition_number(jacobian)


def near_singular_set(context: ReportContext, count: int = TEST_SET_SIZE) -> PoseSet:
    """Up to ``count`` poses with max_condition / 10 ≤ κ ≤ max_condition, legs within stroke (cached)."""
    if NEAR_SINGULAR in context.cache:
        cached: PoseSet = context.cache[NEAR_SINGULAR]
        return cached
    platform, nominal = context.platform, context.workspaces["nominal"]
    rng = np.random.default_rng([context.seed, 9])
    low, high = context.max_condition / CONDITION_FACTOR, context.max_condition
    found: list[FloatArray] = []
    total = 0
    for _ in range(BATCHES):
        poses = platform.home_pose + rng.uniform(-1.0, 1.0, size=(BATCH, 6)) * nominal.half_widths
        poses[:, 5] += rng.choice([-1.0, 1.0], size=BATCH) * rng.uniform(*SINGULAR_YAW, size=BATCH)
        kappa = statics_condition(platform, poses)
        lengths = pose_lengths(platform, poses)
        keep = ((kappa >= low) & (kappa <= high) & (lengths.min(axis=1) >= platform.min_length)
                & (lengths.max(axis=1) <= platform.max_length))
        found.append(poses[keep])
        total += int(keep.sum())
        if total >= count:
            break
    chosen = np.concatenate(found)[:count] if found else np.zeros((0, 6))
    result = PoseSet(chosen, pose_lengths(platform, chosen) if len(chosen) else np.zeros((0, 6)))
    context.cache[NEAR_SINGULAR] = result
    return result


def figures_near_singular(context: ReportContext) -> Section:
    """Near-singular set: what the LM network, Newton from home and the hybrid solver reach there."""
    data = near_singular_set(context)
    section = Section(title="Near-singular test set (ours): LM network, Newton-Raphson and hybrid")
    if not len(data):
        section.paragraphs.append(
            f"No pose with a condition number within {CONDITION_FACTOR:g}× of max_condition_number = "
            f"{context.max_condition:g} was found with the legs in their stroke; this configuration "
            f"keeps its singularities out of reach, so the near-singular set is empty."
        )
        return section
    kappa = statics_condition(context.platform, data.poses)
    yaw = np.rad2deg(np.abs(data.poses[:, 5]))
    network, _ = lm(context)
    rows = []
    results: dict[str, tuple[float, float, float]] = {}
    elsewhere: dict[str, int] = {}
    for method, label in (("lm", "LM network alone"), ("newton", "Newton-Raphson from home"),
                          ("hybrid", "hybrid (LM estimate + Newton)")):
        if method == "lm":
            estimate, converged = network.predict(data.lengths), np.zeros(len(data), dtype=bool)
        else:
            solution = solve_forward(context.platform, data.lengths, method=method, network=network)
            estimate, converged = solution.poses, solution.converged
        errors = pose_errors(estimate, data.poses)["position"]
        results[method] = (float(np.median(errors)), float(errors.max()), float(converged.mean()))
        if method != "lm":
            elsewhere[method] = int(np.sum(converged & (errors > 1e-9)))
        rows.append((label, f"{np.median(errors):.3e}", f"{errors.max():.3e}",
                     "—" if method == "lm" else f"{converged.mean() * 100:.1f} %"))
        section.numbers[f"near_singular_{method}_median_position_error"] = results[method][0]
    section.paragraphs.append(
        f"{len(data)} poses: nominal-box offsets about home plus a yaw of "
        f"{np.rad2deg(SINGULAR_YAW[0]):.0f}–{np.rad2deg(SINGULAR_YAW[1]):.0f}° (either sign), kept where "
        f"the statics Jacobian's condition number κ lies in [{context.max_condition / CONDITION_FACTOR:g}, "
        f"{context.max_condition:g}] (ik_node's max_condition_number from the configuration and a tenth of "
        f"it) with every leg in its stroke. κ spans {kappa.min():.4g}–{kappa.max():.4g}, the yaw "
        f"{yaw.min():.1f}–{yaw.max():.1f}°. The LM network uses the seed-{context.seed} network of the "
        f"other sections (trained on the nominal box only). Converged solves that miss the pose by more than "
        f"1 nm found another pose with the same six leg lengths (the forward kinematics has several "
        f"solutions): Newton from home {elsewhere['newton']}, hybrid {elsewhere['hybrid']} of {len(data)}."
    )
    section.tables.append(Table(
        "Forward kinematics on the near-singular set", ("method", "median ‖Δp‖ (m)", "max ‖Δp‖ (m)", "converged"),
        tuple(rows),
    ))
    section.comparisons.append(Comparison(
        "forward kinematics near singular poses (our near-singular set)",
        "the LM network stays accurate near singular poses; Newton-Raphson falls into traps",
        f"median ‖Δp‖: LM {results['lm'][0]:.3g} m, Newton from home {results['newton'][0]:.3g} m "
        f"({results['newton'][2] * 100:.0f} % converged, {elsewhere['newton']} of {len(data)} to another pose with "
        f"the same lengths), hybrid {results['hybrid'][0]:.3g} m ({results['hybrid'][2] * 100:.0f} % converged, "
        f"{elsewhere['hybrid']} elsewhere)",
        "differs" if results["lm"][0] > results["hybrid"][0] else "agrees",
        "the network has never seen such poses; Newton, started at the network's guess or at home, "
        "still solves the six length equations there",
    ))
    section.numbers["near_singular_poses"] = float(len(data))
    section.numbers["near_singular_condition_max"] = float(kappa.max())
    return section
