"""One BLAS thread while gfopt's small linear algebra runs.

The search and the calibration solve many tiny systems (6 x 6 inverses, 96 x 96
least squares) through LAPACK, which NumPy and JAX's CPU kernels call in the
OpenBLAS that NumPy and SciPy ship.  OpenBLAS then starts a thread per core
and its idle threads spin: on two loaded cores a 96 x 96 least-squares solve
took 0.33 s instead of 7 ms, and the spinning slowed the XLA kernels around it
as much (``benchmarks/bench_search.py`` measures it).  :func:`one_blas_thread`
sets every OpenBLAS loaded in the process to one thread for a block and puts
the previous counts back.  A library that is not OpenBLAS, or a platform
without ``/proc/self/maps``, is left alone; the numbers do not depend on the
thread count of these calls (``tests/test_blas.py`` compares them).
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import os

__all__ = ["one_blas_thread"]

#: The exported names of OpenBLAS's thread-count functions: plain, and as
#: NumPy's (``scipy_openblas64_``) and SciPy's (``scipy_openblas``) wheels name them.
_PREFIXES = ("openblas", "scipy_openblas")
_SUFFIXES = ("", "64_")
#: The environment variable OpenBLAS reads when it is loaded.
ENV = "OPENBLAS_NUM_THREADS"


def _loaded_openblas() -> list[str]:
    """Paths of the OpenBLAS libraries mapped into this process (Linux; empty elsewhere)."""
    try:
        with open("/proc/self/maps", encoding="utf-8", errors="replace") as maps:
            paths = {line.split(None, 5)[-1].strip() for line in maps if "openblas" in line.lower()}
    except OSError:
        return []
    return sorted(p for p in paths if p.startswith("/") and ".so" in os.path.basename(p))


@functools.cache
def _controls(paths: tuple[str, ...]) -> tuple[tuple, ...]:
    """``(get, set)`` pairs of the thread-count functions of the libraries at `paths`."""
    found = []
    for path in paths:
        try:
            lib = ctypes.CDLL(path, mode=os.RTLD_NOLOAD | getattr(os, "RTLD_LOCAL", 0))
        except OSError:
            continue
        for prefix in _PREFIXES:
            for suffix in _SUFFIXES:
                get = getattr(lib, f"{prefix}_get_num_threads{suffix}", None)
                put = getattr(lib, f"{prefix}_set_num_threads{suffix}", None)
                if get is not None and put is not None:
                    get.restype, put.restype, put.argtypes = ctypes.c_int, None, [ctypes.c_int]
                    found.append((get, put))
                    break
            else:
                continue
            break
    return tuple(found)


@contextlib.contextmanager
def one_blas_thread():
    """Run the block with every loaded OpenBLAS at one thread; restore the counts after.

    An OpenBLAS first loaded inside the block (SciPy's, when JAX first calls
    LAPACK) reads ``OPENBLAS_NUM_THREADS``, set to 1 for the block unless the
    user set it, and keeps that one thread.
    """
    controls = _controls(tuple(_loaded_openblas()))
    previous = [get() for get, _ in controls]
    for _, put in controls:
        put(1)
    own_env = ENV not in os.environ
    if own_env:
        os.environ[ENV] = "1"
    try:
        yield
    finally:
        if own_env:
            os.environ.pop(ENV, None)
        for (_, put), n in zip(controls, previous):
            put(n)
