"""``python -m fsp_ros markers RUN.mcap``: the platform markers of a recorded run as a PNG."""

from __future__ import annotations

import argparse
import math

from fsp_ros.core.errors import FspError
from fsp_ros.tools.marker_figure import marker_arrays, render


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", help="MCAP bag recorded by `python -m fsp_ros demo --record`")
    parser.add_argument("--out", default="platform_markers.png", help="PNG to write")
    parser.add_argument("--time", type=float, help="seconds after the first marker array (default: the last one)")


def run(args: argparse.Namespace) -> int:
    if args.time is not None and not math.isfinite(args.time):
        raise FspError(f"--time must be a finite number of seconds, got {args.time}")
    arrays = marker_arrays(args.bag)
    if args.time is None:
        seconds, array = arrays[-1]
    else:
        seconds, array = min(arrays, key=lambda item: abs(item[0] - args.time))
    skipped = render(array, args.out, f"platform_markers at t = {seconds:.2f} s of the recorded run")
    note = f"; {skipped} markers not drawable, skipped" if skipped else ""
    print(f"{args.out}: platform_markers at t = {seconds:.2f} s ({len(arrays)} arrays in {args.bag}{note})")
    return 0
