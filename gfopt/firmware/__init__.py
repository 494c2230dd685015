"""Firmware: the portable C estimator and protocol, board layers, and their build.

The C sources ship as package data beside this module (``src/`` portable core,
protocol and main loop; ``boards/`` host, QEMU mps2-an385 and LPC1768 layers;
``fuzz/`` and ``bench/``).  :func:`build_firmware` renders a layout's
coefficient header and compiles one target; see ``docs/firmware.md``.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

from gfopt._atomic import write_bytes_atomic
from gfopt.errors import GfoptError
from gfopt.export.c_header import render_c_header
from gfopt.firmware._build import (
    TARGETS,
    TOOL_PACKAGES,
    Build,
    build,
    cache_root,
    find_tool,
    require_tool,
    source_root,
)
from gfopt.firmware.checksum import patch_bin, patch_elf, verify_bin, verify_elf

__all__ = [
    "TARGETS",
    "TOOL_PACKAGES",
    "Build",
    "build",
    "build_firmware",
    "calibration_digest",
    "sensor_mode_bits_per_sample",
    "cache_root",
    "find_tool",
    "patch_bin",
    "patch_elf",
    "require_tool",
    "source_root",
    "verify_bin",
    "verify_elf",
]


def _int_table(header: str, name: str) -> list[int]:
    match = re.search(rf"\b{name}\[[^\]]*\]\s*=\s*\{{([^}}]*)\}}", header)
    if match is None:
        raise GfoptError(f"no table {name} in the header", where="calibration digest")
    return [int(v) for v in re.findall(r"-?\d+", match.group(1))]


def calibration_digest(header: str) -> str:
    """The calibration digest a board built from `header` sends in its hello (16 hex digits).

    FNV-1a 64 over the header's integer calibration tables, each entry a
    little-endian int32: ``gfopt_bias_counts_q``, then ``gfopt_scale_correction_q``,
    then ``GFOPT_BIAS_COUNTS_Q_FRAC_BITS`` (``gfopt_layout_calibration_digest`` in
    ``src/gfopt_layout_config.c``); all zeros for a header without a calibration.
    """
    if "#define GFOPT_HAVE_CALIBRATION 1" not in header:
        return "0" * 16
    frac = re.search(r"#define GFOPT_BIAS_COUNTS_Q_FRAC_BITS (\d+)", header)
    if frac is None:
        raise GfoptError(
            "no GFOPT_BIAS_COUNTS_Q_FRAC_BITS in the header", where="calibration digest"
        )
    words = (
        _int_table(header, "gfopt_bias_counts_q")
        + _int_table(header, "gfopt_scale_correction_q")
        + [int(frac.group(1))]
    )
    h = 0xCBF29CE484222325
    for word in words:
        for byte in (word & 0xFFFFFFFF).to_bytes(4, "little"):
            h = ((h ^ byte) * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return f"{h:016x}"


#: Four ADXL345 chips: two I2C buses with two addresses each.
MAX_CHIPS_LPC1768 = 4


def _wire_bytes(payload: int) -> int:
    """A frame on the wire: type, seq, payload, CRC, one COBS byte, two delimiters."""
    return 3 + payload + 2 + 1 + 2


def sensor_mode_bits_per_sample(n_sensors: int) -> int:
    """UART bits (8N1) sensor mode sends per sample: a MEASURED and an ESTIMATE frame."""
    return 10 * (_wire_bytes(1 + 2 * n_sensors) + _wire_bytes(37))


def build_firmware(
    layout,
    target: str = "lpc1768",
    *,
    edge_m: float | None,
    sample_rate_hz: float = 100.0,
    baud: int = 115200,
    out_dir: str | os.PathLike[str] | None = None,
    chip_map=None,
    calibration=None,
) -> Build:
    """Build the firmware for `layout` on a cube of edge `edge_m` metres.

    Args:
        layout: the layout (normalised layouts need `edge_m`).
        target: one of :data:`TARGETS` (``lpc1768``, ``qemu``, ``host``, ...).
        edge_m: cube edge in metres, or None for a layout in physical units.
        sample_rate_hz: sample timer rate (Hz).
        baud: UART baud rate (8N1).
        out_dir: when given, the image files (``.elf``, ``.bin``, ``.map``,
            size report, header) are copied there, each atomically.
        chip_map: optional wiring, see :func:`gfopt.export.c_header.chip_channels`.
        calibration: optional :class:`gfopt.calibrate.Calibration` of the unit
            (the firmware then runs the as-built estimator on corrected readings,
            see :func:`gfopt.export.c_header.render_c_header`).

    Returns:
        The :class:`Build` (paths inside `out_dir` when it is given).
    """
    _check_baud(baud)
    header = render_c_header(
        layout,
        edge_m=edge_m,
        sample_rate_hz=sample_rate_hz,
        fixed_point=True,
        chip_map=chip_map,
        calibration=calibration,
    )
    _check_sensor_mode_fits(layout.n_sensors, sample_rate_hz, baud)
    if target == "lpc1768":
        _check_board_chips(layout, chip_map)
    # The receive buffer of the main loop holds this layout's signals only.
    defines = {"GFOPT_UART_BAUD": f"{baud}u", "GFOPT_APP_MAX_SENSORS": str(layout.n_sensors)}
    result = build(target, header, defines=defines)
    return result if out_dir is None else _copy_build(result, Path(out_dir))


def _check_baud(baud) -> None:
    if not isinstance(baud, int) or not 1200 <= baud <= 4_000_000:
        raise GfoptError(
            f"baud rate must be an integer from 1200 to 4000000, got {baud}", where="--baud"
        )


def _check_sensor_mode_fits(n_sensors: int, sample_rate_hz: float, baud: int) -> None:
    """Refuse a baud rate too slow for sensor mode's two frames per sample."""
    needed = sensor_mode_bits_per_sample(n_sensors) * sample_rate_hz
    if baud < needed:
        raise GfoptError(
            f"{baud} baud cannot carry sensor mode: {n_sensors} signals at "
            f"{sample_rate_hz:g} Hz need {math.ceil(needed)} baud (a MEASURED and an ESTIMATE "
            f"frame of {sensor_mode_bits_per_sample(n_sensors) // 10} bytes per sample, "
            "8N1)",
            where="--baud",
        )


def _check_board_chips(layout, chip_map) -> None:
    """Refuse a layout that needs more ADXL345 chips than the LPC1768 board wires."""
    from gfopt.export.c_header import chip_channels

    n_chips = max(ch.chip for ch in chip_channels(layout, chip_map)) + 1
    if n_chips > MAX_CHIPS_LPC1768:
        raise GfoptError(
            f"layout needs {n_chips} ADXL345 chips; the board wires at most "
            f"{MAX_CHIPS_LPC1768} (two I2C buses x addresses 0x53, 0x1D)",
            where=layout.name,
        )


def _copy_build(result: Build, out: Path) -> Build:
    """`result`'s image files and header copied into `out` (each atomically), as a Build there."""
    if out.exists() and not out.is_dir():
        raise GfoptError("exists and is not a directory", where=str(out))
    copies = {}
    for src in (
        result.program,
        result.binary,
        result.map_file,
        result.size_report,
        result.directory / "gfopt_layout.h",
    ):
        if src is not None:
            write_bytes_atomic(out / src.name, src.read_bytes())
            copies[src] = out / src.name
    if result.program.suffix == "":
        os.chmod(out / result.program.name, 0o755)

    def moved(p: Path | None) -> Path | None:
        return None if p is None else copies[p]

    return Build(
        result.target,
        out,
        moved(result.program),
        moved(result.binary),
        moved(result.map_file),
        moved(result.size_report),
        result.flash_bytes,
        result.ram_bytes,
    )
