"""The load the measured PZT compression implies: external wrench, payload mass and centre of mass."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fsp_ros.core.platform import Platform
from fsp_ros.core.rotations import FloatArray


@dataclass(frozen=True)
class LoadEstimate:
    """The external wrench the measured compression implies, and the payload it means."""

    wrench: FloatArray  # (6,) gravity included, fsp_base axes, about the platform origin, N / N·m
    mass: float  # kg, -ŵ_z / g
    com_offset: FloatArray  # (2,) horizontal CoM offset from the platform origin, fsp_base x, y, m


def estimate_load(platform: Platform, jacobian: FloatArray, commanded: FloatArray, measured: FloatArray) -> LoadEstimate:
    """Load from the measured compression ``f̂ = k (L - ℓ_m)``: ``ŵ = -Jᵀ f̂``, mass and CoM offset."""
    forces = platform.stiffness * (np.asarray(commanded, dtype=np.float64) - np.asarray(measured, dtype=np.float64))
    wrench = np.asarray(-(jacobian.T @ forces), dtype=np.float64)
    return load_of_wrench(platform, wrench)


def load_of_wrench(platform: Platform, wrench: FloatArray) -> LoadEstimate:
    """Mass and horizontal CoM offset of a wrench taken as weight: ``M = (R c) × (0, 0, -m g)``."""
    weight = -float(wrench[2])
    mass = weight / platform.gravity
    if weight == 0.0:
        return LoadEstimate(wrench, mass, np.full(2, np.nan))
    return LoadEstimate(wrench, mass, np.array([wrench[4] / weight, -wrench[3] / weight]))
