"""The engine: tasks onto Dask workers, rows into the result table, provenance beside it."""

from __future__ import annotations

import contextlib
import dataclasses
import datetime
import os
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from gfopt.errors import GfoptError
from gfopt.sweep._cluster import connect
from gfopt.sweep._kinds import KINDS
from gfopt.sweep._spec import SweepSpec
from gfopt.sweep._store import ResultTable, write_provenance
from gfopt.study.provenance import find_root, git_state
from gfopt.sweep._version import code_version, package_versions
from gfopt.sweep._worker import error_message, run_task, setup_process

__all__ = [
    "Engine",
    "SweepPlan",
    "SweepReport",
    "add_engine_arguments",
    "plan_sweep",
    "run_sweep",
    "validate_tasks",
]

Progress = Callable[[int, int], None]


@dataclasses.dataclass(frozen=True)
class SweepReport:
    """What a sweep did.

    Attributes:
        directory, table: the output folder and its result table.
        total: tasks in the grid.  skipped: tasks that already had a row.
        ok, errors: rows written by this run, by status.
        wall_seconds: this run's wall time.  scheduler: the scheduler's address.
        workers: workers that were connected when the tasks were submitted.
        superseded: rows of other code versions or specs moved out of the table
            (to ``superseded.FMT``) by this run.
        start_seconds: of `wall_seconds`, the time until the workers were ready
            (cluster start, connection, each worker's imports).
    """

    directory: Path
    table: Path
    total: int
    skipped: int
    ok: int
    errors: int
    wall_seconds: float
    scheduler: str | None
    workers: int
    superseded: int = 0
    start_seconds: float = 0.0

    @property
    def all_failed(self) -> bool:
        """Every task this run ran failed (and it ran at least one)."""
        return self.errors > 0 and self.ok == 0


@dataclasses.dataclass(frozen=True)
class SweepPlan:
    """What :func:`run_sweep` would do (``gfopt sweep --dry-run``).

    Attributes:
        total: tasks in the grid.  done: of them, those with an ``ok`` row.
        todo: the tasks to run, in grid order.  superseded: rows of other
            code versions or specs that would be moved out of the table.
        table: the result table's path.
    """

    total: int
    done: int
    todo: list
    superseded: int
    table: Path


def validate_tasks(spec: SweepSpec, tasks: Sequence | None = None) -> None:
    """Refuse a spec with a task the serial command would refuse (its checks, none of the work).

    Raises:
        GfoptError: naming the spec, the task (index and grid values) and the option.
    """
    kind = spec.task_kind
    for task in spec.tasks() if tasks is None else tasks:
        try:
            kind.validate(task.inputs)
        except GfoptError as exc:
            values = ", ".join(f"{k} = {task.params[k]!r}" for k in spec.grid)
            where = f"{spec.source}: task {task.index} ({values})"
            raise GfoptError(
                exc.message, where=f"{where}: {exc.where}" if exc.where else where
            ) from None


def plan_sweep(
    spec: SweepSpec, directory: str | Path, *, table_format: str | None = None
) -> SweepPlan:
    """What a run of `spec` in `directory` would do; it checks every task and writes nothing."""
    tasks = spec.tasks(code_version())
    validate_tasks(spec, tasks)
    table = ResultTable(Path(directory), spec.task_kind, table_format)
    _, other = table.split(tasks)
    done = {k for k in table.done_keys() if k not in set(other)}
    return SweepPlan(
        total=len(tasks),
        done=len(done),
        todo=[t for t in tasks if t.key not in done],
        superseded=len(other),
        table=table.path,
    )


def _now() -> str:
    return datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")


def _dask_outcomes(
    client, futures: list, position: int | None = None
) -> Iterator[tuple[int, bool, Any]]:
    """``(position, ok, value or one-line message)`` for `futures`, as they finish
    (`position`: that of a single future)."""
    import distributed

    positions = {f.key: i for i, f in enumerate(futures)}
    for future in distributed.as_completed(futures):
        i = positions[future.key] if position is None else position
        if future.status == "finished":
            yield i, True, future.result()
        else:
            exc = future.exception()
            if isinstance(exc, distributed.KilledWorker):
                message = (
                    f"the worker running this task died {exc.allowed_failures + 1} times "
                    f"(last: {exc.last_worker.address if exc.last_worker else 'unknown'}); "
                    "given up"
                )
            else:
                message = error_message(exc)
            yield i, False, message
        future.release()


def run_sweep(
    spec: SweepSpec,
    directory: str | Path,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    retries: int = 2,
    memory_limit: int | str | None = None,
    table_format: str | None = None,
    progress: Progress | None = None,
    command: Sequence[str] | None = None,
    connect_timeout: float = 10.0,
    flush_seconds: float = 1.0,
    task_timeout: float | None = None,
) -> SweepReport:
    """Run every task of `spec` that `directory` has no row for, on Dask workers.

    Rows go to ``directory/results.parquet`` (or ``.csv``) as tasks finish,
    rewritten atomically at most every `flush_seconds`; ``provenance.json``
    records the command, commit, seeds, versions and wall time of each run.

    Args:
        spec: the checked spec (:func:`gfopt.sweep.load_spec`).
        directory: the output folder; rows already there (same key: same
            parameters, same files, same code version) are kept and skipped.
        scheduler: ``tcp://HOST:PORT`` of a running ``dask scheduler``, or
            ``None`` for an embedded cluster of `workers` local processes.
        workers: embedded worker processes (default: one per core).
        retries: how often a task whose worker dies is run again (embedded
            cluster).  A task that raises is not retried: it gets an error
            row with the one-line message, and a rerun of the sweep tries it again.
        memory_limit: per embedded worker (default 4 GiB or the machine's
            memory shared out); a worker past it is restarted by its nanny.
        table_format: ``parquet`` or ``csv`` (default: the existing table's, else Parquet).
        progress: ``callback(done, total)`` after each row.
        command: recorded in provenance (default ``sys.argv``).
        task_timeout: seconds a task may run on its worker; past it the task
            gets an error row and its worker is restarted (``None``: no limit).

    Every task is checked as the serial command checks its options before any
    cluster starts.  The table keeps one row per task of `spec`, in grid order:
    rows of other code versions or of other specs are moved to
    ``superseded.FMT``.  A SIGTERM stops the sweep as Ctrl-C does; a run
    killed outright is marked ``interrupted`` by the next one.

    Raises:
        GfoptError: a task the serial command would refuse, an unreachable
            scheduler, an output folder of another sweep kind, an unwritable folder.
        KeyboardInterrupt: after writing every finished row and the provenance.
    """
    if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
        raise GfoptError(f"must be zero or more, got {retries}", where="retries")
    if task_timeout is not None and not (task_timeout > 0):
        raise GfoptError(
            f"must be a positive number of seconds, got {task_timeout}", where="task timeout"
        )
    t0 = time.perf_counter()
    directory = Path(directory)
    version = code_version()
    tasks = spec.tasks(version)
    validate_tasks(spec, tasks)
    table = ResultTable(directory, spec.task_kind, table_format)
    superseded = table.prune(tasks)
    done = table.done_keys()
    todo = [t for t in tasks if t.key not in done]
    report = progress or (lambda *_: None)
    record = _provenance_record(
        spec,
        table,
        version,
        command,
        n_tasks=len(tasks),
        n_todo=len(todo),
        scheduler=scheduler,
        workers=workers,
        retries=retries,
        memory_limit=memory_limit,
    )
    record["run"].update(superseded=superseded, task_timeout=task_timeout)
    table.flush()
    write_provenance(directory, record)
    counts = {"ok": 0, "error": 0}
    address, n_workers, status, started = scheduler, 0, "interrupted", 0.0
    try:
        with _sigterm_interrupts():
            report(0, len(todo))
            if todo:
                table.prepare()
                with connect(
                    scheduler=scheduler,
                    workers=workers,
                    memory_limit=memory_limit,
                    allowed_failures=retries,
                    connect_timeout=connect_timeout,
                ) as client:
                    address = client.scheduler.address
                    n_workers = len(client.scheduler_info()["workers"])
                    _warm_workers(client)
                    started = time.perf_counter() - t0
                    record["run"].update(
                        scheduler=address, workers=n_workers, start_seconds=round(started, 3)
                    )
                    _run_tasks(
                        client,
                        spec.kind,
                        todo,
                        version,
                        table=table,
                        counts=counts,
                        flush_seconds=flush_seconds,
                        report=report,
                        task_timeout=task_timeout,
                    )
            status = "complete"
    finally:
        table.flush()
        record["run"].update(
            ok=counts["ok"],
            errors=counts["error"],
            status=status,
            finished=_now(),
            wall_seconds=round(time.perf_counter() - t0, 3),
        )
        write_provenance(directory, record)
    return SweepReport(
        directory=directory,
        table=table.path,
        total=len(tasks),
        skipped=len(tasks) - len(todo),
        ok=counts["ok"],
        errors=counts["error"],
        wall_seconds=time.perf_counter() - t0,
        scheduler=address,
        workers=n_workers,
        superseded=superseded,
        start_seconds=started,
    )


@contextlib.contextmanager
def _sigterm_interrupts():
    """In the main thread, a SIGTERM raises KeyboardInterrupt (the rows and the provenance
    are then written as after Ctrl-C)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise KeyboardInterrupt(f"signal {signum}")

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _warm_workers(client) -> None:
    """Each worker's one-time set-up (JAX, the compilation cache), all at once before the
    tasks: the start-up is then measured apart from the work."""
    client.run(setup_process)


def _provenance_record(
    spec: SweepSpec,
    table: ResultTable,
    version: str,
    command: Sequence[str] | None,
    *,
    n_tasks: int,
    n_todo: int,
    scheduler: str | None,
    workers: int | None,
    retries: int,
    memory_limit: int | str | None,
) -> dict[str, Any]:
    """``provenance.json`` as a run starts; its ``run`` entry is updated as it goes."""
    run: dict[str, Any] = {
        "started": _now(),
        "command": list(sys.argv if command is None else command),
        "git": git_state(find_root(Path(__file__).parent)),
        "code_version": version,
        "seeds": spec.seeds(),
        "packages": package_versions(),
        "python": sys.version.split()[0],
        "scheduler": scheduler or "embedded LocalCluster (127.0.0.1)",
        "workers": workers,
        "retries": retries,
        "memory_limit": memory_limit,
        "tasks": n_tasks,
        "skipped": n_tasks - n_todo,
        "ok": 0,
        "errors": 0,
        "status": "running",
        "pid": os.getpid(),
        "host": socket.gethostname(),
    }
    return {
        "format": "gfopt-sweep-provenance",
        "version": 1,
        "sweep": spec.name,
        "kind": spec.kind,
        "spec_file": spec.source,
        "spec": spec.as_dict(),
        "table": table.path.name,
        "run": run,
    }


def _run_tasks(
    client,
    kind: str,
    todo: list,
    version: str,
    *,
    table: ResultTable,
    counts: dict[str, int],
    flush_seconds: float,
    report: Progress,
    task_timeout: float | None = None,
) -> None:
    """Submit `todo` to `client` and add each row to `table` as its task finishes.

    The table is flushed at most every `flush_seconds`; `counts` (rows by
    status) is updated row by row, so that an interrupted run still records
    what it wrote.  The tasks left are cancelled on the way out.
    """
    placement = _placement(client, KINDS[kind], todo)
    futures = [
        client.submit(
            run_task,
            task,
            version,
            key=f"gfopt-{kind}-{task.key}",
            pure=False,
            **({"workers": [placement[i]], "allow_other_workers": True} if placement else {}),
        )
        for i, task in enumerate(todo)
    ]
    last = time.perf_counter()
    outcomes = (
        _dask_outcomes(client, futures)
        if task_timeout is None
        else _timed_outcomes(client, futures, task_timeout)
    )
    try:
        for n, (i, ok, value) in enumerate(outcomes, 1):
            row = value if ok else _failed_row(todo[i], value, version)
            counts[row["status"]] += 1
            table.add(row)
            if time.perf_counter() - last >= flush_seconds:
                table.flush()
                last = time.perf_counter()
            report(n, len(todo))
    finally:
        client.cancel(futures)


def _placement(client, kind, todo: list) -> list[str | None] | None:
    """A preferred worker for each task of `todo`, so that each worker gets as few shapes as
    the balance allows (``None``: one worker, or a kind without shapes).

    Shapes are dealt out largest first to the least loaded worker; a shape with more
    tasks than a worker's share is split.  The preference is loose: a task goes to
    another worker when its own is gone, and idle workers may steal.
    """
    if kind.shape is None:
        return None
    workers = sorted(client.scheduler_info()["workers"])
    if len(workers) < 2:
        return None
    groups: dict[tuple, list[int]] = {}
    for i, task in enumerate(todo):
        groups.setdefault(kind.shape(task.params), []).append(i)
    share = -(-len(todo) // len(workers))  # ceil
    load = dict.fromkeys(workers, 0)
    out: list[str | None] = [None] * len(todo)
    for members in sorted(groups.values(), key=len, reverse=True):
        members = list(members)
        while members:
            worker = min(workers, key=lambda w: (load[w], w))
            take = members[: max(1, share - load[worker])]
            members = members[len(take) :]
            for i in take:
                out[i] = worker
            load[worker] += len(take)
    return out


def _timed_outcomes(client, futures: list, timeout: float) -> Iterator[tuple[int, bool, Any]]:
    """:func:`_dask_outcomes`, and a task that runs past `timeout` seconds on its worker
    gives ``(position, False, message)``; its worker is restarted to stop it."""
    import distributed

    position = {f.key: i for i, f in enumerate(futures)}
    pending = {f.key: f for f in futures}
    began: dict[str, float] = {}
    while pending:
        try:
            distributed.wait(
                list(pending.values()), timeout=min(0.5, timeout), return_when="FIRST_COMPLETED"
            )
        except TimeoutError:
            pass
        for future in [f for f in pending.values() if f.done()]:
            del pending[future.key]
            yield from _dask_outcomes(client, [future], position=position[future.key])
        now = time.perf_counter()
        processing = client.processing()
        for worker, keys in processing.items():
            for key in keys:
                if key in pending:
                    began.setdefault(key, now)
                    if now - began[key] > timeout:
                        future = pending.pop(key)
                        future.cancel()
                        client.restart_workers([worker])
                        yield (
                            position[key],
                            False,
                            f"timed out after {timeout:g} s (task timeout); its worker "
                            "was restarted",
                        )


def _failed_row(task, message: str, version: str) -> dict[str, Any]:
    """The error row of a task that did not return (its worker died, or it was lost)."""
    return {
        "index": task.index,
        "key": task.key,
        "status": "error",
        "error": message,
        **task.params,
        "seconds": None,
        "worker": None,
        "jax_compiles": None,
        "jax_cache_hits": None,
        "code_version": version,
    }


def _ship_by_value(fn: Callable) -> None:
    """Let workers unpickle `fn` when its module is a script, not an installed package."""
    import cloudpickle

    module = sys.modules.get(getattr(fn, "__module__", "") or "")
    if module is None or module.__name__ == "__main__":
        return  # cloudpickle already sends __main__'s functions by value
    if module.__name__.split(".")[0] == "gfopt":
        return
    path = getattr(module, "__file__", "") or ""
    if "site-packages" in path or "dist-packages" in path:
        return
    cloudpickle.register_pickle_by_value(module)


class Engine:
    """Where a study's many calls run: here, on an embedded cluster, or on a running scheduler.

    The engine of :func:`run_sweep` for code that maps a function over many
    inputs (the studies' Monte Carlo)::

        engine = Engine(workers=4)
        ends = engine.map(one_run, [(layout, seed) for seed in range(100)])
        engine.close()

    (or ``with Engine(...) as engine:``).  With neither `scheduler` nor
    `workers` the calls run in this process, one after another; with
    ``workers=N`` on an embedded cluster of N processes, started at the first
    :meth:`map` and kept until :meth:`close`; with ``scheduler`` on an
    existing cluster.  The other arguments are :func:`run_sweep`'s.
    """

    def __init__(
        self,
        *,
        scheduler: str | None = None,
        workers: int | None = None,
        retries: int = 2,
        memory_limit: int | str | None = None,
        connect_timeout: float = 10.0,
    ) -> None:
        self.local = scheduler is None and workers is None
        self._connect = dict(
            scheduler=scheduler,
            workers=workers,
            memory_limit=memory_limit,
            allowed_failures=retries,
            connect_timeout=connect_timeout,
        )
        self._context = None
        self.client = None

    @classmethod
    def from_args(cls, args) -> Engine:
        """The engine that :func:`add_engine_arguments`' options ask for."""
        return cls(scheduler=args.scheduler, workers=args.workers)

    def __enter__(self) -> Engine:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Close the client and the embedded cluster (if one was started)."""
        if self._context is not None:
            context, self._context, self.client = self._context, None, None
            context.__exit__(None, None, None)

    def map(self, fn: Callable, calls: Sequence[tuple]) -> list:
        """``[fn(*args) for args in calls]``, in the order of `calls` wherever they ran.

        Raises:
            GfoptError: a call failed on a worker (its one-line message and
                position), or the scheduler cannot be reached.
        """
        if self.local:
            return [fn(*args) for args in calls]
        if self.client is None:
            context = connect(**self._connect)
            self.client = context.__enter__()
            self._context = context
        _ship_by_value(fn)
        results: list = [None] * len(calls)
        futures = [self.client.submit(_call, fn, args, pure=False) for args in calls]
        try:
            for i, ok, value in _dask_outcomes(self.client, futures):
                if not ok:
                    raise GfoptError(value, where=f"{getattr(fn, '__name__', 'task')} call {i}")
                results[i] = value
        finally:
            self.client.cancel(futures)
        return results


def add_engine_arguments(parser) -> None:
    """Add ``--scheduler`` and ``--workers`` (see :class:`Engine`) to an argparse parser."""
    group = parser.add_argument_group("where the Monte Carlo runs (docs/sweep.md)")
    where = group.add_mutually_exclusive_group()
    where.add_argument(
        "--scheduler",
        metavar="tcp://HOST:PORT",
        help="a running dask scheduler (default: this process)",
    )
    where.add_argument(
        "--workers", type=int, metavar="N", help="an embedded cluster of N worker processes"
    )


def _call(fn: Callable, args: tuple):
    setup_process()
    return fn(*args)
