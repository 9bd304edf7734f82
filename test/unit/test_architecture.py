"""The house's rules, read from the sources' imports (nothing is imported or run).

- four rooms with imports running one way: tools -> nodes -> learning -> core;
- nothing in core/ or learning/ imports ROS; torch only in learning/training.py among them;
- no import cycle between the package's modules;
- no test imports a benchmark module;
- package.xml's run dependencies are exactly what the node executables import.
"""

from __future__ import annotations

import ast
import runpy
import sys
from pathlib import Path
from xml.etree import ElementTree

import pytest

REPOSITORY = Path(__file__).resolve().parents[2]
PACKAGE = REPOSITORY / "fsp_ros"
ROOMS = ("core", "learning", "nodes", "tools")
ROS_MODULES = {"rclpy", "rcl_interfaces", "builtin_interfaces", "ament_index_python", "domain_coordinator"}
#: Python top-level module -> rosdep key in package.xml.
ROSDEP_KEYS = {"numpy": "python3-numpy", "yaml": "python3-yaml", "torch": "python3-torch", "scipy": "python3-scipy"}


def module_name(path: Path) -> str:
    parts = path.relative_to(REPOSITORY).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


SOURCES = {module_name(path): path for path in sorted(PACKAGE.rglob("*.py"))}
STANDARD_LIBRARY = frozenset(sys.stdlib_module_names)


def imports_of(path: Path) -> set[str]:
    """Every module a source file imports, at module level or inside functions.

    ``from package import submodule`` counts as importing the submodule (not the package's
    ``__init__``, which any submodule import runs first).
    """
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            submodules = {f"{node.module}.{alias.name}" for alias in node.names} & SOURCES.keys()
            found.update(submodules or {node.module})
    return found


def package_imports(module: str) -> set[str]:
    """The package's own modules that ``module`` imports."""
    return {name for name in imports_of(SOURCES[module]) if name in SOURCES and name != module}


def room(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in ROOMS else None


def is_ros(name: str) -> bool:
    top = name.split(".", maxsplit=1)[0]
    return top in ROS_MODULES or top.endswith(("_msgs", "_srvs"))


def test_every_module_lives_in_a_room() -> None:
    loose = [m for m in SOURCES if room(m) is None and m not in ("fsp_ros", "fsp_ros.__main__")]
    assert not loose, f"modules outside core/, learning/, nodes/, tools/: {loose}"


def test_imports_run_from_higher_rooms_to_lower_ones() -> None:
    upward = [
        f"{module} ({room(module)}) imports {target} ({room(target)})"
        for module in SOURCES
        for target in package_imports(module)
        if room(module) and room(target) and ROOMS.index(room(target)) > ROOMS.index(room(module))  # type: ignore[arg-type]
    ]
    assert not upward, "\n".join(upward)


@pytest.mark.parametrize("lower", ["core", "learning"])
def test_the_ros_free_rooms_import_no_ros(lower: str) -> None:
    ros = [f"{m}: {name}" for m in SOURCES if room(m) == lower for name in imports_of(SOURCES[m]) if is_ros(name)]
    assert not ros, ros


def test_torch_only_inside_training_among_the_lower_rooms() -> None:
    users = {
        m for m in SOURCES
        if room(m) in ("core", "learning") and "torch" in {n.split(".")[0] for n in imports_of(SOURCES[m])}
    }
    assert users == {"fsp_ros.learning.training"}


def test_the_import_graph_has_no_cycle() -> None:
    graph = {module: package_imports(module) - {"fsp_ros"} for module in SOURCES}
    state: dict[str, int] = {}  # 1 on the current path, 2 finished
    cycles: list[list[str]] = []

    def visit(module: str, path: list[str]) -> None:
        state[module] = 1
        for target in sorted(graph[module]):
            if state.get(target) == 1:
                cycles.append([*path[path.index(target):], target] if target in path else [module, target])
            elif target not in state:
                visit(target, [*path, target])
        state[module] = 2

    for module in SOURCES:
        if module not in state:
            visit(module, [module])
    assert not cycles, cycles


def test_the_tests_import_no_benchmark() -> None:
    """A helper that a test and a benchmark share lives in a neutral module of tools/, not in a benchmark."""
    found = [
        f"{path.relative_to(REPOSITORY)}: {name}"
        for path in sorted((REPOSITORY / "test").rglob("*.py"))
        for name in imports_of(path)
        if name == "fsp_ros.tools.benchmarks" or name.startswith("fsp_ros.tools.benchmarks.")
    ]
    assert not found, found


def executable_imports() -> set[str]:
    """Third-party top-level modules the node executables import, through the package's modules."""
    executables = runpy.run_path(str(PACKAGE / "nodes" / "__init__.py"))["EXECUTABLES"]
    pending = [target.split(":")[0] for target in executables.values()]
    seen: set[str] = set()
    external: set[str] = set()
    while pending:
        module = pending.pop()
        if module in seen:
            continue
        seen.add(module)
        for name in imports_of(SOURCES[module]):
            if name in SOURCES:
                pending.append(name)
                continue
            top = name.split(".")[0]
            if top != "fsp_ros" and top not in STANDARD_LIBRARY:
                external.add(top)
        parent = module.rpartition(".")[0]
        if parent in SOURCES:
            pending.append(parent)  # importing a module runs its packages' __init__ first
    return external


def test_package_xml_run_dependencies_are_what_the_executables_import_each_once() -> None:
    document = ElementTree.parse(REPOSITORY / "package.xml").getroot()
    listed = [element.text for element in document.iter("exec_depend")]
    declared = set(listed)
    assert len(listed) == len(declared), f"listed twice: {sorted({key for key in listed if listed.count(key) > 1})}"
    needed = {ROSDEP_KEYS.get(top, top) for top in executable_imports()}
    assert declared == needed, f"declared, not imported: {declared - needed}; imported, not declared: {needed - declared}"
