"""3-D drawing of a layout: the cube, each element's position and sensing arrow."""

from __future__ import annotations

import itertools
import os
from pathlib import Path

import numpy as np

from gfopt._atomic import atomic_open
from gfopt.errors import GfoptError
from gfopt.layout import Layout

__all__ = ["FIGURE_SUFFIXES", "plot_layout", "save_figure"]

FIGURE_SUFFIXES = (".png", ".pdf", ".svg")


def save_figure(fig, path: str | os.PathLike[str], *, dpi: int = 120) -> None:
    """Save a matplotlib figure atomically in the format its suffix names, then close it."""
    import matplotlib.pyplot as plt

    target = Path(path)
    fmt = target.suffix.lower().lstrip(".")
    # No creation date in PDF and SVG: the same figure gives the same bytes (reproducible results).
    metadata = {"pdf": {"CreationDate": None}, "svg": {"Date": None}}.get(fmt)
    with atomic_open(target, "wb") as fh:
        fig.savefig(fh, format=fmt, dpi=dpi, metadata=metadata)
    plt.close(fig)


#: Chip colours, dark to light (Okabe-Ito), and markers: chips stay apart in greyscale.
_CHIP_COLOURS = ("#000000", "#0072B2", "#CC79A7", "#E69F00", "#D55E00", "#009E73", "#56B4E9")
_CHIP_MARKERS = ("o", "s", "^", "D", "v", "P", "X")


def _cube_edges(half: float):
    corners = np.array(list(itertools.product((-half, half), repeat=3)))
    for a, b in itertools.combinations(range(8), 2):
        if np.count_nonzero(corners[a] != corners[b]) == 1:
            yield corners[a], corners[b]


def _chip_style(k: int | None) -> tuple[str, str]:
    """(colour, marker) of chip number `k`; black dots for elements without a chip."""
    if k is None:
        return "black", "o"
    return _CHIP_COLOURS[k % len(_CHIP_COLOURS)], _CHIP_MARKERS[k % len(_CHIP_MARKERS)]


def _draw_elements(ax, layout: Layout, pos, dirs, arrow: float, chip_index) -> None:
    """A marker, a sensing arrow and the id of each element."""
    for i, sensor in enumerate(layout.ids):
        chip = layout.chips[i]
        # Chips differ in marker shape and lightness (greyscale print), then in hue.
        colour, marker = _chip_style(chip_index[chip] if chip is not None else None)
        ax.scatter(
            *pos[i],
            color=colour,
            marker=marker,
            s=22,
            edgecolors="black",
            linewidths=0.4,
            depthshade=False,
        )
        ax.quiver(*pos[i], *(dirs[i] * arrow), color=colour, arrow_length_ratio=0.25, linewidth=1.0)
        tip = pos[i] + dirs[i] * arrow * 1.18
        ax.text(*tip, sensor, fontsize=6, color="black")


def _separate_labels(fig, ax, *, step_pt: float = 1.5, rounds: int = 60) -> None:
    """Put the labels of a 3-D axes on the page (2-D, where the view projects them) and nudge
    them apart, a little at a time, until no two overlap."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    to_axes = ax.transAxes.inverted()
    texts = []
    for t in list(ax.texts):
        x, y, z = t.get_position_3d()
        hom = ax.get_proj() @ np.array([x, y, z, 1.0])  # the view's projection
        x2, y2 = hom[0] / hom[3], hom[1] / hom[3]
        xa, ya = to_axes.transform(ax.transData.transform((x2, y2)))
        bbox = (
            {"facecolor": "white", "edgecolor": "none", "alpha": 0.7, "pad": 0.5}
            if t.get_bbox_patch() is not None
            else None
        )
        flat = ax.text2D(
            xa,
            ya,
            t.get_text(),
            transform=ax.transAxes,
            fontsize=t.get_fontsize(),
            color=t.get_color(),
            bbox=bbox,
        )
        t.remove()
        texts.append(flat)
    width, height = ax.bbox.width, ax.bbox.height
    dx, dy = step_pt * fig.dpi / 72 / width, step_pt * fig.dpi / 72 / height

    def box(t):
        return t.get_window_extent(renderer).expanded(1.06, 1.12)

    for _ in range(rounds):
        moved = False
        boxes = [box(t) for t in texts]
        for i in range(len(texts)):
            for j in range(i):
                if boxes[i].overlaps(boxes[j]):
                    up = boxes[i].y0 + boxes[i].y1 >= boxes[j].y0 + boxes[j].y1
                    right = boxes[i].x0 + boxes[i].x1 >= boxes[j].x0 + boxes[j].x1
                    x, y = texts[i].get_position()
                    texts[i].set_position((x + (dx if right else -dx), y + (dy if up else -dy)))
                    boxes[i] = box(texts[i])
                    moved = True
        if not moved:
            return


def _label_chips(ax, layout: Layout, pos, chip_index) -> None:
    """Each chip's name at its centre, and a legend of the chips' markers."""
    for chip, k in chip_index.items():
        centre = pos[layout.chip_members(chip)[0]]
        ax.text(
            *(centre * 1.14),
            chip,
            fontsize=7,
            color="black",
            bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.7, "pad": 0.5},
        )
        colour, marker = _chip_style(k)
        ax.scatter(
            [],
            [],
            [],
            color=colour,
            marker=marker,
            edgecolors="black",
            linewidths=0.4,
            label=f"chip {chip}",
        )
    if chip_index:
        ax.legend(
            loc="upper left",
            ncol=min(4, len(chip_index)),
            fontsize=6,
            handletextpad=0.2,
            columnspacing=0.8,
            borderaxespad=0.0,
        )


def _frame(ax, layout: Layout, half: float, title: str | None) -> None:
    """Equal axes around the cube, labelled in the layout's unit, and the title."""
    lim = 1.35 * half
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_zlim(-lim, lim)
    ax.set_box_aspect((1, 1, 1), zoom=0.86)
    unit = "L/2" if layout.length_unit == "normalised" else layout.length_unit
    ax.set_xlabel(f"x [{unit}]")
    ax.set_ylabel(f"y [{unit}]")
    ax.set_zlabel(f"z [{unit}]")
    ax.set_title(title or f"{layout.name}: {layout.n_sensors} elements")


def plot_layout(layout: Layout, path: str | os.PathLike[str], *, title: str | None = None) -> None:
    """Draw `layout` in 3-D and save it (atomically) as PNG, PDF or SVG.

    Each element is a marker at its position with an arrow along its sensing
    direction, labelled with its id; chips are labelled once at their centre
    and told apart by marker shape and lightness as well as hue, so that the
    drawing reads in greyscale print.  Drawn in gfopt's print style
    (:mod:`gfopt.export.style`), one column wide.
    """
    target = Path(path)
    suffix = target.suffix.lower()
    if suffix not in FIGURE_SUFFIXES:
        raise GfoptError(
            f"unknown figure type {suffix or '(none)'}; use {', '.join(FIGURE_SUFFIXES)}",
            where=str(target),
        )
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gfopt.export.style import COLUMN_WIDTH_IN, print_style

    pos = np.asarray(layout.positions)
    dirs = np.asarray(layout.directions)
    half = layout.half_edge or float(np.max(np.abs(pos))) or 1.0
    chip_index = {c: k for k, c in enumerate(layout.chip_ids)}
    with print_style():
        fig = plt.figure(figsize=(COLUMN_WIDTH_IN, COLUMN_WIDTH_IN))
        ax = fig.add_subplot(projection="3d")
        for a, b in _cube_edges(half):
            ax.plot(*zip(a, b), color="0.7", linewidth=0.6, linestyle="-", marker="")
        _draw_elements(ax, layout, pos, dirs, 0.35 * half, chip_index)
        _label_chips(ax, layout, pos, chip_index)
        _frame(ax, layout, half, title)
        _separate_labels(fig, ax)
        save_figure(fig, target, dpi=300)
