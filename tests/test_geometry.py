"""Numeric layer: J, K, S, C, kappa, GDOP and the bound, each checked independently."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import layouts, random_layout
from hypothesis import given, settings
from hypothesis import strategies as st

import gfopt
from gfopt import RankDeficientError, analyse
from gfopt.catalogue import load
from gfopt.geometry import (
    centripetal_matrix,
    coupling_matrix,
    estimator_matrix,
    gdop_lower_bound,
    gdop_parts,
    omega_products,
    regression_matrix,
    specific_force,
)


def _reading_by_cross_products(r, theta, w, w_dot, p):
    """theta . (p + w_dot x r + w x (w x r)): eq 20 written with cross products."""
    return theta @ (p + np.cross(w_dot, r) + np.cross(w, np.cross(w, r)))


@given(layouts(), st.integers(0, 2**31 - 1))
def test_specific_force_matches_rigid_body_kinematics(layout, seed):
    rng = np.random.default_rng(seed)
    w, w_dot, p = rng.normal(size=(3, 3))
    expected = [
        _reading_by_cross_products(r, t, w, w_dot, p)
        for r, t in zip(layout.positions, layout.directions)
    ]
    got = np.asarray(specific_force(layout.positions, layout.directions, w, w_dot, p))
    assert np.allclose(got, expected, atol=1e-12)


@given(layouts())
def test_least_squares_inverts_the_model(layout):
    J = np.asarray(regression_matrix(layout.positions, layout.directions))
    S = np.asarray(estimator_matrix(J))
    assert np.allclose(S @ J, np.eye(6), atol=1e-9)
    assert np.allclose(S, np.linalg.pinv(J), atol=1e-8)
    K = np.asarray(centripetal_matrix(layout.positions, layout.directions))
    C = np.asarray(coupling_matrix(layout.positions, layout.directions))
    assert np.allclose(C, S @ K, atol=1e-10)


def test_estimator_recovers_state_from_exact_readings(rng):
    layout = random_layout(rng, 15)
    w, w_dot, p = rng.normal(size=(3, 3))
    a = np.asarray(specific_force(layout.positions, layout.directions, w, w_dot, p))
    S = np.asarray(estimator_matrix(regression_matrix(layout.positions, layout.directions)))
    C = np.asarray(coupling_matrix(layout.positions, layout.directions))
    state = S @ a - C @ np.asarray(omega_products(w))
    assert np.allclose(state, np.concatenate([w_dot, p]), atol=1e-10)


@given(layouts())
def test_metrics_agree_with_numpy(layout):
    J = np.asarray(regression_matrix(layout.positions, layout.directions))
    metrics = analyse(layout)
    assert metrics.kappa == pytest.approx(np.linalg.cond(J), rel=1e-9)
    cov = np.linalg.inv(J.T @ J)
    assert metrics.gdop == pytest.approx(np.sqrt(np.trace(cov)), rel=1e-9)
    assert metrics.gdop_angular == pytest.approx(np.sqrt(np.trace(cov[:3, :3])), rel=1e-9)
    assert metrics.gdop_linear**2 + metrics.gdop_angular**2 == pytest.approx(metrics.gdop**2)


@given(layouts(min_n=6, max_n=24))
@settings(max_examples=100)
def test_bound_holds_for_random_layouts(layout):
    metrics = analyse(layout)
    assert metrics.gdop >= metrics.gdop_bound - 1e-12
    assert metrics.gdop_gap >= -1e-12


@given(st.integers(3, 8), st.integers(0, 2**31 - 1))
def test_triaxial_bound_holds_for_random_chips(m, seed):
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-1, 1, size=(m, 3))
    axes = []
    for _ in range(m):
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        q *= np.sign(np.linalg.det(q))
        axes.append(q.T)
    layout = gfopt.Layout.from_chips(centres, axes, cube_edge=2.0)
    J = regression_matrix(layout.positions, layout.directions)
    assert float(gdop_parts(J)[0]) >= gdop_lower_bound(3 * m, triaxial=True) - 1e-12


def test_bound_values_and_attainment():
    assert gdop_lower_bound(12) == pytest.approx(1.0)
    assert gdop_lower_bound(12, triaxial=True) == pytest.approx(np.sqrt(9 / 8))
    assert gdop_lower_bound(6, half_edge=2.0) == pytest.approx(np.sqrt(9 / 6 + 3 / 24))
    proposed = analyse(load("hm2017-proposed"))
    assert proposed.gdop_gap == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ValueError):
        gdop_lower_bound(5)
    with pytest.raises(ValueError):
        gdop_lower_bound(10, triaxial=True)


def test_rank_deficient_layout_names_the_unobservable_combination():
    # Six sensors all at the origin cannot see angular acceleration.
    layout = gfopt.Layout(
        ids=tuple(f"a{i}" for i in range(1, 7)),
        positions=np.zeros((6, 3)),
        directions=np.eye(3)[[0, 1, 2, 0, 1, 2]],
    )
    with pytest.raises(
        RankDeficientError, match=r"layout layout: regression matrix J has rank 3 < 6"
    ):
        analyse(layout)


def test_chip_rotation_leaves_metrics_and_coupling_unchanged(rng):
    base = load("hm2017-proposed")
    centres = base.positions[::3]
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.linalg.det(q))
    rotated = gfopt.Layout.from_chips(centres, [q.T] * 4, cube_edge=2.0)
    a, b = analyse(base), analyse(rotated)
    assert a.gdop == pytest.approx(b.gdop) and a.kappa == pytest.approx(b.kappa)
    assert np.allclose(b.coupling, 0.0, atol=1e-12)


def test_estimator_matrix_answers_in_the_array_type_it_is_given():
    import jax.numpy as jnp

    layout = load("hm2017-a3")
    J = regression_matrix(layout.positions, layout.directions)
    assert type(J) is np.ndarray
    S = estimator_matrix(J)
    assert isinstance(S, np.ndarray)
    S_jax = estimator_matrix(jnp.asarray(J))
    assert isinstance(S_jax, jnp.ndarray) and not isinstance(S_jax, np.ndarray)
    # Independent: the Moore-Penrose inverse from NumPy's SVD.
    assert np.allclose(S, np.linalg.pinv(J), atol=1e-13)
    assert np.allclose(np.asarray(S_jax), S, atol=1e-13)


def test_ill_conditioned_layout_is_refused_naming_what_is_not_observed():
    # The proposed layout shrunk to a cube of half-edge 1e-7: kappa ~ 7e6 > KAPPA_LIMIT.
    base = load("hm2017-proposed")
    tiny = base.replace(positions=base.positions * 1e-7, cube_edge=2e-7)
    with pytest.raises(RankDeficientError) as info:
        analyse(tiny)
    message = str(info.value)
    assert "rank 3 < 6" in message and "kappa 7.07e+06" in message
    assert "angular acceleration about x" in message and "\n" not in message
    # Just inside the limit it is analysed, with kappa recomputed independently.
    small = base.replace(positions=base.positions * 2e-6, cube_edge=4e-6)
    J = np.hstack([np.cross(small.positions, small.directions), small.directions])
    assert analyse(small).kappa == pytest.approx(np.linalg.cond(J), rel=1e-9)
    assert analyse(small).kappa < gfopt.geometry.KAPPA_LIMIT


def test_decoupling_decision_does_not_depend_on_the_length_unit():
    from gfopt.geometry import coupling_tolerance, decoupled_parts

    for name in ("hm2017-proposed", "hm2017-a1", "hm2017-a2", "hm2017-a3"):
        layout = load(name)
        for factor in (1e-3, 1.0, 1e3):
            scaled = layout.replace(positions=layout.positions * factor, cube_edge=2 * factor)
            C = coupling_matrix(scaled.positions, scaled.directions)
            assert decoupled_parts(C, scaled.positions) == tuple(
                layout.reported["decoupled"][p] for p in ("angular", "linear")
            ), (name, factor)
            ang, lin = coupling_tolerance(scaled.positions)
            assert ang == gfopt.geometry.COUPLING_TOL
            assert lin == pytest.approx(gfopt.geometry.COUPLING_TOL * factor)
