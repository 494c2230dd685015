"""Firmware in the loop: simulated frames through a board, compared with Python.

The harness simulates the layout (``gfopt.simulate.simulate`` with the ADXL345
model, so every frame carries raw counts), streams the counts to the board as
SAMPLE frames over a serial port, collects the board's ESTIMATE frames, and
compares them with ``gfopt.simulate.estimate(..., estimator="recursive")`` run
on the same counts (``readings = counts * LSB``), the definition the C core
implements.

Delivery is reliable: a windowed selective-repeat ARQ (protocol version 2,
docs/firmware.md section 4).  Up to `window` samples are in flight.  The board
keeps samples that arrive ahead of the expected one and says so in a SACK
(the expected sequence number and a bitmap of what it keeps); its estimates,
which it sends strictly in order, acknowledge every sample before them.  The
host resends a sample only when it knows that its last copy was lost (a
sample sent after that copy has arrived: the link keeps order), and asks for
lost estimates with an EST_REQ naming exactly those; when nothing has arrived
for a retransmission timeout (adapted to the measured round trips, backed off
exponentially) it sends one EST_REQ as a probe.  A board that stays silent
for `dead_timeout` seconds is an error, not a hang.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from gfopt.errors import GfoptError
from gfopt.fil.boards import Board
from gfopt.fil.inject import Faults, Injector
from gfopt.fil.protocol import (
    ACK_STATUS,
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
    parse_estimate,
    parse_hello,
    parse_sack,
    parse_stats,
    sample_payload,
)

__all__ = ["FilReport", "Tolerance", "handshake", "stream", "run_fil", "reference_frames",
           "missing_policy_counts", "compare", "LINK_8N1_BYTES_PER_S", "board_lines"]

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
        default_factory=lambda: {"wdot": 1e-5, "w": 1e-4, "p": 1e-5})
    atol: dict[str, float] = dataclasses.field(
        default_factory=lambda: {"wdot": 1e-5, "w": 1e-6, "p": 1e-5})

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

    @property
    def frames_per_s(self) -> float:
        return self.frames / self.stream.seconds if self.stream.seconds > 0 else math.inf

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
            "error vs Python reference (gfopt.simulate.estimate, recursive):",
        ]
        for q in QUANTITIES:
            e = self.errors[q]
            out.append(f"  {q:<5} max {e['max']:.3e}  rms {e['rms']:.3e}  limit {self.limits[q]:.3e}"
                       f" {UNITS[q]}")
        out += [
            f"frames: sent {s.frames_sent} ({s.frames_per_sample:.2f} per sample: samples "
            f"{s.sent}, resent {s.resent}, estimate requests {s.requests}), bad at host "
            f"{s.bad_at_host}, SACKs {s.sacks}, timeouts {s.timeouts}",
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
        return out


def board_lines(hello: Hello, stats: Stats | None) -> list[str]:
    """What the board says about itself: chips, reset cause, link and per-chip counters."""
    present = [k for k in range(hello.n_chips) if hello.chips_present >> k & 1]
    chips = (f"{len(present)} of {hello.n_chips} chips answered (DEVID 0xE5): "
             + (", ".join(f"chip {k}" for k in present) or "none")) if hello.n_chips else \
        "no sensors wired"
    out = [f"board:  {chips}; mode {MODE_NAMES.get(hello.mode, hello.mode)}; "
           f"last reset: {hello.reset_text()}"]
    if stats is None:
        return out
    out.append(f"board:  good {stats.good}, bad {stats.bad}, estimates resent {stats.resent}, "
               f"kept ahead {stats.out_of_order}, duplicates {stats.duplicates}, samples "
               f"{stats.samples}, missing {stats.missing}, restarts {stats.restarts}")
    for k, c in enumerate(stats.chips):
        out.append(f"chip {k}: errors {c.errors} (last code {c.last_error}), duplicates "
                   f"{c.duplicates}, skips {c.skips}, bus recoveries {c.recoveries}")
    return out


class _Link:
    """A board link with fault injection and a frame decoder on the receive side."""

    def __init__(self, board: Board, injector: Injector | None) -> None:
        self.board = board
        self.injector = injector
        self.decoder = FrameDecoder()
        self.last_rx = self.last_tx = time.monotonic()

    def send(self, frame: bytes) -> None:
        if self.injector is not None:
            frame, stall = self.injector.outgoing(frame)
            if stall:
                time.sleep(stall)
        self.board.write(frame)
        self.last_tx = time.monotonic()

    def receive(self, timeout: float):
        data = self.board.read(timeout)
        if not data:
            return []
        self.last_rx = time.monotonic()
        if self.injector is not None:
            data = self.injector.incoming(data)
        return self.decoder.feed(data)


def _request(link: _Link, msg: int, seq: int, want: int, *, attempts: int, wait: float,
             payload: bytes = b"", what: str):
    """Send a command until a reply of type `want` with the same seq comes back."""
    for _ in range(attempts):
        link.send(encode_frame(msg, seq, payload))
        deadline = time.monotonic() + wait
        while time.monotonic() < deadline:
            for frame in link.receive(deadline - time.monotonic()):
                if frame.type == want and frame.seq == seq:
                    return frame
        if not link.board.alive():
            raise GfoptError("board process exited", where=link.board.device)
    raise GfoptError(f"board never answered the {what} ({attempts} tries, "
                     f"{attempts * wait:g} s)", where=link.board.device)


def reset(link: _Link, mode: int, seq: int = 0) -> int:
    """RESET into `mode`; returns the board's ACK status (0 done, 1 refused: no sensors)."""
    frame = _request(link, MSG.RESET, seq, MSG.ACK, attempts=20, wait=0.25, payload=bytes([mode]),
                     what="reset")
    status = frame.payload[0] if frame.payload else 0
    if mode == MODE_FIL and status != 0:
        raise GfoptError(f"board refused FIL mode ({ACK_STATUS.get(status, status)})",
                         where=link.board.device)
    return status


def handshake(link: _Link, *, timeout: float = 5.0, probes: int = 20) -> tuple[Hello, float]:
    """HELLO until the board answers; then `probes` more to time the round trip.

    The hello names the versions the harness speaks; the board answers with the
    one it chose (or its own, when there is none in common: refused here).
    """
    attempts = max(1, int(timeout / 0.25))
    offer = hello_payload()
    frame = _request(link, MSG.HELLO, 0, MSG.HELLO_REPLY, attempts=attempts, wait=0.25,
                     payload=offer, what="hello")
    hello = parse_hello(frame.payload)
    if hello is None:
        raise GfoptError("malformed hello reply", where=link.board.device)
    if not PROTOCOL_VERSION_MIN <= hello.version <= PROTOCOL_VERSION:
        raise GfoptError(f"board speaks protocol v{hello.version}, harness "
                         f"v{PROTOCOL_VERSION_MIN}-v{PROTOCOL_VERSION}", where=link.board.device)
    times = []
    for k in range(1, probes + 1):
        t0 = time.perf_counter()
        _request(link, MSG.HELLO, k, MSG.HELLO_REPLY, attempts=10, wait=0.25, payload=offer,
                 what="hello")
        times.append(time.perf_counter() - t0)
    return hello, float(np.median(times)) if times else math.nan


#: Estimates the board keeps for resends (GFOPT_APP_RING in gfopt_app.h).
ESTIMATE_RING = 64

#: Lost estimates are asked for in batches: at once when the oldest one blocks a
#: full window or the stream is at its end, otherwise when this many are known lost
#: or the oldest has waited half a round trip.
_REQUEST_BATCH = 8


def stream(link: _Link, counts: np.ndarray, *, window: int, retry_s: float,
           dead_timeout_s: float, chips: np.ndarray | None = None) -> StreamResult:
    """Deliver every row of `counts` (chip bitmaps `chips`) and return the board's estimates.

    Selective repeat: a sample is sent again only when its last copy is known to
    be lost, because the board has since received a sample sent after it (the
    link keeps order; the board's SACK and its in-order estimates say so), or in
    answer to a timeout probe.  Lost estimates are named in EST_REQ frames.
    """
    total = counts.shape[0]
    chips = np.full(total, 0xFF, dtype=np.uint8) if chips is None else np.asarray(chips)
    frames = [encode_frame(MSG.SAMPLE, k, sample_payload(counts[k], int(chips[k])))
              for k in range(total)]
    est = np.full((total, 9), np.nan)
    flags = np.zeros(total, dtype=np.uint8)
    got = np.zeros(total, dtype=bool)  # the estimate arrived
    held = np.zeros(total, dtype=bool)  # the board has the sample
    first_sent = np.full(total, np.inf)
    last_sent = np.full(total, -np.inf)
    asked = np.full(total, -np.inf)  # when the host last asked for the estimate
    sends = np.zeros(total, dtype=np.int64)
    lost: dict[int, float] = {}  # estimates known lost -> when that became known
    request_times: dict[int, float] = {}
    latencies: list[float] = []
    base = nxt = held_base = 0
    resent = timeouts = sacks = requests = backoff = 0
    # Retransmission timeout from the measured sample->estimate times
    # (Jacobson/Karels, as TCP): queueing in a full window must not look like loss.
    # Until a first sample has been timed, wait at least 0.1 s (TCP starts at 1 s).
    srtt, rttvar, rto = None, 0.0, max(retry_s, 0.1)
    last_resend = -math.inf
    t_start = last_progress = time.monotonic()
    last_probe = -math.inf

    def rtt_sample(sample: float) -> None:
        nonlocal srtt, rttvar, rto
        latencies.append(sample)
        if srtt is None:
            srtt, rttvar = sample, sample / 2
        else:
            rttvar = 0.75 * rttvar + 0.25 * abs(srtt - sample)
            srtt = 0.875 * srtt + 0.125 * sample
        rto = max(retry_s, srtt + 4 * rttvar)

    def send(k: int) -> None:
        nonlocal resent, last_resend
        now = time.monotonic()
        if sends[k]:
            resent += 1
            last_resend = now
        else:
            first_sent[k] = now
        sends[k] += 1
        last_sent[k] = now
        link.send(frames[k])

    def index(seq: int) -> int:
        return base + ((seq - base) & 0xFFFF)

    def request(wanted: list[int]) -> None:
        """One EST_REQ naming `wanted` (sorted, within 33 of the first)."""
        nonlocal requests
        now = time.monotonic()
        first = wanted[0]
        skip = 0xFFFFFFFF
        for j in wanted[1:]:
            skip &= ~(1 << (j - first - 1))
        rid = requests & 0xFFFF
        request_times[rid] = now
        requests += 1
        asked[wanted] = now
        for j in wanted:
            lost.pop(j, None)
        link.send(encode_frame(MSG.EST_REQ, rid, estimate_request_payload(first, skip)))

    def probe() -> None:
        """An EST_REQ naming nothing: the board answers with its SACK alone."""
        nonlocal requests
        rid = requests & 0xFFFF
        request_times[rid] = time.monotonic()
        requests += 1
        link.send(encode_frame(MSG.EST_REQ, rid, estimate_request_payload(nxt, 0xFFFFFFFF)))

    def estimates_lost_before(upto: int, sent_before: float) -> None:
        """Estimates before `upto` that every copy of precedes what just arrived are lost."""
        now = time.monotonic()
        for j in range(base, min(upto, nxt)):
            if not got[j] and asked[j] <= sent_before and j not in lost:
                lost[j] = now

    def samples_lost_before(upto: int, sent_before: float) -> None:
        for j in range(base, upto):
            if not held[j] and last_sent[j] < sent_before:
                send(j)

    while base < total:
        # The window counts from the first sample the board lacks; its ring of
        # estimates (ESTIMATE_RING) bounds how far past a lost estimate we may go.
        while held_base < nxt and held[held_base]:
            held_base += 1
        while nxt < total and nxt - held_base < window and nxt - base < ESTIMATE_RING:
            send(nxt)
            nxt += 1
        for frame in link.receive(min(retry_s, 0.01)):
            if frame.type == MSG.ESTIMATE:
                k = index(frame.seq)
                parsed = parse_estimate(frame.payload)
                if k >= nxt or parsed is None or got[k]:
                    continue
                flags[k], est[k] = parsed
                got[k] = held[k] = True
                held[base:k] = True  # the board works in order
                lost.pop(k, None)
                # Timed only if nothing was resent since: a sample kept by the board
                # while a gap before it filled would look like a slow link.
                if sends[k] == 1 and asked[k] == -np.inf and last_resend < first_sent[k]:
                    rtt_sample(time.monotonic() - first_sent[k])
                last_progress = time.monotonic()
                backoff = 0
                estimates_lost_before(k, first_sent[k])
                while base < total and got[base]:
                    base += 1
            elif frame.type == MSG.SACK:
                sack = parse_sack(frame.payload, frame.seq)
                if sack is None:
                    continue
                sacks += 1
                nxt_board = min(index(sack.next_seq), nxt)
                if sack.kind == SACK_AHEAD:
                    trigger = index(sack.trigger)
                    if not base <= trigger < nxt:
                        continue
                    sent_before = first_sent[trigger]
                else:
                    sent_before = request_times.pop(sack.trigger, -math.inf)
                    if sent_before > -math.inf:
                        rtt_sample(time.monotonic() - sent_before)
                held[base:nxt_board] = True
                for i in range(32):
                    if sack.held >> i & 1 and nxt_board + 1 + i < nxt:
                        held[nxt_board + 1 + i] = True
                estimates_lost_before(nxt_board, sent_before)
                samples_lost_before(nxt, sent_before)
        now = time.monotonic()
        if lost:
            oldest = min(lost.values())
            blocked = base in lost and (nxt - held_base >= window
                                        or nxt - base >= ESTIMATE_RING)
            if (blocked or nxt == total or len(lost) >= _REQUEST_BATCH
                    or now - oldest > 0.5 * (srtt if srtt is not None else rto)):
                wanted = sorted(lost)
                while wanted:
                    batch = [j for j in wanted if j - wanted[0] <= 32]
                    request(batch)
                    wanted = wanted[len(batch):]
        # Nothing for a while: probe with an empty EST_REQ.  The board's SACK says
        # which samples it lacks and, arriving after every estimate it sent before,
        # which estimates were lost.
        # At least ten probes before a board counts as dead: at 1 % drops and flips
        # a probe or its answer is lost about half the time.
        # A probe is one small frame that a live board answers at once, so it
        # follows the smoothed round trip (not the conservative RTO, whose variance
        # term is large while a queue fills and empties), once the line has been
        # quiet both ways for twice the shortest round trip seen.
        quiet = now - max(link.last_rx, link.last_tx)
        probe_after = rto if srtt is None else max(retry_s, srtt)
        wait = min(probe_after * 2.0 ** min(backoff, 2), dead_timeout_s / 10)
        if (base < total and now - max(last_progress, last_probe) > wait
                and quiet > min(wait, 2 * min(latencies, default=retry_s))):
            timeouts += 1
            backoff += 1
            last_probe = now
            probe()
        if now - max(last_progress, link.last_rx) > dead_timeout_s:
            raise GfoptError(f"board stopped answering after {int(got.sum())} of {total} frames "
                             f"({dead_timeout_s:g} s without a frame)", where=link.board.device)
    seconds = time.monotonic() - t_start
    return StreamResult(est, flags, seconds, int(sends.sum()), resent, requests, timeouts, sacks,
                        link.decoder.bad, np.asarray(latencies))


def reference_frames(layout_m, scenario: str, frames: int, rate_hz: float, seed: int):
    """(counts (T, N) int16, reference (T, 9)) from the simulator and its estimator."""
    from gfopt.simulate import SensorModel, simulate

    if frames < 2:
        raise GfoptError(f"need at least 2 frames, got {frames}", where="--frames")
    model = SensorModel.adxl345()
    run = simulate(layout_m, scenario=scenario, duration=(frames - 1) / rate_hz,
                   rate_hz=rate_hz, seed=seed, sensor_model=model)
    counts = np.asarray(run.counts)[:frames]
    if counts.shape[0] != frames:
        raise GfoptError(f"simulator gave {counts.shape[0]} samples, expected {frames}",
                         where="--frames")
    counts = counts.astype(np.int16)
    return counts, reference_estimates(layout_m, counts, rate_hz)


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


def reference_estimates(layout_m, counts: np.ndarray, rate_hz: float,
                        whole: np.ndarray | None = None) -> np.ndarray:
    """(T, 9) reference estimates under the missing-sample policy (NaN where missing)."""
    from gfopt.simulate import SensorModel, estimate

    lsb = SensorModel.adxl345().lsb
    whole = np.ones(len(counts), dtype=bool) if whole is None else np.asarray(whole, dtype=bool)
    out = np.full((len(counts), 9), np.nan)
    w0 = np.zeros(3)
    for start, rows in missing_policy_counts(counts, whole):
        ref = estimate(layout_m, rows * lsb, rate_hz, estimator="recursive", w0=w0)
        block = np.hstack([ref.wdot, ref.w, ref.p])
        out[start:start + len(rows)] = block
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
        ref = reference[rows, 3 * i:3 * i + 3]
        err = np.abs(board[rows, 3 * i:3 * i + 3] - ref)
        errors[q] = {"max": float(np.max(err)), "rms": float(np.sqrt(np.mean(err**2)))}
        limits[q] = tol.limit(q, ref)
        passed &= bool(np.all(np.isfinite(err))) and errors[q]["max"] <= limits[q]
    return errors, limits, passed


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

    Raises:
        GfoptError: bad options, a board that cannot be started or opened,
            that never answers, or that runs another layout.
    """
    from gfopt.export.c_header import metric_layout
    from gfopt.fil.boards import open_board
    from gfopt.simulate import DEFAULT_EDGE_M

    if not isinstance(frames, int) or frames < 2:
        raise GfoptError(f"must be an integer >= 2, got {frames}", where="--frames")
    if not isinstance(window, int) or not 1 <= window <= 64:
        raise GfoptError(f"must be an integer from 1 to 64, got {window}", where="--window")
    if not (isinstance(dead_timeout_s, (int, float)) and dead_timeout_s > 0):
        raise GfoptError(f"must be a positive number of seconds, got {dead_timeout_s}",
                         where="--timeout")
    if edge_m is None and layout.length_unit == "normalised":
        edge_m = DEFAULT_EDGE_M
    layout_m = metric_layout(layout, edge_m)
    faults = faults or Faults()
    tolerance = tolerance or Tolerance()
    counts, reference = reference_frames(layout_m, scenario, frames, rate_hz, seed)
    injector = Injector(faults, seed) if faults.any else None
    with open_board(board if port is None else None, layout, edge_m=edge_m,
                    sample_rate_hz=rate_hz, port=port, baud=baud) as dev:
        link = _Link(dev, None)
        hello, rtt = handshake(link)
        expected = layout_m.content_hash()[:16]
        if hello.layout_hash != expected or hello.n_sensors != layout.n_sensors:
            raise GfoptError(f"board runs geometry {hello.layout_hash} ({hello.n_sensors} signals), "
                             f"not {layout.name} at this edge ({expected})", where=dev.device)
        if abs(hello.sample_rate_hz - rate_hz) > 1e-3 * rate_hz:
            raise GfoptError(f"board samples at {hello.sample_rate_hz:g} Hz, not {rate_hz:g} Hz",
                             where=dev.device)
        window = min(window, hello.window)
        reset(link, MODE_FIL)
        link.injector = injector
        wire_bytes = len(encode_frame(MSG.SAMPLE, 0, sample_payload(counts[0])))
        est_bytes = len(encode_frame(MSG.ESTIMATE, 0, bytes(37)))
        # Timers scale with the time a real link needs to carry the window (a
        # pseudo-terminal is not held to the baud rate).
        link_time = 0.0 if port is None else (
            window * (wire_bytes + est_bytes) / LINK_8N1_BYTES_PER_S(baud))
        retry = max(0.002, 4 * rtt + link_time)
        chips = None
        if missing is not None:
            whole = ~np.asarray(missing, dtype=bool)
            chips = np.where(whole, 0xFF, 0xFE).astype(np.uint8)  # chip 0 not read
            reference = reference_estimates(layout_m, counts, rate_hz, whole)
        result = stream(link, counts, window=window, retry_s=retry,
                        dead_timeout_s=dead_timeout_s, chips=chips)
        link.injector = None
        link.decoder.bad = 0
        stats_frame = _request(link, MSG.STATS_REQ, 0xFFFF, MSG.STATS, attempts=20, wait=0.25,
                               what="stats request")
        board_stats = parse_stats(stats_frame.payload)
        errors, limits, passed = compare(result.estimates, reference, tolerance)
        return FilReport(
            board=board if port is None else "serial", device=dev.device, layout=layout.name,
            scenario=scenario, frames=frames, seed=seed, faults=faults, hello=hello,
            errors=errors, limits=limits, passed=passed, stream=result, board_stats=board_stats,
            rtt_s=rtt, injected=dict(injector.counts) if injector else {}, baud=baud,
            sample_bytes=wire_bytes, estimate_bytes=est_bytes)
