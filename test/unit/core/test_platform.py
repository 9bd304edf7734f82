"""Loading and validating the platform description."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from fsp_ros.core.errors import ConfigError
from fsp_ros.core.platform import (
    PLATFORM_PARAMETERS,
    Platform,
    default_config_path,
    hinges_from_radii,
    load_parameters_file,
    load_platform,
)


def test_shipped_config_loads_with_every_key(platform: Platform) -> None:
    flat = load_parameters_file(default_config_path())
    assert set(PLATFORM_PARAMETERS) <= set(flat)
    assert platform.base_hinges.shape == (6, 3)
    assert platform.home_height == pytest.approx(0.270)
    assert platform.mass == 50.0 and platform.gravity == 9.8


def test_parameters_round_trip(platform: Platform) -> None:
    again = Platform.from_parameters(platform.to_parameters())
    np.testing.assert_array_equal(again.base_hinges, platform.base_hinges)
    assert again.digest == platform.digest


def test_arrays_are_read_only(platform: Platform) -> None:
    with pytest.raises(ValueError, match="read-only"):
        platform.base_hinges[0, 0] = 1.0


def test_derived_limits_are_computed_not_typed(platform: Platform) -> None:
    stiffness = platform.elastic_modulus * platform.area / platform.thickness
    assert platform.stiffness == pytest.approx(stiffness)
    assert platform.max_force == pytest.approx(
        stiffness * platform.layers * platform.d33 * platform.max_voltage
    )
    assert platform.max_force == pytest.approx(169.65, rel=1e-9)  # the paper's F_max


def test_shipped_hinges_are_the_documented_radii_and_angles(platform: Platform) -> None:
    base, top = hinges_from_radii(0.150, 0.100, np.deg2rad(8.0), np.deg2rad(11.75))
    np.testing.assert_allclose(platform.base_hinges, base, atol=1e-9)
    np.testing.assert_allclose(platform.platform_hinges, top, atol=1e-9)


def test_digest_changes_with_geometry(platform: Platform) -> None:
    moved = platform.replace(home_height=0.271)
    assert moved.digest != platform.digest
    assert platform.replace(mass=20.0).digest == platform.digest  # load does not change the geometry


def _parameters(platform: Platform, **changes: Any) -> dict[str, Any]:
    flat = platform.to_parameters()
    flat.update(changes)
    return flat


@pytest.mark.parametrize(
    ("name", "value", "message"),
    [
        ("pzt.area", -1e-5, "pzt.area must be > 0"),
        ("pzt.elastic_modulus", 0.0, "pzt.elastic_modulus must be > 0"),
        ("pzt.thickness", float("nan"), "pzt.thickness must be finite"),
        ("pzt.d33", "big", "pzt.d33 must be a number"),
        ("pzt.layers", 0, "pzt.layers must be > 0"),
        ("pzt.layers", 1.5, "pzt.layers must be an integer"),
        ("pzt.max_voltage", -10.0, "pzt.max_voltage must exceed pzt.min_voltage"),
        ("load.mass", -1.0, "load.mass must be >= 0"),
        ("load.com", [0.0, 0.0], "load.com must have 3 values"),
        ("geometry.home_height", True, "geometry.home_height must be a number"),
        ("geometry.base_hinges", [0.0] * 17, "geometry.base_hinges must have 18 values"),
        ("geometry.platform_hinges", "0 0 0", "geometry.platform_hinges must be a list"),
        ("leg.max_length", 0.1, "leg.max_length must exceed leg.min_length"),
        ("leg.max_length", 0.25, "outside the stroke"),
    ],
)
def test_invalid_values_name_the_field_and_value(
    platform: Platform, name: str, value: Any, message: str
) -> None:
    with pytest.raises(ConfigError, match=message) as raised:
        Platform.from_parameters(_parameters(platform, **{name: value}))
    assert name.rsplit(".", maxsplit=1)[-1] in str(raised.value) or "leg" in str(raised.value)


def test_coincident_hinges_are_rejected(platform: Platform) -> None:
    hinges = platform.base_hinges.copy()
    hinges[1] = hinges[0]
    with pytest.raises(ConfigError, match="hinges 1 and 2 coincide"):
        platform.replace(base_hinges=hinges)


def test_degenerate_jacobian_is_rejected(platform: Platform) -> None:
    # Platform hinges equal to the base hinges: all legs vertical, no resistance to yaw or sway.
    flat = platform.base_hinges.copy()
    with pytest.raises(ConfigError, match="degenerate"):
        platform.replace(platform_hinges=flat)


def test_missing_parameter_is_named(platform: Platform) -> None:
    flat = platform.to_parameters()
    del flat["pzt.d33"]
    with pytest.raises(ConfigError, match="missing parameter.*pzt.d33"):
        Platform.from_parameters(flat)


def test_yaml_errors_are_config_errors(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read"):
        load_platform(tmp_path / "absent.yaml")
    broken = tmp_path / "broken.yaml"
    broken.write_text("/**: [unclosed\n")
    with pytest.raises(ConfigError, match="not valid YAML") as raised:
        load_platform(broken)
    assert "\n" not in str(raised.value)  # the CLI prints errors as one line
    wrong = tmp_path / "wrong.yaml"
    wrong.write_text(yaml.safe_dump({"ik_node": {"ros__parameters": {}}}))
    with pytest.raises(ConfigError, match="no '/\\*\\*' section"):
        load_platform(wrong)


def test_nested_yaml_flattens_like_rclpy(tmp_path: Path, platform: Platform) -> None:
    nested: dict[str, Any] = {}
    for name, value in platform.to_parameters().items():
        group, key = name.split(".")
        nested.setdefault(group, {})[key] = value
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": nested}}))
    assert load_platform(path).digest == platform.digest
