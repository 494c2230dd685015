"""Embedded workers on a core each: XLA's CPU thread pools then have one thread."""

from __future__ import annotations

import contextlib
import os

from distributed import WorkerPlugin

__all__ = ["OneCorePerWorker", "pin_to_one_core"]


def pin_to_one_core(index: int) -> int | None:
    """Confine every thread of this process to one of the cores it may run on (the
    ``index``-th, round robin), and return that core (``None`` where the platform cannot).

    Threads started afterwards inherit it, so XLA's CPU thread pools, sized by the cores
    a process may use when JAX starts, have one thread.  ``XLA_FLAGS`` does not limit them:
    unpinned, a worker ran two ``tf_XLAEigen`` threads beside its task thread, used 1.3
    cores on one worker and did the same searches 1.4-1.9x slower than pinned, and two such
    workers on two cores crowded each other (``benchmarks/bench_sweep_cold.py``).
    """
    if not hasattr(os, "sched_setaffinity"):
        return None
    cores = sorted(os.sched_getaffinity(0))
    core = cores[index % len(cores)]
    for tid in os.listdir("/proc/self/task"):
        with contextlib.suppress(OSError):  # a thread that ended meanwhile
            os.sched_setaffinity(int(tid), {core})
    return core


class OneCorePerWorker(WorkerPlugin):
    """A Dask worker plugin: each embedded worker on a core of its own (:func:`pin_to_one_core`
    with the worker's name, 0, 1, ...), set up again on a worker its nanny restarts."""

    name = "gfopt-one-core-per-worker"

    def setup(self, worker) -> None:
        if isinstance(worker.name, int) and not isinstance(worker.name, bool):
            pin_to_one_core(worker.name)
