"""The version is written once (gfopt.__version__); everything else reads it or is checked against it."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import gfopt

ROOT = Path(__file__).resolve().parents[1]


def test_pyproject_reads_the_version_from_the_package():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "version" not in project["project"] and "version" in project["project"]["dynamic"]
    attr = project["tool"]["setuptools"]["dynamic"]["version"]["attr"]
    assert attr == "gfopt.__version__"


def test_citation_and_changelog_state_the_version():
    assert re.fullmatch(r"\d+\.\d+\.\d+", gfopt.__version__)
    citation = (ROOT / "CITATION.cff").read_text()
    assert re.search(rf"^version: {re.escape(gfopt.__version__)}$", citation, re.M)
    assert re.search(r"^cff-version: 1\.2\.0$", citation, re.M)
    changelog = (ROOT / "CHANGELOG.md").read_text()
    assert f"## [{gfopt.__version__}]" in changelog and "## [Unreleased]" in changelog


def test_the_installed_metadata_is_the_packages_version():
    from importlib.metadata import version

    assert version("gfopt") == gfopt.__version__
