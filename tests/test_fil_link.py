"""The link's repair path on the host board: probes, doubled answers, a probe behind a resend."""

from __future__ import annotations

import time

import numpy as np
import pytest

from gfopt.catalogue import load
from gfopt.fil import open_board
from gfopt.fil.harness import _Link, handshake, reset, stream
from gfopt.fil.protocol import (
    MODE_FIL,
    MSG,
    SACK_REQUEST,
    FrameDecoder,
    encode_frame,
    estimate_request_payload,
    parse_sack,
    sample_payload,
)

pytestmark = pytest.mark.requires("gcc")


def _board():
    return open_board("host", load("hm2017-proposed"), edge_m=0.05, sample_rate_hz=100.0)


def _answers(link: _Link, rid: int, wait_s: float = 1.0) -> tuple[list[int], list]:
    """(seqs of the ESTIMATEs, the SACKs answering request `rid`) until two SACKs came."""
    estimates, sacks, deadline = [], [], time.monotonic() + wait_s
    while len(sacks) < 2 and time.monotonic() < deadline:
        for frame in link.receive(0.05):
            sack = parse_sack(frame.payload, frame.seq) if frame.type == MSG.SACK else None
            if sack is not None and sack.kind == SACK_REQUEST and sack.trigger == rid:
                sacks.append(sack)
            elif frame.type == MSG.ESTIMATE:
                estimates.append(frame.seq)
    return estimates, sacks


def test_board_answers_a_probe_and_a_request_with_two_sacks():
    """Version 3: an empty EST_REQ is a probe; an EST_REQ resends exactly the
    estimates it names; every EST_REQ gets its SACK twice, so that the host,
    blocked on the answer, loses it only when both are lost."""
    with _board() as dev:
        link = _Link(dev, None)
        handshake(link, probes=0)
        reset(link, MODE_FIL, seq=0)
        link.send(encode_frame(MSG.EST_REQ, 7))
        estimates, probe = _answers(link, 7)
        assert not estimates and len(probe) == 2
        assert all(s.next_seq == 0 and s.held == 0 for s in probe)
        for k in range(60):
            link.send(encode_frame(MSG.SAMPLE, k, sample_payload(np.zeros(12))))
        assert len(_answers(link, -1, wait_s=0.5)[0]) == 60
        # Estimates 2, 5 and 34 (bits 2 and 31 after 2), none of the others.
        link.send(encode_frame(MSG.EST_REQ, 8, estimate_request_payload(2, 1 << 2 | 1 << 31)))
        estimates, sacks = _answers(link, 8)
        assert estimates == [2, 5, 34] and len(sacks) == 2 and sacks[0].next_seq == 60


class _DropCopies:
    """A line that loses the first `copies` copies of one SAMPLE and logs what is sent."""

    def __init__(self, seq: int, copies: int) -> None:
        self.seq, self.copies = seq, copies
        self.sent: list[tuple[int, int, int]] = []  # (type, seq, payload bytes)
        self.counts: dict[str, int] = {}

    def outgoing(self, frame: bytes) -> tuple[bytes, float]:
        (f,) = FrameDecoder().feed(frame)
        self.sent.append((f.type, f.seq, len(f.payload)))
        if f.type == MSG.SAMPLE and f.seq == self.seq and self.copies > 0:
            self.copies -= 1
            return b"", 0.0
        return frame, 0.0

    def incoming(self, data: bytes) -> bytes:
        return data


def test_blocked_host_probes_right_behind_a_resend():
    """Sample 3 is lost twice.  With a window of 4 the host is blocked after its
    first resend; it sends a probe right behind it (not after a timeout), whose
    answer shows the resend lost, and resends again.  The estimates are those
    of a clean link."""
    from gfopt.export.c_header import metric_layout
    from gfopt.fil.harness import reference_frames

    counts, _ = reference_frames(
        metric_layout(load("hm2017-proposed"), 0.05), "rotating-table", 40, 100.0, 0
    )
    with _board() as dev:
        link = _Link(dev, None)
        handshake(link, probes=0)
        reset(link, MODE_FIL, seq=0)
        line = _DropCopies(seq=3, copies=2)
        link.injector = line
        # A silence would have to last 0.2 s before a timer probed.
        lossy = stream(link, counts, window=4, retry_s=0.2, dead_timeout_s=3.0)
        link.injector = None
        reset(link, MODE_FIL, seq=0)
        clean = stream(link, counts, window=4, retry_s=0.2, dead_timeout_s=3.0)
    assert np.array_equal(lossy.estimates, clean.estimates)
    copies = [i for i, (t, seq, _) in enumerate(line.sent) if t == MSG.SAMPLE and seq == 3]
    assert len(copies) == 3 and lossy.resent == 2
    # Between the lost resend and the next: an empty EST_REQ, the probe, and no timer.
    between = line.sent[copies[1] + 1 : copies[2]]
    assert (MSG.EST_REQ, 0) in [(t, n) for t, _, n in between] and lossy.timeouts == 0
