"""FK networks: structured LM algebra against a dense autograd Jacobian, training rules, accuracy
targets of the issue, the hybrid solver with a network, and safe model files."""

from __future__ import annotations

import math
import pickle
import zipfile

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from fsp_ros.core.errors import ModelFileError
from fsp_ros.core.forward import DEFAULT_TOLERANCE, FkStatus, solve_forward
from fsp_ros.learning import training as net_module
from fsp_ros.learning.dataset import make_dataset, make_test_sets, pose_lengths, sample_poses
from fsp_ros.learning.network import FkNetwork, relative_errors
from fsp_ros.learning.training import (
    grid_search_hidden,
    nguyen_widrow,
    normal_equations,
    sample_size_ablation,
    train_bp,
    train_lm,
)

#: Components with |true| below this fraction of the workspace half-width are "near zero".
RELATIVE_FLOOR = 0.25
#: Hidden units of the small network of the tests that need a network, not the default one's accuracy.
SMALL_HIDDEN = 8


@pytest.fixture(scope="module")
def trained(platform, workspaces):
    """The default LM network (H = 30, 2000 samples, seed 0, up to 1000 epochs) and its history;
    the tests that use it are marked slow."""
    return train_lm(platform, workspaces["nominal"])


@pytest.fixture(scope="module")
def network(platform, workspaces):
    """A small network trained for a few epochs: for model files and solver dispatch, not for accuracy."""
    small, _ = train_lm(platform, workspaces["nominal"], samples=200, hidden=SMALL_HIDDEN, seed=4, epochs=5)
    return small


@pytest.fixture(scope="module")
def test_sets(platform, workspaces):
    return make_test_sets(platform, workspaces)


def orientation_errors(a, b):
    return (Rotation.from_euler("xyz", a).inv() * Rotation.from_euler("xyz", b)).magnitude()


def small_problem(platform, workspaces, hidden=4, samples=60, seed=3):
    data = make_dataset(platform, workspaces["nominal"], samples, seed)
    problem = net_module._Problem.of(data, hidden)
    theta = net_module._pack(*(torch.from_numpy(a) for a in nguyen_widrow(hidden, np.random.default_rng(seed))))
    return problem, theta


def test_structured_lm_step_equals_dense_jacobian_solve(platform, workspaces):
    hidden = 4
    problem, theta = small_problem(platform, workspaces, hidden)
    inputs, targets = problem.sets["train"]

    def errors(parameters):
        return (net_module._forward(parameters, hidden, inputs)[1] - targets).reshape(-1)

    jacobian = torch.autograd.functional.jacobian(errors, theta)
    assert jacobian.shape == (6 * inputs.shape[0], 13 * hidden + 6)
    residual = errors(theta)
    equations = normal_equations(theta, hidden, inputs, targets)
    for mu in (1e-6, 1e-3, 1.0, 1e3):
        dense = torch.linalg.solve(
            jacobian.T @ jacobian + mu * torch.eye(theta.numel(), dtype=torch.float64), jacobian.T @ residual
        )
        step = equations.solve(mu)
        assert torch.allclose(step, dense, rtol=1e-7, atol=1e-10 * float(dense.abs().max()))
    assert equations.gradient_norm == pytest.approx(2 * float(torch.linalg.vector_norm(jacobian.T @ residual)), rel=1e-12)
    assert equations.mse == pytest.approx(float(torch.mean(residual**2)), rel=1e-14)


def test_bp_gradient_equals_autograd(platform, workspaces):
    hidden = 5
    problem, theta = small_problem(platform, workspaces, hidden)
    inputs, targets = problem.sets["train"]
    leaf = theta.clone().requires_grad_(True)
    loss = torch.mean((net_module._forward(leaf, hidden, inputs)[1] - targets) ** 2)
    loss.backward()
    gradient, mse = net_module._gradient(theta, hidden, inputs, targets)
    assert torch.allclose(gradient, leaf.grad, rtol=1e-12, atol=1e-15)
    assert mse == pytest.approx(float(loss.detach()), rel=1e-14)


def test_nguyen_widrow_spreads_hidden_units():
    hidden = 30
    w1, b1, w2, b2 = nguyen_widrow(hidden, np.random.default_rng(0))
    assert np.allclose(np.linalg.norm(w1, axis=1), 0.7 * hidden ** (1 / 6))
    assert np.allclose(np.sort(np.abs(b1)), np.sort(np.abs(0.7 * hidden ** (1 / 6) * np.linspace(-1, 1, hidden))))
    assert np.all(np.abs(w2) <= 1) and np.all(np.abs(b2) <= 1)


@pytest.mark.slow
def test_lm_network_meets_the_nominal_accuracy_targets(trained, test_sets, workspaces):
    network, _ = trained
    nominal = test_sets["nominal"]
    predicted = network.predict(nominal.lengths)
    position = np.linalg.norm(predicted[:, :3] - nominal.poses[:, :3], axis=1)
    assert position.mean() <= 0.02e-3
    assert position.max() <= 0.1e-3
    relative = relative_errors(predicted, nominal.poses, workspaces["nominal"], floor=RELATIVE_FLOOR)
    # Independent check of the definition: |error| / |true| where |true| >= floor x half-width.
    half = np.array([workspaces["nominal"].position] * 3 + [workspaces["nominal"].angle] * 3)
    mask = np.abs(nominal.poses) >= RELATIVE_FLOOR * half
    assert np.array_equal(~np.isnan(relative), mask)
    assert np.allclose(relative[mask], (np.abs(predicted - nominal.poses) / np.abs(nominal.poses))[mask])
    assert np.all(mask.sum(axis=0) > 100)  # every component is tested on most poses
    assert np.nanmax(relative) < 0.005


@pytest.mark.slow
def test_training_keeps_the_best_validation_epoch(platform, workspaces, trained):
    network, history = trained
    data = make_dataset(platform, workspaces["nominal"], 2000, 0)
    def normalised(poses):
        return 2 * (poses - network.output_min) / (network.output_max - network.output_min) - 1
    validation = np.mean((normalised(network.predict(data.validation.lengths)) - normalised(data.validation.poses)) ** 2)
    assert validation == pytest.approx(min(history.validation_mse), rel=1e-9)
    assert history.best_epoch == int(np.argmin(history.validation_mse))
    assert network.hidden == 30 and network.method == "lm" and network.platform_digest == platform.digest
    # Levenberg-Marquardt only accepts steps that lower the training MSE; mu moves by x0.1 on
    # success after k >= 0 failures (x10 each).
    train = np.array(history.train_mse)
    assert np.all(np.diff(train) <= 0)
    mu = np.array(history.mu)
    assert mu[0] == 1e-3
    steps = np.log10(mu[1:] / mu[:-1])
    assert np.allclose(steps, np.round(steps)) and np.all(np.round(steps) >= -1)
    assert history.epochs <= 1000 and history.stop_reason
    assert len(history.validation_mse) == len(history.test_mse) == history.epochs + 1


def test_training_is_deterministic_and_honours_the_epoch_cap(platform, workspaces):
    first, history = train_lm(platform, workspaces["nominal"], samples=200, hidden=8, seed=4, epochs=5)
    again, _ = train_lm(platform, workspaces["nominal"], samples=200, hidden=8, seed=4, epochs=5)
    other, _ = train_lm(platform, workspaces["nominal"], samples=200, hidden=8, seed=5, epochs=5)
    assert np.array_equal(first.hidden_weights, again.hidden_weights)
    assert not np.allclose(first.hidden_weights, other.hidden_weights)
    assert history.epochs == 5 and "maximum epochs" in history.stop_reason


@pytest.mark.slow
def test_bp_baseline_learns_but_far_less_than_lm_in_the_same_epochs(platform, workspaces, trained):
    _, lm_history = trained
    network, history = train_bp(platform, workspaces["nominal"], epochs=200, max_fail=None)
    assert network.method == "bp"
    assert history.best_validation_mse < 0.1 * history.validation_mse[0]
    assert lm_history.validation_mse[200] < 1e-2 * history.best_validation_mse


@pytest.mark.slow
def test_hybrid_with_network_is_exact_on_all_three_test_sets(platform, trained, test_sets):
    network, _ = trained
    for name, test_set in test_sets.items():
        solution = solve_forward(platform, test_set.lengths, network=network)
        assert np.all(solution.converged), name
        assert np.max(np.linalg.norm(solution.positions - test_set.poses[:, :3], axis=1)) <= 1e-9, name
        assert np.max(orientation_errors(solution.poses[:, 3:], test_set.poses[:, 3:])) <= 1e-9, name
        assert np.all(solution.residual <= DEFAULT_TOLERANCE)


@pytest.mark.slow
def test_hybrid_round_trips_10000_nominal_poses(platform, workspaces, trained):
    network, _ = trained
    poses = sample_poses(platform, workspaces["nominal"], 10000, np.random.default_rng(99))
    solution = solve_forward(platform, pose_lengths(platform, poses), network=network)
    assert np.all(solution.converged)
    assert np.max(np.abs(solution.poses - poses)) <= 1e-9


def test_hybrid_flags_lengths_outside_the_stroke(platform, network):
    lengths = np.full((2, 6), 0.39)
    lengths[1] = 0.15
    solution = solve_forward(platform, lengths, network=network)
    assert np.all(solution.status == FkStatus.OUTSIDE_STROKE) and not solution.converged.any()
    assert np.all(np.isfinite(solution.poses))


def test_network_only_methods_return_the_raw_estimate(platform, network, test_sets):
    lengths = test_sets["nominal"].lengths
    solution = solve_forward(platform, lengths, method="lm", network=network)
    assert np.allclose(solution.poses, network.predict(lengths), rtol=0, atol=1e-15)
    assert np.all(solution.iterations == 0)
    assert np.allclose(solution.residual, np.max(np.abs(pose_lengths(platform, solution.poses) - lengths), axis=1))
    assert "network estimate" in solution.reason(0)


def test_newton_from_home_flags_agree_with_the_truth_on_out_of_range(platform, test_sets):
    out = test_sets["out_of_range"]
    solution = solve_forward(platform, out.lengths, method="newton")
    error = np.max(np.abs(solution.poses - out.poses), axis=1)
    assert np.all(error[solution.converged] <= 1e-9)
    assert np.all(solution.residual[~solution.converged] > DEFAULT_TOLERANCE)


def test_model_file_round_trip(tmp_path, platform, network, test_sets):
    path = tmp_path / "fk.npz"
    network.save(path)
    loaded = FkNetwork.load(path, platform)
    lengths = test_sets["near_boundary"].lengths
    assert np.array_equal(loaded.predict(lengths), network.predict(lengths))
    assert loaded.workspace == network.workspace and loaded.hidden == SMALL_HIDDEN
    with np.load(path, allow_pickle=False) as archive:
        assert str(archive["platform_digest"]) == platform.digest
        assert all(archive[name].dtype != object for name in archive.files)


def test_model_file_errors_are_clear(tmp_path, platform, network):
    with pytest.raises(ModelFileError, match="does not exist"):
        FkNetwork.load(tmp_path / "absent.npz", platform)
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"definitely not a zip archive" * 10)
    with pytest.raises(ModelFileError, match="corrupt|pickle"):
        FkNetwork.load(garbage, platform)
    good = tmp_path / "good.npz"
    network.save(good)
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(good.read_bytes()[:300])
    with pytest.raises(ModelFileError, match="corrupt"):
        FkNetwork.load(truncated, platform)
    pickled = tmp_path / "pickled.npz"
    with np.load(good, allow_pickle=False) as archive:
        arrays = {name: archive[name] for name in archive.files}
    np.savez(pickled, **{**arrays, "hidden_weights": np.array([{"payload": 1}], dtype=object)})
    with pytest.raises(ModelFileError, match="pickle"):
        FkNetwork.load(pickled, platform)
    wrong_shape = tmp_path / "wrong_shape.npz"
    np.savez(wrong_shape, **{**arrays, "output_bias": np.zeros(5)})
    with pytest.raises(ModelFileError, match="output_bias"):
        FkNetwork.load(wrong_shape, platform)
    not_finite = tmp_path / "nan.npz"
    np.savez(not_finite, **{**arrays, "hidden_bias": np.full(SMALL_HIDDEN, np.nan)})
    with pytest.raises(ModelFileError, match="finite"):
        FkNetwork.load(not_finite, platform)
    bare_array = tmp_path / "bare.npy"
    np.save(bare_array, np.zeros(3))
    with pytest.raises(ModelFileError, match="not an .npz"):
        FkNetwork.load(bare_array, platform)
    raw_pickle = tmp_path / "raw.npz"
    raw_pickle.write_bytes(pickle.dumps({"hidden_weights": [1.0]}))
    with pytest.raises(ModelFileError, match="pickled"):
        FkNetwork.load(raw_pickle, platform)
    other = platform.replace(home_height=platform.home_height + 0.001)
    with pytest.raises(ModelFileError, match="another platform"):
        FkNetwork.load(good, other)
    assert zipfile.is_zipfile(good)


def test_studies_return_one_row_per_setting(platform, workspaces):
    grid = grid_search_hidden(platform, workspaces["nominal"], sizes=(4, 8), samples=200, epochs=10)
    assert [row["hidden"] for row in grid] == [4, 8]
    ablation = sample_size_ablation(platform, workspaces["nominal"], sizes=(100, 200), hidden=6, epochs=10)
    assert [row["samples"] for row in ablation] == [100, 200]
    for row in grid + ablation:
        assert all(math.isfinite(value) for value in row.values())
        assert 0 < row["validation_mse"] < 1 and row["test_max_position_error_m"] > row["test_mean_position_error_m"] > 0
