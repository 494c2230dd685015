"""JAX's persistent compilation cache for the search, so that a second run skips compiling.

The compiled batch solvers are keyed by JAX on the computation and the
machine; a second ``gfopt search`` of the same problem shape loads them from
disk instead of compiling them again.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["CACHE_ENV", "cache_dir", "enable_compilation_cache"]

#: Environment variable naming the cache directory; set it empty to disable the cache.
CACHE_ENV = "GFOPT_CACHE_DIR"
#: Compilations faster than this are not worth a disk entry.
MIN_COMPILE_SECONDS = 0.2


def cache_dir() -> Path | None:
    """``$GFOPT_CACHE_DIR``, else ``$XDG_CACHE_HOME/gfopt/jax`` (``~/.cache/gfopt/jax``); None if disabled."""
    if CACHE_ENV in os.environ:
        value = os.environ[CACHE_ENV]
        return Path(value) if value else None
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "gfopt" / "jax"


def enable_compilation_cache() -> Path | None:
    """Point JAX's persistent compilation cache at :func:`cache_dir`, unless already configured.

    Returns the directory in use (None when disabled).
    """
    import jax

    current = jax.config.jax_compilation_cache_dir
    if current:
        return Path(current)
    path = cache_dir()
    if path is None:
        return None
    jax.config.update("jax_compilation_cache_dir", str(path))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_SECONDS)
    return path
