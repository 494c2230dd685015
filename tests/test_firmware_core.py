"""The portable C estimator, host-built, against the Python reference on simulated vectors."""

from __future__ import annotations

import subprocess

import numpy as np
import pytest

from gfopt.catalogue import load
from gfopt.export.c_header import render_c_header
from gfopt.firmware import build
from gfopt.simulate import SensorModel, estimate, simulate

pytestmark = pytest.mark.requires("gcc")

EDGE = 0.05
RATE = 100.0
FRAMES = 400


def _numpy_reference(layout_m, a: np.ndarray, h: float, w0=np.zeros(3)) -> np.ndarray:
    """The shared definition written out once more, in plain NumPy (T, 9)."""
    r, th = layout_m.positions, layout_m.directions
    J = np.hstack([np.cross(r, th), th])
    S = np.linalg.pinv(J)
    dot = np.sum(r * th, axis=1)
    K = np.column_stack(
        [
            th * r - dot[:, None],
            th[:, 0] * r[:, 1] + th[:, 1] * r[:, 0],
            th[:, 0] * r[:, 2] + th[:, 2] * r[:, 0],
            th[:, 1] * r[:, 2] + th[:, 2] * r[:, 1],
        ]
    )
    C = S @ K

    def q(w):
        return np.array([w[0] ** 2, w[1] ** 2, w[2] ** 2, w[0] * w[1], w[0] * w[2], w[1] * w[2]])

    u = a @ S.T
    out = np.zeros((len(a), 9))
    w = np.array(w0, dtype=float)
    for k in range(len(a)):
        if k:
            f = lambda uk, wk: uk[:3] - C[:3] @ q(wk)  # noqa: E731
            um = 0.5 * (u[k - 1] + u[k])
            k1 = f(u[k - 1], w)
            k2 = f(um, w + 0.5 * h * k1)
            k3 = f(um, w + 0.5 * h * k2)
            k4 = f(u[k], w + h * k3)
            w = w + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        x = u[k] - C @ q(w)
        out[k] = np.concatenate([x[:3], w, x[3:]])
    return out


def _run_vectors(program, mode: str, samples: np.ndarray) -> np.ndarray:
    dtype = "<f4" if mode == "float" else "<i2"
    payload = (
        np.int32(len(samples)).tobytes() + np.ascontiguousarray(samples, dtype=dtype).tobytes()
    )
    out = subprocess.run(
        [str(program), mode], input=payload, capture_output=True, check=True
    ).stdout
    return np.frombuffer(out, dtype="<f4").astype(np.float64).reshape(len(samples), 9)


def _vectors(name: str, scenario: str, seed: int):
    layout_m = load(name).scaled_to(EDGE, "m")
    model = SensorModel.adxl345()
    run = simulate(
        layout_m,
        scenario=scenario,
        duration=(FRAMES - 1) / RATE,
        rate_hz=RATE,
        seed=seed,
        sensor_model=model,
    )
    counts = run.counts
    readings = counts * model.lsb
    ref = estimate(layout_m, readings, RATE, estimator="recursive")
    return layout_m, counts, readings, np.hstack([ref.wdot, ref.w, ref.p])


def _assert_float32_close(got: np.ndarray, ref: np.ndarray, rtol: float) -> None:
    for i, label in enumerate(("wdot", "w", "p")):
        block, want = got[:, 3 * i : 3 * i + 3], ref[:, 3 * i : 3 * i + 3]
        scale = max(np.abs(want).max(), 1e-3)
        err = np.abs(block - want).max()
        assert err <= rtol * scale, f"{label}: max error {err:.3e} vs scale {scale:.3e}"


@pytest.mark.parametrize("name", ["hm2017-proposed", "hm2017-a1", "hm2017-a2", "hm2017-a3"])
@pytest.mark.parametrize("scenario", ["rotating-table", "tumble"])
def test_c_core_matches_python_reference(name, scenario):
    layout_m, counts, readings, ref = _vectors(name, scenario, seed=3)
    # The Python reference and an independent NumPy transcription agree first.
    assert np.allclose(_numpy_reference(layout_m, readings, 1 / RATE), ref, rtol=1e-9, atol=1e-9)
    program = build(
        "host-vectors", render_c_header(load(name), edge_m=EDGE, fixed_point=True)
    ).program
    for mode, samples, rtol in (
        ("float", readings, 2e-5),
        ("counts", counts, 2e-5),
        ("counts-hybrid", counts, 2e-5),
        ("counts-float", counts, 2e-5),
    ):
        got = _run_vectors(program, mode, samples)
        _assert_float32_close(got, ref, rtol)


def test_c_core_is_not_trivially_close():
    """Feeding the C core other data, or dropping the recursion, breaks the match."""
    name = "hm2017-a3"  # coupled: the C q(w) terms matter
    layout_m, counts, readings, ref = _vectors(name, "tumble", seed=5)
    program = build(
        "host-vectors", render_c_header(load(name), edge_m=EDGE, fixed_point=True)
    ).program
    shifted = _run_vectors(program, "counts", np.roll(counts, 1, axis=0))
    with pytest.raises(AssertionError):
        _assert_float32_close(shifted, ref, 2e-5)
    # The linear estimator (no C q(w)) differs from the recursive one on a coupled layout.
    lin = estimate(layout_m, readings, RATE, estimator="linear", ignore_coupling=True)
    lin_all = np.hstack([lin.wdot, lin.w, lin.p])
    got = _run_vectors(program, "counts", counts)
    assert np.abs(got - lin_all).max() > 100 * np.abs(got - ref).max()


def test_c_core_first_sample_and_rest():
    """Sample 0 gives w = 0 and S a_0; a block at rest gives zero rate."""
    name = "hm2017-proposed"
    program = build(
        "host-vectors", render_c_header(load(name), edge_m=EDGE, fixed_point=True)
    ).program
    layout_m = load(name).scaled_to(EDGE, "m")
    rest = simulate(
        layout_m,
        scenario="static",
        duration=0.5,
        rate_hz=RATE,
        seed=0,
        sensor_model=SensorModel.ideal(),
    )
    got = _run_vectors(program, "float", rest.readings)
    assert np.all(got[0, 3:6] == 0.0)
    assert np.allclose(got[:, 3:6], 0.0, atol=1e-5)
    assert np.allclose(got[:, 6:9], rest.p_true, atol=1e-5)


@pytest.mark.parametrize("rate", [250.0, 37.5])
def test_c_core_fixed_point_at_other_rates(rate):
    """The integer path derives h/2 and h/6 from the configured rate (not only 100 Hz)."""
    name = "hm2017-a3"  # coupled: the RK4 stages use h/6 C
    layout_m = load(name).scaled_to(EDGE, "m")
    model = SensorModel.adxl345()
    run = simulate(
        layout_m,
        scenario="tumble",
        duration=(FRAMES - 1) / rate,
        rate_hz=rate,
        seed=7,
        sensor_model=model,
    )
    ref = estimate(layout_m, run.counts * model.lsb, rate, estimator="recursive")
    ref_all = np.hstack([ref.wdot, ref.w, ref.p])
    header = render_c_header(load(name), edge_m=EDGE, sample_rate_hz=rate, fixed_point=True)
    got = _run_vectors(build("host-vectors", header).program, "counts", run.counts)
    _assert_float32_close(got, ref_all, 2e-5)
    # The same samples read at 100 Hz are not the same motion: the rate matters.
    other = render_c_header(load(name), edge_m=EDGE, sample_rate_hz=RATE, fixed_point=True)
    wrong = _run_vectors(build("host-vectors", other).program, "counts", run.counts)
    with pytest.raises(AssertionError):
        _assert_float32_close(wrong, ref_all, 2e-5)
