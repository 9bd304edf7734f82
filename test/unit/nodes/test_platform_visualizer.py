"""platform_visualizer without DDS: the monitor's per-leg statuses it reads, the shipped RViz view."""

from __future__ import annotations

import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

from fsp_ros.core.monitor import Level
from fsp_ros.core.platform import default_config_path, load_parameters_file
from fsp_ros.nodes.platform_visualizer import NAMESPACES, leg_levels


def _status(name: str, level: int) -> DiagnosticStatus:
    return DiagnosticStatus(level=bytes([level]), name=name)


def test_leg_levels_are_read_from_the_named_monitor_only() -> None:
    array = DiagnosticArray(status=[
        _status("/saturation_monitor", 0), _status("/saturation_monitor: legs", 2),
        _status("/saturation_monitor: leg_1", 0), _status("/saturation_monitor: leg_4", 1),
        _status("/saturation_monitor: leg_6", 3), _status("/other/saturation_monitor: leg_2", 2),
        _status("/saturation_monitor: leg_7", 2), _status("/saturation_monitor: leg_x", 2),
        _status("/saturation_monitor: leg_5", 9),
    ])
    assert leg_levels(array, "/saturation_monitor") == {1: Level.OK, 4: Level.WARN, 6: Level.STALE}
    assert leg_levels(array, "/other/saturation_monitor") == {2: Level.ERROR}


def test_the_shipped_rviz_view_shows_the_markers_in_the_visualizer_frame() -> None:
    view = yaml.safe_load((default_config_path().parent / "fsp_platform.rviz").read_text())
    manager = view["Visualization Manager"]
    frame = load_parameters_file(default_config_path(), "/**/platform_visualizer")["frame_id"]
    assert manager["Global Options"]["Fixed Frame"] == frame == "fsp_base"
    [markers] = [d for d in manager["Displays"] if d["Class"] == "rviz_default_plugins/MarkerArray"]
    assert markers["Topic"]["Value"] == "/platform_markers" and markers["Enabled"]
    assert set(markers["Namespaces"]) == set(NAMESPACES)
