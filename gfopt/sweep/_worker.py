"""What runs on a worker: one-time process set-up, and one task to one row."""

from __future__ import annotations

import sys
import time
from typing import Any

from gfopt.sweep._kinds import KINDS
from gfopt.sweep._spec import Task
from gfopt.sweep._version import code_version

__all__ = ["error_message", "run_task", "setup_process", "worker_name"]

#: Compilations and persistent-cache hits of this process, counted by JAX's monitoring events.
_COUNTS = {"compiles": 0, "cache_hits": 0}
_READY = False


def setup_process() -> None:
    """Once per process: the persistent compilation cache, and counters of compilations.

    A worker process compiles each problem shape once (the search keeps its
    compiled solvers per problem, :func:`functools.cache`) and, with the
    persistent cache (:func:`gfopt.search.enable_compilation_cache`), a new
    worker loads what another compiled before.
    """
    global _READY
    if _READY:
        return
    import jax
    from jax import monitoring

    from gfopt.search import enable_compilation_cache

    if enable_compilation_cache() is not None:
        # Every compilation, not only those over the search's 0.2 s: a fresh worker's
        # first task needs dozens of small ones, and on a cluster every worker is fresh once.
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)

    def on_duration(name: str, _seconds: float, **_kw) -> None:
        if name == "/jax/core/compile/backend_compile_duration":
            _COUNTS["compiles"] += 1

    def on_event(name: str, **_kw) -> None:
        if name == "/jax/compilation_cache/cache_hits":
            _COUNTS["cache_hits"] += 1

    monitoring.register_event_duration_secs_listener(on_duration)
    monitoring.register_event_listener(on_event)
    _READY = True


def worker_name() -> str:
    """The Dask worker's address, or ``local`` outside a Dask worker."""
    distributed = sys.modules.get("distributed")
    if distributed is not None:
        try:
            return str(distributed.get_worker().address)
        except ValueError:
            pass
    return "local"


def error_message(exc: BaseException) -> str:
    """`exc` as one line: a GfoptError's own text, otherwise ``Type: first line``."""
    from gfopt.errors import GfoptError

    text = " ".join(str(exc).split())
    if isinstance(exc, GfoptError):
        return text
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def run_task(task: Task, client_version: str) -> dict[str, Any]:
    """Run `task`; its row (``status`` ``ok``, or ``error`` with the one-line message).

    A task never raises: whatever goes wrong in it is its row's ``error``, so a
    sweep goes on.  A worker whose gfopt differs from the client's refuses
    the task (its numbers would not be the ones the key promises).
    """
    setup_process()
    kind = KINDS[task.kind]
    before = dict(_COUNTS)
    t0 = time.perf_counter()
    results: dict[str, Any] = {}
    status, error = "ok", None
    version = code_version()
    if version != client_version:
        status = "error"
        error = (
            f"worker {worker_name()} runs other gfopt code (version {version}, "
            f"the client has {client_version}); install the same gfopt on every worker"
        )
    else:
        try:
            results = kind.run(task.inputs)
        except Exception as exc:  # noqa: BLE001 - recorded in the row, the sweep goes on
            status, error = "error", error_message(exc)
    row: dict[str, Any] = {"index": task.index, "key": task.key, "status": status, "error": error}
    row.update(task.params)
    row.update({c.name: results.get(c.name) for c in kind.results})
    row.update(
        seconds=time.perf_counter() - t0,
        worker=worker_name(),
        jax_compiles=_COUNTS["compiles"] - before["compiles"],
        jax_cache_hits=_COUNTS["cache_hits"] - before["cache_hits"],
        code_version=version,
    )
    return row
