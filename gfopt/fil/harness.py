"""Firmware in the loop: simulated frames through a board, compared with Python.

The harness simulates the layout (``gfopt.simulate.simulate`` with the ADXL345
model, so every frame carries raw counts), streams the counts to the board as
SAMPLE frames over a serial port, collects the board's ESTIMATE frames, and
compares them with ``gfopt.simulate.estimate(..., estimator="recursive")`` run
on the same counts (``readings = counts * LSB``), the definition the C core
implements.

Delivery is reliable: a windowed selective-repeat ARQ (protocol version 4,
docs/firmware.md section 4).  Up to `window` samples are in flight.  The board
keeps samples that arrive ahead of the expected one and says so in a SACK
(the expected sequence number and a bitmap of what it keeps); its estimates,
which it sends strictly in order, acknowledge every sample before them.  The
host resends a sample only when it knows that its last copy was lost (a frame
sent after that copy has been answered: the link keeps order), and asks for
lost estimates with an EST_REQ naming exactly those.  When it can send nothing
new while repairs are under way it probes at once, right behind its last
frame, instead of waiting on a timer; only a silence on the line (the probe
or both its answers lost) waits, for about twice the shortest round trip.  A
board that stays silent for `dead_timeout` seconds is an error, not a hang, and
so is a stream whose oldest unacknowledged sample makes no progress for that
long: the harness then asks the board for its hello and says which it was (a
dead board, a board that reset during the stream with its reset cause, or a
link too poor to carry the stream with the loss measured on it).
"""

from __future__ import annotations

import collections
import dataclasses
import math
import struct
import time

import numpy as np

from gfopt.errors import GfoptError
from gfopt.fil.boards import Board
from gfopt.fil.inject import Faults, Injector
from gfopt.fil.protocol import (
    ACK_STATUS,
    HELLO_REPLY_LENGTHS,
    MODE_FIL,
    MODE_NAMES,
    MSG,
    PROTOCOL_VERSION,
    PROTOCOL_VERSION_MIN,
    SACK_AHEAD,
    FrameDecoder,
    Hello,
    Stats,
    encode_frame,
    estimate_request_payload,
    hello_payload,
    parse_hello,
    parse_sack,
    parse_stats,
    sample_payload,
)

__all__ = [
    "FilReport",
    "Tolerance",
    "handshake",
    "stream",
    "run_fil",
    "reference_frames",
    "missing_policy_counts",
    "compare",
    "LINK_8N1_BYTES_PER_S",
    "board_lines",
    "fil_edge",
]

QUANTITIES = ("wdot", "w", "p")
UNITS = {"wdot": "rad/s^2", "w": "rad/s", "p": "m/s^2"}


def LINK_8N1_BYTES_PER_S(baud: int) -> float:  # noqa: N802  (a formula, named as one)
    """Bytes per second a UART carries at `baud` with 8N1 framing (10 bits per byte)."""
    return baud / 10.0


@dataclasses.dataclass(frozen=True)
class Tolerance:
    """Pass when max |board - reference| <= rtol * max |reference| + atol, per quantity.

    The board computes in float32: the dot products with raw counts are exact
    (int64) and rounded once, so wdot and p carry a few float32 rounding
    errors (eps = 6e-8); w accumulates one rounding per step.
    """

    rtol: dict[str, float] = dataclasses.field(
        default_factory=lambda: {"wdot": 1e-5, "w": 1e-4, "p": 1e-5}
    )
    atol: dict[str, float] = dataclasses.field(
        default_factory=lambda: {"wdot": 1e-5, "w": 1e-6, "p": 1e-5}
    )

    def limit(self, quantity: str, reference: np.ndarray) -> float:
        return self.rtol[quantity] * float(np.max(np.abs(reference))) + self.atol[quantity]


@dataclasses.dataclass
class StreamResult:
    estimates: np.ndarray  # (T, 9), NaN where the board marked the sample missing
    flags: np.ndarray  # (T,) ESTIMATE flags
    seconds: float
    sent: int  # SAMPLE frames sent (first copies and resends)
    resent: int  # SAMPLE frames sent again
    requests: int  # EST_REQ frames sent (lost estimates named, and timeout probes)
    timeouts: int
    sacks: int  # SACK frames received
    bad_at_host: int
    latencies: np.ndarray  # seconds: samples answered at the first try, requests answered
    idle_s: float = 0.0  # waiting for the board with nothing to send (receive found nothing)
    timer_wait_s: float = 0.0  # silences that only a timeout ended (then a probe was sent)

    @property
    def frames_sent(self) -> int:
        """Every frame the host sent while streaming."""
        return self.sent + self.requests

    @property
    def frames_per_sample(self) -> float:
        return self.frames_sent / max(len(self.estimates), 1)


@dataclasses.dataclass
class FilReport:
    board: str
    device: str
    layout: str
    scenario: str
    frames: int
    seed: int
    faults: Faults
    hello: Hello
    errors: dict[str, dict[str, float]]
    limits: dict[str, float]
    passed: bool
    stream: StreamResult
    board_stats: Stats | None
    rtt_s: float
    injected: dict[str, int]
    baud: int
    sample_bytes: int
    estimate_bytes: int
    calibration: str | None = None  # the unit's calibration (its label), None: nominal

    @property
    def frames_per_s(self) -> float:
        return self.frames / self.stream.seconds if self.stream.seconds > 0 else math.inf

    @property
    def undetected_expected(self) -> float:
        """Corrupt frames expected to have passed the CRC in this run.

        CRC-16 passes about one corrupt block in 65536 (the length and type
        checks catch most of those): bad blocks at both ends / 65536."""
        board_bad = self.board_stats.bad if self.board_stats is not None else 0
        return (self.stream.bad_at_host + board_bad) / CRC16_PASS

    @property
    def link_limit_frames_per_s(self) -> float:
        """Frames/s a real 8N1 link at this baud carries (the larger frame bounds it)."""
        return LINK_8N1_BYTES_PER_S(self.baud) / max(self.sample_bytes, self.estimate_bytes)

    def lines(self) -> list[str]:
        s, b = self.stream, self.board_stats
        lat = s.latencies * 1e3
        out = [
            f"FIL {self.layout} on {self.board} ({self.device}), board {self.hello.board}, "
            f"protocol v{self.hello.version} (board speaks v{self.hello.version_min}-"
            f"v{self.hello.version_max})",
            f"scenario {self.scenario}, {self.frames} frames at {self.hello.sample_rate_hz:g} Hz, "
            f"seed {self.seed}, faults {self.faults}",
            "error vs Python reference (gfopt.simulate.estimate, recursive"
            + ("" if self.calibration is None else f", {self.calibration} calibration")
            + "):",
        ]
        for q in QUANTITIES:
            e = self.errors[q]
            out.append(
                f"  {q:<5} max {e['max']:.3e}  rms {e['rms']:.3e}  limit {self.limits[q]:.3e}"
                f" {UNITS[q]}"
            )
        out += [
            f"frames: sent {s.frames_sent} ({s.frames_per_sample:.2f} per sample: samples "
            f"{s.sent}, resent {s.resent}, estimate requests {s.requests}), bad at host "
            f"{s.bad_at_host}, SACKs {s.sacks}, timeouts {s.timeouts}",
            f"time: {s.seconds:.3f} s streaming, of which {s.idle_s:.3f} s waiting for the board "
            f"and {s.timer_wait_s:.3f} s in silences only a timeout ended",
        ]
        out += board_lines(self.hello, b)
        if self.faults.any:
            out.append("injected: " + ", ".join(f"{k} {v}" for k, v in self.injected.items()))
        p50 = float(np.median(lat)) if lat.size else math.nan
        p99 = float(np.percentile(lat, 99)) if lat.size else math.nan
        out += [
            f"round trip: hello {self.rtt_s * 1e3:.3f} ms (median); sample->estimate and "
            f"request->SACK {p50:.3f} ms median, {p99:.3f} ms p99",
            f"throughput: {self.frames_per_s:.0f} samples/s delivered over the link "
            f"(a real {self.baud}-baud 8N1 link: {self.link_limit_frames_per_s:.0f} frames/s)",
            "result: " + ("PASS" if self.passed else "FAIL (error out of tolerance)"),
        ]
        if self.undetected_expected >= 0.01:
            out.insert(
                -1,
                f"corrupt blocks: {s.bad_at_host} at the host, "
                f"{self.board_stats.bad if self.board_stats else 0} at the board; "
                f"CRC-16 passes about 1 in {CRC16_PASS}: "
                f"{self.undetected_expected:.2f} expected to have passed"
                + (
                    ""
                    if self.passed
                    else " (a corrupt frame accepted can put the "
                    "run out of tolerance: the link is too poor for CRC-16)"
                ),
            )
        return out


def board_lines(hello: Hello, stats: Stats | None) -> list[str]:
    """What the board says about itself: chips, reset cause, link and per-chip counters."""
    present = [k for k in range(hello.n_chips) if hello.chips_present >> k & 1]
    chips = (
        (
            f"{len(present)} of {hello.n_chips} chips answered (DEVID 0xE5): "
            + (", ".join(f"chip {k}" for k in present) or "none")
        )
        if hello.n_chips
        else "no sensors wired"
    )
    calibration = (
        f"calibrated (digest {hello.calibration_digest})" if hello.calibrated else "not calibrated"
    )
    out = [
        f"board:  {chips}; mode {MODE_NAMES.get(hello.mode, hello.mode)}; {calibration}; "
        f"last reset: {hello.reset_text()}"
    ]
    if stats is None:
        return out
    out.append(
        f"board:  good {stats.good}, bad {stats.bad}, estimates resent {stats.resent}, "
        f"kept ahead {stats.out_of_order}, duplicates {stats.duplicates}, samples "
        f"{stats.samples}, missing {stats.missing}, restarts {stats.restarts}, "
        f"sample periods overrun {stats.overruns}"
    )
    for k, c in enumerate(stats.chips):
        out.append(
            f"chip {k}: errors {c.errors} (last code {c.last_error}), duplicates "
            f"{c.duplicates}, skips {c.skips}, bus recoveries {c.recoveries}"
        )
    return out


class _Link:
    """A board link with fault injection and a frame decoder on the receive side.

    Frames sent are queued and written together before the next read (one
    write for a window's worth); `tx_count` numbers them in the order they go
    out, which is the order the board sees them.
    """

    def __init__(self, board: Board, injector: Injector | None) -> None:
        self.board = board
        self.injector = injector
        self.decoder = FrameDecoder()
        self.last_rx = self.last_tx = time.monotonic()
        self.tx_count = 0
        self.rx_frames = 0  # good frames received
        self._out = bytearray()

    def send(self, frame: bytes) -> int:
        """Queue `frame`; returns its number (`tx_count` before it)."""
        if self.injector is not None:
            frame, stall = self.injector.outgoing(frame)
            if stall:
                self.flush()
                time.sleep(stall)
        self._out += frame
        self.last_tx = time.monotonic()
        self.tx_count += 1
        return self.tx_count - 1

    def flush(self) -> None:
        if self._out:
            self.board.write(bytes(self._out))
            self._out.clear()
            self.last_tx = time.monotonic()

    def receive(self, timeout: float):
        self.flush()
        data = self.board.read(timeout)
        if not data:
            return []
        self.last_rx = time.monotonic()
        if self.injector is not None:
            data = self.injector.incoming(data)
        frames = self.decoder.feed(data)
        self.rx_frames += len(frames)
        return frames


def _request(
    link: _Link,
    msg: int,
    seq: int,
    want: int,
    *,
    attempts: int,
    wait: float,
    payload: bytes = b"",
    what: str,
    valid=None,
):
    """Send a command until a reply of type `want` with the same seq comes back.

    `valid(payload)` says whether the reply's payload has a length the message has;
    one that does not is malformed and ignored (as a corrupt block)."""
    for _ in range(attempts):
        link.send(encode_frame(msg, seq, payload))
        deadline = time.monotonic() + wait
        while time.monotonic() < deadline:
            for frame in link.receive(deadline - time.monotonic()):
                if frame.type == want and frame.seq == seq:
                    if valid is not None and not valid(frame.payload):
                        link.decoder.bad += 1
                        continue
                    return frame
        if not link.board.alive():
            raise GfoptError("board process exited", where=link.board.device)
    raise GfoptError(
        f"board never answered the {what} ({attempts} tries, {attempts * wait:g} s)",
        where=link.board.device,
    )


def reset(link: _Link, mode: int, seq: int = 0) -> int:
    """RESET into `mode`; returns the board's ACK status (0 done, 1 refused: no sensors)."""
    frame = _request(
        link,
        MSG.RESET,
        seq,
        MSG.ACK,
        attempts=20,
        wait=0.25,
        payload=bytes([mode]),
        what="reset",
        valid=lambda p: len(p) == 1,
    )
    status = frame.payload[0]
    if mode == MODE_FIL and status != 0:
        raise GfoptError(
            f"board refused FIL mode ({ACK_STATUS.get(status, status)})", where=link.board.device
        )
    return status


def handshake(link: _Link, *, timeout: float = 5.0, probes: int = 20) -> tuple[Hello, float]:
    """HELLO until the board answers; then `probes` more to time the round trip.

    The hello names the versions the harness speaks; the board answers with the
    one it chose (or its own, when there is none in common: refused here).
    """
    attempts = max(1, int(timeout / 0.25))
    offer = hello_payload()
    frame = _request(
        link,
        MSG.HELLO,
        0,
        MSG.HELLO_REPLY,
        attempts=attempts,
        wait=0.25,
        payload=offer,
        what="hello",
        valid=lambda p: len(p) in HELLO_REPLY_LENGTHS,
    )
    hello = parse_hello(frame.payload)
    if hello is None:
        raise GfoptError("malformed hello reply", where=link.board.device)
    if not PROTOCOL_VERSION_MIN <= hello.version <= PROTOCOL_VERSION:
        raise GfoptError(
            f"board speaks protocol v{hello.version}, harness "
            f"v{PROTOCOL_VERSION_MIN}-v{PROTOCOL_VERSION}",
            where=link.board.device,
        )
    times = []
    for k in range(1, probes + 1):
        t0 = time.perf_counter()
        _request(
            link, MSG.HELLO, k, MSG.HELLO_REPLY, attempts=10, wait=0.25, payload=offer, what="hello"
        )
        times.append(time.perf_counter() - t0)
    return hello, float(np.median(times)) if times else math.nan


#: The oldest unacknowledged sample is given this many dead-board timeouts to be
#: delivered (a lossy link repairs it meanwhile); then the run fails with the reason.
PROGRESS_TIMEOUTS = 3

#: A corrupt block passes CRC-16 about once in this many.
CRC16_PASS = 65536

#: Estimates the board keeps for resends (GFOPT_APP_RING in gfopt_app.h).
ESTIMATE_RING = 64

_NEVER = -1  # a frame number: not sent
_SILENCE_SCALE_MAX = 16.0
#: Bytes of an ESTIMATE payload: flags u8, 9 x f32.
ESTIMATE_PAYLOAD = 37
_NO_ESTIMATE = bytes([0]) + struct.pack("<9f", *[math.nan] * 9)

#: Lost estimates are asked for in batches: at once when the oldest one blocks a
#: full window or the stream is at its end, otherwise when this many are known lost
#: or the oldest has waited half a round trip.
_REQUEST_BATCH = 8

#: Graceful degradation: the share of requests that went unanswered is measured over
#: the last _LOSS_WINDOW settled ones; above _ONE_COPY_LOSS each request goes out in as
#: many copies (at most _MAX_COPIES) as make losing all of them 1 in 10.
_LOSS_WINDOW = 64
_ONE_COPY_LOSS = 0.3
_MAX_COPIES = 8


class _SelectiveRepeat:
    """The host side of the selective-repeat ARQ: what was sent, held, received, lost.

    Sequence numbers are indices into the stream (the wire's u16 seq unwrapped
    against `base`).  `base` is the first sample whose estimate has not arrived,
    `nxt` the next sample to send for the first time, `held_base` the first
    sample the board is not known to hold.  Frames are numbered in the order
    they go out (`_Link.tx_count`); the link keeps that order.

    So whatever arrives tells the host about everything it sent before the
    frame that caused it (`answered_upto`): a sample whose every copy went
    before and that the board does not hold is lost, and so is an estimate
    the board sent before it.  Losses are repaired as soon as they are known,
    never on a timer.  When the host can send nothing new (window or ring
    full, or every sample sent) while repairs are under way, it sends an
    estimate request (a probe when it names nothing) right behind its last
    frame: the board's SACK answering it, which comes after every answer to
    what was sent before it, says exactly what is still missing.  Only a
    silence, when that probe or its answer was lost too, waits on a timer.
    """

    def __init__(
        self,
        link: _Link,
        frames: list[bytes],
        *,
        window: int,
        retry_s: float,
        dead_timeout_s: float,
        hello: Hello | None = None,
        progress_timeout_s: float | None = None,
    ) -> None:
        total = len(frames)
        self.hello = hello  # the board's hello before the stream (to tell a reset)
        # The oldest unacknowledged sample must be delivered within this long.
        self.progress_timeout_s = (
            PROGRESS_TIMEOUTS * dead_timeout_s if progress_timeout_s is None else progress_timeout_s
        )
        self.regressions = 0  # SACKs expecting a sample the board had acknowledged
        self.link, self.frames, self.total = link, frames, total
        self.window, self.retry_s, self.dead_timeout_s = window, retry_s, dead_timeout_s
        self.payloads: list[bytes | None] = [None] * total  # ESTIMATE payloads that arrived
        self.held = bytearray(total)  # 1: the board has the sample
        self.first_sent = [_NEVER] * total  # frame numbers
        self.last_sent = [_NEVER] * total
        self.first_time = [0.0] * total  # monotonic seconds of the first copy
        self.lost: set[int] = set()  # estimates known lost, not yet asked for again
        self.asked: dict[int, int] = {}  # estimates asked for, not arrived -> the request's frame
        self.scanned = 0  # estimates before this that were never asked for are known lost
        self.request_sent: dict[int, tuple[int, float]] = {}  # request id -> (frame, time)
        self.latencies: list[float] = []
        self.shortest = math.inf  # the shortest round trip seen
        self.base = self.nxt = self.held_base = 0
        self.sent = self.resent = self.timeouts = self.sacks = self.requests = self.backoff = 0
        self.bad_at_probe = 0  # corrupt blocks at the host when the last timer probe went
        self.rid = 0  # request ids (one per request, whatever its copies)
        # Requests in the order sent, not yet settled; the outcome of the last
        # _LOSS_WINDOW settled ones (True: answered).  The link keeps order, so an
        # answer settles every earlier request still unanswered as lost.
        self.request_log: collections.deque[int] = collections.deque()
        self.settled: collections.deque[bool] = collections.deque(maxlen=_LOSS_WINDOW)
        self.answered_upto = self.last_request = self.last_resend = _NEVER  # frame numbers
        self.last_loss = -(1 << 30)  # nxt when a loss was last found
        self.t_start = self.last_progress = self.base_progress = time.monotonic()
        self.idle_s = self.timer_wait_s = 0.0
        # A silence that a timer ended is judged by what arrives next: an answer
        # to a frame sent before the probe means the board was only slow (the
        # silence was too short), the probe's own answer that it was a loss.
        self.silence_scale = 1.0
        self.probed_at: int | None = None  # frame number of the last timer probe

    def run(self) -> StreamResult:
        """Stream until every estimate has arrived (GfoptError when the board goes silent)."""
        while self.base < self.total:
            self.fill_window()
            self.request_lost()
            self.probe_if_blocked()
            t0 = time.monotonic()
            received = self.link.receive(self.silence_deadline() - t0)
            if not received:
                self.idle_s += time.monotonic() - t0
            for frame in received:
                if frame.type == MSG.ESTIMATE:
                    self.on_estimate(frame)
                elif frame.type == MSG.SACK:
                    self.on_sack(frame)
                elif frame.type == MSG.MEASURED:  # sensor mode: only a reboot gets it there
                    self.fail_reset("it sent sensor-mode frames")
            now = time.monotonic()
            self.probe_on_silence(now)
            self.check_alive(now)
        seconds = time.monotonic() - self.t_start
        est, flags = _parse_estimates(self.payloads)
        return StreamResult(
            est,
            flags,
            seconds,
            self.sent,
            self.resent,
            self.requests,
            self.timeouts,
            self.sacks,
            self.link.decoder.bad,
            np.asarray(self.latencies),
            self.idle_s,
            self.timer_wait_s,
        )

    def fill_window(self) -> None:
        """Send new samples while the window and the board's estimate ring allow.

        The window counts from the first sample the board lacks; its ring of
        estimates (ESTIMATE_RING) bounds how far past a lost estimate we may go.
        """
        while self.held_base < self.nxt and self.held[self.held_base]:
            self.held_base += 1
        while not self.blocked():
            self.send(self.nxt)
            self.nxt += 1

    def blocked(self) -> bool:
        """Nothing new may be sent: every sample sent, or the window or the ring full."""
        return (
            self.nxt >= self.total
            or self.nxt - self.held_base >= self.window
            or self.nxt - self.base >= ESTIMATE_RING
        )

    def index(self, seq: int) -> int:
        return self.base + ((seq - self.base) & 0xFFFF)

    def rtt_sample(self, sample: float) -> None:
        self.latencies.append(sample)
        self.shortest = min(self.shortest, sample)

    def send(self, k: int) -> None:
        tick = self.link.send(self.frames[k])
        self.sent += 1
        if self.last_sent[k] != _NEVER:
            self.resent += 1
            self.last_resend = tick
            self.last_loss = self.nxt
        else:
            self.first_sent[k] = tick
            self.first_time[k] = time.monotonic()
        self.last_sent[k] = tick

    def answered(self, sent_before: int) -> None:
        """Something arrived that the board sent after every frame before number `sent_before`."""
        self.last_progress = time.monotonic()
        self.backoff = 0
        if self.probed_at is not None:
            if sent_before < self.probed_at:
                self.silence_scale = min(1.5 * self.silence_scale, _SILENCE_SCALE_MAX)
            else:
                self.silence_scale = max(0.7 * self.silence_scale, 1.0)
            self.probed_at = None
        if sent_before > self.answered_upto:
            self.answered_upto = sent_before

    def on_estimate(self, frame) -> None:
        k = self.index(frame.seq)
        if k >= self.nxt or len(frame.payload) != ESTIMATE_PAYLOAD or self.payloads[k]:
            return
        self.payloads[k] = frame.payload
        self.lost.discard(k)
        was_asked = self.asked.pop(k, None) is not None
        if k >= self.held_base:
            self.held[self.held_base : k + 1] = b"\x01" * (k + 1 - self.held_base)  # in order
        # Timed only if sent once, never asked for, nothing resent since: a sample
        # kept by the board while a gap before it filled would look like a slow link.
        sent_before = self.first_sent[k]
        if self.last_sent[k] == sent_before and not was_asked and self.last_resend < sent_before:
            self.rtt_sample(time.monotonic() - self.first_time[k])
        self.answered(sent_before)
        self.estimates_lost_before(k, sent_before)
        while self.base < self.total and self.payloads[self.base]:
            self.base += 1
            self.base_progress = time.monotonic()

    def on_sack(self, frame) -> None:
        sack = parse_sack(frame.payload, frame.seq)
        if sack is None:
            return
        self.sacks += 1
        if (sack.next_seq - self.base) & 0xFFFF >= 0x8000:
            # The board expects a sample before one it has acknowledged (its
            # estimates came in order): it lost its state, a reset.
            self.regressions += 1
            self.fail_reset(
                f"it expects sample {sack.next_seq} again after acknowledging {self.base}",
                confirm=self.regressions < 3,
            )
            return
        nxt_board = min(self.index(sack.next_seq), self.nxt)
        if sack.kind == SACK_AHEAD:
            trigger = self.index(sack.trigger)
            if not self.base <= trigger < self.nxt:
                return
            sent_before = self.first_sent[trigger]
        else:
            if sack.trigger not in self.request_sent:
                return
            sent_before, at = self.request_sent.pop(sack.trigger)
            self.settle(sack.trigger)
            self.rtt_sample(time.monotonic() - at)
        self.answered(sent_before)
        if nxt_board > self.held_base:
            self.held[self.held_base : nxt_board] = b"\x01" * (nxt_board - self.held_base)
        bits = sack.held
        while bits:
            j = nxt_board + (bits & -bits).bit_length()  # bit i: sample nxt_board + 1 + i
            if j < self.nxt:
                self.held[j] = 1
            bits &= bits - 1
        self.estimates_lost_before(nxt_board, sent_before)
        self.samples_lost_before(sent_before)

    def estimates_lost_before(self, upto: int, sent_before: int) -> None:
        """Estimates the board sent before what just arrived (it works in order) are lost.

        Those before `upto` (processed by then) never asked for, and those asked
        for by a request sent before frame `sent_before` (resent before it).
        """
        upto = min(upto, self.nxt)
        payloads = self.payloads
        for j in range(max(self.scanned, self.base), upto):
            if not payloads[j]:
                self.lost.add(j)
                self.last_loss = self.nxt
        self.scanned = max(self.scanned, upto)
        late = [j for j, tick in self.asked.items() if tick <= sent_before and j < upto]
        for j in late:
            del self.asked[j]
            self.lost.add(j)
            self.last_loss = self.nxt

    def samples_lost_before(self, sent_before: int) -> None:
        """Resend each sample the board lacks whose every copy went before frame `sent_before`."""
        held, last_sent = self.held, self.last_sent
        for j in range(self.held_base, self.nxt):
            if not held[j] and last_sent[j] < sent_before:
                self.send(j)

    def request_outstanding(self) -> bool:
        """An estimate request was sent whose answer may still come."""
        return self.last_request > self.answered_upto

    def request_lost(self) -> None:
        """Name the lost estimates in EST_REQ frames.

        One request in flight at a time (its answer shows what it did not
        repair), more when _REQUEST_BATCH are waiting or the oldest lost
        estimate holds up a full ring.
        """
        if not self.lost:
            return
        ring_full = self.base in self.lost and self.nxt - self.base >= ESTIMATE_RING
        if self.request_outstanding() and len(self.lost) < _REQUEST_BATCH and not ring_full:
            return
        wanted = sorted(self.lost)
        while wanted:
            batch = [j for j in wanted if j - wanted[0] <= 32]
            self.request(batch[0], batch[1:])
            wanted = wanted[len(batch) :]

    def request(self, first: int | None, also: list[int]) -> None:
        """One EST_REQ naming `first` and `also` (each within 33 after it); None: a probe.

        Sent `copies()` times (the same request id: the board answers each copy,
        resending what it names; the first answer counts) when the link loses
        most requests or their answers."""
        rid = self.rid & 0xFFFF
        self.rid += 1
        if first is None:
            frame = encode_frame(MSG.EST_REQ, rid)
        else:
            bits = 0
            for j in also:
                bits |= 1 << (j - first - 1)
            frame = encode_frame(MSG.EST_REQ, rid, estimate_request_payload(first, bits))
        copies = self.copies()
        for _ in range(copies):
            tick = self.link.send(frame)
        if first is not None:
            for j in (first, *also):
                self.asked[j] = tick
            self.lost.difference_update((first, *also))
        self.request_sent[rid] = (tick, time.monotonic())
        self.request_log.append(rid)
        self.requests += copies
        self.last_request = tick

    def settle(self, rid: int) -> None:
        """Request `rid` was answered: it, and every earlier one still unanswered (lost)."""
        if rid not in self.request_log:
            return
        while self.request_log:
            earlier = self.request_log.popleft()
            self.settled.append(earlier == rid)
            if earlier == rid:
                return

    def request_loss(self) -> float:
        """Share of the last settled requests (all copies of one) that got no answer.

        A request is settled when it, or a later one, is answered (in order), so
        a slow board's answers on their way never count as lost."""
        if len(self.settled) < 8:
            return 0.0
        return 1.0 - sum(self.settled) / len(self.settled)

    def copies(self) -> int:
        """Copies of a request so that all are lost at most 1 time in 10, from the measured
        loss (one copy while at most _ONE_COPY_LOSS of requests go unanswered)."""
        loss = self.request_loss()
        if loss <= _ONE_COPY_LOSS:
            return 1
        if loss >= 0.75:  # (0.75 ** 8 = 0.1)
            return _MAX_COPIES
        return min(_MAX_COPIES, math.ceil(math.log(0.1) / math.log(loss)))

    def probe(self) -> None:
        """An empty EST_REQ: the board answers with its SACK alone."""
        self.request(None, [])

    def probe_if_blocked(self) -> None:
        """Blocked while repairs are under way: a probe right behind the last frame sent."""
        if (
            self.blocked()
            and self.base < self.total
            and not self.request_outstanding()
            and self.link.tx_count - 1 > self.answered_upto
            and self.nxt - self.last_loss <= 2 * self.window
        ):
            self.probe()

    def silence(self) -> float:
        """How long a quiet line (nothing sent or received) waits before a probe.

        Twice the shortest round trip seen (at least `retry_s`), times a scale
        that doubles after each silence that was the board being slow and
        shrinks after each that was a loss; from the third probe in a row that
        goes unanswered, doubling each time, up to a tenth of the dead-board
        timeout: ten probes at least before a board counts as dead.
        """
        first = max(self.retry_s, 2 * self.shortest) if self.latencies else self.retry_s
        return min(
            first * self.silence_scale * 2.0 ** max(self.backoff - 2, 0), self.dead_timeout_s / 10
        )

    def silence_deadline(self) -> float:
        if not self.blocked():
            return time.monotonic()
        return max(self.link.last_rx, self.link.last_tx) + self.silence()

    def probe_on_silence(self, now: float) -> None:
        """The line fell silent with something unanswered: a probe or its answer was lost."""
        quiet = now - max(self.link.last_rx, self.link.last_tx)
        if self.base < self.total and quiet >= self.silence():
            self.timeouts += 1
            self.timer_wait_s += quiet
            # Corrupt blocks since the last probe: the board answers, the link
            # loses; only a line that stayed clean and quiet backs off.
            if self.link.decoder.bad == self.bad_at_probe:
                self.backoff = min(self.backoff + 1, 40)
            self.bad_at_probe = self.link.decoder.bad
            self.probe()
            self.probed_at = self.last_request

    def check_alive(self, now: float) -> None:
        """Bounded time: a silent board, or no progress on the oldest unacknowledged sample."""
        if now - max(self.last_progress, self.link.last_rx) > self.dead_timeout_s:
            self.diagnose(now, "it went silent")
        if now - self.base_progress > self.progress_timeout_s:
            self.diagnose(now, f"sample {self.base} made no progress")

    def diagnose(self, now: float, why: str) -> None:
        """Ask for the hello and raise the true reason: dead, reset, or the link."""
        heard_before = self.link.last_rx
        hello = self.ask_hello()
        if hello is not None:
            self.fail_if_reset(hello, why)
            self.fail_link(now)
        if self.link.last_rx > heard_before or now - heard_before < self.dead_timeout_s:
            self.fail_link(now)  # bytes arrive, but not even a hello gets through
        raise GfoptError(
            f"board stopped answering after {self.delivered()} of {self.total} "
            f"samples ({why}; nothing arrived for {now - heard_before:.1f} s, "
            f"and no answer to a hello)",
            where=self.link.board.device,
        )

    def delivered(self) -> int:
        return sum(p is not None for p in self.payloads)

    def ask_hello(self) -> Hello | None:
        """The board's hello now (a few tries over the faulty link), or None."""
        offer = hello_payload()
        for attempt in range(8):
            rid = 0xFF00 + attempt
            self.link.send(encode_frame(MSG.HELLO, rid, offer))
            deadline = time.monotonic() + 0.25
            while time.monotonic() < deadline:
                for frame in self.link.receive(deadline - time.monotonic()):
                    if frame.type == MSG.HELLO_REPLY and frame.seq == rid:
                        return parse_hello(frame.payload)
            if not self.link.board.alive():
                return None
        return None

    def reset_seen(self, hello: Hello) -> bool:
        before = self.hello
        if hello.mode != MODE_FIL:
            return True
        return before is not None and (hello.reset_cause, hello.fault, hello.fault_pc) != (
            before.reset_cause,
            before.fault,
            before.fault_pc,
        )

    def fail_if_reset(self, hello: Hello, why: str, *, always: bool = False) -> None:
        if always or self.reset_seen(hello):
            raise GfoptError(
                f"board reset during the stream after {self.delivered()} of {self.total} "
                f"samples ({why}; last reset: {hello.reset_text()}; now in "
                f"{MODE_NAMES.get(hello.mode, hello.mode)} mode)",
                where=self.link.board.device,
            )

    def fail_reset(self, why: str, *, confirm: bool = False) -> None:
        """Evidence of a reset: report it with the hello's reset cause.

        With `confirm`, only when the hello shows it (a cause, fault or mode
        that changed), so that one corrupt frame passing the CRC is not taken
        for a reset."""
        hello = self.ask_hello()
        if hello is None:
            raise GfoptError(
                f"board stopped answering after {self.delivered()} of "
                f"{self.total} samples ({why}; no answer to a hello)",
                where=self.link.board.device,
            )
        self.fail_if_reset(hello, why, always=not confirm)

    def fail_link(self, now: float) -> None:
        """The board answers and did not reset: the link does not carry the stream."""
        bad, good = self.link.decoder.bad, self.link.rx_frames
        corrupt = bad / max(bad + good, 1)
        delivered = self.delivered()
        per_sample = f"{self.sent / delivered:.2f} per sample, " if delivered else ""
        loss = (
            f"measured loss: {100 * corrupt:.1f} % of the blocks from the board corrupt "
            f"({bad} of {bad + good}), {self.sent} samples sent for {delivered} delivered "
            f"({per_sample}{self.resent} resent)"
        )
        stuck = now - self.base_progress
        if corrupt > 0.01:
            raise GfoptError(
                f"link too poor to carry the stream: sample {self.base} made no "
                f"progress for {stuck:.1f} s ({loss})",
                where=self.link.board.device,
            )
        raise GfoptError(
            f"board answers but sample {self.base} made no progress for "
            f"{stuck:.1f} s on a clean link ({loss}): a protocol fault",
            where=self.link.board.device,
        )


def _parse_estimates(payloads: list[bytes | None]) -> tuple[np.ndarray, np.ndarray]:
    """(T, 9) estimates (NaN where none arrived or the sample was missing), (T,) flags."""
    raw = np.frombuffer(b"".join(p or _NO_ESTIMATE for p in payloads), dtype=np.uint8)
    raw = raw.reshape(len(payloads), ESTIMATE_PAYLOAD)
    values = raw[:, 1:].copy().view("<f4").astype(np.float64)
    return values, raw[:, 0].copy()


def stream(
    link: _Link,
    counts: np.ndarray,
    *,
    window: int,
    retry_s: float,
    dead_timeout_s: float,
    chips: np.ndarray | None = None,
    hello: Hello | None = None,
    progress_timeout_s: float | None = None,
) -> StreamResult:
    """Deliver every row of `counts` (chip bitmaps `chips`) and return the board's estimates.

    Selective repeat: a sample is sent again only when its last copy is known to
    be lost, because the board has since received a sample sent after it (the
    link keeps order; the board's SACK and its in-order estimates say so), or in
    answer to a timeout probe.  Lost estimates are named in EST_REQ frames.
    """
    total = counts.shape[0]
    chips = np.full(total, 0xFF, dtype=np.uint8) if chips is None else np.asarray(chips)
    frames = [
        encode_frame(MSG.SAMPLE, k, sample_payload(counts[k], int(chips[k]))) for k in range(total)
    ]
    return _SelectiveRepeat(
        link,
        frames,
        window=window,
        retry_s=retry_s,
        dead_timeout_s=dead_timeout_s,
        hello=hello,
        progress_timeout_s=progress_timeout_s,
    ).run()


def reference_frames(
    layout_m, scenario: str, frames: int, rate_hz: float, seed: int, calibration=None
):
    """(counts (T, N) int16, reference (T, 9)) from the simulator and its estimator.

    With a `calibration`, the counts are those of the unit it describes (its
    as-built geometry, bias and scale factor) and the reference is
    ``estimate(..., calibration=calibration)``.
    """
    from gfopt.simulate import SensorModel, simulate

    if frames < 2:
        raise GfoptError(f"need at least 2 frames, got {frames}", where="--frames")
    model = SensorModel.adxl345()
    unit = layout_m if calibration is None else calibration.as_built(layout_m)
    run = simulate(
        unit,
        scenario=scenario,
        duration=(frames - 1) / rate_hz,
        rate_hz=rate_hz,
        seed=seed,
        sensor_model=model,
    )
    counts = np.asarray(run.counts)
    if calibration is not None:  # the unit's own bias and scale factor
        _, counts = model.finish(
            run.exact,
            calibration.bias,
            calibration.scale_factor,
            run.noise_std,
            model.hold_times(run.t)[1],
            np.random.default_rng(seed),
        )
    counts = counts[:frames]
    if counts.shape[0] != frames:
        raise GfoptError(
            f"simulator gave {counts.shape[0]} samples, expected {frames}", where="--frames"
        )
    counts = counts.astype(np.int16)
    return counts, reference_estimates(layout_m, counts, rate_hz, calibration=calibration)


#: The board spans at most this many missing samples (GFOPT_APP_MAX_GAP in gfopt_app.h).
MAX_GAP = 64


def missing_policy_counts(counts: np.ndarray, whole: np.ndarray) -> list[tuple[int, np.ndarray]]:
    """The firmware's missing-sample policy on the host: segments the estimator runs over.

    Missing samples (``whole`` False) are filled with counts linear between the
    neighbouring whole samples, rounded toward zero as the C integer division
    does: ``last + trunc((next - last) * j / (gap + 1))``.  Samples before the
    first whole one are not estimated; a gap longer than :data:`MAX_GAP` starts
    a new segment (the board restarts its estimator there).  Returns
    ``[(first index, counts of the segment), ...]``.
    """
    counts = np.asarray(counts, dtype=np.int64)
    good = np.flatnonzero(np.asarray(whole, dtype=bool))
    segments: list[tuple[int, np.ndarray]] = []
    if good.size == 0:
        return segments
    start, rows = good[0], [counts[good[0]]]
    for prev, cur in zip(good[:-1], good[1:]):
        gap = cur - prev - 1
        if gap > MAX_GAP:
            segments.append((int(start), np.array(rows)))
            start, rows = cur, [counts[cur]]
            continue
        d = counts[cur] - counts[prev]
        for j in range(1, gap + 1):
            num = d * j
            rows.append(counts[prev] + np.sign(num) * (np.abs(num) // (gap + 1)))
        rows.append(counts[cur])
    segments.append((int(start), np.array(rows)))
    return segments


def reference_estimates(
    layout_m, counts: np.ndarray, rate_hz: float, whole: np.ndarray | None = None, calibration=None
) -> np.ndarray:
    """(T, 9) reference estimates under the missing-sample policy (NaN where missing)."""
    from gfopt.simulate import SensorModel, estimate

    lsb = SensorModel.adxl345().lsb
    whole = np.ones(len(counts), dtype=bool) if whole is None else np.asarray(whole, dtype=bool)
    out = np.full((len(counts), 9), np.nan)
    w0 = np.zeros(3)
    for start, rows in missing_policy_counts(counts, whole):
        ref = estimate(
            layout_m, rows * lsb, rate_hz, estimator="recursive", w0=w0, calibration=calibration
        )
        block = np.hstack([ref.wdot, ref.w, ref.p])
        out[start : start + len(rows)] = block
        w0 = block[-1, 3:6]
    out[~whole] = np.nan
    return out


def compare(board: np.ndarray, reference: np.ndarray, tol: Tolerance):
    """(errors {q: {max, rms}}, limits {q: limit}, passed)."""
    errors, limits, passed = {}, {}, True
    # Rows the reference leaves out (missing samples) must be missing on the board too.
    rows = ~np.isnan(reference[:, 0])
    passed &= bool(np.all(np.isnan(board[~rows])))
    for i, q in enumerate(QUANTITIES):
        ref = reference[rows, 3 * i : 3 * i + 3]
        err = np.abs(board[rows, 3 * i : 3 * i + 3] - ref)
        errors[q] = {"max": float(np.max(err)), "rms": float(np.sqrt(np.mean(err**2)))}
        limits[q] = tol.limit(q, ref)
        passed &= bool(np.all(np.isfinite(err))) and errors[q]["max"] <= limits[q]
    return errors, limits, passed


def _check_run_options(frames, window, dead_timeout_s) -> None:
    if not isinstance(frames, int) or frames < 2:
        raise GfoptError(f"must be an integer >= 2, got {frames}", where="--frames")
    if not isinstance(window, int) or not 1 <= window <= 64:
        raise GfoptError(f"must be an integer from 1 to 64, got {window}", where="--window")
    if not (isinstance(dead_timeout_s, (int, float)) and dead_timeout_s > 0):
        raise GfoptError(
            f"must be a positive number of seconds, got {dead_timeout_s}", where="--timeout"
        )


def _check_board_runs(hello: Hello, layout, layout_m, rate_hz: float, device: str) -> None:
    """Refuse a board built for another geometry (layout and edge) or sample rate."""
    expected = layout_m.content_hash()[:16]
    if hello.layout_hash != expected or hello.n_sensors != layout.n_sensors:
        raise GfoptError(
            f"board runs geometry {hello.layout_hash} ({hello.n_sensors} signals), "
            f"not {layout.name} at this edge ({expected})",
            where=device,
        )
    if abs(hello.sample_rate_hz - rate_hz) > 1e-3 * rate_hz:
        raise GfoptError(
            f"board samples at {hello.sample_rate_hz:g} Hz, not {rate_hz:g} Hz", where=device
        )


def _frame_bytes(n_sensors: int) -> tuple[int, int]:
    """Wire bytes of (a SAMPLE frame of `n_sensors` counts, an ESTIMATE frame)."""
    return (
        len(encode_frame(MSG.SAMPLE, 0, sample_payload(np.zeros(n_sensors)))),
        len(encode_frame(MSG.ESTIMATE, 0, bytes(37))),
    )


def _retry_s(rtt_s: float, window: int, n_sensors: int, baud: int | None) -> float:
    """The floor of the retransmission timeout.

    Timers scale with the time a real link (`baud`; None for a pseudo-terminal,
    which is not held to the baud rate) needs to carry the window.
    """
    link_time = (
        0.0
        if baud is None
        else (window * sum(_frame_bytes(n_sensors)) / LINK_8N1_BYTES_PER_S(baud))
    )
    return max(0.0002, 2 * rtt_s + link_time)


def _check_calibration(hello: Hello, expected: str, device: str) -> None:
    """Refuse a calibrated board for a nominal run, and the reverse, or another unit's."""
    if hello.calibration_digest == expected:
        return
    if not hello.calibrated:
        raise GfoptError(
            f"board carries no calibration; this run is for the calibration with digest {expected}",
            where=device,
        )
    if expected.strip("0") == "":
        raise GfoptError(
            f"board carries a calibration (digest {hello.calibration_digest}); "
            "this run is nominal (give its --calibration)",
            where=device,
        )
    raise GfoptError(
        f"board carries another calibration (digest {hello.calibration_digest}), "
        f"not this one ({expected})",
        where=device,
    )


def expected_calibration_digest(layout, edge_m, rate_hz: float, calibration) -> str:
    """The digest a board built for this run (`gfopt firmware ... --calibration`) sends."""
    from gfopt.export.c_header import render_c_header
    from gfopt.firmware import calibration_digest

    if calibration is None:
        return "0" * 16
    return calibration_digest(
        render_c_header(
            layout, edge_m=edge_m, sample_rate_hz=rate_hz, fixed_point=True, calibration=calibration
        )
    )


def _connect(
    link: _Link, layout, layout_m, rate_hz: float, digest: str = "0" * 16
) -> tuple[Hello, float]:
    """Handshake, check that the board runs this geometry, rate and calibration, RESET into
    FIL mode."""
    hello, rtt = handshake(link)
    _check_board_runs(hello, layout, layout_m, rate_hz, link.board.device)
    _check_calibration(hello, digest, link.board.device)
    reset(link, MODE_FIL)
    return hello, rtt


def _board_stats(link: _Link) -> Stats | None:
    """The board's STATS, asked for over a clean link (no faults injected)."""
    link.injector = None
    link.decoder.bad = 0
    frame = _request(
        link, MSG.STATS_REQ, 0xFFFF, MSG.STATS, attempts=20, wait=0.25, what="stats request"
    )
    return parse_stats(frame.payload)


def _missing_chips(missing, counts: np.ndarray, layout_m, rate_hz: float, calibration):
    """(chip bitmaps with chip 0 not read where `missing`, reference under the missing policy)."""
    whole = ~np.asarray(missing, dtype=bool)
    chips = np.where(whole, 0xFF, 0xFE).astype(np.uint8)
    return chips, reference_estimates(layout_m, counts, rate_hz, whole, calibration)


def fil_edge(layout, edge_m: float | None = None) -> float | None:
    """The cube edge (m) :func:`run_fil` puts `layout` on: `edge_m`, or for a normalised
    layout without one ``gfopt.simulate.DEFAULT_EDGE_M`` (a calibration must fit that size)."""
    from gfopt.simulate import DEFAULT_EDGE_M

    return DEFAULT_EDGE_M if edge_m is None and layout.length_unit == "normalised" else edge_m


def run_fil(
    layout,
    *,
    board: str | None = "host",
    port: str | None = None,
    baud: int = 115200,
    scenario: str = "rotating-table",
    frames: int = 1000,
    rate_hz: float = 100.0,
    edge_m: float | None = None,
    faults: Faults | None = None,
    seed: int = 0,
    window: int = 32,
    tolerance: Tolerance | None = None,
    dead_timeout_s: float = 3.0,
    missing=None,
    calibration=None,
) -> FilReport:
    """Run the firmware in the loop and compare it with the Python reference.

    Args:
        layout: the layout (normalised layouts go on a cube of `edge_m`,
            default ``gfopt.simulate.DEFAULT_EDGE_M``).
        board: ``host`` or ``qemu`` (built and started here), or None with `port`.
        port, baud: a real board's serial device and baud rate.
        scenario: a ``gfopt.simulate`` scenario.
        frames: number of samples to stream.
        rate_hz: sample rate (the firmware is built for it).
        faults: link faults to inject (both directions).
        seed: seeds the simulation and the fault injection.
        window: samples in flight (at most the board's ring size).
        tolerance: pass/fail limits (default :class:`Tolerance`).
        dead_timeout_s: silence after which the board counts as dead.
        missing: optional (frames,) bools: samples sent with chip 0 marked
            not read, to check the board's missing-sample policy against
            :func:`reference_estimates`.
        calibration: a :class:`gfopt.calibrate.Calibration` of one unit of
            `layout` at this size: the board is built with it, the streamed
            samples are that unit's (see :func:`reference_frames`) and the
            reference is ``estimate(..., calibration=calibration)``.

    Raises:
        GfoptError: bad options, a board that cannot be started or opened,
            that never answers, or that runs another layout.
    """
    from gfopt.export.c_header import metric_layout
    from gfopt.fil.boards import open_board

    _check_run_options(frames, window, dead_timeout_s)
    edge_m = fil_edge(layout, edge_m)
    layout_m = metric_layout(layout, edge_m)
    faults = faults or Faults()
    counts, reference = reference_frames(layout_m, scenario, frames, rate_hz, seed, calibration)
    chips = None
    if missing is not None:
        chips, reference = _missing_chips(missing, counts, layout_m, rate_hz, calibration)
    injector = Injector(faults, seed) if faults.any else None
    with open_board(
        board if port is None else None,
        layout,
        edge_m=edge_m,
        sample_rate_hz=rate_hz,
        port=port,
        baud=baud,
        calibration=calibration,
    ) as dev:
        link = _Link(dev, None)
        hello, rtt = _connect(
            link,
            layout,
            layout_m,
            rate_hz,
            expected_calibration_digest(layout, edge_m, rate_hz, calibration),
        )
        window = min(window, hello.window)
        link.injector = injector
        result = stream(
            link,
            counts,
            window=window,
            dead_timeout_s=dead_timeout_s,
            chips=chips,
            hello=hello,
            retry_s=_retry_s(rtt, window, layout.n_sensors, None if port is None else baud),
        )
        board_stats = _board_stats(link)
    errors, limits, passed = compare(result.estimates, reference, tolerance or Tolerance())
    sample_bytes, estimate_bytes = _frame_bytes(layout.n_sensors)
    return FilReport(
        board=board if port is None else "serial",
        device=dev.device,
        layout=layout.name,
        scenario=scenario,
        frames=frames,
        seed=seed,
        faults=faults,
        hello=hello,
        errors=errors,
        limits=limits,
        passed=passed,
        stream=result,
        board_stats=board_stats,
        rtt_s=rtt,
        injected=dict(injector.counts) if injector else {},
        baud=baud,
        sample_bytes=sample_bytes,
        estimate_bytes=estimate_bytes,
        calibration=None if calibration is None else calibration.label,
    )
