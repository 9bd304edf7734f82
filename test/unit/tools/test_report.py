"""The quick paper report: every listed file exists, its numbers match independent computations."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from fsp_ros.core.platform import Platform, default_config_path
from fsp_ros.tools.cli import main
from fsp_ros.tools.report import figures_fk, generate_report, load_context, paper

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def quick_report(tmp_path_factory: pytest.TempPathFactory) -> Path:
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


def test_table3_compensation_range_recomputed_independently(quick_report: Path, platform: Platform) -> None:
    position = np.array([13.6e-3, 3.0e-3, platform.home_height])
    forces, _ = _statics_forces(platform, position)
    compression = forces * platform.thickness / (platform.elastic_modulus * platform.area)
    low, high = _numbers(_closing_row(_report_text(quick_report), "compensation range at the Table 3 pose")[2])
    assert low == pytest.approx(compression.min() * 1e9, abs=0.006)
    assert high == pytest.approx(compression.max() * 1e9, abs=0.006)


def test_nominal_voltage_recomputed_independently(quick_report: Path, platform: Platform) -> None:
    forces, units = _statics_forces(platform, platform.home_position)
    assert forces == pytest.approx(platform.weight / np.sum(units[:, 2]) * np.ones(6), rel=1e-6)
    voltage = forces.mean() / (platform.elastic_modulus * platform.area / platform.thickness) / (
        platform.layers * platform.d33)
    ours = _numbers(_closing_row(_report_text(quick_report), "nominal mean: drive voltage")[2])[0]
    assert ours == pytest.approx(voltage, abs=0.006)


@pytest.mark.parametrize("case", ["nominal", "step", "sine"])
def test_disturbance_numbers_within_three_percent_of_the_paper(quick_report: Path, case: str) -> None:
    numbers = json.loads((quick_report / "numbers.json").read_text())["numbers"]
    quantities = ["voltage", "compensation"] + ([] if case == "nominal" else ["force"])
    for quantity in quantities:
        assert numbers[f"{case}_{quantity}"] == pytest.approx(paper.DISTURBANCE[case][quantity], rel=0.03)


def test_nominal_force_contradiction_is_stated(quick_report: Path, platform: Platform) -> None:
    numbers = json.loads((quick_report / "numbers.json").read_text())["numbers"]
    # No distribution of a pure gravity load over six legs can average below W/6; the paper's 81.2 N does.
    assert paper.DISTURBANCE["nominal"]["force"] < platform.weight / 6 < numbers["nominal_force"]
    row = _closing_row(_report_text(quick_report), "nominal mean: axial force")
    assert "contradicts itself" in row[4] and "81.67" in row[4]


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


def test_shipped_config_is_the_default(quick_report: Path) -> None:
    metadata = json.loads((quick_report / "numbers.json").read_text())["metadata"]
    assert metadata["config"] == default_config_path().name and metadata["quick"] is True


def test_same_seed_gives_the_same_numbers_and_pictures(tmp_path: Path) -> None:
    runs = []
    for name in ("first", "second"):
        context = load_context(tmp_path / name, quick=True, config=None, seed=3)
        section = figures_fk.figures_lm(context)
        runs.append((section.numbers, (tmp_path / name / "fig22_lm_heatmap.png").read_bytes()))
    assert runs[0][0] == runs[1][0]
    assert runs[0][1] == runs[1][1]
    other = figures_fk.figures_lm(load_context(tmp_path / "other", quick=True, config=None, seed=4))
    assert other.numbers["lm_best_validation_mse"] != runs[0][0]["lm_best_validation_mse"]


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
