"""The parameter reference (``doc/parameters.md``), generated from the parameter specs the nodes declare.

Each node module's ``SPECS`` and the node base class's ``COMMON_SPECS`` are the one source of every
parameter's name, type, default, meaning, bounds and read-only flag; this module only renders them.
A spec that several nodes declare identically (the shared platform model, ``frames.tool``,
``platform_source``) is listed once, with the nodes that declare it. ``make docs`` (``python -m
fsp_ros docs``) writes the file; an integration test fails when the committed file is stale.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

from fsp_ros.nodes import NODE_EXECUTABLES
from fsp_ros.nodes.node import COMMON_SPECS
from fsp_ros.nodes.parameters import ParameterSpec, ParameterValue

#: Where the reference lives in the repository.
REFERENCE_PATH = Path("doc") / "parameters.md"
#: The table's columns.
COLUMNS = ("name", "type", "default", "meaning (unit)", "bounds or choices", "read-only")


def declared_specs() -> dict[str, tuple[ParameterSpec, ...]]:
    """Each node executable's own specs (its module's ``SPECS``), in start-up order."""
    return {name: tuple(importlib.import_module(f"fsp_ros.nodes.{name}").SPECS) for name in NODE_EXECUTABLES}


def type_name(value: ParameterValue) -> str:
    """The ROS parameter type a default declares: bool, integer, double, string or an array of one."""
    if isinstance(value, list):
        items = {type_name(item) for item in value}
        return f"{items.pop()} array" if len(items) == 1 else "array"
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "integer"
    if isinstance(value, float):
        return "double"
    return "string"


def _number(value: float) -> str:
    if math.isinf(value):
        return "∞" if value > 0 else "-∞"
    return f"{value:g}"


def _default(value: ParameterValue) -> str:
    """A default as the parameters file writes it (YAML): true, 0.001, fsp_base, [0.0, 0.0, 0.0]."""
    if isinstance(value, list):
        return "[" + ", ".join(_default(item) for item in value) + "]"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return value or '""'
    if isinstance(value, float) and math.isinf(value):
        return ".inf" if value > 0 else "-.inf"  # YAML's infinities
    return repr(value)


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _row(spec: ParameterSpec, extra: str | None = None) -> str:
    if spec.choices is not None:
        allowed = ", ".join(f"`{choice}`" for choice in spec.choices)
    elif spec.bounds is not None:
        allowed = f"[{_number(spec.bounds[0])}, {_number(spec.bounds[1])}]"
    else:
        allowed = ""
    cells = [
        f"`{spec.name}`",
        type_name(spec.default),
        f"`{_default(spec.default)}`",
        _cell(spec.description),
        allowed,
        "yes" if spec.read_only else "",
    ]
    if extra is not None:
        cells.append(extra)
    return "| " + " | ".join(cells) + " |"


def _table(specs: Sequence[ParameterSpec], declared_by: Mapping[str, Sequence[str]] | None = None) -> list[str]:
    columns = (*COLUMNS, "declared by") if declared_by is not None else COLUMNS
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for spec in specs:
        extra = ", ".join(declared_by[repr(spec)]) if declared_by is not None else None
        lines.append(_row(spec, extra))
    return lines


def render(common: Sequence[ParameterSpec], nodes: Mapping[str, Sequence[ParameterSpec]]) -> str:
    """The reference as Markdown: the common parameters, those several nodes share, then each node's own."""
    # Specs hold lists (unhashable): an identical declaration is one with the same repr.
    declarations: dict[str, list[str]] = {}
    first: dict[str, ParameterSpec] = {}
    for node, specs in nodes.items():
        for spec in specs:
            declarations.setdefault(repr(spec), []).append(node)
            first.setdefault(repr(spec), spec)
    shared = [first[key] for key, declared in declarations.items() if len(declared) > 1]
    lines = [
        "# Parameter reference",
        "",
        "Generated from the parameter specs the nodes declare (`SPECS` in `fsp_ros/nodes/<node>.py`, the",
        "common ones in the node base class) by `make docs` (`python -m fsp_ros docs`); do not edit it by",
        "hand. The shipped values are in `config/fsp_params.yaml`: one section per node, the shared",
        "platform model under `/**`. Bounds are inclusive; a read-only parameter is set at start-up only.",
        "`ros2 param describe /<node> <name>` gives the same description, range and choices, and",
        "`ros2 run fsp_ros <node> --help` the list. What the parameters do is in [nodes](nodes.md),",
        "[controller](controller.md) and [plant](plant.md).",
        "",
        "## Every node",
        "",
        "A node that declares one of these itself lists it in its own table, with its own default.",
        "",
        *_table(common),
        "",
        "## Declared by several nodes",
        "",
        "The platform model (geometry, leg stroke, load, PZT), the tool frame and the source of the model.",
        "fk_node, saturation_monitor and platform_visualizer with `platform_source: topic` take the",
        "platform model from ik_node's `platform_description`.",
        "",
        *_table(shared, declarations),
    ]
    for node, specs in nodes.items():
        own = [spec for spec in specs if len(declarations[repr(spec)]) == 1]
        lines += ["", f"## {node}", ""]
        lines += _table(own) if own else ["No parameters of its own."]
    return "\n".join(lines) + "\n"


def reference() -> str:
    """The reference of the package's nodes as they are declared now."""
    return render(COMMON_SPECS, declared_specs())


def write(path: Path) -> bool:
    """Write the reference to ``path``; whether the file changed."""
    text = reference()
    if path.is_file() and path.read_text(encoding="utf-8") == text:
        return False
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    return True
