"""MATLAB interchange: .mat files written by `gfopt export --format mat` and read back everywhere."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.io
from hypothesis import given, settings
from hypothesis import strategies as st

from gfopt import catalogue, read_layout
from gfopt.errors import FormatError
from gfopt.export.matlab import MAT_FIELDS, read_mat, write_mat
from helpers import random_layout, run_cli


@pytest.mark.parametrize("name", catalogue.names())
def test_catalogue_round_trip_and_matrices(tmp_path, name):
    layout = catalogue.load(name)
    path = tmp_path / f"{name}.mat"
    write_mat(layout, path)
    back = read_layout(path)  # the interchange entry point every command uses
    assert back.ids == layout.ids and back.chips == layout.chips and back.kinds == layout.kinds
    assert np.array_equal(back.positions, layout.positions)
    assert np.array_equal(back.directions, layout.directions)
    assert (back.name, back.length_unit, back.cube_edge) == (
        layout.name,
        layout.length_unit,
        layout.cube_edge,
    )

    # What a MATLAB user does: rebuild J from positions and directions, compare.
    m = scipy.io.loadmat(path)
    assert set(MAT_FIELDS) <= set(m)
    assert m["positions"].shape == (layout.n_sensors, 3)
    # J, K, S belong to the accelerometers (rows listed, 1-based, in 'accelerometers')
    kinds = [str(x[0]) for x in m["kinds"].ravel()]
    acc = m["accelerometers"].ravel().astype(int) - 1
    assert [i for i, k in enumerate(kinds) if k == "accelerometer"] == acc.tolist()
    assert (len(acc) < layout.n_sensors) == layout.has_gyros
    r, th = m["positions"][acc], m["directions"][acc]
    J = np.hstack([np.cross(r, th), th])
    np.testing.assert_allclose(m["J"], J, atol=1e-15)
    np.testing.assert_allclose(m["S"], np.linalg.pinv(J), atol=1e-12)
    info_inv = np.linalg.inv(J.T @ J)
    assert m["gdop"].item() == pytest.approx(np.sqrt(np.trace(info_inv)), rel=1e-12)
    assert m["gdop_angular"].item() == pytest.approx(np.sqrt(np.trace(info_inv[:3, :3])), rel=1e-12)
    assert m["kappa"].item() == pytest.approx(np.linalg.cond(J), rel=1e-12)
    # K from the centripetal term theta^T Omega^2 r written out for one omega
    w = np.array([0.3, -0.7, 1.1])
    cent = np.einsum("ij,ij->i", th, np.cross(w, np.cross(w, r)))
    q = np.array([w[0] ** 2, w[1] ** 2, w[2] ** 2, w[0] * w[1], w[0] * w[2], w[1] * w[2]])
    np.testing.assert_allclose(m["K"] @ q, cent, atol=1e-13)
    np.testing.assert_allclose(m["C"], m["S"] @ m["K"], atol=1e-12)
    assert [str(x[0]) for x in m["ids"].ravel()] == list(layout.ids)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(6, 14))
def test_random_layouts_round_trip_bit_for_bit(tmp_path_factory, seed, n):
    layout = random_layout(np.random.default_rng(seed), n).scaled_to(0.04, "m")
    path = tmp_path_factory.mktemp("mat") / "x.mat"
    write_mat(layout, path)
    back = read_mat(path)
    assert np.array_equal(back.positions, layout.positions)
    assert np.array_equal(back.directions, layout.directions)
    assert back.length_unit == "m" and back.cube_edge == layout.cube_edge


def test_file_written_in_matlab_style_reads(tmp_path):
    """Only positions, directions and ids, ids as a char matrix (as MATLAB's char() makes)."""
    layout = catalogue.load("hm2017-a1")
    path = tmp_path / "user.mat"
    scipy.io.savemat(
        path,
        {
            "positions": np.asarray(layout.positions),
            "directions": np.asarray(layout.directions),
            "ids": np.array(list(layout.ids)),
        },
    )
    back = read_mat(path)
    assert back.ids == layout.ids and back.name == "user" and back.length_unit == "normalised"
    assert back.chips == (None,) * 6


@pytest.mark.parametrize(
    "variables,message",
    [
        ({"x": np.eye(3)}, "missing variable(s) positions, directions, ids"),
        (
            {"positions": np.zeros((2, 3)), "directions": np.eye(3), "ids": np.array(["a", "b"])},
            "'directions' must be 2x3",
        ),
    ],
)
def test_mat_without_the_fields(tmp_path, variables, message):
    path = tmp_path / "bad.mat"
    scipy.io.savemat(path, variables)
    with pytest.raises(FormatError, match=str(path)) as err:
        read_mat(path)
    assert message in str(err.value)


def test_cli_export_show_and_errors(tmp_path):
    out = tmp_path / "a3.mat"
    done = run_cli("export", "hm2017-a3", "-o", out)
    assert done.returncode == 0, done.stderr
    shown = run_cli("show", out, "--json")
    assert shown.returncode == 0, shown.stderr
    import json

    record = json.loads(shown.stdout)
    assert record["gdop"] == pytest.approx(scipy.io.loadmat(out)["gdop"].item(), rel=1e-15)
    assert record["coupling"] == "recursive"
    bad = tmp_path / "bad.mat"
    bad.write_bytes(b"not a mat file")
    done = run_cli("show", bad)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        f"gfopt: error: {bad}: is not a readable MAT file (Mat file appears to be truncated)"
    ]
