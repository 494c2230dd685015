"""Firmware in the loop: simulated frames through a board, compared with Python.

The harness simulates the layout (``gfopt.simulate.simulate`` with the ADXL345
model, so every frame carries raw counts), streams the counts to the board as
SAMPLE frames over a serial port, collects the board's ESTIMATE frames, and
compares them with ``gfopt.simulate.estimate(..., estimator="recursive")`` run
on the same counts (``readings = counts * LSB``), the definition the C core
implements.

Delivery is reliable.  Up to `window` samples are in flight.  The board
processes samples strictly in sequence order and answers each with an
estimate of the same sequence number; a sample is sent again when the board
NAKs it (it expected that one), when a later estimate arrives first (this one
was processed but its estimate was lost), or when nothing has arrived for a
retry timeout (adapted to the measured round trips, and backed off
exponentially while nothing arrives, so a stalled link is never flooded).  A board that stays
silent for `dead_timeout` seconds is an error, not a hang.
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
    MSG,
    PROTOCOL_VERSION,
    FrameDecoder,
    Hello,
    Stats,
    encode_frame,
    parse_estimate,
    parse_hello,
    parse_stats,
    sample_payload,
)

__all__ = ["FilReport", "Tolerance", "handshake", "stream", "run_fil", "reference_frames",
           "compare", "LINK_8N1_BYTES_PER_S"]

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
    estimates: np.ndarray  # (T, 9)
    seconds: float
    sent: int
    resent: int
    timeouts: int
    naks: int
    bad_at_host: int
    latencies: np.ndarray  # seconds, samples answered at the first try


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
            f"protocol v{self.hello.version}",
            f"scenario {self.scenario}, {self.frames} frames at {self.hello.sample_rate_hz:g} Hz, "
            f"seed {self.seed}, faults {self.faults}",
            "error vs Python reference (gfopt.simulate.estimate, recursive):",
        ]
        for q in QUANTITIES:
            e = self.errors[q]
            out.append(f"  {q:<5} max {e['max']:.3e}  rms {e['rms']:.3e}  limit {self.limits[q]:.3e}"
                       f" {UNITS[q]}")
        out += [
            f"frames: sent {s.sent}, resent {s.resent}, bad at host {s.bad_at_host}, "
            f"NAKs {s.naks}, timeouts {s.timeouts}",
        ]
        if b is not None:
            out.append(f"board:  good {b.good}, bad {b.bad}, estimates resent {b.resent}, "
                       f"out of order {b.out_of_order}, samples {b.samples}")
        if self.faults.any:
            out.append("injected: " + ", ".join(f"{k} {v}" for k, v in self.injected.items()))
        p50 = float(np.median(lat)) if lat.size else math.nan
        p99 = float(np.percentile(lat, 99)) if lat.size else math.nan
        out += [
            f"round trip: hello {self.rtt_s * 1e3:.3f} ms (median); sample->estimate "
            f"{p50:.3f} ms median, {p99:.3f} ms p99",
            f"throughput: {self.frames_per_s:.0f} frames/s over the link "
            f"(a real {self.baud}-baud 8N1 link: {self.link_limit_frames_per_s:.0f} frames/s)",
            "result: " + ("PASS" if self.passed else "FAIL (error out of tolerance)"),
        ]
        return out


class _Link:
    """A board link with fault injection and a frame decoder on the receive side."""

    def __init__(self, board: Board, injector: Injector | None) -> None:
        self.board = board
        self.injector = injector
        self.decoder = FrameDecoder()
        self.last_rx = time.monotonic()

    def send(self, frame: bytes) -> None:
        if self.injector is not None:
            frame, stall = self.injector.outgoing(frame)
            if stall:
                time.sleep(stall)
        self.board.write(frame)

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


def handshake(link: _Link, *, timeout: float = 5.0, probes: int = 20) -> tuple[Hello, float]:
    """HELLO until the board answers; then `probes` more to time the round trip."""
    attempts = max(1, int(timeout / 0.25))
    frame = _request(link, MSG.HELLO, 0, MSG.HELLO_REPLY, attempts=attempts, wait=0.25,
                     what="hello")
    hello = parse_hello(frame.payload)
    if hello is None:
        raise GfoptError("malformed hello reply", where=link.board.device)
    times = []
    for k in range(1, probes + 1):
        t0 = time.perf_counter()
        _request(link, MSG.HELLO, k, MSG.HELLO_REPLY, attempts=10, wait=0.25, what="hello")
        times.append(time.perf_counter() - t0)
    return hello, float(np.median(times)) if times else math.nan


def stream(link: _Link, counts: np.ndarray, *, window: int, retry_s: float,
           dead_timeout_s: float) -> StreamResult:
    """Deliver every row of `counts` and return the board's estimates, in order."""
    total = counts.shape[0]
    frames = [encode_frame(MSG.SAMPLE, k, sample_payload(counts[k])) for k in range(total)]
    est = np.full((total, 9), np.nan)
    got = np.zeros(total, dtype=bool)
    first_sent = np.zeros(total)
    last_sent = np.full(total, -np.inf)
    sends = np.zeros(total, dtype=np.int64)
    latencies: list[float] = []
    base = nxt = 0
    resent = timeouts = naks = backoff = 0
    # Retransmission timeout from the measured sample->estimate times
    # (Jacobson/Karels, as TCP): queueing in a full window must not look like loss.
    # Until a first sample has been timed, wait at least 0.25 s (TCP starts at 1 s).
    srtt, rttvar, rto = None, 0.0, max(retry_s, 0.25)
    nak_k, nak_time = -1, -math.inf
    t_start = last_progress = time.monotonic()
    last_probe = -math.inf

    def send(k: int) -> None:
        nonlocal resent
        now = time.monotonic()
        if sends[k]:
            resent += 1
        else:
            first_sent[k] = now
        sends[k] += 1
        last_sent[k] = now
        link.send(frames[k])

    def index(seq: int) -> int:
        return base + ((seq - base) & 0xFFFF)

    while base < total:
        while nxt < total and nxt - base < window:
            send(nxt)
            nxt += 1
        for frame in link.receive(min(retry_s, 0.01)):
            if frame.type == MSG.ESTIMATE:
                k = index(frame.seq)
                values = parse_estimate(frame.payload)
                if k >= nxt or values is None or got[k]:
                    continue
                est[k], got[k] = values, True
                if sends[k] == 1:
                    sample = time.monotonic() - first_sent[k]
                    latencies.append(sample)
                    if srtt is None:
                        srtt, rttvar = sample, sample / 2
                    else:
                        rttvar = 0.75 * rttvar + 0.25 * abs(srtt - sample)
                        srtt = 0.875 * srtt + 0.125 * sample
                    rto = max(retry_s, srtt + 4 * rttvar)
                last_progress = time.monotonic()
                backoff = 0
                # The board works in order: a sample sent before k's last send
                # was processed, so its missing estimate was lost on the way.
                for j in range(base, k):
                    if not got[j] and last_sent[j] <= last_sent[k]:
                        send(j)
                while base < total and got[base]:
                    base += 1
            elif frame.type == MSG.NAK:
                naks += 1
                k = index(frame.seq)
                now = time.monotonic()
                # Go back to k, once per round trip for the same k (the board
                # repeats a NAK while the resent frames are still on the way).
                if base <= k < nxt and not (k == nak_k and now - nak_time < rto):
                    nak_k, nak_time = k, now
                    for j in range(k, nxt):
                        if not got[j]:
                            send(j)
        now = time.monotonic()
        # Nothing for a while: send every missing sample in the window again,
        # backing off exponentially so that a stalled link is not flooded.
        wait = min(rto * 2.0 ** min(backoff, 8), max(rto, 1.0))
        if base < total and now - max(last_progress, last_probe) > wait:
            timeouts += 1
            backoff += 1
            last_probe = now
            for j in range(base, nxt):
                if not got[j]:
                    send(j)
        if now - max(last_progress, link.last_rx) > dead_timeout_s:
            raise GfoptError(f"board stopped answering after {int(got.sum())} of {total} frames "
                             f"({dead_timeout_s:g} s without a frame)", where=link.board.device)
    seconds = time.monotonic() - t_start
    return StreamResult(est, seconds, int(sends.sum()), resent, timeouts, naks,
                        link.decoder.bad, np.asarray(latencies))


def reference_frames(layout_m, scenario: str, frames: int, rate_hz: float, seed: int):
    """(counts (T, N) int16, reference (T, 9)) from the simulator and its estimator."""
    from gfopt.simulate import SensorModel, estimate, simulate

    if frames < 2:
        raise GfoptError(f"need at least 2 frames, got {frames}", where="--frames")
    model = SensorModel.adxl345()
    run = simulate(layout_m, scenario=scenario, duration=(frames - 1) / rate_hz,
                   rate_hz=rate_hz, seed=seed, sensor_model=model)
    counts = np.asarray(run.counts)[:frames]
    if counts.shape[0] != frames:
        raise GfoptError(f"simulator gave {counts.shape[0]} samples, expected {frames}",
                         where="--frames")
    ref = estimate(layout_m, counts * model.lsb, rate_hz, estimator="recursive")
    return counts.astype(np.int16), np.hstack([ref.wdot, ref.w, ref.p])


def compare(board: np.ndarray, reference: np.ndarray, tol: Tolerance):
    """(errors {q: {max, rms}}, limits {q: limit}, passed)."""
    errors, limits, passed = {}, {}, True
    for i, q in enumerate(QUANTITIES):
        ref = reference[:, 3 * i:3 * i + 3]
        err = np.abs(board[:, 3 * i:3 * i + 3] - ref)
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
    window: int = 16,
    tolerance: Tolerance | None = None,
    dead_timeout_s: float = 3.0,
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
        if hello.version != PROTOCOL_VERSION:
            raise GfoptError(f"board speaks protocol v{hello.version}, harness v{PROTOCOL_VERSION}",
                             where=dev.device)
        if hello.layout_hash != expected or hello.n_sensors != layout.n_sensors:
            raise GfoptError(f"board runs geometry {hello.layout_hash} ({hello.n_sensors} signals), "
                             f"not {layout.name} at this edge ({expected})", where=dev.device)
        if abs(hello.sample_rate_hz - rate_hz) > 1e-3 * rate_hz:
            raise GfoptError(f"board samples at {hello.sample_rate_hz:g} Hz, not {rate_hz:g} Hz",
                             where=dev.device)
        window = min(window, hello.window)
        _request(link, MSG.RESET, 0, MSG.ACK, attempts=20, wait=0.25, what="reset")
        link.injector = injector
        wire_bytes = len(encode_frame(MSG.SAMPLE, 0, sample_payload(counts[0])))
        est_bytes = len(encode_frame(MSG.ESTIMATE, 0, bytes(36)))
        # Timers scale with the time a real link needs to carry the window (a
        # pseudo-terminal is not held to the baud rate).
        link_time = 0.0 if port is None else (
            window * (wire_bytes + est_bytes) / LINK_8N1_BYTES_PER_S(baud))
        retry = max(0.02, 4 * rtt + link_time)
        result = stream(link, counts, window=window, retry_s=retry,
                        dead_timeout_s=dead_timeout_s)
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
