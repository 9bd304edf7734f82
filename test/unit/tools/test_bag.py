"""Schemas of the MCAP bags: the installed .msg definitions with their dependencies, as another
parser (rosbags) reads them, compared with the generated Python classes."""

from __future__ import annotations

from pathlib import Path

import pytest
from rosbags.typesys import get_types_from_msg

from fsp_ros.core.errors import FspError
from fsp_ros.tools.bag import SEPARATOR, field_types, message_class, message_definition

#: Every type on the suite's topics (the recorder handles any, these are what a run holds).
TYPES = (
    "geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/WrenchStamped", "sensor_msgs/msg/JointState",
    "std_msgs/msg/Float64MultiArray", "std_msgs/msg/String", "diagnostic_msgs/msg/DiagnosticArray",
    "visualization_msgs/msg/MarkerArray", "rcl_interfaces/msg/Log", "rcl_interfaces/msg/ParameterEvent",
)


def _generated_fields(type_name: str) -> list[str]:
    return list(message_class(type_name).get_fields_and_field_types())


@pytest.mark.parametrize("type_name", TYPES)
def test_every_type_of_a_schema_has_the_fields_of_its_generated_class(type_name) -> None:
    parsed = get_types_from_msg(message_definition(type_name), type_name)
    assert type_name in parsed
    for name, (_constants, fields) in parsed.items():
        assert [field for field, _ in fields] == _generated_fields(name), name


def test_dependencies_appear_once_each_after_the_top_definition() -> None:
    text = message_definition("visualization_msgs/msg/MarkerArray")
    headers = [line for line in text.splitlines() if line.startswith("MSG: ")]
    assert len(headers) == len(set(headers))
    assert {"MSG: visualization_msgs/Marker", "MSG: std_msgs/Header", "MSG: builtin_interfaces/Time",
            "MSG: geometry_msgs/Point", "MSG: std_msgs/ColorRGBA", "MSG: builtin_interfaces/Duration",
            "MSG: sensor_msgs/CompressedImage", "MSG: visualization_msgs/UVCoordinate"} <= set(headers)
    assert text.count(SEPARATOR) == len(headers)
    assert not text.startswith(SEPARATOR)


def test_field_types_of_arrays_bounds_constants_and_local_names() -> None:
    text = "\n".join([
        "# a comment: Pose pose", "int32 COUNT=3", "string<=5 NAME=\"ab\"", "Header header", "Point[] points",
        "geometry_msgs/Vector3[3] axes", "KeyValue[<=4] values  # trailing comment", "float64[] data", "string<=10 label",
        "", "builtin_interfaces/msg/Time stamp",
    ])
    assert field_types(text, "diagnostic_msgs") == [
        ("std_msgs", "Header"), ("diagnostic_msgs", "Point"), ("geometry_msgs", "Vector3"),
        ("diagnostic_msgs", "KeyValue"), ("builtin_interfaces", "Time"),
    ]


def test_a_type_with_no_installed_definition_is_reported(tmp_path: Path) -> None:
    with pytest.raises(FspError, match="no definition of geometry_msgs/msg/PoseStamped"):
        message_definition("geometry_msgs/msg/PoseStamped", prefixes=[tmp_path])
