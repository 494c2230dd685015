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
import functools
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
from gfopt.layout import LENGTH_UNITS, MIN_SENSORS, Layout

__all__ = [
    "CSV_COLUMNS",
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "check_structure",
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
            # the default kind is not written, so layouts of accelerometers read as before
            **({"kind": kind} if kind != "accelerometer" else {}),
            "position": _vec(layout.positions[i]),
            "direction": _vec(layout.directions[i]),
        }
        for i, (sensor, chip, kind) in enumerate(zip(layout.ids, layout.chips, layout.kinds))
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


@functools.cache
def _validator():
    import jsonschema  # here: reading a catalogue entry needs no schema machinery

    return jsonschema.Draft202012Validator(layout_schema())


def _field(error) -> str | None:
    """The top-level field an error is about (for a missing field: its name)."""
    path = list(error.absolute_path)
    if path:
        return str(path[0])
    return _missing(error) if error.validator == "required" else None


def _priority(error) -> tuple:
    """Report problems in reading order: format, version, fields, sensors by index, the count."""
    path = list(error.absolute_path)
    field = _field(error)
    if field in ("format", "version"):
        return (0 if field == "format" else 1, 0)
    if field == "sensors" and len(path) == 1 and error.validator == "minItems":
        return (5, 0)
    if field == "sensors" and len(path) > 1:
        return (3, path[1])
    return (2 if not path or field == "sensors" else 4, 0)


def _where(error, data: dict) -> str:
    """``sensor ID`` (or ``sensors[k]``) for errors inside a sensor, ``cube`` inside the cube."""
    path = list(error.absolute_path)
    if error.validator == "pattern":  # a malformed id names itself
        return f"sensor {error.instance!r}"
    if len(path) >= 2 and path[0] == "sensors":
        entry = data["sensors"][path[1]]
        if isinstance(entry, dict) and isinstance(entry.get("id"), str) and entry["id"]:
            return f"sensor {entry['id']}"
        return f"sensors[{path[1]}]"
    return "cube" if len(path) >= 2 and path[0] == "cube" else ""


#: How a wrong type reads, by the last named step of the path (None: a vector component).
_TYPE_WORDS = {
    "sensors": '"sensors" must be a list',
    "id": '"id" must be a non-empty string, got {x!r}',
    "chip": '"chip" must be a string or null, got {x!r}',
    "position": "position must be a list of 3 numbers, got {x!r}",
    "direction": "direction must be a list of 3 numbers, got {x!r}",
    "cube": '"cube" must be an object with an "edge"',
    "edge": "edge must be a number, got {x!r}",
    "length_unit": '"length_unit" must be a string, got {x!r}',
    "name": '"name" must be a string',
    "notes": '"notes" must be a string',
    "source": '"source" must be an object',
    "reported": '"reported" must be an object',
}


def _message(error) -> tuple[type[GfoptError], str]:
    """The error class and one-line message for one jsonschema error."""
    path = [str(p) for p in error.absolute_path]
    x, kind = error.instance, error.validator
    last = next((p for p in reversed(path) if not p.isdigit()), None)
    if kind == "const" or (kind == "required" and _field(error) in ("format", "version")):
        got = x if kind == "const" else None
        if _field(error) == "format":
            return FormatError, f'"format" must be "{FORMAT_NAME}", got {got!r}'
        return FormatError, f'unsupported "version" {got!r} (this gfopt reads {FORMAT_VERSION})'
    if kind == "required":
        if path == ["cube"]:
            return FormatError, _TYPE_WORDS["cube"]
        return FormatError, f'missing field "{_missing(error)}"'
    if kind == "additionalProperties":
        extra = sorted(set(x) - set(error.schema.get("properties", {})))
        return FormatError, f"unknown field(s) {', '.join(map(repr, extra))}"
    if kind == "type" and path and path[-1].isdigit() and last in ("position", "direction"):
        return FormatError, f"{last} must be a number, got {x!r}"
    if kind == "type" and path and path[-1].isdigit():
        return FormatError, "must be an object"
    if kind == "type" and last in _TYPE_WORDS:
        return FormatError, _TYPE_WORDS[last].format(x=x)
    if kind in ("minItems", "maxItems") and last in ("position", "direction"):
        return FormatError, f"{last} has {len(x)} components, expected 3"
    if kind == "minItems" and last == "sensors":
        return LayoutError, (
            f"{len(x)} sensors given; at least {MIN_SENSORS} are needed for the six unknowns"
        )
    if kind == "pattern" and last == "id":
        if not x:
            return FormatError, _TYPE_WORDS["id"].format(x=x)
        return LayoutError, (
            "id must be a letter or underscore followed by letters, digits or underscores"
        )
    if kind == "enum" and last == "length_unit":
        return LayoutError, (
            f"unknown length unit {x!r} (expected one of {', '.join(LENGTH_UNITS)})"
        )
    if kind == "exclusiveMinimum" and last == "edge":
        return LayoutError, f"cube edge must be a positive number, got {x}"
    return FormatError, f"{'/'.join(path) or 'document'}: {error.message}"


def _missing(error) -> str:
    return next(p for p in error.validator_value if p not in error.instance)


def check_structure(data: Any) -> None:
    """Check a parsed layout document against the shipped JSON Schema.

    Raises:
        FormatError / LayoutError: one line for the first problem in reading
            order, naming the sensor (``sensor a3: ...``) where there is one.
    """
    if not isinstance(data, dict):
        raise FormatError("top level must be a JSON object")
    errors = list(_validator().iter_errors(data))
    if errors:
        error = min(errors, key=_priority)
        cls, message = _message(error)
        raise cls(message, where=_where(error, data))


def layout_from_dict(data: Any, *, name: str | None = None, validate: bool = True) -> Layout:
    """Build a layout from a parsed JSON object.

    The structure is checked against the shipped JSON Schema
    (:func:`check_structure`; `validate` False skips that for documents known
    to be valid, such as the shipped catalogue, which the tests check); what
    a schema cannot say (finite numbers, unit directions, distinct and
    unreserved ids, chips co-located, orthogonal and right-handed, elements
    inside the cube) is checked by :class:`gfopt.layout.Layout`.

    Raises:
        FormatError: wrong format tag or version, missing or mistyped fields.
        LayoutError: the values do not make a valid layout.
    """
    if validate:
        check_structure(data)
    sensors = data["sensors"]
    return Layout(
        ids=tuple(s["id"] for s in sensors),
        chips=tuple(s.get("chip") for s in sensors),
        kinds=tuple(s.get("kind", "accelerometer") for s in sensors),
        positions=np.array([s["position"] for s in sensors], dtype=np.float64).reshape(-1, 3),
        directions=np.array([s["direction"] for s in sensors], dtype=np.float64).reshape(-1, 3),
        name=data.get("name", name or "layout"),
        length_unit=data.get("length_unit", "normalised"),
        cube_edge=data["cube"]["edge"] if "cube" in data else None,
        source=data.get("source", {}),
        reported=data.get("reported", {}),
        notes=data.get("notes", ""),
    )


def layout_to_csv(layout: Layout) -> str:
    """`layout` as CSV text with a commented header of metadata."""
    buf = io.StringIO()
    buf.write(f"# name: {layout.name}\n")
    buf.write(f"# length_unit: {layout.length_unit}\n")
    if layout.cube_edge is not None:
        buf.write(f"# cube_edge: {layout.cube_edge!r}\n")
    writer = csv.writer(buf, lineterminator="\n")
    # The kind column is written only when there are gyros, so a layout of
    # accelerometers reads and writes as it always did.
    kind = ("kind",) if layout.has_gyros else ()
    writer.writerow(CSV_COLUMNS + kind)
    for i, (sensor, chip) in enumerate(zip(layout.ids, layout.chips)):
        writer.writerow(
            [
                sensor,
                chip or "",
                *(repr(float(v)) for v in layout.positions[i]),
                *(repr(float(v)) for v in layout.directions[i]),
                *((layout.kinds[i],) if kind else ()),
            ]
        )
    return buf.getvalue()


def _csv_metadata(lines: list[str]) -> tuple[dict[str, str], int]:
    """The ``# key: value`` lines before the header, and the index of the header line."""
    meta: dict[str, str] = {}
    for body_start, line in enumerate(lines):
        stripped = line.strip()
        if stripped.startswith("#"):
            key, _, value = stripped[1:].partition(":")
            meta[key.strip()] = value.strip()
        elif stripped:
            return meta, body_start
    return meta, len(lines)


def _csv_numbers(row: list[str], col: dict[str, int], label: str) -> list[float]:
    """x, y, z, dx, dy, dz of one row, each a finite number."""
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
    return values


def layout_from_csv(text: str, *, name: str = "layout") -> Layout:
    """Parse CSV text written by :func:`layout_to_csv` (or by hand / pandas)."""
    lines = text.splitlines()
    meta, body_start = _csv_metadata(lines)
    reader = csv.reader(lines[body_start:])
    header = next(reader, None)
    if header is None:
        raise FormatError("no header row (expected " + ",".join(CSV_COLUMNS) + ")")
    header = [h.strip() for h in header]
    missing = [c for c in CSV_COLUMNS if c not in header]
    if missing:
        raise FormatError(f"missing column(s) {', '.join(missing)} in header")
    col = {c: header.index(c) for c in CSV_COLUMNS}
    kind_col = header.index("kind") if "kind" in header else None
    ids, chips, kinds, numbers = [], [], [], []
    for row_no, row in enumerate(reader, start=body_start + 2):
        if not row or all(not cell.strip() for cell in row):
            continue
        if len(row) != len(header):
            raise FormatError(
                f"has {len(row)} fields, expected {len(header)}", where=f"line {row_no}"
            )
        sensor = row[col["id"]].strip()
        numbers.append(_csv_numbers(row, col, f"sensor {sensor}" if sensor else f"line {row_no}"))
        ids.append(sensor)
        chips.append(row[col["chip"]].strip() or None)
        kinds.append(
            "accelerometer" if kind_col is None else row[kind_col].strip() or "accelerometer"
        )
    edge = None
    if "cube_edge" in meta and meta["cube_edge"] not in ("", "None"):
        try:
            edge = float(meta["cube_edge"])
        except ValueError:
            raise FormatError(f"cube_edge is not a number ({meta['cube_edge']!r})") from None
    numbers = np.array(numbers, dtype=np.float64).reshape(-1, 6)
    return Layout(
        ids=tuple(ids),
        chips=tuple(chips),
        kinds=tuple(kinds),
        positions=numbers[:, :3],
        directions=numbers[:, 3:],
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
