"""``python -m fsp_ros markers`` on bad bags: one line on stderr and exit code 2, never a traceback;
markers that cannot be drawn are skipped and counted."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest
from geometry_msgs.msg import Point
from mcap.writer import CompressionType, Writer
from rclpy.serialization import serialize_message
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from fsp_ros.tools.bag import message_definition
from fsp_ros.tools.cli import main

TOPIC = "/platform_markers"


def marker(kind: int, points: list[tuple[float, float, float]], colours: int = 0, action: int = Marker.ADD,
           colour: ColorRGBA | None = None) -> Marker:
    result = Marker(type=kind, action=action, ns="legs", color=colour or ColorRGBA(r=1.0, a=1.0))
    result.points = [Point(x=float(x), y=float(y), z=float(z)) for x, y, z in points]
    result.colors = [ColorRGBA(g=1.0, a=1.0)] * colours
    return result


LEGS = marker(Marker.LINE_LIST, [(0.0, 0.0, 0.0), (0.1, 0.1, 0.3)] * 6, colours=12)
HINGES = marker(Marker.SPHERE_LIST, [(0.1, 0.0, 0.3), (0.0, 0.1, 0.3)])


def write_bag(path: Path, messages: list[bytes], compression: CompressionType = CompressionType.ZSTD) -> Path:
    """An MCAP bag with ``messages`` (serialized) on /platform_markers, 0.1 s apart."""
    with path.open("wb") as stream:
        writer = Writer(stream, compression=compression)
        writer.start()
        schema = writer.register_schema(name="visualization_msgs/msg/MarkerArray", encoding="ros2msg",
                                        data=message_definition("visualization_msgs/msg/MarkerArray").encode())
        channel = writer.register_channel(topic=TOPIC, message_encoding="cdr", schema_id=schema)
        for index, data in enumerate(messages):
            writer.add_message(channel_id=channel, log_time=index * 10**8, publish_time=index * 10**8, data=data)
        writer.finish()
    return path


def arrays_bag(path: Path, *arrays: MarkerArray) -> Path:
    return write_bag(path, [serialize_message(array) for array in arrays])


def good_bag(path: Path, compression: CompressionType = CompressionType.ZSTD) -> Path:
    return write_bag(path, [serialize_message(MarkerArray(markers=[LEGS, HINGES]))] * 5, compression)


def cut(fraction: float, compression: CompressionType = CompressionType.ZSTD) -> Callable[[Path], Path]:
    def make(path: Path) -> Path:
        data = good_bag(path, compression).read_bytes()
        path.write_bytes(data[: int(len(data) * fraction)])
        return path
    return make


def one(*markers: Marker) -> Callable[[Path], Path]:
    return lambda path: arrays_bag(path, MarkerArray(markers=list(markers)))


BAD_BAGS: dict[str, tuple[Callable[[Path], Path], str]] = {
    "empty": (lambda p: (p.write_bytes(b""), p)[1], "not a readable MCAP bag"),
    "not_mcap_text": (lambda p: (p.write_text("not a bag\n" * 100), p)[1], "not a readable MCAP bag"),
    "not_mcap_png": (lambda p: (p.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(64)), p)[1], "not a readable MCAP bag"),
    "magic_only": (cut(0.001), "not a readable MCAP bag"),
    "truncated_half": (cut(0.5), "not a readable MCAP bag"),
    "truncated_end": (cut(0.99), "not a readable MCAP bag"),
    "truncated_uncompressed": (cut(0.66, CompressionType.NONE), "not a readable MCAP bag"),
    "undecodable": (lambda p: write_bag(p, [b"\x00\x01\x02garbage" * 3]), "does not decode as a MarkerArray"),
    "no_markers_topic": (lambda p: write_bag(p, []), f"has no {TOPIC} messages"),
    "empty_array": (one(), "nothing to draw"),
    "nan_points": (one(marker(Marker.LINE_LIST, [(math.nan, 0, 0), (0, 0, 0.3)], 2)), "nothing to draw"),
    "inf_points": (one(marker(Marker.SPHERE_LIST, [(math.inf, 0, 0)])), "nothing to draw"),
    "huge_points": (one(marker(Marker.SPHERE_LIST, [(1e308, 0, 0), (-1e308, 0, 0.3)])), "nothing to draw"),
    "odd_line_list": (one(marker(Marker.LINE_LIST, [(0, 0, 0), (0, 0, 0.3), (0.1, 0, 0)], 3)), "nothing to draw"),
    "triangle_of_four": (one(marker(Marker.TRIANGLE_LIST, [(0, 0, 0), (0, 0.1, 0.3), (0.1, 0, 0), (0.2, 0.2, 0.2)])),
                         "nothing to draw"),
    "arrow_of_one_point": (one(marker(Marker.ARROW, [(0, 0, 0)])), "nothing to draw"),
    "nan_colour": (one(marker(Marker.SPHERE_LIST, [(0, 0, 0.3)], colour=ColorRGBA(r=math.nan, a=1.0))),
                   "nothing to draw"),
    "deleted_only": (one(marker(Marker.SPHERE_LIST, [(0, 0, 0.3)], action=Marker.DELETE)), "nothing to draw"),
    "unknown_type": (one(marker(Marker.TEXT_VIEW_FACING, [(0, 0, 0.3)])), "nothing to draw"),
}


@dataclass
class Result:
    returncode: int
    stdout: str
    stderr: str


@pytest.fixture
def run_markers(capfd: pytest.CaptureFixture[str]) -> Callable[..., Result]:
    """``python -m fsp_ros markers ARGS`` in this process; stdout and stderr as file descriptors 1 and 2
    received them (what rmw's C code writes included). One process runs the whole command line in
    test_bag_recording; here the bad bags only."""
    def run(*args: str) -> Result:
        code = main(["markers", *args])
        captured = capfd.readouterr()
        return Result(code, captured.out, captured.err)
    return run


@pytest.mark.parametrize("case", sorted(BAD_BAGS))
def test_a_bad_bag_is_one_line_and_exit_2(tmp_path: Path, case: str, run_markers) -> None:
    make, reason = BAD_BAGS[case]
    bag = make(tmp_path / f"{case}.mcap")
    result = run_markers(str(bag), "--out", str(tmp_path / "m.png"))
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr and len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert reason in result.stderr, result.stderr
    assert not (tmp_path / "m.png").exists()


def test_a_non_finite_time_is_refused(tmp_path: Path, run_markers) -> None:
    result = run_markers(str(good_bag(tmp_path / "good.mcap")), "--time", "nan", "--out", str(tmp_path / "m.png"))
    assert result.returncode == 2 and "--time must be a finite" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize(
    ("markers", "skipped"),
    [
        ([LEGS, HINGES], 0),
        ([LEGS, marker(Marker.SPHERE_LIST, [(math.nan, 0, 0)]), marker(Marker.LINE_LIST, [(0, 0, 0)])], 2),
        ([marker(Marker.SPHERE_LIST, [(0.0, 0.0, 0.3)])], 0),  # one point: a box of its own
        ([marker(Marker.LINE_LIST, [(0, 0, 0), (0, 0, 0.3)] * 3, colours=1)], 0),  # colours not one per point
    ],
)
def test_drawable_markers_are_drawn_and_the_others_counted(tmp_path: Path, markers: list[Marker], skipped: int,
                                                          run_markers) -> None:
    bag = arrays_bag(tmp_path / "run.mcap", MarkerArray(markers=markers))
    result = run_markers(str(bag), "--out", str(tmp_path / "m.png"))
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "m.png").stat().st_size > 1000
    assert (f"{skipped} markers not drawable, skipped" in result.stdout) == (skipped > 0), result.stdout
    assert "Warning" not in result.stderr, result.stderr
