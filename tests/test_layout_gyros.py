"""Layouts with gyro elements: validation, the accelerometer part, interchange, the real boards."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from gfopt import Layout, analyse, catalogue, read_layout
from gfopt.errors import LayoutError
from gfopt.interchange import layout_from_csv, layout_to_csv, layout_to_dict, write_layout
from gfopt.export.matlab import write_mat
from helpers import run_cli

ROOT = Path(__file__).resolve().parents[1]
#: The bottom-side IMUs' axes in board axes (data/mimu4444/README.md, "Axes").
TURNED_OVER = np.array([[0, -1, 0], [-1, 0, 0], [0, 0, -1]], dtype=float)


def _imu_layout(n_imus: int = 2, gyro_axes: int = 3) -> Layout:
    ids, chips, kinds, pos, dirs = [], [], [], [], []
    for k in range(1, n_imus + 1):
        centre = [0.01 * k, -0.01 * k, 0.002 * (-1) ** k]
        for kind, prefix, count in (("accelerometer", "a", 3), ("gyro", "g", gyro_axes)):
            for j in range(count):
                ids.append(f"{prefix}{k}{'xyzw'[j]}")
                chips.append(f"imu{k}")
                kinds.append(kind)
                pos.append(centre)
                dirs.append(np.eye(3)[j % 3])
    return Layout(
        ids=ids,
        chips=chips,
        kinds=kinds,
        positions=pos,
        directions=dirs,
        length_unit="m",
        name="imus",
    )


def test_default_kind_is_accelerometer_and_hash_unchanged():
    layout = catalogue.load("hm2017-proposed")
    assert set(layout.kinds) == {"accelerometer"} and not layout.has_gyros
    assert layout.accelerometers() is layout
    # Calibration files name their layout by this hash: it must not move.
    same = layout.replace(kinds=("accelerometer",) * layout.n_sensors)
    assert same.content_hash() == layout.content_hash()
    assert "kind" not in json.dumps(layout_to_dict(layout))


def test_gyros_change_the_hash_but_not_the_accelerometer_metrics():
    layout = _imu_layout(4)
    assert layout.has_gyros and len(layout.gyro_indices) == 12
    acc = layout.accelerometers()
    assert acc.n_sensors == 12 and not acc.has_gyros
    assert acc.ids == tuple(i for i in layout.ids if i.startswith("a"))
    # the same elements, all read as accelerometers (single-axis: a chip has three at most)
    as_acc = layout.replace(kinds=(), chips=())
    assert as_acc.content_hash() != layout.content_hash()
    m, m_acc = analyse(layout), analyse(acc)
    assert m.n_sensors == 12 and m.gdop == m_acc.gdop and m.kappa == m_acc.kappa
    assert analyse(as_acc).n_sensors == 24
    assert layout.is_triaxial


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (dict(kinds=("accelerometer",) * 11 + ("magnetometer",)), "unknown kind 'magnetometer'"),
        (dict(kinds=("gyro",) * 12), r"0 accelerometers \(and 12 gyros\) given"),
        (dict(kinds=("accelerometer",) * 11), "11 kind entries for 12 sensors"),
    ],
)
def test_bad_kinds_are_refused(change, message):
    with pytest.raises(LayoutError, match=message):
        catalogue.load("hm2017-proposed").replace(**change)


def test_chip_axes_are_checked_per_kind():
    with pytest.raises(LayoutError, match="has 4 gyro axes"):
        _imu_layout(2, gyro_axes=4)  # a fourth gyro axis repeats x
    layout = _imu_layout(2)
    dirs = layout.directions.copy()
    dirs[5] = -dirs[5]  # g1z flipped: the gyro triad is left-handed
    with pytest.raises(LayoutError, match="g1x, g1y, g1z are left-handed"):
        layout.replace(directions=dirs)
    # a gyro parallel to an accelerometer of its chip is fine (they are different kinds)
    assert np.array_equal(layout.directions[0], layout.directions[3])


def test_gyro_layout_round_trips_json_csv_and_mat(tmp_path):
    layout = catalogue.load("mimu4444-corners")
    for name in ("l.json", "l.csv", "l.mat"):
        path = tmp_path / name
        (write_mat if name.endswith(".mat") else write_layout)(layout, path)
        back = read_layout(path)
        assert back.geometry_equal(layout), name
        assert back.kinds == layout.kinds
    text = layout_to_csv(layout)
    assert "id,chip,x,y,z,dx,dy,dz,kind" in text.splitlines()
    assert layout_from_csv(text).kinds == layout.kinds


def _positions_csv() -> dict[int, np.ndarray]:
    rows = list(csv.reader((ROOT / "data/mimu4444/IMU_positions.csv").read_text().splitlines()))
    axes = {r[0].strip(): [float(v) for v in r[1:]] for r in rows[1:]}
    return {k + 1: np.array([axes["x"][k], axes["y"][k], axes["z"][k]]) for k in range(8)}


def test_mimu4444_corners_matches_the_recordings_positions_and_axes():
    """Checked against the recordings' own position file and axis table, not against itself."""
    layout = catalogue.load("mimu4444-corners")
    assert layout.length_unit == "m" and layout.cube_edge is None
    assert layout.chip_ids == tuple(f"imu{k}" for k in range(1, 9))
    for k, centre in _positions_csv().items():
        idx = layout.chip_members(f"imu{k}")
        assert [layout.ids[i] for i in idx] == [f"{p}{k}{a}" for p in "ag" for a in "xyz"]
        assert [layout.kinds[i] for i in idx] == ["accelerometer"] * 3 + ["gyro"] * 3
        np.testing.assert_array_equal(layout.positions[list(idx)], np.tile(centre, (6, 1)))
        axes = TURNED_OVER if centre[2] < 0 else np.eye(3)
        # column j of R is where the IMU's axis j points in board axes
        for kind_rows in (list(idx[:3]), list(idx[3:])):
            np.testing.assert_array_equal(layout.directions[kind_rows], axes.T)


def test_mimu4444_full_board():
    layout = catalogue.load("mimu4444")
    centres = np.array([layout.positions[layout.chip_members(c)[0]] for c in layout.chip_ids])
    assert centres.shape == (32, 3)
    pitch = 0.0063
    for col in (0, 1):
        grid = np.unique(np.round(centres[:, col] / pitch * 2))
        np.testing.assert_array_equal(grid, [-3, -1, 1, 3])  # +/-3.15, +/-9.45 mm
    assert sorted(np.unique(centres[:, 2])) == [-0.001, 0.001]
    assert abs(centres.mean(axis=0)).max() < 1e-15
    # the corner IMUs of the full board are the 8 of the recordings, same axes
    corners = catalogue.load("mimu4444-corners")
    for c in corners.chip_ids:
        i = corners.chip_members(c)[0]
        match = [
            j
            for j in range(layout.n_sensors)
            if np.array_equal(layout.positions[j], corners.positions[i])
            and np.array_equal(layout.directions[j], corners.directions[i])
            and layout.kinds[j] == "accelerometer"
        ]
        assert len(match) == 1, c


def test_show_reports_gyros():
    out = run_cli("show", "mimu4444-corners", "--json")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert data["gyros"] == 24 and data["accelerometers"] == 24
