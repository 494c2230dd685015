"""Run the studies of ``studies/NAME/`` into ``results/NAME/`` and tell which results are stale.

A study is a folder ``studies/NAME/`` with a ``run.py`` whose ``main(argv)``
takes ``--out FOLDER`` and writes its results there.  :func:`run_study` runs it
in this process into a fresh folder beside ``results/NAME/``, adds the
``provenance.json`` (:mod:`gfopt.study.provenance`) and only then puts the
folder in place of ``results/NAME/``: a study that fails leaves the old results
as they were.  A study may set ``REQUIRES = ("other", ...)`` at module level:
``--all`` runs those first.

A study runs only in the locked environment (``requirements.lock``), and its
results are put in place only when every result folder it read is current:
a stale or unrecorded input would otherwise pass into it unnoticed.
"""

from __future__ import annotations

import ast
import contextlib
import importlib.util
import os
import shutil
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from gfopt.errors import GfoptError
from gfopt.study import provenance

__all__ = ["Status", "check", "run_all", "run_study", "study_names", "study_order", "study_script"]


def _studies_dir(root: Path) -> Path:
    return root / "studies"


def study_names(root: Path) -> list[str]:
    """Names of the studies under ``root/studies`` (folders with a ``run.py``), sorted."""
    folder = _studies_dir(root)
    if not folder.is_dir():
        return []
    return sorted(p.name for p in folder.iterdir() if (p / "run.py").is_file())


def study_script(root: Path, name: str) -> Path:
    """``studies/NAME/run.py``; a GfoptError naming the known studies when there is none."""
    script = _studies_dir(root) / name / "run.py"
    if not script.is_file():
        known = ", ".join(study_names(root)) or "none"
        raise GfoptError(f"no such study (studies/{name}/run.py; known: {known})", where=name)
    return script


def _module_constant(script: Path, name: str):
    """A top-level literal assignment of `script`, read without running it."""
    try:
        tree = ast.parse(script.read_text(encoding="utf-8"))
    except SyntaxError:
        return None
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(
            isinstance(t, ast.Name) and t.id == name for t in node.targets
        ):
            with contextlib.suppress(ValueError):
                return ast.literal_eval(node.value)
    return None


def description(root: Path, name: str) -> str:
    """First line of the study's docstring."""
    try:
        doc = ast.get_docstring(ast.parse(study_script(root, name).read_text(encoding="utf-8")))
    except SyntaxError:
        doc = None
    return (doc or "").strip().splitlines()[0] if doc else ""


def study_order(root: Path, names: list[str] | None = None) -> list[str]:
    """`names` (default: every study) with each study after the ones it ``REQUIRES``."""
    wanted = study_names(root) if names is None else names
    order: list[str] = []
    visiting: set[str] = set()

    def visit(name: str) -> None:
        if name in order:
            return
        if name in visiting:
            raise GfoptError("studies require each other in a cycle", where=name)
        visiting.add(name)
        for dep in _module_constant(study_script(root, name), "REQUIRES") or ():
            visit(str(dep))
        visiting.discard(name)
        order.append(name)

    for name in wanted:
        visit(name)
    return order


@contextlib.contextmanager
def _cwd(path: Path):
    before = os.getcwd()
    os.chdir(path)
    try:
        yield
    finally:
        os.chdir(before)


def run_study(
    name: str, root: Path, *, results: Path | None = None, unlocked: bool = False
) -> Path:
    """Run ``studies/NAME`` into ``results/NAME`` (or ``results/NAME`` under `results`).

    The study runs with the repository root as working directory.  Returns the
    result folder.

    Raises:
        GfoptError: the environment differs from ``requirements.lock`` (unless
            `unlocked`: the result is then stale for :func:`check`), or the
            study read a result folder that is not current (its old results
            are then kept).
    """
    script = study_script(root, name)
    if not unlocked:
        provenance.check_environment(root)
    results = (results or root / "results").resolve()
    target = results / name
    results.mkdir(parents=True, exist_ok=True)
    fresh = Path(tempfile.mkdtemp(prefix=f".{name}.new-", dir=results))
    rec = provenance.start([], command=f"gfopt study {name}", root=root)
    rec.uses_code(script)
    rec.study = name
    try:
        spec = importlib.util.spec_from_file_location(f"gfopt_study_{name}", script)
        module = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = module
        with _cwd(root):
            spec.loader.exec_module(module)
            main = getattr(module, "main", None)
            if main is None:
                raise GfoptError("has no main(argv) function", where=str(script))
            main(["--out", str(fresh)])
        written = [p.resolve() for p in rec.written]
        if (fresh / provenance.FILE_NAME).resolve() not in written:
            rec.write(fresh)  # a study that does not write its own provenance
        _check_result_inputs(name, fresh, root, results)
    except BaseException:
        shutil.rmtree(fresh, ignore_errors=True)
        raise
    finally:
        sys.modules.pop(f"gfopt_study_{name}", None)
        if provenance.Recorder._active is rec:
            provenance.Recorder._active = None
    _swap_in(fresh, target)
    return target


def _check_result_inputs(name: str, fresh: Path, root: Path, results: Path) -> None:
    """Refuse a run that read a result folder without provenance or a stale one."""
    data = provenance.read_provenance(fresh)
    try:
        prefix = results.relative_to(root.resolve()).as_posix() + "/"
    except ValueError:
        return
    read = sorted(
        {
            k[len(prefix) :].split("/")[0]
            for k in data.get("inputs", {})
            if k.startswith(prefix) and "/" in k[len(prefix) :]
        }
    )
    for other in read:
        if other == name:
            continue
        status = _status(other, results / other, root, known=True)
        if status.state != "current":
            raise GfoptError(
                f"read results/{other}/, which is {status.state} "
                f"({provenance.summary(status.changes) or status.state}); "
                f"remake it first (gfopt study {other}, or its benchmark)",
                where=f"study {name}",
            )


def _swap_in(fresh: Path, target: Path) -> None:
    """Put the folder `fresh` where `target` is, replacing it in two renames."""
    old = None
    if target.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old-", dir=target.parent))
        os.rmdir(old)
        os.replace(target, old)
    try:
        os.replace(fresh, target)
    except OSError:
        if old is not None:
            os.replace(old, target)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def run_all(root: Path, *, results: Path | None = None) -> list[Path]:
    """Run every study, each after those it requires."""
    return [run_study(name, root, results=results) for name in study_order(root)]


@dataclass(frozen=True)
class Status:
    """What ``--check`` says about one result folder."""

    name: str
    state: str  #: "current", "stale", "missing" (a study without results) or "no provenance"
    changes: tuple[str, ...] = ()

    @property
    def failing(self) -> bool:
        return self.state != "current"

    def line(self) -> str:
        """Why, on one line (empty when current)."""
        if self.state == "current":
            return ""
        if self.state == "stale":
            return provenance.summary(self.changes)
        return "; ".join(self.changes)


def _status(
    name: str, folder: Path, root: Path, *, known: bool, lock: dict[str, str] | None = None
) -> Status:
    if not (folder / provenance.FILE_NAME).is_file():
        if not folder.is_dir():
            return Status(name, "missing", ("no results",))
        if known:
            return Status(name, "missing", ("no provenance.json",))
        return Status(
            name, "no provenance", ("no provenance.json: nothing says what made these files",)
        )
    return _from_changes(name, provenance.staleness(folder, root, lock))


def _from_changes(name: str, changes: list[str]) -> Status:
    return Status(name, "stale" if changes else "current", tuple(changes))


def check(root: Path, *, results: Path | None = None) -> list[Status]:
    """The state of every study's results and of every other result folder.

    A study's results are ``missing`` when ``results/NAME`` or its provenance is
    absent, ``stale`` when a code file, an input or an output differs from what
    the provenance records, or when the provenance's package versions differ
    from the lock file's (``requirements.lock``; no lock file makes every
    result stale).  Result folders that no study makes (a benchmark's) are
    checked alike, and are ``no provenance`` without one.  Every state but
    ``current`` fails ``gfopt study --check``.
    """
    results = (results or root / "results").resolve()
    out = []
    studies = study_names(root)
    others = (
        sorted(p.name for p in results.iterdir() if p.is_dir() and not p.name.startswith("."))
        if results.is_dir()
        else []
    )
    lock = provenance.read_lock(root)
    for name in sorted(set(studies) | set(others)):
        out.append(_status(name, results / name, root, known=name in studies, lock=lock))
    return out
