"""Inputs shared by every report step: the platform, the output directory and the sizes to use."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fsp_ros.core.platform import Platform
from fsp_ros.learning.dataset import Workspace


@dataclass(frozen=True)
class ReportSettings:
    """Grid sizes, sample counts and epochs: the full report and a quick one differ only here."""

    manipulability_grid: int  # points per axis of the Fig 12 x-y grid
    time_step: float  # s, sampling of the 0-3 s disturbance runs
    ellipsoid_mesh: int  # points per angle of the drawn ellipsoid surfaces
    samples: int  # poses of the shared nominal data set (split 7:1:2)
    epochs: int  # training epoch cap of every network
    heatmap_grid: int  # points per axis of the x-y error heatmaps
    trap_candidates: int  # random Newton starts searched for a matrix-trap case (Fig 18)
    timing_poses: int  # poses of the batched timing of Table 6
    timing_repeats: int  # repeats whose median Table 6 reports
    timing_single_calls: int  # single-pose solves per repeat in Table 6
    seeds: int  # training seeds of every network study (seed, seed + 1, ...)
    noise_poses: int  # poses of the sensor-noise study


FULL = ReportSettings(
    manipulability_grid=161, time_step=1e-3, ellipsoid_mesh=40, samples=2000, epochs=1000,
    heatmap_grid=41, trap_candidates=2000, timing_poses=2000, timing_repeats=7, timing_single_calls=200,
    seeds=5, noise_poses=200,
)
QUICK = ReportSettings(
    manipulability_grid=41, time_step=1e-2, ellipsoid_mesh=24, samples=2000, epochs=40,
    heatmap_grid=21, trap_candidates=500, timing_poses=200, timing_repeats=3, timing_single_calls=20,
    seeds=2, noise_poses=100,
)


@dataclass
class ReportContext:
    """Everything a step reads; ``cache`` holds results several steps share (trained networks)."""

    platform: Platform
    workspaces: dict[str, Workspace]
    config_path: Path
    out_dir: Path
    quick: bool
    seed: int
    settings: ReportSettings
    goal: float | None  # training-MSE goal of the paper-reproduction networks (normalised units); None: off
    max_condition: float  # ik_node's max_condition_number: poses above it are rejected as near-singular
    cache: dict[Any, Any] = field(default_factory=dict)

    @property
    def seeds(self) -> list[int]:
        """The training seeds of every network study: seed, seed + 1, ... (settings.seeds of them)."""
        return [self.seed + index for index in range(self.settings.seeds)]
