"""Atomic output (gfopt._atomic): a write that fails midway leaves the old file and no temporary."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from gfopt._atomic import atomic_open, check_writable, write_bytes_atomic, write_text_atomic
from gfopt.errors import GfoptError

OLD = "the old content\n"


@pytest.fixture
def old_file(tmp_path: Path) -> Path:
    path = tmp_path / "out.json"
    path.write_text(OLD)
    return path


def _leftovers(directory: Path, keep: Path) -> list[Path]:
    return [p for p in directory.iterdir() if p != keep]


class SerialiserFailed(RuntimeError):
    pass


def test_a_writer_that_fails_midway_leaves_the_old_file(old_file):
    seen_partial = []
    with pytest.raises(SerialiserFailed):
        with atomic_open(old_file) as fh:
            fh.write('{"format": "gfopt-layout", "sensors": [')
            fh.flush()
            # Part of the new content is on disk, in the temporary beside the target.
            (tmp,) = _leftovers(old_file.parent, old_file)
            seen_partial.append(tmp.read_text())
            raise SerialiserFailed("value not serialisable")
    assert seen_partial == ['{"format": "gfopt-layout", "sensors": [']
    assert old_file.read_text() == OLD
    assert _leftovers(old_file.parent, old_file) == []


def test_the_kernel_refusing_a_write_midway_is_one_error_and_leaves_the_old_file(old_file):
    # A real failed write(2), no mock: the child may write at most 4096 bytes per file
    # (RLIMIT_FSIZE), so writing 1 MB fails with EFBIG after the first 4096 bytes.
    code = f"""
import resource, signal, sys
from gfopt._atomic import write_text_atomic
from gfopt.errors import GfoptError
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
resource.setrlimit(resource.RLIMIT_FSIZE, (4096, resource.getrlimit(resource.RLIMIT_FSIZE)[1]))
try:
    write_text_atomic({str(old_file)!r}, "x" * 1_000_000)
except GfoptError as exc:
    print(exc)
    sys.exit(2)
"""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stderr
    assert done.stdout.strip() == f"{old_file}: cannot write (File too large)"
    assert old_file.read_text() == OLD
    assert _leftovers(old_file.parent, old_file) == []


def test_a_complete_write_replaces_the_file_with_the_umask_mode(old_file):
    write_text_atomic(old_file, "new\n")
    assert old_file.read_text() == "new\n"
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(old_file.stat().st_mode) == 0o666 & ~mask
    write_bytes_atomic(old_file, b"\x00\x01")
    assert old_file.read_bytes() == b"\x00\x01"
    assert _leftovers(old_file.parent, old_file) == []


def test_missing_directories_are_created(tmp_path):
    target = tmp_path / "a" / "b" / "out.txt"
    write_text_atomic(target, "x")
    assert target.read_text() == "x"


@pytest.mark.parametrize(
    ("relative", "message"),
    [
        ("adir", "adir: is a directory; give a file name"),
        (
            "notes.txt/out.json",
            "notes.txt/out.json: cannot write: {tmp}/notes.txt is not a directory",
        ),
        ("notes.txt/deeper/out.json", "cannot write: {tmp}/notes.txt is not a directory"),
    ],
)
def test_paths_that_can_never_be_written_fail_before_any_write(tmp_path, relative, message):
    (tmp_path / "adir").mkdir()
    (tmp_path / "notes.txt").write_text("notes")
    expected = message.format(tmp=tmp_path)
    with pytest.raises(GfoptError) as info:
        check_writable(tmp_path / relative)
    assert str(info.value).endswith(expected)
    with pytest.raises(GfoptError) as info:
        write_text_atomic(tmp_path / relative, "x")
    assert str(info.value).endswith(expected)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["adir", "notes.txt"]
    assert (tmp_path / "notes.txt").read_text() == "notes"


def test_check_writable_names_the_option_it_is_given(tmp_path):
    with pytest.raises(GfoptError, match=r"^-o .*: is a directory"):
        check_writable(tmp_path, where=f"-o {tmp_path}")


#: Runs ``python ARGS...`` under a file-size limit: the limit is set in a small Python
#: process that then execs the command (limits and an ignored SIGXFSZ survive exec). A
#: preexec_fn would do the same in the forked child of this process, which holds JAX's
#: and the test runner's threads: forking those is what Python warns about.
_UNDER_FILE_SIZE_LIMIT = (
    "import os, resource, signal, sys\n"
    "signal.signal(signal.SIGXFSZ, signal.SIG_IGN)\n"
    "hard = resource.getrlimit(resource.RLIMIT_FSIZE)[1]\n"
    "resource.setrlimit(resource.RLIMIT_FSIZE, (int(sys.argv[1]), hard))\n"
    "os.execv(sys.executable, [sys.executable, *sys.argv[2:]])\n"
)


def _under_file_size_limit(limit: int, *args: str) -> list[str]:
    return [sys.executable, "-c", _UNDER_FILE_SIZE_LIMIT, str(limit), *args]


@pytest.mark.parametrize("name", ["out.json", "out.h"])
def test_gfopt_export_that_the_kernel_stops_midway_keeps_the_old_file(tmp_path, name):
    # The real command and writer: the layout file (~3.6 kB) and the C header (~4.4 kB) each
    # outgrow a 1 kB file-size limit part way through the write.
    old = tmp_path / name
    old.write_text(OLD)
    done = subprocess.run(
        _under_file_size_limit(
            1024, "-m", "gfopt", "export", "hm2017-proposed", "--edge", "0.05", "-o", str(old)
        ),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2, done.stderr
    assert done.stderr == f"gfopt: error: {old}: cannot write (File too large)\n"
    assert old.read_text() == OLD
    assert _leftovers(tmp_path, old) == []
