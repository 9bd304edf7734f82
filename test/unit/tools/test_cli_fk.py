"""``python -m fsp_ros fk`` and ``train``: exit codes, one-line reasons, JSON, model files."""

from __future__ import annotations

import contextlib
import io
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fsp_ros.core.platform import load_platform
from fsp_ros.tools.cli import main

REPO = Path(__file__).resolve().parents[3]
POSE = np.array([0.012, -0.008, 0.281, 0.03, -0.05, 0.07])


def lengths_of(pose):
    platform = load_platform()
    rotation = Rotation.from_euler("xyz", pose[3:]).as_matrix()
    return np.linalg.norm(pose[:3] + platform.platform_hinges @ rotation.T - platform.base_hinges, axis=1)


def legs_args(lengths):
    return ["--legs", *(repr(float(value)) for value in lengths)]


@pytest.fixture(scope="module")
def small_model(tmp_path_factory):
    """A quickly trained LM model file and what ``train`` printed."""
    path = tmp_path_factory.mktemp("model") / "small.npz"
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        code = main(["train", "--out", str(path), "--samples", "300", "--hidden", "10", "--epochs", "40", "--every", "10"])
    assert code == 0 and path.is_file()
    return path, printed.getvalue()


def run_json(capsys, argv):
    code = main([*argv, "--json"])
    captured = capsys.readouterr()
    return code, json.loads(captured.out)


@pytest.mark.parametrize("method", ["hybrid", "newton"])
def test_fk_recovers_a_pose_without_a_model(capsys, method):
    code, report = run_json(capsys, ["fk", *legs_args(lengths_of(POSE)), "--method", method])
    assert code == 0 and report["converged"] and report["status"] == "CONVERGED"
    assert np.allclose(report["pose"], POSE, rtol=0, atol=1e-9)
    quaternion = Rotation.from_euler("xyz", POSE[3:]).as_quat()
    assert np.allclose(report["quaternion_xyzw"], quaternion * np.sign(quaternion[3]), atol=1e-9)
    assert report["residual"] <= 1e-12 and report["iterations"] >= 1


def test_fk_text_output(capsys):
    assert main(["fk", *legs_args(lengths_of(POSE))]) == 0
    out = capsys.readouterr().out
    assert "CONVERGED" in out and f"{POSE[2]:+.12f}" in out


@pytest.mark.parametrize("bad", ["nan", "inf", "-0.29", "0"])
def test_fk_rejects_bad_lengths_in_one_line(capsys, bad):
    lengths = [repr(float(v)) for v in lengths_of(POSE)]
    lengths[2] = bad
    assert main(["fk", "--legs", *lengths]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "leg 3" in err and "Traceback" not in err
    code, report = run_json(capsys, ["fk", "--legs", *lengths])
    assert code == 2 and report["converged"] is False and "leg 3" in report["reason"]


def test_fk_with_unreachable_or_out_of_stroke_legs_fails_with_reason(capsys):
    code, report = run_json(capsys, ["fk", "--legs", "0.2", "0.38", "0.2", "0.38", "0.2", "0.38"])
    assert code == 2 and report["converged"] is False
    assert report["status"] in ("MAX_ITERATIONS", "MATRIX_TRAP") and report["residual"] > 1e-3
    assert all(np.isfinite(report["pose"]))
    code, report = run_json(capsys, ["fk", "--legs", *["0.39"] * 6])
    assert code == 2 and report["status"] == "OUTSIDE_STROKE" and "stroke" in report["reason"]
    assert main(["fk", "--legs", *["0.39"] * 6]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "outside the stroke" in err


def test_fk_argument_errors_exit_2_without_traceback():
    result = subprocess.run(
        [sys.executable, "-m", "fsp_ros", "fk", "--legs", "0.29", "0.29", "0.29"],
        cwd=REPO, capture_output=True, text=True, timeout=60,
    )
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert result.stderr.strip().count("\n") == 0 and "--legs" in result.stderr


def test_fk_network_methods_need_a_model(capsys, tmp_path):
    code, report = run_json(capsys, ["fk", *legs_args(lengths_of(POSE)), "--method", "lm"])
    assert code == 2 and "--model" in report["reason"]
    code, report = run_json(capsys, ["fk", *legs_args(lengths_of(POSE)), "--model", str(tmp_path / "none.npz")])
    assert code == 2 and "does not exist" in report["reason"]
    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(b"\x00" * 64)
    code, report = run_json(capsys, ["fk", *legs_args(lengths_of(POSE)), "--model", str(corrupt)])
    assert code == 2 and "corrupt" in report["reason"]


def test_train_then_fk_with_the_model(capsys, small_model):
    small_model, out = small_model
    epochs = [int(line.split()[0]) for line in out.splitlines() if line[:5].strip().isdigit()]
    assert epochs[:4] == [0, 10, 20, 30]
    assert "stopped after" in out and "normalised" in out and str(small_model) in out
    code, report = run_json(capsys, ["fk", *legs_args(lengths_of(POSE)), "--model", str(small_model)])
    assert code == 0 and np.allclose(report["pose"], POSE, rtol=0, atol=1e-9)
    code, report = run_json(
        capsys, ["fk", *legs_args(lengths_of(POSE)), "--model", str(small_model), "--method", "lm", "--tolerance", "1"]
    )
    assert code == 0 and report["iterations"] == 0 and "network estimate" in report["reason"]
    code, report = run_json(capsys, ["fk", *legs_args(lengths_of(POSE)), "--model", str(small_model), "--method", "bp"])
    assert code == 2 and "trained with lm" in report["reason"]


def test_train_rejects_bad_arguments(capsys, tmp_path):
    assert main(["train", "--out", str(tmp_path / "missing_dir" / "m.npz")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["train", "--out", str(tmp_path / "m.npz"), "--hidden", "0"]) == 2
    assert "hidden" in capsys.readouterr().err
