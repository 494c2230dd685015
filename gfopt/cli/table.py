"""``gfopt table``: any layouts side by side, for a paper (Markdown, LaTeX, CSV, JSON, HTML)."""

import sys
from enum import Enum
from pathlib import Path
from typing import Annotated

import typer

from gfopt.cli._app import app


class Format(str, Enum):
    markdown = "markdown"
    latex = "latex"
    csv = "csv"
    json = "json"
    html = "html"
    table = "table"


@app.command()
def table(
    layouts: Annotated[
        list[str],
        typer.Argument(
            metavar="LAYOUT...",
            help="Catalogue names and .json/.csv/.mat layout files (a search's -o too).",
        ),
    ],
    columns: Annotated[
        str | None,
        typer.Option(
            "--columns",
            help="Comma-separated: name, n, kappa, gdop, gdop_angular, "
            "gdop_linear, bound, gap, coupling, decided, rms_wdot, rms_w, rms_p, crb_wdot.",
        ),
    ] = None,
    sort: Annotated[str | None, typer.Option("--sort", help="Sort rows by this column.")] = None,
    fmt: Annotated[Format, typer.Option("--format", "-f", help="Output format.")] = Format.markdown,
    caption: Annotated[str | None, typer.Option("--caption", help="Caption (latex, html).")] = None,
    label: Annotated[str | None, typer.Option("--label", help="LaTeX \\label key.")] = None,
    bold_best: Annotated[
        bool, typer.Option("--bold-best", help="Bold the best value of each column.")
    ] = False,
    digits: Annotated[int, typer.Option("--digits", help="Significant digits shown.")] = 4,
    scenario: Annotated[
        str | None,
        typer.Option(
            "--simulate",
            metavar="SCENARIO",
            help="Add RMS errors of wdot, w, p from a Monte Carlo run and the "
            "Cramér–Rao bound on wdot (static, rotating-table, tumble).",
        ),
    ] = None,
    seeds: Annotated[int | None, typer.Option("--seeds", help="Seeds 0..K-1 (default 10).")] = None,
    edge: Annotated[
        float | None, typer.Option("--edge", help="Cube edge in metres (default 0.05).")
    ] = None,
    duration: Annotated[
        float | None, typer.Option("--duration", help="Seconds per run (default 10).")
    ] = None,
    output: Annotated[
        Path | None, typer.Option("--output", "-o", help="File to write (default: stdout).")
    ] = None,
) -> None:
    """Tabulate layouts: N, kappa, GDOP and its parts, bound, gap, coupling and how it was decided."""
    from gfopt._atomic import check_writable, write_text_atomic
    from gfopt.errors import GfoptError
    from gfopt.export.layout_table import SimulationSpec, layout_table

    spec = None
    if scenario is not None:
        given = {
            k: v
            for k, v in (("seeds", seeds), ("edge_m", edge), ("duration_s", duration))
            if v is not None
        }
        spec = SimulationSpec(scenario=scenario, **given)
    else:
        for value, option in ((seeds, "--seeds"), (edge, "--edge"), (duration, "--duration")):
            if value is not None:
                raise GfoptError("needs --simulate SCENARIO", where=option)
    if output is not None:
        check_writable(output)
    text = layout_table(
        layouts,
        fmt.value,
        columns=columns,
        sort=sort,
        caption=caption,
        label=label,
        bold_best=bold_best,
        simulate=spec,
        digits=digits,
    )
    if output is None:
        sys.stdout.write(text)
    else:
        write_text_atomic(output, text)
        typer.echo(f"wrote {output}", err=True)
