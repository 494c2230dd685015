"""The augmented estimator's error against its own predicted covariance (a consistency check).

If the filter is consistent, the error ``e = w_est - w_true`` at a sample has
covariance ``P`` (``Estimate.w_cov``), so over ``M`` independent noise draws
``sum_m e_m^T P_m^-1 e_m`` (the normalised estimation error squared, NEES) is
chi-square with ``3 M`` degrees of freedom.  The check accepts at each of a few
samples when the sum lies inside the two-sided 99.9 % chi-square interval
(Bonferroni-split over the samples): a consistent filter fails it one time in a
thousand, and the seeds are fixed.  Negative controls: the same filter told a
noise level 2x too small or 2x too large (its covariance 4x too small / large)
fails the same check.  The noise here is exactly the white Gaussian noise the
filter assumes (no quantisation), so what is tested is the filter, not the model.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

from gfopt import catalogue
from gfopt.simulate import SensorModel, augmented_filter, estimate, layout_in_metres, simulate
from gfopt.simulate._estimate import _augmented_inputs, _matrices

RATE, DURATION, DRAWS = 100.0, 5.0, 96
CHECKED = (200, 300, 400, 500)  # samples 2 s .. 5 s into the tumble (after the start at rest)
ALPHA = 1e-3


@pytest.fixture(scope="module")
def tumble():
    layout = layout_in_metres(catalogue.load("hm2017-proposed"))
    run = simulate(layout, "tumble", DURATION, RATE, 0, SensorModel.ideal())
    sigma = SensorModel.adxl345(odr_hz=RATE).noise_std(layout, RATE)
    noise = np.random.default_rng(7).standard_normal((DRAWS,) + run.exact.shape) * sigma
    return layout, run, sigma, run.exact[None] + noise


@jax.jit
@partial(jax.vmap, in_axes=(None, None, None, 0))
def _filter_each(S, C, m, a):
    _, w, _, P = augmented_filter(
        S,
        C,
        m["UK"],
        m["U"],
        m["R_inv"],
        m["Q"],
        a,
        1.0 / RATE,
        jnp.zeros(3),
        m["P0"],
        return_covariance=True,
    )
    return w, P


def _ensemble(layout, readings, assumed_sigma):
    """(w, P) of the augmented filter, weighting by `assumed_sigma`, for each row of readings."""
    J, K, S, metrics = _matrices(layout)
    m = _augmented_inputs(layout, J, K, S, RATE, assumed_sigma)
    w, P = _filter_each(jnp.asarray(S), jnp.asarray(metrics.coupling), m, jnp.asarray(readings))
    return np.asarray(w), np.asarray(P)


def nees_check(err, cov) -> tuple[bool, list[float]]:
    """Whether sum_m e^T P^-1 e lies in the chi-square(3 M) interval at every checked sample."""
    m = err.shape[0]
    a = ALPHA / len(CHECKED)
    lo, hi = stats.chi2.ppf(a / 2, 3 * m), stats.chi2.ppf(1 - a / 2, 3 * m)
    sums = [float(np.einsum("mi,mij,mj->", err[:, k], np.linalg.inv(cov[:, k]), err[:, k]))
            for k in CHECKED]  # fmt: skip
    return all(lo <= s <= hi for s in sums), [s / m for s in sums]


def test_augmented_error_agrees_with_its_covariance(tumble):
    layout, run, sigma, readings = tumble
    w, P = _ensemble(layout, readings, sigma)
    ok, mean_nees = nees_check(w - run.w_true[None], P)
    assert ok, mean_nees  # each mean NEES near 3
    # The same check per axis, on the empirical covariance: variance ratio near 1.
    for k in CHECKED:
        ratio = np.diag(np.cov((w[:, k] - run.w_true[k]).T, bias=True)) / np.diag(P[:, k].mean(0))
        assert np.all((ratio > 0.6) & (ratio < 1.5)), (k, ratio)
    # estimate() returns the same covariance as the filter it calls.
    one = estimate(layout, readings[0], RATE, estimator="augmented", noise_std=sigma)
    assert np.allclose(one.w_cov, P[0], rtol=1e-9, atol=0)
    assert np.allclose(one.w, w[0], rtol=0, atol=1e-12)
    assert estimate(layout, readings[0], RATE, estimator="recursive").w_cov is None


@pytest.mark.parametrize("wrong", [0.5, 2.0])
def test_negative_control_a_filter_told_the_wrong_noise_fails(tumble, wrong):
    layout, run, sigma, readings = tumble
    w, P = _ensemble(layout, readings, wrong * sigma)
    ok, mean_nees = nees_check(w - run.w_true[None], P)
    assert not ok, mean_nees
