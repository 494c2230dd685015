"""The README's numbers and commands are the code's."""

from __future__ import annotations

import re
from pathlib import Path

from gfopt.catalogue import load_all
from gfopt.export.tables import format_records, layout_record

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def _block(marker: str) -> str:
    match = re.search(rf"<!-- {marker} -->\n(.*?)<!-- /{marker} -->", README, re.DOTALL)
    assert match, marker
    return match.group(1)


def test_catalogue_table_is_current():
    expected = format_records([layout_record(lay) for lay in load_all()], "markdown")
    assert _block("catalogue-table") == expected, "run: gfopt catalogue --format markdown"


def test_ci_runs_the_readme_test_command():
    command = _block("test-command").strip().strip("`").replace("sh\n", "", 1).strip()
    assert "pytest" in command and ".ci/install-firmware-deps.sh" in command
    ci = (ROOT / ".ci" / "run").read_text()
    assert "test-command" in ci  # .ci/run extracts and runs exactly this block


def test_main_command_names_a_real_command():
    command = _block("main-command")
    assert re.search(r"\.venv/bin/gfopt (search|catalogue)", command)


def _first_table(markdown: str) -> str:
    lines = markdown.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("|"))
    end = next((i for i in range(start, len(lines)) if not lines[i].startswith("|")), len(lines))
    return "\n".join(lines[start:end]) + "\n"


def test_mimu4444_figures_are_the_studys():
    """The README's table of the real recordings is the one results/mimu4444/summary.md holds."""
    summary = (ROOT / "results" / "mimu4444" / "summary.md").read_text(encoding="utf-8")
    assert _block("mimu4444-figures") == _first_table(summary), (
        "copy the table of results/mimu4444/summary.md"
    )
