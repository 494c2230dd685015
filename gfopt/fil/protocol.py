"""The gfopt serial protocol, version 4, in Python (the firmware's is gfopt_protocol.c).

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
from typing import NamedTuple

import numpy as np

__all__ = [
    "PROTOCOL_VERSION",
    "PROTOCOL_VERSION_MIN",
    "MSG",
    "EST_MISSING",
    "EST_RESTART",
    "ACK_STATUS",
    "SACK_AHEAD",
    "SACK_REQUEST",
    "RESET_CAUSES",
    "FAULTS",
    "ChipStats",
    "Sack",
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
    "parse_sack",
    "hello_payload",
    "estimate_request_payload",
]

#: The versions the harness speaks; the hello negotiates one (docs/firmware.md, section 4).
PROTOCOL_VERSION = 4
PROTOCOL_VERSION_MIN = 4


class MSG:
    """Message types."""

    HELLO = 0x01
    SAMPLE = 0x02
    RESET = 0x03
    STATS_REQ = 0x04
    EST_REQ = 0x05
    HELLO_REPLY = 0x81
    ESTIMATE = 0x82
    ACK = 0x83
    SACK = 0x84
    STATS = 0x85
    MEASURED = 0x86
    #: Test builds only (GFOPT_TEST_HOOKS): the board executes an undefined instruction.
    TEST_FAULT = 0x7F


#: ESTIMATE flags.
EST_MISSING, EST_RESTART = 0x01, 0x02
#: ACK status byte.
ACK_STATUS = {0: "done", 1: "refused: not every sensor answered"}
#: SACK kinds: a sample arrived ahead of the expected one; the answer to an EST_REQ.
SACK_AHEAD, SACK_REQUEST = 1, 2
BOARD_NAMES = {1: "host", 2: "qemu", 3: "lpc1768"}
MODE_SENSORS, MODE_FIL = 0, 1
MODE_NAMES = {MODE_SENSORS: "sensors", MODE_FIL: "FIL"}
#: Reset-cause bits of the hello reply (LPC17xx RSID, plus a fault handler's reset).
RESET_CAUSES = {
    0x01: "power-on",
    0x02: "reset pin",
    0x04: "watchdog",
    0x08: "brown-out",
    0x10: "fault handler",
}
#: Fault codes the fault handlers record before they reset the core.
FAULTS = {
    0: "none",
    1: "NMI",
    2: "hard fault",
    3: "memory management fault",
    4: "bus fault",
    5: "usage fault",
    6: "unexpected interrupt",
}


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
        chunk = data[i + 1 : i + code]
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


class Frame(NamedTuple):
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
            del self._buf[: end + 1]
            if not block:
                continue
            body = cobs_decode(block) if len(block) <= self.MAX_BLOCK else None
            if (
                body is None
                or len(body) < 5
                or crc16(body[:-2]) != int.from_bytes(body[-2:], "big")
            ):
                self.bad += 1
                continue
            msg_type, seq = struct.unpack_from("<BH", body)
            frames.append(Frame(msg_type, seq, body[3:-2]))
        return frames


@dataclasses.dataclass(frozen=True)
class Hello:
    version: int  # the negotiated version (the board's own when there is none in common)
    n_sensors: int
    mode: int
    board: str
    sample_rate_hz: float
    layout_hash: str  # 16 hex digits: the first 8 bytes of Layout.content_hash()
    window: int  # samples the board keeps ahead of the expected one
    version_min: int = 1
    version_max: int = 1
    n_chips: int = 0  # chips the board wires
    chips_present: int = 0  # bitmap: chips that answered (DEVID 0xE5)
    reset_cause: int = 0  # RESET_CAUSES bits
    fault: int = 0  # FAULTS code recorded before the last reset
    fault_pc: int = 0
    # 16 hex digits: the calibration the board carries (version 4; all zeros: none)
    calibration_digest: str = ""

    @property
    def calibrated(self) -> bool:
        return self.calibration_digest.strip("0") != ""

    def reset_text(self) -> str:
        causes = [name for bit, name in RESET_CAUSES.items() if self.reset_cause & bit]
        text = ", ".join(causes) or "unknown"
        if self.fault:
            text += f" (fault: {FAULTS.get(self.fault, self.fault)} at pc 0x{self.fault_pc:08x})"
        return text


@dataclasses.dataclass(frozen=True)
class ChipStats:
    errors: int  # failed reads
    duplicates: int  # reads without new data (DATA_READY clear)
    skips: int  # samples overwritten unread (OVERRUN)
    recoveries: int  # bus clears and re-initialisations
    last_error: int  # driver error code of the last failure (0 none)


@dataclasses.dataclass(frozen=True)
class Stats:
    good: int
    bad: int
    resent: int
    out_of_order: int
    samples: int
    duplicates: int = 0
    missing: int = 0
    restarts: int = 0
    overruns: int = 0  # sample periods that overran (version 4)
    chips: tuple[ChipStats, ...] = ()


@dataclasses.dataclass(frozen=True)
class Sack:
    next_seq: int  # the next sample the board expects
    held: int  # bit i: the board keeps sample next_seq + 1 + i
    kind: int  # SACK_AHEAD or SACK_REQUEST
    trigger: int  # seq of the sample (or the request id) that made the board send it


def hello_payload(lowest: int = PROTOCOL_VERSION_MIN, highest: int = PROTOCOL_VERSION) -> bytes:
    """The host's hello: the range of versions it speaks."""
    return bytes([lowest, highest])


def sample_payload(counts: np.ndarray, chips: int = 0xFF) -> bytes:
    """Chip bitmap (bit k: chip k was read) and N raw counts as little-endian int16."""
    return bytes([chips & 0xFF]) + np.asarray(counts, dtype="<i2").tobytes()


def estimate_request_payload(first: int, also: int) -> bytes:
    """EST_REQ: the host lacks estimate `first`, and `first + 1 + i` for each bit i of `also`."""
    return struct.pack("<HI", first & 0xFFFF, also & 0xFFFFFFFF)


#: HELLO_REPLY payload lengths: version 1 (17 bytes), versions 2-3 (27) and version 4
#: (35: the calibration digest); any other length is malformed (one byte longer: a
#: corrupt delimiter that passed the CRC).  An older board's reply is parsed so that
#: the harness can say which version it speaks.
HELLO_REPLY_LENGTHS = (17, 27, 35)


def parse_hello(payload: bytes) -> Hello | None:
    if len(payload) not in HELLO_REPLY_LENGTHS:
        return None
    version, n, mode, board = payload[:4]
    (rate,) = struct.unpack_from("<f", payload, 4)
    extra = {}
    if len(payload) >= 27:
        lo, hi, chips, present, cause, fault = payload[17:23]
        (pc,) = struct.unpack_from("<I", payload, 23)
        extra = dict(
            version_min=lo,
            version_max=hi,
            n_chips=chips,
            chips_present=present,
            reset_cause=cause,
            fault=fault,
            fault_pc=pc,
        )
    if len(payload) == 35:
        extra["calibration_digest"] = payload[27:35].hex()
    return Hello(
        version,
        n,
        mode,
        BOARD_NAMES.get(board, f"board {board}"),
        rate,
        payload[8:16].hex(),
        payload[16],
        **extra,
    )


def parse_estimate(payload: bytes) -> tuple[int, np.ndarray] | None:
    """(flags, (9,) float64: wdot xyz, w xyz, p xyz); None for a wrong length."""
    if len(payload) != 37:
        return None
    return payload[0], np.frombuffer(payload, dtype="<f4", offset=1).astype(np.float64)


def parse_sack(payload: bytes, seq: int) -> Sack | None:
    if len(payload) != 7:
        return None
    held, kind, trigger = struct.unpack("<IBH", payload)
    return Sack(seq, held, kind, trigger)


#: STATS link counters (version 4: nine u32, the ninth the sample overruns).
STATS_LINK_WORDS = 9


def parse_stats(payload: bytes) -> Stats | None:
    head = 4 * STATS_LINK_WORDS + 1
    if len(payload) < head:
        return None
    link = struct.unpack_from(f"<{STATS_LINK_WORDS}I", payload)
    n = payload[head - 1]
    if len(payload) != head + 17 * n:
        return None
    chips = tuple(ChipStats(*struct.unpack_from("<4IB", payload, head + 17 * k)) for k in range(n))
    return Stats(*link, chips=chips)
