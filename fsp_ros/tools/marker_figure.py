"""The platform markers of a recorded run (MCAP bag) drawn as a 3-D picture, like a viewer shows them.

:func:`marker_arrays` reads ``/platform_markers`` from a bag written by
:class:`~fsp_ros.tools.bag.BagRecorder` (deserialized by rclpy); :func:`render` draws one array with
matplotlib 3-D: triangle lists as filled faces, line lists with their per-vertex colours, sphere
lists as points, arrows as segments with a head marker. Units: m in ``fsp_base``.

A file that is not a readable bag (empty, truncated, damaged, not MCAP) or a message that does not
decode raises :class:`FspError` with the reason on one line; markers that cannot be drawn (points
not finite or beyond :data:`MAX_COORDINATE`, a point count that does not fit the marker type,
colours not finite) are skipped and counted, and an array with nothing left to draw is an error.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection
from rclpy.serialization import deserialize_message
from visualization_msgs.msg import Marker, MarkerArray

from fsp_ros.core.errors import FspError
from fsp_ros.tools.report.plotting import new_figure, save_figure

TOPIC = "/platform_markers"
#: Largest coordinate drawn (m): the platform is well under a metre across.
MAX_COORDINATE = 100.0
#: Smallest half-width of the drawn box (m), so that a single point still has a view around it.
MIN_HALF_WIDTH = 0.01
#: Points each marker type needs: a multiple of the first, at least the second.
_POINT_COUNTS = {Marker.TRIANGLE_LIST: (3, 3), Marker.LINE_LIST: (2, 2), Marker.SPHERE_LIST: (1, 1),
                 Marker.ARROW: (1, 2)}


def marker_arrays(path: str | Path) -> list[tuple[float, MarkerArray]]:
    """(seconds since the first one, array) of every ``/platform_markers`` message in the bag."""
    found: list[tuple[int, MarkerArray]] = []
    with open(path, "rb") as stream, _c_stderr_captured() as captured:
        try:
            for _schema, _channel, message in make_reader(stream, validate_crcs=True).iter_messages(topics=[TOPIC]):
                try:
                    array = deserialize_message(message.data, MarkerArray)
                except RuntimeError as error:  # rmw's RMWError; the reason went to the C library's stderr
                    raise FspError(f"{path}: {TOPIC} message {len(found) + 1} does not decode as a MarkerArray "
                                   f"({' '.join(captured().split())[:200] or error})") from error
                found.append((message.log_time, array))
        except FspError:
            raise
        except Exception as error:  # the reader and its decompressors raise many unrelated types on damaged input
            detail = " ".join(str(error).split())[:200]
            reason = f"{type(error).__name__}: {detail}" if detail else type(error).__name__
            raise FspError(f"{path} is not a readable MCAP bag ({reason})") from error
    if not found:
        raise FspError(f"{path} has no {TOPIC} messages")
    first = found[0][0]
    return [((log_time - first) * 1e-9, array) for log_time, array in found]


@contextlib.contextmanager
def _c_stderr_captured() -> Iterator[Callable[[], str]]:
    """Send what C code writes to stderr (file descriptor 2) to a file while the block runs; yields
    a function that returns what was written so far."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as sink:
        os.dup2(sink.fileno(), 2)

        def written() -> str:
            sink.seek(0)
            return sink.read(4096).decode("utf-8", errors="replace")

        try:
            yield written
        finally:
            os.dup2(saved, 2)
            os.close(saved)


def drawable(marker: Marker) -> bool:
    """Whether ``marker`` is an added marker of a drawn type whose points fit it, all finite and
    within :data:`MAX_COORDINATE`, with finite colours."""
    counts = _POINT_COUNTS.get(marker.type)
    if marker.action != Marker.ADD or counts is None:
        return False
    multiple, least = counts
    if len(marker.points) < least or len(marker.points) % multiple:
        return False
    points = _points(marker)
    colours = [_rgba(marker), *((c.r, c.g, c.b, c.a) for c in marker.colors)]
    return bool(np.all(np.abs(points) <= MAX_COORDINATE) and np.all(np.isfinite(colours)))


def _points(marker: Marker) -> np.ndarray:
    return np.array([[p.x, p.y, p.z] for p in marker.points]).reshape(-1, 3)


def _rgba(marker: Marker, index: int | None = None) -> tuple[float, float, float, float]:
    """The colour of point ``index`` (per-vertex colours when there is one per point), else the
    marker's, each channel clipped to [0, 1]."""
    per_vertex = index is not None and len(marker.colors) == len(marker.points)
    colour = marker.colors[index] if per_vertex else marker.color
    r, g, b, a = (min(max(float(value), 0.0), 1.0) for value in (colour.r, colour.g, colour.b, colour.a))
    return (r, g, b, a)


def render(array: MarkerArray, out: str | Path, title: str) -> int:
    """Draw ``array`` and write it as a PNG to ``out``; the number of markers skipped as not
    :func:`drawable` (:class:`FspError` when none is left)."""
    shown = [marker for marker in array.markers if drawable(marker)]
    skipped = len(array.markers) - len(shown)
    if not shown:
        raise FspError(f"the marker array has nothing to draw ({len(array.markers)} markers, none an added "
                       "marker with finite points that fit its type)")
    figure = new_figure(6.4, 5.6)
    axes = figure.add_subplot(projection="3d")
    corners: list[np.ndarray] = []
    for marker in shown:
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
    centre, half = 0.5 * (low + high), max(0.5 * float(np.max(high - low)) * 1.05, MIN_HALF_WIDTH)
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
    return skipped
