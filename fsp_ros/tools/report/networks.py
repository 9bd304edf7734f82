"""The networks the forward-kinematics steps share, per seed and stopping rule, trained once (cached).

Stopping rules ("variants"): ``goal`` is the paper-reproduction default (the report's goal, the
paper's 1e-6 unless ``--goal`` says otherwise, plus the validation stop and the epoch cap);
``no_goal`` drops the goal (validation stop and epoch cap only); ``goal_alternative`` uses the
paper's other goal, 1e-4. BP runs are ``early`` (the same rules as LM's ``goal``), ``equal_epochs``
(no validation stop, as many epochs as the seed's no-goal LM run) and ``equal_time`` (no validation
stop, stopped at the wall time of that LM run).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from fsp_ros.learning.dataset import Dataset, PoseSet, make_dataset, make_test_sets
from fsp_ros.learning.network import FkNetwork, TrainingHistory
from fsp_ros.learning.training import train_bp, train_lm
from fsp_ros.tools.report import paper
from fsp_ros.tools.report.context import ReportContext

#: Hidden units of the networks the figures use (the paper's choice).
HIDDEN = paper.BEST_HIDDEN
#: Labels of the LM stopping rules.
VARIANT_LABELS = {
    "goal": "paper's goal + validation stop",
    "no_goal": "validation stop only (no goal)",
    "goal_alternative": "paper's other goal 1e-4 + validation stop",
}


def goal_of(context: ReportContext, variant: str) -> float | None:
    """The training-MSE goal of an LM stopping rule (normalised units), None for no goal."""
    return {"goal": context.goal, "no_goal": None, "goal_alternative": paper.TRAINING_GOAL_ALTERNATIVE}[variant]


def goal_text(goal: float | None) -> str:
    return "none" if goal is None else f"{goal:g}"


def dataset(context: ReportContext, seed: int, samples: int | None = None) -> Dataset:
    """The 7:1:2 data set of ``samples`` nominal poses (default: the report's size) for ``seed``, cached."""
    count = context.settings.samples if samples is None else samples
    key = ("dataset", seed, count)
    if key not in context.cache:
        context.cache[key] = make_dataset(context.platform, context.workspaces["nominal"], count, seed)
    result: Dataset = context.cache[key]
    return result


def lm(context: ReportContext, seed: int | None = None, variant: str = "goal", hidden: int = HIDDEN,
       samples: int | None = None) -> tuple[FkNetwork, TrainingHistory]:
    """The LM network for one seed, stopping rule, hidden size and data-set size (cached)."""
    chosen = context.seed if seed is None else seed
    count = context.settings.samples if samples is None else samples
    goal = goal_of(context, variant)
    key = ("lm", chosen, goal, hidden, count)
    if key not in context.cache:
        context.cache[key] = train_lm(
            context.platform, context.workspaces["nominal"], hidden=hidden, seed=chosen,
            epochs=context.settings.epochs, dataset=dataset(context, chosen, count), goal=goal,
        )
    result: tuple[FkNetwork, TrainingHistory] = context.cache[key]
    return result


def bp(context: ReportContext, seed: int | None = None, variant: str = "early") -> tuple[FkNetwork, TrainingHistory]:
    """The BP network (H = 30) for one seed and rule: early, equal_epochs or equal_time (cached)."""
    chosen = context.seed if seed is None else seed
    key = ("bp", chosen, variant)
    if key not in context.cache:
        platform, nominal, data = context.platform, context.workspaces["nominal"], dataset(context, chosen)
        if variant == "early":
            result = train_bp(platform, nominal, hidden=HIDDEN, seed=chosen, dataset=data,
                              epochs=context.settings.epochs, goal=context.goal)
        else:
            reference = lm(context, chosen, "no_goal")[1]
            if variant == "equal_epochs":
                result = train_bp(platform, nominal, hidden=HIDDEN, seed=chosen, dataset=data,
                                  epochs=reference.epochs, max_fail=None)
            else:
                result = train_bp(platform, nominal, hidden=HIDDEN, seed=chosen, dataset=data,
                                  epochs=10**9, time_limit=reference.wall_time, max_fail=None)
        context.cache[key] = result
    network: tuple[FkNetwork, TrainingHistory] = context.cache[key]
    return network


def test_sets(context: ReportContext) -> dict[str, PoseSet]:
    """The three 200-pose test sets (nominal, near-boundary, out-of-range), cached."""
    if "test_sets" not in context.cache:
        context.cache["test_sets"] = make_test_sets(context.platform, context.workspaces, seed=context.seed)
    result: dict[str, PoseSet] = context.cache["test_sets"]
    return result


def spread(values: Sequence[float]) -> tuple[float, float, float]:
    """Mean, smallest and largest of per-seed values."""
    array = np.asarray(values, dtype=np.float64)
    return float(array.mean()), float(array.min()), float(array.max())


def spread_text(values: Sequence[float], fmt: str = ".3e", scale: float = 1.0) -> str:
    """``mean [min–max]`` of per-seed values, scaled, for tables."""
    mean, low, high = spread([value * scale for value in values])
    if len(values) == 1:
        return f"{mean:{fmt}}"
    return f"{mean:{fmt}} [{low:{fmt}}–{high:{fmt}}]"


def best_by_spread(candidates: Sequence[int], values: Sequence[Sequence[float]], claimed: int) -> tuple[int, str]:
    """The candidate with the lowest mean over seeds, and a verdict on the ``claimed`` best.

    "agrees": the claimed candidate's worst seed beats every other candidate's best seed;
    "differs": some other candidate's worst seed beats the claimed one's best seed; otherwise
    "not resolved" (the seeds' ranges overlap).
    """
    array = np.asarray(values, dtype=np.float64)  # (candidates, seeds)
    best = int(candidates[int(np.argmin(array.mean(axis=1)))])
    index = list(candidates).index(claimed)
    others = [i for i in range(len(candidates)) if i != index]
    if all(array[index].max() < array[i].min() for i in others):
        return best, "agrees"
    if any(array[i].max() < array[index].min() for i in others):
        return best, "differs"
    return best, "not resolved (seed ranges overlap)"
