"""Command-line entry point: ``python -m fsp_ros <command> ...``.

Each command lives in its own module ``fsp_ros.tools.cli.<name>`` with ``add_arguments(parser)`` and
``run(args) -> int``; this module only dispatches. Errors from the core (:class:`FspError`), files
that cannot be read or written, and runs that cannot be allocated become a one-line message on
stderr and exit code 2, never a traceback. Exit code 1 means a limit was exceeded. Output that
cannot be written (a closed pipe, a full disk) is dropped without changing that code; a closed
pipe alone after a successful run still exits 0, as with ``| head``.
"""

from __future__ import annotations

import argparse
import errno
import importlib
import io
import os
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
    "demo": "closed-loop demo: the nodes as processes against three plants, moves and a load step, table and figure",
    "loop": "run the control loop's nodes in the shipped two-core layout (or another) until Ctrl-C",
    "markers": "draw the platform markers of a recorded run (MCAP bag) as a PNG",
    "docs": "write the parameter reference (doc/parameters.md) generated from the nodes' parameter specs",
}

USAGE_ERROR = 2
#: Longest error message printed (characters): an argument echoed back is cut to fit.
MAX_MESSAGE = 300


def _one_line(text: str) -> str:
    line = " ".join(text.split())
    return line if len(line) <= MAX_MESSAGE else f"{line[:MAX_MESSAGE]}... ({len(line)} characters)"


#: What counts as a negative number, not an option: argparse's own pattern misses "-2e3" and "-inf".
NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-inf(inity)?$", re.IGNORECASE)


class _Parser(argparse.ArgumentParser):
    """argparse that exits 2 with a one-line reason (argparse prints usage too; keep it short) and
    takes negative numbers in any float notation as values."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = NEGATIVE_NUMBER

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(USAGE_ERROR, f"{self.prog}: error: {_one_line(message)}\n")


class _GuardedOutput(io.TextIOBase):
    """stdout that records the first write error and drops what follows, so that an exit code is
    never replaced by a failure to print."""

    def __init__(self, inner: io.TextIOBase) -> None:
        self.inner = inner
        self.failure: OSError | None = None

    def write(self, text: str) -> int:
        if self.failure is None:
            try:
                self.inner.write(text)
            except OSError as error:
                self.failure = error
        return len(text)

    def flush(self) -> None:
        if self.failure is None:
            try:
                self.inner.flush()
            except OSError as error:
                self.failure = error

    def isatty(self) -> bool:
        return self.failure is None and self.inner.isatty()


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
    if sys.stdout is None:  # started with stdout closed: print() writes nowhere, the code stands
        return _run(args)
    real_stdout = sys.stdout
    output = _GuardedOutput(real_stdout)  # type: ignore[arg-type]
    sys.stdout = output  # type: ignore[assignment]
    try:
        code = _run(args)
        output.flush()
    finally:
        sys.stdout = real_stdout
    if output.failure is None:
        return code
    # Python flushes stdout once more at exit: point it at /dev/null so that nothing else fails.
    with open(os.devnull, "wb") as devnull:
        os.dup2(devnull.fileno(), real_stdout.fileno())
    if output.failure.errno == errno.EPIPE or code != 0:
        return code  # a reader that stopped early (`| head`), or a code that says more than the output
    print(f"error: cannot write the output: {output.failure.strerror}", file=sys.stderr)
    return USAGE_ERROR


def _run(args: argparse.Namespace) -> int:
    """The command's exit code; every failure a single line on stderr (code 2)."""
    try:
        return int(args.run(args))
    except FspError as error:
        reason = str(error)
    except MemoryError:
        reason = "not enough memory for this run (make it smaller)"
    except OSError as error:
        where = f"{error.filename}: " if error.filename else ""
        reason = f"{where}{error.strerror or error}"
    except RuntimeError as error:
        if "allocate" not in str(error):  # torch's allocator failing is the one expected here
            raise
        reason = "not enough memory for this run (make it smaller)"
    except KeyboardInterrupt:
        return 130
    print(f"error: {_one_line(reason)}", file=sys.stderr)
    return USAGE_ERROR
