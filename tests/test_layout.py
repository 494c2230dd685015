"""The Layout type: validation, immutability, pytree behaviour."""

from __future__ import annotations

import jax
import numpy as np
import pytest

from gfopt import Layout, LayoutError, gdop, regression_matrix
from gfopt.catalogue import load


def _six(**overrides):
    base = dict(
        ids=tuple(f"a{i}" for i in range(1, 7)),
        positions=np.vstack([np.eye(3), -np.eye(3)]),
        directions=np.eye(3)[[1, 2, 0, 2, 0, 1]],
        cube_edge=2.0,
    )
    base.update(overrides)
    return Layout(**base)


def test_directions_are_normalised_and_arrays_read_only():
    layout = _six(directions=np.tile([[0.0, 3.0, 4.0]], (6, 1)) * np.arange(1, 7)[:, None])
    assert np.allclose(np.linalg.norm(layout.directions, axis=1), 1.0)
    with pytest.raises(ValueError):
        layout.positions[0, 0] = 5.0
    with pytest.raises(AttributeError):
        layout.name = "other"  # type: ignore[misc]


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (dict(ids=("a1", "a1", "a3", "a4", "a5", "a6")), "sensor a1: duplicate id"),
        (dict(ids=("a1", "a2", "3x", "a4", "a5", "a6")), "sensor '3x': id must be"),
        (dict(ids=("a1", "a2", "L", "a4", "a5", "a6")), "reserved"),
        (dict(positions=np.full((6, 3), np.nan)), "sensor a1: position is not finite"),
        (dict(directions=np.zeros((6, 3))), "sensor a1: direction is zero"),
        (dict(positions=np.ones((5, 3))), "positions have shape (5, 3)"),
        (dict(positions=np.full((6, 3), 1.5)), "outside the cube"),
        (dict(length_unit="furlong"), "unknown length unit"),
        (dict(cube_edge=-1.0), "cube edge must be a positive"),
    ],
)
def test_invalid_layouts_name_the_problem(change, message):
    with pytest.raises(LayoutError, match=None) as info:
        _six(**change)
    assert message in str(info.value)


def test_too_few_sensors():
    with pytest.raises(LayoutError, match="5 sensors given; at least 6"):
        Layout(
            ids=tuple("abcde"), positions=np.zeros((5, 3)), directions=np.eye(3)[[0, 1, 2, 0, 1]]
        )


def test_chip_must_be_colocated_orthogonal_right_handed():
    good = load("hm2017-proposed")
    pos = np.array(good.positions)
    pos[1] += [0.0, 0.0, -0.1]
    with pytest.raises(LayoutError, match="chip c1: axes are not co-located"):
        good.replace(positions=pos)
    dirs = np.array(good.directions)
    dirs[1] = [0.1, 1.0, 0.0]
    with pytest.raises(LayoutError, match="chip c1: axes a11 and a12 are not orthogonal"):
        good.replace(directions=dirs)
    dirs = np.array(good.directions)
    dirs[2] = -dirs[2]
    with pytest.raises(LayoutError, match="chip c1: axes a11, a12, a13 are left-handed"):
        good.replace(directions=dirs)


def test_chip_queries_and_triaxial_builder():
    layout = Layout.from_chips(
        [[1, 1, 1], [-1, -1, 1], [-1, 1, -1], [1, -1, -1]], [np.eye(3)] * 4, cube_edge=2.0
    )
    assert layout.ids[:3] == ("a11", "a12", "a13")
    assert layout.chip_ids == ("c1", "c2", "c3", "c4")
    assert layout.is_triaxial and layout.chip_members("c2") == (3, 4, 5)
    assert not load("hm2017-a1").is_triaxial


def test_scaling_to_metres_keeps_shape():
    layout = load("hm2017-proposed")
    metric = layout.scaled_to(0.05, "m")
    assert metric.cube_edge == 0.05 and metric.length_unit == "m"
    assert np.allclose(metric.in_metres(), layout.positions * 0.025)
    with pytest.raises(LayoutError, match="normalised"):
        layout.in_metres()


def test_content_hash_tracks_geometry_only():
    layout = load("hm2017-proposed")
    assert layout.content_hash() == layout.replace(name="renamed").content_hash()
    moved = np.array(layout.positions)
    moved[:3] *= 0.5
    assert layout.content_hash() != layout.replace(positions=moved).content_hash()


def test_layout_is_a_pytree_usable_under_jit_and_grad():
    layout = load("hm2017-proposed")

    @jax.jit
    def objective(lay):
        return gdop(regression_matrix(lay.positions, lay.directions))

    assert float(objective(layout)) == pytest.approx(np.sqrt(9 / 8), abs=1e-12)
    grads = jax.grad(objective)(layout)
    assert isinstance(grads, Layout)
    assert grads.positions.shape == (12, 3)

    # Against central differences of GDOP written out with NumPy (an independent
    # formula: sqrt(tr (J^T J)^-1) from cross products), on the proposed layout and
    # on a random one whose gradient is far from zero.
    def gdop_numpy(positions, directions):
        J = np.hstack([np.cross(positions, directions), directions])
        return np.sqrt(np.trace(np.linalg.inv(J.T @ J)))

    rng = np.random.default_rng(7)
    other = Layout(
        ids=layout.ids,
        positions=rng.uniform(-1, 1, size=(12, 3)),
        directions=layout.directions,
        cube_edge=2.0,
    )
    for lay in (layout, other):
        grads = jax.grad(objective)(lay)
        h = 1e-6
        for leaf, name in ((lay.positions, "positions"), (lay.directions, "directions")):
            fd = np.zeros_like(leaf)
            for idx in np.ndindex(leaf.shape):
                step = np.zeros_like(leaf)
                step[idx] = h
                args = {"positions": lay.positions, "directions": lay.directions}
                plus, minus = dict(args), dict(args)
                plus[name], minus[name] = leaf + step, leaf - step
                fd[idx] = (gdop_numpy(**plus) - gdop_numpy(**minus)) / (2 * h)
            got = np.asarray(getattr(grads, name))
            assert np.allclose(got, fd, atol=1e-7), (name, np.max(np.abs(got - fd)))
    assert np.max(np.abs(np.asarray(jax.grad(objective)(other).positions))) > 1e-2
