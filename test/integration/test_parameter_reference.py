"""doc/parameters.md is what the generator makes of the nodes' specs, and it lists every parameter.

Integration tier: the generator imports the node modules, which import rclpy (no DDS is used).
"""

from __future__ import annotations

import re
from pathlib import Path

from fsp_ros.nodes import NODE_EXECUTABLES
from fsp_ros.nodes.node import COMMON_SPECS, node_specs
from fsp_ros.tools.parameter_reference import COLUMNS, REFERENCE_PATH, declared_specs, reference

REPOSITORY = Path(__file__).resolve().parents[2]
COMMON_SECTION = "Every node"
SHARED_SECTION = "Declared by several nodes"


def sections(text: str) -> dict[str, list[list[str]]]:
    """The table rows (cells, stripped) under each ``## `` heading of the reference."""
    found: dict[str, list[list[str]]] = {}
    current = ""
    for line in text.splitlines():
        if line.startswith("## "):
            current = line[3:].strip()
            found[current] = []
        elif line.startswith("| `") and current:
            cells = [cell.strip() for cell in re.split(r"(?<!\\)\|", line)[1:-1]]
            found[current].append(cells)
    return found


def test_the_committed_reference_is_what_the_specs_generate() -> None:
    committed = (REPOSITORY / REFERENCE_PATH).read_text(encoding="utf-8")
    assert committed == reference(), f"{REFERENCE_PATH} is stale: run `make docs` and commit it"


def test_every_parameter_of_every_node_is_listed_once_for_it() -> None:
    tables = sections(reference())
    common = [row[0].strip("`") for row in tables[COMMON_SECTION]]
    assert common == [spec.name for spec in COMMON_SPECS]
    for node, specs in declared_specs().items():
        own = [row[0].strip("`") for row in tables[node]]
        shared = [row[0].strip("`") for row in tables[SHARED_SECTION] if node in row[-1].split(", ")]
        inherited = [name for name in common if name not in {spec.name for spec in specs}]
        listed = own + shared + inherited
        assert sorted(listed) == sorted(spec.name for spec in node_specs(specs)), node
        assert len(set(listed)) == len(listed), f"{node}: a parameter listed twice"


def test_each_row_gives_the_spec_s_default_bounds_and_read_only_flag() -> None:
    tables = sections(reference())
    rows = {(node, row[0].strip("`")): row for node in NODE_EXECUTABLES for row in tables[node]}
    ik = {spec.name: spec for spec in declared_specs()["ik_node"]}
    gain = rows["ik_node", "correction.gain"]
    assert len(gain) == len(COLUMNS)
    assert gain[1] == "double" and float(gain[2].strip("`")) == ik["correction.gain"].default
    low, high = ik["correction.gain"].bounds  # type: ignore[misc]
    assert gain[4] == f"[{low:g}, {high:g}]" and gain[5] == ""
    rate = rows["ik_node", "control_rate"]
    assert float(rate[2].strip("`")) == ik["control_rate"].default and rate[5] == "yes"
    policy = rows["ik_node", "saturation_policy"]
    assert policy[1] == "string" and policy[4] == ", ".join(f"`{choice}`" for choice in ik["saturation_policy"].choices)  # type: ignore[union-attr]
