"""Command-line entry point: ``python -m fsp_ros <command> ...``.

Each command lives in its own module ``fsp_ros.tools.cli.<name>`` with ``add_arguments(parser)`` and
``run(args) -> int``; this module only dispatches. Errors from the core (:class:`FspError`)
become a one-line message on stderr and exit code 2, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import re
import sys
from collections.abc import Sequence
from typing import Any

from fsp_ros.core.errors import FspError

#: command -> one-line help. The module of the same name in this package implements it.
COMMANDS: dict[str, str] = {
    "ik": "inverse kinematics and piezo compensation of one pose",
    "fk": "forward kinematics: the pose of six measured leg lengths",
    "train": "train the forward-kinematics network (LM or BP) and save it as .npz",
    "bench": "benchmarks, each against a peer in the same run; prints tables, writes JSON",
    "report": "regenerate the paper's tables and figures (PNGs) with a report.md comparing numbers",
    "demo": "closed-loop demo: the nodes as processes, nominal then step load, live table and plot",
    "markers": "draw the platform markers of a recorded run (MCAP bag) as a PNG",
}

USAGE_ERROR = 2


#: What counts as a negative number, not an option: argparse's own pattern misses "-2e3" and "-inf".
NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-inf(inity)?$", re.IGNORECASE)


class _Parser(argparse.ArgumentParser):
    """argparse that exits 2 with a one-line reason (argparse prints usage too; keep it short) and
    takes negative numbers in any float notation as values."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = NEGATIVE_NUMBER

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(USAGE_ERROR, f"{self.prog}: error: {message}\n")


def build_parser(command: str | None) -> argparse.ArgumentParser:
    """The parser; only ``command``'s module is imported (the others pull in torch, matplotlib)."""
    parser = _Parser(
        prog="python -m fsp_ros",
        description="Kinematics, piezo compensation, reports and benchmarks for a flexible Stewart platform.",
    )
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name, help_text in COMMANDS.items():
        sub = commands.add_parser(name, help=help_text, description=help_text)
        if name == command:
            module = importlib.import_module(f"fsp_ros.tools.cli.{name}")
            module.add_arguments(sub)
            sub.set_defaults(run=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    arguments = list(sys.argv[1:] if argv is None else argv)
    args = build_parser(arguments[0] if arguments else None).parse_args(arguments)
    try:
        return int(args.run(args))
    except FspError as error:
        print(f"error: {error}", file=sys.stderr)
        return USAGE_ERROR
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # output piped into `head` and the like
        sys.stderr.close()
        return 0
