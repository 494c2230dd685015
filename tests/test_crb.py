"""The Cramér–Rao bound (gfopt.crb): Jacobian, Fisher matrix, singular cases, CLI."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gfopt import catalogue, specific_force
from gfopt.crb import PARAMETERS, cramer_rao_bound, fisher_information, measurement_jacobian
from gfopt.simulate import layout_in_metres
from helpers import layouts, run_cli

PROPOSED = layout_in_metres(catalogue.load("hm2017-proposed"))


def _mean_jax(layout):
    """The sample's mean as a function of theta = (w, wdot, p), from gfopt.specific_force."""
    r, d = jnp.asarray(layout.positions), jnp.asarray(layout.directions)
    return lambda theta: specific_force(r, d, theta[0:3], theta[3:6], theta[6:9])


@settings(max_examples=8)
@given(layout=layouts(min_n=12, max_n=12), w=st.lists(st.floats(-5, 5), min_size=3, max_size=3))
def test_jacobian_matches_autodiff_of_the_measurement_model(layout, w):
    layout = layout_in_metres(layout, 0.05)
    theta = jnp.concatenate([jnp.asarray(w), jnp.array([0.3, -0.2, 0.1, 0.0, 0.0, 9.8])])
    H_ad = np.asarray(jax.jacfwd(_mean_jax(layout))(theta))
    np.testing.assert_allclose(measurement_jacobian(layout, w), H_ad, rtol=1e-12, atol=1e-14)


def test_fisher_is_whitened_jacobian_gram_with_gyro_rows():
    w = np.array([0.4, -1.1, 0.7])
    sigma = np.linspace(0.01, 0.03, 12)
    H_ad = np.asarray(
        jax.jacfwd(_mean_jax(PROPOSED))(jnp.concatenate([jnp.asarray(w), jnp.zeros(6)]))
    )
    expected = H_ad.T @ np.diag(sigma**-2) @ H_ad
    expected[:3, :3] += np.eye(3) / 0.005**2  # a gyro triad observes w directly
    F = fisher_information(PROPOSED, w, sigma, gyro_noise=0.005)
    np.testing.assert_allclose(F, expected, rtol=1e-12)


def test_at_rest_the_rate_is_unobservable_and_the_rest_is_least_squares():
    sigma = 0.02
    bound = cramer_rao_bound(PROPOSED, (0.0, 0.0, 0.0), sigma)
    assert bound.rank == 6
    assert bound.unobservable == ("w_x", "w_y", "w_z")
    assert np.all(np.isnan(bound.std_w))
    # wdot and p: the least-squares covariance sigma^2 (J^T J)^-1 from gfopt.geometry.
    from gfopt.geometry import information_matrix, regression_matrix

    J = regression_matrix(np.asarray(PROPOSED.positions), np.asarray(PROPOSED.directions))
    ls = sigma * np.sqrt(np.diag(np.linalg.inv(information_matrix(J))))
    np.testing.assert_allclose(np.concatenate([bound.std_wdot, bound.std_p]), ls, rtol=1e-10)
    # A gyro triad makes w observable: at rest it is the only source, so the bound is its noise.
    with_gyro = cramer_rao_bound(PROPOSED, (0.0, 0.0, 0.0), sigma, gyro_noise=0.003)
    assert with_gyro.rank == 9 and with_gyro.unobservable == ()
    np.testing.assert_allclose(with_gyro.std_w, 0.003, rtol=1e-12)


def test_layout_whose_centripetal_terms_lie_in_range_of_J_never_observes_w():
    a2 = layout_in_metres(catalogue.load("hm2017-a2"))
    bound = cramer_rao_bound(a2, (0.3, -0.5, 0.8), 0.02)
    assert bound.rank == 6
    assert len(bound.unobservable) == 3
    assert np.all(np.isnan(bound.std_w))
    # Independently: F has exactly three zero eigenvalues (relative to its scale).
    F = fisher_information(a2, (0.3, -0.5, 0.8), 0.02)
    eig = np.linalg.eigvalsh(F)
    assert np.sum(eig < 1e-10 * eig[-1]) == 3


def test_monte_carlo_ml_covariance_approaches_the_bound_at_high_snr():
    """Gauss-Newton ML on one noisy sample per draw; its covariance -> CRB as noise -> 0."""
    rng = np.random.default_rng(7)
    sigma = 1e-4
    theta0 = np.array([1.0, -0.6, 0.8, 2.0, -1.0, 0.5, 0.3, -0.2, 9.8])
    r, d = np.asarray(PROPOSED.positions), np.asarray(PROPOSED.directions)

    def mean(theta):  # NumPy rigid-body formula: theta . (p + wdot x r + w x (w x r))
        w, wd, p = theta[:, None, 0:3], theta[:, None, 3:6], theta[:, None, 6:9]
        acc = p + np.cross(wd, r) + np.cross(w, np.cross(w, r))
        return np.sum(acc * d, axis=-1)

    draws = 4000
    y = mean(theta0[None])[0] + sigma * rng.standard_normal((draws, PROPOSED.n_sensors))
    theta = np.repeat(theta0[None], draws, axis=0)
    for _ in range(5):
        H = np.stack([measurement_jacobian(PROPOSED, t[:3]) for t in theta])
        resid = y - mean(theta)
        theta = theta + np.einsum("kij,kj->ki", np.linalg.pinv(H), resid)
    cov = np.cov(theta.T)
    bound = cramer_rao_bound(PROPOSED, theta0[:3], sigma)
    ratio = np.diag(cov) / np.diag(bound.covariance)
    # 4000 draws: the sample variance has a relative std of sqrt(2/4000) = 2.2 %.
    np.testing.assert_allclose(ratio, 1.0, atol=0.1)
    # Negative control: the bound at another rate (w's information grows as |w|^2) fails the check.
    wrong = cramer_rao_bound(PROPOSED, 2 * theta0[:3], sigma)
    assert np.all(np.abs(np.diag(cov)[:3] / np.diag(wrong.covariance)[:3] - 1.0) > 0.5)


def test_input_errors():
    from gfopt.errors import GfoptError

    with pytest.raises(GfoptError, match="metres"):
        cramer_rao_bound(catalogue.load("hm2017-proposed"), (1, 0, 0), 0.02)
    with pytest.raises(GfoptError, match="noise"):
        cramer_rao_bound(PROPOSED, (1, 0, 0), -1.0)
    with pytest.raises(GfoptError, match="one per accelerometer"):
        cramer_rao_bound(PROPOSED, (1, 0, 0), [0.1, 0.2])


def test_cli_json_and_text():
    out = run_cli(
        "crb", "hm2017-proposed", "--rate-dps", "60", "--axis", "0,0,2", "--noise", "0.02", "--json"
    )
    assert out.returncode == 0, out.stderr
    record = json.loads(out.stdout)
    bound = cramer_rao_bound(PROPOSED, (0.0, 0.0, np.radians(60)), 0.02)
    np.testing.assert_allclose(record["std_w"], bound.std_w, rtol=1e-12)
    np.testing.assert_allclose(record["std_wdot"], bound.std_wdot, rtol=1e-12)
    np.testing.assert_allclose(record["std_p"], bound.std_p, rtol=1e-12)
    assert record["fisher_rank"] == 9 and record["parameters"] == list(PARAMETERS)
    assert record["layout_hash"] == PROPOSED.content_hash()
    rest = run_cli(
        "crb", "hm2017-proposed", "--rate-dps", "0", "--axis", "1,0,0", "--noise", "0.02"
    )
    assert rest.returncode == 0, rest.stderr
    assert "rank 6 of 9" in rest.stdout and "unobservable: w_x; w_y; w_z" in rest.stdout


@pytest.mark.parametrize(
    "args, message",
    [
        (["--axis", "0,0,0", "--noise", "0.02"], "--axis"),
        (["--axis", "1,0,0", "--noise", "0"], "--noise"),
        (["--axis", "1,0,0", "--noise", "0.02", "--gyro-noise", "-1"], "--gyro-noise"),
    ],
)
def test_cli_bad_input(args, message):
    out = run_cli("crb", "hm2017-proposed", "--rate-dps", "60", *args)
    assert out.returncode == 2
    assert message in out.stderr and len(out.stderr.strip().splitlines()) == 1


# -- boards with gyro elements, and what one sample determines ----------------------
MIMU = catalogue.load("mimu4444-corners")


def test_gyro_elements_enter_as_rows_of_their_directions():
    """The board's 24 gyros (8 along each board axis, either sign) carry the information
    of one ideal triad of noise sigma / sqrt(8): the documented equivalence, computed
    through the two different paths (the layout's own rows against the ideal triad)."""
    sigma_g, w = 0.003, (4.0, -2.0, 7.0)
    with_gyros = cramer_rao_bound(MIMU, w, 0.02, gyro_noise=sigma_g)
    triad = cramer_rao_bound(MIMU.accelerometers(), w, 0.02, gyro_noise=sigma_g / np.sqrt(8))
    np.testing.assert_allclose(
        with_gyros.covariance,
        triad.covariance,
        rtol=1e-9,
        atol=1e-12 * np.abs(triad.covariance).max(),
    )
    gyro_free = cramer_rao_bound(MIMU, w, 0.02)
    assert np.all(with_gyros.std_w < gyro_free.std_w / 5)
    assert measurement_jacobian(MIMU, w, gyro=True).shape == (48, 9)
    with pytest.raises(Exception, match="one per accelerometer"):
        cramer_rao_bound(MIMU, w, np.full(48, 0.02))


def _one_sample_design(layout):
    """[J K] written out from a_i = theta.(p + wdot x r) + theta^T (w w^T - |w|^2 I) r."""
    rows = []
    for r, t in zip(layout.positions, layout.directions):
        ang = np.cross(r, t)
        # theta^T (w w^T - |w|^2 I) r on (wx^2, wy^2, wz^2, wx wy, wx wz, wy wz)
        q = [
            t[0] * r[0] - t @ r,
            t[1] * r[1] - t @ r,
            t[2] * r[2] - t @ r,
            t[0] * r[1] + t[1] * r[0],
            t[0] * r[2] + t[2] * r[0],
            t[1] * r[2] + t[2] * r[1],
        ]
        rows.append([*ang, *t, *q])
    return np.array(rows)


def test_a_planar_board_leaves_three_combinations_undetermined():
    from gfopt.geometry import SAMPLE_UNKNOWNS, layout_scale, sample_observability

    flat = MIMU.replace(positions=MIMU.positions * [1, 1, 0])
    one = sample_observability(flat)
    assert one.rank == 9 and len(one.undetermined) == 3 and one.gyro_rank == 3
    acc = flat.accelerometers()
    A = _one_sample_design(acc)
    scale = layout_scale(acc.positions)
    A[:, :3] /= scale
    A[:, 6:] /= scale
    for text in one.undetermined:  # each printed combination is (to its 2 digits) a null vector
        v = np.zeros(12)
        for term in text.replace("- ", "+ -").split(" + "):
            c, name = term.split("*", 1)
            v[SAMPLE_UNKNOWNS.index(name)] = float(c)
        assert np.linalg.norm(A @ v) < 0.02 * np.linalg.norm(A, 2) * np.linalg.norm(v)
    # the real board, 2 mm thick: rank 12, but wdot_x against w_y w_z is among the weakest
    real = sample_observability(MIMU)
    assert real.rank == 12 and real.weakest[0][0] < 0.1
    assert any("wdot_x" in c and "w_y*w_z" in c for _, c in real.weakest)
    assert sample_observability(catalogue.load("hm2017-a1")).rank == 6
