"""``gfopt sweep``: run a grid of searches, simulations or tables on Dask (see docs/sweep.md)."""

import sys
from pathlib import Path
from typing import Annotated

import typer

from gfopt.cli._app import app


@app.command()
def sweep(
    spec: Annotated[
        Path, typer.Argument(metavar="SPEC.toml", help="The sweep spec (TOML): task kind and grid.")
    ],
    scheduler: Annotated[
        str | None,
        typer.Option(
            "--scheduler", metavar="tcp://HOST:PORT", help="Run on this running dask scheduler."
        ),
    ] = None,
    workers: Annotated[
        int | None,
        typer.Option(
            "--workers",
            "-w",
            help="Worker processes of the embedded cluster (default: one per core).",
        ),
    ] = None,
    output: Annotated[
        Path | None,
        typer.Option(
            "--output",
            "-o",
            metavar="DIR",
            help="Output folder (default sweep-NAME); a rerun resumes it.",
        ),
    ] = None,
    retries: Annotated[
        int, typer.Option("--retries", help="Times a task whose worker died is run again.")
    ] = 2,
    table_format: Annotated[
        str | None, typer.Option("--format", help="Result table: parquet (default) or csv.")
    ] = None,
    memory_limit: Annotated[
        str | None,
        typer.Option(
            "--memory-limit",
            help="Per embedded worker, e.g. 4GiB (default 4 GiB or memory/workers).",
        ),
    ] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
    dry_run: Annotated[
        bool,
        typer.Option(
            "--dry-run",
            help="Check every task and say what would run; start nothing, write nothing.",
        ),
    ] = False,
    task_timeout: Annotated[
        float | None,
        typer.Option(
            "--task-timeout",
            metavar="SECONDS",
            help="A task running longer gets an error row (its worker is restarted).",
        ),
    ] = None,
    mat: Annotated[
        Path | None,
        typer.Option(
            "--mat", metavar="FILE.mat", help="Also write the result table as a MATLAB file."
        ),
    ] = None,
) -> None:
    """Run every task of SPEC's grid that DIR has no row for; one row per task in DIR.

    Exit 0 when the tasks ran (some may have error rows), 1 when every task run
    failed, 2 on bad input (checked before any cluster starts)."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from gfopt.errors import GfoptError
    from gfopt.sweep import load_spec, plan_sweep, run_sweep

    if scheduler is not None and workers is not None:
        raise GfoptError("give --scheduler or --workers, not both", where="--workers")
    if workers is not None and workers < 1:
        raise GfoptError(f"must be at least 1, got {workers}", where="--workers")
    if retries < 0:
        raise GfoptError(f"must be zero or more, got {retries}", where="--retries")
    if scheduler is not None and memory_limit is not None:
        raise GfoptError(
            "set the limit on the workers (dask worker --memory-limit)", where="--memory-limit"
        )
    if task_timeout is not None and not task_timeout > 0:
        raise GfoptError(
            f"must be a positive number of seconds, got {task_timeout}", where="--task-timeout"
        )
    if mat is not None:
        from gfopt._atomic import check_writable

        if mat.suffix.lower() != ".mat":
            raise GfoptError("must end in .mat", where=f"--mat {mat}")
        check_writable(mat)
    loaded = load_spec(spec)
    directory = output if output is not None else Path(f"sweep-{loaded.name}")
    if dry_run:
        plan = plan_sweep(loaded, directory, table_format=table_format)
        print(
            f"{loaded.name}: {plan.total} {loaded.kind} tasks: {plan.done} done, "
            f"{len(plan.todo)} to run; {plan.superseded} rows of other code or specs "
            f"would move to superseded ({plan.table})"
        )
        for task in plan.todo[:10]:
            print(
                f"  task {task.index}: "
                + ", ".join(f"{k} = {task.params[k]!r}" for k in loaded.grid)
            )
        if len(plan.todo) > 10:
            print(f"  ... {len(plan.todo) - 10} more")
        return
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
                task_timeout=task_timeout,
                progress=lambda done, total: bar.update(task, completed=done, total=total),
            )
        except KeyboardInterrupt:
            bar.stop()
            print(
                f"gfopt: interrupted; the finished rows are in {directory} "
                "(run the same command again to resume)",
                file=sys.stderr,
            )
            raise typer.Exit(130) from None
    print(
        f"{loaded.name}: {report.total} tasks: {report.skipped} already done, "
        f"{report.ok} ok, {report.errors} failed (error rows), "
        f"{report.wall_seconds:.1f} s on {report.workers} workers "
        f"({report.start_seconds:.1f} s of it starting them)"
    )
    if report.superseded:
        print(
            f"moved {report.superseded} rows of other code or specs to "
            f"{report.table.with_stem('superseded').name}"
        )
    print(f"wrote {report.table} and {report.directory / 'provenance.json'}")
    if mat is not None:
        from gfopt.export.matlab import write_sweep_mat

        write_sweep_mat(report.directory, mat)
        print(f"wrote {mat}")
    if report.all_failed:
        print(
            f"gfopt: every task failed; first error: {_first_error(report.table)}", file=sys.stderr
        )
        raise typer.Exit(1)


def _first_error(table: Path) -> str:
    from gfopt.sweep import read_results

    df = read_results(table.parent)
    bad = df[df.status == "error"]
    return str(bad.error.iloc[0]) if len(bad) else "?"
