"""The core commands through a real subprocess, and every bad-input case."""

from __future__ import annotations

import json

import pytest
from helpers import run_cli

from gfopt.catalogue import load
from gfopt.export.tables import format_records
from gfopt.interchange import layout_to_dict, read_layout


def test_help_for_every_command():
    for command in ("catalogue", "show", "equations", "export", "plot"):
        result = run_cli(command, "--help")
        assert result.returncode == 0 and "Usage" in result.stdout, command


def test_catalogue_json_and_other_formats():
    result = run_cli("catalogue", "--format", "json")
    assert result.returncode == 0, result.stderr
    entries = json.loads(result.stdout)
    assert [e["name"] for e in entries][0] == "hm2017-proposed"
    for entry in entries:
        assert {"name", "n_sensors", "kappa", "gdop", "decoupled", "gdop_bound"} <= set(entry)
        assert set(entry["decoupled"]) == {"angular", "linear"}
    proposed = entries[0]
    assert proposed["n_sensors"] == 12 and proposed["decoupled"] == {
        "angular": True,
        "linear": True,
    }
    assert abs(proposed["gdop"] - 1.0606601717798212) < 1e-12
    table = run_cli("catalogue")
    assert table.returncode == 0 and "hm2017-a3" in table.stdout
    # The other formats render the same records (checked in-process to save start-ups).
    for fmt, marker in (
        ("csv", "name,accelerometers,gyros"),
        ("markdown", "|---"),
        ("latex", r"\begin{tabular}"),
    ):
        assert marker in format_records(entries, fmt), fmt


def test_show_and_equations(tmp_path):
    result = run_cli("show", "hm2017-a2", "--json")
    record = json.loads(result.stdout)
    assert record["decoupled"] == {"angular": False, "linear": True}
    assert record["equations"]["wdot_x"] == "-w_y*w_z + (a5 + a6)/L"
    text = run_cli("show", "hm2017-proposed").stdout
    assert "kappa       1.414214" in text and "wdot_x = (-a11 - a13" in text
    eq = json.loads(run_cli("equations", "hm2017-proposed", "--format", "json").stdout)
    assert set(eq) == {"wdot_x", "wdot_y", "wdot_z", "a_x", "a_y", "a_z"}
    assert eq["a_x"] == "(-a12 + a22 + a32 - a42)/4"
    latex = run_cli("equations", "hm2017-proposed", "--format", "latex").stdout
    assert r"\dot{\omega}_z" in latex


def test_export_round_trip_and_a_file_as_layout(tmp_path):
    out = tmp_path / "p.json"
    assert run_cli("export", "hm2017-proposed", "-o", out).returncode == 0
    assert read_layout(out) == load("hm2017-proposed")
    csv = tmp_path / "p.csv"
    assert run_cli("export", str(out), "--format", "csv", "-o", csv).returncode == 0
    assert read_layout(csv).geometry_equal(load("hm2017-proposed"))
    metric = tmp_path / "m.json"
    assert run_cli("export", "hm2017-a1", "--edge", "0.05", "-o", metric).returncode == 0
    assert read_layout(metric).cube_edge == 0.05
    shown = json.loads(run_cli("show", str(csv), "--json").stdout)
    assert shown["decoupled"] == {"angular": True, "linear": True}


def test_plot_writes_png_and_pdf(tmp_path):
    for suffix, magic in ((".png", b"\x89PNG"), (".pdf", b"%PDF")):
        path = tmp_path / f"layout{suffix}"
        result = run_cli("plot", "hm2017-proposed", "-o", path)
        assert result.returncode == 0, result.stderr
        assert path.read_bytes()[:4] == magic


def _sensors(n=6):
    """Six tangential face-centre sensors (full rank)."""
    faces = [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)]
    dirs = [(0, 1, 0), (0, 0, 1), (0, 0, 1), (1, 0, 0), (1, 0, 0), (0, 1, 0)]
    return [
        {"id": f"a{i + 1}", "chip": None, "position": list(p), "direction": list(d)}
        for i, (p, d) in enumerate(zip(faces[:n], dirs[:n]))
    ]


def _layout_json(sensors):
    return {"format": "gfopt-layout", "version": 1, "name": "t", "sensors": sensors}


def _with(index, **changes):
    sensors = _sensors()
    sensors[index].update(changes)
    return _layout_json(sensors)


BAD_JSON = {
    "missing_field.json": (
        _layout_json([{k: v for k, v in s.items() if k != "direction"} for s in _sensors()]),
        'sensor a1: missing field "direction"',
    ),
    "short_vector.json": (_with(2, position=[1, 0]), "sensor a3: position has 2 components"),
    "nan.json": ("NAN", "sensor a2: position is not finite"),
    "inf.json": ("INF", "sensor a2: direction is not finite"),
    "zero_direction.json": (_with(4, direction=[0, 0, 0]), "sensor a5: direction is zero"),
    "non_numeric.json": (_with(1, position=[1, "two", 0]), "sensor a2: position must be a number"),
    "duplicate.json": (_with(3, id="a1"), "sensor a1: duplicate id"),
    "too_few.json": (_layout_json(_sensors(5)), "5 sensors given; at least 6"),
    "rank_deficient.json": (
        _layout_json([dict(s, position=[0, 0, 0]) for s in _sensors()]),
        "regression matrix J has rank 3 < 6",
    ),
    "ill_conditioned.json": (  # kappa 7e6 > KAPPA_LIMIT: refused, not silently analysed
        "TINY",
        "rank 3 < 6 (kappa 7.07e+06; the limit is 1e+06); unobservable: wdot_x, wdot_y, wdot_z",
    ),
}


def _tiny_layout():
    """hm2017-proposed on a cube of edge 2e-7 (full rank, but kappa 7e6)."""
    doc = layout_to_dict(load("hm2017-proposed"))
    doc["cube"]["edge"] = 2e-7
    for sensor in doc["sensors"]:
        sensor["position"] = [1e-7 * v for v in sensor["position"]]
    return doc


def _chip_layout(non_orthogonal: bool):
    doc = layout_to_dict(load("hm2017-proposed"))
    if non_orthogonal:
        doc["sensors"][4]["direction"] = [0.2, 0.0, 1.0]
    return doc


@pytest.mark.parametrize("filename", sorted(BAD_JSON) + ["chip.json"])
def test_bad_layout_files_give_one_line_and_exit_2(tmp_path, filename):
    path = tmp_path / filename
    if filename == "chip.json":
        doc, message = _chip_layout(True), "chip c2: axes a22 and a23 are not orthogonal"
    else:
        doc, message = BAD_JSON[filename]
    if doc == "NAN":
        text = json.dumps(_with(1, position=[0, 1, 0])).replace(
            '[0, 1, 0], "direction": [0, 0, 1]', '[NaN, 1, 0], "direction": [0, 0, 1]', 1
        )
    elif doc == "INF":
        text = json.dumps(_with(1, direction=[0, 0, 1])).replace("[0, 0, 1]", "[Infinity, 0, 1]", 1)
    elif doc == "TINY":
        text = json.dumps(_tiny_layout())
    else:
        text = json.dumps(doc)
    path.write_text(text)
    result = run_cli("show", path)
    assert result.returncode == 2, result.stdout
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert "Traceback" not in result.stderr
    assert str(path) in lines[0] or "layout t" in lines[0]
    assert message in lines[0], lines[0]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("show", "no-such-layout"), "unknown catalogue name 'no-such-layout'"),
        (("show", "missing.json"), "missing.json: no such file"),
        (("show", "notes.txt"), "notes.txt: is not a .json, .csv or .mat layout file"),
        (("show", "garbage.json"), "garbage.json: is not valid JSON"),
        (("show", "garbage.csv"), "garbage.csv: missing column(s)"),
        (("export", "hm2017-a1", "-o", "x.json", "--edge", "-1"), "--edge: must be a positive"),
        (("plot", "hm2017-a1", "-o", "x.gif"), "x.gif: unknown figure type .gif"),
        (("catalogue", "--format", "xml"), "Invalid value"),
    ],
)
def test_bad_arguments(tmp_path, args, message):
    (tmp_path / "notes.txt").write_text("hello")
    (tmp_path / "garbage.json").write_text("[1, 2")
    (tmp_path / "garbage.csv").write_text("a,b\n1,2\n")
    result = run_cli(*args, cwd=tmp_path)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], result.stderr
    assert not (tmp_path / "x.json").exists() and not (tmp_path / "x.gif").exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ("export", "hm2017-a1", "-o", "notes.txt/x.json"),
            "cannot write: notes.txt is not a directory",
        ),
        (
            ("plot", "hm2017-a1", "-o", "notes.txt/x.png"),
            "cannot write: notes.txt is not a directory",
        ),
        (("export", "hm2017-a1", "-o", "adir.json"), "adir.json: is a directory"),
    ],
)
def test_unwritable_outputs(tmp_path, args, message):
    (tmp_path / "notes.txt").write_text("hello")
    (tmp_path / "adir.json").mkdir()
    result = run_cli(*args, cwd=tmp_path)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and "Traceback" not in result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["adir.json", "notes.txt"]


def test_written_files_follow_the_umask(tmp_path):
    import os

    from gfopt.interchange import write_layout

    old = os.umask(0o022)
    try:
        write_layout(load("hm2017-a1"), tmp_path / "a.json")
    finally:
        os.umask(old)
    assert (tmp_path / "a.json").stat().st_mode & 0o777 == 0o644


def test_show_says_snapped_for_a_layout_off_its_exact_values(tmp_path):
    doc = layout_to_dict(load("hm2017-proposed"))
    for k, axis in ((0, 0), (4, 1), (8, 2)):
        doc["sensors"][k]["position"][axis] += 5e-10
    path = tmp_path / "moved.json"
    path.write_text(json.dumps(doc))
    shown = json.loads(run_cli("show", path, "--json").stdout)
    assert shown["decoupling_check"] == "snapped"
    assert shown["max_snap_distance"] == pytest.approx(5e-10, rel=1e-3)
    assert 1e-11 < max(shown["coupling_residual"].values()) < 1e-9
    text = run_cli("show", path).stdout
    assert "snapped: decided exactly for the exact layout within 5.0e-10" in text
    exact = json.loads(run_cli("show", "hm2017-proposed", "--json").stdout)
    assert exact["decoupling_check"] == "exact" and exact["max_snap_distance"] == 0.0
