"""JSON and CSV layout files: exact round trips, schema, errors naming file and sensor."""

from __future__ import annotations

import json

import jsonschema
import numpy as np
import pandas as pd
import pytest
from helpers import layouts
from hypothesis import given

from gfopt.catalogue import load, names
from gfopt.errors import GfoptError
from gfopt.interchange import (
    layout_from_csv,
    layout_from_dict,
    layout_schema,
    layout_to_csv,
    layout_to_dict,
    layout_to_json,
    read_layout,
    write_layout,
)


@pytest.mark.parametrize("name", names())
def test_catalogue_round_trips_exactly(name, tmp_path):
    layout = load(name)
    for suffix in ("json", "csv"):
        path = tmp_path / f"x.{suffix}"
        write_layout(layout, path)
        back = read_layout(path)
        assert back.geometry_equal(layout)
        assert back.cube_edge == layout.cube_edge and back.length_unit == layout.length_unit
    assert read_layout(tmp_path / "x.json") == layout  # JSON keeps source, notes too


@given(layouts(min_n=6, max_n=20))
def test_random_layouts_round_trip_bit_for_bit(layout):
    assert layout_from_dict(json.loads(layout_to_json(layout))) == layout
    back = layout_from_csv(layout_to_csv(layout))
    assert back.geometry_equal(layout)
    assert np.array_equal(back.positions, layout.positions)


@pytest.mark.parametrize("name", names())
def test_written_json_satisfies_the_shipped_schema(name):
    jsonschema.Draft202012Validator.check_schema(layout_schema())
    jsonschema.validate(layout_to_dict(load(name)), layout_schema())


def test_csv_reads_in_pandas(tmp_path):
    path = tmp_path / "p.csv"
    write_layout(load("hm2017-proposed"), path)
    frame = pd.read_csv(path, comment="#")
    assert list(frame.columns) == ["id", "chip", "x", "y", "z", "dx", "dy", "dz"]
    assert len(frame) == 12 and frame["chip"].iloc[0] == "c1"


def test_unknown_suffix_writes_nothing(tmp_path):  # atomicity itself: tests/test_atomic.py
    path = tmp_path / "out.json"
    path.write_text("old")
    with pytest.raises(GfoptError):
        write_layout(load("hm2017-a1"), tmp_path / "out.txt")
    assert path.read_text() == "old"
    assert list(tmp_path.iterdir()) == [path]


def _entry(i, **kw):
    base = {"id": f"a{i}", "chip": None, "position": [1, 0, 0], "direction": [0, 1, 0]}
    base.update(kw)
    return base


def _doc(sensors):
    return {"format": "gfopt-layout", "version": 1, "name": "t", "sensors": sensors}


@pytest.mark.parametrize(
    ("doc", "message"),
    [
        ({"format": "other"}, '"format" must be "gfopt-layout"'),
        ({"format": "gfopt-layout", "version": 2, "sensors": []}, 'unsupported "version" 2'),
        ({"format": "gfopt-layout", "version": 1}, 'missing field "sensors"'),
        (_doc([{"id": "a1", "position": [0, 0, 0]}]), 'sensor a1: missing field "direction"'),
        (_doc([_entry(1, position=[0, 0])]), "sensor a1: position has 2 components, expected 3"),
        (_doc([_entry(1, direction=["x", 0, 0])]), "sensor a1: direction must be a number"),
        (_doc([_entry(1, extra=1)]), "sensor a1: unknown field(s) 'extra'"),
        # The same checks, now from the shipped schema, translated to one line each.
        ([1, 2], "top level must be a JSON object"),
        ({**_doc([_entry(i) for i in range(6)]), "colour": 1}, "unknown field(s) 'colour'"),
        ({**_doc([]), "sensors": {}}, '"sensors" must be a list'),
        (_doc([_entry(1), 5]), "sensors[1]: must be an object"),
        (_doc([_entry(1, id=7)]), 'sensors[0]: "id" must be a non-empty string, got 7'),
        (_doc([_entry(1, id="")]), "\"id\" must be a non-empty string, got ''"),
        (_doc([_entry(1, id="a-1")]), "sensor 'a-1': id must be a letter or underscore"),
        (_doc([_entry(1, chip=3)]), 'sensor a1: "chip" must be a string or null, got 3'),
        (_doc([_entry(1, position="up")]), "sensor a1: position must be a list of 3 numbers"),
        (_doc([_entry(1, direction=[True, 0, 0])]), "sensor a1: direction must be a number"),
        (_doc([_entry(1, position=[0, 0, 0, 0])]), "position has 4 components, expected 3"),
        (_doc([_entry(i) for i in range(3)]), "3 sensors given; at least 6 are needed"),
        (
            {**_doc([_entry(i) for i in range(6)]), "cube": {}},
            '"cube" must be an object with an "edge"',
        ),
        (
            {**_doc([_entry(i) for i in range(6)]), "cube": {"edge": "2"}},
            "cube: edge must be a number",
        ),
        (
            {**_doc([_entry(i) for i in range(6)]), "cube": {"edge": 0}},
            "cube edge must be a positive",
        ),
        ({**_doc([_entry(i) for i in range(6)]), "length_unit": "ft"}, "unknown length unit 'ft'"),
        ({**_doc([_entry(i) for i in range(6)]), "notes": 3}, '"notes" must be a string'),
        ({**_doc([_entry(i) for i in range(6)]), "source": []}, '"source" must be an object'),
        ({"version": 1, "sensors": []}, '"format" must be "gfopt-layout", got None'),
    ],
)
def test_bad_documents(doc, message):
    with pytest.raises(GfoptError) as info:
        layout_from_dict(doc)
    assert message in str(info.value) and "\n" not in str(info.value)


def test_shipped_catalogue_files_satisfy_the_schema():
    """The catalogue is read without the schema check at start-up; here is that check."""
    from importlib import resources

    from gfopt.interchange import check_structure

    files = [
        f
        for f in resources.files("gfopt").joinpath("catalogue/data").iterdir()
        if f.name.endswith(".json")
    ]
    assert len(files) >= 4
    for item in files:
        data = json.loads(item.read_text())
        jsonschema.validate(data, layout_schema())
        check_structure(data)


def test_read_errors_name_the_file(tmp_path):
    with pytest.raises(GfoptError, match=r"missing\.json: no such file"):
        read_layout(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(GfoptError, match=r"bad\.json: is not valid JSON \(line 1"):
        read_layout(bad)
    txt = tmp_path / "layout.txt"
    txt.write_text("")
    with pytest.raises(GfoptError, match=r"layout\.txt: is not a \.json, \.csv or \.mat"):
        read_layout(txt)
    csv = tmp_path / "c.csv"
    csv.write_text("id,chip,x,y,z,dx,dy,dz\na1,,1,0,zero,0,1,0\n")
    with pytest.raises(GfoptError, match=r"c\.csv: sensor a1: z is not a number \('zero'\)"):
        read_layout(csv)
