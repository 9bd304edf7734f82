"""`python -m fsp_ros ik`: output, JSON and exit codes, run as a user would."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fsp_ros.core.kinematics import solve_inverse
from fsp_ros.core.platform import Platform
from fsp_ros.core.rotations import rpy_to_matrix

REPO = Path(__file__).resolve().parents[3]


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "fsp_ros", *args], cwd=REPO, capture_output=True, text=True, timeout=60
    )


def test_json_output_matches_an_independent_solve(platform: Platform) -> None:
    pose = [0.005, -0.004, 0.272, 0.01, -0.02, 0.03]
    result = run_cli("ik", "--pose", *map(str, pose), "--load-force", "0", "0", "-200", "--json")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    # Independent: an extra 200 N payload is the same as 20.41 kg more mass at the platform origin.
    heavier = platform.replace(mass=platform.mass + 200.0 / platform.gravity)
    expected = solve_inverse(heavier, pose[:3], rpy_to_matrix(pose[3:]))
    forces = np.array([leg["force"] for leg in report["legs"]])
    np.testing.assert_allclose(forces, expected.forces, rtol=1e-10)
    commanded = np.array([leg["commanded_length"] for leg in report["legs"]])
    np.testing.assert_allclose(commanded, expected.commanded_lengths, rtol=1e-14)
    assert report["within_limits"] is True
    assert report["manipulability"] == pytest.approx(abs(np.linalg.det(expected.jacobian)), rel=1e-9)


def test_table_output_lists_six_legs() -> None:
    result = run_cli("ik", "--pose", "0.0136", "0.003", "0.27", "0", "0", "0")
    assert result.returncode == 0, result.stderr
    rows = [line for line in result.stdout.splitlines() if line.strip()[:1].isdigit()]
    assert len(rows) == 6
    assert "condition number" in result.stdout and "all within" in result.stdout


def test_saturated_pose_is_reported_with_exit_1() -> None:
    result = run_cli("ik", "--pose", "0", "0", "0.27", "0", "0", "0", "--load-force", "0", "0", "-2000")
    assert result.returncode == 1
    assert "REFUSED: saturated: leg 1" in result.stdout and "169.65" in result.stdout


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--pose", "0", "0", "0.5", "0", "0", "0"], "outside the stroke"),
        (["--pose", "0", "0", "nan", "0", "0", "0"], "must be finite"),
        (["--pose", "0", "0", "0.27", "0", "0", "0", "--load-force", "0", "inf", "0"], "load force"),
        (["--pose", "0", "0"], "expected 6 arguments"),
        (["--pose", "0", "0", "0.27", "0", "0", "x"], "invalid float value"),
        (["--pose", "0", "0", "0.27", "0", "0", "0", "--config", "/nonexistent.yaml"], "cannot read"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(args: list[str], message: str) -> None:
    result = run_cli("ik", *args)
    assert result.returncode == 2
    assert message in result.stderr
    assert "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
