"""Fault injection: parsing, determinism, and that each fault does what it says."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from gfopt.errors import GfoptError
from gfopt.fil.inject import Faults, Injector, parse_faults
from gfopt.fil.protocol import MSG, FrameDecoder, encode_frame


def test_parse_faults():
    assert parse_faults(None) == Faults()
    assert parse_faults("none") == Faults()
    f = parse_faults("drop=0.01, flip=0.02,burst=0.1,stall=0.001")
    assert (f.drop, f.flip, f.burst, f.stall) == (0.01, 0.02, 0.1, 0.001)
    assert str(f) == "drop=0.01,flip=0.02,burst=0.1,stall=0.001" and f.any
    for bad, match in (("drop", "KIND=P"), ("loss=0.1", "KIND=P"), ("drop=x", "not a number"),
                       ("flip=0.9", r"\[0, 0.5\]"), ("burst=-1", r"\[0, 0.5\]")):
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
    # Whatever the faults, the decoder never accepts a frame that was not sent.
    mixed = Injector(Faults(drop=0.01, flip=0.01, burst=0.05), 5)
    decoded = FrameDecoder().feed(b"".join(mixed.outgoing(f)[0] for f in frames))
    assert decoded and all(f.payload == bytes(range(1, 25)) and f.seq == 7 for f in decoded)
