"""The platform markers of a recorded run (MCAP bag) drawn as a 3-D picture, like a viewer shows them.

:func:`marker_arrays` reads ``/platform_markers`` from a bag written by
:class:`~fsp_ros.tools.bag.BagRecorder` (deserialized by rclpy); :func:`render` draws one array with
matplotlib 3-D: triangle lists as filled faces, line lists with their per-vertex colours, sphere
lists as points, arrows as segments with a head marker. Units: m in ``fsp_base``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection
from rclpy.serialization import deserialize_message
from visualization_msgs.msg import Marker, MarkerArray

from fsp_ros.core.errors import FspError
from fsp_ros.tools.report.plotting import new_figure, save_figure

TOPIC = "/platform_markers"


def marker_arrays(path: str | Path) -> list[tuple[float, MarkerArray]]:
    """(seconds since the first one, array) of every ``/platform_markers`` message in the bag."""
    found: list[tuple[int, MarkerArray]] = []
    with open(path, "rb") as stream:
        for _schema, _channel, message in make_reader(stream).iter_messages(topics=[TOPIC]):
            found.append((message.log_time, deserialize_message(message.data, MarkerArray)))
    if not found:
        raise FspError(f"{path} has no {TOPIC} messages")
    first = found[0][0]
    return [((log_time - first) * 1e-9, array) for log_time, array in found]


def _points(marker: Marker) -> np.ndarray:
    return np.array([[p.x, p.y, p.z] for p in marker.points]).reshape(-1, 3)


def _rgba(marker: Marker, index: int | None = None) -> tuple[float, float, float, float]:
    colour = marker.colors[index] if index is not None and marker.colors else marker.color
    return (colour.r, colour.g, colour.b, colour.a)


def render(array: MarkerArray, out: str | Path, title: str) -> None:
    """Draw ``array`` and write it as a PNG to ``out``."""
    figure = new_figure(6.4, 5.6)
    axes = figure.add_subplot(projection="3d")
    corners: list[np.ndarray] = []
    for marker in array.markers:
        if marker.action != Marker.ADD or not marker.points:
            continue
        points = _points(marker)
        corners.append(points)
        if marker.type == Marker.TRIANGLE_LIST:
            axes.add_collection3d(Poly3DCollection(points.reshape(-1, 3, 3), facecolors=[_rgba(marker)],
                                                   edgecolors="none"))
        elif marker.type == Marker.LINE_LIST:
            segments = points.reshape(-1, 2, 3)
            colours = [_rgba(marker, 2 * k) for k in range(len(segments))]
            width = 2.5 if marker.ns == "legs" else 1.5
            axes.add_collection3d(Line3DCollection(segments, colors=colours, linewidths=width))
        elif marker.type == Marker.SPHERE_LIST:
            axes.scatter(*points.T, color=[_rgba(marker)], s=12, depthshade=False)
        elif marker.type == Marker.ARROW:
            axes.add_collection3d(Line3DCollection([points[:2]], colors=[_rgba(marker)], linewidths=2.0))
            axes.scatter(*points[1], color=[_rgba(marker)], marker="^", s=18, depthshade=False)
    everything = np.vstack(corners)
    low, high = everything.min(axis=0), everything.max(axis=0)
    centre, half = 0.5 * (low + high), 0.5 * float(np.max(high - low)) * 1.05
    for setter, value in zip((axes.set_xlim, axes.set_ylim, axes.set_zlim), centre, strict=True):
        setter(value - half, value + half)
    axes.set_box_aspect((1.0, 1.0, 1.0))
    axes.view_init(elev=22.0, azim=35.0)
    axes.set_xlabel("x (m)")
    axes.set_ylabel("y (m)")
    axes.set_zlabel("z (m)")
    axes.set_title(title, fontsize=10)
    target = Path(out)
    target.parent.mkdir(parents=True, exist_ok=True)
    save_figure(figure, target.parent, target.name)
