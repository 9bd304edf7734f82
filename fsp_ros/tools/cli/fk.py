"""``python -m fsp_ros fk``: the pose of one set of measured leg lengths (forward kinematics)."""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

import numpy as np

from fsp_ros.core.errors import FspError, LegLengthError
from fsp_ros.core.forward import (
    DEFAULT_MAX_ITERATIONS,
    DEFAULT_NETWORK_TOLERANCE,
    DEFAULT_TOLERANCE,
    METHODS,
    FkStatus,
    method_tolerance,
    network_problem,
    solve_forward,
)
from fsp_ros.core.platform import load_platform
from fsp_ros.learning.network import FkNetwork

#: Largest leg residual (m) accepted from a network estimate alone (methods lm and bp).
#: Exit code of a failed solve (the dispatcher uses the same code for bad arguments).
FAILED = 2


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--legs", nargs=6, type=float, required=True, metavar=("L1", "L2", "L3", "L4", "L5", "L6"),
        help="measured geometric leg lengths (m)",
    )
    parser.add_argument(
        "--method", choices=METHODS, default="hybrid",
        help="hybrid: network guess (or home without --model) + Newton + damped fallback (default); "
        "newton: Newton-Raphson from home; lm / bp: the network of --model alone",
    )
    parser.add_argument("--model", help="trained network (.npz from `python -m fsp_ros train`)")
    parser.add_argument("--config", help="parameters YAML (default: the shipped config)")
    parser.add_argument(
        "--tolerance", type=float, default=None,
        help=f"largest leg residual accepted (m); default {DEFAULT_TOLERANCE:g} for hybrid/newton, "
        f"{DEFAULT_NETWORK_TOLERANCE:g} for lm/bp",
    )
    parser.add_argument(
        "--max-iterations", type=int, default=DEFAULT_MAX_ITERATIONS, help="Newton iterations"
    )
    parser.add_argument("--json", action="store_true", help="print JSON instead of text")


def run(args: argparse.Namespace) -> int:
    try:
        report = fk_report(args)
    except FspError as error:
        report = {"converged": False, "status": "ERROR", "reason": str(error)}
    if args.json:
        print(json.dumps(report, indent=2, allow_nan=False))
    elif report["converged"]:
        print(format_report(report))
    else:
        print(f"error: {report['status'].lower()}: {report['reason']}", file=sys.stderr)
    return 0 if report["converged"] else FAILED


def fk_report(args: argparse.Namespace) -> dict[str, Any]:
    """Solve one set of lengths; a plain-Python dict with the pose, flags and the reason."""
    lengths = np.asarray(args.legs, dtype=np.float64)
    bad = [i for i, value in enumerate(lengths) if not (math.isfinite(value) and value > 0)]
    if bad:
        raise LegLengthError(
            f"leg {bad[0] + 1} length {float(lengths[bad[0]])} is not a finite positive number of metres"
        )
    if args.max_iterations < 0:
        raise LegLengthError(f"--max-iterations must be >= 0, got {args.max_iterations}")
    platform = load_platform(args.config)
    network = FkNetwork.load(args.model, platform) if args.model else None
    problem = network_problem(args.method, None if network is None else network.method)
    if problem:
        hint = (
            f"{args.model} was trained with {network.method}" if network is not None else
            f"give --model FILE (make one with `python -m fsp_ros train --out FILE"
            f"{' --method bp' if args.method == 'bp' else ''}`)"
        )
        raise LegLengthError(f"{problem}: {hint}")
    default = method_tolerance(args.method, DEFAULT_TOLERANCE, DEFAULT_NETWORK_TOLERANCE)
    tolerance = default if args.tolerance is None else args.tolerance
    if not (math.isfinite(tolerance) and tolerance > 0):
        raise LegLengthError(f"--tolerance must be a finite positive length (m), got {tolerance!r}")
    solution = solve_forward(
        platform, lengths, method=args.method, network=network if args.method != "newton" else None,
        tolerance=tolerance, max_iterations=args.max_iterations,
    )
    pose = solution.poses[0]
    residual = float(solution.residual[0])
    return {
        "legs": lengths.tolist(),
        "method": args.method,
        "model": args.model,
        "pose": pose.tolist(),
        "position": pose[:3].tolist(),
        "rpy": pose[3:].tolist(),
        "quaternion_xyzw": solution.quaternions[0].tolist(),
        "converged": bool(solution.converged[0]),
        "status": FkStatus(int(solution.status[0])).name,
        "reason": solution.reason(0),
        "iterations": int(solution.iterations[0]),
        "residual": residual if math.isfinite(residual) else None,
        "tolerance": tolerance,
        "condition_number": float(solution.condition[0]) if math.isfinite(solution.condition[0]) else None,
    }


def format_report(report: dict[str, Any]) -> str:
    """Human-readable lines of :func:`fk_report`."""
    x, y, z = report["position"]
    roll, pitch, yaw = report["rpy"]
    kappa = report["condition_number"]
    residual = report["residual"]
    return "\n".join([
        f"position (m)      x {x:+.12f}  y {y:+.12f}  z {z:+.12f}",
        f"rpy (rad)         roll {roll:+.12f}  pitch {pitch:+.12f}  yaw {yaw:+.12f}",
        "quaternion xyzw   " + "  ".join(f"{q:+.12f}" for q in report["quaternion_xyzw"]),
        f"status            {report['status']}: {report['reason']}",
        (f"residual          {'inf' if residual is None else f'{residual:.3e}'} m "
        f"(tolerance {report['tolerance']:.1e} m), condition number "
        f"{'inf' if kappa is None else f'{kappa:.4g}'}, method {report['method']}"),
    ])
