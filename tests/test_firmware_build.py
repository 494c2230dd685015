"""The LPC1768 image: files, vector checksum, memory map, handlers; the build CLI."""

from __future__ import annotations

import struct
import subprocess

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from gfopt import Layout
from gfopt.catalogue import load
from gfopt.errors import GfoptError
from gfopt.firmware import build_firmware, patch_bin, patch_elf, verify_bin, verify_elf

from helpers import run_cli

pytestmark = pytest.mark.requires("arm-none-eabi-gcc")

FLASH, RAM_START, RAM_SIZE = 512 * 1024, 0x1000_0000, 32 * 1024


@pytest.fixture(scope="module")
def image(tmp_path_factory):
    out = tmp_path_factory.mktemp("lpc1768")
    return build_firmware(load("hm2017-proposed"), "lpc1768", edge_m=0.05, out_dir=out)


def _symbols(elf) -> dict[str, int]:
    out = subprocess.run(
        ["arm-none-eabi-nm", str(elf)], capture_output=True, text=True, check=True
    ).stdout
    return {
        parts[2]: int(parts[0], 16) for parts in map(str.split, out.splitlines()) if len(parts) == 3
    }


def test_image_files_and_checksum(image):
    names = sorted(p.name for p in image.directory.iterdir())
    assert names == [
        "gfopt-lpc1768-size.txt",
        "gfopt-lpc1768.bin",
        "gfopt-lpc1768.elf",
        "gfopt-lpc1768.map",
        "gfopt_layout.h",
    ]
    binary = image.binary.read_bytes()
    words = struct.unpack_from("<8I", binary)
    assert sum(words) % 2**32 == 0
    assert words[7] != 0
    assert verify_bin(binary) and verify_elf(image.program.read_bytes())
    # objcopy of the patched ELF gives the patched .bin: both carry the checksum.
    again = image.directory / "again.bin"
    subprocess.run(
        ["arm-none-eabi-objcopy", "-O", "binary", str(image.program), str(again)], check=True
    )
    assert again.read_bytes() == binary
    again.unlink()
    # Initial stack at the top of the 32 KB SRAM, reset handler in Thumb state.
    sym = _symbols(image.program)
    assert words[0] == RAM_START + RAM_SIZE
    assert words[1] == sym["Reset_Handler"] | 1
    # No code read protection word by accident.
    assert struct.unpack_from("<I", binary, 0x2FC)[0] == 0xFFFFFFFF


def test_memory_map_and_handlers(image):
    sym = _symbols(image.program)
    assert sym["_sdata"] >= RAM_START and sym["_ebss"] <= RAM_START + RAM_SIZE
    assert sym["_estack"] == RAM_START + RAM_SIZE
    assert image.flash_bytes < FLASH and image.binary.stat().st_size <= FLASH
    assert 0 < image.ram_bytes < RAM_SIZE
    # The interrupt handlers the board uses are real, not the default alias.
    vectors = struct.unpack_from("<51I", image.binary.read_bytes())
    assert vectors[16 + 1] == sym["TIMER0_IRQHandler"] | 1
    assert vectors[16 + 5] == sym["UART0_IRQHandler"] | 1
    assert sym["TIMER0_IRQHandler"] != sym["Default_Handler"]
    for name in (
        "SystemInit",
        "adxl345_init",
        "lpc_i2c_read_regs",
        "gfopt_estimator_update_counts",
    ):
        assert name in sym
    report = image.size_report.read_text()
    assert f"flash used       {image.flash_bytes} bytes of 524288" in report
    assert "verified" in report
    assert "gfopt_estimator_update_counts" in image.map_file.read_text()


def test_pll_and_uart_constants_in_code(image):
    """PLL0CFG gets M-1 = 99, N-1 = 5: the constant 0x00050063 is in the image."""
    binary = image.binary.read_bytes()
    assert struct.pack("<I", (100 - 1) | ((6 - 1) << 16)) in binary


@given(st.lists(st.integers(0, 2**32 - 1), min_size=8, max_size=8), st.binary(max_size=64))
def test_patch_bin_makes_words_sum_to_zero(words, tail):
    image = struct.pack("<8I", *words) + tail
    patched = patch_bin(image)
    assert verify_bin(patched)
    assert patched[:28] == image[:28] and patched[32:] == image[32:]
    assert patch_bin(patched) == patched


def test_patch_rejects_short_or_foreign_files():
    with pytest.raises(GfoptError, match="shorter than a vector table"):
        patch_bin(b"\x00" * 16)
    with pytest.raises(GfoptError, match="ELF"):
        patch_elf(b"not an elf file at all, definitely not" * 2)


def test_too_many_chips_for_the_board():
    rng = np.random.default_rng(0)
    n = 15  # single-axis: five chips' worth of channels
    layout = Layout(
        ids=tuple(f"a{i + 1}" for i in range(n)),
        positions=rng.uniform(-1, 1, (n, 3)),
        directions=rng.normal(size=(n, 3)),
        cube_edge=2.0,
        name="fifteen",
    )
    with pytest.raises(GfoptError, match="5 ADXL345 chips"):
        build_firmware(layout, "lpc1768", edge_m=0.05)


def test_firmware_cli(tmp_path):
    out = tmp_path / "fw"
    proc = run_cli(
        "firmware",
        "hm2017-a3",
        "--target",
        "lpc1768",
        "--edge",
        "0.04",
        "--baud",
        "230400",
        "-o",
        out,
    )
    assert proc.returncode == 0, proc.stderr
    assert "flash used" in proc.stdout
    assert verify_bin((out / "gfopt-lpc1768.bin").read_bytes())
    bad = run_cli("firmware", "hm2017-a3", "-o", tmp_path / "none")
    assert bad.returncode == 2
    assert bad.stderr.count("\n") == 1 and "normalised" in bad.stderr
    assert not (tmp_path / "none").exists()
    bad = run_cli("firmware", "hm2017-a3", "--edge", "0.05", "--baud", "7", "-o", tmp_path / "x")
    assert bad.returncode == 2 and "--baud" in bad.stderr


def test_too_slow_baud_is_refused_at_build_time():
    """Sensor mode sends 78 B per sample for N = 12: 9600 baud cannot carry 100 Hz."""
    from gfopt.firmware import build, sensor_mode_bits_per_sample
    from gfopt.export.c_header import render_c_header

    assert sensor_mode_bits_per_sample(12) == 10 * (33 + 45)
    with pytest.raises(GfoptError, match="need 78000 baud") as err:
        build_firmware(load("hm2017-proposed"), "lpc1768", edge_m=0.05, baud=9600)
    assert err.value.where == "--baud"
    build_firmware(load("hm2017-proposed"), "lpc1768", edge_m=0.05, baud=78000)
    # The C build refuses it too, without the Python check.
    header = render_c_header(load("hm2017-proposed"), edge_m=0.05, fixed_point=True)
    with pytest.raises(GfoptError, match="gfopt_baud_carries_the_sample_rate"):
        build("lpc1768", header, defines={"GFOPT_UART_BAUD": "9600u"})


def test_fault_handlers_are_distinct_and_record_before_reset(image):
    sym = _symbols(image.program)
    vectors = struct.unpack_from("<16I", image.binary.read_bytes())
    handlers = {
        name: sym[name] | 1
        for name in (
            "NMI_Handler",
            "HardFault_Handler",
            "MemManage_Handler",
            "BusFault_Handler",
            "UsageFault_Handler",
        )
    }
    assert list(vectors[2:7]) == list(handlers.values())
    assert len(set(handlers.values()) | {sym["Default_Handler"] | 1}) == 6
    assert "cortexm_fault" in sym and "cortexm_take_fault_record" in sym
    # The record lives in .noinit, which the reset code neither loads nor zeroes.
    assert sym["fault_record"] >= sym["_ebss"]


def test_register_definitions_once_and_no_function_bodies_in_headers():
    import re

    from gfopt.firmware import source_root

    root = source_root()
    sources = sorted(root.rglob("*.[ch]"))
    defines: dict[str, list[str]] = {}
    for path in sources:
        for name in re.findall(r"^#define\s+(\w+)", path.read_text(), flags=re.M):
            defines.setdefault(name, []).append(str(path.relative_to(root)))
    for name in ("PINSEL0", "SC_PCONP", "SC_PLL0CON", "I2C_SI", "NVIC_ISER0", "U0LCR"):
        assert len(defines.get(name, [])) == 1, (name, defines.get(name))
    for path in sources:
        if path.suffix == ".h":
            text = re.sub(r"/\*.*?\*/", "", path.read_text(), flags=re.S)
            assert not re.search(r"\)\s*\{", text), f"function body in {path.name}"
    # Board code writes registers with named fields, never bare numbers.
    for path in (root / "boards" / "lpc1768").glob("*.c"):
        for args in re.findall(r"MMIO_(?:WRITE|SET|CLEAR|FIELD)\(([^;]*)\);", path.read_text()):
            assert not re.search(r"\b0x[0-9A-Fa-f]+|\b[2-9]u?\b|\b\d{2,}u?\b", args), (
                path.name,
                args,
            )
