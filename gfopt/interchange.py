"""Layout interchange files: versioned JSON (with a JSON Schema) and CSV.

JSON (``format: gfopt-layout``, ``version: 1``)::

    {"format": "gfopt-layout", "version": 1, "name": "...", "length_unit": "normalised",
     "cube": {"edge": 2.0},
     "sensors": [{"id": "a11", "chip": "c1", "position": [1, -1, 1],
                  "direction": [0, 1, 0]}, ...],
     "source": {...}, "reported": {...}, "notes": "..."}

CSV: a header ``id,chip,x,y,z,dx,dy,dz`` and one row per element; an empty
``chip`` cell means a single-axis sensor.  Comment lines starting with ``#``
before the header carry the name, length unit and cube edge
(``# name: ...``, ``# length_unit: ...``, ``# cube_edge: ...``).

Both formats write floats with :func:`repr`, so reading a written file gives
back a layout whose arrays are bit-for-bit equal.  Every reading error is a
:class:`gfopt.errors.FormatError` or :class:`gfopt.errors.LayoutError` whose
message names the file and the sensor.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from gfopt._atomic import write_text_atomic
from gfopt.errors import FormatError, GfoptError, LayoutError
from gfopt.layout import Layout

__all__ = [
    "CSV_COLUMNS",
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "layout_from_csv",
    "layout_from_dict",
    "layout_schema",
    "layout_to_csv",
    "layout_to_dict",
    "layout_to_json",
    "read_layout",
    "write_layout",
]

FORMAT_NAME = "gfopt-layout"
FORMAT_VERSION = 1
CSV_COLUMNS = ("id", "chip", "x", "y", "z", "dx", "dy", "dz")


def layout_schema() -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of the layout format, as shipped."""
    text = resources.files("gfopt").joinpath("schema/layout-v1.schema.json").read_text()
    return json.loads(text)


def _vec(values: np.ndarray) -> list[float]:
    return [float(v) for v in values]


def layout_to_dict(layout: Layout) -> dict[str, Any]:
    """The JSON object for `layout` (version 1)."""
    out: dict[str, Any] = {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "name": layout.name,
        "length_unit": layout.length_unit,
    }
    if layout.cube_edge is not None:
        out["cube"] = {"edge": layout.cube_edge}
    out["sensors"] = [
        {
            "id": sensor,
            "chip": chip,
            "position": _vec(layout.positions[i]),
            "direction": _vec(layout.directions[i]),
        }
        for i, (sensor, chip) in enumerate(zip(layout.ids, layout.chips))
    ]
    if layout.source:
        out["source"] = dict(layout.source)
    if layout.reported:
        out["reported"] = dict(layout.reported)
    if layout.notes:
        out["notes"] = layout.notes
    return out


def layout_to_json(layout: Layout) -> str:
    """`layout` as JSON text (floats exact via repr)."""
    return json.dumps(layout_to_dict(layout), indent=2) + "\n"


def _number(value: Any, where: str, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise FormatError(f"{what} must be a number, got {value!r}", where=where)
    number = float(value)
    if not math.isfinite(number):
        raise LayoutError(f"{what} is not finite ({value!r})", where=where)
    return number


def _vector(value: Any, where: str, what: str) -> list[float]:
    if not isinstance(value, list):
        raise FormatError(f"{what} must be a list of 3 numbers, got {value!r}", where=where)
    if len(value) != 3:
        raise FormatError(f"{what} has {len(value)} components, expected 3", where=where)
    return [_number(v, where, what) for v in value]


def layout_from_dict(data: Any, *, name: str | None = None) -> Layout:
    """Build a layout from a parsed JSON object, checking every field.

    Raises:
        FormatError: wrong format tag or version, missing or mistyped fields.
        LayoutError: the values do not make a valid layout.
    """
    if not isinstance(data, dict):
        raise FormatError("top level must be a JSON object")
    if data.get("format") != FORMAT_NAME:
        raise FormatError(f'"format" must be "{FORMAT_NAME}", got {data.get("format")!r}')
    if data.get("version") != FORMAT_VERSION:
        raise FormatError(
            f'unsupported "version" {data.get("version")!r} (this gfopt reads {FORMAT_VERSION})'
        )
    for key in ("sensors",):
        if key not in data:
            raise FormatError(f'missing field "{key}"')
    known = {"format", "version", "name", "length_unit", "cube", "sensors", "source",
             "reported", "notes"}
    unknown = sorted(set(data) - known)
    if unknown:
        raise FormatError(f"unknown field(s) {', '.join(map(repr, unknown))}")
    sensors = data["sensors"]
    if not isinstance(sensors, list):
        raise FormatError('"sensors" must be a list')
    ids, chips, positions, directions = [], [], [], []
    for k, entry in enumerate(sensors):
        label = f"sensors[{k}]"
        if not isinstance(entry, dict):
            raise FormatError("must be an object", where=label)
        if "id" in entry and isinstance(entry["id"], str):
            label = f"sensor {entry['id']}"
        for key in ("id", "position", "direction"):
            if key not in entry:
                raise FormatError(f'missing field "{key}"', where=label)
        extra = sorted(set(entry) - {"id", "chip", "position", "direction"})
        if extra:
            raise FormatError(f"unknown field(s) {', '.join(map(repr, extra))}", where=label)
        if not isinstance(entry["id"], str) or not entry["id"]:
            raise FormatError(f'"id" must be a non-empty string, got {entry["id"]!r}', where=label)
        chip = entry.get("chip")
        if chip is not None and not isinstance(chip, str):
            raise FormatError(f'"chip" must be a string or null, got {chip!r}', where=label)
        ids.append(entry["id"])
        chips.append(chip)
        positions.append(_vector(entry["position"], label, "position"))
        directions.append(_vector(entry["direction"], label, "direction"))
    cube = data.get("cube")
    edge = None
    if cube is not None:
        if not isinstance(cube, dict) or "edge" not in cube:
            raise FormatError('"cube" must be an object with an "edge"')
        edge = _number(cube["edge"], "cube", "edge")
    unit = data.get("length_unit", "normalised")
    if not isinstance(unit, str):
        raise FormatError(f'"length_unit" must be a string, got {unit!r}')
    for key in ("source", "reported"):
        if key in data and not isinstance(data[key], dict):
            raise FormatError(f'"{key}" must be an object')
    notes = data.get("notes", "")
    if not isinstance(notes, str):
        raise FormatError('"notes" must be a string')
    layout_name = data.get("name", name or "layout")
    if not isinstance(layout_name, str):
        raise FormatError('"name" must be a string')
    return Layout(
        ids=tuple(ids),
        chips=tuple(chips),
        positions=np.array(positions, dtype=np.float64).reshape(-1, 3),
        directions=np.array(directions, dtype=np.float64).reshape(-1, 3),
        name=layout_name,
        length_unit=unit,
        cube_edge=edge,
        source=data.get("source", {}),
        reported=data.get("reported", {}),
        notes=notes,
    )


def layout_to_csv(layout: Layout) -> str:
    """`layout` as CSV text with a commented header of metadata."""
    buf = io.StringIO()
    buf.write(f"# name: {layout.name}\n")
    buf.write(f"# length_unit: {layout.length_unit}\n")
    if layout.cube_edge is not None:
        buf.write(f"# cube_edge: {layout.cube_edge!r}\n")
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    for i, (sensor, chip) in enumerate(zip(layout.ids, layout.chips)):
        writer.writerow(
            [sensor, chip or "", *(repr(float(v)) for v in layout.positions[i]),
             *(repr(float(v)) for v in layout.directions[i])]
        )
    return buf.getvalue()


def layout_from_csv(text: str, *, name: str = "layout") -> Layout:
    """Parse CSV text written by :func:`layout_to_csv` (or by hand / pandas)."""
    meta: dict[str, str] = {}
    lines = text.splitlines()
    body_start = 0
    for body_start, line in enumerate(lines):
        stripped = line.strip()
        if not stripped:
            continue
        if stripped.startswith("#"):
            key, _, value = stripped[1:].partition(":")
            meta[key.strip()] = value.strip()
            continue
        break
    else:
        body_start = len(lines)
    reader = csv.reader(lines[body_start:])
    header = next(reader, None)
    if header is None:
        raise FormatError("no header row (expected " + ",".join(CSV_COLUMNS) + ")")
    header = [h.strip() for h in header]
    missing = [c for c in CSV_COLUMNS if c not in header]
    if missing:
        raise FormatError(f"missing column(s) {', '.join(missing)} in header")
    col = {c: header.index(c) for c in CSV_COLUMNS}
    ids, chips, positions, directions = [], [], [], []
    for row_no, row in enumerate(reader, start=body_start + 2):
        if not row or all(not cell.strip() for cell in row):
            continue
        label = f"line {row_no}"
        if len(row) != len(header):
            raise FormatError(f"has {len(row)} fields, expected {len(header)}", where=label)
        sensor = row[col["id"]].strip()
        if sensor:
            label = f"sensor {sensor}"
        values = []
        for c in CSV_COLUMNS[2:]:
            cell = row[col[c]].strip()
            try:
                value = float(cell)
            except ValueError:
                raise FormatError(f"{c} is not a number ({cell!r})", where=label) from None
            if not math.isfinite(value):
                raise LayoutError(f"{c} is not finite ({cell})", where=label)
            values.append(value)
        ids.append(sensor)
        chips.append(row[col["chip"]].strip() or None)
        positions.append(values[:3])
        directions.append(values[3:])
    edge = None
    if "cube_edge" in meta and meta["cube_edge"] not in ("", "None"):
        try:
            edge = float(meta["cube_edge"])
        except ValueError:
            raise FormatError(f"cube_edge is not a number ({meta['cube_edge']!r})") from None
    return Layout(
        ids=tuple(ids),
        chips=tuple(chips),
        positions=np.array(positions, dtype=np.float64).reshape(-1, 3),
        directions=np.array(directions, dtype=np.float64).reshape(-1, 3),
        name=meta.get("name", name),
        length_unit=meta.get("length_unit", "normalised"),
        cube_edge=edge,
    )


def read_layout(path: str | os.PathLike[str]) -> Layout:
    """Read a layout from a ``.json``, ``.csv`` or ``.mat`` file.

    Raises:
        FormatError / LayoutError: with the file name in the message.
    """
    p = Path(path)
    where = str(p)
    suffix = p.suffix.lower()
    if suffix == ".mat":  # MATLAB interchange (gfopt.export.matlab)
        from gfopt.export.matlab import read_mat

        return read_mat(p)
    if suffix not in (".json", ".csv"):
        raise FormatError("is not a .json, .csv or .mat layout file", where=where)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise FormatError("no such file", where=where) from None
    except IsADirectoryError:
        raise FormatError("is a directory, not a layout file", where=where) from None
    except UnicodeDecodeError:
        raise FormatError("is not UTF-8 text", where=where) from None
    except OSError as exc:
        raise FormatError(f"cannot be read ({exc.strerror})", where=where) from None
    try:
        if suffix == ".json":
            try:
                data = json.loads(text)
            except json.JSONDecodeError as exc:
                raise FormatError(
                    f"is not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})"
                ) from None
            return layout_from_dict(data, name=p.stem)
        return layout_from_csv(text, name=p.stem)
    except GfoptError as exc:
        raise exc.located(where) from None


def write_layout(layout: Layout, path: str | os.PathLike[str], *, fmt: str | None = None) -> None:
    """Write `layout` atomically as JSON or CSV (chosen by `fmt` or the suffix)."""
    p = Path(path)
    kind = (fmt or p.suffix.lstrip(".")).lower()
    if kind == "json":
        write_text_atomic(p, layout_to_json(layout))
    elif kind == "csv":
        write_text_atomic(p, layout_to_csv(layout))
    else:
        raise FormatError("unknown output format; use .json or .csv", where=str(p))
