"""``gfopt calibrate``: the calibration of a built unit (``gfopt crb`` is in :mod:`gfopt.cli.crb`)."""

import sys
from typing import Annotated

import typer

from gfopt.cli._app import app


def _pm(value: float, std: float | None, factor: float, width: int = 10) -> str:
    if std is None or not std == std:
        return f"{value * factor:>{width}.4g} ± undetermined"
    return f"{value * factor:>{width}.4g} ± {std * factor:<9.2g}"


def format_fit(fit, recording_name: str) -> str:
    """The human-readable report of a calibration fit."""
    from gfopt import units

    record = fit.to_dict()
    f = record["fit"]
    lines = [
        f"{fit.layout.name}: calibration from {recording_name}: {f['static_poses']} static poses, "
        f"{f['spins']} table spins",
        f"fit: {'converged' if f['converged'] else 'NOT converged'} in {f['steps']} steps; "
        f"chi2/dof = {f['chi2']:.1f}/{f['dof']} = {f['reduced_chi2']:.3f}; "
        f"weighted residual rms {f['residual_rms']:.3f}",
        "noise estimated from the static poses (mg): "
        + " ".join(f"{units.mps2_to_mg(v):.2f}" for v in f["noise_std_mps2"]),
        f"{'element':<8} {'bias (mg)':>22} {'scale factor (ppm)':>22} "
        f"{'tilt u (mrad)':>22} {'tilt v (mrad)':>22}",
    ]
    mg, ppm, mrad = units.mps2_to_mg(1.0), 1e6, 1e3
    for e in record["elements"]:
        lines.append(
            f"{e['id']:<8} {_pm(e['bias_mps2'], e['bias_std'], mg)} "
            f"{_pm(e['scale_factor'], e['scale_factor_std'], ppm)} "
            f"{_pm(e['tilt_rad'][0], e['tilt_std'][0], mrad)} {_pm(e['tilt_rad'][1], e['tilt_std'][1], mrad)}"
        )
    seen = set()
    position_lines = []
    for e in record["elements"]:
        if e["group"] in seen or e["position_m"] is None:
            continue
        seen.add(e["group"])
        cells = " ".join(_pm(v, s, 1e3) for v, s in zip(e["position_m"], e["position_std"]))
        position_lines.append(f"{e['group']:<8} {cells}")
    if position_lines:
        lines.append(f"{'position':<8} {'x (mm)':>22} {'y (mm)':>22} {'z (mm)':>22}")
        lines += position_lines
    if record["undetermined"]:
        shown = ", ".join(record["undetermined"][:8])
        more = f" and {len(record['undetermined']) - 8} more" if len(record["undetermined"]) > 8 else ""
        why = " (the recording has no table spins)" if not f["spins"] else ""
        lines.append(f"not determined by this recording{why}: {shown}{more}; the nominal values stand")
    lines.append(f"gauge: {record['gauge']}")
    return "\n".join(lines)


@app.command()
def calibrate(
    layout: Annotated[str, typer.Argument(help="Catalogue name or layout file (.json/.csv).")],
    recording: Annotated[str, typer.Argument(help="Calibration recording CSV (docs/calibration.md).")],
    output: Annotated[
        str | None, typer.Option("-o", "--output", help="Write the calibration here (JSON).")
    ] = None,
    edge: Annotated[
        float | None,
        typer.Option("--edge", help="Cube edge in metres (default 0.05 for normalised layouts)."),
    ] = None,
) -> None:
    """Fit bias, scale factor, direction and position of each element from a recording.

    Maximum likelihood over the recording's static poses and table spins, with the
    pose orientations and spin axes unknown; prints each parameter with its standard
    deviation. See docs/calibration.md.
    """
    import hashlib
    from pathlib import Path

    import gfopt
    from gfopt._atomic import check_writable
    from gfopt.calibrate import calibrate as fit_calibration
    from gfopt.calibrate import read_recording, write_calibration
    from gfopt.catalogue import resolve
    from gfopt.simulate import layout_in_metres

    if output is not None:
        check_writable(output)  # before the fit, which takes seconds
    nominal = layout_in_metres(resolve(layout), edge)
    rec = read_recording(recording, nominal)
    fit = fit_calibration(nominal, rec)
    print(format_fit(fit, recording))
    if output is not None:
        provenance = {
            "command": "gfopt " + " ".join(sys.argv[1:]),
            "gfopt_version": gfopt.__version__,
            "recording": str(recording),
            "recording_sha256": hashlib.sha256(Path(recording).read_bytes()).hexdigest(),
        }
        write_calibration(fit.to_dict(provenance=provenance), output)
        print(f"wrote {output}")
