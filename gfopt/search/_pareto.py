"""The kappa-GDOP trade-off: a sweep of the weighted objective ``GDOP + t kappa``."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from gfopt._atomic import write_text_atomic
from gfopt.export.plot import save_figure
from gfopt.export.tables import Column, format_table
from gfopt.search._problem import SearchProblem
from gfopt.search._search import SearchResult, search

__all__ = ["PARETO_WEIGHTS", "front_rows", "pareto_front", "write_front"]

#: Weights t of kappa in ``GDOP + t kappa``: from GDOP alone to kappa alone.
PARETO_WEIGHTS = (0.0, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 20.0)


def pareto_front(
    problem: SearchProblem,
    *,
    weights=PARETO_WEIGHTS,
    starts: int = 64,
    seed: int = 0,
    time_limit: float | None = None,
    progress=None,
) -> list[SearchResult]:
    """One weighted search per weight (one compilation serves them all).

    Weighted sums reach the points of the front on its convex hull; each
    point is a local optimum, so the table marks which are dominated.
    """
    weighted = dataclasses.replace(problem, objective="weighted")
    results = []
    for k, t in enumerate(weights):
        res = search(
            weighted,
            starts=starts,
            seed=seed + k,
            time_limit=time_limit,
            weight=float(t),
            certify=False,
            relaxation=k == 0,
            progress=(lambda *a, k=k: progress("pareto", k + 1, len(weights), a[3]))
            if progress
            else None,
        )
        results.append(res)
    return results


def front_rows(results: list[SearchResult]) -> list[dict]:
    """Rows ``weight, kappa, gdop, coupling, feasible, dominated`` (sorted by kappa).

    Only layouts that meet the decoupling asked for are on the front; the
    others are listed as dominated.
    """
    pts = [(r.kappa, r.gdop) for r in results if r.feasible]
    rows = []
    for r in results:
        kap, g = r.kappa, r.gdop
        dominated = not r.feasible or any(
            (k2 <= kap and g2 <= g) and (k2 < kap - 1e-9 or g2 < g - 1e-9) for k2, g2 in pts
        )
        rows.append(
            {
                "weight": float(r.layout.source["options"]["weight"]),
                "kappa": kap,
                "gdop": g,
                "coupling": r.metrics.coupling_label,
                "feasible": r.feasible,
                "dominated": dominated,
            }
        )
    return sorted(rows, key=lambda row: (row["kappa"], row["gdop"]))


#: Columns of the front's table (rows from :func:`front_rows`).
FRONT_COLUMNS = (
    Column("weight", "weight t", "{:g}".format),
    Column("kappa", "kappa", "{:.6f}".format),
    Column("gdop", "GDOP", "{:.6f}".format),
    Column("coupling", "coupling", align="left"),
    Column("feasible", "decoupled as asked", lambda ok: "yes" if ok else "no", align="left"),
    Column("dominated", "on the front", lambda dom: "no" if dom else "yes", align="left"),
)


def write_front(rows: list[dict], prefix: str | Path, *, title: str = "") -> list[Path]:
    """Write ``PREFIX.csv``, ``PREFIX.md`` and ``PREFIX.png`` (each atomically)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    prefix = Path(prefix)
    paths = [prefix.with_suffix(".csv"), prefix.with_suffix(".md"), prefix.with_suffix(".png")]
    write_text_atomic(paths[0], format_table(rows, FRONT_COLUMNS, "csv"))
    write_text_atomic(paths[1], format_table(rows, FRONT_COLUMNS, "markdown"))
    fig, ax = plt.subplots(figsize=(5, 4))
    k = np.array([r["kappa"] for r in rows])
    g = np.array([r["gdop"] for r in rows])
    front = np.array([not r["dominated"] for r in rows])
    ax.scatter(k[~front], g[~front], c="0.6", label="dominated or not decoupled")
    ax.plot(k[front], g[front], "o-", c="C0", label="front")
    for r in rows:
        ax.annotate(
            f"t={r['weight']:g}",
            (r["kappa"], r["gdop"]),
            fontsize=7,
            xytext=(3, 3),
            textcoords="offset points",
        )
    ax.set_xlabel("condition number kappa")
    ax.set_ylabel("GDOP")
    ax.set_title(title or "kappa-GDOP trade-off")
    ax.legend()
    fig.tight_layout()
    save_figure(fig, paths[2])
    return paths
