"""Geometry of the live-platform picture (numpy only): plates, legs, frames and force arrows.

Everything is in ``fsp_base`` (m). The platform is drawn at a pose ``(p, R)``, normally the
estimated one: leg ``i`` runs from the base hinge ``a_i`` to the platform hinge ``p + R b_i``;
plates are fans of triangles over their hinges ordered by angle; a frame is three axis segments
(x, y, z) of a given length; the force arrow of leg ``i`` starts at its platform hinge and points
along the leg's unit vector ``u_i`` (from base to platform) for a compression ``f_i > 0``, with
length ``|f_i| · force_scale``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from fsp_ros.core.monitor import Level
from fsp_ros.core.platform import Platform
from fsp_ros.core.rotations import FloatArray

#: RGBA (0..1) of each leg level; a leg with no level known is drawn as :data:`UNKNOWN_COLOUR`.
LEVEL_COLOURS: dict[Level, tuple[float, float, float, float]] = {
    Level.OK: (0.1, 0.8, 0.2, 1.0),
    Level.WARN: (1.0, 0.7, 0.0, 1.0),
    Level.ERROR: (0.9, 0.1, 0.1, 1.0),
    Level.STALE: (0.5, 0.5, 0.5, 1.0),
}
UNKNOWN_COLOUR = (0.3, 0.5, 0.9, 1.0)


@dataclass(frozen=True)
class PlatformScene:
    """The drawn platform at one pose (fsp_base, m)."""

    base_hinges: FloatArray  # (6, 3) a_i
    platform_hinges: FloatArray  # (6, 3) p + R b_i
    legs: FloatArray  # (6, 2, 3) start a_i, end p + R b_i
    base_triangles: FloatArray  # (6, 3, 3) fan over the base hinges
    platform_triangles: FloatArray  # (6, 3, 3) fan over the platform hinges
    force_arrows: FloatArray  # (6, 2, 3) start at the platform hinge, end along u_i f_i force_scale


def fan_triangles(points: ArrayLike) -> FloatArray:
    """Triangles ``(n, 3, 3)`` covering the polygon of ``points`` (n, 3) ordered by angle about
    their centroid (the plane's normal taken as the z axis of the points' frame)."""
    vertices = np.asarray(points, dtype=np.float64)
    centre = vertices.mean(axis=0)
    offsets = vertices - centre
    order = np.argsort(np.arctan2(offsets[:, 1], offsets[:, 0]))
    ring = vertices[order]
    following = np.roll(ring, -1, axis=0)
    return np.stack([np.broadcast_to(centre, ring.shape), ring, following], axis=1)


def frame_axes(position: ArrayLike, rotation: ArrayLike, length: float) -> FloatArray:
    """Segments ``(3, 2, 3)`` of the x, y, z axes of the frame ``(p, R)``, each ``length`` m long."""
    origin = np.asarray(position, dtype=np.float64)
    axes = np.asarray(rotation, dtype=np.float64).T * length  # rows: R e_x, R e_y, R e_z
    return np.stack([np.broadcast_to(origin, (3, 3)), origin + axes], axis=1)


def platform_scene(
    platform: Platform, position: ArrayLike, rotation: ArrayLike, forces: ArrayLike | None, force_scale: float
) -> PlatformScene:
    """The platform drawn at pose ``(p, R)`` with arrows of the axial ``forces`` (N, or None: none)."""
    p = np.asarray(position, dtype=np.float64)
    matrix = np.asarray(rotation, dtype=np.float64)
    moving = p + platform.platform_hinges @ matrix.T
    legs = np.stack([platform.base_hinges, moving], axis=1)
    vectors = moving - platform.base_hinges
    units = vectors / np.linalg.norm(vectors, axis=1, keepdims=True)
    magnitudes = np.zeros(6) if forces is None else np.asarray(forces, dtype=np.float64)
    arrows = np.stack([moving, moving + units * (magnitudes * force_scale)[:, None]], axis=1)
    # The platform's fan is built in its own frame (where the hinges lie in a plane) and moved.
    local = fan_triangles(platform.platform_hinges)
    return PlatformScene(
        base_hinges=np.array(platform.base_hinges),
        platform_hinges=moving,
        legs=legs,
        base_triangles=fan_triangles(platform.base_hinges),
        platform_triangles=p + local @ matrix.T,
        force_arrows=arrows,
    )


def leg_colours(levels: dict[int, Level]) -> list[tuple[float, float, float, float]]:
    """RGBA of legs 1..6 from their levels (missing legs :data:`UNKNOWN_COLOUR`)."""
    return [LEVEL_COLOURS[levels[leg]] if leg in levels else UNKNOWN_COLOUR for leg in range(1, 7)]
