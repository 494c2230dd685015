"""Sweep specs: a TOML file naming a task kind and a grid whose Cartesian product gives the tasks.

Example::

    name = "demo"
    task = "simulate"
    [grid]
    layout = ["hm2017-proposed", "hm2017-a3"]
    scenario = ["tumble"]
    duration = [10.0]
    seed = [1, 2, 3, 4]

Every grid entry is a non-empty list of values of the parameter's type; the
tasks are the product of the lists in the order they are written (the last
varies fastest).  Parameters the grid leaves out take the command's default.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import re
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any

from gfopt.errors import GfoptError
from gfopt.sweep._kinds import KINDS, REQUIRED, TaskKind
from gfopt.sweep._version import code_version

__all__ = ["SweepSpec", "Task", "load_spec", "parse_spec"]

_TOP_KEYS = ("name", "task", "grid", "description")
_TYPE_WORDS = {int: "an integer", float: "a number", str: "a string", bool: "true or false"}


@dataclasses.dataclass(frozen=True)
class Task:
    """One task of a sweep.

    Attributes:
        index: its place in the grid's product (0-based).
        kind: the task kind's name.
        params: every parameter's value as the row shows it (defaults filled in).
        inputs: what the task's function gets: `params` with layouts read.
        key: hex digest of the kind, `params`, the content of the files they
            name and the code version; a rerun skips a task whose key has a row.
    """

    index: int
    kind: str
    params: dict[str, Any]
    inputs: dict[str, Any]
    key: str


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """A checked sweep spec.

    Attributes:
        name: the sweep's name.
        kind: the task kind (:data:`gfopt.sweep.KINDS`).
        grid: parameter name -> list of values, in file order.
        source: the spec file, or ``"<spec>"``.
        layouts: every layout the grid names, read (name as written -> Layout).
        file_hashes: every other file the grid names -> SHA-256 of its bytes.
    """

    name: str
    kind: str
    grid: dict[str, list]
    source: str = "<spec>"
    base: Path = Path(".")
    layouts: dict[str, Any] = dataclasses.field(default_factory=dict, repr=False)
    file_hashes: dict[str, str] = dataclasses.field(default_factory=dict, repr=False)

    @property
    def task_kind(self) -> TaskKind:
        return KINDS[self.kind]

    def tasks(self, version: str | None = None) -> list[Task]:
        """The tasks of the grid's product, in order, each with its key."""
        kind = self.task_kind
        version = code_version() if version is None else version
        names = list(self.grid)
        out = []
        for index, values in enumerate(itertools.product(*(self.grid[n] for n in names))):
            chosen = dict(zip(names, values))
            params = {p.name: chosen.get(p.name, p.default) for p in kind.parameters}
            inputs = dict(params)
            identity: dict[str, Any] = {"kind": self.kind, "params": params, "code": version}
            files = {}
            for p in kind.parameters:
                value = params[p.name]
                if value is None:
                    continue
                if p.layout:
                    layout = self.layouts[value]
                    inputs[p.name] = layout
                    files[p.name] = layout.content_hash()
                elif p.path:
                    path = self.base / value
                    inputs[p.name] = str(path.resolve())
                    files[p.name] = self.file_hashes[value]
            identity["files"] = files
            digest = hashlib.sha256(json.dumps(identity, sort_keys=True).encode()).hexdigest()
            out.append(Task(index, self.kind, params, inputs, digest[:24]))
        return out

    def seeds(self) -> list[int]:
        """The seeds the grid runs (the default seed when the grid does not vary it)."""
        if "seed" in self.grid:
            return list(self.grid["seed"])
        p = self.task_kind.parameter("seed")
        return [] if p is None else [p.default]

    def as_dict(self) -> dict[str, Any]:
        return {"name": self.name, "task": self.kind, "grid": self.grid}


def _line_of(text: str, key: str) -> int | None:
    """The line (1-based) where `key` is assigned in the TOML `text`, if it is found."""
    pattern = re.compile(rf"^\s*[\"']?{re.escape(key)}[\"']?\s*=")
    for n, line in enumerate(text.splitlines(), 1):
        if pattern.match(line):
            return n
    return None


def load_spec(path: str | Path) -> SweepSpec:
    """Read and check the sweep spec at `path` (layout files are relative to its folder).

    Raises:
        GfoptError: the file cannot be read, is not TOML (the message names the
            line), names an unknown task kind or parameter, has an empty grid, a
            value of the wrong type or outside the parameter's choices, or a
            layout that cannot be read.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise GfoptError(f"cannot read ({exc.strerror or exc})", where=str(path)) from None
    except UnicodeDecodeError:
        raise GfoptError("not a UTF-8 text file", where=str(path)) from None
    return parse_spec(text, source=str(path), base=path.parent)


def parse_spec(text: str, *, source: str = "<spec>", base: str | Path = ".") -> SweepSpec:
    """Check the TOML spec `text` (see :func:`load_spec`); `base` is where relative paths start."""
    data = _load_toml(text, source)

    def at(key: str, line_key: str | None = None) -> str:
        line = _line_of(text, line_key or key)
        return f"{source}, line {line}: {key}" if line else f"{source}: {key}"

    for key in data:
        if key not in _TOP_KEYS:
            raise GfoptError(f"unknown key (expected {', '.join(_TOP_KEYS)})", where=at(key))
    name = data.get("name", Path(source).stem if source != "<spec>" else "sweep")
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", name):
        raise GfoptError(
            "must be a plain name (letters, digits, '-', '_', '.'): it names the "
            "default output folder sweep-NAME",
            where=at("name"),
        )
    if "task" not in data:
        raise GfoptError(f"missing 'task' (one of {', '.join(KINDS)})", where=source)
    kind_name = data["task"]
    if kind_name not in KINDS:
        raise GfoptError(
            f"unknown task kind {kind_name!r} (known: {', '.join(KINDS)})", where=at("task")
        )
    kind = KINDS[kind_name]
    grid = _check_grid(data.get("grid"), kind, source, at)
    base = Path(base)
    layouts, hashes = _read_files(grid, kind, base, at)
    return SweepSpec(
        name=name,
        kind=kind_name,
        grid=grid,
        source=source,
        base=base,
        layouts=layouts,
        file_hashes=hashes,
    )


def _load_toml(text: str, source: str) -> dict[str, Any]:
    """The TOML `text` as a dict; a syntax error names the line."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        match = re.search(r"\(at line (\d+), column \d+\)", str(exc))
        # An unclosed construct is reported "at end of document": that is the last line.
        line = match.group(1) if match else max(1, len(text.splitlines()))
        message = re.sub(r"\s*\(at (line \d+, column \d+|end of document)\)", "", str(exc))
        where = f"{source}, line {line}"
        raise GfoptError(f"malformed TOML: {message or exc}", where=where) from None


def _check_grid(
    grid_in: Any, kind: TaskKind, source: str, at: Callable[..., str]
) -> dict[str, list]:
    """The checked ``[grid]`` table: each entry a non-empty list of distinct allowed values.

    `at(key, line_key)` says where `key` is written (file and line).
    """
    if grid_in is None:
        raise GfoptError("missing [grid] table", where=source)
    if not isinstance(grid_in, dict):
        raise GfoptError("must be a table ([grid])", where=at("grid"))
    if not grid_in:
        raise GfoptError("empty grid: it gives no task", where=f"{source}: [grid]")
    grid: dict[str, list] = {}
    for key, values in grid_in.items():
        where = at(f"grid.{key}", key)
        param = kind.parameter(key)
        if param is None:
            known = ", ".join(p.name for p in kind.parameters)
            raise GfoptError(
                f"unknown parameter of task {kind.name!r} (known: {known})", where=where
            )
        grid[key] = _check_values(values, param, key, where)
    for param in kind.parameters:
        if param.default is REQUIRED and param.name not in grid:
            raise GfoptError(f"task {kind.name!r} needs grid.{param.name}", where=source)
    try:
        kind.check(grid)
    except GfoptError as exc:
        raise exc.located(source) from None
    return grid


def _check_values(values: Any, param, key: str, where: str) -> list:
    """One grid entry: a non-empty list of distinct values of `param`'s type and choices."""
    if not isinstance(values, list):
        raise GfoptError(
            f"must be a list of values, e.g. {key} = [{_example(param.type)}]", where=where
        )
    if not values:
        raise GfoptError("empty list: the grid gives no task", where=where)
    allowed = param.allowed()
    checked = []
    for i, value in enumerate(values):
        value = _coerce(value, param.type, f"{where}[{i}]")
        if allowed is not None and value not in allowed:
            raise GfoptError(
                f"unknown value {value!r} (expected one of {', '.join(allowed)})",
                where=f"{where}[{i}]",
            )
        checked.append(value)
    if len(set(checked)) != len(checked):
        raise GfoptError("a value is listed twice (it would run the same task twice)", where=where)
    return checked


def _read_files(
    grid: dict[str, list], kind: TaskKind, base: Path, at: Callable[..., str]
) -> tuple[dict[str, Any], dict[str, str]]:
    """``(layouts, hashes)``: the layouts the grid names, read; the SHA-256 of its other files."""
    layouts: dict[str, Any] = {}
    hashes: dict[str, str] = {}
    for param in kind.parameters:
        for i, value in enumerate(grid.get(param.name, [])):
            where = f"{at('grid.' + param.name, param.name)}[{i}]"
            if param.layout:
                layouts[value] = _read_layout(value, base, where)
            elif param.path:
                try:
                    hashes[value] = hashlib.sha256((base / value).read_bytes()).hexdigest()
                except OSError as exc:
                    raise GfoptError(
                        f"cannot read {value} ({exc.strerror or exc})", where=where
                    ) from None
    return layouts, hashes


def _example(typ: type) -> str:
    return {int: "1, 2", float: "0.5, 1.0", str: '"a", "b"', bool: "true, false"}[typ]


def _coerce(value: Any, typ: type, where: str) -> Any:
    """`value` as `typ` (an integer is a number too); anything else is an error."""
    if typ is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if typ in (int, float) and isinstance(value, bool) or not isinstance(value, typ):
        raise GfoptError(f"must be {_TYPE_WORDS[typ]}, got {value!r}", where=where)
    return value


def _read_layout(value: str, base: Path, where: str):
    from gfopt.catalogue import resolve

    candidate = base / value
    spec = (
        str(candidate)
        if Path(value).suffix.lower() in (".json", ".csv") or candidate.exists()
        else value
    )
    try:
        return resolve(spec)
    except GfoptError as exc:
        raise GfoptError(
            exc.message, where=f"{where}: {exc.where}" if exc.where else where
        ) from None
