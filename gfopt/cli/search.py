"""``gfopt search``: find the best layout on a cube (see docs/search.md)."""

from __future__ import annotations

import math
import sys
from enum import Enum
from pathlib import Path
from typing import Annotated

import typer

from gfopt._atomic import check_writable
from gfopt.cli._app import app
from gfopt.errors import GfoptError


class Mount(str, Enum):
    surface = "surface"
    faces = "faces"
    edges = "edges"
    corners = "corners"
    interior = "interior"


class Objective(str, Enum):
    gdop = "gdop"
    kappa = "kappa"
    weighted = "weighted"


class Decouple(str, Enum):
    full = "full"
    angular = "angular"
    linear = "linear"
    none = "none"


#: Default exploration budget: the default run (12 elements) stays well
#: inside a minute on two cores, compilation included.
DEFAULT_STARTS = 256
DEFAULT_TIME_LIMIT = 30.0
LAYOUT_SUFFIXES = (".json", ".csv")
PLOT_SUFFIXES = (".png", ".pdf", ".svg")


def _check_options(sensors, chips, triaxial, starts, time_limit, edge, seed, output, plot,
                   pareto, objective) -> None:
    if sensors is None and chips is None:
        raise GfoptError("give --sensors N or --chips M --triaxial", where="search")
    if sensors is not None and chips is not None:
        raise GfoptError("--sensors and --chips exclude each other", where="search")
    if triaxial and chips is None:
        raise GfoptError("--triaxial needs --chips M (the number of chips)", where="--triaxial")
    if chips is not None and not triaxial:
        raise GfoptError("only triaxial chips are supported; add --triaxial", where="--chips")
    if starts < 1:
        raise GfoptError(f"must be at least 1, got {starts}", where="--starts")
    if not (math.isfinite(time_limit) and time_limit > 0):
        raise GfoptError(f"must be a positive number of seconds, got {time_limit}", where="--time-limit")
    if edge is not None and not (math.isfinite(edge) and edge > 0):
        raise GfoptError(f"must be a positive length in metres, got {edge}", where="--edge")
    if seed < 0:
        raise GfoptError(f"must be a non-negative integer, got {seed}", where="--seed")
    if output is not None and output.suffix.lower() not in LAYOUT_SUFFIXES:
        raise GfoptError("unknown layout format; use .json or .csv", where=f"-o {output}")
    if plot is not None and plot.suffix.lower() not in PLOT_SUFFIXES:
        raise GfoptError("unknown figure format; use .png, .pdf or .svg", where=f"--plot {plot}")
    if pareto and objective is not None:
        raise GfoptError("--pareto sweeps GDOP against kappa itself; drop --objective",
                         where="--pareto")
    if output is not None:
        check_writable(output, where=f"-o {output}")
    if plot is not None:
        check_writable(plot, where=f"--plot {plot}")


@app.command()
def search(
    sensors: Annotated[int | None, typer.Option("--sensors", "-n", help="Number of single-axis elements N (>= 6).")] = None,
    chips: Annotated[int | None, typer.Option("--chips", help="Number of chips M (with --triaxial).")] = None,
    triaxial: Annotated[bool, typer.Option("--triaxial", help="Chips are triaxial (three orthogonal axes at one point).")] = False,
    mount: Annotated[Mount, typer.Option("--mount", help="Where elements may sit.")] = Mount.surface,
    aligned: Annotated[bool, typer.Option("--aligned", help="Directions along body axes; chip rotations axis-aligned.")] = False,
    objective: Annotated[Objective | None, typer.Option("--objective", help="gdop (default), kappa, or weighted = GDOP + weight*kappa.")] = None,
    weight: Annotated[float, typer.Option("--weight", help="Weight of kappa in the weighted objective.")] = 0.25,
    decouple: Annotated[Decouple, typer.Option("--decouple", help="Which parts must be free of w terms (C = S K rows vanish).")] = Decouple.full,
    pareto: Annotated[bool, typer.Option("--pareto", help="Sweep the kappa-GDOP trade-off; write a table and a figure.")] = False,
    front: Annotated[Path, typer.Option("--front", help="With --pareto: write PREFIX.csv, PREFIX.md, PREFIX.png.")] = Path("pareto-front"),
    edge: Annotated[float | None, typer.Option("--edge", metavar="METRES", help="Rescale the written layout to a cube of this edge (m).")] = None,
    starts: Annotated[int, typer.Option("--starts", help="Local-search starts.")] = DEFAULT_STARTS,
    seed: Annotated[int, typer.Option("--seed", help="Random seed; the same seed gives the same layout.")] = 0,
    time_limit: Annotated[float, typer.Option("--time-limit", help="Seconds after which no new batch of starts begins.")] = DEFAULT_TIME_LIMIT,
    output: Annotated[Path | None, typer.Option("--output", "-o", help="Write the layout (.json or .csv).")] = None,
    plot: Annotated[Path | None, typer.Option("--plot", help="Draw the layout in 3-D (.png, .pdf, .svg).")] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
) -> None:
    """Search for the layout with the best GDOP (or kappa) on the cube, with bounds."""
    _check_options(sensors, chips, triaxial, starts, time_limit, edge, seed, output, plot,
                   pareto, objective)
    if pareto:
        csv = front.with_name(front.name + ".csv")
        check_writable(csv, where=f"--front {csv}")
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from gfopt.search import SearchProblem, front_rows, pareto_front
    from gfopt.search import search as run_search

    problem = SearchProblem(
        n_units=chips if chips is not None else sensors,
        triaxial=triaxial,
        mount=mount.value,
        aligned=aligned,
        objective=(objective.value if objective else "gdop"),
        weight=weight,
        decouple=decouple.value,
    )
    err = Console(stderr=True)
    out = Console()
    with Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TextColumn("{task.completed:.0f}/{task.total:.0f}"),
        TextColumn("{task.fields[best]}"),
        TimeElapsedColumn(),
        console=err,
        disable=quiet or not sys.stderr.isatty(),
        transient=True,
    ) as bar:
        task = bar.add_task("search", total=starts, best="")

        def progress(stage, done, total, best):
            label = "" if not math.isfinite(best) else f"best GDOP {best:.6f}"
            bar.update(task, description=stage, completed=done, total=total, best=label)

        if pareto:
            results = pareto_front(problem, starts=max(8, starts // 4), seed=seed,
                                   time_limit=time_limit, progress=progress)
        else:
            results = [run_search(problem, starts=starts, seed=seed, time_limit=time_limit,
                                  progress=progress)]
    if pareto:
        from gfopt.search import write_front

        rows = front_rows(results)
        paths = write_front(rows, front, title=f"{problem.n_sensors} elements, {problem.mount}")
        _print_front(out, rows, paths)
        result = min(results, key=lambda r: (not r.feasible, r.gdop))
    else:
        result = results[0]
    _print_summary(out, result)
    layout = result.layout
    if edge is not None:
        layout = layout.scaled_to(edge, "m")
    if output is not None:
        from gfopt.interchange import write_layout

        write_layout(layout, output)
        out.print(f"wrote {output}")
    if plot is not None:
        from gfopt.export.plot import plot_layout

        plot_layout(layout, plot, title=f"{layout.name}: GDOP {result.gdop:.4f}")
        out.print(f"wrote {plot}")


def _print_front(console, rows, paths) -> None:
    from rich.table import Table

    table = Table(title="kappa-GDOP front (GDOP + t kappa)")
    for col in ("t", "kappa", "GDOP", "coupling", "front"):
        table.add_column(col, justify="right")
    for r in rows:
        table.add_row(f"{r['weight']:g}", f"{r['kappa']:.6f}", f"{r['gdop']:.6f}", r["coupling"],
                      "no" if r["dominated"] else "yes")
    console.print(table)
    console.print("wrote " + ", ".join(str(p) for p in paths))


def _print_summary(console, result) -> None:
    from rich.table import Table

    p, m, b = result.problem, result.metrics, result.bounds
    what = f"{p.n_units} triaxial chips" if p.triaxial else f"{p.n_units} single-axis elements"
    table = Table(title=f"gfopt search: {what}, mount {p.mount}"
                  f"{', aligned' if p.aligned else ''}, decouple {p.decouple}", show_header=False)
    table.add_column("quantity")
    table.add_column("value")
    table.add_row("kappa", f"{m.kappa:.6f}")
    table.add_row("GDOP", f"{m.gdop:.7f} (angular {m.gdop_angular:.6f}, linear {m.gdop_linear:.6f})")
    table.add_row("lower bound", f"{b.best:.7f} (analytic {b.analytic:.6f}"
                  + (f", certified {b.certified:.6f}" if b.certified is not None else "")
                  + (f", relaxation {b.relaxation:.6f}" if b.relaxation is not None else "")
                  + (f", exact {b.exact:.6f}" if b.exact is not None else "") + ")")
    table.add_row("gap", f"{result.gap:.7f} ({100 * result.gap / b.best:.3f} %)")
    coupling = m.coupling_label
    if not result.feasible:
        coupling += f" (RECURSIVE: no {p.decouple}-decoupled layout found; residual {result.violation:.2g})"
    table.add_row("coupling (w terms in)", coupling)
    sym = result.symbolic
    if sym is None:
        table.add_row("exact check", "not run")
    elif "error" in sym:
        table.add_row("exact check", sym["error"])
    elif not sym["snapped"]:
        table.add_row("exact check", "no exact proof: the coordinates do not snap to short exact "
                      f"values; decoupling holds to a numeric residual of {result.violation:.1e}")
    else:
        exact = "both" if sym["decoupled_angular"] and sym["decoupled_linear"] else (
            "angular" if sym["decoupled_angular"] else "linear" if sym["decoupled_linear"] else "neither")
        table.add_row("exact check", f"snapped to exact values; parts proved free of w terms: {exact}")
    table.add_row("starts", f"{result.starts} ({result.method})")
    table.add_row("time", f"{result.seconds:.1f} s" + (" (time limit reached)" if result.time_limited else ""))
    table.add_row("seed", str(result.seed))
    console.print(table)
