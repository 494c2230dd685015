"""Tables of any layouts for a paper: what ``gfopt table`` prints.

:func:`layout_table` takes layout specs (catalogue names, ``.json`` / ``.csv``
/ ``.mat`` layout files, the layout files a search writes), computes the
columns asked for and renders them with the one table writer,
:func:`gfopt.export.tables.format_table`.  Numbers in plain text, Markdown,
LaTeX and HTML are shown to the same number of significant digits per column
(the column's largest value has `digits` of them, so a column shares its
decimals); CSV and JSON carry full precision.

Columns (``--columns``): see :data:`COLUMN_NAMES`.  The simulated ones need
``simulate=SimulationSpec(...)``: the RMS (over the run and the seeds) of the
error vector norms of the angular acceleration, the angular rate and the
specific force, with the ADXL345 model and the ``auto`` estimator, each
layout on a cube of edge ``edge_m``; and ``crb_wdot``, the Cramér–Rao bound
(:mod:`gfopt.crb`, rate unknown like the rest) on the angular-acceleration
error from one sample with the same noise (white noise and quantisation),
as an RMS over the truth trajectory of seed 0.  The bound is for one sample
with the rate unknown; an estimator that integrates the rate (``recursive``)
uses information it does not, and can beat it on coupled layouts.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

from gfopt.errors import GfoptError
from gfopt.export.tables import Column, format_table

__all__ = [
    "COLUMN_NAMES",
    "DEFAULT_COLUMNS",
    "SIMULATED_COLUMNS",
    "SimulationSpec",
    "layout_table",
    "simulated_errors",
    "table_records",
]


@dataclasses.dataclass(frozen=True)
class _Spec:
    header: str
    latex: str
    kind: str  # "text", "int", "number"
    best: str | None = None
    align: str = "right"


_SPECS: dict[str, _Spec] = {
    "name": _Spec("layout", "layout", "text", align="left"),
    "n": _Spec("N", "$N$", "int"),
    "kappa": _Spec("kappa", r"$\kappa$", "number", "min"),
    "gdop": _Spec("GDOP", "GDOP", "number", "min"),
    "gdop_angular": _Spec("GDOP ang", r"GDOP$_{\dot\omega}$", "number", "min"),
    "gdop_linear": _Spec("GDOP lin", r"GDOP$_{p}$", "number", "min"),
    "bound": _Spec("bound", "bound", "number"),
    "gap": _Spec("gap", "gap", "number", "min"),
    "coupling": _Spec("coupling", "coupling", "text", align="left"),
    "decided": _Spec("decided", "decided", "text", align="left"),
    "rms_wdot": _Spec("wdot rms (rad/s^2)", r"$\dot\omega$ RMS (rad\,s$^{-2}$)", "number", "min"),
    "rms_w": _Spec("w rms (rad/s)", r"$\omega$ RMS (rad\,s$^{-1}$)", "number", "min"),
    "rms_p": _Spec("p rms (m/s^2)", r"$p$ RMS (m\,s$^{-2}$)", "number", "min"),
    "crb_wdot": _Spec("wdot CRB (rad/s^2)", r"$\dot\omega$ CRB (rad\,s$^{-2}$)", "number", "min"),
}
#: Every column ``--columns`` accepts, in their default order.
COLUMN_NAMES = tuple(_SPECS)
#: Columns that need a simulation.
SIMULATED_COLUMNS = ("rms_wdot", "rms_w", "rms_p", "crb_wdot")
DEFAULT_COLUMNS = tuple(c for c in COLUMN_NAMES if c not in SIMULATED_COLUMNS)


@dataclasses.dataclass(frozen=True)
class SimulationSpec:
    """A Monte Carlo run behind the simulated columns."""

    scenario: str = "tumble"
    seeds: int = 10
    edge_m: float = 0.05
    duration_s: float = 10.0
    rate_hz: float = 100.0

    def check(self) -> None:
        from gfopt.simulate import SCENARIOS

        usable = [s for s in SCENARIOS if s != "csv"]
        if self.scenario not in usable:
            raise GfoptError(
                f"unknown scenario {self.scenario!r}; use one of {', '.join(usable)}",
                where="--simulate",
            )
        if self.seeds < 1:
            raise GfoptError(f"must be at least 1, got {self.seeds}", where="--seeds")
        for value, option in ((self.edge_m, "--edge"), (self.duration_s, "--duration")):
            if not (math.isfinite(value) and value > 0):
                raise GfoptError(f"must be a positive number, got {value}", where=option)


def simulated_errors(layout, spec: SimulationSpec) -> dict[str, float]:
    """RMS over the run and seeds ``0 .. seeds-1`` of |wdot err|, |w err|, |p err|."""
    import numpy as np

    from gfopt.simulate import SensorModel, estimate, layout_in_metres, simulate

    m = layout_in_metres(layout, spec.edge_m)
    model = SensorModel.adxl345()
    sums = {"rms_wdot": 0.0, "rms_w": 0.0, "rms_p": 0.0}
    with np.errstate(all="ignore"):
        for seed in range(spec.seeds):
            run = simulate(m, spec.scenario, spec.duration_s, spec.rate_hz, seed, model)
            est = estimate(m, run.readings, spec.rate_hz, estimator="auto")
            for key, truth, value in (
                ("rms_wdot", run.wdot_true, est.wdot),
                ("rms_w", run.w_true, est.w),
                ("rms_p", run.p_true, est.p),
            ):
                sums[key] += float(np.mean(np.sum((value - truth) ** 2, axis=1)))
    out = {
        k: math.sqrt(v / spec.seeds) if math.isfinite(v) else float("nan") for k, v in sums.items()
    }
    out["crb_wdot"] = crb_wdot(m, spec, model)
    return out


def crb_wdot(m, spec: SimulationSpec, model) -> float:
    """RMS over the seed-0 truth (every 10th sample) of the CRB on |wdot error|, one sample."""
    import numpy as np

    from gfopt.crb import cramer_rao_bound
    from gfopt.simulate import SensorModel, simulate

    truth = simulate(m, spec.scenario, spec.duration_s, spec.rate_hz, 0, SensorModel.ideal())
    noise = np.sqrt(model.noise_std(m, spec.rate_hz) ** 2 + model.lsb**2 / 12)
    total = [float(np.sum(cramer_rao_bound(m, w, noise).std_wdot ** 2)) for w in truth.w_true[::10]]
    return math.sqrt(float(np.mean(total)))


def _decided(record: Mapping[str, Any]) -> str:
    kind = record["decoupling_check"]
    if kind == "exact":
        return "exact"
    if kind == "snapped":
        return f"snapped ({record['max_snap_distance']:.0e})"
    residual = max(v for v in record["coupling_residual"].values() if v is not None)
    return f"numeric (residual {residual:.0e})"


def table_records(layouts: Sequence, *, simulate: SimulationSpec | None = None) -> list[dict]:
    """One record per layout with every column of :data:`COLUMN_NAMES` (simulated ones
    only with `simulate`), at full precision."""
    from gfopt.export.tables import layout_record

    out = []
    for layout in layouts:
        r = layout_record(layout)
        record = {
            "name": r["name"],
            "n": r["n_sensors"],
            "kappa": r["kappa"],
            "gdop": r["gdop"],
            "gdop_angular": r["gdop_angular"],
            "gdop_linear": r["gdop_linear"],
            "bound": r["gdop_bound"],
            "gap": r["gdop_gap"],
            "coupling": r["coupling"],
            "decided": _decided(r),
        }
        if simulate is not None:
            record.update(simulated_errors(layout, simulate))
        out.append(record)
    return out


def _decimals(values: list[float], digits: int) -> int:
    finite = [abs(v) for v in values if isinstance(v, (int, float)) and math.isfinite(v) and v]
    if not finite:
        return digits - 1
    return max(0, min(12, digits - 1 - math.floor(math.log10(max(finite)))))


def _columns(names: Sequence[str], records: list[dict], digits: int) -> list[Column]:
    cols = []
    for name in names:
        spec = _SPECS[name]
        if spec.kind == "number":
            places = _decimals([r.get(name) for r in records], digits)

            def text(v, places=places):
                return f"{v:.{places}f}" if math.isfinite(v) else "—"
        else:
            text = str
        cols.append(
            Column(name, spec.header, text, align=spec.align, latex=spec.latex, best=spec.best)
        )
    return cols


def parse_columns(text: str | None, *, simulate: bool) -> tuple[str, ...]:
    """The column names of a ``--columns`` value (comma-separated), checked."""
    if text is None:
        names = ["name", *[c for c in DEFAULT_COLUMNS if c != "name"]]
        return tuple(names + (list(SIMULATED_COLUMNS) if simulate else []))
    names = [c.strip() for c in text.split(",") if c.strip()]
    unknown = [c for c in names if c not in _SPECS]
    if unknown or not names:
        raise GfoptError(
            f"unknown column {', '.join(unknown) or '(none given)'}; use {', '.join(COLUMN_NAMES)}",
            where="--columns",
        )
    if not simulate and (sim := [c for c in names if c in SIMULATED_COLUMNS]):
        raise GfoptError(f"{', '.join(sim)} need --simulate SCENARIO", where="--columns")
    if "name" not in names:
        names.insert(0, "name")
    return tuple(dict.fromkeys(names))


def _sort_key(name: str):
    def key(record):
        value = record.get(name)
        missing = value is None or (isinstance(value, float) and not math.isfinite(value))
        return (missing, 0 if missing else value)

    return key


def layout_table(
    specs: Sequence[str],
    fmt: str = "markdown",
    *,
    columns: str | None = None,
    sort: str | None = None,
    caption: str | None = None,
    label: str | None = None,
    bold_best: bool = False,
    simulate: SimulationSpec | None = None,
    digits: int = 4,
) -> str:
    """The table of the layouts `specs` (catalogue names or layout files) as `fmt`.

    Raises:
        GfoptError: an unknown column, format or sort column; a layout that
            fails to read (named); impossible simulation options.
    """
    from gfopt.catalogue import resolve
    from gfopt.export.tables import TABLE_FORMATS

    if fmt not in TABLE_FORMATS:
        raise GfoptError(
            f"unknown format {fmt!r}; use {', '.join(TABLE_FORMATS)}", where="--format"
        )
    names = parse_columns(columns, simulate=simulate is not None)
    if sort is not None and sort not in names:
        raise GfoptError(f"not a column of this table ({', '.join(names)})", where="--sort")
    if label is not None and fmt != "latex":
        raise GfoptError("applies to --format latex only", where="--label")
    if caption is not None and fmt not in ("latex", "html"):
        raise GfoptError("applies to --format latex or html only", where="--caption")
    if not 1 <= digits <= 12:
        raise GfoptError(f"must be 1 to 12, got {digits}", where="--digits")
    if simulate is not None:
        simulate.check()
    if not specs:
        raise GfoptError("give at least one layout", where="table")
    records = []
    for spec in specs:
        try:  # a file that fails to read, or a layout gfopt cannot analyse: name it
            records += table_records([resolve(spec)], simulate=simulate)
        except GfoptError as exc:
            raise (exc if str(exc).startswith(spec) else exc.located(spec)) from None
    if sort is not None:
        records.sort(key=_sort_key(sort))
    if fmt == "json":
        records = [
            {
                k: (None if isinstance(r.get(k), float) and not math.isfinite(r[k]) else r.get(k))
                for k in names
            }
            for r in records
        ]
    return format_table(
        records,
        _columns(names, records, digits),
        fmt,
        caption=caption,
        label=label,
        bold_best=bold_best,
    )
