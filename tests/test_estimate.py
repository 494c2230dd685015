"""gfopt.estimate and ``gfopt estimate``: against simulated truth, on a slice of the real log, bad input."""

from __future__ import annotations

import dataclasses
import json
import lzma
from pathlib import Path

import numpy as np
import pytest

from gfopt import catalogue
from gfopt.calibrate import Calibration
from gfopt.cli import run
from gfopt.errors import GfoptError
from gfopt.estimate import (
    ESTIMATE_COLUMNS,
    estimate_recording,
    gyro_reference,
    robust_noise,
)
from gfopt.recording import Recording, read_recording, write_recording

DATA = Path(__file__).resolve().parents[1] / "data" / "mimu4444"
PACKET = 106
SLICE = (29000, 32000)  # packets of exp_1: a static pose, then the hand-turned phase (gyros clip)
DEG = np.pi / 180


@pytest.fixture(scope="module")
def layout():
    return catalogue.load("mimu4444-corners")


@pytest.fixture(scope="module")
def sim(layout):
    """A short handheld run of the board (10 poses, then 20 s hand-turned; the gyros clip)."""
    from gfopt.simulate import HandheldMotion, simulate_handheld

    return simulate_handheld(
        layout, seed=1, duration=75.0, drift=0.0, drop_fraction=0.05,
        motion=HandheldMotion(poses=10, hold_s=4.5, move_s=1.5, ramp_s=1.0, rate_rms_dps=1100.0),
    )  # fmt: skip


@pytest.fixture(scope="module")
def exact(layout, sim):
    """The simulated unit's true calibration (biases, gains, directions, positions)."""
    tr = sim.truth
    return Calibration(
        layout_hash=layout.content_hash(), layout_name=layout.name, ids=tuple(layout.ids),
        bias=tr.bias0, scale_factor=tr.gain - 1.0, directions=tr.directions,
        positions=tr.positions, kinds=tuple(layout.kinds), label="exact",
    )  # fmt: skip


class _Rows:
    """The truth at the recording's rows (some samples were dropped: ``sim.kept``)."""

    def __init__(self, sim):
        k, tr = sim.kept, sim.truth
        self.t, self.w, self.wdot, self.p, self.pose = (
            tr.t[k],
            tr.w[k],
            tr.wdot[k],
            tr.p[k],
            tr.pose[k],
        )
        self.dynamic_interval = tr.dynamic_interval


def _fast(sim, min_rate=300 * DEG):
    tr = _Rows(sim)
    dyn = (tr.t > tr.dynamic_interval[0]) & (tr.t < tr.dynamic_interval[1])
    return dyn & (np.linalg.norm(tr.w, axis=1) > min_rate)


def _zrms(err, sigma):
    return np.sqrt(np.mean((err / sigma) ** 2, axis=0))


@pytest.mark.parametrize("model_error", [False, True])
def test_fusion_error_is_within_its_sigma_on_simulated_truth(layout, sim, exact, model_error):
    """NEES: with the true unit and no model-error floor, the errors match the reported sigma.

    With `model_error` the weights follow the misfit the readings show; the simulated
    board is rigid, so that adds (almost) nothing and the sigma stays right.
    """
    est = estimate_recording(
        layout, sim.recording, calibration=exact, relative_noise=0.0, model_error=model_error
    )
    if model_error:
        acc = np.asarray(layout.accelerometer_indices)
        assert est.info["model_error_median_mps2"] < 0.3 * np.median(sim.truth.noise_std[acc])
    assert est.estimator == "fusion" and est.use_gyros
    tr, sel = _Rows(sim), _fast(sim)
    assert sel.sum() > 300
    for got, true, sigma in (
        (est.w, tr.w, est.w_sigma),
        (est.wdot, tr.wdot, est.wdot_sigma),
        (est.p, tr.p, est.p_sigma),
    ):
        z = _zrms(got[sel] - true[sel], sigma[sel])
        assert np.all(z > 0.75) and np.all(z < 1.35), z
    nees = np.mean(
        np.einsum(
            "ti,ti->t",
            (est.w - tr.w)[sel] / est.w_sigma[sel],
            (est.w - tr.w)[sel] / est.w_sigma[sel],
        )
    )
    assert 2.0 < nees < 4.5  # chi2 with 3 dof: mean 3


def test_fusion_drops_clipped_gyros_and_keeps_the_rate(layout, sim, exact):
    est = estimate_recording(layout, sim.recording, calibration=exact, relative_noise=0.0)
    gi = np.asarray(layout.gyro_indices)
    clipped = np.asarray(sim.recording.clipped)[:, gi].any(axis=1)
    assert clipped.sum() > 50
    w_true = _Rows(sim).w
    err = np.linalg.norm(est.w - w_true, axis=1)[clipped]
    rate = np.linalg.norm(w_true, axis=1)[clipped]
    # A clipped reading taken at face value would be off by |w| - 2000 deg/s (hundreds of deg/s).
    assert np.sqrt(np.mean(err**2)) / np.sqrt(np.mean(rate**2)) < 0.005
    assert est.info["samples_with_clipped_gyro"] == int(clipped.sum())
    # ... and the reported sigma grows there: the clipped axes rest on the centripetal terms.
    assert np.median(est.w_sigma[clipped].max(axis=1)) > 3 * np.median(
        est.w_sigma[~clipped].max(axis=1)
    )


def test_gyro_free_filter_on_simulated_truth(layout, sim, exact):
    est = estimate_recording(
        layout, sim.recording, calibration=exact, use_gyros=False, relative_noise=0.0
    )
    assert est.estimator == "filter" and not est.use_gyros
    assert sim.recording.n_dropped > 10  # the filter steps over the gaps (dt from the times)
    tr, sel = _Rows(sim), _fast(sim)
    err = est.w[sel] - tr.w[sel]
    rel = np.sqrt(np.mean(np.sum(err**2, axis=1))) / np.sqrt(
        np.mean(np.sum(tr.w[sel] ** 2, axis=1))
    )
    assert rel < 0.02, rel
    z = _zrms(err, est.w_sigma[sel])
    assert np.all(z > 0.5) and np.all(z < 2.0), z
    # At rest the zero-rate pseudo-reading holds w at 0.
    still = tr.pose >= 0
    assert np.degrees(np.median(np.linalg.norm(est.w[still], axis=1))) < 1.0
    assert est.info["samples_at_rest"] > 0.8 * still.sum()


def test_robust_noise_finds_the_white_noise(sim):
    acc = np.asarray(sim.recording.kinds) == "accelerometer"
    got = robust_noise(np.asarray(sim.recording.readings)[:, acc])
    true = sim.truth.noise_std[acc]
    assert np.all(np.abs(got / true - 1) < 0.25), got / true


# -- the real log -------------------------------------------------------------------------------


def _packets(raw: bytes) -> list[int]:
    """Offsets of the packets with a good checksum (resynchronising on the header)."""
    out, i = [], 0
    while i + PACKET <= len(raw):
        if (
            raw[i] == 0xAA
            and raw[i + 3] == 100
            and sum(raw[i : i + 104]) % 65536 == int.from_bytes(raw[i + 104 : i + 106], "big")
        ):
            out.append(i)
            i += PACKET
        else:
            i += 1
    return out


@pytest.fixture(scope="module")
def real_logs(tmp_path_factory):
    """A slice of exp_1 as a raw log, and the same slice with every gyro count zeroed."""
    raw = lzma.decompress((DATA / "exp_1.bin.xz").read_bytes())
    offsets = _packets(raw)[SLICE[0] : SLICE[1]]
    packets = [bytearray(raw[o : o + PACKET]) for o in offsets]
    zeroed = []
    for p in packets:
        q = bytearray(p)
        for k in range(8):
            base = 8 + 12 * k + 6  # IMU k: accelerometer x, y, z, then gyro x, y, z (int16 each)
            q[base : base + 6] = bytes(6)
        q[104:106] = (sum(q[:104]) % 65536).to_bytes(2, "big")
        zeroed.append(q)
    d = tmp_path_factory.mktemp("real")
    (d / "slice.bin").write_bytes(b"".join(packets))
    (d / "zeroed.bin").write_bytes(b"".join(zeroed))
    return d / "slice.bin", d / "zeroed.bin"


def test_no_gyro_is_bit_identical_when_every_gyro_count_is_zeroed(real_logs, tmp_path, capsys):
    original, zeroed = real_logs
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    assert run(["estimate", "mimu4444-corners", str(original), "--no-gyro", "-o", str(a)]) == 0
    assert run(["estimate", "mimu4444-corners", str(zeroed), "--no-gyro", "-o", str(b)]) == 0
    assert a.read_bytes() == b.read_bytes()
    # The zeroed log really differs where gyros count (with gyros the estimates differ).
    c, d = tmp_path / "c.csv", tmp_path / "d.csv"
    assert run(["estimate", "mimu4444-corners", str(original), "-o", str(c)]) == 0
    assert run(["estimate", "mimu4444-corners", str(zeroed), "-o", str(d)]) == 0
    assert c.read_bytes() != d.read_bytes()
    header = a.read_text().splitlines()[0].split(",")
    assert tuple(header) == ESTIMATE_COLUMNS
    rows = np.loadtxt(a, delimiter=",", skiprows=1)
    assert rows.shape == (SLICE[1] - SLICE[0], len(ESTIMATE_COLUMNS))
    assert np.array_equal(rows[:, 0], np.arange(len(rows)))
    capsys.readouterr()


def test_real_slice_fusion_against_the_gyro_reference(layout, real_logs, tmp_path, capsys):
    out = tmp_path / "est.csv"
    assert run(["estimate", "mimu4444-corners", str(real_logs[0]), "-o", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["estimator"] == "fusion" and summary["kept"] == SLICE[1] - SLICE[0]
    c = summary["against_gyro_reference"]
    assert c["samples_compared"] > 500 and c["rms_error_percent"] < 3.0
    assert summary["samples_with_clipped_gyro"] > 100
    assert c["clip_agreement_all"] > 0.95  # past the gyros' range the accelerometers carry the rate
    q = summary["gyro_reference_quality"]
    assert 0 < q["chip_spread_percent"] < 5


def test_gyro_reference_is_the_mean_of_the_triads(layout, real_logs):
    rec = read_recording(real_logs[0], layout=layout)
    ref = gyro_reference(layout, rec)
    assert ref.chip_w.shape == (8, rec.n_samples, 3)
    assert np.allclose(ref.w, ref.chip_w.mean(axis=0), atol=1e-12)
    assert abs(ref.full_scale - 32767 / 16.4 * DEG) < 1e-9  # the int16 rail
    # Bias-free at rest (the biases come from the static interval).
    assert np.degrees(np.abs(np.median(ref.w[:500], axis=0))).max() < 0.5


# -- bad input ----------------------------------------------------------------------------------


def test_recording_of_another_layout_is_refused(layout, real_logs, tmp_path, capsys):
    assert run(["estimate", "mimu4444", str(real_logs[0]), "-o", str(tmp_path / "x.csv")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "error" in err
    assert not (tmp_path / "x.csv").exists()
    rec = read_recording(real_logs[0], layout=layout)
    other = Recording(
        t=rec.t, ids=tuple(f"z{i}" for i in rec.ids), kinds=rec.kinds, readings=rec.readings
    )
    with pytest.raises(GfoptError, match="lacks 48 element"):
        estimate_recording(layout, other)


def test_failed_calibration_is_refused(layout, sim, exact, tmp_path, capsys):
    from gfopt.calibrate._selfcal import self_calibrate

    t = np.asarray(sim.recording.t)
    poses = [
        (int(np.searchsorted(t, a)), int(np.searchsorted(t, b)))
        for a, b in sim.truth.pose_intervals
    ]
    record = self_calibrate(layout, sim.recording, poses, dynamic=False, drift=False).to_dict()
    rec_path = tmp_path / "sim.csv"
    write_recording(sim.recording, rec_path)
    good, bad = tmp_path / "good.json", tmp_path / "bad.json"
    good.write_text(json.dumps(record))
    bad.write_text(
        json.dumps(
            {**record, "status": "failed", "failures": ["static chi2/dof = 9 outside [0.25, 4]"]}
        )
    )
    assert run(["estimate", "mimu4444-corners", str(rec_path), "--calibration", str(good),
                "--no-gyro", "-o", str(tmp_path / "g.csv")]) == 0  # fmt: skip
    assert run(["estimate", "mimu4444-corners", str(rec_path), "--calibration", str(bad),
                "-o", str(tmp_path / "b.csv")]) == 2  # fmt: skip
    err = capsys.readouterr().err
    assert "failed" in err and not (tmp_path / "b.csv").exists()
    with pytest.raises(GfoptError, match="marked failed"):
        estimate_recording(
            layout, sim.recording, calibration=dataclasses.replace(exact, status="failed")
        )


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--estimator", "kalman"], "unknown estimator"),
        (["--no-gyro", "--estimator", "fusion"], "needs gyros"),
        (["--q-jerk", "-1"], "positive"),
    ],
)
def test_bad_options_exit_2(real_logs, tmp_path, capsys, args, message):
    assert (
        run(
            [
                "estimate",
                "mimu4444-corners",
                str(real_logs[0]),
                "-o",
                str(tmp_path / "x.csv"),
                *args,
            ]
        )
        == 2
    )
    assert message in capsys.readouterr().err
    assert not (tmp_path / "x.csv").exists()


def test_a_sample_that_determines_nothing_is_refused(layout, sim, exact):
    rec = sim.recording
    clipped = np.array(rec.clipped)
    clipped[100] = True  # every reading of sample 100 at its rail: nothing is measured there
    bad = rec.replace(clipped=clipped)
    with pytest.raises(GfoptError, match="do not determine"):
        estimate_recording(layout, bad, calibration=exact)
    # The filter predicts through it instead.
    est = estimate_recording(layout, bad, calibration=exact, use_gyros=False)
    assert np.all(np.isfinite(est.w)) and est.n_kept == rec.n_samples


def test_filter_steps_over_a_gap_by_the_sample_times():
    """With no information in the readings the filter integrates wdot over the actual times."""
    import jax.numpy as jnp

    from gfopt.estimate._filter import rate_filter

    # As many samples as the real slice, so that the compiled filter is reused (a 0.5 s gap).
    n = (SLICE[1] - SLICE[0]) // 2
    t = np.concatenate([np.arange(n) * 0.016, n * 0.016 + 0.5 + np.arange(n) * 0.016])
    T = len(t)
    dt = np.concatenate([[0.0], np.diff(t)])
    x0 = np.array([0.0, 0.0, 0.0, 2.0, -1.0, 0.5])  # wdot in rad/s^2
    xs, _, xf, _ = rate_filter(
        jnp.zeros((T, 9, 9)), jnp.zeros((T, 9)), jnp.zeros(T), jnp.asarray(dt), 1e-12,
        float("inf"), float("inf"), jnp.zeros(T), jnp.asarray(x0), jnp.eye(6) * 1e-12,
    )  # fmt: skip
    expected = x0[3:] * (t[-1] - t[0])
    assert np.allclose(np.asarray(xf)[-1, :3], expected, rtol=1e-9)
    assert np.allclose(np.asarray(xs)[-1, :3], expected, rtol=1e-6)
