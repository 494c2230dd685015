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
        more = (
            f" and {len(record['undetermined']) - 8} more"
            if len(record["undetermined"]) > 8
            else ""
        )
        why = " (the recording has no table spins)" if not f["spins"] else ""
        lines.append(
            f"not determined by this recording{why}: {shown}{more}; the nominal values stand"
        )
    lines.append(f"gauge: {record['gauge']}")
    return "\n".join(lines)


def _pm_unit(value, std, factor, width=9, digits=4):
    if std is None or not std == std:
        return f"{value * factor:>{width}.{digits}g} ± undetermined"
    return f"{value * factor:>{width}.{digits}g} ± {std * factor:<8.2g}"


def format_selfcal(fit, recording_name: str) -> str:
    """The human-readable report of a self-calibration (no rate table)."""
    import math

    from gfopt import units

    rec = fit.to_dict()
    f = rec["fit"]
    mg, dps = units.mps2_to_mg(1.0), 180 / math.pi
    g = rec["gravity"]
    lines = [
        f"{fit.layout.name}: self-calibration from {recording_name}: {f['static_poses']} static poses, "
        f"{f['dynamic_samples_used']} of {f['dynamic_samples_available']} usable dynamic samples used",
        "static poses (s): "
        + ", ".join(f"{iv['start_s']:.1f}-{iv['stop_s']:.1f}" for iv in rec["static_intervals"]),
        f"fit: {'converged' if f['converged'] else 'NOT converged'} in {f['steps']} steps; static chi2/dof = "
        f"{f['static_chi2']:.1f}/{f['static_dof']} = {f['static_reduced_chi2']:.3f} (accepted "
        f"{f['acceptance_reduced_chi2'][0]:g}..{f['acceptance_reduced_chi2'][1]:g}); dynamic noise "
        f"{f['dynamic_noise_scale']['accelerometer']:.1f} x static (accelerometers), "
        f"{f['dynamic_noise_scale']['gyro']:.1f} x (gyros)",
        "gravity: "
        + (
            f"{g['value_mps2']:.5f} ± "
            + ("undetermined" if g["std"] is None else f"{g['std']:.2g}")
            + f" m/s^2 (fitted; {g['note']})"
            if g["fitted"]
            else f"{g['value_mps2']:.5f} m/s^2 (given)"
        ),
        f"{'element':<7} {'bias':>26} {'scale factor (ppm)':>24} {'misalignment (mrad)':>24} "
        f"{'drift (per 100 s)':>24}",
    ]
    index = {n: k for k, n in enumerate(fit.names)}

    def val(name):
        k = index.get(name)
        return (None, None) if k is None else (fit.estimate[k], fit.std[k])

    for e in rec["elements"]:
        pre = "acc" if e["kind"] == "accelerometer" else "gyro"
        fac, unit = (mg, "mg") if pre == "acc" else (dps, "deg/s")
        sv, ss = val(f"{pre}_scale[{e['id']}]")
        mv, ms = val(f"{pre}_misalignment[{e['id']}]")
        cells = [
            f"{_pm_unit(e['bias'], e['bias_std'], fac)} {unit:<5}",
            _pm_unit(sv, ss, 1e6, 11, 4) if sv is not None else f"{'not determined':>24}",
            _pm_unit(mv, ms, 1e3, 11, 3) if mv is not None else f"{'not determined':>24}",
            f"{_pm_unit(e['bias_drift'], e['bias_drift_std'], 100 * fac, 11, 3)}",
        ]
        lines.append(f"{e['id']:<7} " + " ".join(cells))
    pos = [
        (e["group"], e["position_m"], e["position_std"])
        for e in rec["elements"]
        if e["kind"] == "accelerometer" and e["position_m"] is not None
    ]
    seen = set()
    if pos:
        lines.append(f"{'position':<8} {'x (mm)':>22} {'y (mm)':>22} {'z (mm)':>22}")
        for chip, p, sd in pos:
            if chip in seen:
                continue
            seen.add(chip)
            lines.append(f"{chip:<8} " + " ".join(_pm_unit(v, s, 1e3, 9, 4) for v, s in zip(p, sd)))
    rep = rec["report"]
    lines.append(
        "static residual rms per accelerometer triad (mg): "
        + ", ".join(f"{t['chip']} {t['static_rms_mg']:.3f}" for t in rep["triads"])
    )
    worst = rep["worst_pose"]
    lines.append(
        f"worst pose {worst['pose']} (t = {worst['start_s']:.1f}..{worst['stop_s']:.1f} s): "
        f"{worst['acc_rms_mg']:.3f} mg rms, largest {worst['acc_max_mg']:.3f} mg at "
        f"{worst['acc_max_element']}; worst element {rep['worst_element']['id']} "
        f"({rep['worst_element']['static_rms_mg']:.3f} mg rms)"
    )
    if rec["undetermined"]:
        shown = ", ".join(rec["undetermined"][:6])
        more = f" and {len(rec['undetermined']) - 6} more" if len(rec["undetermined"]) > 6 else ""
        lines.append(f"not determined by this recording: {shown}{more}; the nominal values stand")
    lines.append(f"gauge: {rec['gauge']}")
    if rec["failures"]:
        lines.append("quality gate: FAILED: " + "; ".join(rec["failures"]))
    else:
        lines.append(f"quality gate: passed (limits: {fit.limits.name})")
    return "\n".join(lines)


def format_report(fit) -> str:
    """The residual report per pose and per element (text)."""
    rep = fit.report
    lines = [
        f"{'pose':>4} {'start (s)':>9} {'stop (s)':>9} {'samples':>7} {'acc rms (mg)':>12} "
        f"{'acc max (mg)':>12} {'at':>6} {'gyro rms (deg/s)':>16} {'whitened rms':>12}"
    ]
    for p in rep["poses"]:
        gy = "" if p["gyro_rms_dps"] is None else f"{p['gyro_rms_dps']:.5f}"
        lines.append(
            f"{p['pose']:>4} {p['start_s']:>9.2f} {p['stop_s']:>9.2f} {p['samples']:>7} "
            f"{p['acc_rms_mg']:>12.4f} {p['acc_max_mg']:>12.4f} {p['acc_max_element']:>6} "
            f"{gy:>16} {p['whitened_rms']:>12.3f}"
        )
    lines.append(f"{'element':<7} {'static rms':>12} {'unit':<6} {'noise/sample':>12}")
    for e in rep["elements"]:
        lines.append(
            f"{e['id']:<7} {e['static_rms']:>12.5f} {e['unit']:<6} {e['noise_per_sample']:>12.4f}"
        )
    dyn = rep.get("dynamic")
    if dyn:
        lines.append(
            f"dynamic residual rms over {dyn['samples']} samples: accelerometers "
            + ", ".join(f"{k} {v:.2f}" for k, v in dyn["acc_rms_mg"].items())
            + " mg; gyros "
            + ", ".join(f"{k} {v:.3f}" for k, v in dyn["gyro_rms_dps"].items())
            + " deg/s"
        )
    return "\n".join(lines)


@app.command()
def calibrate(
    layout: Annotated[str, typer.Argument(help="Catalogue name or layout file (.json/.csv).")],
    recording: Annotated[
        str,
        typer.Argument(
            help="Recording: a rate-table CSV (segment, command columns) or a table-free one "
            "(MIMU log, gfopt CSV or HDF5; docs/calibration.md)."
        ),
    ],
    output: Annotated[
        str | None, typer.Option("-o", "--output", help="Write the calibration here (JSON).")
    ] = None,
    edge: Annotated[
        float | None,
        typer.Option("--edge", help="Cube edge in metres (default 0.05 for normalised layouts)."),
    ] = None,
    gravity: Annotated[
        float | None,
        typer.Option(
            "--gravity",
            help="Local gravity, m/s^2 (default: fitted, in the gauge 'mean accelerometer "
            "scale nominal'; table-free recordings only).",
        ),
    ] = None,
    fmt: Annotated[str | None, typer.Option("--format", help="Force the recording format.")] = None,
    window_s: Annotated[
        float | None, typer.Option("--window-s", help="Static test window, s.")
    ] = None,
    acc_threshold: Annotated[
        float | None,
        typer.Option(
            "--acc-threshold", help="Static test: largest accelerometer std in a window, m/s^2."
        ),
    ] = None,
    gyro_threshold: Annotated[
        float | None,
        typer.Option(
            "--gyro-threshold", help="Static test: largest gyro rate (bias removed), rad/s."
        ),
    ] = None,
    min_duration_s: Annotated[
        float | None, typer.Option("--min-duration-s", help="Shortest static interval, s.")
    ] = None,
    no_drift: Annotated[
        bool, typer.Option("--no-drift", help="Do not fit a linear bias drift.")
    ] = False,
    static_only: Annotated[
        bool,
        typer.Option(
            "--static-only",
            help="Use the static poses alone (positions and gyro gains stay nominal).",
        ),
    ] = False,
    max_samples: Annotated[
        int,
        typer.Option(
            "--max-samples", help="Dynamic samples used at the most (evenly sub-sampled)."
        ),
    ] = 800,
    sensor: Annotated[
        str | None,
        typer.Option(
            "--sensor",
            help="Datasheet limits for the gate: mpu9150 (default), adxl345, or a JSON file.",
        ),
    ] = None,
    chi2_max: Annotated[
        float | None,
        typer.Option("--chi2-max", help="Largest accepted static chi2/dof (default 4)."),
    ] = None,
    force: Annotated[
        bool,
        typer.Option(
            "--force", help="Write CAL.json even when the quality gate fails (marked failed)."
        ),
    ] = False,
    report: Annotated[
        str | None,
        typer.Option(
            "--report", help="Write the residual report per pose and element here (text)."
        ),
    ] = None,
) -> None:
    """Fit each element's bias, scale factor, direction and position from a recording.

    A rate-table recording (segment and command columns): maximum likelihood over
    its static poses and table spins. A table-free recording (a MIMU log, or a
    recording without segment marks): static intervals found from the data,
    accelerometer gains, biases and drift, gyro biases from the poses, positions
    and gyro gains from the hand-turned phase, local gravity fitted or given.
    A fit the quality gate refuses: one line, exit 2, nothing written (--force
    writes it marked failed). See docs/calibration.md.
    """
    import hashlib
    from pathlib import Path

    import gfopt
    from gfopt._atomic import check_writable, write_text_atomic
    from gfopt.catalogue import resolve
    from gfopt.errors import GfoptError
    from gfopt.calibrate._recording import is_rate_table_csv
    from gfopt.simulate import layout_in_metres

    for path in (output, report):
        if path is not None:
            check_writable(path)  # before the fit, which takes seconds
    nominal = layout_in_metres(resolve(layout), edge)
    provenance = (
        lambda: {  # noqa: E731
            "command": "gfopt " + " ".join(sys.argv[1:]),
            "gfopt_version": gfopt.__version__,
            "recording": str(recording),
            "recording_sha256": hashlib.sha256(Path(recording).read_bytes()).hexdigest(),
        }
    )
    if fmt is None and not nominal.has_gyros and is_rate_table_csv(recording):
        from gfopt.calibrate import calibrate as fit_calibration
        from gfopt.calibrate import read_recording, write_calibration

        rec = read_recording(recording, nominal)
        fit = fit_calibration(nominal, rec)
        print(format_fit(fit, recording))
        if output is not None:
            write_calibration(fit.to_dict(provenance=provenance()), output)
            print(f"wrote {output}")
        return

    from gfopt.calibrate import QualityGate, self_calibrate, sensor_limits, write_calibration
    from gfopt.recording import find_static_intervals, read_recording

    if max_samples < 1:
        raise GfoptError(f"must be a positive integer, got {max_samples}", where="--max-samples")
    rec = read_recording(recording, layout=nominal, format=fmt)
    thresholds = {
        k: v
        for k, v in {
            "window_s": window_s,
            "acc_threshold": acc_threshold,
            "gyro_threshold": gyro_threshold,
            "min_duration_s": min_duration_s,
        }.items()
        if v is not None
    }
    intervals = find_static_intervals(rec, layout=nominal, **thresholds)
    gate = QualityGate(limits=sensor_limits(sensor))
    if chi2_max is not None:
        if not chi2_max > gate.reduced_chi2[0]:
            raise GfoptError(
                f"must be above {gate.reduced_chi2[0]:g}, got {chi2_max}", where="--chi2-max"
            )
        gate = QualityGate(reduced_chi2=(gate.reduced_chi2[0], chi2_max), limits=gate.limits)
    try:
        fit = self_calibrate(
            nominal,
            rec,
            intervals,
            gravity=gravity,
            drift=not no_drift,
            dynamic=not static_only,
            max_samples=max_samples,
            gate=gate,
        )
    except GfoptError as exc:
        raise exc if exc.where else exc.located(str(recording)) from None
    print(format_selfcal(fit, recording))
    if report is not None:
        write_text_atomic(report, format_report(fit) + "\n")
        print(f"wrote {report}")
    if fit.failed and not force:
        raise GfoptError(
            "calibration refused by the quality gate: "
            + "; ".join(fit.failures)
            + " (nothing written; --force writes it marked failed)",
            where=str(recording),
        )
    if output is not None:
        write_calibration(fit.to_dict(provenance=provenance()), output)
        print(f"wrote {output}" + (" (marked failed)" if fit.failed else ""))
