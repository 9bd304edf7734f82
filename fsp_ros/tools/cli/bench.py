"""``python -m fsp_ros bench``: every benchmark in :mod:`fsp_ros.tools.benchmarks`, one table each."""

from __future__ import annotations

import argparse
import importlib
import json
import math
import os
import pkgutil
import sys
from pathlib import Path

import fsp_ros.tools.benchmarks

#: Thread-count variables pinned to 1 so that each benchmark measures one core.
SINGLE_THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--quick", action="store_true", help="small sizes, a smoke test (< 60 s)")
    parser.add_argument("--only", nargs="+", metavar="NAME", help="run only these benchmarks")
    parser.add_argument(
        "--json", default="bench_results/bench.json", help="where to write the table as JSON"
    )


def available() -> list[str]:
    """Names of the benchmark modules."""
    return sorted(info.name for info in pkgutil.iter_modules(fsp_ros.tools.benchmarks.__path__))


def run(args: argparse.Namespace) -> int:
    if any(os.environ.get(name) != "1" for name in SINGLE_THREAD_ENV):
        # Thread pools are sized when numpy and torch load: restart with them pinned to one core.
        env = dict(os.environ, **dict.fromkeys(SINGLE_THREAD_ENV, "1"))
        os.execve(sys.executable, [sys.executable, "-m", "fsp_ros", *sys.argv[1:]], env)
    names = args.only or available()
    unknown = sorted(set(names) - set(available()))
    if unknown:
        shown = ", ".join(name if len(name) <= 40 else f"{name[:40]}..." for name in unknown[:5])
        more = f" and {len(unknown) - 5} more" if len(unknown) > 5 else ""
        print(f"error: unknown benchmark(s) {shown}{more}; have {', '.join(available())}", file=sys.stderr)
        return 2
    results: dict[str, dict[str, object]] = {}
    for name in names:
        module = importlib.import_module(f"fsp_ros.tools.benchmarks.{name}")
        print(f"\n== {module.TITLE} ==", flush=True)
        rows = module.run(args.quick)
        print(format_table(rows), flush=True)
        results[name] = {"title": module.TITLE, "rows": rows}
    path = Path(args.json)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"quick": args.quick, "benchmarks": results}, indent=2, default=str))
    print(f"\nwrote {path}")
    return 0


def format_table(rows: list[dict[str, object]]) -> str:
    """A plain-text table; columns are the union of the rows' keys in first-seen order."""
    columns: list[str] = []
    for row in rows:
        columns.extend(key for key in row if key not in columns)
    cells = [[_cell(row.get(column, "")) for column in columns] for row in rows]
    widths = [max(len(column), *(len(line[i]) for line in cells)) for i, column in enumerate(columns)]
    lines = ["  ".join(column.ljust(width) for column, width in zip(columns, widths, strict=False))]
    lines.append("  ".join("-" * width for width in widths))
    lines.extend("  ".join(cell.rjust(width) for cell, width in zip(line, widths, strict=False)) for line in cells)
    return "\n".join(lines)


def _cell(value: object) -> str:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return str(value)
    if isinstance(value, int):
        return f"{value:,}"
    if not math.isfinite(value):
        return str(value)
    if value == 0 or 1e-3 <= abs(value) < 1e6:
        return f"{value:.4g}" if abs(value) < 1e3 else f"{value:,.0f}"
    return f"{value:.3e}"
