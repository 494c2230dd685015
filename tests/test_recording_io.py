"""Recordings: the type's checks, CSV and HDF5 round trips with gyros, bad files, `gfopt recording info`."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from gfopt import catalogue
from gfopt.errors import FormatError, GfoptError
from gfopt.recording import Recording, detect_format, read_recording, write_recording
from helpers import run_cli

DATA = Path(__file__).resolve().parents[1] / "data" / "mimu4444"
CORNERS = catalogue.load("mimu4444-corners")


def _recording(n=200, seed=0, **changes) -> Recording:
    """A recording of the corner layout: gravity plus noise, one gyro clipping, two drops."""
    rng = np.random.default_rng(seed)
    kinds = np.array(CORNERS.kinds)
    readings = rng.normal(0, 0.05, (n, CORNERS.n_sensors)) + np.where(
        kinds == "gyro", 0.0, 9.8 / np.sqrt(3)
    )
    full_scale = np.where(kinds == "gyro", 34.9, 156.9)
    readings[10:14, 3] = 34.9  # a gyro at its clip
    readings[20, 4] = -34.9
    dropped = np.zeros(n, np.int64)
    dropped[[50, 120]] = [2, 1]
    t = (np.arange(n) + np.cumsum(dropped)) * 0.016
    rec = Recording(
        t=t,
        ids=CORNERS.ids,
        kinds=CORNERS.kinds,
        readings=readings,
        dropped=dropped,
        full_scale=full_scale,
        source="made",
        format="simulation",
        meta={"seed": seed},
    )
    return rec.replace(**changes) if changes else rec


def test_the_type_checks_itself():
    rec = _recording()
    assert rec.clipped.sum() == 5 and rec.clipped[10:14, 3].all() and rec.clipped[20, 4]
    assert rec.n_dropped == 3 and rec.has_gyros and len(rec.gyro_indices) == 24
    assert rec.accelerometers().kinds == ("accelerometer",) * 24 and rec.gyros().ids[0] == "g1x"
    assert rec.units[:4] == ("m/s^2",) * 3 + ("rad/s",)
    assert abs(rec.rate_hz - 62.5) < 1e-9
    with pytest.raises(ValueError):
        rec.readings[0, 0] = 1.0  # read-only
    for changes, message in [
        ({"t": np.r_[0.0, 0.0, np.arange(2, 200) * 0.016]}, "made: times must increase strictly"),
        (
            {"readings": np.full((200, 48), np.nan)},
            "made: non-finite reading at sample 0, element a1x",
        ),
        ({"ids": ("a1x",) * 48}, "duplicate element id 'a1x'"),
        ({"kinds": ("magnetometer",) * 48}, "unknown element kind 'magnetometer'"),
        ({"dropped": -np.ones(200)}, "dropped must be one count >= 0"),
    ]:
        with pytest.raises(FormatError, match=message):
            rec.replace(**changes)


def test_select_reorders_and_names_what_is_missing():
    rec = _recording()
    shuffled = rec.columns(np.random.default_rng(1).permutation(48))
    back = shuffled.select(CORNERS)
    np.testing.assert_array_equal(back.readings, rec.readings)
    np.testing.assert_array_equal(back.clipped, rec.clipped)
    with pytest.raises(
        FormatError,
        match=r"^made: the recording has no column for elements a1x, a1y, a1z, "
        r"g1x, g1y, g1z \(and 42 more\) of layout mimu4444-corners$",
    ):
        rec.columns(range(6, 48)).replace(ids=tuple(f"x{i}" for i in range(42))).select(CORNERS)
    other = rec.replace(kinds=("gyro",) + rec.kinds[1:])
    with pytest.raises(
        FormatError, match="element a1x is a accelerometer in layout mimu4444-corners but a gyro"
    ):
        other.select(CORNERS)


def test_csv_round_trip_with_gyros_drops_and_clip_levels(tmp_path):
    rec = _recording()
    write_recording(rec, tmp_path / "rec.csv")
    text = (tmp_path / "rec.csv").read_text()
    assert text.startswith("# full_scale: a=156.9 g=34.9\nt,sample,a_a1x,a_a1y,a_a1z,g_g1x,")
    back = read_recording(tmp_path / "rec.csv", layout=CORNERS)
    assert back.format == "csv" and back.ids == rec.ids and back.kinds == rec.kinds
    np.testing.assert_allclose(back.readings, rec.readings, rtol=1e-11, atol=1e-12)
    np.testing.assert_allclose(back.t, rec.t, rtol=1e-11)
    np.testing.assert_array_equal(back.dropped, rec.dropped)
    np.testing.assert_array_equal(back.clipped, rec.clipped)
    np.testing.assert_array_equal(back.full_scale, rec.full_scale)
    assert back.segment is None and back.command is None
    # Detected by content: the same file under any name.
    (tmp_path / "rec.bin").write_bytes((tmp_path / "rec.csv").read_bytes())
    assert detect_format(tmp_path / "rec.bin") == "csv"


def test_old_rate_table_csv_reads_unchanged(tmp_path):
    layout = catalogue.load("hm2017-proposed")
    header = "t,segment,command," + ",".join(f"a_{i}" for i in layout.ids)
    rows = [
        f"{0.01 * k},{k // 3 - 1},0.5," + ",".join(["1.5"] * layout.n_sensors) for k in range(9)
    ]
    (tmp_path / "old.csv").write_text(header + "\n" + "\n".join(rows) + "\n")
    rec = read_recording(tmp_path / "old.csv", layout=layout)
    assert rec.kinds == ("accelerometer",) * layout.n_sensors and rec.segment.tolist()[:4] == [
        -1,
        -1,
        -1,
        0,
    ]
    assert np.all(rec.command == 0.5) and not rec.clipped.any() and np.all(np.isinf(rec.full_scale))
    from gfopt.calibrate import read_recording as read_table_recording

    same = read_table_recording(tmp_path / "old.csv", layout)
    np.testing.assert_array_equal(same.readings, rec.readings)
    assert same.full_scale[0] < 160  # the ADXL345's clip there


@pytest.mark.parametrize(
    "text, message",
    [
        ("\ufefft,a_x\n0,1\n0.1,2\n", None),  # a byte-order mark is accepted
        ("t,a_x\n0,1\n0.1,nan\n", r"bad\.csv: column a_x: non-finite values at line 3$"),
        ("t,a_x,g_y\n0,1,2\n0.1,2\n", r"bad\.csv:3: has 2 fields, the header has 3$"),
        ("t,a_x\n0,1\n0,2\n", r"bad\.csv: column t: times must increase strictly \(line 3\)$"),
        ("t,a_x,q\n0,1,2\n", r"bad\.csv:1: unexpected column q \(readings are a_<id> or g_<id>"),
        ("t,a_x,a_x\n0,1,2\n", r"bad\.csv:1: duplicate column name a_x$"),
        (
            "t,sample,a_x\n0,0,1\n0.1,0,2\n",
            r"bad\.csv: column sample: must be whole numbers >= 0 that increase",
        ),
        ("# full_scale: a=-3\nt,a_x\n0,1\n", r"bad\.csv: full_scale item 'a=-3'"),
        ("t,a_x\n", r"bad\.csv: the recording has no samples$"),
    ],
)
def test_bad_csv_is_one_line(tmp_path, text, message):
    path = tmp_path / "bad.csv"
    path.write_text(text, encoding="utf-8")
    if message is None:
        rec = read_recording(path)
        assert rec.ids == ("x",) and rec.readings[:, 0].tolist() == [1.0, 2.0]
        return
    with pytest.raises(FormatError, match=message) as err:
        read_recording(path, format="csv")
    assert "\n" not in str(err.value)


def test_csv_of_another_layout_and_a_huge_header_line(tmp_path):
    write_recording(_recording(), tmp_path / "rec.csv")
    with pytest.raises(FormatError, match=r"rec\.csv:2: missing columns a_a11, a_a12"):
        read_recording(tmp_path / "rec.csv", layout=catalogue.load("hm2017-proposed"))
    # 64 MiB without a line break: refused after reading 1 MiB of it.
    import tracemalloc

    path = tmp_path / "long.csv"
    with open(path, "wb") as fh:
        fh.write(b"t," + b"a_x," * (16 << 20))
    tracemalloc.start()
    try:
        with pytest.raises(FormatError, match=r"long\.csv: line 1 is longer than 1048576 bytes"):
            read_recording(path, format="csv")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 8 << 20, peak


def test_hdf5_round_trip_is_exact(tmp_path):
    rec = _recording(segment=np.arange(200) // 50 - 1, command=np.linspace(0, 1, 200))
    clipped = rec.clipped.copy()
    clipped[100, 0] = True  # flagged by a reader below the nominal full scale
    rec = rec.replace(clipped=clipped).with_annotations(static_intervals=[{"start": 1, "stop": 5}])
    write_recording(rec, tmp_path / "rec.h5")
    assert (tmp_path / "rec.h5").read_bytes()[:8] == b"\x89HDF\r\n\x1a\n"
    (tmp_path / "rec.csv").write_bytes(
        (tmp_path / "rec.h5").read_bytes()
    )  # the name does not matter
    back = read_recording(tmp_path / "rec.csv")
    assert back.format == "hdf5" and back.ids == rec.ids and back.kinds == rec.kinds
    for name in ("t", "readings", "clipped", "dropped", "full_scale", "segment", "command"):
        np.testing.assert_array_equal(getattr(back, name), getattr(rec, name))
    assert back.meta["seed"] == 0 and back.meta["written_from"] == "made"
    assert back.annotations == {"static_intervals": [{"start": 1, "stop": 5}]}
    write_recording(rec, tmp_path / "forced.dat", format="hdf5")
    assert detect_format(tmp_path / "forced.dat") == "hdf5"


def test_hdf5_that_is_not_a_recording(tmp_path):
    import h5py

    with h5py.File(tmp_path / "other.h5", "w") as f:
        f["x"] = np.arange(3)
    with pytest.raises(FormatError, match=r"other\.h5: an HDF5 file but not a gfopt recording"):
        read_recording(tmp_path / "other.h5")
    with h5py.File(tmp_path / "part.h5", "w") as f:
        f.attrs["format"] = "gfopt-recording"
        f["t"] = np.arange(3.0)
    with pytest.raises(FormatError, match=r"part\.h5: missing datasets readings, ids, kinds"):
        read_recording(tmp_path / "part.h5")


def test_writers_are_atomic(tmp_path):
    rec = _recording()
    (tmp_path / "rec.csv").write_text("old")
    bad = rec.replace(full_scale=None)
    object.__setattr__(bad, "readings", None)  # a writer that fails half way
    with pytest.raises(ValueError):
        write_recording(bad, tmp_path / "rec.csv")
    assert (tmp_path / "rec.csv").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rec.csv"]
    with pytest.raises(GfoptError, match="is a directory"):
        write_recording(rec, tmp_path)


def test_compat_writer_keeps_the_rate_table_format(tmp_path):
    from gfopt.calibrate import recording_columns, recording_from_run
    from gfopt.calibrate import write_recording as write_table_recording
    from gfopt.simulate import SensorModel, layout_in_metres, simulate

    layout = layout_in_metres(catalogue.load("hm2017-proposed"))
    run = simulate(
        layout,
        "calibration",
        None,
        50.0,
        1,
        SensorModel.ideal(),
        unit_seed=5,
        poses=6,
        rates_dps=(),
        hold_s=0.5,
        move_s=0.5,
    )
    write_table_recording(run, tmp_path / "rec.csv")
    assert (tmp_path / "rec.csv").read_text().splitlines()[0] == ",".join(recording_columns(layout))
    rec = recording_from_run(run)
    assert rec.format == "simulation" and rec.segment is not None and not rec.clipped.any()
    from gfopt.calibrate import SATURATION_MPS2

    assert np.all(rec.full_scale == SATURATION_MPS2)  # the ADXL345's clip, as the table fit refuses
    back = read_recording(tmp_path / "rec.csv", layout=layout)
    np.testing.assert_array_equal(back.segment, rec.segment)


# -- the command ------------------------------------------------------------------------------


def test_cli_info_on_a_real_log():
    out = run_cli("recording", "info", DATA / "exp_3.bin.xz", "--layout", "mimu4444-corners")
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[0].endswith(
        "exp_3.bin.xz: mimu, 37541 samples, 48 channels (24 accelerometers, 24 gyros)"
    )
    assert (
        "rate 62.500 Hz" in lines[1]
        and "timestamp wraps 9" in lines[2]
        and "bad checksums 0" in lines[2]
    )
    assert "g1x 432" in out.stdout and "static intervals: 21 (window 1 s" in out.stdout
    assert "dynamic phase: samples" in out.stdout and "peak gyro 2000 deg/s" in out.stdout
    js = run_cli(
        "recording", "info", DATA / "exp_3.bin.xz", "--json", "--static-acc-threshold", "0.08"
    )
    assert js.returncode == 0, js.stderr
    record = json.loads(js.stdout)
    assert record["meta"]["packets"] == 37541 and record["clipped_samples"]["g1x"] == 432
    assert record["static_intervals"] == [] and record["static_thresholds"]["acc_threshold"] == 0.08


def test_cli_bad_input_exits_2_in_one_line(tmp_path):
    (tmp_path / "junk.bin").write_bytes(np.random.default_rng(0).bytes(3000))
    for args, message in [
        ((tmp_path / "junk.bin",), "junk.bin: not a recording gfopt reads"),
        ((tmp_path / "junk.bin", "--format", "mimu"), "junk.bin: no valid MIMU packet"),
        ((tmp_path / "junk.bin", "--format", "nope"), "--format: unknown recording format 'nope'"),
        (
            (DATA / "exp_1.bin.xz", "--layout", "mimu4444"),
            "the log has 8 IMUs per packet but layout mimu4444",
        ),
        (
            (DATA / "exp_1.bin.xz", "--static-window", "0"),
            "--static-window: static window must be > 0 s",
        ),
    ]:
        out = run_cli("recording", "info", *args)
        assert out.returncode == 2, (args, out.stdout)
        assert message in out.stderr and len(out.stderr.strip().splitlines()) == 1, out.stderr


def test_cli_defaults_are_the_library_defaults():
    import inspect

    from gfopt.cli.recording import info
    from gfopt.recording import DEFAULT_STATIC

    params = inspect.signature(info).parameters
    given = {
        "window_s": "window",
        "acc_threshold": "acc_threshold",
        "gyro_threshold": "gyro_threshold",
        "min_duration_s": "min_duration",
    }
    assert {k: params[v].default for k, v in given.items()} == {k: DEFAULT_STATIC[k] for k in given}
