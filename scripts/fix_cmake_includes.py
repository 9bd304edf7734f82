"""Point the ROS wheels' exported CMake targets at this interpreter's Python and numpy headers.

The ROS Jazzy wheels are built on another machine, and the CMake targets they export for their
Python type supports (``share/<package>/cmake/*Export.cmake``, ``INTERFACE_INCLUDE_DIRECTORIES``)
name that machine's include directories: its ``include/python3.X`` and its numpy's include. CMake
refuses an imported target with a path that does not exist, so a rosidl package (fsp_interfaces)
that depends on such a message package does not configure. This script rewrites, in every
``*.cmake`` file under ``<prefix>/share`` (the wheels install their CMake files there), each
include directory that ends in ``include/python3.X`` to ``sysconfig.get_paths()["include"]`` and
each that ends in ``numpy/[_core/]include`` to ``numpy.get_include()``, of the interpreter that runs
it. Idempotent: a second run finds nothing to change.

It is a build-time step of a checkout (``make setup`` runs it with ``.venv``'s Python after
``pip install``), not part of what the package installs or a node runs, so it lives in
``scripts/`` and not in the ``fsp_ros`` Python package.

    python scripts/fix_cmake_includes.py [--prefix PREFIX] [--check]
"""

from __future__ import annotations

import argparse
import re
import sys
import sysconfig
from pathlib import Path

#: ``INTERFACE_INCLUDE_DIRECTORIES "a;b;c"`` in an exported target's properties.
PROPERTY = re.compile(r'(INTERFACE_INCLUDE_DIRECTORIES\s+")([^"]*)(")')
PYTHON_INCLUDE = re.compile(r"/include/python3\.\d+[a-z]*/?$")
NUMPY_INCLUDE = re.compile(r"/numpy/(_core/|core/)?include/?$")


def include_directories() -> tuple[str, str]:
    """This interpreter's Python include directory and numpy's."""
    import numpy

    return sysconfig.get_paths()["include"], numpy.get_include()


def rewrite_entry(entry: str, python_include: str, numpy_include: str) -> str:
    """One include directory, pointed at this interpreter's headers if it names Python's or numpy's."""
    if NUMPY_INCLUDE.search(entry):
        return numpy_include
    if PYTHON_INCLUDE.search(entry):
        return python_include
    return entry


def rewrite_text(text: str, python_include: str, numpy_include: str) -> str:
    """``text`` (a CMake file) with every Python or numpy include directory rewritten."""

    def replace(match: re.Match[str]) -> str:
        entries = [rewrite_entry(entry, python_include, numpy_include) for entry in match.group(2).split(";")]
        return match.group(1) + ";".join(entries) + match.group(3)

    return PROPERTY.sub(replace, text)


def fix(prefix: Path, check: bool = False) -> list[Path]:
    """Rewrite the CMake files under ``prefix/share``; the files changed (or, with ``check``, to change)."""
    python_include, numpy_include = include_directories()
    changed = []
    for path in sorted((prefix / "share").rglob("*.cmake")):
        text = path.read_text(encoding="utf-8", errors="surrogateescape")
        if "INTERFACE_INCLUDE_DIRECTORIES" not in text:
            continue
        fixed = rewrite_text(text, python_include, numpy_include)
        if fixed != text:
            changed.append(path)
            if not check:
                path.write_text(fixed, encoding="utf-8", errors="surrogateescape")
    return changed


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--prefix", type=Path, default=Path(sys.prefix),
                        help="the environment whose share/ holds the wheels' CMake files (default: this interpreter's)")
    parser.add_argument("--check", action="store_true", help="only list the files that need a rewrite; exit 1 if any")
    arguments = parser.parse_args(argv)
    changed = fix(arguments.prefix, check=arguments.check)
    verb = "to rewrite" if arguments.check else "rewritten"
    print(f"fix_cmake_includes: {len(changed)} CMake file(s) {verb} under {arguments.prefix / 'share'}")
    for path in changed:
        print(f"  {path.relative_to(arguments.prefix)}")
    return 1 if arguments.check and changed else 0


if __name__ == "__main__":
    sys.exit(main())
