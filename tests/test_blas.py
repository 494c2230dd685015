"""Tests of the search's one-BLAS-thread block: the counts restored, the same numbers."""

from __future__ import annotations

import contextlib
import os
import sys

import pytest

from gfopt import _blas
from gfopt.search import SearchProblem, search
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


def test_search_gives_the_same_design_with_threaded_blas(monkeypatch):
    problem = SearchProblem(4, triaxial=True)
    one = search(problem, starts=32, seed=3, batch_size=32)
    monkeypatch.setattr(search_module, "one_blas_thread", contextlib.nullcontext)
    threaded = search(problem, starts=32, seed=3, batch_size=32)
    assert threaded.layout.content_hash() == one.layout.content_hash()
    assert threaded.gdop == one.gdop and threaded.kappa == one.kappa
