"""Interactive 3-D view of a layout: a self-contained HTML page (plotly), offline.

The page shows the body outline (the layout's cube, or the box around its
elements), each element as a marker at its position with a line along its
sensing direction, one legend entry per chip, and the element's id, chip, kind,
position and direction on hover.  Gyro elements are drawn apart from the
accelerometers: open diamonds with shorter dashed direction lines, in their own legend group.
plotly.js is embedded in the page, so it opens with no network.

    gfopt plot hm2017-proposed -o layout.html
"""

from __future__ import annotations

import itertools
import os
from pathlib import Path
from typing import Any

import numpy as np

from gfopt._atomic import write_text_atomic
from gfopt.layout import Layout

__all__ = ["GYRO_COLOUR", "HTML_SUFFIXES", "figure", "write_html"]

HTML_SUFFIXES = (".html", ".htm")
#: Chip colours (Okabe-Ito), as in the static figures of gfopt.export.plot.
CHIP_COLOURS = ("#000000", "#0072B2", "#CC79A7", "#E69F00", "#009E73", "#56B4E9", "#F0E442")
#: Gyro elements: one colour for all of them, apart from every chip colour.
GYRO_COLOUR = "#D55E00"


def _outline(layout: Layout) -> tuple[np.ndarray, float]:
    """Edges of the body outline as one polyline with NaN breaks, and the half edge."""
    pos = np.asarray(layout.positions, dtype=float)
    half = layout.half_edge or float(np.max(np.abs(pos))) or 1.0
    corners = np.array(list(itertools.product((-half, half), repeat=3)))
    points = []
    for a, b in itertools.combinations(range(8), 2):
        if np.count_nonzero(corners[a] != corners[b]) == 1:
            points += [corners[a], corners[b], [np.nan] * 3]
    return np.array(points), half


def _hover(layout: Layout, i: int, unit: str) -> str:
    p, d = layout.positions[i], layout.directions[i]
    return (
        f"<b>{layout.ids[i]}</b><br>chip {layout.chips[i] or 'none'}, {layout.kinds[i]}"
        f"<br>position ({p[0]:.4g}, {p[1]:.4g}, {p[2]:.4g}) {unit}"
        f"<br>direction ({d[0]:.3f}, {d[1]:.3f}, {d[2]:.3f})"
    )


def figure(layout: Layout, *, title: str | None = None) -> Any:
    """The plotly Figure of `layout` (shown interactively in a notebook)."""
    import plotly.graph_objects as go

    edges, half = _outline(layout)
    arrow = 0.35 * half
    unit = "L/2" if layout.length_unit == "normalised" else layout.length_unit
    pos = np.asarray(layout.positions, dtype=float)
    dirs = np.asarray(layout.directions, dtype=float)
    fig = go.Figure()
    fig.add_trace(
        go.Scatter3d(
            x=edges[:, 0],
            y=edges[:, 1],
            z=edges[:, 2],
            mode="lines",
            name="body outline",
            line={"color": "#999999", "width": 3},
            hoverinfo="skip",
        )
    )
    chip_index = {c: k for k, c in enumerate(layout.chip_ids)}
    groups: dict[tuple[str, str | None], list[int]] = {}
    for i, (chip, kind) in enumerate(zip(layout.chips, layout.kinds)):
        groups.setdefault((kind, chip), []).append(i)
    for (kind, chip), members in groups.items():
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
        name = (
            f"{'gyros' if gyro else 'chip'} {chip}"
            if chip is not None
            else ("gyros" if gyro else "elements")
        )
        # A gyro sits with its IMU's accelerometers: a shorter dashed line, an open marker.
        length = 0.6 * arrow if gyro else arrow
        lines = []
        for i in members:
            lines += [pos[i], pos[i] + length * dirs[i], [np.nan] * 3]
        seg = np.array(lines)
        fig.add_trace(
            go.Scatter3d(
                x=seg[:, 0],
                y=seg[:, 1],
                z=seg[:, 2],
                mode="lines",
                legendgroup=name,
                showlegend=False,
                hoverinfo="skip",
                name=f"{name} directions",
                line={"color": colour, "width": 5, "dash": "dash" if gyro else "solid"},
            )
        )
        tips = pos[members] + length * dirs[members]
        fig.add_trace(
            go.Scatter3d(
                x=tips[:, 0],
                y=tips[:, 1],
                z=tips[:, 2],
                mode="markers",
                legendgroup=name,
                showlegend=False,
                name=f"{name} direction tips",
                marker={"size": 2.5, "color": colour, "symbol": "circle"},
                hovertext=[_hover(layout, i, unit) for i in members],
                hoverinfo="text",
            )
        )
        fig.add_trace(
            go.Scatter3d(
                x=pos[members, 0],
                y=pos[members, 1],
                z=pos[members, 2],
                mode="markers+text",
                name=name,
                legendgroup=name,
                text=[layout.ids[i] for i in members],
                textposition="top center",
                textfont={"size": 10},
                marker={
                    "size": 9 if gyro else 5,
                    "color": colour,
                    "symbol": "diamond-open" if gyro else "circle",
                    "line": {"color": "#000000", "width": 1},
                },
                hovertext=[_hover(layout, i, unit) for i in members],
                hoverinfo="text",
            )
        )
    n_gyro = len(layout.gyro_indices)
    what = f"{layout.n_sensors - n_gyro} accelerometers" + (f", {n_gyro} gyros" if n_gyro else "")
    lim = 1.35 * half
    axis = {"range": [-lim, lim], "zeroline": False}
    fig.update_layout(
        title=title or f"{layout.name}: {what}",
        scene={
            "xaxis": {**axis, "title": f"x [{unit}]"},
            "yaxis": {**axis, "title": f"y [{unit}]"},
            "zaxis": {**axis, "title": f"z [{unit}]"},
            "aspectmode": "cube",
        },
        legend={"itemsizing": "constant"},
        margin={"l": 0, "r": 0, "t": 40, "b": 0},
        template="plotly_white",
    )
    return fig


def write_html(layout: Layout, path: str | os.PathLike[str], *, title: str | None = None) -> None:
    """Write the interactive view of `layout` to `path` (atomically), plotly.js embedded."""
    fig = figure(layout, title=title)
    page = fig.to_html(
        include_plotlyjs=True,
        full_html=True,
        include_mathjax=False,
        config={"displaylogo": False, "responsive": True},
    )
    write_text_atomic(Path(path), page)
