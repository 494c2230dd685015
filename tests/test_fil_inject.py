"""Fault injection: parsing, determinism, and that each fault does what it says."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from gfopt.errors import GfoptError
from gfopt.fil.inject import Faults, Injector, parse_faults
from gfopt.fil.protocol import MSG, FrameDecoder, crc16, encode_frame


def test_parse_faults():
    assert parse_faults(None) == Faults()
    assert parse_faults("none") == Faults()
    f = parse_faults("drop=0.01, flip=0.02,burst=0.1,stall=0.001")
    assert (f.drop, f.flip, f.burst, f.stall) == (0.01, 0.02, 0.1, 0.001)
    assert str(f) == "drop=0.01,flip=0.02,burst=0.1,stall=0.001" and f.any
    for bad, match in (
        ("drop", "KIND=P"),
        ("loss=0.1", "KIND=P"),
        ("drop=x", "not a number"),
        ("flip=0.9", r"\[0, 0.5\]"),
        ("burst=-1", r"\[0, 0.5\]"),
    ):
        with pytest.raises(GfoptError, match=match):
            parse_faults(bad)


@given(seed=st.integers(0, 2**31), data=st.lists(st.binary(min_size=1, max_size=64), max_size=20))
def test_same_seed_same_faults(seed, data):
    faults = Faults(drop=0.05, flip=0.05, burst=0.2, stall=0.0)
    a, b = Injector(faults, seed), Injector(faults, seed)
    assert [a.outgoing(d) for d in data] == [b.outgoing(d) for d in data]
    assert [a.incoming(d) for d in data] == [b.incoming(d) for d in data]
    assert a.counts == b.counts


def test_each_fault_kind():
    frame = encode_frame(MSG.SAMPLE, 7, bytes(range(1, 25)))
    frames = [frame] * 2000
    drop = Injector(Faults(drop=0.1), 1)
    sent = b"".join(drop.outgoing(f)[0] for f in frames)
    assert len(sent) == len(frame) * len(frames) - drop.counts["dropped"]
    assert 0.08 < drop.counts["dropped"] / (len(frame) * len(frames)) < 0.12
    flip = Injector(Faults(flip=0.05), 2)
    out = np.frombuffer(b"".join(flip.outgoing(f)[0] for f in frames), dtype=np.uint8)
    ref = np.frombuffer(frame * len(frames), dtype=np.uint8)
    bits = np.unpackbits(out ^ ref).sum()
    assert bits == flip.counts["flipped"] > 0
    burst = Injector(Faults(burst=0.1), 3)
    extra = sum(len(burst.outgoing(f)[0]) - len(frame) for f in frames)
    assert burst.counts["bursts"] > 100 and extra >= burst.counts["bursts"]
    stall = Injector(Faults(stall=0.1), 4)
    pauses = [stall.outgoing(f)[1] for f in frames]
    assert sum(p > 0 for p in pauses) == stall.counts["stalls"] > 100
    assert all(0.02 <= p <= 0.1 for p in pauses if p)
    # Whatever the faults, the decoder accepts only the frame sent, or that frame
    # with one byte more (below), which every message's length check refuses.
    payload = bytes(range(1, 25))
    crc_high = crc16(bytes([MSG.SAMPLE, 7, 0]) + payload).to_bytes(2, "big")[:1]
    for seed in range(5, 10):
        mixed = Injector(Faults(drop=0.01, flip=0.01, burst=0.05), seed)
        decoded = FrameDecoder().feed(b"".join(mixed.outgoing(f)[0] for f in frames))
        assert decoded and all(
            f.seq == 7 and f.payload in (payload, payload + crc_high) for f in decoded
        )


@given(body=st.binary(min_size=3, max_size=60))
def test_closing_delimiter_flipped_to_one_passes_the_crc_with_one_byte_more(body):
    """CRC-16 without a final XOR: when the closing 0x00 of a frame becomes 0x01,
    COBS decodes one more zero, and the body with the CRC's first byte checks
    out against the CRC's second byte and that zero.  The protocol relies on
    lengths: every message has a fixed length (or ignores trailing bytes)."""
    from gfopt.fil.protocol import parse_estimate, parse_sack

    frame = encode_frame(body[0], int.from_bytes(body[1:3], "little"), body[3:])
    (f,) = FrameDecoder().feed(frame[:-1] + b"\x01\x00")
    assert f.payload == body[3:] + crc16(body).to_bytes(2, "big")[:1]
    assert parse_estimate(bytes(38)) is None and parse_sack(bytes(8), 0) is None
