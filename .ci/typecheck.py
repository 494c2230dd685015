#!/usr/bin/env python3
"""mypy on gfopt/ against a baseline of known errors that may only shrink.

The baseline (.ci/mypy-baseline.txt) counts mypy's errors per file and error code
(not per line, so that edits above an error do not move it).  The check fails
when any file has more errors of a code than the baseline allows, or an error of
a new code; it says so when the baseline can shrink.

    python .ci/typecheck.py            # the check (CI)
    python .ci/typecheck.py --update   # rewrite the baseline; refused if it would grow
"""

from __future__ import annotations

import collections
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BASELINE = ROOT / ".ci" / "mypy-baseline.txt"
ERROR = re.compile(r"^(?P<path>[^:]+):\d+(?::\d+)?: error: .*\[(?P<code>[a-z0-9-]+)\]$")


def counts(output: str) -> collections.Counter[tuple[str, str]]:
    found: collections.Counter[tuple[str, str]] = collections.Counter()
    for line in output.splitlines():
        match = ERROR.match(line.strip())
        if match:
            found[(match["path"], match["code"])] += 1
    return found


def read_baseline(path: Path = BASELINE) -> collections.Counter[tuple[str, str]]:
    found: collections.Counter[tuple[str, str]] = collections.Counter()
    for line in path.read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            n, file, code = line.split()
            found[(file, code)] = int(n)
    return found


def write_baseline(found: collections.Counter[tuple[str, str]], path: Path = BASELINE) -> None:
    lines = [
        "# mypy errors allowed per file and code (count path code); may only shrink:",
        "# python .ci/typecheck.py --update after fixing some.",
    ]
    lines += [f"{n} {file} {code}" for (file, code), n in sorted(found.items())]
    path.write_text("\n".join(lines) + "\n")


def grown(now, allowed) -> list[str]:
    return [
        f"{file}: {n} [{code}] errors, the baseline allows {allowed.get((file, code), 0)}"
        for (file, code), n in sorted(now.items())
        if n > allowed.get((file, code), 0)
    ]


def main(argv: list[str]) -> int:
    done = subprocess.run(
        [sys.executable, "-m", "mypy", "--no-error-summary"],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    if done.returncode not in (0, 1) or "error:" in done.stderr:
        print(done.stdout + done.stderr, file=sys.stderr)
        print(".ci/typecheck.py: mypy did not run", file=sys.stderr)
        return 2
    now = counts(done.stdout)
    allowed = read_baseline() if BASELINE.exists() else collections.Counter()
    worse = grown(now, allowed)
    if "--update" in argv:
        if worse and BASELINE.exists():
            print("\n".join(worse), file=sys.stderr)
            print(".ci/typecheck.py: the baseline may only shrink; fix these", file=sys.stderr)
            return 1
        write_baseline(now)
        print(f".ci/typecheck.py: baseline written, {sum(now.values())} errors")
        return 0
    if worse:
        print(
            "\n".join(
                line
                for line in done.stdout.splitlines()
                if ERROR.match(line.strip())
                and any(line.startswith(w.split(":")[0] + ":") for w in worse)
            ),
            file=sys.stderr,
        )
        print("\n".join(worse), file=sys.stderr)
        print(f".ci/typecheck.py: {len(worse)} file/code pairs above the baseline", file=sys.stderr)
        return 1
    total, base = sum(now.values()), sum(allowed.values())
    print(
        f".ci/typecheck.py: {total} mypy errors, baseline {base}"
        + (" (it can shrink: run python .ci/typecheck.py --update)" if total < base else "")
    )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
