"""``python -m fsp_ros report``: regenerate the paper's tables and figures with a report.md."""

from __future__ import annotations

import argparse
import sys


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", required=True, help="output directory (created if missing)")
    parser.add_argument("--quick", action="store_true",
                        help="smaller grids and fewer epochs (about a minute instead of several)")
    parser.add_argument("--config", help="parameters YAML (default: the shipped config)")
    parser.add_argument("--seed", type=int, default=0, help="seed of every random draw (default 0)")


def run(args: argparse.Namespace) -> int:
    # Imported here so that the other commands do not load matplotlib and the FK stack.
    from fsp_ros.tools.report import generate_report

    result = generate_report(
        args.out, quick=args.quick, config=args.config, seed=args.seed,
        progress=lambda line: print(line, file=sys.stderr, flush=True),
    )
    print(result.report)
    return 0
