"""The handheld scenario: a board with gyros recorded as a real one is, and the truth behind it."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from gfopt import catalogue
from gfopt.errors import GfoptError
from gfopt.simulate import (
    AccelerometerModel,
    DriftSpec,
    GyroModel,
    HandheldMotion,
    UnitSpec,
    draw_unit,
    simulate_handheld,
)

BOARD = catalogue.load("mimu4444-corners")
#: A short recording: 4 poses, then about 9 s of fast turning.
SHORT = HandheldMotion(poses=4, hold_s=2.0, move_s=1.0, ramp_s=1.0, rate_rms_dps=1200.0)
EXACT = {
    "accelerometer": AccelerometerModel(noise=False, saturate=False, quantise=False),
    "gyro": GyroModel(noise=False, saturate=False, quantise=False),
}


def _run(**changes):
    options = {"seed": 3, "unit_seed": 7, "duration": 20.0, "motion": SHORT}
    options.update(changes)
    return simulate_handheld(BOARD, **options)


@pytest.fixture(scope="module")
def run():
    return _run()


def _rigid_body(truth) -> np.ndarray:
    """The readings the truth implies: the rigid-body formula, element by element."""
    out = np.empty((len(truth.t), len(truth.ids)))
    for i, kind in enumerate(truth.kinds):
        s, r = truth.sensitivity[i], truth.positions[i]
        if kind == "gyro":
            out[:, i] = truth.w @ s
        else:
            f = truth.p + np.cross(truth.wdot, r) + np.cross(truth.w, np.cross(truth.w, r))
            out[:, i] = f @ s
    bias = np.stack(
        [
            np.interp(truth.t, truth.bias_knot_t, truth.bias_knots[:, i])
            for i in range(len(truth.ids))
        ],
        axis=1,
    )
    return out + bias


def test_noise_free_readings_are_the_model_of_the_truth():
    exact = _run(**EXACT)
    np.testing.assert_allclose(
        exact.recording.readings, _rigid_body(exact.truth), rtol=0, atol=1e-12
    )
    np.testing.assert_array_equal(exact.recording.readings, exact.exact)
    assert not exact.recording.clipped.any()
    # The readings hold what the layout declares: ids, kinds, units (gyros in rad/s).
    assert exact.recording.ids == BOARD.ids and exact.recording.kinds == BOARD.kinds
    gyro = list(BOARD.gyro_indices)
    np.testing.assert_allclose(
        exact.recording.readings[:, gyro],
        exact.truth.w @ exact.truth.sensitivity[gyro].T + exact.truth.bias()[:, gyro],
        atol=1e-12,
    )


def test_same_seeds_same_recording_and_the_unit_follows_its_seed(run):
    again = _run()
    np.testing.assert_array_equal(run.recording.readings, again.recording.readings)
    np.testing.assert_array_equal(run.truth.w, again.truth.w)
    other = _run(seed=4)
    assert not np.array_equal(other.recording.readings, run.recording.readings)
    assert not np.array_equal(other.truth.w, run.truth.w)
    # Same unit seed, another recording: the same unit (biases, gains, positions, lab gravity),
    # turned on afresh (the turn-on offsets differ, by the stated amounts).
    unit_bias = run.truth.bias0 - run.truth.turn_on_offset
    np.testing.assert_allclose(
        other.truth.bias0 - other.truth.turn_on_offset, unit_bias, atol=1e-15
    )
    spec = DriftSpec()
    gyro = np.array([k == "gyro" for k in run.truth.kinds])
    change = other.truth.bias0 - run.truth.bias0
    assert 0.5 < np.std(change[gyro]) / (np.sqrt(2) * spec.gyro_turn_on_std) < 1.6
    assert 0.5 < np.std(change[~gyro]) / (np.sqrt(2) * spec.accel_turn_on_std) < 1.6
    np.testing.assert_array_equal(other.truth.sensitivity, run.truth.sensitivity)
    np.testing.assert_array_equal(other.truth.positions, run.truth.positions)
    assert other.truth.gravity == run.truth.gravity
    unit = _run(unit_seed=8)
    assert not np.array_equal(unit.truth.bias0, run.truth.bias0)
    np.testing.assert_array_equal(unit.truth.w, run.truth.w)  # the motion is the recording's


def test_clipped_exactly_where_beyond_full_scale(run):
    rec, truth = run.recording, run.truth
    gyro = np.array([k == "gyro" for k in rec.kinds])
    assert rec.clipped[:, gyro].any(axis=1).sum() > 5  # the fast phase clips the gyros
    assert not rec.clipped[:, ~gyro].any()
    np.testing.assert_array_equal(rec.clipped, np.abs(rec.readings) >= rec.full_scale)
    np.testing.assert_allclose(rec.full_scale[gyro], 32767 * math.radians(1 / 16.4))
    np.testing.assert_allclose(rec.full_scale[~gyro], 32767 * 9.80665 / 2048)
    assert math.degrees(rec.full_scale[gyro][0]) == pytest.approx(1998, abs=0.5)
    # Quantised: whole counts of the element's LSB.
    counts = rec.readings / truth.lsb
    np.testing.assert_allclose(counts, np.rint(counts), atol=1e-6)
    # Without noise, a sample is clipped exactly where its value rounds to the rail or beyond.
    quiet = _run(accelerometer=AccelerometerModel(noise=False), gyro=GyroModel(noise=False))
    beyond = np.abs(np.rint(quiet.exact / quiet.truth.lsb)) >= 32767
    np.testing.assert_array_equal(quiet.recording.clipped, beyond)
    inside = ~beyond
    assert (
        np.max(
            np.abs(quiet.recording.readings - quiet.exact)[inside]
            / quiet.truth.lsb[None].repeat(len(quiet.truth.t), 0)[inside]
        )
        <= 0.5 + 1e-9
    )
    np.testing.assert_array_equal(
        quiet.recording.readings[beyond], (np.sign(quiet.exact) * quiet.truth.full_scale)[beyond]
    )


def test_drift_present_absent_and_paired():
    drifting = _run(drift=1.0, **EXACT)
    steady = _run(drift=0.0, **EXACT)
    np.testing.assert_array_equal(
        steady.truth.bias(), np.broadcast_to(steady.truth.bias0, steady.truth.bias().shape)
    )
    np.testing.assert_array_equal(drifting.truth.bias0, steady.truth.bias0)
    change = drifting.truth.bias() - drifting.truth.bias0
    assert np.all(np.abs(change[-1]) > 0) and np.all(change[0] == 0)
    # Only the bias differs: the motion and the rest of the model are drawn alike.
    np.testing.assert_allclose(
        drifting.exact - drifting.truth.bias(),
        steady.exact - steady.truth.bias(),
        rtol=0,
        atol=1e-12,
    )
    np.testing.assert_allclose(drifting.exact - steady.exact, change, rtol=0, atol=1e-12)
    double = _run(drift=2.0, **EXACT)
    np.testing.assert_allclose(
        double.truth.bias() - double.truth.bias0, 2 * change, rtol=1e-12, atol=1e-15
    )


def test_drift_has_the_stated_size():
    """Linear rates and walk steps over 192 elements: their stds are those of DriftSpec."""
    board = catalogue.load("mimu4444")
    spec = DriftSpec(knot_s=0.25)
    run = simulate_handheld(board, seed=1, duration=20.0, motion=SHORT, drift_spec=spec, **EXACT)
    gyro = np.array([k == "gyro" for k in run.truth.kinds])
    rate = run.truth.drift_rate
    for mask, std in ((gyro, spec.gyro_rate_std), (~gyro, spec.accel_rate_std)):
        assert 0.8 < np.std(rate[mask]) / std < 1.2
    steps = np.diff(run.truth.bias_knots, axis=0) - rate * spec.knot_s
    for mask, std in ((gyro, spec.gyro_walk_std), (~gyro, spec.accel_walk_std)):
        assert 0.9 < np.std(steps[:, mask]) / (std * math.sqrt(spec.knot_s)) < 1.1


def test_unit_errors_have_the_stated_size():
    board = catalogue.load("mimu4444")
    spec = UnitSpec()
    unit = draw_unit(board, 11, spec)
    gyro = np.array([k == "gyro" for k in board.kinds])
    for mask, bias, scale, tilt in (
        (~gyro, spec.accel_bias_std, spec.accel_scale_std, spec.accel_misalignment_std),
        (gyro, spec.gyro_bias_std, spec.gyro_scale_std, spec.gyro_misalignment_std),
    ):
        assert 0.75 < np.std(unit.bias0[mask]) / bias < 1.3
        assert 0.75 < np.std(unit.gain[mask] - 1) / scale < 1.3
        cos = np.sum(unit.directions[mask] * board.directions[mask], axis=1)
        angle = np.arccos(np.clip(cos, -1, 1))
        assert 0.75 < np.sqrt(np.mean(angle**2) / 2) / tilt < 1.3
    shift = unit.positions - board.positions
    for chip in board.chip_ids:
        members = list(board.chip_members(chip))
        np.testing.assert_array_equal(
            shift[members], np.broadcast_to(shift[members[0]], (len(members), 3))
        )
    assert 0.7 < np.std(shift[list(board.accelerometer_indices)[::3]]) / spec.position_std < 1.4
    assert spec.gravity_range[0] <= unit.gravity <= spec.gravity_range[1]
    assert unit.gravity != 9.80665
    assert draw_unit(board, 11, spec, gravity=9.81).gravity == 9.81
    np.testing.assert_array_equal(draw_unit(board, 11, spec, gravity=9.81).bias0, unit.bias0)


def test_poses_are_static_distinct_and_feel_gravity(run):
    truth = run.truth
    assert len(truth.pose_intervals) == SHORT.poses
    ups = []
    for k, (start, end) in enumerate(truth.pose_intervals):
        inside = (truth.t >= start) & (truth.t < end)
        assert inside.sum() > 50 and np.all(truth.pose[inside] == k)
        assert np.all(truth.w[inside] == 0) and np.all(truth.wdot[inside] == 0)
        np.testing.assert_allclose(
            np.linalg.norm(truth.p[inside], axis=1), truth.gravity, rtol=1e-13
        )
        ups.append(truth.p[inside][0] / truth.gravity)
    assert np.all(truth.pose[truth.t >= truth.dynamic_interval[0]] == -1)
    cos = np.array(ups) @ np.array(ups).T
    assert np.max(cos[~np.eye(len(ups), dtype=bool)]) < 0.999  # gravity from other directions
    # The hand-turned phase goes beyond the gyros' range and ends at rest.
    assert np.degrees(np.max(np.abs(truth.w))) > 2000
    np.testing.assert_allclose(truth.w[-1], 0, atol=1e-12)


def test_rate_acceleration_attitude_and_position_agree():
    """Finite differences at 400 Hz: wdot = dw/dt, dR/dt = R [w x], p = R^T (r'' - g_n)."""
    run = _run(rate_hz=400.0, duration=16.0, **EXACT)
    truth = run.truth
    h = truth.t[1] - truth.t[0]
    mid = slice(1, -1)
    fd = (truth.w[2:] - truth.w[:-2]) / (2 * h)
    assert np.max(np.abs(fd - truth.wdot[mid])) < 1e-3 * np.max(np.abs(truth.wdot))
    R = truth.attitude  # five-point differences: the rate reaches 50 rad/s
    dR = (-R[4:] + 8 * R[3:-1] - 8 * R[1:-3] + R[:-4]) / (12 * h)
    W = np.einsum("tji,tjk->tik", R[2:-2], dR)
    w_fd = np.stack([W[:, 2, 1], W[:, 0, 2], W[:, 1, 0]], axis=1)
    assert np.max(np.abs(w_fd - truth.w[2:-2])) < 2e-4 * np.max(np.abs(truth.w))
    acc = (truth.velocity[2:] - truth.velocity[:-2]) / (2 * h)
    vel = (truth.position[2:] - truth.position[:-2]) / (2 * h)
    assert np.max(np.abs(vel - truth.velocity[mid])) < 1e-3 * np.max(np.abs(truth.velocity))
    g_n = np.array([0.0, 0.0, -truth.gravity])
    p_fd = np.einsum("tji,tj->ti", R[mid], acc - g_n)
    assert np.max(np.abs(p_fd - truth.p[mid])) < 1e-2


def test_recording_round_trip_csv_and_hdf5(run, tmp_path):
    from gfopt.recording import read_recording, write_recording

    for name in ("rec.csv", "rec.h5"):
        write_recording(run.recording, tmp_path / name)
        back = read_recording(tmp_path / name, layout=BOARD)
        np.testing.assert_allclose(back.readings, run.recording.readings, rtol=1e-9, atol=1e-12)
        np.testing.assert_array_equal(back.clipped, run.recording.clipped)
        assert back.kinds == run.recording.kinds


def test_truth_json(run, tmp_path):
    import json

    from gfopt.simulate import write_truth_json

    write_truth_json(run.truth, tmp_path / "truth.json")
    record = json.loads((tmp_path / "truth.json").read_text())
    assert record["format"] == "gfopt-handheld-truth" and record["gravity"] == run.truth.gravity
    np.testing.assert_array_equal(np.array(record["w"]), run.truth.w)
    np.testing.assert_array_equal(np.array(record["elements"]["bias0"]), run.truth.bias0)
    assert [tuple(iv) for iv in record["pose_intervals"]] == list(run.truth.pose_intervals)


@pytest.mark.parametrize(
    ("changes", "where"),
    [
        ({"drift": -1.0}, "drift"),
        ({"duration": 8.0}, "duration"),
        ({"seed": -1}, "seed"),
        ({"gravity": 0.0}, "gravity"),
        ({"motion": dataclasses.replace(SHORT, poses=0)}, "poses"),
    ],
)
def test_bad_options_are_one_line_errors(changes, where):
    with pytest.raises(GfoptError) as err:
        _run(**changes)
    assert err.value.where == where


def test_table_scenarios_refuse_the_handheld_name():
    from gfopt.simulate import layout_in_metres, simulate

    with pytest.raises(GfoptError, match="simulate_handheld"):
        simulate(layout_in_metres(catalogue.load("hm2017-proposed")), "handheld")


def test_drift_sweep_rate_error_grows_with_drift():
    from gfopt.simulate import drift_sweep, drift_table, format_drift_table

    motion = HandheldMotion(poses=3, hold_s=2.0, move_s=1.0, ramp_s=1.0, rate_rms_dps=600.0)
    rows = drift_sweep(BOARD, levels=(0.0, 30.0), seeds=[2], duration=30.0, motion=motion)
    assert [(r.seed, r.level) for r in rows] == [(2, 0.0), (2, 30.0)]
    assert rows[0].accel_drift_mg == 0 and rows[1].accel_drift_mg > 1.0
    assert 0 < rows[0].relative < 0.02  # the turn-on calibration is exact: noise and quantisation
    assert rows[1].rms_w_error > 1.5 * rows[0].rms_w_error
    table = drift_table(rows)
    assert [r["level"] for r in table] == [0.0, 30.0] and "drift level" in format_drift_table(rows)
    # Another estimator: the truth itself has no error.
    perfect = drift_sweep(
        BOARD,
        levels=(1.0,),
        seeds=[2],
        duration=30.0,
        motion=motion,
        estimator_fn=lambda run: run.truth.w,
    )
    assert perfect[0].rms_w_error == 0 and perfect[0].rms_w == rows[0].rms_w
    # The measure is over the hand-turned phase.
    run = simulate_handheld(BOARD, seed=2, duration=30.0, motion=motion)
    dyn = run.truth.t >= run.truth.dynamic_interval[0]
    assert perfect[0].rms_w == pytest.approx(
        np.sqrt(np.mean(np.sum(run.truth.w[dyn] ** 2, axis=1))), rel=1e-12
    )


def test_table_scenarios_and_their_estimators_refuse_a_board_with_gyros():
    from gfopt.simulate import estimate, simulate

    with pytest.raises(GfoptError, match="48|24 gyro elements") as err:
        simulate(BOARD, "tumble", 1.0)
    assert err.value.where == "layout mimu4444-corners"
    with pytest.raises(GfoptError, match="gyro elements"):
        estimate(BOARD, np.zeros((5, BOARD.n_sensors)), 62.5)


def test_the_table_scenarios_can_use_the_mimu4444_accelerometers():
    from gfopt.simulate import SensorModel, layout_in_metres, simulate

    model = SensorModel.from_options(sensor="mimu4444")
    assert (
        model == SensorModel.mimu4444() and model.lsb == 9.80665 / 2048 and model.count_bits == 16
    )
    assert SensorModel.from_options() == SensorModel.adxl345()  # the default stays the ADXL345
    layout = layout_in_metres(catalogue.load("hm2017-proposed"))
    run = simulate(layout, "tumble", 2.0, seed=1, sensor_model=model)
    np.testing.assert_array_equal(run.readings, run.counts * model.lsb)
    np.testing.assert_allclose(run.noise_std, 790e-6 * 9.80665 * math.sqrt(50.0))
    with pytest.raises(GfoptError, match="unknown sensor") as err:
        SensorModel.from_options(sensor="bmi160")
    assert err.value.where == "sensor"


def test_dropped_samples_are_missing_rows_counted_at_the_next(tmp_path):
    from gfopt.recording import read_recording, write_recording

    run = _run(drop_fraction=0.05, **EXACT)
    rec, kept, T = run.recording, run.kept, len(run.truth.t)
    assert kept[0] == 0 and kept[-1] == T - 1 and 0.03 < 1 - len(kept) / T < 0.07
    np.testing.assert_array_equal(rec.t, run.truth.t[kept])
    np.testing.assert_array_equal(rec.readings, run.exact[kept])
    np.testing.assert_array_equal(rec.dropped[1:], np.diff(kept) - 1)
    assert rec.dropped[0] == 0 and rec.dropped.sum() == T - len(kept)
    assert _run().kept.tolist() == list(range(len(_run().truth.t)))  # none by default
    write_recording(rec, tmp_path / "rec.h5")
    np.testing.assert_array_equal(
        read_recording(tmp_path / "rec.h5", layout=BOARD).dropped, rec.dropped
    )
