"""Seeded link faults for the FIL harness: dropped bytes, flipped bits, garbage, stalls.

``--inject drop=P,flip=P,burst=P,stall=P`` applies, in both directions of the
link (what the host sends and what it receives):

* ``drop``: each byte is lost with probability P;
* ``flip``: each byte has one random bit inverted with probability P;
* ``burst``: before each frame, with probability P, 1-32 random bytes
  (zeros included, so they can split or fake a delimiter);
* ``stall`` (host to board only): before each frame, with probability P, the
  host stops sending for 20-100 ms.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from gfopt.errors import GfoptError

__all__ = ["Faults", "Injector", "parse_faults"]

_KINDS = ("drop", "flip", "burst", "stall")


@dataclasses.dataclass(frozen=True)
class Faults:
    drop: float = 0.0
    flip: float = 0.0
    burst: float = 0.0
    stall: float = 0.0

    @property
    def any(self) -> bool:
        return any(getattr(self, k) > 0 for k in _KINDS)

    def __str__(self) -> str:
        return (
            ",".join(f"{k}={getattr(self, k):g}" for k in _KINDS if getattr(self, k) > 0) or "none"
        )


def parse_faults(spec: str | None) -> Faults:
    """``"drop=0.01,flip=0.005"`` -> :class:`Faults`; GfoptError for anything else."""
    if spec is None or spec.strip() in ("", "none"):
        return Faults()
    values: dict[str, float] = {}
    for item in spec.split(","):
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or key not in _KINDS:
            raise GfoptError(
                f"{item!r} is not KIND=P with KIND one of {', '.join(_KINDS)}", where="--inject"
            )
        try:
            p = float(text)
        except ValueError:
            raise GfoptError(f"{text!r} is not a number", where=f"--inject {key}") from None
        if not 0.0 <= p <= 0.5:
            raise GfoptError(f"probability must be in [0, 0.5], got {p}", where=f"--inject {key}")
        values[key] = p
    return Faults(**values)


class _ByteEvents:
    """Where independent per-byte events of probability `p` fall in a byte stream.

    The gaps between events are geometric, so each call costs one comparison
    unless an event falls in it (a Bernoulli draw per byte, without drawing one).
    """

    _BATCH = 256

    def __init__(self, rng: np.random.Generator, p: float) -> None:
        self.rng, self.p = rng, p
        self._gaps: list[int] = []
        self.ahead = self._gap() - 1 if p > 0 else math.inf  # bytes before the next event

    def _gap(self) -> int:
        if not self._gaps:
            self._gaps = self.rng.geometric(self.p, self._BATCH).tolist()[::-1]
        return self._gaps.pop()

    def hits(self, n: int) -> list[int]:
        """Positions of the events among the next `n` bytes."""
        out = []
        pos = self.ahead
        while pos < n:
            out.append(int(pos))
            pos += self._gap()
        self.ahead = pos - n
        return out


class Injector:
    """Applies :class:`Faults` with its own seeded generator and counts what it did."""

    def __init__(self, faults: Faults, seed: int) -> None:
        self.faults = faults
        self.rng = np.random.default_rng([seed, 0xF11])
        self.counts = {"dropped": 0, "flipped": 0, "bursts": 0, "stalls": 0}
        self._flips = _ByteEvents(self.rng, faults.flip)
        self._drops = _ByteEvents(self.rng, faults.drop)
        self._bits: list[int] = []  # which bit each flip inverts, drawn in batches

    def _mangle(self, data: bytes) -> bytes:
        flips, drops = self._flips.hits(len(data)), self._drops.hits(len(data))
        if not flips and not drops:
            return data
        buf = bytearray(data)
        for i in flips:
            if not self._bits:
                self._bits = (1 << self.rng.integers(0, 8, _ByteEvents._BATCH)).tolist()
            buf[i] ^= self._bits.pop()
        for i in reversed(drops):
            del buf[i]
        self.counts["flipped"] += len(flips)
        self.counts["dropped"] += len(drops)
        return bytes(buf)

    def outgoing(self, frame: bytes) -> tuple[bytes, float]:
        """(bytes to send, seconds to stall before sending them)."""
        f = self.faults
        stall = 0.0
        if f.stall > 0 and self.rng.random() < f.stall:
            stall = float(self.rng.uniform(0.02, 0.1))
            self.counts["stalls"] += 1
        prefix = b""
        if f.burst > 0 and self.rng.random() < f.burst:
            prefix = self.rng.integers(
                0, 256, size=int(self.rng.integers(1, 33)), dtype=np.uint8
            ).tobytes()
            self.counts["bursts"] += 1
        return prefix + self._mangle(frame), stall

    def incoming(self, data: bytes) -> bytes:
        f = self.faults
        if f.burst > 0 and data and self.rng.random() < f.burst * len(data) / 40.0:
            garbage = self.rng.integers(
                0, 256, size=int(self.rng.integers(1, 33)), dtype=np.uint8
            ).tobytes()
            self.counts["bursts"] += 1
            data = garbage + data
        return self._mangle(data)
