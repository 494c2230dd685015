"""Calibration: the recording scenario, the ML fit, calibration files, the commands."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gfopt import catalogue
from gfopt.calibrate import (
    Calibration,
    calibrate,
    calibration_schema,
    gauge_fixed_truth,
    read_calibration,
    read_recording,
    recording_columns,
    recording_from_run,
    write_calibration,
    write_recording,
)
from gfopt.errors import GfoptError
from gfopt.simulate import SensorModel, estimate, layout_in_metres, simulate
from gfopt.units import G0
from helpers import run_cli

PROPOSED = layout_in_metres(catalogue.load("hm2017-proposed"))
#: A short recording (69.5 s at 50 Hz): the default schedule with brief holds and spins.
SHORT = {"hold_s": 1.0, "move_s": 0.5, "spin_s": 1.5, "ramp_s": 0.5}
UNIT = {  # a typical hand-assembled unit
    "bias_std": 0.05 * G0,
    "scale_factor_std": 0.01,
    "misalignment_std_rad": 5e-3,
    "mount_position_std_m": 3e-4,
    "mount_angle_std_rad": 3e-3,
}


def _run(layout=PROPOSED, *, seed=1, unit_seed=5, model=None, **options):
    model = SensorModel.adxl345(**UNIT) if model is None else model
    return simulate(
        layout, "calibration", None, 50.0, seed, model, unit_seed=unit_seed, **{**SHORT, **options}
    )


def _truth(layout, run) -> dict[str, float]:
    truth = gauge_fixed_truth(layout, run.true_positions, run.true_directions)
    for i, sensor in enumerate(layout.ids):
        truth[f"bias[{sensor}]"] = run.bias[i]
        truth[f"scale_factor[{sensor}]"] = run.scale_factor[i]
    return truth


@pytest.fixture(scope="module")
def noisy_fit():
    run = _run()
    return run, calibrate(PROPOSED, recording_from_run(run))


def test_recording_truth_is_consistent_and_labelled():
    from gfopt.simulate import make_trajectory

    h = 2e-4  # the truth is analytic in t: check it by finite differences on a fine grid
    fine = make_trajectory("calibration", np.arange(0, 55.0, h), **SHORT)
    inner = slice(2, -2)
    wdot_fd = np.gradient(fine.w, h, axis=0)
    assert np.max(np.abs(wdot_fd - fine.wdot)[inner]) < 1e-3 * np.max(np.abs(fine.wdot))
    Rd = np.gradient(fine.attitude, h, axis=0)  # R^T R' = [w x]
    Om = np.einsum("tji,tjk->tik", fine.attitude, Rd)
    w_fd = np.stack([Om[:, 2, 1], Om[:, 0, 2], Om[:, 1, 0]], axis=1)
    assert np.max(np.abs(w_fd - fine.w)[inner]) < 1e-5 * np.max(np.abs(fine.w))
    run = _run(model=SensorModel.ideal())
    seg, cmd = run.reference["segment"], run.reference["command"]
    static = (seg >= 0) & (cmd == 0)
    assert np.all(run.w_true[static] == 0) and len(np.unique(seg[static])) == 24
    spin = (seg >= 0) & (cmd != 0)
    # In a spin the rate is constant at the commanded value, about a fixed body axis.
    np.testing.assert_allclose(
        np.linalg.norm(run.w_true[spin], axis=1), np.abs(cmd[spin]), rtol=1e-12
    )
    assert (
        set(np.round(np.degrees(cmd[spin]))) == {360.0, 240.0} and len(np.unique(seg[spin])) == 10
    )
    np.testing.assert_allclose(
        np.linalg.norm(run.p_true, axis=1), G0, rtol=1e-12
    )  # origin on the axis


def test_unit_seed_fixes_the_unit_and_seed_the_noise():
    a = simulate(
        PROPOSED,
        "rotating-table",
        2.0,
        seed=1,
        sensor_model=SensorModel.adxl345(**UNIT),
        unit_seed=9,
    )
    b = _run(seed=2, unit_seed=9)
    for field in ("bias", "scale_factor", "true_positions", "true_directions"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    c = simulate(
        PROPOSED,
        "rotating-table",
        2.0,
        seed=1,
        sensor_model=SensorModel.adxl345(**UNIT),
        unit_seed=10,
    )
    assert not np.array_equal(a.bias, c.bias)
    d = simulate(
        PROPOSED,
        "rotating-table",
        2.0,
        seed=2,
        sensor_model=SensorModel.adxl345(**UNIT),
        unit_seed=9,
    )
    assert np.array_equal(a.bias, d.bias) and not np.array_equal(a.readings, d.readings)


def test_fit_without_noise_recovers_the_unit_exactly():
    model = SensorModel.ideal().replace(**UNIT)
    run = _run(model=model)
    fit = calibrate(PROPOSED, recording_from_run(run))
    truth = _truth(PROPOSED, run)
    assert fit.converged and fit.undetermined == ()
    err = np.array([fit.estimate[k] - truth[n] for k, n in enumerate(fit.names)])
    assert np.max(np.abs(err)) < 1e-9, fit.names[int(np.argmax(np.abs(err)))]


def test_noisy_fit_is_close_and_honest(noisy_fit):
    run, fit = noisy_fit
    truth = _truth(PROPOSED, run)
    assert fit.converged and 0.7 < fit.reduced_chi2 < 1.3
    z = np.array([(fit.estimate[k] - truth[n]) / fit.std[k] for k, n in enumerate(fit.names)])
    assert np.all(np.isfinite(z)) and np.mean(np.abs(z) < 3) > 0.95
    # The datasheet noise (2.05 mg x, y; 3.04 mg z at 100 Hz ODR) plus quantisation, from the data.
    assert np.all((fit.noise_std > 0.018) & (fit.noise_std < 0.035))


def test_calibrated_estimate_beats_nominal_and_matches_oracle(noisy_fit):
    run, fit = noisy_fit
    table = simulate(
        PROPOSED,
        "rotating-table",
        10.0,
        seed=3,
        sensor_model=SensorModel.adxl345(**UNIT),
        unit_seed=5,
    )
    rms = {}
    for name, cal in (
        ("none", None),
        ("fit", fit.calibration),
        ("exact", Calibration.exact(table)),
    ):
        est = estimate(PROPOSED, table.readings, table.rate_hz, calibration=cal)
        rms[name] = float(np.sqrt(np.mean(np.sum((est.w - table.w_true) ** 2, axis=1))))
    assert rms["none"] > 100 * rms["exact"]
    # This recording is a tenth of the default one; the study checks the 1.5x target on that.
    assert rms["fit"] < 5.0 * rms["exact"]


def test_without_spins_positions_are_undetermined(tmp_path):
    run = _run(rates_dps=())
    fit = calibrate(PROPOSED, recording_from_run(run))
    assert fit.spins == 0 and fit.converged
    assert set(fit.undetermined) == {f"position_{c}[c{k}]" for k in range(1, 5) for c in "xyz"}
    record = fit.to_dict()
    assert all(e["position_m"] is None for e in record["elements"])
    np.testing.assert_array_equal(fit.calibration.positions, PROPOSED.positions)
    write_calibration(record, tmp_path / "cal.json")
    back = read_calibration(tmp_path / "cal.json", PROPOSED)
    assert not back.positions_determined


def test_file_round_trip_and_schema(noisy_fit, tmp_path):
    import jsonschema

    _, fit = noisy_fit
    write_calibration(fit.to_dict(provenance={"command": "test"}), tmp_path / "cal.json")
    record = json.loads((tmp_path / "cal.json").read_text())
    assert record["format"] == "gfopt-calibration" and record["version"] == 1
    assert record["layout"]["content_hash"] == PROPOSED.content_hash()
    cov = np.array(record["covariance"])
    assert cov.shape == (len(record["parameters"]),) * 2 and np.all(
        np.linalg.eigvalsh(cov) > -1e-18
    )
    back = read_calibration(tmp_path / "cal.json", PROPOSED)
    np.testing.assert_allclose(back.bias, fit.calibration.bias, rtol=0, atol=0)
    np.testing.assert_allclose(back.directions, fit.calibration.directions, rtol=0, atol=0)
    broken = dict(record, elements=record["elements"][:3])
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(broken, calibration_schema())
    with pytest.raises(GfoptError, match="hash"):
        read_calibration(
            tmp_path / "cal.json", layout_in_metres(catalogue.load("hm2017-proposed"), 0.04)
        )
    with pytest.raises(GfoptError, match="does not fit"):
        read_calibration(tmp_path / "cal.json", layout_in_metres(catalogue.load("hm2017-a2")))


def _write(tmp_path, run, edit=None):
    path = tmp_path / "rec.csv"
    write_recording(run, path)
    if edit is not None:
        lines = path.read_text().splitlines()
        path.write_text("\n".join(edit(lines)) + "\n")
    return path


@pytest.mark.parametrize(
    "edit, message",
    [
        (
            lambda ls: [ls[0].replace(",a_a43", "")] + [l.rsplit(",", 1)[0] for l in ls[1:]],
            "missing column a_a43",
        ),
        (lambda ls: [ls[0] + ",a_x9"] + [l + ",0" for l in ls[1:]], "unexpected column a_x9"),
        (
            lambda ls: ls[:5] + [ls[5].replace(ls[5].split(",")[4], "nan", 1)] + ls[6:],
            "non-finite values at line 6",
        ),
        (
            lambda ls: (
                ls[:8] + [",".join(ls[8].split(",")[:4] + ["157"] + ls[8].split(",")[5:])] + ls[9:]
            ),
            "saturated readings .* at line 9",
        ),
        (lambda ls: ls[:3] + [ls[3].replace(",", ",x", 1)] + ls[4:], "rec.csv:4: column segment"),
    ],
)
def test_bad_recordings(tmp_path, edit, message):
    run = _run(model=SensorModel.ideal().replace(**UNIT), rates_dps=(), poses=6)
    path = _write(tmp_path, run, edit)
    with pytest.raises(GfoptError, match=message):
        read_recording(path, PROPOSED)


def test_too_few_poses(tmp_path):
    run = _run(model=SensorModel.ideal(), rates_dps=(), poses=5)
    with pytest.raises(GfoptError, match="too few static poses: 5"):
        calibrate(PROPOSED, read_recording(_write(tmp_path, run), PROPOSED))


@pytest.mark.slow
def test_cli_calibrate_then_simulate(tmp_path, noisy_fit):
    run, _ = noisy_fit
    rec = _write(tmp_path, run)
    out = run_cli("calibrate", "hm2017-proposed", rec, "-o", tmp_path / "cal.json")
    assert out.returncode == 0, out.stderr
    assert "converged" in out.stdout and "± " in out.stdout and "gauge:" in out.stdout
    assert read_calibration(tmp_path / "cal.json", PROPOSED).record["fit"]["spins"] == 10
    sim = run_cli(
        "simulate",
        "hm2017-proposed",
        "--duration",
        "3",
        "--unit-seed",
        "5",
        "--bias-mg",
        "50",
        "--calibration",
        tmp_path / "cal.json",
        "--json",
    )
    assert sim.returncode == 0, sim.stderr
    record = json.loads(sim.stdout)
    assert set(record["rms"]) == {"wdot", "w", "p"} and len(record["max"]["w"]) == 3
    assert record["calibration"].endswith("cal.json") and record["unit_seed"] == 5
    # The same numbers as the library's error summary.
    from gfopt.simulate import error_summary

    table = simulate(
        PROPOSED,
        "rotating-table",
        3.0,
        seed=0,
        sensor_model=SensorModel.adxl345(bias_std=0.05 * G0),
        unit_seed=5,
    )
    est = estimate(
        PROPOSED,
        table.readings,
        100.0,
        calibration=read_calibration(tmp_path / "cal.json", PROPOSED),
    )
    summary = error_summary(table, est)
    np.testing.assert_allclose(
        record["rms"]["w"], [summary[f"w_{a}"]["rms"] for a in "xyz"], rtol=1e-12
    )


def test_cli_bad_input_writes_nothing(tmp_path, noisy_fit):
    run, fit = noisy_fit
    write_calibration(fit.to_dict(), tmp_path / "cal.json")
    bad = _write(tmp_path, run, lambda ls: [ls[0] + ",extra"] + [l + ",1" for l in ls[1:]])
    out = run_cli("calibrate", "hm2017-proposed", bad, "-o", tmp_path / "new.json")
    assert out.returncode == 2 and "unexpected column extra" in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1 and not (tmp_path / "new.json").exists()
    other = run_cli(
        "simulate", "hm2017-proposed", "--edge", "0.04", "--calibration", tmp_path / "cal.json"
    )
    assert (
        other.returncode == 2
        and "hash" in other.stderr
        and len(other.stderr.strip().splitlines()) == 1
    )


def test_recording_columns_are_what_the_board_gives(tmp_path):
    run = _run(model=SensorModel.adxl345(), rates_dps=(), poses=6)
    path = _write(tmp_path, run)
    assert path.read_text().splitlines()[0].split(",") == list(recording_columns(PROPOSED))
    rec = read_recording(path, PROPOSED)
    np.testing.assert_allclose(rec.readings, run.readings, rtol=1e-9)
