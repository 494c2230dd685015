"""MkDocs hook: the pages made from the code and the results at build time.

- ``cli.md``: the CLI reference, generated from the Typer app (as ``typer ... utils docs``);
- ``studies.md``: each study's summary and figures from ``results/`` (as last committed);
- ``notebooks.md``: the example notebooks in ``notebooks/``, listed with their first cell.

Nothing is written into ``docs/``: the pages exist only in the built site.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

from mkdocs.structure.files import File

ROOT = Path(__file__).resolve().parents[2]
#: Studies shown, in order, with the summary file of each.
STUDIES = {
    "section5": "summary.md",
    "gdop_vs_error": "table.md",
    "mounting_tolerance": "table.md",
    "calibration": "summary.md",
    "mimu4444": "summary.md",
}


def cli_markdown() -> str:
    import typer
    import typer.cli
    import typer.main

    from gfopt.cli import app

    command = typer.main.get_command(app)
    ctx = typer.Context(command)
    text = typer.cli.get_docs_for_click(obj=command, ctx=ctx, name="gfopt", title="CLI reference")
    intro = (
        "Generated from the Typer app (`gfopt.cli`) when the site is built; "
        "`gfopt COMMAND --help` prints the same.\n\n"
    )
    head, _, rest = text.partition("\n")
    return f"{head}\n\n{intro}{rest.strip()}\n"


def studies_markdown(files: list[tuple[str, bytes]]) -> str:
    lines = [
        "# Studies",
        "",
        "Each study is a script in `studies/` run by `gfopt study NAME`; its outputs, with "
        "their provenance, are in `results/NAME/`. Shown here as committed.",
        "",
    ]
    for name, summary in STUDIES.items():
        folder = ROOT / "results" / name
        if not folder.is_dir():
            continue
        lines += [
            f"## {name}",
            "",
            f"Script: `studies/{name}/run.py`; results: `results/{name}/`.",
            "",
        ]
        text = folder / summary
        if text.is_file():
            body = text.read_text()
            # Headings of the summary sit below this study's heading.
            body = re.sub(r"^(#+) ", lambda m: "#" * (len(m.group(1)) + 2) + " ", body, flags=re.M)
            lines += [body.strip(), ""]
        for png in sorted(folder.glob("*.png")):
            target = f"studies/{name}/{png.name}"
            files.append((target, png.read_bytes()))
            lines += [f"![{name}: {png.stem}]({target})", ""]
    return "\n".join(lines)


def notebooks_markdown() -> str:
    lines = [
        "# Notebooks",
        "",
        "Example notebooks in `notebooks/`; the tests execute each one and check its outputs "
        "(`tests/test_notebooks.py`). Open them with Jupyter "
        "(`pip install jupyterlab`, then `jupyter lab notebooks/`).",
        "",
    ]
    for path in sorted((ROOT / "notebooks").glob("*.ipynb")):
        cells = json.loads(path.read_text())["cells"]
        first = "".join(cells[0]["source"]) if cells else ""
        title = first.splitlines()[0].lstrip("# ").strip() if first else path.stem
        rest = "\n".join(first.splitlines()[1:]).strip()
        lines += [f"## {title}", "", f"`notebooks/{path.name}`", "", rest, ""]
    return "\n".join(lines)


def on_files(files, config):
    made: list[tuple[str, bytes]] = []
    pages = {
        "cli.md": cli_markdown(),
        "studies.md": studies_markdown(made),
        "notebooks.md": notebooks_markdown(),
    }
    for path, text in pages.items():
        files.append(File.generated(config, path, content=text))
    for path, data in made:
        files.append(File.generated(config, path, content=data))
    return files
