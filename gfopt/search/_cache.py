"""Persistent caches for the search, so that a second run skips compiling and re-solving.

The compiled batch solvers are keyed by JAX on the computation and the
machine; a second ``gfopt search`` of the same problem shape loads them from
disk instead of compiling them again, and (:class:`PersistentJit`) loads the
exported computation instead of tracing the Python code again.
:func:`cached_arrays` keeps the convex relaxations' solver output (weights
and multipliers) beside them: the relaxation's bound is then evaluated again
from those numbers (it is valid for any dual point), so a cached entry can
only save time, never change what is claimed.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import os
from pathlib import Path

from gfopt._atomic import write_bytes_atomic

__all__ = ["CACHE_ENV", "PersistentJit", "cache_dir", "cached_arrays", "enable_compilation_cache"]

#: Environment variable naming the cache directory; set it empty to disable the cache.
CACHE_ENV = "GFOPT_CACHE_DIR"
#: Every compilation gets a disk entry: JAX's default (1 s) leaves the many
#: small ones (scorers, geometry, Newton steps) to be compiled again each run,
#: and on a loaded machine they add up to most of a warm run.
MIN_COMPILE_SECONDS = 0.0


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
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return path


def _cache_base() -> Path | None:
    """JAX's compilation cache directory while it is on (JAX imported and configured), else None."""
    import sys

    jax = sys.modules.get("jax")  # the cache can be configured only once JAX is imported
    base = jax.config.jax_compilation_cache_dir if jax is not None else None
    return Path(base) if base else None


def exported_dir() -> Path | None:
    """``<compilation cache>/exported`` while JAX's compilation cache is on, else None."""
    base = _cache_base()
    return base / "exported" if base is not None else None


def _versions_digest(h, dists) -> None:
    """Feed ``name=version`` of each installed distribution in `dists` (the name alone if absent) into `h`."""
    import importlib.metadata

    for dist in dists:
        try:
            h.update(f"{dist}={importlib.metadata.version(dist)}".encode())
        except importlib.metadata.PackageNotFoundError:
            h.update(dist.encode())


def _array_digest(h, value) -> None:
    """Feed `value` (arrays, numbers, strings, nested tuples) into hash `h`, unambiguously."""
    import numpy as np

    if isinstance(value, (tuple, list)):
        h.update(f"({len(value)}".encode())
        for v in value:
            _array_digest(h, v)
        h.update(b")")
    elif isinstance(value, np.ndarray):
        a = np.ascontiguousarray(value)
        h.update(f"a{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    else:
        h.update(f"v{value!r};".encode())


def cached_arrays(name: str, key, compute, *, versions: tuple[str, ...] = ()):
    """``compute()`` (a dict of NumPy arrays), kept on disk while the compilation cache is on.

    The entry ``<cache>/<name>/<digest>.npz`` is named by the hash of `key`
    (arrays, numbers and strings), of gfopt's source and of the versions of
    the `versions` distributions, so another input, an edited gfopt or
    another solver never reads a stale entry.  With the cache off, or an
    entry that cannot be read, this is just ``compute()``.  Returns
    ``(arrays, from_cache)``.
    """
    import io

    import numpy as np

    base = _cache_base()
    if base is None:
        return compute(), False
    h = hashlib.sha256()
    _array_digest(h, (name, key, _source_digest()))
    _versions_digest(h, versions)
    path = base / name / f"{h.hexdigest()[:32]}.npz"
    if path.is_file():
        try:
            with np.load(path, allow_pickle=False) as data:
                return {k: data[k] for k in data.files}, True
        except (OSError, ValueError, KeyError):  # an unreadable entry is computed again below
            pass
    arrays = compute()
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_bytes_atomic(path, buffer.getvalue())
    except OSError:  # a read-only cache still works, it is just not kept
        pass
    return arrays, False


@functools.cache
def _source_digest() -> str:
    """Hash of gfopt's own source and the numeric packages' versions: an exported function's validity."""
    h = hashlib.sha256()
    root = Path(__file__).resolve().parents[1]
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    _versions_digest(h, ("jax", "jaxlib", "equinox", "lineax", "optimistix"))
    return h.hexdigest()


class PersistentJit:
    """A jitted function whose traced and lowered form is kept on disk, next to the compilation cache.

    JAX's compilation cache saves compiling, but every process still traces
    the Python function to find the cache key, and for the batch solvers
    that tracing is seconds.  With the cache enabled, the first call for each
    argument signature exports the function (``jax.export``) into
    ``<cache>/exported/``; later processes deserialise it and call it, so
    nothing is traced again.  The file name hashes `name`, `key`, the
    argument shapes and dtypes, the platform and :func:`_source_digest`, so
    an edited gfopt or another JAX never reads a stale entry.  Without the
    cache this is the plain ``jax.jit(fn)``.

    `fn` takes arrays and returns a tuple of arrays, or an instance of
    `out_type` (a dataclass, such as an equinox Module, or a NamedTuple),
    which is passed through the export as the tuple of its fields.
    """

    def __init__(self, name: str, fn, key, out_type=None):
        import jax

        self.name, self.key, self.out_type = name, repr(key), out_type
        if out_type is None:
            flat = fn
        elif dataclasses.is_dataclass(out_type):
            names = [f.name for f in dataclasses.fields(out_type)]

            def flat(*args):
                out = fn(*args)
                return tuple(getattr(out, n) for n in names)
        else:

            def flat(*args):
                return tuple(fn(*args))

        self.jitted = jax.jit(flat)
        self._calls: dict = {}

    def __call__(self, *args):
        out = self._call(*args)
        return out if self.out_type is None else self.out_type(*out)

    def _call(self, *args):
        import jax

        folder = exported_dir()
        if folder is None:
            return self.jitted(*args)
        args = tuple(jax.numpy.asarray(a) for a in args)
        signature = tuple((a.shape, str(a.dtype)) for a in args)
        call = self._calls.get(signature)
        if call is None:
            call = self._calls[signature] = self._load(folder, args, signature)
        return call(*args)

    def _load(self, folder: Path, args, signature):
        import jax
        from jax import export

        platform = jax.default_backend()
        digest = hashlib.sha256(
            repr((self.name, self.key, signature, platform, _source_digest())).encode()
        ).hexdigest()[:32]
        path = folder / f"{self.name}-{digest}.bin"
        exported = None
        if path.is_file():
            try:
                exported = export.deserialize(bytearray(path.read_bytes()))
            except Exception:  # an unreadable entry is exported again below
                exported = None
        if exported is None:
            exported = export.export(self.jitted)(*args)
            try:
                folder.mkdir(parents=True, exist_ok=True)
                write_bytes_atomic(path, bytes(exported.serialize()))
            except OSError:  # a read-only cache still works, it is just not kept
                pass
        return jax.jit(exported.call)
