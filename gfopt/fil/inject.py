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
        return ",".join(f"{k}={getattr(self, k):g}" for k in _KINDS if getattr(self, k) > 0) or "none"


def parse_faults(spec: str | None) -> Faults:
    """``"drop=0.01,flip=0.005"`` -> :class:`Faults`; GfoptError for anything else."""
    if spec is None or spec.strip() in ("", "none"):
        return Faults()
    values: dict[str, float] = {}
    for item in spec.split(","):
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or key not in _KINDS:
            raise GfoptError(f"{item!r} is not KIND=P with KIND one of {', '.join(_KINDS)}",
                             where="--inject")
        try:
            p = float(text)
        except ValueError:
            raise GfoptError(f"{text!r} is not a number", where=f"--inject {key}") from None
        if not 0.0 <= p <= 0.5:
            raise GfoptError(f"probability must be in [0, 0.5], got {p}", where=f"--inject {key}")
        values[key] = p
    return Faults(**values)


class Injector:
    """Applies :class:`Faults` with its own seeded generator and counts what it did."""

    def __init__(self, faults: Faults, seed: int) -> None:
        self.faults = faults
        self.rng = np.random.default_rng([seed, 0xF11])
        self.counts = {"dropped": 0, "flipped": 0, "bursts": 0, "stalls": 0}

    def _mangle(self, data: bytes) -> bytes:
        f = self.faults
        if not data or (f.drop == 0 and f.flip == 0):
            return data
        buf = np.frombuffer(data, dtype=np.uint8).copy()
        if f.flip > 0:
            hit = self.rng.random(buf.size) < f.flip
            if hit.any():
                bits = self.rng.integers(0, 8, size=int(hit.sum()))
                buf[hit] ^= (1 << bits).astype(np.uint8)
                self.counts["flipped"] += int(hit.sum())
        if f.drop > 0:
            keep = self.rng.random(buf.size) >= f.drop
            self.counts["dropped"] += int(buf.size - keep.sum())
            buf = buf[keep]
        return buf.tobytes()

    def outgoing(self, frame: bytes) -> tuple[bytes, float]:
        """(bytes to send, seconds to stall before sending them)."""
        f = self.faults
        stall = 0.0
        if f.stall > 0 and self.rng.random() < f.stall:
            stall = float(self.rng.uniform(0.02, 0.1))
            self.counts["stalls"] += 1
        prefix = b""
        if f.burst > 0 and self.rng.random() < f.burst:
            prefix = self.rng.integers(0, 256, size=int(self.rng.integers(1, 33)),
                                       dtype=np.uint8).tobytes()
            self.counts["bursts"] += 1
        return prefix + self._mangle(frame), stall

    def incoming(self, data: bytes) -> bytes:
        f = self.faults
        if f.burst > 0 and data and self.rng.random() < f.burst * len(data) / 40.0:
            garbage = self.rng.integers(0, 256, size=int(self.rng.integers(1, 33)),
                                        dtype=np.uint8).tobytes()
            self.counts["bursts"] += 1
            data = garbage + data
        return self._mangle(data)
