"""The MIMU / OpenShoe packet log (MIMU4444 and its relatives), read with NumPy in one pass.

One packet per sample, big-endian::

    byte 0          header 0xAA
    bytes 1-2       packet number, uint16 (wraps at 65536)
    byte 3          payload size S (100 for 8 IMUs): 4 timestamp bytes + 12 per IMU
    bytes 4-7       timestamp, uint32 ticks of 64 MHz (wraps every 67.1 s)
    bytes 8-(S+3)   int16 per IMU k = 1..M: accelerometer x, y, z, gyro x, y, z
    last 2 bytes    checksum, uint16 = sum of the bytes before it, modulo 65536

A packet is S + 6 bytes; the number of IMUs is M = (S - 4) / 12.  Scales:
accelerometer 9.80665/2048 m/s^2 per count (+/-16 g), gyro 1/16.4 deg/s per
count (+/-2000 deg/s).

Reading.  Every 0xAA byte followed by the payload size and a good checksum is a
candidate packet; packets are taken in order, skipping candidates that overlap
the packet before.  Where the next packet does not start right after the last
one the reader has *resynchronised* (counted in ``meta["resyncs"]``, the
skipped bytes in ``meta["skipped_bytes"]``); a header at that place whose
checksum fails is a *bad checksum*.  Packet-number gaps (uint16, wrap aware) are
dropped packets, marked on the next packet that arrived; timestamps are
unwrapped (``meta["timestamp_wraps"]``), and across a gap longer than one
timestamp period (67.1 s) the packet numbers tell how many periods were missed.  Leading bytes before the first good
packet and a truncated last packet are counted, not refused.

Clipping.  The counts are the sensors' int16 output: the four real recordings
of ``data/mimu4444`` pile up exactly at +32767 and -32768 when a gyro passes
+/-2000 deg/s (thousands of samples at each limit, a handful within 10 counts of
it), and their accelerometers reach the same two codes a few times in the fast
part (+/-16 g = +/-32768 counts).  So a reading is clipped when its count is
+32767 or -32768; the full scale is 32767 counts in SI.
"""

from __future__ import annotations

import numpy as np

from gfopt.errors import FormatError
from gfopt.recording._io import FormatPlugin, Source
from gfopt.recording._recording import ACCELEROMETER, GYRO, Recording

__all__ = [
    "ACC_SCALE",
    "CLIP_COUNTS",
    "GYRO_SCALE",
    "HEADER",
    "TICK_HZ",
    "PLUGIN",
    "detect",
    "encode_packets",
    "read",
]

HEADER = 0xAA
#: The timestamp clock, ticks per second.
TICK_HZ = 64e6
#: m/s^2 per accelerometer count (2048 counts per g, +/-16 g).
ACC_SCALE = 9.80665 / 2048
#: rad/s per gyro count (16.4 counts per deg/s, +/-2000 deg/s).
GYRO_SCALE = np.deg2rad(1.0 / 16.4)
#: Counts at which a reading is clipped (the int16 limits).
CLIP_COUNTS = (32767, -32768)
_AXES = "xyz"


def _valid_size(size: int) -> bool:
    return size >= 16 and (size - 4) % 12 == 0


def _checksum_ok(block: bytes) -> bool:
    return (sum(block[:-2]) & 0xFFFF) == int.from_bytes(block[-2:], "big")


def detect(head: bytes) -> bool:
    """True when a good packet (header, plausible size, checksum) starts in the first 2 KiB."""
    start = 0
    while True:
        p = head.find(bytes([HEADER]), start, 2048)
        if p < 0 or p + 4 > len(head):
            return False
        size = head[p + 3]
        if _valid_size(size) and p + size + 6 <= len(head) and _checksum_ok(head[p : p + size + 6]):
            return True
        start = p + 1


def _candidates(data: np.ndarray, cs: np.ndarray, size: int) -> np.ndarray:
    """Offsets of every packet of payload `size` whose checksum is good."""
    length = size + 6
    if len(data) < length:
        return np.zeros(0, np.int64)
    pos = np.flatnonzero(data[: len(data) - length + 1] == HEADER)
    pos = pos[data[pos + 3] == size]
    total = (cs[pos + length - 2] - cs[pos]) & 0xFFFF
    given = data[pos + length - 2].astype(np.int64) * 256 + data[pos + length - 1]
    return pos[total == given]


def _chain(valid: np.ndarray, length: int) -> np.ndarray:
    """Packets taken in order, each starting at or after the end of the one before."""
    if len(valid) == 0 or np.all(np.diff(valid) >= length):
        return valid
    out, end = [], -1
    for p in valid.tolist():
        if p >= end:
            out.append(p)
            end = p + length
    return np.asarray(out, dtype=np.int64)


def _layout_ids(layout, n_imu: int, where: str) -> tuple[list[str], list[int]]:
    """Element ids for the log's columns from `layout` (chip k is IMU k), and the columns kept."""
    chips = layout.chip_ids
    if len(chips) != n_imu:
        raise FormatError(
            f"the log has {n_imu} IMUs per packet but layout {layout.name} has {len(chips)} "
            "chips (IMUs); is this a log of another board?",
            where=where,
        )
    kinds = tuple(getattr(layout, "kinds", ()) or (ACCELEROMETER,) * layout.n_sensors)
    ids, keep = [], []
    for k, chip in enumerate(chips):
        members = layout.chip_members(chip)
        acc = [i for i in members if kinds[i] == ACCELEROMETER]
        gyr = [i for i in members if kinds[i] == GYRO]
        if len(acc) != 3 or len(gyr) not in (0, 3):
            raise FormatError(
                f"chip {chip} of layout {layout.name} has {len(acc)} accelerometer and {len(gyr)} "
                "gyro elements; an IMU of this log has 3 and 3",
                where=where,
            )
        for j, i in enumerate(acc + gyr):
            ids.append(layout.ids[i])
            keep.append(6 * k + j)
    return ids, keep


def read(source: Source, *, layout=None) -> Recording:
    """Read a MIMU packet log (see the module docstring).

    Raises:
        FormatError: no good packet, timestamps that do not advance, or a log
            whose IMU count differs from `layout`'s chips.
    """
    where = source.where
    data = np.frombuffer(source.data(), dtype=np.uint8)
    cs = np.concatenate([[0], np.cumsum(data, dtype=np.int64)])
    # The payload size: the one that gives the most good packets.
    heads = np.flatnonzero(data[:-3] == HEADER) if len(data) > 3 else np.zeros(0, np.int64)
    sizes = [int(s) for s in np.unique(data[heads + 3]) if _valid_size(int(s))]
    found = {s: _candidates(data, cs, s) for s in sizes}
    found = {s: v for s, v in found.items() if len(v)}
    if not found:
        raise FormatError(
            f"no valid MIMU packet (header 0x{HEADER:02X}, payload size, checksum) in {len(data)} bytes",
            where=where,
        )
    size = max(found, key=lambda s: len(found[s]))
    length = size + 6
    n_imu = (size - 4) // 12
    starts = _chain(found[size], length)
    other_sizes = sorted(s for s in found if s != size)

    # Bytes between packets: resyncs, bad checksums, leading and trailing bytes.
    ends = starts + length
    gaps = starts[1:] - ends[:-1]
    gap_at = ends[:-1][gaps > 0]
    in_file = gap_at + length <= len(data)
    bad_checksums = int(
        np.sum(
            in_file
            & (data[np.minimum(gap_at, len(data) - 4)] == HEADER)
            & (data[np.minimum(gap_at + 3, len(data) - 1)] == size)
        )
    )
    trailing = len(data) - int(ends[-1])

    packets = data[starts[:, None] + np.arange(length)]
    number = packets[:, 1].astype(np.int64) * 256 + packets[:, 2]
    ticks = (packets[:, 4:8].astype(np.int64) * np.array([1 << 24, 1 << 16, 1 << 8, 1])).sum(axis=1)
    counts = np.ascontiguousarray(packets[:, 8 : 8 + 12 * n_imu]).view(">i2").astype(np.int64)

    step = np.diff(number) % 65536
    duplicates = np.flatnonzero(step == 0) + 1
    if len(duplicates):  # the same packet twice (a retransmission): keep the first
        keep = np.setdiff1d(np.arange(len(starts)), duplicates)
        starts, number, ticks, counts = starts[keep], number[keep], ticks[keep], counts[keep]
        step = np.diff(number) % 65536
    dticks = np.diff(ticks) % (1 << 32)
    stuck = np.flatnonzero(dticks == 0)
    if len(stuck):
        i = int(stuck[0]) + 1
        raise FormatError(
            f"packet {int(number[i])} (byte {int(starts[i])}): timestamp does not advance "
            f"({len(stuck)} such packet{'s' if len(stuck) > 1 else ''})",
            where=where,
        )
    dropped = np.concatenate([[0], step - 1])
    # A gap longer than one timestamp period (67.1 s) hides whole wraps: the packet
    # numbers say how long the gap was, so add the periods they imply.
    single = dticks[step == 1]
    nominal = float(np.median(single)) if len(single) else 0.0
    hidden = np.zeros(len(dticks), np.int64)
    if nominal > 0:
        hidden = np.maximum(np.round((step * nominal - dticks) / (1 << 32)), 0).astype(np.int64)
        dticks = dticks + hidden * (1 << 32)
    t = np.concatenate([[0.0], np.cumsum(dticks) / TICK_HZ])

    scale = np.tile(np.r_[np.full(3, ACC_SCALE), np.full(3, GYRO_SCALE)], n_imu)
    kinds = [ACCELEROMETER] * 3 + [GYRO] * 3
    kinds = kinds * n_imu
    readings = counts * scale
    clipped = (counts >= CLIP_COUNTS[0]) | (counts <= CLIP_COUNTS[1])
    full_scale = CLIP_COUNTS[0] * scale
    ids = [f"{'a' if j < 3 else 'g'}{k + 1}{_AXES[j % 3]}" for k in range(n_imu) for j in range(6)]
    if layout is not None:
        ids, keep = _layout_ids(layout, n_imu, where)
        readings, clipped, full_scale = readings[:, keep], clipped[:, keep], full_scale[keep]
        kinds = [kinds[c] for c in keep]

    median = nominal
    meta = {
        "packets": int(len(starts)),
        "imus": n_imu,
        "payload_size": size,
        "packet_bytes": length,
        "bad_checksums": bad_checksums,
        "resyncs": int(np.sum(gaps > 0)),
        "skipped_bytes": int(np.sum(gaps[gaps > 0])),
        "leading_bytes": int(starts[0]),
        "trailing_bytes": trailing,
        "truncated_last_packet": bool(0 < trailing < length and data[int(ends[-1])] == HEADER),
        "dropped_packets": int(dropped.sum()),
        "drop_events": int(np.sum(dropped > 0)),
        "duplicate_packets": int(len(duplicates)),
        "timestamp_wraps": int(np.sum(np.diff(ticks) < 0) + hidden.sum()),
        "first_packet_number": int(number[0]),
        "first_timestamp_ticks": int(ticks[0]),
        "median_interval_s": median / TICK_HZ,
        "other_payload_sizes": other_sizes,
        "tick_hz": TICK_HZ,
        "acc_scale_mps2_per_count": ACC_SCALE,
        "gyro_scale_radps_per_count": float(GYRO_SCALE),
    }
    rec = Recording(
        t=t,
        ids=tuple(ids),
        kinds=tuple(kinds),
        readings=readings,
        clipped=clipped,
        dropped=dropped,
        full_scale=full_scale,
        source=where,
        format="mimu",
        meta=meta,
    )
    return rec if layout is None else rec.select(layout)


def encode_packets(
    counts: np.ndarray, *, numbers: np.ndarray | None = None, ticks: np.ndarray | None = None
) -> bytes:
    """Packets of the MIMU log for int16 `counts` ``(T, 6 M)`` (for tests and tools).

    Args:
        numbers: ``(T,)`` packet numbers (default ``0, 1, ...``, wrapping at 65536).
        ticks: ``(T,)`` timestamps in 64 MHz ticks (default 16 ms apart), wrapped to uint32.
    """
    counts = np.asarray(counts, dtype=np.int64)
    n, width = counts.shape
    if width % 6:
        raise ValueError("counts need 6 columns per IMU")
    size = 4 + 2 * width
    numbers = np.arange(n) if numbers is None else np.asarray(numbers)
    ticks = np.arange(n) * 1_024_000 if ticks is None else np.asarray(ticks)
    out = np.zeros((n, size + 6), dtype=np.uint8)
    out[:, 0] = HEADER
    out[:, 1:3] = (np.asarray(numbers, np.int64) % 65536).astype(">u2").view(np.uint8).reshape(n, 2)
    out[:, 3] = size
    out[:, 4:8] = (
        (np.asarray(ticks, np.int64) % (1 << 32)).astype(">u4").view(np.uint8).reshape(n, 4)
    )
    out[:, 8 : size + 4] = counts.astype(">i2").view(np.uint8).reshape(n, 2 * width)
    total = out[:, : size + 4].astype(np.int64).sum(axis=1) & 0xFFFF
    out[:, size + 4 :] = total.astype(">u2").view(np.uint8).reshape(n, 2)
    return out.tobytes()


PLUGIN = FormatPlugin(
    name="mimu",
    description="MIMU/OpenShoe packet log (0xAA header, big-endian int16, uint16 checksum); xz accepted",
    detect=detect,
    read=read,
)
