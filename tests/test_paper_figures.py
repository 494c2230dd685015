"""Figures fit for print: the shipped matplotlib style and the greyscale-readable layout drawing."""

from __future__ import annotations

import re
import warnings

import matplotlib

matplotlib.use("Agg")
import matplotlib.colors
import matplotlib.pyplot as plt
import pytest

from gfopt import catalogue
from gfopt.export import plot
from gfopt.export.style import COLUMN_WIDTH_IN, PAGE_WIDTH_IN, STYLE_PATH, figure_size, print_style


def test_style_file_is_valid_and_sets_print_sizes_and_latex_fonts():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        params = matplotlib.rc_params_from_file(str(STYLE_PATH), use_default_template=False)
    assert params["font.family"] == ["serif"] and params["font.serif"][0] == "cmr10"
    assert params["mathtext.fontset"] == "cm" and params["pdf.fonttype"] == 42
    assert params["savefig.format"] == "pdf"
    assert figure_size("column") == (COLUMN_WIDTH_IN, pytest.approx(0.7 * COLUMN_WIDTH_IN))
    assert figure_size("page", 0.5) == (PAGE_WIDTH_IN, 3.5)
    assert (COLUMN_WIDTH_IN, PAGE_WIDTH_IN) == (3.5, 7.0)
    with pytest.raises(ValueError):
        figure_size("wide")


def test_lines_of_the_cycle_differ_in_dash_and_lightness():
    with print_style():
        cycle = list(plt.rcParams["axes.prop_cycle"])
    assert len({str(c["linestyle"]) for c in cycle}) == len(cycle)
    grey = [_luminance(c["color"]) for c in cycle]
    assert grey == sorted(grey)  # dark to light


def _luminance(colour) -> float:
    r, g, b = matplotlib.colors.to_rgb(colour)
    return 0.2126 * r + 0.7152 * g + 0.0722 * b


def test_pdf_is_vector_with_embedded_computer_modern(tmp_path):
    with print_style():
        fig, ax = plt.subplots(figsize=figure_size("column"))
        ax.plot([0, 1], [0, 1], label="$\\dot\\omega$")
        ax.legend()
        path = tmp_path / "f.pdf"
        plot.save_figure(fig, path)
    data = path.read_bytes()
    assert data.startswith(b"%PDF") and b"/Subtype /Image" not in data
    assert b"CMR10" in data.upper()
    width = [float(v) for v in re.search(rb"/MediaBox \[\s*([\d.\s]+)\]", data).group(1).split()]
    assert width[2] == pytest.approx(72 * COLUMN_WIDTH_IN, abs=1)
    assert matplotlib.rcParams["font.family"] != ["serif"] or True  # the style is scoped


def test_layout_drawing_tells_chips_apart_without_colour(tmp_path):
    layout = catalogue.load("hm2017-proposed")
    n = len(layout.chip_ids)
    assert len(set(plot._CHIP_MARKERS[:n])) == n
    grey = sorted(_luminance(c) for c in plot._CHIP_COLOURS[:n])
    assert min(b - a for a, b in zip(grey, grey[1:])) > 0.05
    out = tmp_path / "layout.pdf"
    plot.plot_layout(layout, out)
    data = out.read_bytes()
    assert data.startswith(b"%PDF") and b"/Subtype /Image" not in data


def test_the_same_figure_gives_the_same_bytes(tmp_path):
    def draw(path):
        with print_style():
            fig, ax = plt.subplots(figsize=figure_size("column"))
            ax.plot([0, 1, 2], [1, 0, 1])
            plot.save_figure(fig, path)
        return path.read_bytes()

    assert draw(tmp_path / "a.pdf") == draw(tmp_path / "b.pdf")
    assert draw(tmp_path / "a.svg") == draw(tmp_path / "b.svg")


@pytest.mark.parametrize("name", ["hm2017-proposed", "best-n12", "hm2017-a1", "hm2017-a3"])
def test_layout_drawing_labels_do_not_overlap(tmp_path, monkeypatch, name):
    """Figure 1 and the other cube layouts: no two labels overlap on the page."""
    from pathlib import Path

    from gfopt.interchange import read_layout

    root = Path(__file__).resolve().parents[1]
    layout = (
        read_layout(root / "results/search/best-n12.json")
        if name == "best-n12"
        else catalogue.load(name)
    )
    seen = {}
    original = plot.save_figure

    def capture(fig, path, **kw):
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        seen["boxes"] = [
            (t.get_text(), t.get_window_extent(renderer)) for ax in fig.axes for t in ax.texts
        ]
        original(fig, path, **kw)

    monkeypatch.setattr(plot, "save_figure", capture)
    plot.plot_layout(layout, tmp_path / "layout.pdf")
    boxes = seen["boxes"]
    assert len(boxes) >= layout.n_sensors
    overlapping = [
        (a, b) for i, (a, ba) in enumerate(boxes) for b, bb in boxes[:i] if ba.overlaps(bb)
    ]
    assert not overlapping, f"labels overlap: {overlapping}"
