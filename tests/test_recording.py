"""Recordings: the MIMU packet reader on the real MIMU4444 logs and on crafted corrupt logs;
the static-interval finder on the real logs."""

from __future__ import annotations

import lzma
from pathlib import Path

import numpy as np
import pytest

from gfopt import catalogue
from gfopt.errors import FormatError
from gfopt.recording import (
    find_dynamic_phase,
    find_static_intervals,
    read_recording,
)
from gfopt.recording._mimu import ACC_SCALE, GYRO_SCALE, encode_packets

DATA = Path(__file__).resolve().parents[1] / "data" / "mimu4444"
CORNERS = catalogue.load("mimu4444-corners")

#: What the four real logs hold (measured once; the README gives exp_1's packet count).
REAL = {
    "exp_1": {"packets": 37439, "trailing": 83, "static": 20},
    "exp_2": {"packets": 39301, "trailing": 0, "static": 21},
    "exp_3": {"packets": 37541, "trailing": 0, "static": 21},
    "exp_4": {"packets": 38238, "trailing": 0, "static": 20},
}


@pytest.fixture(scope="module")
def real():
    """Each real log read once, with the corner layout."""
    return {name: read_recording(DATA / f"{name}.bin.xz", layout=CORNERS) for name in REAL}


@pytest.mark.parametrize("name", sorted(REAL))
def test_real_logs(real, name):
    rec = real[name]
    meta = rec.meta
    assert rec.format == "mimu" and rec.ids == CORNERS.ids and rec.kinds == CORNERS.kinds
    assert meta["packets"] == rec.n_samples == REAL[name]["packets"]
    assert meta["bad_checksums"] == meta["resyncs"] == meta["dropped_packets"] == 0
    assert meta["leading_bytes"] == 4 and meta["trailing_bytes"] == REAL[name]["trailing"]
    assert meta["truncated_last_packet"] == (REAL[name]["trailing"] > 0)
    # 64 MHz ticks wrap every 67.1 s: 9 times in 600-630 s, where the first tick says.
    last_tick = meta["first_timestamp_ticks"] + round(rec.duration_s * 64e6)
    assert meta["timestamp_wraps"] == last_tick // 2**32 == 9
    assert abs(rec.rate_hz - 62.5) < 1e-6 and 598 < rec.duration_s < 630
    assert np.all(np.diff(rec.t) > 0.0155)
    # At rest |f| is g (scale 9.80665/2048 per count: within the 1 % scale and 65 mg bias errors).
    iv = find_static_intervals(rec, layout=CORNERS)
    assert len(iv) == REAL[name]["static"]
    acc = list(rec.accelerometer_indices)
    f = np.array([np.linalg.norm(np.reshape(np.asarray(p.mean)[acc], (8, 3)), axis=1) for p in iv])
    assert abs(np.mean(f) - 9.80665) < 0.1 and np.all(
        np.abs(f - 9.80665) < 1.2
    )  # biases reach 0.64 m/s^2
    for pose in iv:
        assert pose.acc_std < 0.15 and pose.gyro_rate < 0.002 and pose.duration_s > 2
    # Consecutive poses differ by a turn of about 40 degrees: no pose is split in two.
    d = np.array([p.direction for p in iv])
    angles = np.degrees(np.arccos(np.clip(np.sum(d[1:] * d[:-1], axis=1), -1, 1)))
    assert np.all(angles > 30)
    # The hand-turned part: about 100 s at the end, where the gyros clip at 2000 deg/s.
    phase = find_dynamic_phase(rec, required=True)
    assert 95 < phase.duration_s < 105 and phase.t_start > iv[19].t_stop
    assert phase.peak_gyro >= 32767 * GYRO_SCALE - 1e-9
    gyro_clipped = rec.clipped[:, list(rec.gyro_indices)]
    assert 1000 <= phase.clipped_samples <= 1300
    assert gyro_clipped[phase.start : phase.stop].sum() == gyro_clipped.sum()  # only while turned
    assert not gyro_clipped[: iv[-1].stop if iv[-1].start < phase.start else iv[19].stop].any()


def test_real_clipping_is_at_the_int16_limits(real):
    rec = real["exp_1"]
    gyr = list(rec.gyro_indices)
    g = rec.readings[:, gyr]
    clipped = rec.clipped[:, gyr]
    counts = np.round(g / GYRO_SCALE)
    assert set(np.unique(counts[clipped])) == {-32768, 32767}
    assert not np.any(np.abs(counts[~clipped]) >= 32767)
    np.testing.assert_allclose(rec.full_scale[gyr], np.deg2rad(32767 / 16.4))
    np.testing.assert_allclose(
        rec.full_scale[list(rec.accelerometer_indices)], 32767 * 9.80665 / 2048
    )
    # Per channel counts (the report's table): every gyro axis clips in the fast part.
    per = clipped.sum(axis=0)
    assert per.min() >= 100 and per.sum() == 7552


def test_layout_axes_make_the_gyros_agree(real):
    """The corner layout's directions rotate each IMU's gyro into board axes; all eight agree."""
    rec = real["exp_1"]
    ok = ~rec.clipped.any(axis=1)
    board = []
    for chip in CORNERS.chip_ids:
        members = [i for i in CORNERS.chip_members(chip) if CORNERS.kinds[i] == "gyro"]
        d = CORNERS.directions[members]  # rows: the sensing directions in board axes
        board.append(rec.readings[:, members] @ d)  # w_board = D^T g for an orthonormal triad
    board = np.array(board)[:, ok]
    mean = board.mean(axis=0)
    rms = np.degrees(np.sqrt(np.mean(np.sum((board - mean) ** 2, axis=2), axis=1)))
    assert rms.max() < 15, (
        rms
    )  # deg/s: the gyros' scale errors of a few percent, at up to 2000 deg/s
    own = np.array(
        [
            rec.readings[:, [i for i in CORNERS.chip_members(c) if CORNERS.kinds[i] == "gyro"]]
            for c in CORNERS.chip_ids
        ]
    )[:, ok]  # in each IMU's own axes: the bottom ones disagree
    own_rms = np.degrees(np.sqrt(np.mean(np.sum((own - own.mean(axis=0)) ** 2, axis=2), axis=1)))
    assert own_rms.min() > 100, own_rms
    # Without a layout the reader names IMU k's channels a{k}x..g{k}z in packet order.
    raw = read_recording(DATA / "exp_1.bin.xz")
    assert raw.ids[:6] == ("a1x", "a1y", "a1z", "g1x", "g1y", "g1z")
    np.testing.assert_array_equal(raw.select(CORNERS).readings, rec.readings)


def test_a_log_of_another_board_is_refused_in_one_line(tmp_path):
    with pytest.raises(
        FormatError,
        match=r"exp_1\.bin\.xz: the log has 8 IMUs per packet but layout "
        r"mimu4444 has 32 chips",
    ) as err:
        read_recording(DATA / "exp_1.bin.xz", layout=catalogue.load("mimu4444"))
    assert "\n" not in str(err.value)
    four = tmp_path / "four.bin"
    four.write_bytes(encode_packets(np.zeros((20, 24), np.int64)))
    assert read_recording(four).meta["imus"] == 4 and read_recording(four).n_channels == 24
    with pytest.raises(FormatError, match="4 IMUs per packet but layout mimu4444-corners has 8"):
        read_recording(four, layout=CORNERS)


# -- crafted logs ------------------------------------------------------------------------------


def _counts(n=300, seed=0):
    rng = np.random.default_rng(seed)
    return rng.integers(-30000, 30000, size=(n, 48))


def _write(tmp_path, data: bytes, name="log.bin") -> Path:
    path = tmp_path / name
    path.write_bytes(data)
    return path


def test_clean_crafted_log_reads_exactly(tmp_path):
    counts = _counts()
    counts[5, 3], counts[6, 4], counts[7, 0], counts[8, 1] = 32767, -32768, 32766, -32767
    rec = read_recording(_write(tmp_path, encode_packets(counts)))
    scale = np.tile(np.r_[[ACC_SCALE] * 3, [GYRO_SCALE] * 3], 8)
    np.testing.assert_array_equal(rec.readings, counts * scale)
    np.testing.assert_allclose(rec.t, np.arange(300) * 0.016, rtol=0, atol=1e-12)
    assert rec.meta["packets"] == 300 and rec.n_dropped == 0 and rec.meta["timestamp_wraps"] == 0
    assert rec.meta["bad_checksums"] == rec.meta["resyncs"] == rec.meta["leading_bytes"] == 0
    assert np.argwhere(rec.clipped).tolist() == [
        [5, 3],
        [6, 4],
    ]  # +32767 and -32768, not one count less


def test_a_flipped_byte_costs_one_packet_and_one_resync(tmp_path):
    data = bytearray(encode_packets(_counts()))
    data[100 * 106 + 50] ^= 0x10
    rec = read_recording(_write(tmp_path, bytes(data)))
    assert rec.meta["bad_checksums"] == 1 and rec.meta["resyncs"] == 1
    assert rec.meta["skipped_bytes"] == 106 and rec.meta["packets"] == 299
    assert rec.n_dropped == 1 and rec.dropped[100] == 1 and rec.dropped.sum() == 1
    assert np.isclose(rec.t[100] - rec.t[99], 0.032)


def _fix_checksum(buf: np.ndarray, start: int) -> None:
    total = int(buf[start : start + 104].astype(np.int64).sum()) & 0xFFFF
    buf[start + 104 : start + 106] = [total >> 8, total & 0xFF]


def test_a_packet_look_alike_across_two_packets_is_not_taken(tmp_path):
    """Header, size and a good checksum that start inside packet 40 and end inside packet 41."""
    buf = np.frombuffer(encode_packets(_counts()), np.uint8).copy()
    k, off = 40 * 106, 20
    buf[k + off], buf[k + off + 3] = 0xAA, 100
    _fix_checksum(buf, k)
    fake = int(buf[k + off : k + off + 104].astype(np.int64).sum()) & 0xFFFF
    buf[k + off + 104 : k + off + 106] = [fake >> 8, fake & 0xFF]  # inside packet 41's counts
    _fix_checksum(buf, k + 106)
    rec = read_recording(_write(tmp_path, buf.tobytes()))
    assert rec.meta["packets"] == 300 and rec.meta["resyncs"] == 0 and rec.n_dropped == 0


def test_lost_bytes_resync_on_the_next_header(tmp_path):
    data = encode_packets(_counts())
    cut = (
        data[: 50 * 106 + 40] + data[53 * 106 + 7 :]
    )  # the middle of packet 50 to inside packet 53
    rec = read_recording(_write(tmp_path, cut))
    assert (
        rec.meta["packets"] == 296
        and rec.meta["dropped_packets"] == 4
        and rec.meta["drop_events"] == 1
    )
    assert rec.dropped[50] == 4 and rec.meta["resyncs"] == 1
    np.testing.assert_allclose(rec.t[50] - rec.t[49], 5 * 0.016)


def test_dropped_packets_are_counted_across_the_number_wrap(tmp_path):
    counts = _counts()
    numbers = (65530 + np.arange(300)) % 65536
    keep = np.setdiff1d(np.arange(300), [3, 4, 5, 200])  # 3..5 straddle the wrap at 65536
    data = encode_packets(
        counts[keep], numbers=numbers[keep], ticks=(np.arange(300) * 1_024_000)[keep]
    )
    rec = read_recording(_write(tmp_path, data))
    assert rec.meta["dropped_packets"] == 4 and rec.meta["drop_events"] == 2
    assert (
        rec.dropped[3] == 3
        and rec.dropped[np.flatnonzero(keep == 201)[0]] == 1
        and rec.meta["resyncs"] == 0
    )
    np.testing.assert_allclose(rec.t, keep * 0.016, atol=1e-12)


def test_timestamp_wraps_are_unwrapped(tmp_path):
    ticks = (
        2**32
        - 5 * 1_024_000
        + 1000
        + np.arange(300) * 1_024_000
        + 200 * 1_024_000 * (np.arange(300) >= 250)
    )
    rec = read_recording(_write(tmp_path, encode_packets(_counts(), ticks=ticks)))
    assert rec.meta["timestamp_wraps"] == 1
    np.testing.assert_allclose(
        np.diff(rec.t), np.where(np.arange(1, 300) == 250, 201, 1) * 0.016, atol=1e-12
    )
    stuck = ticks.copy()
    stuck[10] = stuck[9]
    with pytest.raises(
        FormatError, match=r"log\.bin: packet 10 \(byte 1060\): timestamp does not advance"
    ):
        read_recording(_write(tmp_path, encode_packets(_counts(), ticks=stuck)))


def test_a_gap_longer_than_a_timestamp_period_and_a_repeated_packet(tmp_path):
    counts = _counts(40)
    numbers = np.r_[np.arange(20), 20 + 5000 + np.arange(20)]  # 5000 packets (80 s) lost after 19
    ticks = (numbers * 1_024_000 + 7).astype(np.int64)
    rec = read_recording(_write(tmp_path, encode_packets(counts, numbers=numbers, ticks=ticks)))
    assert rec.meta["dropped_packets"] == 5000 and rec.meta["timestamp_wraps"] == 1
    np.testing.assert_allclose(rec.t, numbers * 0.016, atol=1e-9)
    twice = np.r_[np.arange(21), 20, np.arange(21, 40)]
    data = encode_packets(
        np.r_[counts[:21], counts[20:21], counts[21:]], numbers=twice, ticks=twice * 1_024_000
    )
    rec = read_recording(_write(tmp_path, data))
    assert rec.meta["duplicate_packets"] == 1 and rec.n_samples == 40 and rec.n_dropped == 0
    np.testing.assert_array_equal(rec.readings[:, 0], counts[:, 0] * ACC_SCALE)


def test_truncated_last_packet_and_leading_bytes(tmp_path):
    data = b"\x00\x01\xaa" + encode_packets(_counts())[:-30]
    rec = read_recording(_write(tmp_path, data), layout=CORNERS)
    assert rec.meta["packets"] == 299 and rec.meta["truncated_last_packet"]
    assert rec.meta["leading_bytes"] == 3 and rec.meta["trailing_bytes"] == 76
    with pytest.raises(FormatError, match=r"short\.bin: no valid MIMU packet"):
        read_recording(
            _write(tmp_path, encode_packets(_counts(1))[:-1], "short.bin"), format="mimu"
        )


def test_xz_is_undone_by_content(tmp_path):
    data = encode_packets(_counts())
    plain = read_recording(_write(tmp_path, data, "a.csv"))  # the name says nothing
    packed = read_recording(_write(tmp_path, lzma.compress(data), "b.dat"))
    assert plain.format == packed.format == "mimu"
    np.testing.assert_array_equal(plain.readings, packed.readings)
    broken = lzma.compress(data)[:-200]
    with pytest.raises(FormatError, match=r"c\.xz: corrupt xz compression"):
        read_recording(_write(tmp_path, broken, "c.xz"))


def test_random_bytes_are_not_a_recording(tmp_path):
    path = _write(
        tmp_path, np.random.default_rng(3).integers(0, 256, 20000, dtype=np.uint8).tobytes()
    )
    with pytest.raises(
        FormatError, match=r"log\.bin: not a recording gfopt reads \(tried hdf5, mimu, csv"
    ) as e:
        read_recording(path)
    assert "\n" not in str(e.value)
    with pytest.raises(FormatError, match=r"log\.bin: no valid MIMU packet"):
        read_recording(path, format="mimu")
    with pytest.raises(FormatError, match=r"--format: unknown recording format 'bin'"):
        read_recording(path, format="bin")
    with pytest.raises(FormatError, match=r"nope\.bin: no such recording file"):
        read_recording(tmp_path / "nope.bin")


# -- static intervals --------------------------------------------------------------------------


def test_no_static_pose_and_no_motion_are_errors(real):
    rec = real["exp_1"]
    still = rec.slice(iv_start := 100, iv_start + 1000)  # 16 s inside the first pose
    assert len(find_static_intervals(still)) == 1
    assert find_dynamic_phase(still) is None
    with pytest.raises(
        FormatError, match=r"exp_1\.bin\.xz: no motion: no moving part of at least 10 s"
    ):
        find_dynamic_phase(still, required=True)
    fast = rec.slice(32000, 36000)  # inside the hand-turned part
    assert find_static_intervals(fast) == []
    with pytest.raises(
        FormatError, match=r"found 0 static intervals, need at least 6 \(window 1 s"
    ):
        find_static_intervals(fast, min_count=6)
    # Thresholds that are too tight find nothing; the noise of a pose is about 0.12 m/s^2.
    assert find_static_intervals(rec.slice(0, 3000), acc_threshold=0.08) == []
    with pytest.raises(FormatError, match="--static-acc-threshold: must be > 0"):
        find_static_intervals(rec, acc_threshold=0)


def test_poses_are_found_without_gyros_and_despite_a_gyro_bias(real):
    rec = real["exp_4"]
    part = rec.slice(0, 12000)  # the first eight poses
    expected = [(p.start, p.stop) for p in find_static_intervals(part)]
    assert len(expected) == 8
    # Accelerometers alone: the spread test separates every pose (every move exceeds 2 m/s^2).
    for name in ("exp_2", "exp_4"):
        both = find_static_intervals(real[name])
        alone = find_static_intervals(real[name].accelerometers())
        assert len(alone) == len(both) == REAL[name]["static"]
        assert all(
            abs(a.start - b.start) < 40 and abs(a.stop - b.stop) < 40 for a, b in zip(alone, both)
        )
    # A turn-on bias of 5 deg/s on every gyro axis (above the 2.9 deg/s threshold) changes nothing.
    gyr = list(part.gyro_indices)
    biased = part.readings.copy()
    biased[:, gyr] += np.deg2rad(5.0)
    found = find_static_intervals(part.replace(readings=biased))
    assert [(p.start, p.stop) for p in found] == expected
    assert max(p.gyro_rate for p in found) < 0.002
    # A clipped sample is never still: it splits the pose around it.
    clipped = part.clipped.copy()
    clipped[(expected[2][0] + expected[2][1]) // 2, 5] = True
    assert len(find_static_intervals(part.replace(clipped=clipped))) == 9
