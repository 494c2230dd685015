"""``gfopt search``: find the best layout on a cube (see docs/search.md)."""

import json
import math
import sys
from pathlib import Path
from typing import Annotated

import typer

from gfopt._atomic import check_writable
from gfopt.cli._app import app
from gfopt.errors import GfoptError
from gfopt.search._problem import DECOUPLE_MODES, MOUNT_NAMES, OBJECTIVES

#: Default exploration budget: the default run (12 elements) stays well
#: inside a minute on two cores, compilation included.
DEFAULT_STARTS = 256
DEFAULT_TIME_LIMIT = 30.0
LAYOUT_SUFFIXES = (".json", ".csv")
PLOT_SUFFIXES = (".png", ".pdf", ".svg")


def _check_options(sensors, chips, triaxial, edge, output, plot, pareto, objective) -> None:
    """The checks of options that only the command line has (the library checks the rest)."""
    if sensors is None and chips is None:
        raise GfoptError("give --sensors N or --chips M --triaxial", where="search")
    if sensors is not None and chips is not None:
        raise GfoptError("--sensors and --chips exclude each other", where="search")
    if triaxial and chips is None:
        raise GfoptError("--triaxial needs --chips M (the number of chips)", where="--triaxial")
    if chips is not None and not triaxial:
        raise GfoptError("only triaxial chips are supported; add --triaxial", where="--chips")
    if edge is not None and not (math.isfinite(edge) and edge > 0):
        raise GfoptError(f"must be a positive length in metres, got {edge}", where="--edge")
    if output is not None and output.suffix.lower() not in LAYOUT_SUFFIXES:
        raise GfoptError("unknown layout format; use .json or .csv", where=f"-o {output}")
    if plot is not None and plot.suffix.lower() not in PLOT_SUFFIXES:
        raise GfoptError("unknown figure format; use .png, .pdf or .svg", where=f"--plot {plot}")
    if pareto and objective is not None:
        raise GfoptError(
            "--pareto sweeps GDOP against kappa itself; drop --objective", where="--pareto"
        )
    if output is not None:
        check_writable(output, where=f"-o {output}")
    if plot is not None:
        check_writable(plot, where=f"--plot {plot}")


@app.command()
def search(
    sensors: Annotated[
        int | None, typer.Option("--sensors", "-n", help="Number of single-axis elements N (>= 6).")
    ] = None,
    chips: Annotated[
        int | None, typer.Option("--chips", help="Number of chips M (with --triaxial).")
    ] = None,
    triaxial: Annotated[
        bool,
        typer.Option("--triaxial", help="Chips are triaxial (three orthogonal axes at one point)."),
    ] = False,
    mount: Annotated[
        str, typer.Option("--mount", help=f"Where elements may sit: {', '.join(MOUNT_NAMES)}.")
    ] = "surface",
    aligned: Annotated[
        bool,
        typer.Option("--aligned", help="Directions along body axes; chip rotations axis-aligned."),
    ] = False,
    objective: Annotated[
        str | None,
        typer.Option(
            "--objective",
            help=f"{', '.join(OBJECTIVES)} (default {OBJECTIVES[0]}); weighted = GDOP + weight*kappa.",
        ),
    ] = None,
    weight: Annotated[
        float, typer.Option("--weight", help="Weight of kappa in the weighted objective.")
    ] = 0.25,
    decouple: Annotated[
        str,
        typer.Option(
            "--decouple",
            help=f"Which parts must be free of w terms (rows of C = S K that vanish): {', '.join(DECOUPLE_MODES)}.",
        ),
    ] = "full",
    pareto: Annotated[
        bool,
        typer.Option(
            "--pareto", help="Sweep the kappa-GDOP trade-off; write a table and a figure."
        ),
    ] = False,
    front: Annotated[
        Path,
        typer.Option("--front", help="With --pareto: write PREFIX.csv, PREFIX.md, PREFIX.png."),
    ] = Path("pareto-front"),
    edge: Annotated[
        float | None,
        typer.Option(
            "--edge",
            metavar="METRES",
            help="Rescale the written layout to a cube of this edge (m).",
        ),
    ] = None,
    starts: Annotated[int, typer.Option("--starts", help="Local-search starts.")] = DEFAULT_STARTS,
    seed: Annotated[
        int, typer.Option("--seed", help="Random seed; the same seed gives the same layout.")
    ] = 0,
    time_limit: Annotated[
        float,
        typer.Option("--time-limit", help="Seconds after which no new batch of starts begins."),
    ] = DEFAULT_TIME_LIMIT,
    output: Annotated[
        Path | None, typer.Option("--output", "-o", help="Write the layout (.json or .csv).")
    ] = None,
    plot: Annotated[
        Path | None, typer.Option("--plot", help="Draw the layout in 3-D (.png, .pdf, .svg).")
    ] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print the summary as one JSON object.")
    ] = False,
) -> None:
    """Search for the layout with the best GDOP (or kappa) on the cube, with bounds."""
    _check_options(sensors, chips, triaxial, edge, output, plot, pareto, objective)
    if pareto:
        csv = front.with_name(front.name + ".csv")
        check_writable(csv, where=f"--front {csv}")
    from gfopt.search import SearchProblem, check_budget, enable_compilation_cache

    check_budget(starts, seed, time_limit)
    problem = SearchProblem(
        n_units=chips if chips is not None else sensors,
        triaxial=triaxial,
        mount=mount,
        aligned=aligned,
        objective=objective or OBJECTIVES[0],
        weight=weight,
        decouple=decouple,
    )
    enable_compilation_cache()
    results = _run(
        problem, pareto=pareto, starts=starts, seed=seed, time_limit=time_limit, quiet=quiet
    )
    from rich.console import Console

    out = Console()
    written: list[Path] = []
    front_rows = None
    if pareto:
        front_rows, paths = _write_front(problem, results, front)
        written += paths
        result = min(results, key=lambda r: (not r.feasible, r.gdop))
    else:
        result = results[0]
    if not as_json:
        if front_rows is not None:
            _print_front(out, front_rows)
        _print_summary(out, result)
    written += _write_layout(result, edge=edge, output=output, plot=plot)
    if as_json:
        summary = result.summary(layout_path=None if output is None else str(output))
        if front_rows is not None:
            summary["front"] = front_rows
        summary["written"] = [str(p) for p in written]
        sys.stdout.write(json.dumps(summary, indent=2, allow_nan=False, default=float) + "\n")
    else:
        for path in written:
            out.print(f"wrote {path}")


def _run(problem, *, pareto: bool, starts: int, seed: int, time_limit: float, quiet: bool) -> list:
    """Run the search (or the Pareto sweep) under a progress bar on stderr."""
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from gfopt.search import pareto_front, search

    with Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TextColumn("{task.completed:.0f}/{task.total:.0f}"),
        TextColumn("{task.fields[best]}"),
        TimeElapsedColumn(),
        console=Console(stderr=True),
        disable=quiet or not sys.stderr.isatty(),
        transient=True,
    ) as bar:
        task = bar.add_task("search", total=starts, best="")

        def progress(stage, done, total, best):
            label = "" if not math.isfinite(best) else f"best GDOP {best:.6f}"
            bar.update(task, description=stage, completed=done, total=total, best=label)

        if pareto:
            return pareto_front(
                problem,
                starts=max(8, starts // 4),
                seed=seed,
                time_limit=time_limit,
                progress=progress,
            )
        return [search(problem, starts=starts, seed=seed, time_limit=time_limit, progress=progress)]


def _write_front(problem, results, front: Path) -> tuple[list[dict], list[Path]]:
    from gfopt.search import front_rows, write_front

    rows = front_rows(results)
    return rows, write_front(rows, front, title=f"{problem.n_sensors} elements, {problem.mount}")


def _write_layout(result, *, edge, output, plot) -> list[Path]:
    """Write the layout (-o) and its figure (--plot); return the paths written."""
    layout = result.layout
    if edge is not None:
        layout = layout.scaled_to(edge, "m")
    written = []
    if output is not None:
        from gfopt.interchange import write_layout

        write_layout(layout, output)
        written.append(output)
    if plot is not None:
        from gfopt.export.plot import plot_layout

        plot_layout(layout, plot, title=f"{layout.name}: GDOP {result.gdop:.4f}")
        written.append(plot)
    return written


def _print_front(console, rows) -> None:
    from rich.table import Table

    table = Table(title="kappa-GDOP front (GDOP + t kappa)")
    for col in ("t", "kappa", "GDOP", "coupling", "front"):
        table.add_column(col, justify="right")
    for r in rows:
        table.add_row(
            f"{r['weight']:g}",
            f"{r['kappa']:.6f}",
            f"{r['gdop']:.6f}",
            r["coupling"],
            "no" if r["dominated"] else "yes",
        )
    console.print(table)


def _print_summary(console, result) -> None:
    """The summary table, from :meth:`gfopt.search.SearchResult.summary` (the same as --json)."""
    from rich.table import Table

    p, s = result.problem, result.summary()
    b = s["bounds"]
    what = f"{p.n_units} triaxial chips" if p.triaxial else f"{p.n_units} single-axis elements"
    table = Table(
        title=f"gfopt search: {what}, mount {p.mount}"
        f"{', aligned' if p.aligned else ''}, decouple {p.decouple}",
        show_header=False,
    )
    table.add_column("quantity")
    table.add_column("value")
    table.add_row("kappa", f"{s['kappa']:.6f}")
    table.add_row(
        "GDOP", f"{s['gdop']:.7f} (angular {s['gdop_angular']:.6f}, linear {s['gdop_linear']:.6f})"
    )
    parts = [
        f"{name} {b[name]:.6f}"
        for name in ("analytic", "certified", "relaxation", "exact")
        if b[name] is not None
    ]
    table.add_row("lower bound", f"{s['bound']:.7f} ({s['bound_source']}; {', '.join(parts)})")
    gap = s["gap"]
    table.add_row(
        "gap",
        "none reported: no decoupled layout was found"
        if gap is None
        else f"{gap:.7f} ({100 * gap / s['bound']:.3f} %)",
    )
    coupling = s["coupling"]
    if not s["decoupled"]:
        coupling += (
            f" (RECURSIVE: no {p.decouple}-decoupled layout found; residual {s['violation']:.2g})"
        )
    table.add_row("coupling (w terms in)", coupling)
    table.add_row("decoupling check", result.check.describe())
    table.add_row("starts", f"{s['starts']} ({s['method']})")
    table.add_row(
        "time", f"{s['seconds']:.1f} s" + (" (time limit reached)" if s["time_limited"] else "")
    )
    table.add_row("seed", str(s["seed"]))
    console.print(table)
