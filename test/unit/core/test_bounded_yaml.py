"""Bounded YAML: aliases, anchors, size, node count and depth refused before anything is expanded,
for a platform description, a parameters file and the CLI's ``--config``."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from fsp_ros.core.bounded_yaml import YamlLimits, load_bounded
from fsp_ros.core.description import DESCRIPTION_LIMITS, Description
from fsp_ros.core.errors import ConfigError
from fsp_ros.core.platform import PARAMETERS_FILE_LIMITS, default_config_path, load_parameters_file


def alias_bomb(levels: int, width: int) -> str:
    """A flow sequence of nested aliases, ``width`` ** ``levels`` numbers once expanded:
    ``[&b0 [0.1], &b1 [*b0, *b0, ...], ..., *b<levels>]``."""
    items = ["&b0 [0.1]"]
    items += [f"&b{level} [{', '.join([f'*b{level - 1}'] * width)}]" for level in range(1, levels + 1)]
    return f"[{', '.join(items)}, *b{levels}]"


def description_with(platform, hinges_text: str) -> str:
    """The description text of ``platform`` with the value of its base hinges replaced."""
    lines = Description.of(platform).text.splitlines()
    edited = [
        f"{line.split(':', 1)[0]}: {hinges_text}" if line.strip().startswith("base_hinges:") else line
        for line in lines
    ]
    assert edited != lines
    return "\n".join(edited) + "\n"


def parameters_file_with(tmp_path: Path, mass_text: str) -> Path:
    """The shipped parameters file with the value of ``load.mass`` in ``/**`` replaced."""
    lines = default_config_path().read_text(encoding="utf-8").splitlines()
    edited = [f"{line.split(':', 1)[0]}: {mass_text}" if line.strip().startswith("mass:") else line for line in lines]
    assert edited != lines
    path = tmp_path / "params.yaml"
    path.write_text("\n".join(edited) + "\n", encoding="utf-8")
    return path


def flat_list(count: int) -> str:
    return "[" + ", ".join(["0.1"] * count) + "]"


def nested_list(depth: int) -> str:
    return "[" * depth + "0.1" + "]" * depth


def test_the_shipped_texts_are_well_within_the_limits(platform) -> None:
    assert Description.parse(Description.of(platform).text).platform.to_parameters() == platform.to_parameters()
    assert load_parameters_file(default_config_path())["load.mass"] == platform.mass
    assert len(Description.of(platform).text) * 10 < DESCRIPTION_LIMITS.max_bytes
    assert len(default_config_path().read_bytes()) * 5 < PARAMETERS_FILE_LIMITS.max_bytes


@pytest.mark.parametrize(("levels", "width"), [(3, 3), (8, 10)])
def test_a_description_of_nested_aliases_is_refused_before_expansion(platform, levels: int, width: int) -> None:
    """The 8 levels of ten: 10^8 numbers once expanded, under 1 kB of text."""
    text = description_with(platform, alias_bomb(levels, width))
    assert len(text.encode()) < 2000
    with pytest.raises(ConfigError, match=r"platform description is not valid YAML: anchors \(&name\) are not accepted"):
        Description.parse(text)


@pytest.mark.parametrize(
    ("value", "reason"),
    [
        ("*undefined", "aliases"),  # an alias without an anchor
        ("&only [0.1]", "anchors"),  # an anchor that nothing refers to
        (flat_list(120_000), "larger than 16384 bytes"),  # 600 kB
        (flat_list(1000), "more than 512 nodes"),  # 5 kB: within the size, not the node count
        (nested_list(9), "nested deeper than 8 levels"),
        (nested_list(5000), "nested deeper than 8 levels"),  # 10 kB of brackets
    ],
)
def test_a_description_beyond_the_limits_is_refused_with_the_reason(platform, value: str, reason: str) -> None:
    with pytest.raises(ConfigError, match=reason) as raised:
        Description.parse(description_with(platform, value))
    assert "\n" not in str(raised.value)


def test_a_plain_megabyte_list_is_refused_by_its_size_alone() -> None:
    text = flat_list(200_000)
    assert len(text) > 1 << 19
    with pytest.raises(ConfigError, match="larger than"):
        Description.parse(text)


@pytest.mark.parametrize(
    ("value", "reason"),
    [
        (alias_bomb(3, 3), "anchors"),
        (alias_bomb(8, 10), "anchors"),
        ("&mass 50.0", "anchors"),
        ("*mass", "aliases"),
        (flat_list(5000), "more than 4000 nodes"),
        (nested_list(40), "nested deeper than 32 levels"),
        (flat_list(20_000), "larger than 65536 bytes"),
    ],
)
def test_a_parameters_file_beyond_the_limits_is_refused_with_the_reason(tmp_path, value: str, reason: str) -> None:
    path = parameters_file_with(tmp_path, value)
    with pytest.raises(ConfigError, match=reason) as raised:
        load_parameters_file(path)
    assert str(path) in str(raised.value) and "\n" not in str(raised.value)


def test_a_merge_key_with_an_alias_is_refused(tmp_path) -> None:
    """``<<: *defaults``, the YAML way to share a section, needs an anchor: refused too."""
    path = tmp_path / "params.yaml"
    path.write_text("/**: &shared\n  ros__parameters: {a: 1.0}\n/**/fk_node:\n  <<: *shared\n")
    with pytest.raises(ConfigError, match="anchors"):
        load_parameters_file(path)


def test_the_limits_count_nodes_and_depth_as_documented() -> None:
    limits = YamlLimits(max_bytes=1000, max_nodes=7, max_depth=3)
    assert load_bounded("{a: [1, 2], b: 3}", limits, "text") == {"a": [1, 2], "b": 3}  # 7 nodes, depth 3
    with pytest.raises(ConfigError, match="more than 7 nodes"):
        load_bounded("{a: [1, 2], b: 3, c: 4}", limits, "text")
    with pytest.raises(ConfigError, match="nested deeper than 3 levels"):
        load_bounded("{a: [[1]]}", limits, "text")
    with pytest.raises(ConfigError, match="larger than 1000 bytes"):
        load_bounded("é" * 501, limits, "text")  # 1002 bytes of UTF-8 in 501 characters


@pytest.mark.parametrize("value", [alias_bomb(8, 10), flat_list(20_000)])
def test_the_cli_config_of_an_alias_bomb_or_a_long_list_is_one_line_and_exit_2(tmp_path, value: str) -> None:
    path = parameters_file_with(tmp_path, value)
    result = subprocess.run(
        [sys.executable, "-m", "fsp_ros", "ik", "--pose", "0", "0", "0.27", "0", "0", "0", "--config", str(path)],
        capture_output=True, text=True, timeout=120, check=False,
    )
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert str(path) in result.stderr
