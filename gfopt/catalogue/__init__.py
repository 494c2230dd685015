"""The catalogue: published layouts shipped as layout files with their sources.

Each entry is a version-1 layout JSON file in ``gfopt/catalogue/data/`` whose
``source`` names the paper, figure and equations it reproduces, whose
``reported`` holds the numbers the source prints, and whose ``notes`` record
every discrepancy found in the source and how it was resolved.
"""

from __future__ import annotations

import json
from functools import cache
from importlib import resources
from pathlib import Path

from gfopt.errors import GfoptError
from gfopt.interchange import layout_from_dict, read_layout
from gfopt.layout import Layout

__all__ = ["load", "load_all", "names", "resolve"]


def _data_dir():
    return resources.files("gfopt").joinpath("catalogue/data")


@cache
def names() -> tuple[str, ...]:
    """Catalogue names, in the order the entries' ``source.order`` gives."""
    entries = []
    for item in _data_dir().iterdir():
        if item.name.endswith(".json"):
            data = json.loads(item.read_text())
            entries.append((data.get("source", {}).get("order", 99), data["name"]))
    return tuple(name for _, name in sorted(entries))


@cache
def _load_cached(name: str) -> Layout:
    item = _data_dir().joinpath(f"{name}.json")
    try:
        # Shipped data, checked against the schema by the tests: no schema machinery at start-up.
        return layout_from_dict(json.loads(item.read_text()), name=name, validate=False)
    except GfoptError as exc:  # a broken shipped file is a bug, but say which
        raise exc.located(f"catalogue entry {name}") from None


def load(name: str) -> Layout:
    """The catalogue layout called `name` (see :func:`names`).

    Raises:
        GfoptError: no such entry; the message lists the known names.
    """
    if name not in names():
        raise GfoptError(
            f"unknown catalogue name {name!r} (known: {', '.join(names())})", where="catalogue"
        )
    return _load_cached(name)


def load_all() -> list[Layout]:
    """Every catalogue layout, in catalogue order."""
    return [load(n) for n in names()]


def resolve(spec: str) -> Layout:
    """A layout from a catalogue name or a ``.json`` / ``.csv`` file path.

    This is what every CLI command that takes LAYOUT calls.
    """
    path = Path(spec)
    if path.suffix.lower() in (".json", ".csv", ".mat") or path.exists():
        return read_layout(path)
    return load(spec)
