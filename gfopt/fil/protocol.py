"""The gfopt serial protocol, version 1, in Python (the firmware's is gfopt_protocol.c).

A frame on the wire is ``b"\\x00" + COBS(body + crc) + b"\\x00"``, where
``body = type (u8) | seq (u16 LE) | payload`` and ``crc`` is CRC-16/CCITT-FALSE
(poly 0x1021, init 0xFFFF) of ``body``, big-endian.  The leading delimiter
ends any garbage before the frame, so that a good frame is not lost to it.
Payload fields are little-endian; floats are IEEE-754 binary32.
docs/firmware.md is the specification.
"""

from __future__ import annotations

import binascii
import dataclasses
import struct

import numpy as np

__all__ = [
    "PROTOCOL_VERSION",
    "MSG",
    "NAK_REASONS",
    "BOARD_NAMES",
    "crc16",
    "cobs_encode",
    "cobs_decode",
    "encode_frame",
    "Frame",
    "FrameDecoder",
    "Hello",
    "Stats",
    "sample_payload",
    "parse_hello",
    "parse_estimate",
    "parse_stats",
]

PROTOCOL_VERSION = 1


class MSG:
    """Message types."""

    HELLO = 0x01
    SAMPLE = 0x02
    RESET = 0x03
    STATS_REQ = 0x04
    HELLO_REPLY = 0x81
    ESTIMATE = 0x82
    ACK = 0x83
    NAK = 0x84
    STATS = 0x85
    MEASURED = 0x86


NAK_REASONS = {1: "corrupt", 2: "sequence", 3: "malformed"}
BOARD_NAMES = {1: "host", 2: "qemu", 3: "lpc1768"}
MODE_SENSORS, MODE_FIL = 0, 1


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (check value 0x29B1 for b"123456789")."""
    return binascii.crc_hqx(data, 0xFFFF)


def cobs_encode(data: bytes) -> bytes:
    """Consistent-overhead byte stuffing: the result holds no zero byte."""
    out = bytearray()
    block = bytearray()
    for byte in data:
        if byte == 0:
            out.append(len(block) + 1)
            out += block
            block.clear()
        else:
            block.append(byte)
            if len(block) == 254:
                out.append(255)
                out += block
                block.clear()
    out.append(len(block) + 1)
    out += block
    return bytes(out)


def cobs_decode(data: bytes) -> bytes | None:
    """Inverse of :func:`cobs_encode`; None for a malformed block."""
    out = bytearray()
    i, n = 0, len(data)
    while i < n:
        code = data[i]
        if code == 0 or i + code > n:
            return None
        chunk = data[i + 1:i + code]
        if 0 in chunk:
            return None
        out += chunk
        i += code
        if code != 255 and i < n:
            out.append(0)
    return bytes(out)


def encode_frame(msg_type: int, seq: int, payload: bytes = b"") -> bytes:
    """A whole wire frame, both delimiters included."""
    body = struct.pack("<BH", msg_type, seq & 0xFFFF) + payload
    return b"\x00" + cobs_encode(body + crc16(body).to_bytes(2, "big")) + b"\x00"


@dataclasses.dataclass(frozen=True)
class Frame:
    type: int
    seq: int
    payload: bytes


class FrameDecoder:
    """Streaming decoder: feed bytes, get good frames; counts rejected blocks."""

    MAX_BLOCK = 200

    def __init__(self) -> None:
        self._buf = bytearray()
        self.bad = 0

    def feed(self, data: bytes) -> list[Frame]:
        frames = []
        self._buf += data
        while True:
            end = self._buf.find(0)
            if end < 0:
                if len(self._buf) > self.MAX_BLOCK:  # no delimiter for too long: garbage
                    self._buf.clear()
                    self.bad += 1
                break
            block = bytes(self._buf[:end])
            del self._buf[:end + 1]
            if not block:
                continue
            body = cobs_decode(block) if len(block) <= self.MAX_BLOCK else None
            if body is None or len(body) < 5 or crc16(body[:-2]) != int.from_bytes(body[-2:], "big"):
                self.bad += 1
                continue
            msg_type, seq = struct.unpack_from("<BH", body)
            frames.append(Frame(msg_type, seq, body[3:-2]))
        return frames


@dataclasses.dataclass(frozen=True)
class Hello:
    version: int
    n_sensors: int
    mode: int
    board: str
    sample_rate_hz: float
    layout_hash: str  # 16 hex digits: the first 8 bytes of Layout.content_hash()
    window: int


@dataclasses.dataclass(frozen=True)
class Stats:
    good: int
    bad: int
    resent: int
    out_of_order: int
    samples: int


def sample_payload(counts: np.ndarray) -> bytes:
    """N raw counts as little-endian int16."""
    return np.asarray(counts, dtype="<i2").tobytes()


def parse_hello(payload: bytes) -> Hello | None:
    if len(payload) < 17:
        return None
    version, n, mode, board = payload[:4]
    rate, = struct.unpack_from("<f", payload, 4)
    return Hello(version, n, mode, BOARD_NAMES.get(board, f"board {board}"), rate,
                 payload[8:16].hex(), payload[16])


def parse_estimate(payload: bytes) -> np.ndarray | None:
    """(9,) float64: wdot xyz, w xyz, p xyz; None for a wrong length."""
    if len(payload) != 36:
        return None
    return np.frombuffer(payload, dtype="<f4").astype(np.float64)


def parse_stats(payload: bytes) -> Stats | None:
    if len(payload) != 20:
        return None
    return Stats(*struct.unpack("<5I", payload))
