"""``python -m fsp_ros train``: train the forward-kinematics network and save it (.npz)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from fsp_ros.core.errors import ConfigError, ModelFileError
from fsp_ros.core.platform import Platform, default_config_path, load_parameters_file
from fsp_ros.learning.dataset import Workspace, make_test_sets, workspaces_from_parameters
from fsp_ros.learning.model_cache import TrainingSettings, check_fits_in_memory
from fsp_ros.learning.network import FkNetwork, TrainingHistory, pose_errors
from fsp_ros.learning.training import EPOCHS, train_bp, train_lm
from fsp_ros.tools.cli.report import goal_value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", required=True, help="model file to write (.npz)")
    parser.add_argument("--hidden", type=int, default=30, help="hidden units H (default 30)")
    parser.add_argument("--samples", type=int, default=2000, help="poses, split 7:1:2 (default 2000)")
    parser.add_argument("--seed", type=int, default=0, help="seed of data and initial weights")
    parser.add_argument("--epochs", type=int, default=EPOCHS, help=f"epoch cap (default {EPOCHS})")
    parser.add_argument(
        "--method", choices=("lm", "bp"), default="lm",
        help="lm: Levenberg-Marquardt (default); bp: gradient descent with momentum (baseline)",
    )
    parser.add_argument(
        "--goal", type=goal_value, default=None,
        help="stop once the training MSE (normalised units) is at or below this, as MATLAB's goal; "
             "the paper uses 1e-6 (and 1e-4 in one place). Default: none",
    )
    parser.add_argument("--every", type=int, default=50, help="print progress every N epochs")
    parser.add_argument("--config", help="parameters YAML (default: the shipped config)")


def run(args: argparse.Namespace) -> int:
    if args.every < 1:
        raise ConfigError(f"--every must be >= 1, got {_short(args.every)}")
    try:
        settings = TrainingSettings(
            samples=args.samples, hidden=args.hidden, epochs=args.epochs, seed=args.seed, method=args.method
        )
    except ConfigError as error:  # the same bounds as fk_node's training.* parameters
        raise ConfigError(str(error).replace("training.", "--", 1)) from error
    check_fits_in_memory(settings)
    out = Path(args.out)
    if not out.parent.is_dir():
        raise ModelFileError(f"cannot write {out}: directory {out.parent} does not exist")
    parameters = load_parameters_file(args.config or default_config_path())
    platform = Platform.from_parameters(parameters)
    workspaces = workspaces_from_parameters(parameters)
    print("epoch  mu/lr      train MSE   validation MSE   (MSE in normalised [-1, 1] output units)")

    def progress(epoch: int, step: float, train: float, validation: float) -> None:
        if epoch % args.every == 0:
            print(f"{epoch:5d}  {step:9.2e}  {train:10.3e}  {validation:14.3e}", flush=True)

    trainer = train_lm if args.method == "lm" else train_bp
    network, history = trainer(
        platform, workspaces["nominal"], samples=args.samples, hidden=args.hidden, seed=args.seed,
        epochs=args.epochs, progress=progress, goal=args.goal,
    )
    network.save(out)
    print(summary(platform, workspaces, network, history, out))
    return 0


def _short(number: int) -> str:
    """An integer as text, at most about 20 characters."""
    text = str(number)
    return text if len(text) <= 20 else f"{text[:8]}... ({len(text)} digits)"


def summary(
    platform: Platform,
    workspaces: dict[str, Workspace],
    network: FkNetwork,
    history: TrainingHistory,
    out: Path,
) -> str:
    """Final lines: why training stopped, the best epoch's MSEs, test-set errors in mm and degrees."""
    lines = [
        f"stopped after {history.epochs} epochs: {history.stop_reason} ({history.wall_time:.2f} s)",
        (f"best validation epoch {history.best_epoch}: train {history.train_mse[history.best_epoch]:.3e}, "
        f"validation {history.best_validation_mse:.3e}, test {history.best_test_mse:.3e} (normalised units)"),
    ]
    for name, test_set in make_test_sets(platform, workspaces).items():
        errors = pose_errors(network.predict(test_set.lengths), test_set.poses)
        lines.append(
            f"{name:>13} test set ({len(test_set)} poses), network alone: position error mean "
            f"{np.mean(errors['position']) * 1e3:.4f} mm, max {np.max(errors['position']) * 1e3:.4f} mm; "
            f"orientation max {math.degrees(np.max(errors['orientation'])):.4f} deg"
        )
    lines.append(f"wrote {out} ({network.method}, H = {network.hidden})")
    return "\n".join(lines)
