"""Boards the FIL harness talks to, each behind a real serial device.

* ``host``: the firmware built for this machine, serving a pseudo-terminal;
* ``qemu``: the firmware built for Cortex-M3, running in
  ``qemu-system-arm -M mps2-an385`` with its UART0 on a pseudo-terminal;
* a real board (an LPC1768) on a serial port given by name.

QEMU discards what the guest sends while nothing holds the pty open, and it
notices the host side about once a second, so the QEMU board starts halted
(``-S``) with a QMP socket, the harness opens the pty, waits about 1.1 s, and
only then sends ``qmp_capabilities`` and ``cont``.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import select
import shutil
import socket
import subprocess
import tempfile
import threading
import time
from pathlib import Path

import serial

from gfopt.errors import GfoptError

__all__ = ["Board", "open_board", "BOARDS"]

BOARDS = ("host", "qemu")
_PTY_LINE = re.compile(rb"char device redirected to (\S+)")
_START_TIMEOUT_S = 10.0
#: QEMU looks at the host side of its pty about once a second.
QEMU_PTY_SETTLE_S = 1.1


class Board:
    """An open serial link to a board, plus the process behind it (if any)."""

    def __init__(
        self,
        name: str,
        port: serial.Serial,
        device: str,
        process: subprocess.Popen | None = None,
        cleanup=None,
        reader: _OutputReader | None = None,
    ) -> None:
        self.name = name
        self.reader = reader
        self._pending = bytearray()
        self.port = port
        self.device = device
        self.process = process
        self._cleanup = cleanup

    #: A write that makes no progress for this long means the board is gone.
    WRITE_TIMEOUT_S = 5.0

    def write(self, data: bytes) -> None:
        """Send `data`, reading whatever arrives meanwhile.

        Both directions are pumped together: a board blocked on sending (its
        side of the link full) never stops reading because of the host, so the
        two cannot wait on each other.
        """
        fd = self.port.fileno()
        view = memoryview(data)
        deadline = time.monotonic() + self.WRITE_TIMEOUT_S
        try:
            with contextlib.suppress(BlockingIOError):  # the usual case: room for all of it
                view = view[os.write(fd, view) :]
            while view:
                readable, writable, _ = select.select([fd], [fd], [], 0.05)
                if readable:
                    self._pending += os.read(fd, 65536)
                if writable:
                    try:
                        n = os.write(fd, view)
                    except BlockingIOError:
                        n = 0
                    if n:
                        view = view[n:]
                        deadline = time.monotonic() + self.WRITE_TIMEOUT_S
                if time.monotonic() > deadline:
                    raise GfoptError(
                        f"write made no progress for {self.WRITE_TIMEOUT_S:g} s", where=self.device
                    )
        except (serial.SerialException, OSError) as exc:
            raise GfoptError(f"write failed: {exc}", where=self.device) from None

    def read(self, timeout: float) -> bytes:
        """Whatever arrives within `timeout` seconds (possibly nothing)."""
        if self._pending:
            data, self._pending = bytes(self._pending), bytearray()
            return data
        try:
            ready, _, _ = select.select([self.port.fileno()], [], [], max(timeout, 0.0))
            if not ready:
                return b""
            return os.read(self.port.fileno(), 65536)
        except (serial.SerialException, OSError) as exc:
            raise GfoptError(f"read failed: {exc}", where=self.device) from None

    def alive(self) -> bool:
        return self.process is None or self.process.poll() is None

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.port.close()
        if self._cleanup is not None:
            with contextlib.suppress(Exception):
                self._cleanup()
        if self.process is not None:
            if self.process.poll() is None:
                self.process.terminate()
                try:
                    self.process.wait(timeout=3)
                except subprocess.TimeoutExpired:
                    self.process.kill()
                    self.process.wait()
            if self.reader is not None:
                self.reader.join()
            if self.process.stdout is not None:
                self.process.stdout.close()

    def __enter__(self) -> Board:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _open_serial(device: str, baud: int) -> serial.Serial:
    try:
        port = serial.Serial(device, baudrate=baud, timeout=0, write_timeout=0, exclusive=False)
    except (serial.SerialException, OSError, ValueError) as exc:
        reason = getattr(exc, "strerror", None) or str(exc)
        raise GfoptError(f"cannot open serial port: {reason}", where=device) from None
    return port


class _OutputReader:
    """Collects a child's output on a thread so its pipe never fills."""

    def __init__(self, stream) -> None:
        self.data = bytearray()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, args=(stream,), daemon=True)
        self._thread.start()

    def _run(self, stream) -> None:
        for chunk in iter(lambda: stream.read1(4096), b""):
            with self._lock:
                self.data += chunk

    def join(self) -> None:
        self._thread.join(timeout=5)

    def wait_for(self, pattern: re.Pattern, process: subprocess.Popen, what: str) -> re.Match:
        deadline = time.monotonic() + _START_TIMEOUT_S
        while time.monotonic() < deadline:
            with self._lock:
                match = pattern.search(self.data)
                text = bytes(self.data)
            if match:
                return match
            if process.poll() is not None:
                tail = text.decode(errors="replace").strip().splitlines()[-1:] or ["no output"]
                raise GfoptError(f"exited with status {process.returncode}: {tail[0]}", where=what)
            time.sleep(0.005)
        raise GfoptError(f"did not report its pty within {_START_TIMEOUT_S:g} s", where=what)


def _kill(process: subprocess.Popen, reader: _OutputReader) -> None:
    """Stop a board process that failed to come up, and release its output reader."""
    process.kill()
    process.wait()
    reader.join()
    process.stdout.close()


def _start(cmd: list[str], what: str) -> tuple[subprocess.Popen, str, _OutputReader]:
    process = subprocess.Popen(
        cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT
    )
    reader = _OutputReader(process.stdout)
    try:
        device = reader.wait_for(_PTY_LINE, process, what).group(1).decode()
    except BaseException:
        _kill(process, reader)
        raise
    return process, device, reader


def _qmp(sock: socket.socket, command: str) -> dict:
    sock.sendall(json.dumps({"execute": command}).encode() + b"\r\n")
    buf = b""
    deadline = time.monotonic() + _START_TIMEOUT_S
    while time.monotonic() < deadline:
        chunk = sock.recv(4096)
        if not chunk:
            break
        buf += chunk
        for line in buf.split(b"\n"):
            line = line.strip()
            if not line:
                continue
            reply = json.loads(line)
            if "return" in reply or "error" in reply:
                if "error" in reply:
                    raise GfoptError(f"QMP {command} failed: {reply['error']}", where="qemu")
                return reply
    raise GfoptError(f"no QMP reply to {command}", where="qemu")


def _open_qemu(elf: Path, baud: int) -> Board:
    qemu = shutil.which("qemu-system-arm")
    if qemu is None:
        raise GfoptError(
            "qemu-system-arm not found; install it with "
            ".ci/install-firmware-deps.sh (Debian: qemu-system-arm)",
            where="qemu",
        )
    tmp = tempfile.mkdtemp(prefix="gfopt-qemu-")
    qmp_path = os.path.join(tmp, "qmp.sock")
    cmd = [
        qemu,
        "-M",
        "mps2-an385",
        "-display",
        "none",
        "-monitor",
        "none",
        "-serial",
        "pty",
        "-S",
        "-qmp",
        f"unix:{qmp_path},server=on,wait=off",
        "-kernel",
        str(elf),
    ]
    process, device, reader = _start(cmd, "qemu")
    sock = None
    try:
        port = _open_serial(device, baud)
        time.sleep(QEMU_PTY_SETTLE_S)
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        sock.settimeout(_START_TIMEOUT_S)
        sock.connect(qmp_path)
        sock.recv(4096)  # greeting
        _qmp(sock, "qmp_capabilities")
        _qmp(sock, "cont")
    except BaseException:
        _kill(process, reader)
        if sock is not None:
            sock.close()
        shutil.rmtree(tmp, ignore_errors=True)
        raise

    def cleanup() -> None:
        with contextlib.suppress(Exception):
            sock.sendall(b'{"execute": "quit"}\r\n')
        sock.close()
        with contextlib.suppress(subprocess.TimeoutExpired):
            process.wait(timeout=2)
        shutil.rmtree(tmp, ignore_errors=True)

    return Board("qemu", port, device, process, cleanup, reader)


def open_board(
    kind: str | None,
    layout,
    *,
    edge_m: float | None,
    sample_rate_hz: float,
    port: str | None = None,
    baud: int = 115200,
    calibration=None,
) -> Board:
    """Start (or open) a board running `layout`'s firmware.

    Args:
        kind: ``host`` or ``qemu`` (the firmware is built, cached, and started
            here); ``None`` with `port` for a real board already flashed.
        layout: the layout the firmware is built for.
        edge_m, sample_rate_hz, calibration: as for :func:`gfopt.firmware.build_firmware`.
        port: serial device of a real board.
        baud: its baud rate.
    """
    from gfopt.firmware import build_firmware

    if port is not None:
        if kind is not None:
            raise GfoptError("give either --board or --port, not both", where="--port")
        return Board("serial", _open_serial(port, baud), port)
    if kind not in BOARDS:
        raise GfoptError(
            f"unknown board {kind!r} (known: {', '.join(BOARDS)}, or --port DEV)", where="--board"
        )
    built = build_firmware(
        layout,
        kind,
        edge_m=edge_m,
        sample_rate_hz=sample_rate_hz,
        baud=baud,
        calibration=calibration,
    )
    if kind == "qemu":
        return _open_qemu(built.program, baud)
    process, device, reader = _start([str(built.program)], "host board")
    try:
        link = _open_serial(device, baud)
    except BaseException:
        _kill(process, reader)
        raise
    return Board("host", link, device, process, reader=reader)
