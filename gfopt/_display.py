"""How gfopt's main objects show themselves: in a notebook and as plain text.

Each displayed class gets two methods from here, attached in its class body::

    __repr__ = _display.text_repr
    _repr_html_ = _display.html_repr

Both are built from one list of ``(label, value)`` rows per class, so the HTML
table and the plain text say the same thing.  A Layout (and a search result,
through its layout) adds a picture to the HTML: a small isometric SVG drawing of
the cube, each element's position and sensing direction (gyros as squares with
dashed arrows), with the element's id, chip and kind on hover.  The interactive
3-D view is :func:`gfopt.export.plot3d.figure`.

This module imports nothing heavy (NumPy only when an object is shown), and it
dispatches on the class name so that it imports none of the classes it shows.
"""

from __future__ import annotations

import html
import math
from collections.abc import Callable, Sequence
from typing import Any

__all__ = ["html_repr", "layout_svg", "rows", "text_repr"]

Rows = list[tuple[str, str]]


def _g(value: float | None, digits: int = 4) -> str:
    """A number in `digits` significant figures; ``none`` for None, ``unbounded`` for inf/nan."""
    if value is None:
        return "none"
    value = float(value) + 0.0  # no "-0"
    if not math.isfinite(value):
        return "unbounded"
    return f"{value:.{digits}g}"


def _vec(values: Sequence[float], digits: int = 3) -> str:
    return "(" + ", ".join(_g(v, digits) for v in values) + ")"


def _yes(flag: bool) -> str:
    return "yes" if flag else "no"


def _span(values, digits: int = 4) -> str:
    """``a .. b`` of an array (one value when all are equal)."""
    import numpy as np

    values = np.asarray(values, dtype=float)
    if values.size == 0:
        return "none"
    lo, hi = float(np.min(values)), float(np.max(values))
    return _g(lo, digits) if lo == hi else f"{_g(lo, digits)} .. {_g(hi, digits)}"


# -- the rows of each class -------------------------------------------------------------
def _layout_rows(layout) -> Rows:
    n_gyro = len(layout.gyro_indices)
    n_acc = layout.n_sensors - n_gyro
    elements = f"{n_acc} accelerometers" + (f", {n_gyro} gyros" if n_gyro else "")
    chips = layout.chip_ids
    chip_text = f"{len(chips)} ({', '.join(chips)})" if chips else "none"
    unit = layout.length_unit
    edge = "none" if layout.cube_edge is None else f"{_g(layout.cube_edge)} {unit}"
    rows = [
        ("name", layout.name),
        ("elements", elements),
        ("chips", chip_text),
        ("length unit", unit),
        ("cube edge", edge),
        ("triaxial chips", _yes(layout.is_triaxial)),
        ("content hash", layout.content_hash()[:12]),
    ]
    paper = layout.source.get("paper") if isinstance(layout.source, dict) else None
    if paper:
        rows.append(("source", str(paper)))
    return rows


def _metrics_rows(m) -> Rows:
    angular, linear = m.coupling_residual
    return [
        ("elements", str(m.n_sensors)),
        ("kappa", _g(m.kappa)),
        ("GDOP", _g(m.gdop)),
        ("GDOP angular", _g(m.gdop_angular)),
        ("GDOP linear", _g(m.gdop_linear)),
        ("GDOP lower bound", _g(m.gdop_bound)),
        ("GDOP - bound", _g(m.gdop_gap)),
        ("coupled parts", m.coupling_label),
        ("largest |C| (angular, linear)", f"{_g(angular, 3)}, {_g(linear, 3)}"),
        ("smallest singular value", _g(min(m.singular_values)) if m.singular_values else "none"),
    ]


def _search_rows(r) -> Rows:
    b = r.bounds
    return [
        ("layout (best found)", r.layout.name),
        ("elements", str(r.layout.n_sensors)),
        ("method", r.method),
        ("seed", str(r.seed)),
        ("GDOP (best found)", _g(r.gdop)),
        ("kappa", _g(r.kappa)),
        ("decoupled", _yes(r.feasible)),
        ("coupled parts", r.metrics.coupling_label),
        ("violation", _g(r.violation, 3)),
        ("best bound", f"{_g(b.best)} ({b.best_source})"),
        ("gap to bound", _g(r.gap)),
        ("starts", str(r.starts)),
        ("time", f"{r.seconds:.1f} s" + (" (time limit reached)" if r.time_limited else "")),
    ]


def _calibration_rows(c) -> Rows:
    import numpy as np

    kinds = np.asarray(c.kinds)
    acc, gyro = kinds == "accelerometer", kinds == "gyro"
    rows = [
        ("layout", c.layout_name),
        ("label", c.label),
        ("status", c.status + (": " + "; ".join(c.failures) if c.failures else "")),
        (
            "elements",
            f"{int(acc.sum())} accelerometers"
            + (f", {int(gyro.sum())} gyros" if gyro.any() else ""),
        ),
        ("accelerometer bias (m/s^2)", _span(np.asarray(c.bias)[acc])),
        ("accelerometer scale factor (ppm)", _span(np.asarray(c.scale_factor)[acc] * 1e6)),
    ]
    if gyro.any():
        rows.append(("gyro bias (rad/s)", _span(np.asarray(c.bias)[gyro])))
    drift = np.asarray(c.bias_drift)
    if np.any(drift):
        rows.append(("accelerometer bias drift (m/s^2 per s)", _span(drift[acc])))
    rows += [
        ("positions from the recording", _yes(c.positions_determined)),
        ("gravity (m/s^2)", "standard (rate table)" if c.gravity is None else _g(c.gravity, 7)),
        ("layout hash", c.layout_hash[:12]),
    ]
    return rows


def _crb_rows(b) -> Rows:
    gyro = "none" if b.gyro_noise is None else _g(b.gyro_noise, 3)
    return [
        ("rate w (rad/s)", _vec(b.w)),
        ("Fisher rank", f"{b.rank} of 9"),
        ("unobservable", ", ".join(b.unobservable) or "none"),
        ("std w bound (rad/s)", _vec(b.std_w)),
        ("std wdot bound (rad/s^2)", _vec(b.std_wdot)),
        ("std p bound (m/s^2)", _vec(b.std_p)),
        ("accelerometer noise (m/s^2)", _span(b.noise_std)),
        ("gyro noise (rad/s)", gyro),
    ]


def _run_rows(run) -> Rows:
    import numpy as np

    t = np.asarray(run.t)
    rate = np.linalg.norm(np.asarray(run.w_true), axis=1)
    seed = str(run.seed) + ("" if run.unit_seed is None else f" (unit {run.unit_seed})")
    return [
        ("layout", run.layout.name),
        ("scenario", run.scenario),
        ("seed", seed),
        ("samples", f"{t.size} at {_g(run.rate_hz)} Hz ({_g(t[-1] - t[0] if t.size else 0.0)} s)"),
        ("elements", str(np.asarray(run.readings).shape[1])),
        ("quantised counts", _yes(run.counts is not None)),
        ("true |w| (rad/s)", _span(rate)),
        ("noise std (m/s^2)", _span(run.noise_std)),
        ("bias drawn (m/s^2)", _span(run.bias)),
    ]


#: Class name -> (title, rows) of one object.
_ROWS: dict[str, Callable[[Any], Rows]] = {
    "Layout": _layout_rows,
    "LayoutMetrics": _metrics_rows,
    "SearchResult": _search_rows,
    "Calibration": _calibration_rows,
    "CramerRaoBound": _crb_rows,
    "Run": _run_rows,
}

_TITLES = {
    "Layout": "Layout",
    "LayoutMetrics": "Layout metrics",
    "SearchResult": "Search result",
    "Calibration": "Calibration",
    "CramerRaoBound": "Cramér-Rao bound",
    "Run": "Simulated run",
}


def rows(obj: Any) -> tuple[str, Rows]:
    """The title and the ``(label, value)`` rows that show `obj`."""
    name = type(obj).__name__
    try:
        make = _ROWS[name]
    except KeyError:
        raise TypeError(f"gfopt has no display for {name}") from None
    return _TITLES[name], make(obj)


def text_repr(obj: Any) -> str:
    """The plain-text form: the title, then one ``label: value`` line per row."""
    title, items = rows(obj)
    width = max(len(label) for label, _ in items)
    lines = [f"<{title}>"] + [f"  {label.ljust(width)}  {value}" for label, value in items]
    return "\n".join(lines)


def html_repr(obj: Any) -> str:
    """The notebook form: a title, a ``<table>`` of the same rows, and a picture where there is one."""
    title, items = rows(obj)
    body = "".join(
        f"<tr><th style='text-align:left'>{html.escape(label)}</th>"
        f"<td style='text-align:left'>{html.escape(value)}</td></tr>"
        for label, value in items
    )
    layout = obj if type(obj).__name__ == "Layout" else getattr(obj, "layout", None)
    picture = ""
    if type(obj).__name__ in ("Layout", "SearchResult") and layout is not None:
        picture = f"<div style='flex:none'>{layout_svg(layout)}</div>"
    table = (
        f"<table class='gfopt-display'><caption style='text-align:left'>"
        f"<strong>{html.escape(title)}</strong></caption>{body}</table>"
    )
    return f"<div style='display:flex;gap:1em;align-items:flex-start'>{table}{picture}</div>"


# -- the picture ---------------------------------------------------------------------
#: Chip colours (Okabe-Ito), as in gfopt.export.plot.
CHIP_COLOURS = ("#000000", "#0072B2", "#CC79A7", "#E69F00", "#D55E00", "#009E73", "#56B4E9")
GYRO_COLOUR = "#D55E00"


def _iso(p) -> tuple[float, float]:
    """Isometric projection of a body-frame point (x right-down, y left-down, z up)."""
    x, y, z = (float(v) for v in p)
    c, s = math.cos(math.pi / 6), math.sin(math.pi / 6)
    return (x - y) * c, (x + y) * s - z


def layout_svg(layout, size: int = 240) -> str:
    """An isometric SVG drawing of `layout` (no scripts, no external references).

    The cube (or the box around the elements) in grey; each element a dot at its
    position with a line along its sensing direction, coloured by chip; gyro
    elements are squares with dashed lines.  Each element carries an SVG
    ``<title>`` (id, chip, kind) that a browser shows on hover.
    """
    import itertools

    import numpy as np

    pos = np.asarray(layout.positions, dtype=float)
    dirs = np.asarray(layout.directions, dtype=float)
    half = layout.half_edge or float(np.max(np.abs(pos))) or 1.0
    arrow = 0.35 * half
    corners = np.array(list(itertools.product((-half, half), repeat=3)))
    points = (
        [_iso(p) for p in corners] + [_iso(p) for p in pos] + [_iso(p) for p in pos + arrow * dirs]
    )
    xs, ys = [p[0] for p in points], [p[1] for p in points]
    span = max(max(xs) - min(xs), max(ys) - min(ys)) or 1.0
    margin = 0.06 * size
    scale = (size - 2 * margin) / span
    x0, y0 = min(xs), min(ys)

    def at(p) -> tuple[float, float]:
        u, v = _iso(p)
        return margin + (u - x0) * scale, margin + (v - y0) * scale

    parts = [
        f"<svg xmlns='http://www.w3.org/2000/svg' width='{size}' height='{size}' "
        f"viewBox='0 0 {size} {size}' role='img' class='gfopt-layout'>"
        f"<title>{html.escape(layout.name)}: {layout.n_sensors} elements</title>"
    ]
    for a, b in itertools.combinations(range(8), 2):
        if np.count_nonzero(corners[a] != corners[b]) == 1:
            (ax, ay), (bx, by) = at(corners[a]), at(corners[b])
            parts.append(
                f"<line class='edge' x1='{ax:.1f}' y1='{ay:.1f}' x2='{bx:.1f}' "
                f"y2='{by:.1f}' stroke='#bbbbbb' stroke-width='1'/>"
            )
    chip_index = {c: k for k, c in enumerate(layout.chip_ids)}
    for i, sensor in enumerate(layout.ids):
        chip, kind = layout.chips[i], layout.kinds[i]
        gyro = kind == "gyro"
        colour = (
            GYRO_COLOUR
            if gyro
            else (
                CHIP_COLOURS[chip_index[chip] % len(CHIP_COLOURS)]
                if chip is not None
                else "#000000"
            )
        )
        (px, py), (tx, ty) = at(pos[i]), at(pos[i] + arrow * dirs[i])
        tip = f"{sensor} (chip {chip or 'none'}, {kind})"
        dash = " stroke-dasharray='3,2'" if gyro else ""
        marker = (
            f"<rect x='{px - 3:.1f}' y='{py - 3:.1f}' width='6' height='6' fill='{colour}'/>"
            if gyro
            else f"<circle cx='{px:.1f}' cy='{py:.1f}' r='3' fill='{colour}'/>"
        )
        parts.append(
            f"<g class='element {kind}'><title>{html.escape(tip)}</title>"
            f"<line x1='{px:.1f}' y1='{py:.1f}' x2='{tx:.1f}' y2='{ty:.1f}' "
            f"stroke='{colour}' stroke-width='1.5'{dash}/>{marker}</g>"
        )
    parts.append("</svg>")
    return "".join(parts)
