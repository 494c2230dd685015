"""``gfopt crb``: the Cramér–Rao bound of a layout at one rate, and what one sample leaves undetermined."""

import json
import sys
from typing import Annotated

import typer

from gfopt.cli._app import app


def _parse_axis(text: str):
    from gfopt.errors import GfoptError

    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise GfoptError(f"expected X,Y,Z (three numbers), got {text!r}", where="--axis") from None
    if len(values) != 3 or not all(abs(v) < float("inf") for v in values):
        raise GfoptError(f"expected X,Y,Z (three finite numbers), got {text!r}", where="--axis")
    norm = sum(v * v for v in values) ** 0.5
    if norm == 0:
        raise GfoptError("the axis is the zero vector", where="--axis")
    return [v / norm for v in values]


def _format_bound(layout, edge_m: float, rate_dps: float, axis, bound) -> str:
    from gfopt.crb import PARAMETERS

    units = ["rad/s"] * 3 + ["rad/s^2"] * 3 + ["m/s^2"] * 3
    what = f"{len(layout.gyro_indices)} gyros" if layout.has_gyros else "gyro triad"
    gyro = "" if bound.gyro_noise is None else f", {what} {bound.gyro_noise:g} rad/s"
    sigma = bound.noise_std
    noise = f"{sigma[0]:g}" if (sigma == sigma[0]).all() else "per element"
    lines = [
        f"{layout.name}: Cramér–Rao bound from one sample, "
        + (f"{edge_m:g} m cube, " if edge_m == edge_m else "positions in m, ")
        + f"w = {rate_dps:g} deg/s about ({', '.join(f'{v:.4g}' for v in axis)}), "
        f"accelerometer noise {noise} m/s^2{gyro}",
        f"Fisher information rank {bound.rank} of 9",
        f"{'quantity':<9} {'unit':<8} {'std bound':>12}",
    ]
    for name, unit, value in zip(PARAMETERS, units, bound.std):
        text = f"{value:12.4e}" if value == value else f"{'unbounded':>12}"
        lines.append(f"{name:<9} {unit:<8} {text}")
    if bound.unobservable:
        lines.append("unobservable: " + "; ".join(bound.unobservable))
    from gfopt.geometry import sample_observability

    lines += ["", *sample_observability(layout).describe()]
    return "\n".join(lines)


@app.command()
def crb(
    layout: Annotated[str, typer.Argument(help="Catalogue name or layout file (.json/.csv).")],
    rate_dps: Annotated[float, typer.Option("--rate-dps", help="Angular rate, deg/s.")],
    axis: Annotated[str, typer.Option("--axis", help="Rotation axis X,Y,Z (body frame).")],
    noise: Annotated[
        float, typer.Option("--noise", help="Accelerometer noise std per element, m/s^2.")
    ],
    gyro_noise: Annotated[
        float | None,
        typer.Option(
            "--gyro-noise",
            help="Noise std of each gyro of the layout (or, where it has none, of an "
            "ideal gyro triad), rad/s. Without it the bound is gyro-free.",
        ),
    ] = None,
    edge: Annotated[
        float | None,
        typer.Option("--edge", help="Cube edge in metres (default 0.05 for normalised layouts)."),
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON instead of text.")] = False,
) -> None:
    """Cramér–Rao bound on (w, wdot, p) from one sample of LAYOUT at a given rate.

    The rate is unknown and observed through the centripetal terms (Skog et al.,
    IEEE TSP 2016); see docs/calibration.md.
    """
    import math

    from gfopt import units
    from gfopt.catalogue import resolve
    from gfopt.crb import cramer_rao_bound
    from gfopt.errors import GfoptError
    from gfopt.geometry import sample_observability
    from gfopt.simulate import layout_in_metres

    if not math.isfinite(rate_dps):
        raise GfoptError(f"must be finite, got {rate_dps}", where="--rate-dps")
    direction = _parse_axis(axis)
    if not (math.isfinite(noise) and noise > 0):
        raise GfoptError(f"must be positive, got {noise}", where="--noise")
    if gyro_noise is not None and not (math.isfinite(gyro_noise) and gyro_noise > 0):
        raise GfoptError(f"must be positive, got {gyro_noise}", where="--gyro-noise")
    nominal = layout_in_metres(resolve(layout), edge)
    w = [units.deg_to_rad(rate_dps) * v for v in direction]
    bound = cramer_rao_bound(nominal, w, noise, gyro_noise=gyro_noise)
    edge_m = nominal.cube_edge if nominal.cube_edge is not None else float("nan")
    if as_json:
        record = {
            "layout": nominal.name,
            "layout_hash": nominal.content_hash(),
            "edge_m": nominal.cube_edge,
            "rate_dps": rate_dps,
            "axis": direction,
            **bound.to_dict(),
            "one_sample": sample_observability(nominal).to_dict(),
        }
        sys.stdout.write(json.dumps(record, indent=2) + "\n")
    else:
        print(_format_bound(nominal, edge_m, rate_dps, direction, bound))
