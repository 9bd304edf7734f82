"""Forward kinematics: Newton from home, LM and BP networks, the hybrid, and scipy as the peer.

Accuracy is measured against the sampled poses (leg lengths from inverse kinematics): position
error ‖Δp‖ (m) and orientation error, the angle of ``R_trueᵀ R_estimate`` (rad). The peer is
``scipy.optimize.least_squares`` (MINPACK LM, analytic Jacobian, tolerances at round-off) solving
one pose per call from home. "converged" is the solver's own flag (residual ≤ 1e-12 m); for the
networks alone it is not defined. Training rows compare LM and BP validation MSE (normalised
[-1, 1] output units) at equal wall time on one core.
"""

from __future__ import annotations

import time

import numpy as np
import torch
from scipy.optimize import least_squares

from fsp_ros.core.forward import DEFAULT_TOLERANCE, residual_and_jacobian, solve_forward
from fsp_ros.core.platform import Platform, default_config_path, load_parameters_file
from fsp_ros.core.rotations import FloatArray
from fsp_ros.learning.dataset import PoseSet, Workspace, sample_pose_set, workspaces_from_parameters
from fsp_ros.learning.network import FkNetwork, pose_errors
from fsp_ros.learning.training import train_bp, train_lm
from fsp_ros.tools.benchmarks import median_seconds

TITLE = "Forward kinematics: accuracy, convergence and throughput (one core), LM vs BP training"


def scipy_solve(platform: Platform, lengths: FloatArray) -> tuple[FloatArray, bool]:
    """One pose by ``least_squares`` from home; (pose, converged to DEFAULT_TOLERANCE)."""

    def residual(pose: FloatArray) -> FloatArray:
        return residual_and_jacobian(platform, pose[None])[0][0] - lengths

    def jacobian(pose: FloatArray) -> FloatArray:
        return residual_and_jacobian(platform, pose[None])[1][0]

    result = least_squares(
        residual, platform.home_pose, jac=jacobian, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15
    )
    return result.x, bool(np.max(np.abs(result.fun)) <= DEFAULT_TOLERANCE)


def _accuracy(estimate: FloatArray, truth: PoseSet) -> dict[str, float]:
    errors = pose_errors(estimate, truth.poses)
    return {
        "max pos err (m)": float(np.max(errors["position"])),
        "mean pos err (m)": float(np.mean(errors["position"])),
        "max ori err (rad)": float(np.max(errors["orientation"])),
        "mean ori err (rad)": float(np.mean(errors["orientation"])),
    }


def _solver_rows(
    platform: Platform,
    name: str,
    poses: PoseSet,
    networks: dict[str, FkNetwork],
    repeats: int,
    single_calls: int,
    scipy_count: int,
) -> list[dict[str, object]]:
    count = len(poses)
    methods = {
        "newton from home": ("newton", None),
        "LM network": ("lm", networks["lm"]),
        "BP network": ("bp", networks["bp"]),
        "hybrid (LM + Newton)": ("hybrid", networks["lm"]),
    }
    rows: list[dict[str, object]] = []
    for label, (method, network) in methods.items():
        solution = solve_forward(platform, poses.lengths, method=method, network=network)

        def batched(method: str = method, network: FkNetwork | None = network) -> object:
            return solve_forward(platform, poses.lengths, method=method, network=network)

        def single(method: str = method, network: FkNetwork | None = network) -> object:
            return solve_forward(platform, poses.lengths[7], method=method, network=network)

        network_only = method in ("lm", "bp")
        rows.append({
            "set": name,
            "method": label,
            "poses": count,
            "converged %": "n/a" if network_only else 100.0 * float(np.mean(solution.converged)),
            **_accuracy(solution.poses, poses),
            "batched solves/s": count / median_seconds(batched, repeats),
            "single median (us)": median_seconds(single, repeats, single_calls) * 1e6,
        })
    subset = PoseSet(poses.poses[:scipy_count], poses.lengths[:scipy_count])
    start = time.perf_counter()
    results = [scipy_solve(platform, lengths) for lengths in subset.lengths]
    elapsed = time.perf_counter() - start
    per_pose = []
    for lengths in subset.lengths[: min(single_calls, scipy_count)]:
        begin = time.perf_counter()
        scipy_solve(platform, lengths)
        per_pose.append(time.perf_counter() - begin)
    scipy_rate = scipy_count / elapsed
    rows.append({
        "set": name,
        "method": "scipy least_squares (peer)",
        "poses": scipy_count,
        "converged %": 100.0 * float(np.mean([ok for _, ok in results])),
        **_accuracy(np.array([pose for pose, _ in results]), subset),
        "batched solves/s": scipy_rate,
        "single median (us)": float(np.median(per_pose)) * 1e6,
    })
    for row in rows:
        row["throughput / peer"] = float(row["batched solves/s"]) / scipy_rate  # type: ignore[arg-type]
    return rows


def _training_rows(
    platform: Platform, nominal: Workspace, epochs: int
) -> tuple[list[dict[str, object]], dict[str, FkNetwork]]:
    lm, lm_history = train_lm(platform, nominal, epochs=epochs)
    # Same wall time and no validation stop: BP gets every second LM used.
    bp, bp_history = train_bp(
        platform, nominal, epochs=10**9, time_limit=lm_history.wall_time, max_fail=None
    )
    rows: list[dict[str, object]] = []
    for label, history in (("LM training", lm_history), ("BP training (equal time)", bp_history)):
        rows.append({
            "set": "nominal, 1400 train",
            "method": label,
            "epochs": history.epochs,
            "train wall time (s)": history.wall_time,
            "validation MSE (normalised)": history.best_validation_mse,
            "stop": history.stop_reason,
        })
    rows[0]["BP/LM validation MSE"] = bp_history.best_validation_mse / lm_history.best_validation_mse
    return rows, {"lm": lm, "bp": bp}


def run(quick: bool) -> list[dict[str, object]]:
    torch.set_num_threads(1)
    parameters = load_parameters_file(default_config_path())
    platform = Platform.from_parameters(parameters)
    workspaces = workspaces_from_parameters(parameters)
    count = 1_000 if quick else 10_000
    scipy_count = 100 if quick else 10_000
    repeats = 3 if quick else 7
    single_calls = 30 if quick else 300
    training, networks = _training_rows(platform, workspaces["nominal"], 100 if quick else 1000)
    rows: list[dict[str, object]] = []
    for offset, name in enumerate(("nominal", "out_of_range")):
        poses = sample_pose_set(platform, workspaces[name], count, np.random.default_rng([7, offset]))
        rows.extend(_solver_rows(platform, name, poses, networks, repeats, single_calls, scipy_count))
    return rows + training
