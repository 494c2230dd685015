"""Under CI=true a missing firmware tool fails the run and names its package; elsewhere it skips."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

TESTS = Path(__file__).parent


def _run_without_tools(tmp_path: Path, ci: str) -> subprocess.CompletedProcess[str]:
    empty = tmp_path / "bin"  # a PATH on which no compiler or emulator is found
    empty.mkdir()
    env = {**os.environ, "PATH": str(empty), "CI": ci}
    return subprocess.run(
        [
            sys.executable,
            "-m",
            "pytest",
            "-q",
            "-p",
            "no:xdist",
            "-p",
            "no:cacheprovider",
            "-rs",
            f"{TESTS / 'test_firmware_protocol.py'}::test_fuzz_target_runs",
        ],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=120,
    )


@pytest.mark.parametrize("ci", ["true", ""])
def test_missing_tool_fails_in_ci_and_skips_elsewhere(tmp_path, ci):
    proc = _run_without_tools(tmp_path, ci)
    out = proc.stdout + proc.stderr
    assert "install the Debian package(s)" in out and "gcc" in out, out[-2000:]
    if ci:
        assert proc.returncode == 1 and "1 error" in out and "skipped" not in out, out[-2000:]
    else:
        assert proc.returncode == 0 and "1 skipped" in out, out[-2000:]
