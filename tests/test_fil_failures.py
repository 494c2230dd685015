"""The harness fails in bounded time with a true message: a dead board, a board that reset
during the stream (the host board's watchdog, a test build that stalls), a board that answers
but never delivers, and a link too poor to carry the stream."""

from __future__ import annotations

import re
import time

import numpy as np
import pytest

from gfopt.catalogue import load
from gfopt.errors import GfoptError
from gfopt.export.c_header import render_c_header
from gfopt.fil.harness import _Link, handshake, reset, stream
from gfopt.fil.inject import Faults, Injector
from gfopt.fil.protocol import MODE_FIL, MSG, FrameDecoder, encode_frame, hello_payload, parse_hello

pytestmark = pytest.mark.requires("gcc")

LAYOUT = "hm2017-proposed"


def _counts(n: int) -> np.ndarray:
    return np.random.default_rng(3).integers(-3000, 3000, size=(n, 12))


def _host_board(defines: dict[str, str] | None = None):
    from gfopt.fil.boards import Board, _open_serial, _start
    from gfopt.firmware import build

    header = render_c_header(load(LAYOUT), edge_m=0.05, fixed_point=True)
    program = build("host", header, defines=defines).program
    process, device, reader = _start([str(program)], "host board")
    return Board("host", _open_serial(device, 115200), device, process, reader=reader)


class _FakeBoard:
    """A board in Python: answers HELLO (and, if `sacks`, every frame with a SACK that holds
    nothing new), never sends an estimate; `silent_after` hellos, it answers nothing."""

    device = "fake"

    def __init__(self, hello_reply: bytes, *, sacks: bool, silent_after: int = 1) -> None:
        self.hello_reply, self.sacks, self.silent_after = hello_reply, sacks, silent_after
        self.decoder, self.out, self.hellos = FrameDecoder(), bytearray(), 0

    def write(self, data: bytes) -> None:
        for f in self.decoder.feed(data):
            if f.type == MSG.HELLO:
                self.hellos += 1
                if self.hellos <= self.silent_after:
                    self.out += encode_frame(MSG.HELLO_REPLY, f.seq, self.hello_reply)
            elif f.type == MSG.RESET:
                self.out += encode_frame(MSG.ACK, f.seq, b"\x00")
            elif self.sacks and f.type in (MSG.SAMPLE, MSG.EST_REQ):
                # A wrong SACK: it claims to hold every sample after 0, and 0 is never done.
                self.out += encode_frame(
                    MSG.SACK,
                    0,
                    (0xFFFFFFFF).to_bytes(4, "little")
                    + bytes([2 if f.type == MSG.EST_REQ else 1])
                    + f.seq.to_bytes(2, "little"),
                )

    def read(self, timeout: float) -> bytes:
        if not self.out:
            time.sleep(min(max(timeout, 0.0), 0.01))
            return b""
        data, self.out = bytes(self.out), bytearray()
        return data

    def alive(self) -> bool:
        return True


def _real_hello() -> bytes:
    with _host_board() as dev:
        dev.write(encode_frame(MSG.HELLO, 0, hello_payload()))
        decoder, deadline = FrameDecoder(), time.monotonic() + 5
        while time.monotonic() < deadline:
            for f in decoder.feed(dev.read(0.1)):
                if f.type == MSG.HELLO_REPLY:
                    return f.payload
    raise AssertionError("host board did not answer")


@pytest.mark.timeout(60)
def test_a_watchdog_reset_during_the_stream_is_reported_as_a_reset():
    """A test build stalls its main loop at sample 300: the host board's watchdog resets it
    (the process starts afresh on its pty, in FIL mode, expecting sample 0); the harness says
    'reset' with the hello's cause, not 'out of tolerance' and not a hang."""
    with _host_board({"GFOPT_TEST_STALL_AT": "300u"}) as dev:
        link = _Link(dev, None)
        hello, _ = handshake(link, probes=0)
        assert hello.reset_cause == 1
        reset(link, MODE_FIL)
        t0 = time.monotonic()
        with pytest.raises(
            GfoptError,
            match=r"board reset during the stream after \d+ of 1000 "
            r"samples \(it expects sample 0 again after acknowledging \d+; "
            r"last reset: watchdog; now in FIL mode\)",
        ):
            stream(link, _counts(1000), window=32, retry_s=0.002, dead_timeout_s=3.0, hello=hello)
        # At once (the board's first SACK after its reset), not at the progress deadline (9 s).
        assert time.monotonic() - t0 < 4


@pytest.mark.timeout(60)
def test_a_board_that_answers_but_never_delivers_fails_in_bounded_time():
    """A wrong SACK (every sample held, sample 0 never done) used to make the harness probe
    forever; the deadline on the oldest unacknowledged sample ends it, and names it."""
    payload = _real_hello()
    board = _FakeBoard(payload, sacks=True, silent_after=100)
    link = _Link(board, None)
    hello, _ = handshake(link, probes=0)
    t0 = time.monotonic()
    with pytest.raises(
        GfoptError,
        match=r"board answers but sample 0 made no progress .* "
        r"a protocol fault",
    ):
        stream(
            link,
            _counts(200),
            window=32,
            retry_s=0.002,
            dead_timeout_s=1.0,
            hello=hello,
            progress_timeout_s=1.0,
        )
    assert time.monotonic() - t0 < 6


@pytest.mark.timeout(60)
def test_a_dead_board_is_reported_dead():
    board = _FakeBoard(_real_hello(), sacks=False, silent_after=1)
    link = _Link(board, None)
    hello, _ = handshake(link, probes=0)
    t0 = time.monotonic()
    with pytest.raises(
        GfoptError,
        match=r"board stopped answering after 0 of 200 samples "
        r".*no answer to a hello",
    ):
        stream(link, _counts(200), window=32, retry_s=0.002, dead_timeout_s=1.0, hello=hello)
    assert time.monotonic() - t0 < 6


@pytest.mark.timeout(60)
def test_a_link_too_poor_is_reported_with_its_measured_loss():
    """20 % of bytes dropped each way: almost no frame survives; the board is alive, so the
    message is the link's, with the loss measured on it."""
    with _host_board() as dev:
        link = _Link(dev, None)
        hello, _ = handshake(link, probes=0)
        reset(link, MODE_FIL)
        link.injector = Injector(Faults(drop=0.2), seed=1)
        t0 = time.monotonic()
        with pytest.raises(GfoptError) as info:
            stream(
                link,
                _counts(300),
                window=32,
                retry_s=0.002,
                dead_timeout_s=1.0,
                hello=hello,
                progress_timeout_s=1.0,
            )
        assert time.monotonic() - t0 < 8
    msg = str(info.value)
    assert "link too poor to carry the stream" in msg, msg
    corrupt = float(re.search(r"measured loss: ([0-9.]+) %", msg).group(1))
    assert corrupt > 50


@pytest.mark.timeout(60)
def test_board_refuses_commands_with_extra_bytes():
    """RESET is exactly its mode byte, HELLO none or two bytes, STATS_REQ none: anything else
    is malformed (one byte longer is what a corrupt delimiter that passes the CRC gives; an
    empty RESET so lengthened once passed for 'mode 0')."""
    from gfopt.fil.harness import _request
    from gfopt.fil.protocol import parse_stats

    with _host_board() as dev:
        link = _Link(dev, None)
        handshake(link, probes=0)
        reset(link, MODE_FIL, seq=5)
        bad = [
            encode_frame(MSG.RESET, 6),
            encode_frame(MSG.RESET, 7, b"\x01\x00"),
            encode_frame(MSG.RESET, 8, b"\x00\x00"),
            encode_frame(MSG.HELLO, 9, b"\x03"),
            encode_frame(MSG.HELLO, 10, b"\x03\x03\x00"),
            encode_frame(MSG.STATS_REQ, 11, b"\x00"),
            encode_frame(MSG.RESET, 12, b"\x02"),
        ]
        for frame in bad:
            link.send(frame)
        answered, deadline = [], time.monotonic() + 0.5
        while time.monotonic() < deadline:
            answered += [(f.type, f.seq) for f in link.receive(0.05)]
        assert answered == []
        frame = _request(link, MSG.STATS_REQ, 13, MSG.STATS, attempts=10, wait=0.25, what="stats")
        stats = parse_stats(frame.payload)
        assert stats.bad == len(bad) and stats.good == 1
    assert parse_hello(bytes(28)) is None and parse_hello(bytes(26)) is None


def test_requests_are_copied_to_the_measured_loss():
    """Graceful degradation: one copy while most requests are answered; as many as make
    losing them all 1 in 10 when most are not (at most 8)."""
    from gfopt.fil.harness import _SelectiveRepeat

    board = _FakeBoard(b"", sacks=False)
    sr = _SelectiveRepeat(
        _Link(board, None), [b""] * 10, window=32, retry_s=0.01, dead_timeout_s=1.0
    )
    assert sr.copies() == 1  # nothing measured yet
    for lost_share, copies in ((0.0, 1), (0.25, 1), (0.5, 4), (0.7, 7), (0.9, 8), (1.0, 8)):
        # 20 requests in flight: an answer to the last settles the earlier ones unanswered.
        sr.request_log.clear()
        sr.request_log.extend(range(20))
        sr.settled.clear()
        sr.settle(19)
        assert list(sr.settled) == [False] * 19 + [True] and not sr.request_log
        sr.settled.clear()
        sr.settled.extend([False] * round(64 * lost_share) + [True] * round(64 * (1 - lost_share)))
        assert sr.copies() == copies, lost_share
    sr.settled.clear()
    sr.request_log.extend(range(100))  # unanswered but unsettled: not counted as lost
    assert sr.request_loss() == 0.0 and sr.copies() == 1
    sr.settled.extend([False] * 64)
    sr.request(None, [])
    assert sr.requests == 8 and board.decoder.feed(b"") == []  # 8 copies sent of one probe


@pytest.mark.requires("arm-none-eabi-gcc", "qemu-system-arm")
@pytest.mark.timeout(90)
def test_a_qemu_watchdog_reset_during_the_stream_is_reported_as_a_reset():
    """The QEMU board's CMSDK watchdog (2 s): a test build stalls at sample 300; the
    watchdog's NMI resets the core, the next boot reports a watchdog reset, and the harness
    says so at the board's first SACK after it."""
    from gfopt.fil.boards import _open_qemu
    from gfopt.firmware import build

    header = render_c_header(load(LAYOUT), edge_m=0.05, fixed_point=True)
    elf = build(
        "qemu",
        header,
        defines={
            "GFOPT_UART_BAUD": "115200u",
            "GFOPT_APP_MAX_SENSORS": "12",
            "GFOPT_TEST_STALL_AT": "300u",
        },
    ).program
    with _open_qemu(elf, 115200) as dev:
        link = _Link(dev, None)
        hello, _ = handshake(link, timeout=15.0, probes=0)
        assert hello.reset_cause == 0  # the AN385 cannot tell a power-on
        reset(link, MODE_FIL)
        with pytest.raises(
            GfoptError,
            match=r"board reset during the stream after \d+ of 1000 "
            r"samples \(it expects sample 0 again .*last reset: watchdog",
        ):
            stream(link, _counts(1000), window=32, retry_s=0.005, dead_timeout_s=3.0, hello=hello)
