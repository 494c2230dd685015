"""`.mat` files: a layout's source and reported values survive export and import; the shapes
MATLAB sees; simulation runs and sweep results exported too."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.io

from gfopt import catalogue
from gfopt.export.matlab import run_variables, write_mat, write_run_mat, write_sweep_mat
from gfopt.interchange import read_layout
from helpers import run_cli

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("name", ["hm2017-proposed", "hm2017-a1", "mimu4444-corners"])
def test_source_reported_and_notes_survive_export_and_import(tmp_path, name):
    layout = catalogue.load(name)
    assert layout.source  # the catalogue says where each layout comes from
    path = tmp_path / "x.mat"
    done = run_cli("export", name, "--format", "mat", "-o", path)
    assert done.returncode == 0, done.stderr
    back = read_layout(path)
    assert dict(back.source) == dict(layout.source)
    assert dict(back.reported) == dict(layout.reported)
    assert back.notes == layout.notes
    assert back.content_hash() == layout.content_hash()
    assert back == layout


def test_what_matlab_sees_column_cells_and_json_text(tmp_path):
    layout = catalogue.load("hm2017-proposed")
    write_mat(layout, tmp_path / "x.mat")
    raw = scipy.io.loadmat(tmp_path / "x.mat")  # as MATLAB's load gives it, unsimplified
    n = layout.n_sensors
    for field in ("ids", "chips", "kinds"):
        assert raw[field].shape == (n, 1), field  # a column cell, one element a row
        assert raw[field].dtype == object
    assert [str(c[0][0]) for c in raw["ids"]] == list(layout.ids)
    assert raw["positions"].shape == (n, 3) and raw["J"].shape == (n, 6)
    assert json.loads(str(raw["source"][0])) == dict(layout.source)
    assert json.loads(str(raw["reported"][0])) == dict(layout.reported)


def test_a_mat_file_with_bad_source_is_one_error(tmp_path):
    layout = catalogue.load("hm2017-proposed")
    write_mat(layout, tmp_path / "x.mat")
    data = scipy.io.loadmat(tmp_path / "x.mat")
    data["source"] = "not json"
    scipy.io.savemat(tmp_path / "y.mat", {k: v for k, v in data.items() if not k.startswith("__")})
    done = run_cli("show", tmp_path / "y.mat")
    assert done.returncode == 2
    assert "'source' must be a JSON object as text" in done.stderr
    assert str(tmp_path / "y.mat") in done.stderr


def test_a_simulation_run_exports_to_mat(tmp_path):
    from gfopt.simulate import estimate, layout_in_metres, simulate
    from gfopt.simulate._output import run_columns, write_run_csv

    nominal = layout_in_metres(catalogue.load("hm2017-proposed"))
    run = simulate(nominal, "tumble", 0.5, 100.0, 3)
    est = estimate(nominal, run.readings, 100.0)
    write_run_mat(run, est, tmp_path / "run.mat")
    data = scipy.io.loadmat(tmp_path / "run.mat", simplify_cells=True)
    cols = run_columns(run, est)
    assert data["format"] == "gfopt-run" and data["scenario"] == "tumble" and data["seed"] == 3
    assert list(data["columns"]) == list(cols)
    assert data["data"].shape == (len(run.t), len(cols))
    for j, name in enumerate(cols):
        np.testing.assert_array_equal(data["data"][:, j], np.asarray(cols[name], dtype=float))
    assert data["layout"]["name"] == nominal.name
    assert list(data["layout"]["ids"]) == list(nominal.ids)
    # the same numbers as the CSV the command writes
    write_run_csv(run, est, tmp_path / "run.csv")
    csv = np.loadtxt(tmp_path / "run.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(data["data"], csv, rtol=1e-9, atol=1e-12)
    assert set(run_variables(run, est)) >= {"columns", "data", "layout"}


def fake_rows(spec, version):
    from gfopt.sweep import KINDS

    kind = KINDS[spec.kind]
    rows = []
    for task in spec.tasks(version):
        row = {"index": task.index, "key": task.key, "status": "ok", "error": None, **task.params}
        row.update({c.name: None for c in kind.results})
        row.update(
            name=task.params["layout"],
            n_sensors=12 + task.index,
            kappa=1.5 + task.index,
            decoupled_angular=task.index != 1,
            seconds=0.25,
            worker="w",
            jax_compiles=0,
            jax_cache_hits=0,
            code_version=version,
        )
        rows.append(row)
    return rows


def test_sweep_results_export_to_mat(tmp_path):
    from gfopt.sweep import code_version, parse_spec
    from gfopt.sweep._store import ResultTable

    spec = parse_spec(
        'name = "tab"\ntask = "table"\n[grid]\n'
        'layout = ["hm2017-proposed", "hm2017-a2", "hm2017-a3"]\n'
    )
    out = tmp_path / "sweep"
    table = ResultTable(out, spec.task_kind)
    for row in reversed(fake_rows(spec, code_version())):
        table.add(row)
    table.flush()
    (out / "provenance.json").write_text(json.dumps({"spec": spec.as_dict(), "runs": []}))
    write_sweep_mat(out, tmp_path / "s.mat")
    data = scipy.io.loadmat(tmp_path / "s.mat", simplify_cells=True)
    res = data["results"]
    assert data["format"] == "gfopt-sweep"
    assert list(res["index"]) == [0, 1, 2]  # grid order
    assert list(res["layout"]) == ["hm2017-proposed", "hm2017-a2", "hm2017-a3"]
    assert list(res["kappa"]) == [1.5, 2.5, 3.5]
    assert list(res["decoupled_angular"]) == [True, False, True]
    assert np.isnan(res["gdop"]).all()  # empty cells are NaN
    assert json.loads(data["spec"])["task"] == "table"
    raw = scipy.io.loadmat(tmp_path / "s.mat")
    assert raw["results"]["kappa"][0, 0].shape == (3, 1)


def test_gfopt_sweep_mat_option(tmp_path):
    """A sweep whose tasks are all done starts no cluster; --mat writes its table."""
    from gfopt.sweep import code_version, load_spec
    from gfopt.sweep._store import ResultTable

    spec_path = tmp_path / "tab.toml"
    spec_path.write_text(
        'name = "tab"\ntask = "table"\n[grid]\nlayout = ["hm2017-proposed", "hm2017-a2"]\n'
    )
    spec = load_spec(spec_path)
    out = tmp_path / "out"
    table = ResultTable(out, spec.task_kind)
    for row in fake_rows(spec, code_version()):
        table.add(row)
    table.flush()
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "gfopt",
            "sweep",
            str(spec_path),
            "-o",
            str(out),
            "--mat",
            str(tmp_path / "t.mat"),
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    assert "2 already done" in done.stdout
    data = scipy.io.loadmat(tmp_path / "t.mat", simplify_cells=True)
    assert list(data["results"]["layout"]) == ["hm2017-proposed", "hm2017-a2"]
    bad = subprocess.run(
        [
            sys.executable,
            "-m",
            "gfopt",
            "sweep",
            str(spec_path),
            "-o",
            str(out),
            "--mat",
            str(tmp_path / "t.csv"),
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert bad.returncode == 2 and "must end in .mat" in bad.stderr


def test_gfopt_simulate_writes_a_run_mat_like_its_csv(tmp_path):
    """`gfopt simulate -o RUN.mat` holds the same columns and values as `-o RUN.csv`."""
    import pandas as pd

    args = [
        "simulate",
        "hm2017-proposed",
        "--scenario",
        "rotating-table",
        "--duration",
        "2",
        "--seed",
        "3",
    ]
    for name in ("run.mat", "run.csv"):
        done = run_cli(*args, "-o", tmp_path / name)
        assert done.returncode == 0, done.stderr
    m = scipy.io.loadmat(tmp_path / "run.mat", simplify_cells=True)
    table = pd.read_csv(tmp_path / "run.csv", comment="#")
    names = list(m["columns"])
    assert names == list(table.columns)
    np.testing.assert_allclose(m["data"], table.to_numpy(dtype=float), rtol=1e-9, atol=1e-12)
    assert m["format"] == "gfopt-run" and m["scenario"] == "rotating-table"
