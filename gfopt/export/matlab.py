"""MATLAB interchange: a layout and gfopt's matrices as a ``.mat`` file (scipy.io, MAT 5).

:func:`write_mat` writes these variables:

==============  ===========  =========================================================
name            size         what
==============  ===========  =========================================================
format          char         ``gfopt-layout``
version         double       1
name            char         the layout's name
length_unit     char         ``normalised`` (L/2 = 1), ``m``, ``cm``, ``mm`` or ``in``
cube_edge       double       edge of the cube in ``length_unit`` (NaN: no cube)
ids             cell N×1     element ids
chips           cell N×1     chip id of each element ('' for a single-axis element)
kinds           cell N×1     ``accelerometer`` or ``gyro``
accelerometers  double M×1   1-based indices of the accelerometers (the rows of J, K, S')
positions       double N×3   element positions, body frame, ``length_unit``
directions      double N×3   unit sensing directions
J               double M×6   regression matrix, rows ``[(r×θ)', θ']``
K               double M×6   centripetal matrix, columns ωx² ωy² ωz² ωxωy ωxωz ωyωz
S               double 6×M   estimator ``(J'J)⁻¹J'``
C               double 6×6   coupling ``S K``
kappa           double       condition number of J
gdop            double       ``sqrt(trace(inv(J'J)))``
gdop_angular    double       its angular part
gdop_linear     double       its linear part
source          char         where the layout comes from, as JSON (``jsondecode``)
reported        char         the values its source reports, as JSON
notes           char         free text
==============  ===========  =========================================================

J, K, S, C, κ and GDOP are those of the M accelerometers (gyros, if any, do not
enter the gyro-free estimator).  All matrices are for the positions as stored (in ``length_unit``), exactly as
``gfopt show`` computes them.  In MATLAB::

    L = load('layout.mat');
    r = L.positions; th = L.directions;
    J = [cross(r, th, 2), th];
    max(abs(J - L.J), [], 'all')               % ~1e-16
    sqrt(trace(inv(J' * J))) - L.gdop          % ~1e-16
    cond(J) - L.kappa

:func:`read_mat` reads such a file (or one written in MATLAB with at least
``positions``, ``directions`` and ``ids``) back into a :class:`Layout`, with its
``source`` and ``reported`` as written.

Two more kinds of file:

- :func:`write_run_mat`: a simulation run (``format`` ``gfopt-run``): ``columns``
  (cell K×1, the names of ``gfopt simulate -o RUN.csv``), ``data`` (double T×K,
  one row per sample), ``layout`` (a struct of the variables above), and
  ``scenario``, ``seed``, ``rate_hz``, ``estimator``;
- :func:`write_sweep_mat`: a sweep's result table (``format`` ``gfopt-sweep``):
  ``results``, a struct with one field per column (double N×1 with NaN for an
  empty cell, logical N×1, or cell N×1 of strings), rows in grid order, and
  ``spec`` and ``provenance`` as JSON text.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from gfopt._atomic import atomic_open
from gfopt.errors import FormatError, GfoptError
from gfopt.layout import Layout

__all__ = [
    "MAT_FIELDS",
    "REQUIRED_FIELDS",
    "mat_variables",
    "read_mat",
    "run_variables",
    "sweep_variables",
    "write_mat",
    "write_run_mat",
    "write_sweep_mat",
]

#: Every variable :func:`write_mat` writes.
MAT_FIELDS = (
    "format",
    "version",
    "name",
    "length_unit",
    "cube_edge",
    "ids",
    "chips",
    "kinds",
    "accelerometers",
    "positions",
    "directions",
    "J",
    "K",
    "S",
    "C",
    "kappa",
    "gdop",
    "gdop_angular",
    "gdop_linear",
    "source",
    "reported",
    "notes",
)
#: What :func:`read_mat` needs.
REQUIRED_FIELDS = ("positions", "directions", "ids")


def _cell(values: list[str]) -> np.ndarray:
    out = np.empty((len(values), 1), dtype=object)
    for i, v in enumerate(values):
        out[i, 0] = v
    return out


def mat_variables(layout: Layout) -> dict[str, Any]:
    """The variables of the ``.mat`` file for `layout` (see the module docstring)."""
    from gfopt.geometry import analyse, centripetal_matrix, estimator_matrix, regression_matrix

    positions = np.asarray(layout.positions, dtype=float)
    directions = np.asarray(layout.directions, dtype=float)
    acc = list(layout.accelerometer_indices)
    metrics = analyse(layout)
    J = np.asarray(regression_matrix(positions[acc], directions[acc]), dtype=float)
    K = np.asarray(centripetal_matrix(positions[acc], directions[acc]), dtype=float)
    S = np.asarray(estimator_matrix(J), dtype=float)
    return {
        "format": "gfopt-layout",
        "version": 1.0,
        "name": layout.name,
        "length_unit": layout.length_unit,
        "cube_edge": float("nan") if layout.cube_edge is None else float(layout.cube_edge),
        "ids": _cell(list(layout.ids)),
        "chips": _cell(["" if c is None else c for c in layout.chips]),
        "kinds": _cell(list(layout.kinds)),
        "accelerometers": np.array(acc, dtype=float).reshape(-1, 1) + 1.0,
        "positions": positions,
        "directions": directions,
        "J": J,
        "K": K,
        "S": S,
        "C": np.asarray(metrics.coupling, dtype=float),
        "kappa": metrics.kappa,
        "gdop": metrics.gdop,
        "gdop_angular": metrics.gdop_angular,
        "gdop_linear": metrics.gdop_linear,
        "source": json.dumps(dict(layout.source), sort_keys=True),
        "reported": json.dumps(dict(layout.reported), sort_keys=True),
        "notes": layout.notes or "",
    }


def _save(variables: dict[str, Any], path: str | os.PathLike[str]) -> None:
    import scipy.io

    with atomic_open(Path(path), "wb") as fh:
        scipy.io.savemat(fh, variables, format="5", oned_as="column")


def run_variables(run, est) -> dict[str, Any]:
    """The variables of a simulation run's ``.mat`` file (see the module docstring)."""
    from gfopt.simulate._output import run_columns

    cols = run_columns(run, est)
    names = list(cols)
    return {
        "format": "gfopt-run",
        "version": 1.0,
        "columns": _cell(names),
        "data": np.column_stack([np.asarray(cols[n], dtype=np.float64) for n in names]),
        "layout": mat_variables(run.layout),
        "scenario": str(run.scenario),
        "seed": float(run.seed),
        "rate_hz": float(run.rate_hz),
        "estimator": str(est.estimator),
    }


def write_run_mat(run, est, path: str | os.PathLike[str]) -> None:
    """Write a simulation run (:func:`gfopt.simulate.simulate` and its estimate) as MAT 5."""
    _save(run_variables(run, est), path)


def _column(values: list) -> np.ndarray:
    """One result column as MATLAB holds it: logical, double (NaN for none) or a cell."""
    present = [v for v in values if v is not None and not (isinstance(v, float) and v != v)]
    if present and all(isinstance(v, (bool, np.bool_)) for v in present):
        if len(present) == len(values):
            return np.array(values, dtype=bool).reshape(-1, 1)
        return np.array([np.nan if v is None else float(v) for v in values]).reshape(-1, 1)
    if all(
        isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)
        for v in present
    ):
        return np.array([np.nan if v is None else float(v) for v in values], dtype=float).reshape(
            -1, 1
        )
    return _cell(["" if v is None or (isinstance(v, float) and v != v) else str(v) for v in values])


def sweep_variables(directory: str | os.PathLike[str]) -> dict[str, Any]:
    """The variables of a sweep's ``.mat`` file (see the module docstring)."""
    from gfopt.sweep import read_results

    directory = Path(directory)
    frame = read_results(directory)
    records = frame.astype(object).where(frame.notna(), None).to_dict("list")
    prov_path = directory / "provenance.json"
    prov = json.loads(prov_path.read_text(encoding="utf-8")) if prov_path.exists() else {}
    return {
        "format": "gfopt-sweep",
        "version": 1.0,
        "results": {name: _column(list(values)) for name, values in records.items()},
        "spec": json.dumps(prov.get("spec", {}), sort_keys=True),
        "provenance": json.dumps(prov, sort_keys=True, default=str),
    }


def write_sweep_mat(directory: str | os.PathLike[str], path: str | os.PathLike[str]) -> None:
    """Write the result table of the sweep in `directory` as MAT 5."""
    _save(sweep_variables(directory), path)


def write_mat(layout: Layout, path: str | os.PathLike[str]) -> None:
    """Write `layout` and its matrices as a MAT 5 file, atomically."""
    _save(mat_variables(layout), path)


def _strings(value: Any, field: str) -> list[str]:
    """A cell array or char matrix of strings, as loadmat(simplify_cells=True) gives it."""
    if isinstance(value, str):
        return [value]
    arr = np.asarray(value, dtype=object).ravel() if not isinstance(value, list) else value
    out = []
    for item in arr:
        if isinstance(item, np.ndarray):
            item = "".join(map(str, item.ravel())) if item.size else ""
        if not isinstance(item, str):
            raise FormatError(f"{field!r} must hold strings, got {type(item).__name__}")
        out.append(item.strip())
    return out


def _scalar_text(data: dict, field: str, default: str) -> str:
    value = data.get(field, default)
    if isinstance(value, np.ndarray):
        value = "".join(map(str, value.ravel())) if value.size else default
    return str(value).strip() or default


def _raw_text(data: dict, field: str) -> str:
    value = data.get(field, "")
    if isinstance(value, np.ndarray):
        value = "".join(map(str, value.ravel())) if value.size else ""
    return str(value)


def _json_object(data: dict, field: str) -> dict:
    """A variable holding a JSON object as text (``{}`` when absent)."""
    text = _raw_text(data, field).strip()
    if not text:
        return {}
    try:
        value = json.loads(text)
    except ValueError:
        raise FormatError(f"{field!r} must be a JSON object as text, got {text[:40]!r}") from None
    if not isinstance(value, dict):
        raise FormatError(f"{field!r} must be a JSON object as text")
    return value


def read_mat(path: str | os.PathLike[str]) -> Layout:
    """Read a layout from a ``.mat`` file (see the module docstring for its variables).

    Raises:
        FormatError: unreadable file, or the variables a layout needs are missing
            or have the wrong shape; the message names the file.
    """
    import scipy.io

    p = Path(path)
    where = str(p)
    if not p.exists():
        raise FormatError("no such file", where=where)
    if p.is_dir():
        raise FormatError("is a directory, not a layout file", where=where)
    try:
        data = scipy.io.loadmat(p, simplify_cells=True)
    except (
        scipy.io.matlab.MatReadError,
        ValueError,
        TypeError,
        OSError,
        NotImplementedError,
    ) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise FormatError(f"is not a readable MAT file ({reason})", where=where) from None
    missing = [f for f in REQUIRED_FIELDS if f not in data]
    if missing:
        raise FormatError(
            f"is not a gfopt layout: missing variable(s) {', '.join(missing)} "
            f"(needs {', '.join(REQUIRED_FIELDS)})",
            where=where,
        )
    try:
        positions = np.atleast_2d(np.asarray(data["positions"], dtype=float))
        directions = np.atleast_2d(np.asarray(data["directions"], dtype=float))
        ids = _strings(data["ids"], "ids")
        n = len(ids)
        for field, arr in (("positions", positions), ("directions", directions)):
            if arr.shape != (n, 3):
                raise FormatError(
                    f"{field!r} must be {n}x3 (one row per id), got {'x'.join(map(str, arr.shape))}"
                )
        chips = _strings(data["chips"], "chips") if "chips" in data else [""] * n
        if len(chips) != n:
            raise FormatError(f"'chips' must have {n} entries, got {len(chips)}")
        kinds = _strings(data["kinds"], "kinds") if "kinds" in data else ["accelerometer"] * n
        if len(kinds) != n:
            raise FormatError(f"'kinds' must have {n} entries, got {len(kinds)}")
        edge = data.get("cube_edge")
        edge = None if edge is None or not math.isfinite(float(edge)) else float(edge)
        source = _json_object(data, "source")
        reported = _json_object(data, "reported")
        return Layout(
            ids=tuple(ids),
            positions=positions,
            directions=directions,
            chips=tuple(c or None for c in chips),
            kinds=tuple(kinds),
            name=_scalar_text(data, "name", p.stem),
            length_unit=_scalar_text(data, "length_unit", "normalised"),
            cube_edge=edge,
            source=source,
            reported=reported,
            notes=_raw_text(data, "notes"),
        )
    except GfoptError as exc:
        raise exc.located(where) from None
    except (ValueError, TypeError) as exc:
        raise FormatError(f"has a malformed variable ({exc})", where=where) from None
