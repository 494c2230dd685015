"""Provenance of a result folder: what made it, from which code and inputs.

A :class:`Recorder` watches a run (a study, a benchmark) from :func:`start` to
:meth:`Recorder.write`.  It notes every file the run opens for reading inside
the repository (through Python's audit hooks, so nothing in the study has to
list its inputs) and, when it writes ``provenance.json``, every gfopt and
study module the run has imported.  The file holds:

``format`` / ``version``
    ``"gfopt-provenance"``, 1.
``gfopt_version``, ``python``, ``packages``
    versions of gfopt, Python and every installed distribution (normalised
    names), compared by :func:`staleness` with the lock file.
``lock``
    the lock file of exact versions (``requirements.lock`` at the root) and its
    hash, or ``None`` when the root has none.
``git``
    ``commit`` (the checked-out commit) and ``dirty`` (tracked files outside
    ``results/`` differ from it), with the ``dirty_paths``.
``command``, ``argv``, ``seeds``
    the command line that made the folder, and the seeds it used.
``started_utc``, ``wall_s``
    when it ran and how long it took.
``code``
    path -> hash of each Python module the run imported from gfopt or the
    repository, of each Python file it read (a script loaded by path, through
    its cached byte code too), and of the data files shipped in those packages.  Comments,
    blank lines and trailing spaces do not count: an edit that only touches
    them leaves the result current.
``inputs``
    path -> hash of each other repository file the run read, and of each
    folder it listed (the hash of the sorted names).
``outputs``
    path -> hash of each file of the result folder (``provenance.json`` aside).

:func:`staleness` compares a folder's provenance with the files as they are
now and with the lock file; :func:`summary` puts its findings on one line.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import io
import json
import os
import re
import subprocess
import sys
import time
import tokenize
from collections.abc import Iterable
from importlib import metadata
from pathlib import Path
from typing import Any

from gfopt._atomic import write_text_atomic
from gfopt.errors import GfoptError

__all__ = [
    "FILE_NAME",
    "PACKAGES",
    "Recorder",
    "LOCK_FILE",
    "check_environment",
    "code_hash",
    "environment_differences",
    "file_hash",
    "find_root",
    "installed_versions",
    "read_lock",
    "read_provenance",
    "staleness",
    "start",
    "summary",
]

FILE_NAME = "provenance.json"
#: The lock file of exact package versions, at the repository root.
LOCK_FILE = "requirements.lock"
FORMAT_NAME = "gfopt-provenance"
#: Distributions whose versions every provenance records (those installed).
PACKAGES = (
    "numpy",
    "scipy",
    "jax",
    "jaxlib",
    "optimistix",
    "equinox",
    "cvxpy",
    "clarabel",
    "sympy",
    "matplotlib",
    "pandas",
)
_GFOPT_DIR = Path(__file__).resolve().parents[1]
#: Paths under these top-level names are never inputs (tool state, caches, environments).
_IGNORED_TOP = {".git", ".venv", "venv", ".hypothesis", ".pytest_cache", ".ruff_cache", "build"}


def find_root(start_dir: str | os.PathLike[str] | None = None) -> Path:
    """The repository root: the nearest folder at or above `start_dir` (default: the
    working directory) that holds ``studies/``; else the folder above the gfopt package."""
    here = Path(start_dir or os.getcwd()).resolve()
    for folder in (here, *here.parents):
        if (folder / "studies").is_dir():
            return folder
    return _GFOPT_DIR.parent


def file_hash(path: Path) -> str:
    """``sha256:`` and the hex digest of the file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return "sha256:" + digest.hexdigest()


def _strip_comments(source: bytes) -> bytes:
    """Python source without comments, blank lines and trailing spaces."""
    try:
        tokens = list(tokenize.tokenize(io.BytesIO(source).readline))
    except (tokenize.TokenError, SyntaxError):
        return source
    lines = source.decode("utf-8", errors="replace").splitlines()
    for tok in reversed(tokens):
        if tok.type == tokenize.COMMENT:
            row, col = tok.start
            line = lines[row - 1]
            lines[row - 1] = line[:col] + line[tok.end[1] :]
    kept = [line.rstrip() for line in lines if line.strip()]
    return ("\n".join(kept) + "\n").encode()


def code_hash(path: Path) -> str:
    """Hash of a code file: for Python, of its text without comments and blank lines."""
    if path.suffix != ".py":
        return file_hash(path)
    return "sha256:" + hashlib.sha256(_strip_comments(path.read_bytes())).hexdigest()


def _listing_hash(folder: Path) -> str:
    names = sorted(p.name for p in folder.iterdir() if not p.name.startswith("."))
    return "sha256:" + hashlib.sha256("\n".join(names).encode()).hexdigest()


def _key(path: Path, root: Path) -> str | None:
    """How a file is named in a provenance: relative to the root, or ``gfopt/...``."""
    path = path.resolve()
    for base, prefix in ((_GFOPT_DIR, "gfopt/"), (root, "")):
        try:
            rel = path.relative_to(base)
        except ValueError:
            continue
        return prefix + rel.as_posix() if rel.parts else None
    return None


def _resolve_key(key: str, root: Path) -> Path:
    if key.startswith("gfopt/"):
        return _GFOPT_DIR / key[len("gfopt/") :]
    return root / key


def _git(root: Path, *args: str) -> str | None:
    try:
        done = subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return done.stdout if done.returncode == 0 else None


def git_state(root: Path) -> dict[str, Any]:
    """The checked-out commit and whether tracked files outside ``results/`` differ from it."""
    commit = _git(root, "rev-parse", "HEAD")
    status = _git(root, "status", "--porcelain", "--untracked-files=no")
    dirty_paths = []
    for line in (status or "").splitlines():
        path = line[3:].split(" -> ")[-1].strip('"')
        if not path.startswith("results/"):
            dirty_paths.append(path)
    return {
        "commit": commit.strip() if commit else None,
        "dirty": bool(dirty_paths) if status is not None else None,
        "dirty_paths": dirty_paths,
    }


def normalise(name: str) -> str:
    """A distribution name as PEP 503 compares it (``Jinja2`` -> ``jinja2``, ``a_b`` -> ``a-b``)."""
    return re.sub(r"[-_.]+", "-", name).lower()


def installed_versions() -> dict[str, str]:
    """Every distribution installed in this environment: normalised name -> version."""
    out = {}
    for dist in metadata.distributions():
        name = dist.metadata.get("Name") if dist.metadata else None
        if name:
            out.setdefault(normalise(name), dist.version)
    return dict(sorted(out.items()))


def package_versions() -> dict[str, str]:
    """What a provenance records: every installed distribution (gfopt itself aside)."""
    return {k: v for k, v in installed_versions().items() if k != "gfopt"}


_LOCK_LINE = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)(\[[^\]]*\])?==([^\s;\\]+)")


def read_lock(root: Path) -> dict[str, str] | None:
    """The lock file's ``name==version`` pins (normalised names), or ``None`` without one.

    Raises:
        GfoptError: the file exists but pins nothing.
    """
    path = Path(root) / LOCK_FILE
    if not path.is_file():
        return None
    pins = {}
    for line in path.read_text(encoding="utf-8").splitlines():
        match = _LOCK_LINE.match(line.strip())
        if match:
            pins[normalise(match.group(1))] = match.group(3)
    if not pins:
        raise GfoptError("pins no package (expected lines NAME==VERSION)", where=str(path))
    return pins


def environment_differences(recorded: dict[str, str], lock: dict[str, str]) -> list[str]:
    """One phrase per locked package whose `recorded` version differs from the lock's."""
    have = {normalise(k): v for k, v in (recorded or {}).items()}
    out = []
    for name, version in sorted(lock.items()):
        if name not in have:
            out.append(f"{name} not recorded (locked {version})")
        elif have[name] != version:
            out.append(f"{name} {have[name]} (locked {version})")
    return out


def check_environment(root: Path) -> None:
    """Refuse to run in an environment other than the lock's (a one-line GfoptError)."""
    lock = read_lock(root)
    where = str(Path(root) / LOCK_FILE)
    if lock is None:
        raise GfoptError(
            "missing: results must be made in the locked environment (see README, Set-up)",
            where=where,
        )
    diff = environment_differences(installed_versions(), lock)
    if diff:
        raise GfoptError(
            f"this environment differs from the lock in {len(diff)} packages "
            f"({', '.join(diff[:3])}{', ...' if len(diff) > 3 else ''}); install "
            "it with the README's test command",
            where=where,
        )


class Recorder:
    """Watches one run; :meth:`write` puts its ``provenance.json`` in the result folder."""

    _active: Recorder | None = None
    _hook_installed = False

    def __init__(self, *, root: Path, command: str, argv: list[str]) -> None:
        self.root = root
        self.command = command
        self.argv = argv
        self.started = time.time()
        self.read: set[Path] = set()
        self.listed: set[Path] = set()
        self.extra_code: set[Path] = set()
        self.code_read: set[Path] = set()
        self.written: list[Path] = []
        self.study: str | None = None

    # -- watching ------------------------------------------------------------------
    @classmethod
    def _install_hook(cls) -> None:
        if cls._hook_installed:
            return
        cls._hook_installed = True
        sys.addaudithook(cls._audit)

    @classmethod
    def _audit(cls, event: str, args: tuple) -> None:
        rec = cls._active
        if rec is None:
            return
        if event == "open":
            path, mode, flags = (tuple(args) + (None, None, None))[:3]
            if not isinstance(path, (str, bytes, os.PathLike)) or isinstance(path, int):
                return
            if isinstance(mode, str) and any(c in mode for c in "wax+"):
                return
            if isinstance(flags, int) and flags & (os.O_WRONLY | os.O_RDWR | os.O_CREAT):
                return
            file = Path(os.fsdecode(path)).absolute()
            if file.suffix in (".py", ".pyc"):
                rec.code_read.add(file)
            else:
                rec.read.add(file)
        elif event == "os.scandir" or event == "os.listdir":
            path = args[0] if args else None
            if isinstance(path, (str, bytes, os.PathLike)) and not isinstance(path, int):
                rec.listed.add(Path(os.fsdecode(path) or ".").absolute())

    def uses_code(self, *paths: str | os.PathLike[str]) -> None:
        """Count `paths` as code the run uses (e.g. a script run in a subprocess)."""
        self.extra_code.update(Path(p).resolve() for p in paths)

    def uses_inputs(self, *paths: str | os.PathLike[str]) -> None:
        """Count `paths` as inputs (files read by a subprocess the hooks cannot see)."""
        self.read.update(Path(p).resolve() for p in paths)

    # -- collecting ----------------------------------------------------------------
    def _code(self) -> dict[str, str]:
        files: set[Path] = set(self.extra_code)
        packages: set[Path] = set()
        for name, module in list(sys.modules.items()):
            file = getattr(module, "__file__", None)
            if not file or name.startswith(("gfopt.cli", "gfopt.study")):
                continue
            path = Path(file).resolve()
            if path.suffix != ".py" or _key(path, self.root) is None:
                continue
            if _inside(path, self.root / ".venv"):
                continue
            files.add(path)
            if path.name == "__init__.py":
                packages.add(path.parent)
        for read in self.code_read:
            path = _source_of(read)
            if path is None or _inside(path, self.root / ".venv"):
                continue
            key = _key(path, self.root)
            if key is None or key.startswith(("gfopt/cli/", "gfopt/study/")):
                continue
            if key.split("/")[0] in _IGNORED_TOP:
                continue
            files.add(path)
        for package in packages:
            files.update(_package_data(package))
        out = {}
        for path in sorted(files):
            key = _key(path, self.root)
            if key is not None and path.is_file():
                out[key] = code_hash(path)
        return dict(sorted(out.items()))

    def _inputs(self, out_dir: Path, code: dict[str, str]) -> dict[str, str]:
        out: dict[str, str] = {}
        for path in self.read:
            if path.suffix in (".py", ".pyc") or not path.is_file():
                continue
            key = self._input_key(path, out_dir)
            if key is not None and key not in code:
                out[key] = file_hash(path)
        on_path = {Path(p or ".").resolve() for p in sys.path}
        for folder in self.listed:
            # The import system lists sys.path entries and package folders: not inputs.
            if (
                folder.is_dir()
                and folder.resolve() not in on_path
                and not (folder / "__init__.py").exists()
                and folder.name != "__pycache__"
            ):
                key = self._input_key(folder, out_dir)
                if key is not None and not key.startswith("gfopt/"):
                    out[key + "/"] = _listing_hash(folder)
        return dict(sorted(out.items()))

    def _input_key(self, path: Path, out_dir: Path) -> str | None:
        path = path.resolve()
        if _inside(path, out_dir) or not (_inside(path, self.root) or _inside(path, _GFOPT_DIR)):
            return None
        key = _key(path, self.root)
        if key is None or key.split("/")[0] in _IGNORED_TOP or "__pycache__" in key:
            return None
        return key

    # -- writing -------------------------------------------------------------------
    def write(
        self,
        out_dir: str | os.PathLike[str],
        *,
        seeds: Iterable[int] | None = None,
        study: str | None = None,
        notes: dict[str, Any] | None = None,
    ) -> Path:
        """Write ``provenance.json`` into `out_dir` (atomically) and stop watching."""
        from gfopt import __version__

        out = Path(out_dir).resolve()
        if Recorder._active is self:
            Recorder._active = None
        code = self._code()
        record: dict[str, Any] = {
            "format": FORMAT_NAME,
            "version": 1,
            "study": study or self.study,
            "gfopt_version": __version__,
            "git": git_state(self.root),
            "command": self.command,
            "argv": self.argv,
            "seeds": None if seeds is None else [int(s) for s in seeds],
            "python": sys.version.split()[0],
            "packages": package_versions(),
            "lock": _lock_record(self.root),
            "started_utc": _dt.datetime.fromtimestamp(self.started, _dt.UTC).isoformat(
                timespec="seconds"
            ),
            "wall_s": round(time.time() - self.started, 3),
            "code": code,
            "inputs": self._inputs(out, code),
            "outputs": _outputs(out),
        }
        if notes:
            record["notes"] = notes
        target = out / FILE_NAME
        write_text_atomic(target, json.dumps(record, indent=2) + "\n")
        self.written.append(target)
        return target


def _source_of(path: Path) -> Path | None:
    """The Python source of a file the run read: itself, or the source of cached byte code."""
    if path.suffix == ".pyc":
        import importlib.util

        try:
            path = Path(importlib.util.source_from_cache(path))
        except ValueError:
            return None
    path = path.resolve()
    return path if path.is_file() else None


def _inside(path: Path, folder: Path) -> bool:
    try:
        path.resolve().relative_to(folder.resolve())
    except ValueError:
        return False
    return True


def _package_data(package: Path) -> list[Path]:
    """Non-Python files shipped in a package folder and its data (non-package) subfolders."""
    out = []
    for entry in sorted(package.iterdir()):
        if entry.name.startswith(".") or entry.name == "__pycache__":
            continue
        if entry.is_dir():
            if not (entry / "__init__.py").exists():
                out.extend(
                    p for p in entry.rglob("*") if p.is_file() and "__pycache__" not in p.parts
                )
        elif entry.suffix not in (".py", ".pyc"):
            out.append(entry)
    return out


def _lock_record(root: Path) -> dict[str, str] | None:
    path = Path(root) / LOCK_FILE
    return {"file": LOCK_FILE, "hash": file_hash(path)} if path.is_file() else None


def _outputs(out_dir: Path) -> dict[str, str]:
    if not out_dir.is_dir():
        return {}
    return {
        p.relative_to(out_dir).as_posix(): file_hash(p)
        for p in sorted(out_dir.rglob("*"))
        if p.is_file() and p.name != FILE_NAME and not p.name.startswith(".")
    }


def start(
    argv: list[str] | None = None,
    *,
    command: str | None = None,
    root: str | os.PathLike[str] | None = None,
) -> Recorder:
    """Start watching a run, or join the one already being watched.

    A study calls this first thing in ``main`` and :meth:`Recorder.write` last;
    under ``gfopt study`` it gets the runner's recorder, whose command line is
    ``gfopt study NAME``.
    """
    caller = sys._getframe(1).f_globals.get("__file__")
    if caller and _inside(Path(caller), Path(__file__).parent):
        caller = None  # the runner itself
    if Recorder._active is not None:
        if caller:
            Recorder._active.uses_code(caller)
        return Recorder._active
    args = list(sys.argv[1:] if argv is None else argv)
    if command is None:
        script = Path(sys.argv[0]).as_posix() if sys.argv and sys.argv[0] else "python"
        command = " ".join([Path(sys.executable).name, script, *args])
    rec = Recorder(root=Path(root).resolve() if root else find_root(), command=command, argv=args)
    if caller:
        rec.uses_code(caller)
    Recorder._install_hook()
    Recorder._active = rec
    return rec


def read_provenance(folder: Path) -> dict[str, Any]:
    path = folder / FILE_NAME
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise GfoptError(f"cannot be read ({exc})", where=str(path)) from None
    if not isinstance(data, dict) or data.get("format") != FORMAT_NAME:
        raise GfoptError(f"is not a {FORMAT_NAME} file", where=str(path))
    return data


def staleness(folder: Path, root: Path, lock: dict[str, str] | None = None) -> list[str]:
    """What changed since `folder` was made: one phrase per changed code file, input or
    output, and one per package whose recorded version differs from the lock file's
    (`lock`: :func:`read_lock` of `root` unless given; no lock file is itself a change).

    Empty when the folder is current.
    """
    data = read_provenance(folder)
    changes = []
    lock = read_lock(root) if lock is None else lock
    if lock is None:
        changes.append(f"environment: no {LOCK_FILE} to compare it with")
    else:
        changes.extend(
            f"environment: {d}" for d in environment_differences(data.get("packages") or {}, lock)
        )
    for section, hasher in (("code", code_hash), ("inputs", None)):
        for key, recorded in data.get(section, {}).items():
            if key.endswith("/"):
                path = _resolve_key(key[:-1], root)
                now = _listing_hash(path) if path.is_dir() else None
            else:
                path = _resolve_key(key, root)
                now = (hasher or file_hash)(path) if path.is_file() else None
            if now is None:
                changes.append(f"{key} is gone")
            elif now != recorded:
                changes.append(f"{'code' if section == 'code' else 'input'} {key} changed")
    outputs = _outputs(folder)
    for key, recorded in data.get("outputs", {}).items():
        if key not in outputs:
            changes.append(f"output {key} is gone")
        elif outputs[key] != recorded:
            changes.append(f"output {key} was changed by hand")
    for key in sorted(set(outputs) - set(data.get("outputs", {}))):
        changes.append(f"output {key} was not made by the recorded run")
    return changes


def summary(changes: Iterable[str], *, shown: int = 3) -> str:
    """`changes` (from :func:`staleness`) on one line: environment, code, inputs, outputs."""
    changes = list(changes)
    env = [c[len("environment: ") :] for c in changes if c.startswith("environment: ")]
    parts = []
    if env:
        differ = [i for i in env if " not recorded " not in i]
        unrecorded = len(env) - len(differ)
        bits = (
            [
                ", ".join(differ[:shown])
                + (f", {len(differ) - shown} more" if len(differ) > shown else "")
            ]
            if differ
            else []
        )
        if unrecorded:
            bits.append(f"{unrecorded} locked packages not recorded")
        parts.append(f"made in another environment than {LOCK_FILE} ({'; '.join(bits)})")
    groups: dict[str, list[str]] = {}
    for change in changes:
        if change.startswith("environment: "):
            continue
        group = (
            "code"
            if change.startswith("code ")
            else "inputs"
            if change.startswith("input ")
            else "outputs"
            if change.startswith("output ")
            else "other"
        )
        groups.setdefault(group, []).append(change)
    words = {
        "code": "code files changed",
        "inputs": "inputs changed",
        "outputs": "outputs differ",
        "other": "files gone",
    }
    for group in ("code", "inputs", "outputs", "other"):
        items = groups.get(group, [])
        if len(items) == 1:
            parts.append(items[0])
        elif items:
            names = [
                i.split(" ", 1)[1].rsplit(" ", 1)[0]
                if group != "other"
                else i.removesuffix(" is gone")
                for i in items
            ]
            if group == "outputs":
                names = [i.split(" ", 1)[1].split(" ", 1)[0] for i in items]
            more = f", {len(items) - shown} more" if len(items) > shown else ""
            parts.append(f"{len(items)} {words[group]} ({', '.join(names[:shown])}{more})")
    return "; ".join(parts)
