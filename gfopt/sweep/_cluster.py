"""Getting a Dask client: an embedded cluster of local processes, or an existing scheduler."""

from __future__ import annotations

import contextlib
import logging
import os
import re
import signal
import socket
import threading
from collections.abc import Iterator

from gfopt.errors import GfoptError

__all__ = [
    "DEFAULT_MEMORY_LIMIT",
    "EMBEDDED_CONFIG",
    "WORKER_ENV",
    "available_cores",
    "connect",
    "default_memory_limit",
    "worker_env",
]

#: Memory limit of each embedded worker unless told otherwise (at most the machine's
#: memory shared out between the workers).  docs/sweep.md gives the measured need.
DEFAULT_MEMORY_LIMIT = 4 * 2**30
#: The environment of an embedded cluster's worker processes: each worker has one thread
#: (``threads_per_worker=1``), so OpenBLAS and OpenMP get one thread each too; otherwise
#: every worker starts a thread pool per core and two workers on two cores slow each other
#: down.  A variable the user set is kept.  ``XLA_FLAGS`` does not size XLA's CPU thread
#: pools (a worker still ran two ``tf_XLAEigen`` threads); pinning each worker to a core
#: does (:class:`gfopt.sweep._pinning.OneCorePerWorker`, when there are no more workers
#: than cores).
WORKER_ENV = {
    "XLA_FLAGS": "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1",
    "OPENBLAS_NUM_THREADS": "1",
    "OMP_NUM_THREADS": "1",
}
#: Dask settings of an embedded cluster (its scheduler, and the workers its nannies start).
#: Saturation 1.0: a worker holds only the task it runs, so when a task takes its worker
#: down no queued neighbour is counted as a suspect with it.  No work stealing: the engine
#: places each task on the worker that runs its shape (``_engine._placement``), and Dask's
#: stealing, which does not know that a task moved to a worker without its shape's
#: compiled kernels first loads them (3-4 s for a search), moved a search on 2 of 8 runs
#: of ``benchmarks/bench_sweep_cold.py`` and made the sweep about 40 % slower.
EMBEDDED_CONFIG = {
    "distributed.scheduler.worker-saturation": 1.0,
    "distributed.scheduler.work-stealing": False,
}
_ADDRESS = re.compile(r"^(tcp|tls)://(\[[0-9a-fA-F:]+\]|[^:/\s]+):(\d{1,5})$")


def available_cores() -> int:
    """Cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def default_memory_limit(workers: int) -> int:
    """Bytes per worker: :data:`DEFAULT_MEMORY_LIMIT`, or less where the machine has less."""
    from distributed.system import MEMORY_LIMIT  # the machine's memory, or its cgroup limit

    return int(min(DEFAULT_MEMORY_LIMIT, MEMORY_LIMIT / max(1, workers)))


def _parse_address(address: str) -> tuple[str, int]:
    match = _ADDRESS.match(address)
    if match is None:
        raise GfoptError(
            "not a scheduler address; give tcp://HOST:PORT", where=f"scheduler {address}"
        )
    host, port = match.group(2).strip("[]"), int(match.group(3))
    if not 0 < port < 65536:
        raise GfoptError(f"port {port} is out of range", where=f"scheduler {address}")
    return host, port


@contextlib.contextmanager
def _workers_ignore_ctrl_c() -> Iterator[None]:
    """Start worker processes with SIGINT ignored (they inherit it), so that Ctrl-C in a
    terminal, which reaches the whole process group, stops the client alone; the client
    then closes the cluster, and the workers with it."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


@contextlib.contextmanager
def connect(
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    memory_limit: int | str | None = None,
    allowed_failures: int = 2,
    connect_timeout: float = 10.0,
) -> Iterator[object]:
    """A :class:`distributed.Client` for the sweep, closed (with its cluster) on exit.

    Args:
        scheduler: ``tcp://HOST:PORT`` of a running ``dask scheduler``; ``None``
            starts an embedded :class:`distributed.LocalCluster`.
        workers: embedded worker processes (one thread each; default: the cores).
        memory_limit: per embedded worker, bytes or a Dask size string
            (default :func:`default_memory_limit`).
        allowed_failures: how often a task may take its worker down before it
            is given up (``distributed.scheduler.allowed-failures`` of the
            embedded scheduler; an external scheduler keeps its own setting).
        connect_timeout: seconds to wait for an external scheduler.

    Raises:
        GfoptError: a malformed or unreachable scheduler address (named), or
            ``workers < 1``.
    """
    if scheduler is not None:
        if workers is not None:
            raise GfoptError(
                "an external scheduler brings its own workers; give one of the two", where="workers"
            )
        cluster, client = None, _external_client(scheduler, connect_timeout)
    else:
        cluster, client = _embedded_cluster(workers, memory_limit, allowed_failures)
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _external_client(scheduler: str, connect_timeout: float):
    """A client of the running scheduler at `scheduler`, after checking that it answers."""
    import distributed

    host, port = _parse_address(scheduler)
    try:
        socket.create_connection((host, port), timeout=connect_timeout).close()
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__.replace("Error", "").lower() or str(exc)
        raise GfoptError(
            f"cannot reach the scheduler ({reason})", where=f"scheduler {scheduler}"
        ) from None
    try:
        return distributed.Client(scheduler, timeout=connect_timeout)
    except (OSError, TimeoutError) as exc:
        raise GfoptError(
            f"cannot reach the scheduler ({' '.join(str(exc).split())})",
            where=f"scheduler {scheduler}",
        ) from None


def worker_env() -> dict[str, str]:
    """:data:`WORKER_ENV` less the variables already set in this process's environment."""
    return {k: v for k, v in WORKER_ENV.items() if k not in os.environ}


def _embedded_cluster(
    workers: int | None, memory_limit: int | str | None, allowed_failures: int
) -> tuple[object, object]:
    """``(cluster, client)``: a :class:`distributed.LocalCluster` on loopback and its client."""
    import dask
    import distributed

    n = available_cores() if workers is None else workers
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise GfoptError(f"must be at least 1, got {n}", where="workers")
    limit = default_memory_limit(n) if memory_limit is None else memory_limit
    with dask.config.set(
        {**EMBEDDED_CONFIG, "distributed.scheduler.allowed-failures": allowed_failures}
    ):
        with _workers_ignore_ctrl_c():
            cluster = distributed.LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                # The scheduler serves HTTP (health, metrics) even without a dashboard;
                # a random port on loopback, so nothing listens beyond this machine.
                dashboard_address="127.0.0.1:0",
                memory_limit=limit,
                silence_logs=logging.ERROR,
                env=worker_env(),
            )
        try:
            client = distributed.Client(cluster)
            if n <= available_cores():
                from gfopt.sweep._pinning import OneCorePerWorker

                client.register_plugin(OneCorePerWorker())
        except BaseException:
            cluster.close()
            raise
    return cluster, client
