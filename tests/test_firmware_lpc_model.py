"""The LPC1768 board layer, I2C and ADXL345 drivers on the host, against a
register-level model of the LPC17xx peripherals and ADXL345 chips
(gfopt/firmware/boards/model/lpc17xx_model.c; a model, not the chip)."""

from __future__ import annotations

import ctypes

import numpy as np
import pytest

from gfopt.catalogue import load
from gfopt.export.c_header import render_c_header
from gfopt.firmware import build

pytestmark = pytest.mark.requires("gcc")

# Driver error codes (lpc1768_i2c.h, adxl345.h) and model faults (lpc17xx_model.c).
ADDR_NACK, DATA_NACK, TIMEOUT, BUS, ARBITRATION = -1, -2, -3, -4, -5
ERR_DEVID = -16
NACK_ADDR, NACK_DATA, STALL, DEVID, RESET_IN_READ, ARB, BUS_ERROR = 1, 2, 3, 4, 5, 6, 7
EV_OFF, EV_ON, EV_WFI = 1, 2, 3
# Registers
PCLKSEL0, PCLKSEL1, PLL0CON, PLL0FEED, RSID = (
    0x400FC1A8,
    0x400FC1AC,
    0x400FC080,
    0x400FC08C,
    0x400FC180,
)
WDMOD, WDTC, WDFEED = 0x40000000, 0x40000004, 0x40000008
I2C1_CONCLR = 0x4005C018


class ChipStats(ctypes.Structure):
    _fields_ = [
        ("errors", ctypes.c_uint32),
        ("duplicates", ctypes.c_uint32),
        ("skips", ctypes.c_uint32),
        ("recoveries", ctypes.c_uint32),
        ("last_error", ctypes.c_uint8),
    ]


class ResetInfo(ctypes.Structure):
    _fields_ = [("cause", ctypes.c_uint8), ("fault", ctypes.c_uint8), ("fault_pc", ctypes.c_uint32)]


@pytest.fixture(scope="module")
def lib():
    header = render_c_header(load("hm2017-proposed"), edge_m=0.05, fixed_point=True)
    so = ctypes.CDLL(str(build("host-lpc-model", header).program))
    so.model_now_ns.restype = ctypes.c_uint64
    so.model_reg.restype = ctypes.c_uint32
    so.model_reg.argtypes = [ctypes.c_uint32]
    so.board_chip_stats.restype = ctypes.POINTER(ChipStats)
    so.board_read_sensors.restype = ctypes.c_uint8
    so.board_chips_present.restype = ctypes.c_uint8
    so.lpc_i2c_read_regs.argtypes = [
        ctypes.c_uint,
        ctypes.c_uint8,
        ctypes.c_uint8,
        ctypes.c_char_p,
        ctypes.c_size_t,
    ]
    return so


@pytest.fixture
def board(lib):
    """A freshly reset model with the board initialised (RSID says power-on)."""
    lib.model_reset(1)
    lib.board_init()
    return lib


def _writes(lib) -> list[tuple[int, int]]:
    addr, value = ctypes.POINTER(ctypes.c_uint32)(), ctypes.POINTER(ctypes.c_uint32)()
    n = lib.model_log(ctypes.byref(addr), ctypes.byref(value))
    return [(addr[i], value[i]) for i in range(n)]


def _events(lib) -> list[int]:
    ev, at = ctypes.POINTER(ctypes.c_int)(), ctypes.POINTER(ctypes.c_uint32)()
    n = lib.model_events(ctypes.byref(ev), ctypes.byref(at))
    return [ev[i] for i in range(n)]


def _read(lib, bus=0, addr=0x53, reg=0x00, n=1):
    buf = ctypes.create_string_buffer(n)
    return lib.lpc_i2c_read_regs(bus, addr, reg, buf, n), buf.raw


def _stats(lib, chip) -> ChipStats:
    return lib.board_chip_stats(chip).contents


def _read_all(lib, pushes=1):
    for _ in range(pushes):
        for chip in range(4):
            lib.model_sample(chip, 100 + chip, -200, 300)
    counts = (ctypes.c_int16 * 12)()
    return lib.board_read_sensors(counts), list(counts)


def test_every_chip_answers_and_is_fully_configured(lib):
    lib.model_reset(1)
    # An MCU reset does not reset the sensors: leave stale settings in them.
    for chip in range(4):
        for reg, stale in (
            (0x38, 0x9F),
            (0x2E, 0x7F),
            (0x1E, 5),
            (0x1F, 6),
            (0x20, 7),
            (0x2F, 0xFF),
            (0x31, 0x00),
        ):
            lib.model_chip_set(chip, reg, stale)
    lib.board_init()
    assert lib.board_chips_present() == 0b1111
    for chip in range(4):
        regs = {
            r: lib.model_chip_reg(chip, r)
            for r in (0x2C, 0x2D, 0x2E, 0x2F, 0x31, 0x38, 0x1E, 0x1F, 0x20)
        }
        assert regs == {
            0x2C: 0x0A,
            0x2D: 0x08,
            0x2E: 0x80,
            0x2F: 0x00,
            0x31: 0x0B,
            0x38: 0x00,
            0x1E: 0,
            0x1F: 0,
            0x20: 0,
        }
    read, counts = _read_all(lib)
    assert read == 0b1111
    # hm2017-proposed: signal i is chip i // 3, axis i % 3 (sign +1).
    assert counts == [100, -200, 300, 101, -200, 300, 102, -200, 300, 103, -200, 300]


@pytest.mark.parametrize(
    "fault, arg, code",
    [(NACK_ADDR, 1, ADDR_NACK), (STALL, 1, TIMEOUT), (ARB, 1, ARBITRATION), (BUS_ERROR, 1, BUS)],
)
def test_i2c_errors_are_distinct(board, fault, arg, code):
    board.model_fault(0, fault, arg, 0)
    assert _read(board)[0] == code
    r, data = _read(board)  # the bus works again afterwards
    assert r == 0 and data == b"\xe5"


def test_data_nack_has_its_own_code(board):
    board.model_fault(1, NACK_DATA, 1, 0)
    assert board.lpc_i2c_write_reg(0, 0x1D, 0x2D, 8) == DATA_NACK


def test_timeout_is_timed_by_the_timer(board):
    """A stalled chip gives a timeout after about 1 ms of TIMER1 time (not a loop count)."""
    board.model_fault(2, STALL, 1, 0)
    start = board.model_now_ns()
    assert _read(board, bus=1)[0] == TIMEOUT
    elapsed = (board.model_now_ns() - start) * 1e-9
    assert 1.0e-3 <= elapsed <= 1.5e-3


def test_bus_clear_after_a_chip_reset_during_a_read(board):
    """A chip reset during a 6-byte read holds SDA low; the driver clocks it free,
    sends a STOP, and the chip is set up again before its next read."""
    assert _read_all(board)[0] == 0b1111
    board.model_fault(0, RESET_IN_READ, 3, 5)
    before = len(_writes(board))
    read, _ = _read_all(board)
    during = _writes(board)[before:]
    assert read == 0b1110  # chip 0 failed; chip 1, on the same bus, was read after the clear
    assert board.model_sda_held(0) == 0
    s = _stats(board, 0)
    assert (s.errors, s.last_error) == (1, -TIMEOUT)
    assert board.model_chip_reg(0, 0x31) == 0x00 and s.recoveries == 0  # set-up lost
    read, counts = _read_all(board)
    assert read == 0b1111 and counts[:3] == [100, -200, 300]
    assert board.model_chip_reg(0, 0x31) == 0x0B  # set up again
    s = _stats(board, 0)
    assert (s.errors, s.recoveries) == (1, 1)
    # The clear on the GPIO: SCL (P0.1) pulled low (FIO0DIR bit 1) five times until
    # the chip let SDA go, then once more for the STOP.
    dirs = [0] + [v & 0b10 for a, v in during if a == 0x2009C000]
    assert sum(1 for a, b in zip(dirs, dirs[1:]) if b and not a) == 5 + 1


def test_wrong_devid_and_missing_chip_are_counted_per_chip(lib):
    lib.model_reset(1)
    lib.model_fault(2, DEVID, 0xE6, 0)
    lib.model_fault(3, NACK_ADDR, -1, 0)
    lib.board_init()
    assert lib.board_chips_present() == 0b0011
    assert _stats(lib, 2).last_error == -ERR_DEVID
    assert _stats(lib, 3).last_error == -ADDR_NACK
    read, _ = _read_all(lib)
    assert read == 0b0011
    assert _stats(lib, 3).errors == 1 and _stats(lib, 0).errors == 0


def test_data_ready_counts_duplicates_and_skips(board):
    assert _read_all(board)[0] == 0b1111
    counts = (ctypes.c_int16 * 12)()
    board.board_read_sensors(counts)  # no new sample since: a duplicate
    _read_all(board, pushes=2)  # two samples, one read: one skipped
    for chip in range(4):
        s = _stats(board, chip)
        assert (s.duplicates, s.skips, s.errors) == (1, 1, 0)


def test_pclksel_is_written_before_pll0_is_enabled(lib):
    lib.model_reset(1)
    lib.SystemInit()
    writes = _writes(lib)
    feeds = [i for i, (a, v) in enumerate(writes) if a == PLL0FEED and v == 0x55]
    enable = next(i for i, (a, v) in enumerate(writes) if a == PLL0CON and v & 1)
    enable_fed = min(f for f in feeds if f > enable)
    pclksel = [i for i, (a, _) in enumerate(writes) if a in (PCLKSEL0, PCLKSEL1)]
    assert len(pclksel) == 2 and max(pclksel) < enable < enable_fed
    assert (PLL0CON, 3) in writes  # connected at the end


def test_idle_masks_interrupts_around_the_check(board):
    board.model_reset(1)
    board.board_idle()
    assert _events(board) == [EV_OFF, EV_WFI, EV_ON]
    # A byte already received: no sleep.
    board.model_reset(1)
    board.model_uart_rx(0x55)
    board.UART0_IRQHandler()
    board.board_idle()
    assert _events(board) == [EV_OFF, EV_ON]


def test_watchdog_enabled_and_fed_from_the_main_loop(board):
    writes = _writes(board)
    assert (WDTC, 250_000) in writes and (WDMOD, 0b11) in writes
    board.model_reset(1)
    app = ctypes.create_string_buffer(1 << 16)
    config = ctypes.c_void_p.in_dll(board, "gfopt_layout_config")
    hash_ = ctypes.c_void_p.in_dll(board, "gfopt_layout_hash")
    assert board.gfopt_app_init(app, ctypes.byref(config), ctypes.byref(hash_), 4) == 0
    for _ in range(3):
        board.gfopt_app_poll(app)
    feeds = [v for a, v in _writes(board) if a == WDFEED]
    assert feeds == [0xAA, 0x55] * 3


@pytest.mark.parametrize("rsid, cause", [(1, 1), (2, 2), (4, 4), (8, 8)])
def test_reset_cause_from_rsid(lib, rsid, cause):
    lib.model_reset(rsid)
    lib.board_init()
    info = ResetInfo()
    lib.board_reset_info(ctypes.byref(info))
    assert (info.cause, info.fault) == (cause, 0)
    assert (RSID, 0xF) in _writes(lib)  # cleared for the next boot


def test_fault_record_is_reported_after_the_reset(lib):
    lib.model_reset(0)
    lib.model_set_fault_record(5, 0x1234)
    lib.board_init()
    info = ResetInfo()
    lib.board_reset_info(ctypes.byref(info))
    assert (info.cause, info.fault, info.fault_pc) == (0x10, 5, 0x1234)


def test_reads_follow_the_chips_sample_clock(board):
    """A chip whose sample is due shortly is waited for (read late, not twice); one
    that is far off is read without new data after at most 1/8 period, and counted."""
    board.model_sample_after.argtypes = [ctypes.c_int] * 4 + [ctypes.c_uint64]
    assert _read_all(board)[0] == 0b1111
    for chip in range(4):
        board.model_sample_after(chip, 7, 8, 9, 300_000)  # 0.3 ms from now
    counts = (ctypes.c_int16 * 12)()
    assert board.board_read_sensors(counts) == 0b1111
    assert list(counts)[:3] == [7, 8, 9]
    assert [_stats(board, chip).duplicates for chip in range(4)] == [0] * 4
    for chip in range(4):
        board.model_sample_after(chip, 1, 2, 3, 50_000_000)  # 50 ms: beyond the wait
    start = board.model_now_ns()
    assert board.board_read_sensors(counts) == 0b1111
    elapsed = (board.model_now_ns() - start) * 1e-9
    assert all(_stats(board, chip).duplicates == 1 for chip in range(4))
    assert 4 * 1.25e-3 <= elapsed <= 4 * 1.25e-3 + 2e-3  # each chip waited 10 ms / 8


# ---- the real main loop behind a paced UART: the watchdog during a stream ----

WINDOW = 32  # the harness's default window (gfopt fil --window)
BAUD = 115200


def _app(lib):
    app = ctypes.create_string_buffer(1 << 16)
    config = ctypes.c_void_p.in_dll(lib, "gfopt_layout_config")
    hash_ = ctypes.c_void_p.in_dll(lib, "gfopt_layout_hash")
    assert lib.gfopt_app_init(app, ctypes.byref(config), ctypes.byref(hash_), 4) == 0
    return app


def _host(lib, frames: list[bytes], preamble: int, window: int = WINDOW, baud: int = BAUD):
    """Give the model's paced host these frames; returns the buffers (keep them alive)."""
    data = b"".join(frames)
    starts = [0]
    for f in frames:
        starts.append(starts[-1] + len(f))
    buf = ctypes.create_string_buffer(data, len(data))
    idx = (ctypes.c_uint32 * len(starts))(*starts)
    lib.model_host_stream(buf, idx, len(frames), preamble, window, baud)
    return buf, idx


def _host_counts(lib) -> dict[str, int]:
    out = (ctypes.c_uint32 * 8)()
    lib.model_host_counts(out)
    keys = ("estimates", "measured", "acks", "bad", "other", "rx_overruns", "tx_lost", "sent")
    return dict(zip(keys, out))


def _watchdog(lib) -> dict[str, int]:
    out = (ctypes.c_uint64 * 7)()
    lib.model_watchdog(out)
    keys = ("feeds", "resets", "feed_errors", "unmasked_feeds", "max_gap_ns", "period_ns", "now")
    return dict(zip(keys, out))


def _poll_until(lib, app, done, limit_s: float) -> None:
    start = lib.model_now_ns()
    while not done() and lib.model_now_ns() - start < limit_s * 1e9:
        lib.gfopt_app_poll(app)


def _fil_stream(lib, samples: int):
    """HELLO and RESET (FIL mode), then `samples` SAMPLE frames with the host's window."""
    from gfopt.fil.protocol import MSG, encode_frame, hello_payload, sample_payload

    rng = np.random.default_rng(7)
    counts = rng.integers(-2000, 2000, size=(samples, 12))
    frames = [encode_frame(MSG.HELLO, 0, hello_payload()), encode_frame(MSG.RESET, 0, bytes([1]))]
    frames += [encode_frame(MSG.SAMPLE, k, sample_payload(counts[k])) for k in range(samples)]
    return frames


@pytest.fixture
def streaming_board(lib):
    """The board initialised with four chips that sample on their own 100 Hz clock."""
    lib.model_reset(1)
    lib.model_chip_clock.argtypes = [ctypes.c_uint64]
    lib.model_advance_ns.argtypes = [ctypes.c_uint64]
    lib.model_chip_clock(10_000_000)
    lib.board_init()
    assert lib.board_chips_present() == 0b1111
    return lib


@pytest.mark.timeout(120)
def test_watchdog_is_fed_during_a_fil_stream_at_115200_baud(streaming_board):
    """The real main loop, FIL mode, the host's window of 32 samples at 115200 8N1: the
    board is bound by its transmit (45-byte estimates against 33-byte samples), so its
    receive ring never empties; the watchdog must still be fed well within its period."""
    lib = streaming_board
    samples = 600
    app = _app(lib)
    keep = _host(lib, _fil_stream(lib, samples), preamble=2)  # noqa: F841  (kept alive)
    _poll_until(lib, app, lambda: _host_counts(lib)["estimates"] >= samples, limit_s=20.0)
    host, wdt = _host_counts(lib), _watchdog(lib)
    print(
        f"FIL stream: longest gap between feeds {wdt['max_gap_ns'] / 1e6:.2f} ms of "
        f"{wdt['period_ns'] / 1e6:.0f} ms; {host}"
    )
    assert host["estimates"] == samples and host["acks"] == 1
    assert host["bad"] == 0 and host["rx_overruns"] == 0 and host["tx_lost"] == 0
    assert wdt["period_ns"] == 250_000_000
    assert wdt["resets"] == 0 and wdt["feed_errors"] == 0
    assert wdt["max_gap_ns"] < wdt["period_ns"] / 2
    dropped = ctypes.c_uint32.in_dll(lib, "lpc_uart_rx_dropped").value
    assert dropped == 0  # the receive ring holds the whole window


@pytest.mark.timeout(120)
def test_watchdog_is_fed_in_sensor_mode(streaming_board):
    """Sensor mode: per 10 ms, four chip reads and 78 bytes sent (6.8 ms at 115200)."""
    lib = streaming_board
    app = _app(lib)
    keep = _host(lib, [], preamble=0)  # noqa: F841  (the host only listens)
    _poll_until(lib, app, lambda: False, limit_s=2.0)
    host, wdt = _host_counts(lib), _watchdog(lib)
    print(f"sensor mode: longest gap between feeds {wdt['max_gap_ns'] / 1e6:.2f} ms; {host}")
    assert 190 <= host["measured"] <= 201 and host["estimates"] == host["measured"]
    assert host["bad"] == 0 and host["tx_lost"] == 0
    assert wdt["resets"] == 0 and wdt["feed_errors"] == 0
    assert wdt["max_gap_ns"] < wdt["period_ns"] / 2


def test_watchdog_counts_down_its_period(streaming_board):
    """A stalled main loop: no reset before 250 ms without a feed, a watchdog reset after."""
    lib = streaming_board
    lib.model_advance_ns(200_000_000)
    assert _watchdog(lib)["resets"] == 0
    lib.model_advance_ns(60_000_000)
    assert _watchdog(lib)["resets"] == 1
    assert lib.model_reg(RSID) & 4  # RSID.WDTR: the next boot says watchdog


# ---- the model is strict where the chip is ----

STRETCH, BUSY = 8, 9
SC_PCONP, PCONP_I2C1 = 0x400FC0C4, 1 << 19


def test_rsid_is_write_one_to_clear(lib):
    lib.model_reset(1 | 4)
    lib.board_init()
    info = ResetInfo()
    lib.board_reset_info(ctypes.byref(info))
    assert info.cause == 5
    assert lib.model_reg(RSID) == 0  # cleared by writing ones: the next boot starts clean
    lib.gfopt_mmio_write.argtypes = [ctypes.c_uint32, ctypes.c_uint32]
    lib.model_reset(4)
    lib.gfopt_mmio_write(RSID, 0)  # writing zeros clears nothing
    assert lib.model_reg(RSID) == 4


def test_clock_stretching_is_waited_for_within_the_timeout(board):
    board.model_fault(0, STRETCH, 100, 20)  # 100 us after each byte
    start = board.model_now_ns()
    r, data = _read(board, n=6)
    assert r == 0 and data[0] == 0xE5
    assert board.model_now_ns() - start >= 9 * 100_000  # 9 bytes on the bus, each stretched
    board.model_fault(0, STRETCH, 2000, 1)  # 2 ms: beyond the driver's 1 ms wait
    assert _read(board)[0] == TIMEOUT
    assert _read(board) == (0, b"\xe5")


def test_start_on_a_busy_bus_waits_for_it(board):
    board.model_fault(0, BUSY, 300, 0)  # another master holds bus 0 for 300 us
    start = board.model_now_ns()
    assert _read(board) == (0, b"\xe5")
    assert board.model_now_ns() - start >= 300_000
    board.model_fault(0, BUSY, 5000, 0)  # 5 ms: the START times out
    assert _read(board)[0] == TIMEOUT


def test_a_powered_down_peripheral_does_not_answer(board):
    board.gfopt_mmio_write.argtypes = [ctypes.c_uint32, ctypes.c_uint32]
    board.gfopt_mmio_write(SC_PCONP, board.model_reg(SC_PCONP) & ~PCONP_I2C1)
    assert _read(board)[0] == TIMEOUT
    assert _read(board, bus=1) == (0, b"\xe5")  # I2C2 is still powered


def test_memmanage_bus_and_usage_faults_are_enabled(board):
    """SHCSR: each of the three faults reaches its own handler (and its own code in the
    hello), instead of escalating to HardFault."""
    assert board.model_reg(0xE000ED24) & (7 << 16) == 7 << 16


@pytest.mark.timeout(60)
def test_a_sample_period_that_overruns_is_counted(streaming_board):
    """Sensor mode: four chips that stretch SCL 150 us per byte add 5.4 ms of I2C to the
    6.8 ms sent per sample and the DATA_READY waits: periods overrun, and are counted."""
    lib = streaming_board
    overruns = ctypes.c_uint32.in_dll(lib, "gfopt_board_sample_overruns")
    app = _app(lib)
    keep = _host(lib, [], preamble=0)  # noqa: F841
    _poll_until(lib, app, lambda: False, limit_s=0.5)
    assert overruns.value == 0
    for chip in range(4):
        lib.model_fault(chip, STRETCH, 150, 1 << 30)
    _poll_until(lib, app, lambda: False, limit_s=0.5)
    assert overruns.value >= 10
