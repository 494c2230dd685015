"""Tests of gfopt.simulate: truth, sensor model, estimators, navigation, eq (27)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gfopt import catalogue
from gfopt.errors import FormatError, GfoptError
from gfopt.simulate import (
    ADXL345_LSB,
    GRAVITY,
    SensorModel,
    augmented_observability,
    error_summary,
    estimate,
    estimator_matrices,
    layout_in_metres,
    predict_position_error,
    recursive_rk4,
    rotation_angle,
    simulate,
    strapdown,
)
from gfopt.simulate._truth import rotating_table, static, tumble

EDGE = 0.05
#: The gyro-free catalogue entries (boards with gyros: tests/test_handheld.py).
LAYOUTS = [n for n in catalogue.names() if not catalogue.load(n).has_gyros]


def metres(name: str):
    return layout_in_metres(catalogue.load(name), EDGE)


def applicable(name: str) -> list[str]:
    layout = metres(name)
    out = ["recursive"]
    from gfopt import analyse

    if analyse(layout).coupling_label == "none":
        out.append("linear")
    if augmented_observability(layout)[0]:
        out.append("augmented")
    return out


# -- independent references ------------------------------------------------------
def rigid_body_readings(positions, directions, w, wdot, p):
    """a_i = theta_i . (p + wdot x r_i + w x (w x r_i)), sample by sample (no J or K)."""
    out = np.zeros((len(w), len(positions)))
    for k in range(len(w)):
        for i, (r, th) in enumerate(zip(positions, directions)):
            acc = p[k] + np.cross(wdot[k], r) + np.cross(w[k], np.cross(w[k], r))
            out[k, i] = th @ acc
    return out


def rk4_loop(S, C, a, h, w0):
    """The shared recursive estimator written out as a plain loop."""

    def q(w):
        return np.array([w[0] ** 2, w[1] ** 2, w[2] ** 2, w[0] * w[1], w[0] * w[2], w[1] * w[2]])

    def f(ak, w):
        return S[:3] @ ak - C[:3] @ q(w)

    w = np.array(w0, dtype=float)
    ws, wdots, ps = [w.copy()], [f(a[0], w)], [S[3:] @ a[0] - C[3:] @ q(w)]
    for k in range(1, len(a)):
        am = 0.5 * (a[k - 1] + a[k])
        k1 = f(a[k - 1], w)
        k2 = f(am, w + h / 2 * k1)
        k3 = f(am, w + h / 2 * k2)
        k4 = f(a[k], w + h * k3)
        w = w + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        ws.append(w.copy())
        wdots.append(f(a[k], w))
        ps.append(S[3:] @ a[k] - C[3:] @ q(w))
    return np.array(wdots), np.array(ws), np.array(ps)


# -- truth ------------------------------------------------------------------------
@pytest.mark.parametrize(
    "make", [static, rotating_table, tumble], ids=["static", "table", "tumble"]
)
def test_truth_is_a_consistent_rigid_body_motion(make):
    t = np.arange(0, 12.0, 1e-3)
    tr = make(t)
    h = t[1] - t[0]
    # wdot is the derivative of w, and R^T R' = [w x].
    dw = np.gradient(tr.w, h, axis=0)
    assert np.max(np.abs(dw[5:-5] - tr.wdot[5:-5])) < 5e-3  # kinks of the table ramps
    dR = np.gradient(tr.attitude, h, axis=0)
    W = np.einsum("tji,tjk->tik", tr.attitude, dR)
    assert np.max(np.abs(W[5:-5, 2, 1] - tr.w[5:-5, 0])) < 1e-4
    assert np.max(np.abs(W[5:-5, 0, 2] - tr.w[5:-5, 1])) < 1e-4
    assert np.max(np.abs(W[5:-5, 1, 0] - tr.w[5:-5, 2])) < 1e-4
    # p = R^T (r'' - g_n) with r'' from the position by finite differences.
    acc = np.gradient(np.gradient(tr.position, h, axis=0), h, axis=0)
    p = np.einsum("tji,tj->ti", tr.attitude, acc - [0, 0, -GRAVITY])
    assert np.max(np.abs(p[5:-5] - tr.p[5:-5])) < 1e-3
    # Orthonormal attitude.
    RtR = np.einsum("tji,tjk->tik", tr.attitude, tr.attitude)
    assert np.max(np.abs(RtR - np.eye(3))) < 1e-9


def test_rotating_table_profile_and_tachometer():
    t = np.arange(0, 30.0 + 1e-9, 0.01)
    tr = rotating_table(t, rate_dps=60.0, tilt_deg=2.0)
    assert np.allclose(tr.reference["tachometer"], tr.w[:, 2])
    # spin-up, hold, reverse, stop
    assert set(np.round(np.degrees(tr.reference["command"]), 6)) == {0.0, 60.0, -60.0}
    assert np.isclose(np.degrees(tr.w[1000, 2]), 60.0) and np.isclose(
        np.degrees(tr.w[2000, 2]), -60.0
    )
    assert abs(tr.w[0, 2]) == 0 and abs(tr.w[-1, 2]) < 1e-12
    # The tilt leaks gravity into x and y: |p_xy| = g sin(tilt).
    assert np.allclose(np.hypot(tr.p[:, 0], tr.p[:, 1]), GRAVITY * np.sin(np.radians(2.0)))
    assert np.allclose(tr.position, 0.0)


def test_exact_readings_match_rigid_body_kinematics():
    layout = metres("hm2017-proposed")
    run = simulate(layout, "tumble", duration=2.0, rate_hz=50.0, sensor_model=SensorModel.ideal())
    ref = rigid_body_readings(
        layout.positions, layout.directions, run.w_true, run.wdot_true, run.p_true
    )
    assert np.max(np.abs(run.readings - ref)) < 1e-12
    assert run.counts is None


# -- estimators -------------------------------------------------------------------
CASES = [(n, s, e) for n in LAYOUTS for s in ("rotating-table", "tumble") for e in applicable(n)]


@pytest.mark.parametrize("name,scenario,estimator", CASES)
def test_ideal_sensors_give_truth_to_integration_error(name, scenario, estimator):
    """With ideal sensors, every estimator returns truth; the error is the integrator's (O(h^2))."""
    layout = metres(name)
    errors = []
    for rate in (100.0, 200.0):
        run = simulate(
            layout, scenario, duration=10.0, rate_hz=rate, sensor_model=SensorModel.ideal()
        )
        est = estimate(layout, run.readings, rate, estimator=estimator)
        summary = error_summary(run, est)
        errors.append(max(summary[f"w_{a}"]["max"] for a in "xyz"))
        assert max(summary[f"wdot_{a}"]["max"] for a in "xyz") < 2e-2 * (100 / rate) ** 2
        assert max(summary[f"p_{a}"]["max"] for a in "xyz") < 1e-3 * (100 / rate) ** 2
    assert errors[0] < 2e-3, errors
    # Second-order convergence: halving the step quarters the rate error.
    assert errors[1] < 0.35 * errors[0] or errors[0] < 1e-10, errors


@pytest.mark.parametrize("name", LAYOUTS)
def test_recursive_rk4_matches_its_definition(name):
    layout = metres(name)
    run = simulate(layout, "tumble", duration=1.0, rate_hz=100.0, seed=3)
    S, C = estimator_matrices(layout)
    w0 = np.array([0.01, -0.02, 0.03])
    got = recursive_rk4(S, C, run.readings, 0.01, w0)
    ref = rk4_loop(S, C, run.readings, 0.01, w0)
    for g, r in zip(got, ref):
        assert np.max(np.abs(np.asarray(g) - r)) < 1e-12


def test_linear_equals_recursive_on_a_decoupled_layout():
    layout = metres("hm2017-proposed")
    run = simulate(layout, "rotating-table", duration=5.0, seed=1)
    lin = estimate(layout, run.readings, 100.0, estimator="linear")
    rec = estimate(layout, run.readings, 100.0, estimator="recursive")
    assert np.max(np.abs(lin.w - rec.w)) < 1e-9
    assert estimate(layout, run.readings, 100.0).estimator == "linear"
    assert estimate(metres("hm2017-a1"), run.readings[:, :6], 100.0).estimator == "recursive"


def test_linear_refuses_a_coupled_layout_unless_told():
    layout = metres("hm2017-a1")
    run = simulate(layout, "tumble", duration=2.0, sensor_model=SensorModel.ideal())
    with pytest.raises(GfoptError, match="coupled"):
        estimate(layout, run.readings, 100.0, estimator="linear")
    est = estimate(layout, run.readings, 100.0, estimator="linear", ignore_coupling=True)
    assert error_summary(run, est)["p_x"]["max"] > 1e-3  # dropping C q(w) costs accuracy


def test_augmented_observability_by_layout():
    ok = {n: augmented_observability(metres(n))[0] for n in LAYOUTS}
    assert ok == {
        "hm2017-proposed": True,
        "hm2017-a1": False,
        "hm2017-a2": False,
        "hm2017-a3": True,
    }
    assert "rank [J K] = 12" in augmented_observability(metres("hm2017-proposed"))[1]
    with pytest.raises(GfoptError, match="cannot observe"):
        estimate(metres("hm2017-a1"), np.zeros((5, 6)), 100.0, estimator="augmented")


def test_a2_recursion_is_unstable_and_the_others_are_not():
    """Linearised error dynamics e' = -C_w dq/dw e: a2 grows at |w|-ish rates, decoupled ones not."""
    from gfopt.simulate import recursion_growth_rate

    w = np.random.default_rng(0).normal(size=(50, 3))
    assert np.all(recursion_growth_rate(metres("hm2017-a2"), w) > 0)
    assert np.allclose(recursion_growth_rate(metres("hm2017-proposed"), w), 0, atol=1e-12)
    assert np.allclose(recursion_growth_rate(metres("hm2017-a1"), w), 0, atol=1e-12)
    # and the simulation agrees: with noise, the a2 recursion leaves the truth on a tumble
    layout = metres("hm2017-a2")
    run = simulate(layout, "tumble", duration=10.0, seed=0)
    est = estimate(layout, run.readings, 100.0)
    err = np.linalg.norm(est.w - run.w_true, axis=1)
    assert not np.all(np.isfinite(err)) or err[-1] > 10.0


def test_augmented_bounds_the_rate_error_while_turning():
    """The centripetal terms observe |w|: with noise, the rate error stays bounded on a tumble."""
    layout = metres("hm2017-proposed")
    rec, aug = [], []
    for seed in range(3):
        run = simulate(layout, "tumble", duration=30.0, seed=seed)
        for store, name in ((rec, "recursive"), (aug, "augmented")):
            est = estimate(layout, run.readings, 100.0, estimator=name)
            store.append(np.sqrt(np.mean((est.w - run.w_true)[-500:] ** 2)))
    assert np.mean(aug) < 0.5 * np.mean(rec), (aug, rec)


# -- sensor model -----------------------------------------------------------------
def test_adxl345_counts_saturation_and_reproducibility():
    layout = metres("hm2017-proposed")
    run = simulate(layout, "tumble", duration=3.0, seed=7, amplitude_dps=(6000.0, 0.0, 0.0))
    assert run.counts.dtype == np.int32
    assert np.array_equal(run.readings, run.counts * ADXL345_LSB)
    assert ADXL345_LSB == pytest.approx(3.9e-3 * 9.80665)
    assert run.counts.max() == 4095 or run.counts.min() == -4096  # 16 g saturates
    again = simulate(layout, "tumble", duration=3.0, seed=7, amplitude_dps=(6000.0, 0.0, 0.0))
    assert np.array_equal(run.counts, again.counts)
    other = simulate(layout, "tumble", duration=3.0, seed=8, amplitude_dps=(6000.0, 0.0, 0.0))
    assert not np.array_equal(run.counts, other.counts)


def test_noise_density_and_bias():
    layout = metres("hm2017-proposed")
    bias = np.linspace(-0.05, 0.05, 12)
    model = SensorModel(quantise=False, saturate=False, bias=tuple(bias))
    run = simulate(layout, "static", duration=200.0, seed=2, sensor_model=model)
    err = run.readings - run.exact
    expected = np.array([290, 290, 430] * 4) * 1e-6 * GRAVITY * np.sqrt(50.0)
    assert np.allclose(err.std(axis=0), expected, rtol=0.05)
    assert np.allclose(err.mean(axis=0), bias, atol=4 * expected.max() / np.sqrt(len(err)))


def test_output_data_rate_holds_samples():
    layout = metres("hm2017-proposed")
    run = simulate(
        layout, "tumble", duration=1.0, rate_hz=200.0, sensor_model=SensorModel(odr_hz=100.0)
    )
    assert np.array_equal(run.readings[0::2][:100], run.readings[1::2][:100])


def test_mounting_and_misalignment_change_the_true_geometry():
    layout = metres("hm2017-proposed")
    model = SensorModel.ideal().replace(
        mount_position_std_m=1e-3,
        mount_angle_std_rad=1e-2,
        misalignment_std_rad=1e-2,
        scale_factor_std=1e-2,
    )
    run = simulate(layout, "static", duration=1.0, seed=4, sensor_model=model)
    shift = run.true_positions - layout.positions
    for chip in layout.chip_ids:  # a chip moves as one piece
        idx = list(layout.chip_members(chip))
        assert np.allclose(shift[idx], shift[idx[0]])
    assert 1e-4 < np.abs(shift).max() < 1e-2
    assert np.allclose(np.linalg.norm(run.true_directions, axis=1), 1.0)
    assert np.abs(run.true_directions - layout.directions).max() > 1e-3
    assert np.abs(run.scale_factor).max() > 1e-3


# -- navigation and eq (27) -------------------------------------------------------
def test_strapdown_on_truth_reproduces_truth():
    layout = metres("hm2017-proposed")
    run = simulate(layout, "tumble", duration=10.0, rate_hz=200.0, sensor_model=SensorModel.ideal())
    nav = strapdown(run.w_true, run.p_true, 200.0, attitude0=run.attitude_true[0])
    assert rotation_angle(nav.attitude, run.attitude_true).max() < 1e-4
    assert np.abs(nav.position - run.position_true).max() < 1e-2  # from the 1e-5 rad tilt


def test_eq27_matches_strapdown_of_biased_static_unit():
    """Bias b on p and a constant angular-acceleration bias beta: eq (27) (+ t^4 term) vs simulation."""
    layout = metres("hm2017-proposed")
    from gfopt import regression_matrix

    J = np.asarray(regression_matrix(layout.positions, layout.directions))
    b = np.array([4.2, 2.5, 5.4]) * 1e-3 * GRAVITY
    beta = np.array([2e-5, -1e-5, 0.0])
    model = SensorModel.ideal().replace(bias=tuple(J @ np.concatenate([beta, b])))
    run = simulate(layout, "static", duration=30.0, sensor_model=model)
    est = estimate(layout, run.readings, 100.0)
    assert np.allclose(est.p - run.p_true, b) and np.allclose(est.wdot, beta)
    nav = strapdown(est.w, est.p, 100.0)
    pred = predict_position_error(run.t, accel_bias=b, rate_drift_rate=beta)
    assert np.allclose(nav.position[-1], pred[-1], rtol=1e-2)  # small-angle model
    # A constant rate drift d enters as (d x f) t^3 / 6.
    d = np.array([1e-4, -2e-4, 0.0])
    nav_d = strapdown(np.broadcast_to(d, (len(run.t), 3)), run.p_true, 100.0)
    pred_d = predict_position_error(run.t, rate_drift=d)
    assert np.allclose(nav_d.position[-1], pred_d[-1], rtol=1e-3, atol=0.05)


# -- properties -------------------------------------------------------------------
@settings(max_examples=25, deadline=None)
@given(
    state=st.lists(st.floats(-5, 5, allow_nan=False), min_size=9, max_size=9),
    name=st.sampled_from(LAYOUTS),
)
def test_one_sample_least_squares_inverts_the_model(state, name):
    """[wdot; p] = S a - C q(w) holds exactly for any state (eq 22)."""
    layout = metres(name)
    w, wdot, p = (np.array(state[i : i + 3])[None] for i in (0, 3, 6))
    a = rigid_body_readings(layout.positions, layout.directions, w, wdot, p)
    S, C = estimator_matrices(layout)
    q = np.array(
        [
            w[0, 0] ** 2,
            w[0, 1] ** 2,
            w[0, 2] ** 2,
            w[0, 0] * w[0, 1],
            w[0, 0] * w[0, 2],
            w[0, 1] * w[0, 2],
        ]
    )
    x = S @ a[0] - C @ q
    assert np.allclose(
        x, np.concatenate([wdot[0], p[0]]), atol=1e-9 * (1 + np.abs(state).max() ** 2)
    )


# -- bad input ----------------------------------------------------------------------
def test_bad_input_raises_gfopt_error():
    layout = metres("hm2017-proposed")
    with pytest.raises(GfoptError, match="unknown scenario"):
        simulate(layout, "spin")
    with pytest.raises(GfoptError, match="duration"):
        simulate(layout, "static", duration=0.0)
    with pytest.raises(GfoptError, match="rate"):
        simulate(layout, "static", rate_hz=-1.0)
    with pytest.raises(GfoptError, match="metres"):
        simulate(catalogue.load("hm2017-proposed"), "static")
    with pytest.raises(GfoptError, match="unknown estimator"):
        estimate(layout, np.zeros((3, 12)), 100.0, estimator="kalman")
    with pytest.raises(GfoptError, match="shape"):
        estimate(layout, np.zeros((3, 11)), 100.0)
    with pytest.raises(GfoptError, match="bad option"):
        simulate(layout, "static", spin_dps=3.0)


def _write_tumble_csv(path, rate=200.0, duration=5.0):
    t = np.arange(0, duration + 1e-9, 1 / rate)
    tr = tumble(t)
    rows = np.column_stack([t, tr.w, tr.p])
    header = "t,w_x,w_y,w_z,p_x,p_y,p_z"
    np.savetxt(path, rows, delimiter=",", header="# a tumble\n" + header, comments="", fmt="%.15g")
    return tr


def test_csv_trajectory_reproduces_the_file(tmp_path):
    path = tmp_path / "traj.csv"
    _write_tumble_csv(path)
    layout = metres("hm2017-proposed")
    run = simulate(
        layout, "csv", duration=4.0, rate_hz=100.0, path=path, sensor_model=SensorModel.ideal()
    )
    ref = tumble(run.t)
    assert np.abs(run.w_true - ref.w).max() < 1e-5
    assert np.abs(run.wdot_true - ref.wdot).max() < 1e-3
    assert np.abs(run.p_true - ref.p).max() < 1e-6
    assert rotation_angle(run.attitude_true, ref.attitude).max() < 1e-6
    assert np.abs(run.position_true - ref.position).max() < 1e-4


@pytest.mark.parametrize(
    "content,match",
    [
        ("t,w_x,w_y,w_z,p_x,p_y\n0,0,0,0,0,0\n", r"traj\.csv:1: missing column 'p_z'"),
        (
            "t,w_x,w_y,w_z,p_x,p_y,p_z\n0,0,0,0,0,0,9.8\n0.1,0,zero,0,0,0,9.8\n",
            r"traj\.csv:3: column w_y: 'zero' is not a number",
        ),
        (
            "t,w_x,w_y,w_z,p_x,p_y,p_z\n0,0,0,0,0,0,9.8\n0,0,0,0,0,0,9.8\n",
            r"traj\.csv:3: column t: times must increase",
        ),
        ("t,w_x,w_y,w_z,p_x,p_y,p_z\n0,0,0,0,0,0\n", r"traj\.csv:2: has 6 fields"),
        ("t,w_x,w_y,w_z,p_x,p_y,p_z\n0,0,0,0,0,0,9.8\n", r"needs at least 4 samples"),
        ("t,w_x,w_y,w_z,p_x,p_y,p_z,speed\n", r"unknown column 'speed'"),
    ],
)
def test_malformed_trajectory_csv_names_file_line_column(tmp_path, content, match):
    path = tmp_path / "traj.csv"
    path.write_text(content)
    with pytest.raises(FormatError, match=match):
        simulate(metres("hm2017-proposed"), "csv", duration=0.1, path=path)


def test_trajectory_shorter_than_run(tmp_path):
    path = tmp_path / "traj.csv"
    _write_tumble_csv(path, duration=1.0)
    with pytest.raises(GfoptError, match="shorter"):
        simulate(metres("hm2017-proposed"), "csv", duration=2.0, path=path)


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), amplitude=st.floats(10.0, 5000.0))
def test_quantisation_error_is_half_an_lsb_below_full_scale(seed, amplitude):
    layout = metres("hm2017-proposed")
    model = SensorModel(noise=False)
    run = simulate(
        layout,
        "tumble",
        duration=0.5,
        seed=seed,
        sensor_model=model,
        amplitude_dps=(amplitude, amplitude / 2, amplitude / 3),
    )
    inside = np.abs(run.exact) < 16 * GRAVITY - ADXL345_LSB
    assert np.all(np.abs(run.readings - run.exact)[inside] <= ADXL345_LSB / 2 + 1e-12)
    assert np.all(np.abs(run.readings) <= 4096 * ADXL345_LSB)
