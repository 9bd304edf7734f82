"""``python -m fsp_ros ik``: one pose through inverse kinematics and compensation."""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import replace

import numpy as np

from fsp_ros.core.command import SATURATION_POLICIES
from fsp_ros.core.platform import default_config_path, load_platform
from fsp_ros.tools.api import ik_node_policy, ik_report


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--pose", nargs=6, type=float, required=True, metavar=("X", "Y", "Z", "ROLL", "PITCH", "YAW"),
        help="platform origin in fsp_base (m) and fixed-axis X-Y-Z angles (rad)",
    )
    parser.add_argument(
        "--load-force", nargs=3, type=float, default=(0.0, 0.0, 0.0), metavar=("FX", "FY", "FZ"),
        help="extra force on the platform in fsp_base axes, on top of gravity (N); "
        "200 N more payload is 0 0 -200",
    )
    parser.add_argument(
        "--config", help="parameters YAML (default: the shipped config); its /**/ik_node section gives the "
        "policy (compensate, saturation_policy, max_condition_number) that ik_node would apply"
    )
    parser.add_argument(
        "--saturation-policy", choices=SATURATION_POLICIES,
        help="override the file's saturation_policy: reject (refuse a saturated pose) or clamp",
    )
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")


def run(args: argparse.Namespace) -> int:
    path = args.config or default_config_path()
    platform = load_platform(path)
    policy = ik_node_policy(path)
    if args.saturation_policy:
        policy = replace(policy, saturation_policy=args.saturation_policy)
    report = ik_report(platform, np.array(args.pose), np.array(args.load_force), policy)
    if args.json:
        print(json.dumps(report, indent=2, allow_nan=False))
    else:
        print(format_report(report))
    return 0 if report["within_limits"] else 1


def format_report(report: dict) -> str:
    """A human-readable table of :func:`fsp_ros.tools.api.ik_report`."""
    legs = report["legs"]
    lines = [
        ("leg  length ℓ (m)   force (N)  δ (nm)  voltage (V)  command L (m)  "
        "stroke room (mm)  V room (V)  F room (N)"),
    ]
    for leg in legs:
        lines.append(
            f"{leg['leg']:>3}  {leg['length']:.9f}  {leg['force']:9.3f}  {leg['compensation'] * 1e9:6.2f}"
            f"  {leg['voltage']:11.3f}  {leg['commanded_length']:.9f}  "
            f"{leg['stroke_headroom'] * 1e3:16.3f}  {leg['voltage_headroom']:10.3f}  "
            f"{leg['force_headroom']:10.3f}"
        )
    kappa = report["condition_number"]
    lines.append(
        f"manipulability {report['manipulability']:.6g}   condition number "
        f"{kappa if math.isfinite(kappa) else 'inf'!s:.6}   limits: "
        + {"command": "all within", "clamped": "CLAMPED: ", "refused": "REFUSED: "}[report["outcome"]]
        + report["reason"]
    )
    return "\n".join(lines)
