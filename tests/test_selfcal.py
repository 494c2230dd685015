"""Table-free self-calibration: honesty against the handheld simulator's truth, the gate, the files."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from gfopt import catalogue
from gfopt.calibrate import (
    Calibration,
    QualityGate,
    read_calibration,
    self_calibrate,
    self_calibration_truth,
    sensor_limits,
    write_calibration,
)
from gfopt.errors import GfoptError
from gfopt.simulate import DriftSpec, HandheldMotion, simulate_handheld
from helpers import run_cli

LAYOUT = catalogue.load("mimu4444-corners")
#: Short recordings (60 s): 10 poses of about 3 s, a dynamic phase of about 15 s.
MOTION = HandheldMotion(poses=10, hold_s=3.0, move_s=1.5)
DURATION = 60.0
SAMPLES = 150
SEEDS = range(10)


def _poses(truth) -> list[tuple[int, int]]:
    """The true static intervals as sample indices (so every seed has the same shapes)."""
    out = []
    for a, b in truth.pose_intervals:
        idx = np.flatnonzero((truth.t >= a) & (truth.t < b))
        out.append((int(idx[0]), int(idx[-1]) + 1))
    return out


def _fit(unit_seed, *, drift=0.0, drift_spec=None, fit_drift=True, **options):
    run = simulate_handheld(
        LAYOUT,
        seed=100 + unit_seed,
        unit_seed=unit_seed,
        duration=DURATION,
        drift=drift,
        drift_spec=drift_spec,
        motion=MOTION,
    )
    fit = self_calibrate(
        LAYOUT,
        run.recording,
        _poses(run.truth),
        max_samples=SAMPLES,
        gyro_floor=0.0,
        drift=fit_drift,
        **options,
    )
    return run, fit


def _z(fit, run) -> np.ndarray:
    """(estimate - truth) / sigma for every determined parameter."""
    truth = self_calibration_truth(LAYOUT, run.truth, fit.t_ref)
    keep = np.isfinite(fit.std)
    names = [n for n, k in zip(fit.names, keep) if k]
    est = fit.estimate[keep]
    return (est - np.array([truth[n] for n in names])) / fit.std[keep]


@pytest.fixture(scope="module")
def seeds():
    """Ten units (seeds 0..9), each calibrated from its own short handheld recording."""
    return [_fit(s) for s in SEEDS]


def test_every_unit_passes_the_gate_and_converges(seeds):
    for _run, fit in seeds:
        assert fit.converged
        assert not fit.failures, fit.failures
        assert 0.7 < fit.static_reduced_chi2 < 1.4
        assert 0.8 < fit.dynamic_scale["accelerometer"] < 1.25
        assert 0.8 < fit.dynamic_scale["gyro"] < 1.25
        assert fit.dynamic_samples[0] == SAMPLES


def test_two_sigma_coverage_of_every_parameter_group(seeds):
    """>= 90 % of the truths lie within 2 sigma, for all parameters and for each group."""
    z = np.concatenate([_z(fit, run) for run, fit in seeds])
    assert np.mean(np.abs(z) < 2) >= 0.90
    names = [n for n, s in zip(seeds[0][1].names, seeds[0][1].std) if math.isfinite(s)]
    zs = np.array([_z(fit, run) for run, fit in seeds])
    # (gravity, a single number per unit, enters the overall count only)
    for group in ("acc_gain", "acc_bias", "acc_drift", "gyro_gain", "gyro_bias", "position"):
        cols = [k for k, n in enumerate(names) if n.startswith(group)]
        assert np.mean(np.abs(zs[:, cols]) < 2) >= 0.90, group


#: Two-sided acceptance for the mean normalised squared error over all
#: parameters and seeds (expected 1 for honest sigmas; its spread here, with
#: the parameters of one unit correlated, is about 0.1): sigmas 30 % too small
#: give about 2.
NEES_INTERVAL = (0.5, 1.4)


def test_sigma_is_neither_too_small_nor_too_large(seeds):
    z = np.concatenate([_z(fit, run) for run, fit in seeds])
    nees = float(np.mean(z**2))
    assert NEES_INTERVAL[0] <= nees <= NEES_INTERVAL[1], nees
    # The same test notices sigmas reported 30 % too small (and 40 % too large).
    assert float(np.mean((z / 0.7) ** 2)) > NEES_INTERVAL[1]
    assert float(np.mean((z / 1.6) ** 2)) < NEES_INTERVAL[0]


def test_truth_is_in_the_fits_gauge(seeds):
    """The gauge conditions hold for the fit and for the transformed truth alike."""
    run, fit = seeds[0]
    truth = self_calibration_truth(LAYOUT, run.truth, fit.t_ref)
    ai = LAYOUT.accelerometer_indices
    theta0 = np.asarray(LAYOUT.directions)[list(ai)]
    for values in (truth, dict(zip(fit.names, fit.estimate))):
        g = np.array([[values[f"acc_gain_{c}[{LAYOUT.ids[i]}]"] for c in "xyz"] for i in ai])
        assert np.allclose(np.cross(theta0, g).sum(0), 0, atol=1e-9)
        assert abs(np.sum(theta0 * g) - len(ai)) < 1e-9
        pos = np.array([[values[f"position_{c}[imu{k}]"] for c in "xyz"] for k in range(1, 9)])
        assert np.allclose(pos.mean(0), 0, atol=1e-12)


def test_linear_drift_is_fitted_and_an_unfitted_one_is_flagged():
    """Drift 40 x the default level (40 mg and 4 deg/s over 600 s, linear part only):
    the drift term recovers it; without it the static chi2 refuses the fit and
    names the first or last pose."""
    spec = DriftSpec(accel_walk_std=0.0, gyro_walk_std=0.0)
    run, fit = _fit(3, drift=40.0, drift_spec=spec)
    assert not fit.failures, fit.failures
    z = _z(fit, run)
    assert np.mean(np.abs(z) < 2) >= 0.9
    run, blind = _fit(3, drift=40.0, drift_spec=spec, fit_drift=False)
    assert any("chi2/dof" in f and "worst pose" in f for f in blind.failures)


def test_random_walk_drift_the_model_omits_shows_in_chi2():
    """Reality differs from the model: a random-walk bias (20 x default level).
    The linear drift term cannot follow it: the static chi2 leaves the
    acceptance interval and the gate refuses the fit."""
    run, fit = _fit(4, drift=20.0)
    assert fit.static_reduced_chi2 > QualityGate().reduced_chi2[1]
    assert fit.failed and "chi2/dof" in fit.failures[0]


def test_clipped_samples_are_left_out(seeds):
    run, fit = seeds[1]
    clipped = run.recording.clipped.any(axis=1)
    assert clipped.any()  # the simulated gyros clip in the fast part
    assert fit.dynamic_samples[1] < np.count_nonzero(~clipped)


def test_too_few_poses_and_no_motion_are_refused(seeds):
    run, _ = seeds[5]
    poses = _poses(run.truth)
    with pytest.raises(GfoptError, match="too few static poses: 5"):
        self_calibrate(LAYOUT, run.recording, poses[:5])
    still = run.recording.slice(0, poses[-1][1])
    # without any move (every sample outside the poses dropped): no dynamic phase at all
    keep = np.concatenate([np.arange(a, b) for a, b in poses])
    rest = still.replace(
        t=still.t[keep], readings=still.readings[keep], clipped=still.clipped[keep], dropped=None
    )
    starts = np.cumsum([0] + [b - a for a, b in poses])
    fit = self_calibrate(LAYOUT, rest, list(zip(starts[:-1], starts[1:])), gyro_floor=0.0)
    assert fit.failed and "no usable dynamic phase" in fit.failures[0]
    assert "position_z[imu1]" in fit.undetermined
    # asked for the static part alone, 10 poses cannot tell a drift from the poses
    # (MIN_STATIC_POSES_DRIFT); without the drift term they determine the rest
    intervals = list(zip(starts[:-1], starts[1:]))
    static = self_calibrate(LAYOUT, rest, intervals, gyro_floor=0.0, dynamic=False)
    assert static.failed and "cannot separate a bias drift" in static.failures[0]
    assert "acc_bias[a1x]" in static.undetermined
    static = self_calibrate(LAYOUT, rest, intervals, gyro_floor=0.0, dynamic=False, drift=False)
    assert not static.failures, static.failures


def test_a_layout_with_the_bottom_imus_not_turned_over_is_refused(seeds):
    run, _ = seeds[0]
    # every IMU's axes taken as the board's (the bottom ones not turned over)
    axes = np.tile(np.eye(3), (2 * 8, 1))
    wrong = LAYOUT.replace(directions=axes, name="unturned")
    fit = self_calibrate(
        wrong, run.recording, _poses(run.truth), max_samples=SAMPLES, gyro_floor=0.0, max_steps=10
    )
    assert fit.failed
    assert any("beyond the mpu9150 limit" in f for f in fit.failures)


def test_datasheet_limits_are_applied(seeds):
    run, _ = seeds[2]
    tight = QualityGate(
        limits=sensor_limits("mpu9150").__class__(
            **{**sensor_limits("mpu9150").to_dict(), "acc_bias_mps2": 1e-3}
        )
    )
    fit2 = self_calibrate(
        LAYOUT, run.recording, _poses(run.truth), max_samples=SAMPLES, gyro_floor=0.0, gate=tight
    )
    assert any(f.startswith("acc_bias[") and "limit" in f for f in fit2.failures)


def test_file_round_trip_correct_and_failed_marking(seeds, tmp_path):
    run, fit = seeds[0]
    path = tmp_path / "cal.json"
    write_calibration(fit.to_dict(), path)
    cal = read_calibration(path, LAYOUT)
    assert cal.status == "ok" and cal.kinds == LAYOUT.kinds
    assert np.allclose(cal.bias, fit.calibration.bias) and np.allclose(
        cal.bias_drift, fit.calibration.bias_drift
    )
    # corrected noise-free readings of the true unit give the true specific force and rate
    # along each as-built direction (to the calibration's accuracy)
    truth = run.truth
    corrected = cal.correct(run.exact, truth.t)
    w = truth.w
    gi = list(LAYOUT.gyro_indices)
    expect = w @ cal.directions[gi].T
    assert np.sqrt(np.mean((corrected[:, gi] - expect) ** 2)) < 0.01 * np.sqrt(np.mean(expect**2))
    # a failed one is refused by readers and by apply
    record = fit.to_dict()
    record["status"], record["failures"] = "failed", ["static chi2/dof = 9 outside [0.25, 4]"]
    write_calibration(record, path)
    with pytest.raises(GfoptError, match="marked failed .static chi2/dof = 9"):
        read_calibration(path, LAYOUT)
    cal = read_calibration(path, LAYOUT, allow_failed=True)
    with pytest.raises(GfoptError, match="marked failed"):
        cal.apply(LAYOUT, run.recording.readings)
    assert isinstance(cal, Calibration)


def test_cli_table_free_recording_gate_force_and_report(tmp_path):
    from gfopt.recording import write_recording

    run = simulate_handheld(
        LAYOUT, seed=11, unit_seed=11, duration=DURATION, drift=0.0, motion=MOTION
    )
    rec = tmp_path / "rec.csv"
    write_recording(run.recording, rec)
    cal, rep = tmp_path / "cal.json", tmp_path / "report.txt"
    gravity = f"{run.truth.gravity:.6f}"
    ok = run_cli(
        "calibrate",
        "mimu4444-corners",
        rec,
        "-o",
        cal,
        "--gravity",
        gravity,
        "--max-samples",
        "150",
        "--report",
        rep,
        timeout=300,
    )
    assert ok.returncode == 0, ok.stderr
    assert re.search(
        r"self-calibration from .*: (9|10) static poses, 150 of \d+ usable dynamic samples used",
        ok.stdout,
    ), ok.stdout
    assert (
        "gravity: " in ok.stdout and "(given)" in ok.stdout and "quality gate: passed" in ok.stdout
    )
    record = json.loads(cal.read_text())
    assert record["version"] == 2 and record["status"] == "ok"
    assert record["gravity"] == {
        "value_mps2": float(gravity),
        "std": None,
        "fitted": False,
        "note": "given",
    }
    assert "a1x" in rep.read_text()
    # a gate the fit cannot pass: exit 2, one line, nothing written; --force writes it marked failed
    cal.unlink()
    bad = run_cli(
        "calibrate",
        "mimu4444-corners",
        rec,
        "-o",
        cal,
        "--static-only",
        "--chi2-max",
        "0.3",
        timeout=300,
    )
    assert bad.returncode == 2 and not cal.exists()
    assert len(bad.stderr.strip().splitlines()) == 1 and "quality gate" in bad.stderr
    forced = run_cli(
        "calibrate",
        "mimu4444-corners",
        rec,
        "-o",
        cal,
        "--static-only",
        "--chi2-max",
        "0.3",
        "--force",
        timeout=300,
    )
    assert forced.returncode == 0 and "marked failed" in forced.stdout
    assert json.loads(cal.read_text())["status"] == "failed"
    with pytest.raises(GfoptError, match="marked failed"):
        read_calibration(cal, LAYOUT)
