"""The C frame codec (through ctypes) against the Python one, CRC, COBS, the fuzz target."""

from __future__ import annotations

import ctypes
import subprocess

import numpy as np
import pytest
from cobs import cobs as cobs_reference
from hypothesis import given
from hypothesis import strategies as st

from gfopt.catalogue import load
from gfopt.export.c_header import render_c_header
from gfopt.fil.protocol import MSG, FrameDecoder, cobs_decode, cobs_encode, crc16, encode_frame
from gfopt.firmware import build

from helpers import require_tools

pytestmark = pytest.mark.requires("gcc")

MAX_BODY = 160
MAX_WIRE = MAX_BODY + 6


class _Frame(ctypes.Structure):
    _fields_ = [
        ("type", ctypes.c_uint8),
        ("seq", ctypes.c_uint16),
        ("payload", ctypes.c_uint8 * MAX_BODY),
        ("payload_len", ctypes.c_uint16),
    ]


class _Decoder(ctypes.Structure):
    _fields_ = [
        ("buf", ctypes.c_uint8 * MAX_WIRE),
        ("len", ctypes.c_uint16),
        ("overflow", ctypes.c_uint8),
    ]


@pytest.fixture(scope="module")
def lib():
    header = render_c_header(load("hm2017-proposed"), edge_m=0.05, fixed_point=True)
    so = ctypes.CDLL(str(build("host-lib", header).program))
    so.gfopt_crc16.restype = ctypes.c_uint16
    so.gfopt_cobs_encode.restype = ctypes.c_size_t
    so.gfopt_cobs_decode.restype = ctypes.c_int
    so.gfopt_frame_build.restype = ctypes.c_size_t
    so.gfopt_frame_build.argtypes = [
        ctypes.c_uint8,
        ctypes.c_uint16,
        ctypes.c_char_p,
        ctypes.c_size_t,
        ctypes.c_char_p,
    ]
    so.gfopt_decoder_push.argtypes = [
        ctypes.POINTER(_Decoder),
        ctypes.c_uint8,
        ctypes.POINTER(_Frame),
    ]
    so.lpc_uart_divisors.restype = ctypes.c_uint32
    return so


def _c_encode(lib, data: bytes) -> bytes:
    out = ctypes.create_string_buffer(len(data) + len(data) // 254 + 2)
    n = lib.gfopt_cobs_encode(data, ctypes.c_size_t(len(data)), out)
    return out.raw[:n]


def _c_decode(lib, data: bytes, room: int | None = None) -> bytes | None:
    """Decode into an output of `room` bytes (default: len(data)) followed by a canary."""
    room = max(len(data), 1) if room is None else room
    out = ctypes.create_string_buffer(b"\xa5" * (room + 16), room + 16)
    n = lib.gfopt_cobs_decode(data, ctypes.c_size_t(len(data)), out, ctypes.c_size_t(room))
    assert out.raw[room:] == b"\xa5" * 16, "wrote past the output size"
    return None if n < 0 else out.raw[:n]


def _c_frames(lib, stream: bytes) -> tuple[list[tuple[int, int, bytes]], int]:
    dec, frame = _Decoder(), _Frame()
    lib.gfopt_decoder_init(ctypes.byref(dec))
    frames, corrupt = [], 0
    for byte in stream:
        r = lib.gfopt_decoder_push(ctypes.byref(dec), byte, ctypes.byref(frame))
        if r == 1:
            frames.append((frame.type, frame.seq, bytes(frame.payload[: frame.payload_len])))
        elif r == 2:
            corrupt += 1
    return frames, corrupt


def test_crc_check_value(lib):
    assert crc16(b"123456789") == 0x29B1
    assert lib.gfopt_crc16(b"123456789", ctypes.c_size_t(9)) == 0x29B1


@given(st.binary(max_size=600))
def test_cobs_c_and_python_agree(lib, data):
    encoded = cobs_encode(data)
    assert 0 not in encoded
    assert _c_encode(lib, data) == encoded
    assert cobs_decode(encoded) == data
    assert _c_decode(lib, encoded) == data


@given(st.binary(max_size=300))
def test_cobs_decoders_agree_on_any_block(lib, block):
    block = block.replace(b"\x00", b"\x01")
    assert _c_decode(lib, block) == cobs_decode(block)


@given(st.binary(max_size=600))
def test_cobs_against_an_independent_implementation(lib, data):
    """The PyPI `cobs` package (not gfopt's code) encodes and decodes the same."""
    encoded = cobs_reference.encode(data)
    assert cobs_encode(data) == encoded
    assert _c_encode(lib, data) == encoded
    assert _c_decode(lib, encoded) == data == cobs_reference.decode(encoded)


@given(st.binary(max_size=300))
def test_cobs_malformed_blocks_rejected_like_the_reference(lib, block):
    """Any zero-free block: both decoders accept exactly what the reference accepts."""
    block = block.replace(b"\x00", b"\x01")
    try:
        want = cobs_reference.decode(block)
    except cobs_reference.DecodeError:
        want = None
    assert cobs_decode(block) == want
    assert _c_decode(lib, block) == want


@given(data=st.binary(min_size=1, max_size=200), room=st.integers(0, 220))
def test_cobs_decode_respects_the_output_size(lib, data, room):
    """gfopt_cobs_decode never writes past out_size and fails when the data do not fit."""
    encoded = cobs_encode(data)
    got = _c_decode(lib, encoded, room)
    assert got == (data if len(data) <= room else None)


@given(msg=st.integers(0, 255), seq=st.integers(0, 0xFFFF), payload=st.binary(max_size=150))
def test_frames_c_and_python_agree(lib, msg, seq, payload):
    wire = encode_frame(msg, seq, payload)
    out = ctypes.create_string_buffer(MAX_WIRE)
    n = lib.gfopt_frame_build(msg, seq, payload, len(payload), out)
    assert out.raw[:n] == wire
    assert _c_frames(lib, wire) == ([(msg, seq, payload)], 0)
    assert [(f.type, f.seq, f.payload) for f in FrameDecoder().feed(wire)] == [(msg, seq, payload)]


def test_every_single_bit_flip_is_rejected(lib):
    """No one-bit corruption of a sample frame is accepted, by either decoder."""
    counts = np.arange(-6, 6, dtype="<i2").tobytes()
    wire = encode_frame(MSG.SAMPLE, 0x1234, counts)
    accepted_c = accepted_py = corrupt = 0
    for i in range(1, len(wire) - 1):  # the delimiters themselves excluded
        for bit in range(8):
            bad = bytearray(wire)
            bad[i] ^= 1 << bit
            frames, n_corrupt = _c_frames(lib, bytes(bad) + b"\x00")
            accepted_c += len(frames)
            corrupt += n_corrupt
            accepted_py += len(FrameDecoder().feed(bytes(bad) + b"\x00"))
    assert accepted_c == 0 and accepted_py == 0
    assert corrupt >= 8 * (len(wire) - 2)


def test_decoder_resynchronises_after_garbage(lib):
    rng = np.random.default_rng(7)
    garbage = rng.integers(0, 256, 300, dtype=np.uint8).tobytes()
    good = [encode_frame(MSG.SAMPLE, k, bytes(24)) for k in range(5)]
    stream = garbage + b"".join(good[:2]) + garbage[:50] + b"\x00" + b"".join(good[2:])
    frames, corrupt = _c_frames(lib, stream)
    assert [f[1] for f in frames] == [0, 1, 2, 3, 4]
    assert corrupt >= 1
    py = FrameDecoder()
    assert [f.seq for f in py.feed(stream)] == [0, 1, 2, 3, 4]


@pytest.mark.parametrize("baud", [9600, 57600, 115200, 230400, 460800])
def test_lpc_uart_divisors(lib, baud):
    """The firmware's divisor search against a brute force in Python (UM10360 14.4.12)."""
    pclk = 25_000_000
    dl, div, mul = ctypes.c_uint32(), ctypes.c_uint32(), ctypes.c_uint32()
    err = lib.lpc_uart_divisors(pclk, baud, ctypes.byref(dl), ctypes.byref(div), ctypes.byref(mul))
    actual = pclk / (16 * dl.value * (1 + div.value / mul.value))
    m, a = np.array([(m, a) for m in range(1, 16) for a in range(m)]).T
    d = np.arange(1, 65536)[:, None]
    rates = pclk / (16 * d * (1 + a / m))
    rates = np.where((d >= 3) | (a == 0), rates, np.inf)
    best = float(np.abs(rates - baud).min())
    assert abs(actual - baud) <= best + 1.0
    assert abs(err - abs(actual - baud)) <= 1.0
    assert abs(actual - baud) / baud < 0.012  # within UART tolerance
    if baud == 115200:
        assert abs(actual - baud) / baud < 0.003  # at least as good as DLL 12, 2/15


def test_fuzz_target_runs(tmp_path):
    """A short libFuzzer run of the C frame decoder finds no crash (CI runs the same)."""
    require_tools("clang", "libfuzzer")
    header = render_c_header(load("hm2017-proposed"), edge_m=0.05, fixed_point=True)
    fuzzer = build("fuzz", header).program
    corpus = tmp_path / "corpus"
    corpus.mkdir()
    (corpus / "sample").write_bytes(encode_frame(MSG.SAMPLE, 1, bytes(range(24))) * 2)
    (corpus / "hello").write_bytes(encode_frame(MSG.HELLO, 0))
    proc = subprocess.run(
        [str(fuzzer), "-max_total_time=4", "-seed=1", "-max_len=512", str(corpus)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "Done" in proc.stderr
