"""``python -m fsp_ros report``: regenerate the paper's tables and figures with a report.md."""

from __future__ import annotations

import argparse
import math
import sys

#: The paper's training goal (kept here so that --help does not import the report stack).
TRAINING_GOAL = 1e-6


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", required=True, help="output directory (created if missing)")
    parser.add_argument("--quick", action="store_true",
                        help="smaller grids and fewer epochs (about a minute instead of several)")
    parser.add_argument("--config", help="parameters YAML (default: the shipped config)")
    parser.add_argument("--seed", type=int, default=0,
                        help="first training seed; the full report uses 5 seeds from it, --quick 2 (default 0)")
    parser.add_argument("--goal", type=goal_value, default=TRAINING_GOAL,
                        help=f"training-MSE goal of the paper-reproduction networks, normalised units, or 'none' "
                             f"(default: the paper's {TRAINING_GOAL:g}); the no-goal variant is reported as well")


def goal_value(text: str) -> float | None:
    """``--goal`` values: a finite MSE >= 0, or 'none'."""
    if text.strip().lower() == "none":
        return None
    try:
        value = float(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(f"expected a number or 'none', got {text!r}") from error
    if not (math.isfinite(value) and value >= 0.0):
        raise argparse.ArgumentTypeError(f"the goal must be a finite MSE >= 0, got {text!r}")
    return value


def run(args: argparse.Namespace) -> int:
    # Imported here so that the other commands do not load matplotlib and the FK stack.
    from fsp_ros.tools.report import generate_report

    result = generate_report(
        args.out, quick=args.quick, config=args.config, seed=args.seed, goal=args.goal,
        progress=lambda line: print(line, file=sys.stderr, flush=True),
    )
    print(result.report)
    return 0
