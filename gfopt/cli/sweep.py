"""``gfopt sweep``: run a grid of searches, simulations or tables on Dask (see docs/sweep.md)."""

import sys
from pathlib import Path
from typing import Annotated

import typer

from gfopt.cli._app import app


@app.command()
def sweep(
    spec: Annotated[Path, typer.Argument(metavar="SPEC.toml", help="The sweep spec (TOML): task kind and grid.")],
    scheduler: Annotated[str | None, typer.Option("--scheduler", metavar="tcp://HOST:PORT", help="Run on this running dask scheduler.")] = None,
    workers: Annotated[int | None, typer.Option("--workers", "-w", help="Worker processes of the embedded cluster (default: one per core).")] = None,
    output: Annotated[Path | None, typer.Option("--output", "-o", metavar="DIR", help="Output folder (default sweep-NAME); a rerun resumes it.")] = None,
    retries: Annotated[int, typer.Option("--retries", help="Times a task whose worker died is run again.")] = 2,
    table_format: Annotated[str | None, typer.Option("--format", help="Result table: parquet (default) or csv.")] = None,
    memory_limit: Annotated[str | None, typer.Option("--memory-limit", help="Per embedded worker, e.g. 4GiB (default 4 GiB or memory/workers).")] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
) -> None:
    """Run every task of SPEC's grid that DIR has no row for; one row per task in DIR."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from gfopt.errors import GfoptError
    from gfopt.sweep import load_spec, run_sweep

    if scheduler is not None and workers is not None:
        raise GfoptError("give --scheduler or --workers, not both", where="--workers")
    if workers is not None and workers < 1:
        raise GfoptError(f"must be at least 1, got {workers}", where="--workers")
    if retries < 0:
        raise GfoptError(f"must be zero or more, got {retries}", where="--retries")
    if scheduler is not None and memory_limit is not None:
        raise GfoptError("set the limit on the workers (dask worker --memory-limit)",
                         where="--memory-limit")
    loaded = load_spec(spec)
    directory = output if output is not None else Path(f"sweep-{loaded.name}")
    err = Console(stderr=True)
    with Progress(
        TextColumn(f"[bold]{loaded.name}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=err,
        disable=quiet or not sys.stderr.isatty(),
        transient=True,
    ) as bar:
        task = bar.add_task("tasks", total=None)
        try:
            report = run_sweep(
                loaded,
                directory,
                scheduler=scheduler,
                workers=workers,
                retries=retries,
                memory_limit=memory_limit,
                table_format=table_format,
                progress=lambda done, total: bar.update(task, completed=done, total=total),
            )
        except KeyboardInterrupt:
            bar.stop()
            print(f"gfopt: interrupted; the finished rows are in {directory} "
                  "(run the same command again to resume)", file=sys.stderr)
            raise typer.Exit(130) from None
    print(f"{loaded.name}: {report.total} tasks: {report.skipped} already done, "
          f"{report.ok} ok, {report.errors} failed (error rows), "
          f"{report.wall_seconds:.1f} s on {report.workers} workers")
    print(f"wrote {report.table} and {report.directory / 'provenance.json'}")
