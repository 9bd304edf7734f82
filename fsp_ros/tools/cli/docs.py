"""``python -m fsp_ros docs``: write the parameter reference generated from the nodes' parameter specs."""

from __future__ import annotations

import argparse
from pathlib import Path

from fsp_ros.tools.parameter_reference import REFERENCE_PATH, reference, write


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--out", type=Path, default=REFERENCE_PATH, help=f"Markdown file to write (default {REFERENCE_PATH})"
    )
    parser.add_argument(
        "--check", action="store_true", help="write nothing; exit 1 when the file differs from the specs' reference"
    )


def run(args: argparse.Namespace) -> int:
    if args.check:
        current = args.out.read_text(encoding="utf-8") if args.out.is_file() else None
        if current != reference():
            print(f"{args.out} is stale: run `python -m fsp_ros docs` (make docs)")
            return 1
        print(f"{args.out} is up to date")
        return 0
    print(f"{args.out}: {'written' if write(args.out) else 'already up to date'}")
    return 0
