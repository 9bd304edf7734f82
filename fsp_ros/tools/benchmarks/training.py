"""LM vs BP training of the FK network: wall time to the paper's validation MSE, and final MSE.

The paper's best 6-30-6 LM network reaches a validation MSE of 0.001307. fsp_ros measures every MSE
on the outputs mapped to [-1, 1] per feature (mapminmax, MATLAB's normalised performance), so
0.001307 is compared in those normalised units: one unit is half the training range of an output
(about 20 mm or 5° in the nominal workspace). Both methods train on one data set (nominal
workspace, split 7:1:2, seed 0) on one thread: LM with the ``trainlm`` rules, BP (``traingdx``)
with the same rules but no validation stop and a wall-time budget, so that its time to the target
is measured rather than cut short. The time to the target is the elapsed training time of the first
epoch whose validation MSE is at or below it.
"""

from __future__ import annotations

import numpy as np
import torch

from fsp_ros.core.platform import Platform, default_config_path, load_parameters_file
from fsp_ros.learning.dataset import make_dataset, workspaces_from_parameters
from fsp_ros.learning.network import TrainingHistory
from fsp_ros.learning.training import train_bp, train_lm

TITLE = "FK network training (one core): LM vs BP to the paper's validation MSE 0.001307 (normalised units)"

#: The paper's best validation MSE (6-30-6 network, LM), in normalised [-1, 1] output units.
PAPER_VALIDATION_MSE = 0.001307


def time_to(history: TrainingHistory, target: float) -> tuple[float, int] | None:
    """(elapsed s, epoch) of the first epoch with validation MSE <= ``target``; None if never."""
    reached = np.flatnonzero(np.asarray(history.validation_mse) <= target)
    if reached.size == 0:
        return None
    epoch = int(reached[0])
    return float(history.elapsed[epoch]), epoch


def run(quick: bool) -> list[dict[str, object]]:
    torch.set_num_threads(1)
    parameters = load_parameters_file(default_config_path())
    platform = Platform.from_parameters(parameters)
    nominal = workspaces_from_parameters(parameters)["nominal"]
    samples = 600 if quick else 2000
    lm_epochs = 300 if quick else 1000
    bp_budget = 3.0 if quick else 60.0  # s
    data = make_dataset(platform, nominal, samples, seed=0)
    _, lm = train_lm(platform, nominal, samples=samples, hidden=30, seed=0, dataset=data, epochs=lm_epochs)
    _, bp = train_bp(
        platform, nominal, samples=samples, hidden=30, seed=0, dataset=data,
        epochs=10**9, time_limit=bp_budget, max_fail=None,
    )
    lm_reached = time_to(lm, PAPER_VALIDATION_MSE)
    rows: list[dict[str, object]] = []
    for label, history in (("LM (trainlm rules)", lm), (f"BP (traingdx, {bp_budget:g} s budget)", bp)):
        reached = time_to(history, PAPER_VALIDATION_MSE)
        if reached is None or lm_reached is None:
            ratio: object = "n/a (not reached)"
        else:
            ratio = reached[0] / lm_reached[0] if lm_reached[0] > 0 else "n/a (at once)"
        rows.append({
            "method": label,
            "samples (train/val/test)": f"{len(data.train)}/{len(data.validation)}/{len(data.test)}",
            "time to paper MSE (s)": reached[0] if reached else f"not reached in {history.wall_time:.3g} s",
            "epochs to paper MSE": reached[1] if reached else "not reached",
            "time / LM's": ratio,
            "epochs run": history.epochs,
            "wall time (s)": history.wall_time,
            "final validation MSE": history.best_validation_mse,
            "final test MSE": history.best_test_mse,
            "final / paper MSE": history.best_validation_mse / PAPER_VALIDATION_MSE,
            "stop": history.stop_reason,
        })
    return rows
