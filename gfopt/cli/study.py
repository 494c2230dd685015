"""``gfopt study``: run a study into results/ with its provenance, list studies, check results."""

from typing import Annotated

import typer

from gfopt.cli._app import app
from gfopt.errors import GfoptError


@app.command()
def study(
    name: Annotated[
        str | None, typer.Argument(metavar="[NAME]", help="A study: a folder of studies/.")
    ] = None,
    run_all: Annotated[bool, typer.Option("--all", help="Run every study.")] = False,
    list_: Annotated[
        bool, typer.Option("--list", help="List the studies and their state.")
    ] = False,
    check: Annotated[
        bool,
        typer.Option(
            "--check",
            help="Say of each result whether it is current, and if not why, in one line; "
            "exit 1 when one is stale, missing, without provenance or made in another "
            "environment than requirements.lock.",
        ),
    ] = False,
    verbose: Annotated[
        bool, typer.Option("--verbose", "-v", help="With --check: every change, one a line.")
    ] = False,
    unlocked: Annotated[
        bool,
        typer.Option(
            "--unlocked",
            help="Run although this environment differs from "
            "requirements.lock (the result is then stale for --check).",
        ),
    ] = False,
) -> None:
    """Run studies/NAME into results/NAME (atomically, with provenance.json)."""
    from gfopt import study as lib

    chosen = [
        flag
        for flag, on in (
            ("NAME", name is not None),
            ("--all", run_all),
            ("--list", list_),
            ("--check", check),
        )
        if on
    ]
    if len(chosen) != 1:
        raise GfoptError(
            "give exactly one of NAME, --all, --list, --check"
            + (f" (got {', '.join(chosen)})" if chosen else ""),
            where="study",
        )
    root = lib.find_root()
    if name is not None or run_all:
        # NAME runs that study alone (its inputs may then be stale: --check says so);
        # --all runs each study after those it REQUIRES.
        if name is not None:
            lib.study_script(root, name)  # an unknown NAME fails before anything runs
        names = [name] if name is not None else lib.study_order(root)
        if not unlocked:
            lib.check_environment(root)  # before anything runs
        for each in names:
            typer.echo(f"running studies/{each} ...", err=True)
            folder = lib.run_study(each, root, unlocked=unlocked)
            typer.echo(f"wrote {folder.relative_to(root)}/ ({lib.FILE_NAME} included)", err=True)
        return
    statuses = {s.name: s for s in lib.check(root)}
    if list_:
        for each in lib.study_names(root):
            state = statuses[each].state if each in statuses else "missing"
            typer.echo(f"{each:22s} {state:10s} {lib.description(root, each)}")
        return
    failing = False
    for status in statuses.values():
        why = status.line()
        typer.echo(f"{status.name:22s} {status.state}" + (f": {why}" if why else ""))
        if verbose:
            for change in status.changes:
                typer.echo(f"    {change}")
        failing |= status.failing
    if failing:
        typer.echo(
            "results not current: remake them with 'gfopt study NAME' (or their "
            "benchmark) in the locked environment",
            err=True,
        )
        raise typer.Exit(1)
