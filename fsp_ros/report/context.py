"""Inputs shared by every report step: the platform, the output directory and the sizes to use."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fsp_ros.dataset import Workspace
from fsp_ros.platform import Platform


@dataclass(frozen=True)
class ReportSettings:
    """Grid sizes, sample counts and epochs: the full report and a quick one differ only here."""

    manipulability_grid: int  # points per axis of the Fig 12 x-y grid
    time_step: float  # s, sampling of the 0-3 s disturbance runs
    ellipsoid_mesh: int  # points per angle of the drawn ellipsoid surfaces


FULL = ReportSettings(manipulability_grid=161, time_step=1e-3, ellipsoid_mesh=40)
QUICK = ReportSettings(manipulability_grid=41, time_step=1e-2, ellipsoid_mesh=24)


@dataclass
class ReportContext:
    """Everything a step reads; ``cache`` holds results several steps share (trained networks)."""

    platform: Platform
    parameters: dict[str, Any]  # flat dotted parameters of the configuration file
    workspaces: dict[str, Workspace]
    config_path: Path
    out_dir: Path
    quick: bool
    seed: int
    settings: ReportSettings
    cache: dict[str, Any] = field(default_factory=dict)
