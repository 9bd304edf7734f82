"""The quick paper report: every listed file exists, its numbers match independent computations."""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

import numpy as np
import pytest
import yaml
from matplotlib.image import imread
from scipy.optimize import minimize_scalar
from scipy.spatial.transform import Rotation

from fsp_ros.core.errors import ConfigError
from fsp_ros.core.platform import Platform, default_config_path
from fsp_ros.learning.dataset import make_dataset
from fsp_ros.learning.training import train_bp, train_lm
from fsp_ros.tools.cli import main
from fsp_ros.tools.cli import report as report_cli
from fsp_ros.tools.report import figures_fk, figures_ik, generate_report, load_context, paper, singular

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def quick_report(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The whole quick report, written once for this module (the tests that read it are marked slow)."""
    out = tmp_path_factory.mktemp("report")
    lines: list[str] = []
    generate_report(out, quick=True, seed=0, progress=lines.append)
    assert any(line.startswith("[ 1/") for line in lines)  # progress is shown per step
    return out


def _report_text(directory: Path) -> str:
    return (directory / "report.md").read_text(encoding="utf-8")


def _closing_row(text: str, quantity: str) -> list[str]:
    """Cells of the closing-table row whose first cell is ``quantity``."""
    closing = text.split("## Closing comparison", 1)[1]
    for line in closing.splitlines():
        cells = [cell.strip() for cell in line.strip().strip("|").split(" | ")]
        if cells and cells[0] == quantity:
            return cells
    raise AssertionError(f"no closing-table row {quantity!r}")


def _numbers(cell: str) -> list[float]:
    return [float(value) for value in re.findall(r"[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?", cell)]


@pytest.mark.slow
def test_every_listed_file_exists_and_every_image_is_a_png(quick_report: Path) -> None:
    text = _report_text(quick_report)
    listed = re.findall(r"^- `([^`]+)`$", text.split("## Files", 1)[1], flags=re.MULTILINE)
    embedded = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    assert "report.md" in listed and len(embedded) >= 6
    assert set(embedded) <= set(listed)
    for name in listed:
        path = quick_report / name
        assert path.is_file(), name
        if name.endswith(".png"):
            assert path.read_bytes()[:8] == PNG_SIGNATURE
            image = imread(path)
            assert image.shape[0] > 300 and image.shape[1] > 500
            assert image[..., :3].std() > 0.05  # not a blank canvas
    assert sorted(p.name for p in quick_report.iterdir()) == sorted(listed)


def _statics_forces(platform: Platform, position: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Leg forces by least squares on the wrench balance, with the Jacobian built here from scratch."""
    arms = platform.platform_hinges  # no rotation
    legs = position + arms - platform.base_hinges
    units = legs / np.linalg.norm(legs, axis=1, keepdims=True)
    balance = np.vstack([units.T, np.cross(arms, units).T])  # columns: one leg's wrench per unit force
    load = np.array([0.0, 0.0, platform.mass * platform.gravity, 0.0, 0.0, 0.0])
    forces, *_ = np.linalg.lstsq(balance, load, rcond=None)
    return forces, units


@pytest.mark.slow
def test_table3_compensation_range_recomputed_independently(quick_report: Path, platform: Platform) -> None:
    position = np.array([13.6e-3, 3.0e-3, platform.home_height])
    forces, _ = _statics_forces(platform, position)
    compression = forces * platform.thickness / (platform.elastic_modulus * platform.area)
    low, high = _numbers(_closing_row(_report_text(quick_report), "compensation range at the Table 3 pose")[2])
    assert low == pytest.approx(compression.min() * 1e9, abs=0.006)
    assert high == pytest.approx(compression.max() * 1e9, abs=0.006)


@pytest.mark.slow
def test_nominal_voltage_recomputed_independently(quick_report: Path, platform: Platform) -> None:
    forces, units = _statics_forces(platform, platform.home_position)
    assert forces == pytest.approx(platform.weight / np.sum(units[:, 2]) * np.ones(6), rel=1e-6)
    voltage = forces.mean() / (platform.elastic_modulus * platform.area / platform.thickness) / (
        platform.layers * platform.d33)
    ours = _numbers(_closing_row(_report_text(quick_report), "nominal mean: drive voltage")[2])[0]
    assert ours == pytest.approx(voltage, abs=0.006)


@pytest.mark.slow
@pytest.mark.parametrize("case", ["nominal", "step", "sine"])
def test_disturbance_numbers_within_three_percent_of_the_paper(quick_report: Path, case: str) -> None:
    numbers = json.loads((quick_report / "numbers.json").read_text())["numbers"]
    quantities = ["voltage", "compensation"] + ([] if case == "nominal" else ["force"])
    for quantity in quantities:
        assert numbers[f"{case}_{quantity}"] == pytest.approx(paper.DISTURBANCE[case][quantity], rel=0.03)


@pytest.mark.slow
def test_nominal_force_contradiction_is_stated(quick_report: Path, platform: Platform) -> None:
    numbers = json.loads((quick_report / "numbers.json").read_text())["numbers"]
    # No distribution of a pure gravity load over six legs can average below W/6; the paper's 81.2 N does.
    assert paper.DISTURBANCE["nominal"]["force"] < platform.weight / 6 < numbers["nominal_force"]
    row = _closing_row(_report_text(quick_report), "nominal mean: axial force")
    assert "contradicts itself" in row[5] and "81.67" in row[5]
    assert row[4] == "predicted"


@pytest.mark.slow
def test_manipulability_map_is_zero_free_and_highest_at_the_centre(quick_report: Path) -> None:
    numbers = json.loads((quick_report / "numbers.json").read_text())["numbers"]
    assert 0.0 < numbers["manipulability_min"] < numbers["manipulability_nominal_min"] <= numbers["manipulability_centre"]
    row = _closing_row(_report_text(quick_report), "manipulability map at z = 270 mm")
    assert row[3] == "agrees"


@pytest.mark.parametrize("content", ["", "/**:\n  ros__parameters: {geometry: 3}\n", "{unclosed"])
def test_missing_or_broken_config_is_one_line_exit_2(tmp_path: Path, capsys, content: str) -> None:
    config = tmp_path / "params.yaml"
    if content:
        config.write_text(content)
    code = main(["report", "--out", str(tmp_path / "out"), "--quick", "--config", str(config)])
    captured = capsys.readouterr()
    assert code == 2
    assert captured.err.startswith("error: ") and captured.err.count("\n") == 1
    assert not (tmp_path / "out").exists()


def test_unusable_output_directory_is_one_line_exit_2(tmp_path: Path, capsys) -> None:
    blocker = tmp_path / "taken"
    blocker.write_text("a file, not a directory")
    code = main(["report", "--out", str(blocker / "out"), "--quick"])
    captured = capsys.readouterr()
    assert code == 2 and captured.err.startswith("error: cannot create output directory")
    assert captured.err.count("\n") == 1


@pytest.mark.slow
def test_shipped_config_is_the_default(quick_report: Path) -> None:
    metadata = json.loads((quick_report / "numbers.json").read_text())["metadata"]
    assert metadata["config"] == default_config_path().name and metadata["quick"] is True


@pytest.mark.slow
def test_same_seed_gives_byte_identical_figures_except_timed_ones(quick_report: Path, tmp_path: Path) -> None:
    second = tmp_path / "second"
    generate_report(second, quick=True, seed=0)
    first_numbers = json.loads((quick_report / "numbers.json").read_text())
    second_numbers = json.loads((second / "numbers.json").read_text())
    timed = set(first_numbers["metadata"]["timed_figures"])
    assert timed == {"figb2_lm_bp_equal_time.png"}  # the only figure with a wall-time axis
    pictures = sorted(path.name for path in quick_report.glob("*.png"))
    assert pictures == sorted(path.name for path in second.glob("*.png"))
    differing = [name for name in pictures if (quick_report / name).read_bytes() != (second / name).read_bytes()]
    assert set(differing) <= timed
    timed_numbers = set(first_numbers["metadata"]["timed_numbers"])
    for key, value in first_numbers["numbers"].items():
        if key not in timed_numbers:
            assert second_numbers["numbers"][key] == value, key
    per_seed = [value for key, value in first_numbers["numbers"].items() if key.startswith("lm_validation_mse_seed")]
    assert len(per_seed) == 2 and per_seed[0] != per_seed[1]  # quick: two seeds, and they differ


def _least_squares_cos_alpha(platform: Platform) -> float:
    """cos α fitted by scipy to the paper's eight consistent disturbance numbers (relative residuals)."""
    extra = {"nominal": 0.0, "step": paper.STEP_FORCE, "sine": paper.SINE_AMPLITUDE}
    stiffness = platform.elastic_modulus * platform.area / platform.thickness

    def residuals(cos_alpha: float) -> float:
        total = 0.0
        for case, values in paper.DISTURBANCE.items():
            force = (platform.mass * platform.gravity + extra[case]) / (6.0 * cos_alpha)
            model = {"force": force, "compensation": force / stiffness,
                     "voltage": force / stiffness / (platform.layers * platform.d33)}
            for quantity, reference in values.items():
                if (case, quantity) != ("nominal", "force"):
                    total += (model[quantity] / reference - 1.0) ** 2
        return total

    return float(minimize_scalar(residuals, bounds=(0.9, 1.0), method="bounded", options={"xatol": 1e-10}).x)


@pytest.mark.slow
def test_cos_alpha_fit_matches_an_independent_least_squares(quick_report: Path, platform: Platform) -> None:
    numbers = json.loads((quick_report / "numbers.json").read_text())["numbers"]
    assert numbers["cos_alpha_fit"] == pytest.approx(_least_squares_cos_alpha(platform), abs=1e-6)
    assert 0.936 < numbers["cos_alpha_fit"] < 0.938  # the paper's numbers do not give 0.94
    assert numbers["cos_alpha_fit_rms_residual"] < numbers["cos_alpha_ours_rms_residual"]
    text = _report_text(quick_report)
    step = (platform.mass * platform.gravity + paper.STEP_FORCE) / (6 * paper.DISTURBANCE["step"]["force"])
    assert f"{step:.4f}" in text.split("## What the constants were fitted to", 1)[1].split("## ", 1)[0]


@pytest.mark.slow
def test_every_comparison_says_whether_it_was_fitted(quick_report: Path) -> None:
    closing = _report_text(quick_report).split("## Closing comparison", 1)[1].split("## Files", 1)[0]
    rows = [line for line in closing.splitlines() if line.startswith("| ") and "---" not in line][1:]
    assert len(rows) > 20
    bases = {[cell.strip() for cell in row.strip().strip("|").split(" | ")][4] for row in rows}
    assert {"fitted", "predicted"} <= bases
    assert all(basis.split(" ")[0] in {"fitted", "predicted", "input"} for basis in bases)
    assert _closing_row(_report_text(quick_report), "compensation range at the Table 3 pose")[4] == "fitted"


def _home_cos_alpha(platform: Platform) -> float:
    legs = platform.home_position + platform.platform_hinges - platform.base_hinges
    return float(np.mean(legs[:, 2] / np.linalg.norm(legs, axis=1)))


@pytest.mark.slow
def test_saturation_margin_at_home_is_the_closed_form(quick_report: Path, platform: Platform) -> None:
    numbers = json.loads((quick_report / "numbers.json").read_text())["numbers"]
    max_force = (platform.elastic_modulus * platform.area / platform.thickness) * platform.layers * platform.d33 * (
        platform.max_voltage)
    weight = platform.mass * platform.gravity
    # A vertical load at the platform origin scales every leg force alike: leg i reaches F_max at
    # ΔF = (F_max − f_i) W / f_i; at home that is close to 6 cos α F_max − W (all legs alike).
    forces, _ = _statics_forces(platform, platform.home_position)
    expected = float(np.min((max_force - forces) * weight / forces))
    assert numbers["saturation_margin_home"] == pytest.approx(expected, rel=1e-9)
    assert expected == pytest.approx(6.0 * _home_cos_alpha(platform) * max_force - weight, rel=1e-6)
    assert numbers["saturation_margin_map_min"] < numbers["saturation_margin_nominal_min"] < expected


def _condition(platform: Platform, pose: np.ndarray) -> float:
    """κ of the statics Jacobian built here: rows [u_i, (R b_i) × u_i], R = Rz Ry Rx (scipy)."""
    rotation = Rotation.from_euler("xyz", pose[3:]).as_matrix()
    arms = platform.platform_hinges @ rotation.T
    legs = pose[:3] + arms - platform.base_hinges
    units = legs / np.linalg.norm(legs, axis=1, keepdims=True)
    singular = np.linalg.svd(np.hstack([units, np.cross(arms, units)]), compute_uv=False)
    return float(singular[0] / singular[-1])


def test_near_singular_set_lies_within_ten_times_the_condition_limit(tmp_path: Path, platform: Platform) -> None:
    context = load_context(tmp_path, quick=True, config=None, seed=0)
    assert context.max_condition == 1000.0  # ik_node's max_condition_number in the shipped file
    data = singular.near_singular_set(context)
    assert len(data) == 200
    kappa = np.array([_condition(platform, pose) for pose in data.poses])
    assert np.all((kappa >= context.max_condition / 10) & (kappa <= context.max_condition))
    legs = np.linalg.norm(data.poses[:, None, :3] + np.einsum(
        "nij,kj->nki", np.stack([_rotation(pose) for pose in data.poses]), platform.platform_hinges)
        - platform.base_hinges, axis=2)
    assert np.allclose(legs, data.lengths, atol=1e-12)
    assert np.all((legs >= platform.min_length) & (legs <= platform.max_length))


def _rotation(pose: np.ndarray) -> np.ndarray:
    return Rotation.from_euler("xyz", pose[3:]).as_matrix()


def test_notes_follow_the_configuration(tmp_path: Path) -> None:
    """Numbers quoted in notes come from the configuration: change k and the height, the notes follow."""
    document = yaml.safe_load(default_config_path().read_text(encoding="utf-8"))
    shared = document["/**"]["ros__parameters"]
    shared["pzt"]["elastic_modulus"] = 4.0e10
    shared["geometry"]["home_height"] = 0.250
    config = tmp_path / "changed.yaml"
    config.write_text(yaml.safe_dump(document), encoding="utf-8")
    context = load_context(tmp_path / "out", quick=True, config=config, seed=0)
    platform = context.platform
    cos_alpha = _home_cos_alpha(platform)
    stiffness = 4.0e10 * platform.area / platform.thickness
    table = figures_ik.tables_platform(context)
    disturbance = figures_ik.figures_disturbance(context)
    limits = next(c for c in table.comparisons if c.quantity.startswith("limits"))
    assert f"k = {stiffness:.4g} N/m" in limits.note
    assert f"cos α = {cos_alpha:.4f}" in table.paragraphs[0] and "0.9400" not in table.paragraphs[0]
    force_note = next(c for c in disturbance.comparisons if c.quantity == "nominal mean: axial force").note
    assert f"cos α = {cos_alpha:.4f}" in force_note
    assert f"{paper.DISTURBANCE['nominal']['compensation'] * stiffness:.1f} N" in force_note


def test_training_goal_stops_at_the_first_epoch_at_or_below_it(platform: Platform, workspaces) -> None:
    data = make_dataset(platform, workspaces["nominal"], 300, 5)
    goal = 1e-4
    _, history = train_lm(platform, workspaces["nominal"], hidden=10, seed=5, dataset=data, goal=goal)
    assert history.stop_reason.startswith("performance goal")
    assert history.train_mse[-1] <= goal < min(history.train_mse[:-1])
    _, free = train_lm(platform, workspaces["nominal"], hidden=10, seed=5, dataset=data, epochs=history.epochs + 3)
    assert free.train_mse[: history.epochs + 1] == history.train_mse  # the goal only ends the same run earlier
    _, bp_history = train_bp(platform, workspaces["nominal"], hidden=10, seed=5, dataset=data, epochs=20, goal=10.0)
    assert bp_history.epochs == 0 and bp_history.stop_reason.startswith("performance goal")
    with pytest.raises(ConfigError, match="^the MSE goal must be finite and >= 0, got -1.0$"):
        train_lm(platform, workspaces["nominal"], hidden=10, dataset=data, goal=-1.0)


def test_goal_options_of_the_commands() -> None:
    assert report_cli.TRAINING_GOAL == paper.TRAINING_GOAL
    assert report_cli.goal_value("none") is None and report_cli.goal_value("1e-4") == 1e-4
    for bad, reason in (("-1", "the goal must be a finite MSE >= 0"), ("nan", "the goal must be a finite MSE >= 0"),
                        ("abc", "expected a number or 'none'")):
        with pytest.raises(argparse.ArgumentTypeError, match=f"^{reason}, got '{bad}'$"):
            report_cli.goal_value(bad)


@pytest.mark.slow
def test_report_has_every_item_of_the_second_round(quick_report: Path) -> None:
    text = _report_text(quick_report)
    for heading in ("## Figure 9: hinge layout", "## What the constants were fitted to", "## Table 5: the predicted",
                    "## Saturation over the workspace", "## Near-singular test set", "## LM against BP at equal",
                    "under leg-length sensor noise"):
        assert heading in text, heading
    assert "all test sets here are ours" in text and "10 neurons" in text and "0.0001" in text
    numbers = json.loads((quick_report / "numbers.json").read_text())["numbers"]
    assert numbers["newton_home_mean_position_error"] < 1e-12 < numbers["lm_heatmap_mean_error"]
    assert _closing_row(text, "LM network more accurate than Newton-Raphson (implied)")[3] == "differs"
    assert _closing_row(text, "generalisation to near-boundary / out-of-range poses (test sets ours)")[3] == "differs"
    assert numbers["lm_error_over_compensation"] > 100  # micrometres against tens of nanometres
    assert numbers["noise_hybrid_gain_min"] > 1.0  # noisy lengths: the hybrid's error follows the noise


@pytest.mark.slow
def test_fk_sections_report_what_the_solvers_reach(quick_report: Path) -> None:
    numbers = json.loads((quick_report / "numbers.json").read_text())["numbers"]
    assert numbers["hybrid_heatmap_max_error"] < 1e-9  # the hybrid solver resolves nanometres
    assert numbers["lm_heatmap_mean_error"] < 0.1e-3
    assert numbers["lm_best_validation_mse"] < numbers["bp_best_validation_mse"]
    text = _report_text(quick_report)
    trap = re.search(r"^\| perturbed start: non-singular matrix trap \| \d+ \| ([^|]+) \| ([^|]+) \|", text,
                     flags=re.MULTILINE)
    assert trap is not None
    assert float(trap.group(1)) > 1e-6 and float(trap.group(2)) > figures_fk.TRAP_CONDITION  # stuck, ill-conditioned
    table6 = text.split("**Table 6: forward kinematics per method**", 1)[1]
    for method in ("newton", "bp", "lm", "hybrid"):
        assert f"\n| {method} |" in table6
