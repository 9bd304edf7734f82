"""The version is written once, in package.xml; the package, setup.py and the CHANGELOG agree with it."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path
from xml.etree import ElementTree

import fsp_ros

REPOSITORY = Path(__file__).resolve().parents[2]
#: A release heading of the CHANGELOG: ``## [1.2.3] - 2026-12-16`` (or ``- unreleased``).
RELEASE_HEADING = re.compile(r"^## \[(\d+\.\d+\.\d+)\]", re.MULTILINE)


def manifest_version() -> str:
    return ElementTree.parse(REPOSITORY / "package.xml").getroot().findtext("version", "").strip()


def test_package_xml_holds_a_semantic_version() -> None:
    assert re.fullmatch(r"\d+\.\d+\.\d+", manifest_version()), manifest_version()


def test_the_changelog_s_newest_release_is_the_package_version() -> None:
    releases = RELEASE_HEADING.findall((REPOSITORY / "CHANGELOG.md").read_text(encoding="utf-8"))
    assert releases, "CHANGELOG.md has no '## [X.Y.Z]' release heading"
    assert releases[0] == manifest_version() == fsp_ros.__version__


def test_the_changelog_lists_releases_newest_first() -> None:
    releases = RELEASE_HEADING.findall((REPOSITORY / "CHANGELOG.md").read_text(encoding="utf-8"))
    as_numbers = [tuple(int(part) for part in release.split(".")) for release in releases]
    assert as_numbers == sorted(as_numbers, reverse=True), releases


def test_setup_py_reads_the_version_from_package_xml() -> None:
    result = subprocess.run(
        [sys.executable, "setup.py", "--version"], cwd=REPOSITORY, capture_output=True, text=True, check=True
    )
    assert result.stdout.split()[-1] == manifest_version()


def test_no_other_source_writes_the_version() -> None:
    version = manifest_version()
    for path in (REPOSITORY / "setup.py", REPOSITORY / "fsp_ros" / "__init__.py"):
        assert version not in path.read_text(encoding="utf-8"), f"{path.name} writes the version {version}"
