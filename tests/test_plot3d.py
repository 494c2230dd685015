"""`gfopt plot LAYOUT -o FILE.html`: a self-contained interactive page, checked in a real browser."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from gfopt import catalogue
from gfopt.cli import run
from gfopt.export.plot3d import CHIP_COLOURS, GYRO_COLOUR, figure

from helpers import in_ci

#: The Debian package that gives the browser.
BROWSER_PACKAGE = "chromium"


def _page_data(path: Path) -> list[dict]:
    """The traces as plotly.js gets them (the JSON argument of Plotly.newPlot)."""
    text = path.read_text()
    match = re.search(r'Plotly\.newPlot\(\s*"[^"]+",\s*(\[.*?\]),\s*\{', text, re.DOTALL)
    assert match, "no Plotly.newPlot call in the page"
    return json.loads(match.group(1))


def test_cli_writes_a_self_contained_page(tmp_path):
    out = tmp_path / "layout.html"
    assert run(["plot", "hm2017-proposed", "-o", str(out)]) == 0
    text = out.read_text()
    # plotly.js is inside the page: no script is loaded from anywhere.
    assert "<script src" not in text.replace(" ", "")
    assert len(text) > 3_000_000 and "plotly.js v" in text
    traces = _page_data(out)
    lay = catalogue.load("hm2017-proposed")
    hover = " ".join(h for t in traces for h in t.get("hovertext") or [])
    for sensor, chip in zip(lay.ids, lay.chips):
        assert f"<b>{sensor}</b><br>chip {chip}, accelerometer" in hover
    names = [t["name"] for t in traces if t.get("showlegend", True)]
    assert names == ["body outline", "chip c1", "chip c2", "chip c3", "chip c4"]


def test_png_still_goes_to_the_static_figure(tmp_path):
    out = tmp_path / "layout.png"
    assert run(["plot", "hm2017-proposed", "-o", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_positions_directions_and_outline():
    lay = catalogue.load("hm2017-proposed")
    fig = figure(lay)
    outline = fig.data[0]
    xyz = np.column_stack([outline.x, outline.y, outline.z]).astype(float)
    segments = xyz.reshape(-1, 3, 3)[:, :2]
    assert len(segments) == 12  # the cube's edges
    assert np.allclose(np.abs(segments), 1.0)  # half edge 1 (L/2 = 1)
    markers = [t for t in fig.data if t.mode == "markers+text"]
    got = {s: p for t in markers for s, p in zip(t.text, zip(t.x, t.y, t.z))}
    for i, sensor in enumerate(lay.ids):
        assert np.allclose(got[sensor], lay.positions[i])
    by_name = {t.name: t for t in fig.data}
    for t in markers:
        line = by_name[f"{t.name} directions"]
        seg = np.column_stack([line.x, line.y, line.z]).astype(float).reshape(-1, 3, 3)
        assert len(seg) == len(t.text)
        for sensor, (start, end, _) in zip(t.text, seg):
            i = lay.index(sensor)
            step = (end - start) / np.linalg.norm(end - start)
            assert np.allclose(start, lay.positions[i]) and step @ lay.directions[i] > 0.999


def test_gyros_are_drawn_apart():
    lay = catalogue.load("mimu4444-corners")
    fig = figure(lay)
    markers = [t for t in fig.data if t.mode == "markers+text"]
    gyro = [t for t in markers if t.name.startswith("gyros")]
    acc = [t for t in markers if t.name.startswith("chip")]
    assert sum(len(t.x) for t in gyro) == len(lay.gyro_indices) == 24
    assert sum(len(t.x) for t in acc) == 24
    assert {t.marker.symbol for t in gyro} == {"diamond-open"} and {
        t.marker.color for t in gyro
    } == {GYRO_COLOUR}
    assert {t.marker.symbol for t in acc} == {"circle"} and GYRO_COLOUR not in {
        t.marker.color for t in acc
    }
    dashes = {t.name: t.line.dash for t in fig.data if t.name.endswith(" directions")}
    assert all(d == "dash" for n, d in dashes.items() if n.startswith("gyros"))
    assert all(d == "solid" for n, d in dashes.items() if n.startswith("chip"))
    assert "24 accelerometers, 24 gyros" in fig.layout.title.text


def _browser() -> str:
    found = shutil.which("chromium") or shutil.which("chromium-browser")
    if found:
        return found
    message = (
        f"chromium not found: install the Debian package {BROWSER_PACKAGE} "
        "(bash .ci/install-browser.sh)"
    )
    if in_ci():
        pytest.fail(f"CI=true and {message}", pytrace=False)
    pytest.skip(message)


def _screenshot(page: Path, png: Path) -> np.ndarray:
    """Load `page` in headless Chromium with every network request refused; the RGB pixels."""
    subprocess.run(
        [
            _browser(),
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--use-angle=swiftshader",
            "--enable-unsafe-swiftshader",
            "--hide-scrollbars",
            "--window-size=900,700",
            # Offline: no proxy to reach, no name resolves.
            "--proxy-server=127.0.0.1:9",
            "--host-resolver-rules=MAP * ~NOTFOUND",
            "--virtual-time-budget=8000",
            f"--user-data-dir={png.parent / 'profile'}",
            f"--screenshot={png}",
            page.as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=240,
        check=True,
    )
    import matplotlib.image

    return (matplotlib.image.imread(png)[:, :, :3] * 255).round().astype(int)


def _pixels_near(image: np.ndarray, colour: str, tol: int = 40) -> int:
    rgb = np.array([int(colour[i : i + 2], 16) for i in (1, 3, 5)])
    return int(np.count_nonzero(np.abs(image - rgb).max(axis=2) <= tol))


@pytest.mark.slow
def test_the_page_draws_in_a_real_browser_offline(tmp_path):
    page = tmp_path / "mimu.html"
    assert run(["plot", "mimu4444-corners", "-o", str(page)]) == 0
    image = _screenshot(page, tmp_path / "shot.png")
    height, width, _ = image.shape
    assert (height, width) == (700, 900)
    # The 3-D scene is the left part of the page; the legend (SVG, drawn even without
    # WebGL) is on the right.  The scene must show the elements and the outline.
    scene = image[60:, : int(0.72 * width)]
    not_white = np.count_nonzero(scene.min(axis=2) < 200)
    assert not_white > 0.01 * scene.shape[0] * scene.shape[1], "the scene is blank"
    assert _pixels_near(scene, GYRO_COLOUR) > 300, "no gyro markers drawn"
    assert _pixels_near(scene, CHIP_COLOURS[1]) > 100, "no accelerometer of chip 2 drawn"
    assert _pixels_near(scene, "#999999", tol=12) > 200, "no body outline drawn"


@pytest.mark.parametrize("ci", ["true", ""])
def test_a_missing_browser_fails_in_ci_and_names_the_package(tmp_path, ci):
    import os
    import sys

    empty = tmp_path / "bin"  # a PATH on which no browser is found
    empty.mkdir()
    env = {**os.environ, "PATH": str(empty), "CI": ci}
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "pytest",
            "-q",
            "-p",
            "no:xdist",
            "-p",
            "no:cacheprovider",
            "-rs",
            f"{Path(__file__)}::test_the_page_draws_in_a_real_browser_offline",
        ],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=300,
    )
    out = proc.stdout + proc.stderr
    assert f"install the Debian package {BROWSER_PACKAGE}" in out, out[-2000:]
    if ci:
        assert proc.returncode == 1 and "1 failed" in out and "skipped" not in out, out[-2000:]
    else:
        assert proc.returncode == 0 and "1 skipped" in out, out[-2000:]
