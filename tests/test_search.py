"""Tests of the layout search: bounds, exact search, continuous search, determinism."""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import gfopt
from gfopt import catalogue
from gfopt.errors import GfoptError
from gfopt.search import (
    SearchProblem,
    candidate_set,
    certified_bound,
    exact_search,
    proper_axis_rotations,
    relax,
    search,
)
from gfopt.rotations import quaternion_to_matrix as quaternion_to_rotation
from gfopt.search._model import DesignSpace

SQRT_9_8 = math.sqrt(9 / 8)


def _gdop(positions, directions) -> float:
    J = np.asarray(gfopt.regression_matrix(positions, directions))
    return float(np.sqrt(np.trace(np.linalg.inv(J.T @ J))))


# -- the design space -------------------------------------------------------------
def test_rotations_are_the_24_proper_axis_rotations():
    rots = proper_axis_rotations()
    assert rots.shape == (24, 3, 3)
    assert np.allclose(rots[0], np.eye(3))
    for R in rots:
        assert np.allclose(R @ R.T, np.eye(3)) and np.isclose(np.linalg.det(R), 1.0)
    assert len({tuple(R.ravel()) for R in rots}) == 24


@settings(max_examples=25, deadline=None)
@given(
    centre=st.lists(st.floats(-1, 1), min_size=3, max_size=3),
    q=st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda v: np.linalg.norm(v) > 0.1),
)
def test_chip_rotation_changes_neither_information_nor_coupling(centre, q):
    """J -> blockdiag(R) J for a chip: J^T J and C = S K are unchanged (docs/search.md)."""
    others = np.array([[1.0, 1, 1], [-1, -1, 1], [1, -1, -1]])
    centres = np.vstack([others, centre])
    base = np.broadcast_to(np.eye(3), (4, 3, 3))
    R = np.asarray(quaternion_to_rotation(jnp.asarray(q)))
    rotated = base.copy()
    rotated[3] = R @ base[3]

    def mats(triads):
        pos = np.repeat(centres, 3, axis=0)
        dirs = np.asarray(triads).reshape(-1, 3)
        J = np.asarray(gfopt.regression_matrix(pos, dirs))
        return J.T @ J, np.asarray(gfopt.coupling_matrix(pos, dirs))

    (M0, C0), (M1, C1) = mats(base), mats(rotated)
    assert np.allclose(M0, M1, atol=1e-12)
    assert np.allclose(C0, C1, atol=1e-9)


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_parameterisation_stays_on_the_mount_set(seed):
    import jax

    for mount in ("surface", "edges", "interior"):
        p = SearchProblem(6, mount=mount, decouple="none")
        space = DesignSpace(p)
        x, s, a = space.random_starts(jax.random.PRNGKey(seed), 1)
        x = x[0] * 7.3  # anywhere in parameter space
        pos, dirs = (np.asarray(v) for v in space.geometry(x, s[0], a[0]))
        assert np.all(np.abs(pos) <= 1 + 1e-12)
        assert np.allclose(np.linalg.norm(dirs, axis=1), 1.0)
        on_boundary = np.isclose(np.max(np.abs(pos), axis=1), 1.0)
        if mount == "surface":
            assert on_boundary.all()
        if mount == "edges":
            assert (np.sum(np.isclose(np.abs(pos), 1.0), axis=1) >= 2).all()


# -- bounds -----------------------------------------------------------------------
def test_relaxation_bounds_every_selection_from_its_candidates():
    """The A-optimal relaxation value is <= GDOP of random N-subsets of its candidates."""
    p = SearchProblem(8, decouple="none")
    cands = candidate_set(p, per_edge=3)
    rel = relax(p, candidates=cands, decoupled=False)
    rng = np.random.default_rng(1)
    j = np.concatenate(
        [np.cross(cands.points[cands.point_of], cands.directions), cands.directions], 1
    )
    checked = 0
    for _ in range(400):
        idx = rng.choice(len(j), 8, replace=False)
        M = j[idx].T @ j[idx]
        if np.linalg.eigvalsh(M)[0] < 1e-9:
            continue
        checked += 1
        assert rel.value <= math.sqrt(np.trace(np.linalg.inv(M))) + 1e-12
    assert checked > 50
    # The rounded design comes from the candidates and is no better than the bound.
    picked = rel.rounded(8)
    assert len(set(picked.tolist())) == 8
    assert rel.value >= gfopt.gdop_lower_bound(8) - 1e-6


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_certified_bound_holds_for_random_surface_layouts(seed):
    p = SearchProblem(12, decouple="none")
    rel = _surface_relaxation()
    Minv = np.linalg.inv(rel.information)
    bound = _certificate(p, Minv @ Minv)
    rng = np.random.default_rng(seed)
    pos = rng.uniform(-1, 1, (12, 3))
    face = rng.integers(0, 3, 12)
    pos[np.arange(12), face] = rng.choice([-1.0, 1.0], 12)
    dirs = rng.normal(size=(12, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    assert bound <= _gdop(pos, dirs)


_CACHE: dict = {}


def _surface_relaxation():
    if "rel" not in _CACHE:
        _CACHE["rel"] = relax(SearchProblem(12, decouple="none"), decoupled=False)
    return _CACHE["rel"]


def _certificate(p, Y):
    if "cert" not in _CACHE:
        _CACHE["cert"] = certified_bound(p, Y)
    return _CACHE["cert"]


def test_certified_bound_is_close_to_the_analytic_bound_on_the_surface():
    rel = _surface_relaxation()
    assert abs(rel.value - 1.0) < 1e-5  # the analytic bound is attained by weighted designs
    Minv = np.linalg.inv(rel.information)
    cert = _certificate(SearchProblem(12, decouple="none"), Minv @ Minv)
    assert 0.99 < cert <= 1.0


@pytest.mark.parametrize("n", [6, 9, 12, 24])
def test_analytic_bound_refines_the_numeric_layer_bound(n):
    from gfopt.search import analytic_bound

    general = gfopt.gdop_lower_bound(n)
    free = dict(decouple="none")
    assert analytic_bound(SearchProblem(n, **free)) == pytest.approx(general)
    assert analytic_bound(SearchProblem(n, aligned=True, **free)) > general
    if n <= 18:  # the face centres hold at most 18 elements
        assert analytic_bound(SearchProblem(n, mount="faces", **free)) > general
    assert analytic_bound(SearchProblem(4, triaxial=True)) == pytest.approx(
        gfopt.gdop_lower_bound(12, triaxial=True)
    )


def test_aligned_relaxation_shows_axis_directions_cannot_beat_the_paper():
    """With axis directions and 12 elements the relaxation gives sqrt(9/8), the paper's value."""
    p = SearchProblem(12, aligned=True, decouple="none")
    rel = relax(p, decoupled=False)
    assert rel.value == pytest.approx(SQRT_9_8, rel=1e-6)
    paper = gfopt.analyse(catalogue.load("hm2017-proposed"))
    assert rel.value <= paper.gdop + 1e-9


# -- exact (finite) search ----------------------------------------------------------
def test_exact_search_four_chips_at_corners_is_the_tetrahedron():
    res = exact_search(SearchProblem(4, triaxial=True, mount="corners"))
    assert res.feasible and res.designs == math.comb(8, 4)
    assert math.sqrt(res.objective) == pytest.approx(SQRT_9_8, abs=1e-12)
    c = res.positions
    # alternate corners: the product of coordinates has one sign
    assert len({float(np.prod(v)) for v in c}) == 1


def test_exact_search_reports_infeasible_decoupling():
    res = exact_search(SearchProblem(7, mount="faces", aligned=True))
    assert not res.feasible and res.feasible_designs == 0
    # the returned layout is the best coupled one
    coupled = exact_search(SearchProblem(7, mount="faces", aligned=True, decouple="none"))
    assert res.objective == pytest.approx(coupled.objective)


def test_search_marks_recursive_layout_when_nothing_decouples(tmp_path):
    r = search(SearchProblem(7, mount="faces", aligned=True), seed=0)
    assert not r.feasible
    assert r.layout.source.get("recursive") is True
    assert "recursive" in r.layout.notes
    assert r.metrics.coupling_label != "none"
    # No decoupled design exists: no exact optimum, no optimality gap.
    assert r.bounds.exact is None and r.gap is None
    # decided exactly (the points and axes are exact numbers): coupled
    assert r.check.kind == "exact" and not (r.check.angular and r.check.linear)
    assert max(r.check.residual) > 0.1
    assert r.summary()["gap"] is None


# -- continuous search ----------------------------------------------------------
@pytest.fixture(scope="module")
def chips4():
    return search(SearchProblem(4, triaxial=True), starts=32, seed=3, batch_size=32)


def test_four_triaxial_chips_reach_the_optimum_decoupled(chips4):
    assert chips4.feasible
    assert abs(chips4.gdop - SQRT_9_8) < 1e-6
    assert chips4.metrics.coupling_label == "none"
    assert chips4.gdop >= chips4.bounds.best - 1e-9
    assert chips4.bounds.analytic == pytest.approx(SQRT_9_8)
    # the exact layer proves the decoupling of the output, whose values are exact
    assert chips4.check.kind == "exact" and chips4.check.max_snap_distance == 0.0
    assert chips4.check.angular and chips4.check.linear
    assert chips4.gap == pytest.approx(0.0, abs=1e-9)
    from gfopt import symbolic

    exact = symbolic.analyse(chips4.layout, snap=True)
    assert exact.decoupled_angular and exact.decoupled_linear


def test_search_is_deterministic_under_a_seed(chips4):
    again = search(SearchProblem(4, triaxial=True), starts=32, seed=3, batch_size=32)
    assert again.layout.geometry_equal(chips4.layout)
    assert again.layout.content_hash() == chips4.layout.content_hash()


def test_six_elements_small_budget_respects_bounds():
    r = search(SearchProblem(6, decouple="angular"), starts=16, seed=1, batch_size=16)
    assert r.layout.n_sensors == 6
    assert r.bounds.relaxation is not None
    # bound <= found, and the found value is what the numeric layer says
    assert r.bounds.best <= r.gdop + 1e-9
    assert r.bounds.relaxation_uncoupled <= r.gdop + 1e-9
    assert r.gdop == pytest.approx(_gdop(r.layout.positions, r.layout.directions), rel=1e-12)
    if r.feasible:
        assert r.metrics.decoupled_angular
        assert np.max(np.abs(r.metrics.coupling[:3])) < 1e-9
    assert np.all(np.isclose(np.max(np.abs(r.layout.positions), axis=1), 1.0))


# -- problem validation -----------------------------------------------------------
@pytest.mark.parametrize(
    "kwargs, where",
    [
        (dict(n_units=5), "--sensors"),
        (dict(n_units=6), "--decouple"),
        (dict(n_units=2, triaxial=True), "--chips"),
        (dict(n_units=9, triaxial=True, mount="corners"), "--mount"),
        (dict(n_units=19, mount="faces"), "--mount"),
        (dict(n_units=12, mount="sphere"), "--mount"),
        (dict(n_units=12, weight=-1.0), "--weight"),
    ],
)
def test_bad_problems_are_one_line_errors(kwargs, where):
    with pytest.raises(GfoptError) as info:
        SearchProblem(**kwargs)
    assert info.value.where == where
    assert "\n" not in str(info.value)


# -- honest bounds ------------------------------------------------------------------
def test_relaxation_dual_bound_is_below_its_primal_and_every_decoupled_selection():
    """The decoupled relaxation's bound is a dual value: <= its primal and <= every decoupled pick."""
    p = SearchProblem(12, mount="corners", aligned=True)
    rel = relax(p)
    assert rel.status == "optimal" and rel.decoupled
    assert 0 <= rel.duality_gap < 1e-5
    res = exact_search(p)  # the decoupled optimum over the same 24 candidates
    assert res.feasible and rel.value <= math.sqrt(res.objective)
    assert rel.value == pytest.approx(SQRT_9_8, rel=1e-6)


def test_a_failed_relaxation_gives_no_bound():
    """An infeasible relaxation (fewer candidates than elements) contributes no bound, not +inf."""
    from gfopt.search._candidates import element_candidates

    p = SearchProblem(12, decouple="none")
    few = element_candidates(np.eye(3), np.eye(3)[:2])  # 6 candidates for 12 elements
    rel = relax(p, candidates=few, decoupled=False)
    assert rel.status != "optimal"
    assert rel.value is None and rel.duality_gap is None


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(-1, 1), min_size=3, max_size=3), st.integers(0, 2))
def test_certificate_maximum_over_the_cube_is_at_a_corner(r, kind):
    """phi(r) = max over directions of j^T Y j is convex in r: no point of the cube beats the corners."""
    from gfopt.search._candidates import chip_rows
    from gfopt.search._mounts import CORNERS

    Minv = np.linalg.inv(_surface_relaxation().information)
    Y = Minv @ Minv

    def phi(points):
        Gt = chip_rows(np.atleast_2d(points))
        Q = np.einsum("pki,ij,plj->pkl", Gt, Y, Gt)
        return [
            np.linalg.eigvalsh(Q)[:, -1],
            np.max(np.diagonal(Q, axis1=1, axis2=2), 1),
            np.trace(Q, axis1=1, axis2=2),
        ][kind]

    assert phi(np.asarray(r))[0] <= np.max(phi(CORNERS)) * (1 + 1e-12)


def test_interior_certificate_needs_no_grid():
    """--mount interior: the certificate is cheap and bounds random interior layouts."""
    p = SearchProblem(12, mount="interior", decouple="none")
    Minv = np.linalg.inv(_surface_relaxation().information)
    bound = certified_bound(p, Minv @ Minv)
    rng = np.random.default_rng(0)
    for _ in range(50):
        pos = rng.uniform(-1, 1, (12, 3))
        dirs = rng.normal(size=(12, 3))
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        assert bound <= _gdop(pos, dirs)
    # the same Y gives the same bound on the surface (both are maxima over the corners)
    assert bound == pytest.approx(_certificate(SearchProblem(12, decouple="none"), Minv @ Minv))


# -- the 12-element result ----------------------------------------------------------------
@pytest.mark.slow
def test_twelve_elements_decoupled_below_1_035():
    """The main result: 12 free elements on the surface, decoupled, GDOP <= 1.035."""
    r = search(SearchProblem(12), starts=64, seed=0, relaxation=False)
    assert r.feasible and r.metrics.coupling_label == "none"
    assert r.gdop <= 1.035
    assert r.gdop == pytest.approx(_gdop(r.layout.positions, r.layout.directions), rel=1e-12)
    C = np.asarray(gfopt.coupling_matrix(r.layout.positions, r.layout.directions))
    assert np.max(np.abs(C)) < 1e-9
    assert r.check.kind == "numeric" and max(r.check.residual) < 1e-9
    assert r.gap == pytest.approx(r.gdop - 1.0)  # the analytic bound is 1 at N = 12


def test_persistent_jit_loads_the_exported_function_and_survives_a_bad_entry(tmp_path, monkeypatch):
    from gfopt.search import _cache

    monkeypatch.setattr(_cache, "exported_dir", lambda: tmp_path)
    x = jnp.linspace(0.0, 1.0, 5)
    first = _cache.PersistentJit("probe", lambda v: (jnp.sin(v),), ("k",))
    np.testing.assert_allclose(first(x)[0], np.sin(np.asarray(x)), rtol=1e-15)
    (entry,) = tmp_path.glob("probe-*.bin")
    # Same name and key, another function: the entry on disk is what runs.
    again = _cache.PersistentJit("probe", lambda v: (jnp.cos(v),), ("k",))
    np.testing.assert_allclose(again(x)[0], np.sin(np.asarray(x)), rtol=1e-15)
    entry.write_bytes(b"not an export")
    fresh = _cache.PersistentJit("probe", lambda v: (jnp.cos(v),), ("k",))
    np.testing.assert_allclose(fresh(x)[0], np.cos(np.asarray(x)), rtol=1e-15)


def test_cached_relaxation_is_reused_and_its_bound_evaluated_afresh(tmp_path, monkeypatch):
    from gfopt.search import _cache
    from gfopt.search._relax import relax

    monkeypatch.setattr(_cache, "_cache_base", lambda: tmp_path)
    p = SearchProblem(12)
    fresh = relax(p, criterion="A")
    (entry,) = (tmp_path / "relaxations").glob("*.npz")
    again = relax(p, criterion="A")
    assert not fresh.from_cache and again.from_cache
    assert again.value == fresh.value and again.status == fresh.status == "optimal"
    np.testing.assert_array_equal(again.weights, fresh.weights)
    # What the cache holds is only a dual point: other weights give a weaker bound, still valid.
    c = len(fresh.weights)
    other = {
        "weights": np.full(c, p.n_units / c),
        "multipliers": np.zeros(36),
        "status": np.asarray("optimal"),
        "seconds": np.asarray(0.0),
    }
    np.savez(entry, **other)
    weaker = relax(p, criterion="A")
    assert weaker.from_cache and weaker.value < fresh.value
    entry.write_bytes(b"not an npz")
    recomputed = relax(p, criterion="A")
    assert not recomputed.from_cache and recomputed.value == fresh.value
    relax(p, criterion="A", decoupled=False)  # another problem: another entry
    assert len(list((tmp_path / "relaxations").glob("*.npz"))) == 2


def test_batched_kkt_refine_matches_a_loop_over_designs():
    import dataclasses

    import jax

    from gfopt.search._continuous import POLISH, batch_solver, random_starts
    from gfopt.search._polish import _kkt_step, kkt_refine, scorer

    p = SearchProblem(12)
    space = DesignSpace(p)
    x, s, a = random_starts(p, jax.random.PRNGKey(3), 3)
    w = jnp.zeros(3)
    out = batch_solver(p, POLISH)(
        x, s, a, w, jnp.zeros((3, space.n_constraints)), jnp.full(3, 10.0)
    )
    best, figures = kkt_refine(p, out.x, s, a, 0.0, steps=4)
    step, score = _kkt_step(dataclasses.replace(p, weight=0.0)), scorer(p)
    for i in range(3):
        # One design at a time, in Python: the selection rule of kkt_refine.
        def fv(y, i=i):
            sc = score(y, s[i], a[i], w[i])
            return float(sc.objective), float(sc.violation)

        f0, v0 = fv(out.x[i])
        keep, y = (out.x[i], f0, v0), out.x[i]
        for _ in range(4):
            y = step(y, s[i], a[i], w[i])
            if not np.all(np.isfinite(y)):
                break
            f, v = fv(y)
            if f <= f0 + 1e-3 * abs(f0) + 1e-9 and (max(v, 1e-14), f) < (
                max(keep[2], 1e-14),
                keep[1],
            ):
                keep = (y, f, v)
        # The iterates may drift apart along a degenerate direction of the
        # KKT system (batched and single SVDs round differently); what the
        # polish keeps, the objective and the residual, agrees.
        assert figures.objective[i] == pytest.approx(keep[1], rel=1e-12)
        assert figures.violation[i] == pytest.approx(keep[2], rel=0.1, abs=1e-13)
