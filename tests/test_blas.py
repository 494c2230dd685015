"""Tests of the search's compile-ahead and one-BLAS-thread blocks: same numbers, counts restored."""

from __future__ import annotations

import os
import sys
from concurrent.futures import Future

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gfopt import _blas
from gfopt.search import SearchProblem, search
from gfopt.search import _cache
from gfopt.search import _search as search_module


def _controls():
    return _blas._controls(tuple(_blas._loaded_openblas()))


@pytest.mark.skipif(sys.platform != "linux", reason="OpenBLAS is found through /proc/self/maps")
def test_one_blas_thread_sets_one_thread_and_restores_the_counts(monkeypatch):
    monkeypatch.delenv(_blas.ENV, raising=False)
    controls = _controls()
    assert controls, "NumPy's OpenBLAS was not found in /proc/self/maps"
    before = [get() for get, _ in controls]
    for _, put in controls:
        put(2)
    try:
        with _blas.one_blas_thread():
            assert [get() for get, _ in controls] == [1] * len(controls)
            assert os.environ[_blas.ENV] == "1"
        assert [get() for get, _ in controls] == [2] * len(controls)
        assert _blas.ENV not in os.environ
        monkeypatch.setenv(_blas.ENV, "2")  # the user's setting stays the user's
        with _blas.one_blas_thread():
            assert os.environ[_blas.ENV] == "2"
        assert os.environ[_blas.ENV] == "2"
    finally:
        for (_, put), n in zip(controls, before):
            put(n)


@pytest.mark.parametrize("on_disk", [False, True])
def test_prepare_compiles_once_and_the_call_runs_that_executable(tmp_path, monkeypatch, on_disk):
    monkeypatch.setattr(_cache, "exported_dir", lambda: tmp_path if on_disk else None)
    traced = []

    def f(v):
        traced.append(1)
        return (jnp.sin(v) * 2.0,)

    x = jnp.linspace(0.0, 1.0, 5)
    spec = jax.ShapeDtypeStruct(x.shape, x.dtype)
    prepared = _cache.PersistentJit(f"probe-prepare-{on_disk}", f, ("k",))
    prepared.prepare(spec)
    (compiled,) = prepared._calls.values()
    assert isinstance(compiled, jax.stages.Compiled), "prepare kept no compiled executable"
    prepared.prepare(spec)  # already there: nothing compiled again
    assert len(traced) == 1 and prepared._calls[_cache._signature((spec,))] is compiled
    out = prepared(x)[0]
    assert len(traced) == 1, "the call traced again instead of running the prepared executable"
    assert list(prepared._calls.values()) == [compiled]
    np.testing.assert_array_equal(out, _cache.PersistentJit("probe-plain", f, ("k",))(x)[0])


def test_search_gives_the_same_design_without_the_compile_thread_and_with_threaded_blas(
    monkeypatch,
):
    problem = SearchProblem(4, triaxial=True)
    ahead = search(problem, starts=32, seed=3, batch_size=32)

    def nothing_ahead(problem, batch_size):
        done = Future()
        done.set_result(None)
        return search_module.Compiled(done, done)

    monkeypatch.setattr(search_module, "_compile_ahead", nothing_ahead)
    monkeypatch.setattr(search_module, "one_blas_thread", lambda: _blas.contextlib.nullcontext())
    inline = search(problem, starts=32, seed=3, batch_size=32)
    assert inline.layout.content_hash() == ahead.layout.content_hash()
    assert inline.gdop == ahead.gdop and inline.kappa == ahead.kappa
