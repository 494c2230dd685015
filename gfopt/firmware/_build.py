"""Build driver: the generated header plus the shipped C sources, compiled for a target.

Targets:

* ``host``: the firmware as a POSIX program that serves a pseudo-terminal
  (``gcc``), the FIL harness's ``host`` board;
* ``qemu``: Cortex-M3 image for ``qemu-system-arm -M mps2-an385``
  (``arm-none-eabi-gcc``), the ``qemu`` board;
* ``lpc1768``: the real board's image, with ``.bin``, map, size report and the
  vector checksum (entry 7) patched;
* ``host-vectors``: a host program that runs the estimator over a file of
  readings (the unit test of the C core against the Python reference);
* ``host-lib``: the portable core and protocol as a shared library (tests
  call the C frame codec through ctypes);
* ``host-lpc-model``: the LPC1768 board layer, I2C and ADXL345 drivers and
  clock setup as a shared library built against a register-level model of
  the peripherals (``boards/model/``, ``GFOPT_MMIO_MODEL``), for host tests;
* ``qemu-bench``: the instruction-count benchmark image;
* ``fuzz``: the libFuzzer target for the frame decoder (``clang``).

Builds are cached by the hash of their inputs under ``$GFOPT_CACHE_DIR``
(default ``~/.cache/gfopt/firmware``); a build is made in a temporary
directory and renamed into place whole.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import shutil
import subprocess
import tempfile
from importlib import resources
from pathlib import Path

from gfopt.errors import GfoptError
from gfopt.firmware import checksum

__all__ = ["TARGETS", "Build", "build", "source_root", "cache_root", "require_tool"]

TARGETS = (
    "host",
    "qemu",
    "lpc1768",
    "host-vectors",
    "host-lib",
    "host-lpc-model",
    "qemu-bench",
    "fuzz",
)

_PORTABLE = ["src/gfopt_estimator.c", "src/gfopt_protocol.c"]
_FIRMWARE = _PORTABLE + ["src/gfopt_layout_config.c", "src/gfopt_app.c", "src/gfopt_main.c"]
_CORTEX_M = ["src/cortexm_startup.c", "src/cortexm_faults.c"]
_LPC1768 = [
    "boards/lpc1768/board_lpc1768.c",
    "boards/lpc1768/lpc1768_clock.c",
    "boards/lpc1768/lpc1768_i2c.c",
    "boards/lpc1768/lpc1768_time.c",
    "boards/lpc1768/lpc1768_baud.c",
    "src/adxl345.c",
    "src/gfopt_sensors.c",
    "src/gfopt_sensor_board.c",
]
_QEMU = ["boards/qemu/startup_mps2_an385.c"]
_SOURCES = {
    "host": _FIRMWARE + ["boards/host/board_host.c"],
    "qemu": _FIRMWARE
    + _CORTEX_M
    + _QEMU
    + [
        "src/adxl345.c",
        "src/gfopt_sensors.c",
        "src/gfopt_sensor_board.c",
        "boards/qemu/adxl345_sim.c",
        "boards/qemu/board_qemu.c",
    ],
    "lpc1768": _FIRMWARE + _CORTEX_M + ["boards/lpc1768/startup_lpc1768.c"] + _LPC1768,
    "host-lpc-model": _LPC1768
    + [
        "src/gfopt_app.c",
        "src/gfopt_estimator.c",
        "src/gfopt_protocol.c",
        "src/gfopt_layout_config.c",
        "boards/model/lpc17xx_model.c",
    ],
    "host-vectors": [
        "src/gfopt_estimator.c",
        "src/gfopt_layout_config.c",
        "boards/host/vector_runner.c",
    ],
    "host-lib": _PORTABLE + ["boards/lpc1768/lpc1768_baud.c"],
    "qemu-bench": ["src/gfopt_estimator.c", "src/gfopt_layout_config.c"]
    + _CORTEX_M
    + _QEMU
    + ["bench/bench_update.c"],
    "fuzz": ["src/gfopt_protocol.c", "fuzz/fuzz_decoder.c"],
}
#: The board directory on the include path (its regs/ headers come with it).
_BOARD_DIR = {
    "host": "boards/host",
    "host-vectors": "boards/host",
    "qemu": "boards/qemu",
    "qemu-bench": "boards/qemu",
    "lpc1768": "boards/lpc1768",
    "host-lpc-model": "boards/lpc1768",
    "host-lib": "boards/lpc1768",
    "fuzz": "fuzz",
}
_LINKER = {"qemu": "boards/qemu", "qemu-bench": "boards/qemu", "lpc1768": "boards/lpc1768"}
_SCRIPT = {"qemu": "mps2_an385.ld", "qemu-bench": "mps2_an385.ld", "lpc1768": "lpc1768.ld"}
_WARN = ["-std=c99", "-Wall", "-Wextra", "-Werror"]
_ARM = [
    "-mcpu=cortex-m3",
    "-mthumb",
    "-O2",
    "-ffunction-sections",
    "-fdata-sections",
    "-nostartfiles",
    "--specs=nano.specs",
    "-Wl,--gc-sections",
]
#: The estimator's update is the hot path: on the Cortex-M3 it is built at -O3 (fewer
#: instructions per update, benchmarks/bench_firmware.py), everything else at -O2 (smaller).
_HOT = "src/gfopt_estimator.c"
_HOT_OPT = "-O3"
#: A header made with a calibration says so; the core then needs GFOPT_CALIBRATED.
_CALIBRATED_HEADER = "\n#define GFOPT_HAVE_CALIBRATION 1\n"
_INSTALL_HINT = "install it with .ci/install-firmware-deps.sh (Debian: {pkg})"
#: The Debian package that provides each tool the builds and the board runners need.
#: ``libfuzzer`` is clang's libFuzzer runtime, which Debian ships apart from clang
#: (``libclang-rt-dev`` tracks the default clang, as the ``clang`` package does).
TOOL_PACKAGES = {
    "gcc": "gcc",
    "arm-none-eabi-gcc": "gcc-arm-none-eabi",
    "arm-none-eabi-objcopy": "binutils-arm-none-eabi",
    "arm-none-eabi-size": "binutils-arm-none-eabi",
    "clang": "clang",
    "libfuzzer": "libclang-rt-dev",
    "qemu-system-arm": "qemu-system-arm",
}


@dataclasses.dataclass(frozen=True)
class Build:
    """A finished build: its directory and main artefacts (paths may be None)."""

    target: str
    directory: Path
    program: Path
    binary: Path | None = None
    map_file: Path | None = None
    size_report: Path | None = None
    flash_bytes: int | None = None
    ram_bytes: int | None = None


def source_root() -> Path:
    """Directory of the shipped C sources (package data)."""
    return Path(str(resources.files("gfopt").joinpath("firmware")))


def cache_root() -> Path:
    env = os.environ.get("GFOPT_CACHE_DIR")
    base = Path(env) if env else Path.home() / ".cache" / "gfopt"
    return base / "firmware"


def find_tool(name: str) -> str | None:
    """Absolute path of tool `name` (a program, or ``libfuzzer``: clang's runtime archive)."""
    if name != "libfuzzer":
        return shutil.which(name)
    clang = shutil.which("clang")
    if clang is None:
        return None
    proc = subprocess.run([clang, "--print-runtime-dir"], capture_output=True, text=True)
    runtime_dir = Path(proc.stdout.strip()) if proc.returncode == 0 else None
    if runtime_dir is None or not runtime_dir.is_dir():
        return None
    # clang <= 15 names it libclang_rt.fuzzer-ARCH.a, later ones libclang_rt.fuzzer.a in a
    # per-target directory: either lies in the directory clang itself reports.
    found = sorted(runtime_dir.glob("libclang_rt.fuzzer*.a"))
    return str(found[0]) if found else None


def require_tool(name: str) -> str:
    """Absolute path of tool `name`, or a GfoptError saying which package provides it."""
    path = find_tool(name)
    if path is None:
        hint = _INSTALL_HINT.format(pkg=TOOL_PACKAGES.get(name, name))
        raise GfoptError(f"{name} not found; {hint}", where="firmware")
    return path


def _run(cmd: list[str], cwd: Path) -> str:
    proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    if proc.returncode != 0:
        detail = (proc.stderr or proc.stdout).strip().splitlines()
        first = detail[0] if detail else f"exit status {proc.returncode}"
        raise GfoptError(f"{Path(cmd[0]).name} failed: {first}", where="firmware build")
    return proc.stdout


def _key(target: str, header: str, defines: dict[str, str]) -> str:
    h = hashlib.sha256()
    h.update(target.encode())
    h.update(header.encode())
    h.update(repr(sorted(defines.items())).encode())
    h.update(repr((_WARN, _ARM, _HOT, _HOT_OPT)).encode())  # new flags, new build
    root = source_root()
    for rel in sorted(set(_SOURCES[target]) | {"src/cortexm_sections.ld"}):
        h.update(rel.encode())
        h.update((root / rel).read_bytes())
    for path in sorted((root / "src").glob("*.h")) + sorted((root / "boards").rglob("*.[hl]*")):
        h.update(path.read_bytes())
    return h.hexdigest()[:20]


def _compile(target: str, work: Path, defines: dict[str, str]) -> Build:
    root = source_root()
    srcs = [str(root / rel) for rel in _SOURCES[target]]
    incs = ["-I", str(work), "-I", str(root / "src")]
    incs += ["-I", str(root / _BOARD_DIR[target])]
    dflags = [f"-D{k}={v}" for k, v in sorted(defines.items())]
    name = f"gfopt-{target}"
    if target in ("host", "host-vectors"):
        out = work / name
        _run(
            [require_tool("gcc"), *_WARN, "-O2", *incs, *dflags, *srcs, "-o", str(out), "-lm"], work
        )
        return Build(target, work, out)
    if target in ("host-lib", "host-lpc-model"):
        out = work / f"lib{name}.so"
        model = ["-DGFOPT_MMIO_MODEL"] if target == "host-lpc-model" else []
        _run(
            [
                require_tool("gcc"),
                *_WARN,
                "-O2",
                "-shared",
                "-fPIC",
                *model,
                *incs,
                *dflags,
                *srcs,
                "-o",
                str(out),
            ],
            work,
        )
        return Build(target, work, out)
    if target == "fuzz":
        out = work / name
        require_tool("libfuzzer")
        _run(
            [
                require_tool("clang"),
                *_WARN,
                "-g",
                "-O1",
                "-fsanitize=fuzzer,address,undefined",
                "-fno-sanitize-recover=all",
                *incs,
                *dflags,
                *srcs,
                "-o",
                str(out),
            ],
            work,
        )
        return Build(target, work, out)
    elf = work / f"{name}.elf"
    map_file = work / f"{name}.map"
    cc = require_tool("arm-none-eabi-gcc")
    if _HOT in _SOURCES[target]:
        hot = work / "gfopt_estimator.o"
        _run(
            [cc, *_WARN, *_ARM, _HOT_OPT, *incs, *dflags, "-c", str(root / _HOT), "-o", str(hot)],
            work,
        )
        srcs = [str(hot) if src == str(root / _HOT) else src for src in srcs]
    _run(
        [
            cc,
            *_WARN,
            *_ARM,
            *incs,
            *dflags,
            *srcs,
            "-L",
            str(root / "src"),
            "-L",
            str(root / _LINKER[target]),
            "-T",
            _SCRIPT[target],
            f"-Wl,-Map={map_file}",
            "-o",
            str(elf),
            "-lc",
            "-lgcc",
        ],
        work,
    )
    if target != "lpc1768":
        return Build(target, work, elf, map_file=map_file)
    binary = work / f"{name}.bin"
    _run([require_tool("arm-none-eabi-objcopy"), "-O", "binary", str(elf), str(binary)], work)
    patched_bin = checksum.patch_bin(binary.read_bytes())
    binary.write_bytes(patched_bin)
    elf.write_bytes(checksum.patch_elf(elf.read_bytes()))
    if not (checksum.verify_bin(patched_bin) and checksum.verify_elf(elf.read_bytes())):
        raise GfoptError("vector checksum did not verify after patching", where="firmware build")
    text, data, bss = _berkeley_size(elf, work)
    flash, ram = text + data, data + bss
    word7 = int.from_bytes(patched_bin[28:32], "little")
    report = work / f"{name}-size.txt"
    report.write_text(
        f"image            {elf.name}\n"
        f"flash used       {flash} bytes of 524288 ({100 * flash / 524288:.2f} %)"
        f"  [text {text} + data {data}]\n"
        f"RAM used         {ram} bytes of 32768 ({100 * ram / 32768:.2f} %)"
        f"  [data {data} + bss {bss}; stack grows down from 0x10008000]\n"
        f"vector checksum  word 7 = 0x{word7:08x} (words 0-7 sum to 0: verified in .bin and .elf)\n"
        f"map              {map_file.name}\n"
    )
    return Build(target, work, elf, binary, map_file, report, flash, ram)


def _berkeley_size(elf: Path, cwd: Path) -> tuple[int, int, int]:
    out = _run([require_tool("arm-none-eabi-size"), "-B", str(elf)], cwd).splitlines()
    text, data, bss = (int(v) for v in out[1].split()[:3])
    return text, data, bss


def build(
    target: str, header: str, *, defines: dict[str, str] | None = None, cache: bool = True
) -> Build:
    """Compile `target` with `header` as ``gfopt_layout.h``; return the (cached) build.

    Raises:
        GfoptError: unknown target, missing tool, or a compiler error.
    """
    if target not in TARGETS:
        raise GfoptError(
            f"unknown target {target!r} (known: {', '.join(TARGETS)})", where="--target"
        )
    defines = dict(defines or {})
    if _CALIBRATED_HEADER in header:  # the core compiles its corrections in
        defines["GFOPT_CALIBRATED"] = "1"
    final = cache_root() / f"{target}-{_key(target, header, defines)}"
    if cache and (final / ".complete").exists():
        return _load(target, final)
    cache_root().mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=f".{target}-", dir=cache_root()))
    try:
        (work / "gfopt_layout.h").write_text(header)
        result = _compile(target, work, defines)
        (work / ".complete").write_text("")
        if not cache:
            return result
        try:
            os.replace(work, final)
        except OSError:  # another process finished the same build first
            shutil.rmtree(work, ignore_errors=True)
        return _load(target, final)
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        raise


def _load(target: str, directory: Path) -> Build:
    name = f"gfopt-{target}"
    if target in ("host", "host-vectors", "fuzz"):
        return Build(target, directory, directory / name)
    if target in ("host-lib", "host-lpc-model"):
        return Build(target, directory, directory / f"lib{name}.so")
    elf = directory / f"{name}.elf"
    map_file = directory / f"{name}.map"
    if target != "lpc1768":
        return Build(target, directory, elf, map_file=map_file)
    text, data, bss = _berkeley_size(elf, directory)
    return Build(
        target,
        directory,
        elf,
        directory / f"{name}.bin",
        map_file,
        directory / f"{name}-size.txt",
        text + data,
        data + bss,
    )
