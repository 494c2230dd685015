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
    with atomic_open(target, "wb") as fh:
        fig.savefig(fh, format=target.suffix.lower().lstrip("."), dpi=dpi)
    plt.close(fig)


def _cube_edges(half: float):
    corners = np.array(list(itertools.product((-half, half), repeat=3)))
    for a, b in itertools.combinations(range(8), 2):
        if np.count_nonzero(corners[a] != corners[b]) == 1:
            yield corners[a], corners[b]


def plot_layout(layout: Layout, path: str | os.PathLike[str], *, title: str | None = None) -> None:
    """Draw `layout` in 3-D and save it (atomically) as PNG, PDF or SVG.

    Each element is a dot at its position with an arrow along its sensing
    direction, labelled with its id; chips are labelled once at their centre.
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

    pos = np.asarray(layout.positions)
    dirs = np.asarray(layout.directions)
    half = layout.half_edge or float(np.max(np.abs(pos))) or 1.0
    arrow = 0.35 * half
    fig = plt.figure(figsize=(6.4, 6.0))
    ax = fig.add_subplot(projection="3d")
    for a, b in _cube_edges(half):
        ax.plot(*zip(a, b), color="0.6", linewidth=0.8)
    colours = plt.get_cmap("tab10")
    chip_index = {c: k for k, c in enumerate(layout.chip_ids)}
    for i, sensor in enumerate(layout.ids):
        chip = layout.chips[i]
        colour = colours(chip_index[chip] % 10) if chip is not None else colours(i % 10)
        ax.scatter(*pos[i], color=colour, s=18)
        ax.quiver(*pos[i], *(dirs[i] * arrow), color=colour, arrow_length_ratio=0.25, linewidth=1.2)
        tip = pos[i] + dirs[i] * arrow * 1.15
        ax.text(*tip, sensor, fontsize=7, color=colour)
    for chip, k in chip_index.items():
        centre = pos[layout.chip_members(chip)[0]]
        ax.text(*(centre * 1.12), chip, fontsize=8, weight="bold", color=colours(k % 10))
    lim = 1.35 * half
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_zlim(-lim, lim)
    ax.set_box_aspect((1, 1, 1))
    unit = "L/2" if layout.length_unit == "normalised" else layout.length_unit
    ax.set_xlabel(f"x [{unit}]")
    ax.set_ylabel(f"y [{unit}]")
    ax.set_zlabel(f"z [{unit}]")
    ax.set_title(title or f"{layout.name}: {layout.n_sensors} elements")
    fig.tight_layout()
    save_figure(fig, target, dpi=150)
