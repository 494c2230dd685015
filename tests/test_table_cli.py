"""`gfopt table`: any mix of layouts, columns, digits, LaTeX/HTML/CSV/JSON, simulated errors."""

from __future__ import annotations

import csv
import io
import json
import math
import re

import numpy as np
import pytest

from gfopt import catalogue
from gfopt.errors import GfoptError
from gfopt.export.layout_table import SimulationSpec, layout_table, simulated_errors
from gfopt.export.matlab import write_mat
from gfopt.interchange import write_layout
from helpers import random_layout, run_cli


def _gdop_parts(layout):
    """GDOP and parts from J built here with numpy (independent of gfopt.geometry)."""
    r, th = np.asarray(layout.positions), np.asarray(layout.directions)
    J = np.hstack([np.cross(r, th), th])
    G = np.linalg.inv(J.T @ J)
    return np.linalg.cond(J), math.sqrt(np.trace(G)), math.sqrt(np.trace(G[:3, :3]))


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """The same kinds of input a user mixes: a JSON, a CSV and a .mat layout file."""
    folder = tmp_path_factory.mktemp("layouts")
    odd = random_layout(np.random.default_rng(3), 9, name="odd_name&50%")
    write_layout(odd, folder / "odd.json")
    write_layout(catalogue.load("hm2017-a1"), folder / "a1.csv")
    write_mat(catalogue.load("hm2017-a3"), folder / "a3.mat")
    return folder, odd


def test_csv_and_json_carry_full_precision_of_a_mix_of_inputs(files):
    folder, odd = files
    specs = [
        "hm2017-proposed",
        str(folder / "odd.json"),
        str(folder / "a1.csv"),
        str(folder / "a3.mat"),
    ]
    rows = list(csv.DictReader(io.StringIO(layout_table(specs, "csv"))))
    assert [r["name"] for r in rows] == [
        "hm2017-proposed",
        "odd_name&50%",
        "hm2017-a1",
        "hm2017-a3",
    ]
    layouts = [
        catalogue.load("hm2017-proposed"),
        odd,
        catalogue.load("hm2017-a1"),
        catalogue.load("hm2017-a3"),
    ]
    for row, layout in zip(rows, layouts):
        kappa, gdop, gdop_ang = _gdop_parts(layout)
        assert float(row["kappa"]) == pytest.approx(kappa, rel=1e-12)
        assert float(row["gdop"]) == pytest.approx(gdop, rel=1e-13)
        assert float(row["gdop_angular"]) == pytest.approx(gdop_ang, rel=1e-13)
        assert int(row["n"]) == layout.n_sensors
    assert rows[0]["coupling"] == "non-recursive" and rows[0]["decided"] == "exact"
    assert rows[1]["decided"].startswith("numeric (residual")
    assert float(rows[0]["gap"]) == pytest.approx(0, abs=1e-12)
    data = json.loads(layout_table(specs, "json", columns="gdop,coupling"))
    assert [set(d) for d in data] == [{"name", "gdop", "coupling"}] * 4
    assert data[1]["gdop"] == float(rows[1]["gdop"])  # repr round-trips: the same float


def test_text_formats_share_decimals_per_column_and_sort(files):
    folder, _ = files
    specs = ["hm2017-a1", "hm2017-a2", "hm2017-a3", "hm2017-proposed", str(folder / "odd.json")]
    text = layout_table(specs, "markdown", columns="kappa,gdop,gap", sort="gdop", digits=4)
    body = [line.split("|")[1:-1] for line in text.splitlines()[2:]]
    gdops = [float(c[2]) for c in body]
    assert gdops == sorted(gdops)
    for j in (1, 2, 3):
        places = {len(c[j].strip().split(".")[1]) for c in body}
        assert len(places) == 1, (j, body)
        biggest = max(abs(float(c[j])) for c in body)
        significant = len(f"{biggest:.{places.pop()}f}".replace(".", "").lstrip("0"))
        assert significant == 4


def test_latex_is_booktabs_escaped_with_units_caption_label_and_bold(files):
    folder, _ = files
    text = layout_table(
        ["hm2017-proposed", "hm2017-a1", str(folder / "odd.json")],
        "latex",
        caption="Layouts & their GDOP",
        label="tab:layouts",
        bold_best=True,
        columns="n,kappa,gdop",
    )
    lines = text.splitlines()
    assert lines[:4] == [
        r"\begin{table}",
        r"\centering",
        r"\caption{Layouts \& their GDOP}",
        r"\label{tab:layouts}",
    ]
    assert r"\toprule" in lines and r"\midrule" in lines and r"\bottomrule" in lines
    assert r"layout & $N$ & $\kappa$ & GDOP \\" in lines
    assert any(line.startswith(r"odd\_name\&50\% & 9 &") for line in lines)
    assert r"hm2017-a1 & 6 & \textbf{1.000} & 1.732 \\" in lines
    assert r"hm2017-proposed & 12 & 1.414 & \textbf{1.061} \\" in lines
    html = layout_table(["hm2017-a1", str(folder / "odd.json")], "html", caption="x < y")
    assert "<caption>x &lt; y</caption>" in html and "odd_name&amp;50%" in html


def test_simulated_columns_match_the_noise_prediction():
    """Static unit, ADXL345 noise: the p error is the noise through S (GDOP's argument)."""
    spec = SimulationSpec(scenario="static", seeds=2, edge_m=0.05, duration_s=2.0)
    layout = catalogue.load("hm2017-proposed")
    errors = simulated_errors(layout, spec)
    from gfopt.simulate import SensorModel, layout_in_metres, layout_matrices

    m = layout_in_metres(layout, 0.05)
    _, _, S, _ = layout_matrices(m)
    model = SensorModel.adxl345()
    var = model.noise_std(m, 100.0) ** 2 + model.lsb**2 / 12
    assert errors["rms_p"] == pytest.approx(math.sqrt(np.sum((S[3:] ** 2) @ var)), rel=0.15)
    pred_wdot = math.sqrt(np.sum((S[:3] ** 2) @ var))
    assert errors["rms_wdot"] == pytest.approx(pred_wdot, rel=0.15)
    # At rest the rate is unobservable but wdot is not; its bound is the weighted least
    # squares covariance, below (chips' z axes are noisier) and near the unweighted prediction.
    Jw = (
        np.hstack(
            [np.cross(np.asarray(m.positions), np.asarray(m.directions)), np.asarray(m.directions)]
        )
        / np.sqrt(var)[:, None]
    )
    wls = math.sqrt(np.trace(np.linalg.inv(Jw.T @ Jw)[:3, :3]))
    assert errors["crb_wdot"] == pytest.approx(wls, rel=1e-9)
    assert errors["crb_wdot"] <= pred_wdot
    text = layout_table(["hm2017-proposed"], "csv", simulate=spec, columns="rms_wdot,rms_p")
    row = next(csv.DictReader(io.StringIO(text)))
    assert float(row["rms_p"]) == errors["rms_p"]  # seeded: the same numbers again


@pytest.mark.parametrize(
    "kwargs,message",
    [
        ({"columns": "kappa,nope"}, "--columns: unknown column nope"),
        ({"columns": "rms_w"}, "--columns: rms_w need --simulate"),
        ({"sort": "gdop", "columns": "kappa"}, "--sort: not a column"),
        ({"caption": "x", "fmt": "csv"}, "--caption: applies to --format latex or html"),
        ({"fmt": "rtf"}, "--format: unknown format 'rtf'"),
        ({"simulate": SimulationSpec(scenario="csv")}, "--simulate: unknown scenario 'csv'"),
    ],
)
def test_bad_options(kwargs, message):
    fmt = kwargs.pop("fmt", "markdown")
    with pytest.raises(GfoptError, match=re.escape(message)):
        layout_table(["hm2017-a1"], fmt, **kwargs)


def test_cli_writes_the_file_and_bad_input_writes_nothing(tmp_path):
    out = tmp_path / "t.tex"
    done = run_cli(
        "table", "hm2017-a1", "hm2017-proposed", "--format", "latex", "--bold-best", "-o", out
    )
    assert done.returncode == 0, done.stderr
    assert out.read_text().startswith("\\begin{tabular}")
    broken = tmp_path / "broken.json"
    broken.write_text("{")
    bad = tmp_path / "bad.tex"
    done = run_cli("table", "hm2017-a1", broken, "-o", bad)
    assert done.returncode == 2 and not bad.exists()
    assert done.stderr.strip().splitlines() == [
        f"gfopt: error: {broken}: is not valid JSON (line 1, column 2: Expecting property name "
        "enclosed in double quotes)"
    ]


def test_a_layout_gfopt_cannot_analyse_is_named(tmp_path):
    import json as _json

    path = tmp_path / "flat.json"
    sensors = [
        {"id": f"a{i}", "chip": None, "position": [0, 0, i / 10], "direction": [1, 0, 0]}
        for i in range(6)
    ]
    path.write_text(
        _json.dumps(
            {
                "format": "gfopt-layout",
                "version": 1,
                "name": "flat",
                "length_unit": "normalised",
                "sensors": sensors,
            }
        )
    )
    with pytest.raises(GfoptError, match=re.escape(f"{path}: layout flat: regression matrix J")):
        layout_table(["hm2017-a1", str(path)], "csv")
